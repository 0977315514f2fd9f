"""Forward kinematics, vectorised over frames (the only loop is over joints), chunked over long clips."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, Skeleton

__all__ = ["world_transforms", "world_positions", "pose_positions", "body_height", "CHUNK"]

#: Frames per forward-kinematics block: the handful of temporaries per joint stay in cache, so the
#: cost per frame does not grow with the clip and memory beyond the output stays bounded.
CHUNK = 4096


def world_transforms(clip: Clip) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World rotations and positions of every joint at every frame.

    Parameters
    ----------
    clip : Clip

    Returns
    -------
    rotations : ndarray, shape (F, J, 4)
        World orientation of each joint's frame.
    positions : ndarray, shape (F, J, 3)
        World position of each joint's origin, in scene units.

    Notes
    -----
    Each joint's local matrix is ``T @ R @ S`` (the TRS convention of glTF and
    UsdSkel): a local scale scales the joint's own frame and so its children's
    offsets.
    """
    if clip.scales is not None:
        world, pos = _scaled(clip.skeleton.parents, clip.rotations, clip.translations, clip.scales)
        return _rotation_part(world), pos
    world_r, world_p = _unscaled(clip.skeleton.parents, clip.rotations, clip.translations)
    return np.ascontiguousarray(world_r), world_p


def _unscaled(parents: NDArray[np.int64], rotations: NDArray[np.float64],
              translations: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World rotations ``(F, J, 4)`` (a strided view) and positions ``(F, J, 3)`` of unscaled joints.

    Works component-major, ``(J, 4, F)`` and ``(J, 3, F)``: every quaternion and vector component
    of a joint is one contiguous row, so each arithmetic step is a plain 1-D ufunc call. The
    operations and their order are those of :func:`mocapcompress.rotations.multiply` and
    :func:`~mocapcompress.rotations.rotate`, so the results are the same to the bit.
    """
    F, J = rotations.shape[:2]
    local_r = np.ascontiguousarray(np.asarray(rotations, np.float64).transpose(1, 2, 0))  # (J, 4, F)
    local_t = np.ascontiguousarray(np.asarray(translations, np.float64).transpose(1, 2, 0))  # (J, 3, F)
    world_r = np.empty((J, 4, F))
    world_p = np.empty((J, 3, F))
    for j in range(J):  # J is small (tens); each step is vectorised over all frames
        p = parents[j]
        if p < 0:
            world_r[j] = local_r[j]
            world_p[j] = local_t[j]
            continue
        rot.rotate_rows(world_r[p], local_t[j], out=world_p[j])
        world_p[j] += world_p[p]
        rot.multiply_rows(world_r[p], local_r[j], out=world_r[j])
    # p + rotate(...) and rotate(...) + p are the same sum: IEEE addition commutes exactly.
    # Positions in C order, as before (reductions downstream sum in memory order); the rotations as a
    # view, made C-ordered by world_transforms only, since pose_positions drops them.
    return world_r.transpose(2, 0, 1), np.ascontiguousarray(world_p.transpose(2, 0, 1))


def _scaled(parents: NDArray[np.int64], rotations: NDArray[np.float64], translations: NDArray[np.float64],
            scales: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World 3x3 matrices ``(F, J, 3, 3)`` and positions with scales, so non-uniform scales stay exact."""
    F, J = rotations.shape[:2]
    local = rot.to_matrix(rotations) * scales[:, :, None, :]  # R @ diag(S)
    world = np.empty((F, J, 3, 3))
    world_pos = np.empty((F, J, 3))
    for j in range(J):
        p = parents[j]
        if p < 0:
            world[:, j] = local[:, j]
            world_pos[:, j] = translations[:, j]
        else:
            world[:, j] = world[:, p] @ local[:, j]
            world_pos[:, j] = world_pos[:, p] + np.einsum("fab,fb->fa", world[:, p], translations[:, j])
    return world, world_pos


def _rotation_part(world: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation of each world matrix (polar decomposition): the composed rotations for uniform positive scales."""
    u, _, vt = np.linalg.svd(world)
    polar = u @ vt
    # A reflection (negative scale) has det -1: flip one axis to get a rotation.
    polar[np.linalg.det(polar) < 0] *= -1.0
    return rot.from_matrix(polar)


def pose_positions(
    skeleton: Skeleton,
    rotations: NDArray[np.float64],
    translations: NDArray[np.float64],
    scales: NDArray[np.float64] | None = None,
    *,
    chunk: int | None = CHUNK,
) -> NDArray[np.float64]:
    """World joint positions of poses on ``skeleton``, ``chunk`` frames at a time.

    Parameters
    ----------
    skeleton : Skeleton
    rotations : ndarray, shape (N, J, 4)
        Local unit quaternions, ``xyzw``.
    translations : ndarray, shape (N, J, 3)
    scales : ndarray, shape (N, J, 3), optional
    chunk : int or None
        Frames per block; None for one block.

    Returns
    -------
    ndarray, shape (N, J, 3)
    """
    parents = skeleton.parents
    N = rotations.shape[0]
    step = N if chunk is None else max(1, int(chunk))
    if N <= step:
        if scales is None:
            return _unscaled(parents, rotations, translations)[1]
        return _scaled(parents, rotations, translations, scales)[1]
    out = np.empty((N, skeleton.num_joints, 3))
    for lo in range(0, N, step):
        hi = min(N, lo + step)
        if scales is None:
            out[lo:hi] = _unscaled(parents, rotations[lo:hi], translations[lo:hi])[1]
        else:
            out[lo:hi] = _scaled(parents, rotations[lo:hi], translations[lo:hi], scales[lo:hi])[1]
    return out


def world_positions(clip: Clip, *, chunk: int | None = CHUNK) -> NDArray[np.float64]:
    """World joint positions, shape (F, J, 3); see :func:`world_transforms` and :func:`pose_positions`."""
    return pose_positions(clip.skeleton, clip.rotations, clip.translations, clip.scales, chunk=chunk)


def body_height(clip: Clip, positions: NDArray[np.float64] | None = None) -> float:
    """Largest extent of the first pose's joints (a scale for relative errors).

    Returns 1.0 for a degenerate pose (every joint at one point) so relative
    errors stay defined.
    """
    p = pose_positions(clip.skeleton, clip.rotations[:1], clip.translations[:1],
                       None if clip.scales is None else clip.scales[:1])[0] if positions is None else positions[0]
    extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
    return extent if extent > 0 else 1.0
