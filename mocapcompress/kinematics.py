"""Forward kinematics, vectorised over frames (the only loop is over joints), chunked over long clips."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, Skeleton
from mocapcompress.scratch import Scratch

__all__ = ["world_transforms", "world_positions", "pose_positions", "forward_rows", "body_height", "CHUNK"]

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
    world_r, world_p = _unscaled(clip.skeleton.parents, clip.rotations, clip.translations, True)
    assert world_r is not None
    return np.ascontiguousarray(world_r), world_p


def _unscaled(parents: NDArray[np.int64], rotations: NDArray[np.float64], translations: NDArray[np.float64],
              leaf_rotations: bool = False, *, scratch: Scratch | None = None,
              out: NDArray[np.float64] | None = None,
              ) -> tuple[NDArray[np.float64] | None, NDArray[np.float64]]:
    """World rotations ``(F, J, 4)`` (a strided view) and positions ``(F, J, 3)`` of unscaled joints.

    Works component-major (:func:`forward_rows`). Without ``leaf_rotations`` only the positions are
    wanted: the rotations are None, and the world rotation of a joint without children, which no
    position depends on, is not computed. With ``scratch`` (:func:`pose_positions`' blocks) the
    arrays, the positions returned included, are taken from it and overwritten by the next block;
    ``out`` ``(F, J, 3)`` receives the positions instead (the block's rows of the caller's result:
    no copy from a scratch array).
    """
    F, J = rotations.shape[:2]
    work = Scratch() if scratch is None else scratch
    local_r = work.get("local_r", (J, 4, F))
    np.copyto(local_r, np.asarray(rotations, np.float64).transpose(1, 2, 0))  # (J, 4, F)
    translations = np.asarray(translations, np.float64)
    # Joints whose translation is one value throughout (every joint below a BVH root: its offset) are that
    # value broadcast, not a transposed (3, F) copy: the same numbers in every operation.
    flat = translations.reshape(F, J * 3)
    still = (flat == flat[:1]).all(axis=0).reshape(J, 3).all(axis=1)  # rows compared: 10x faster than axis=(0, 2)
    moving = np.flatnonzero(~still)
    local_t = np.ascontiguousarray(translations[:, moving].transpose(1, 2, 0))  # (moving, 3, F)
    row_of = np.full(J, -1)
    row_of[moving] = np.arange(moving.size)
    first = translations[0] if F else np.zeros((J, 3))  # (flat == flat[:1]) is all True for no frames

    def translation_of(j: int) -> NDArray[np.float64]:
        return local_t[row_of[j]] if row_of[j] >= 0 else first[j][:, None]

    world_r, world_p = forward_rows(parents, local_r.__getitem__, translation_of, F, leaf_rotations=leaf_rotations,
                                    out=(work.get("world_r", (J, 4, F)), work.get("world_p", (J, 3, F))))
    # Positions in C order, as before (reductions downstream sum in memory order); the rotations as a
    # view, made C-ordered by world_transforms only, since pose_positions drops them.
    positions = work.get("positions", (F, J, 3)) if out is None else out
    for j in range(J):  # joint by joint: a third faster than one strided transpose of the whole array
        positions[:, j] = world_p[j].T
    return (world_r.transpose(2, 0, 1) if leaf_rotations else None), positions


def forward_rows(parents: NDArray[np.int64], rotation_of: Callable[[int], NDArray[np.float64]],
                 translation_of: Callable[[int], NDArray[np.float64]], num: int, *,
                 leaf_rotations: bool = True,
                 out: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Forward kinematics on component rows: world rotations ``(J, 4, N)`` and positions ``(J, 3, N)``.

    Parameters
    ----------
    parents : ndarray of int, shape (J,)
        Topological order, ``-1`` for roots.
    rotation_of : callable
        ``rotation_of(j)``: joint ``j``'s local rotations as rows ``(4, N)``, each row contiguous
        (:func:`mocapcompress.rotations.to_rows`); asked once per joint, in joint order, so a caller
        may make them on demand (:class:`~mocapcompress.rotations.JointSlerp`).
    translation_of : callable
        ``translation_of(j)``: its local translations ``(3, N)``, or ``(3, 1)`` for one value throughout.
    num : int
        Frames, ``N``.
    leaf_rotations : bool
        False: joints without children get no world rotation (left unset, and ``rotation_of`` is not
        asked for them), since no position depends on it.
    out : (ndarray, ndarray), optional
        Arrays ``(J, 4, N)`` and ``(J, 3, N)`` to fill and return (a caller's reused scratch).

    Notes
    -----
    Every quaternion and vector component of a joint is one contiguous row, so each arithmetic step
    is a plain 1-D ufunc call. The operations and their order are those of
    :func:`mocapcompress.rotations.multiply` and :func:`~mocapcompress.rotations.rotate`, so the
    results are the same to the bit whatever the layout the inputs came from.
    """
    J = parents.size
    world_r, world_p = (np.empty((J, 4, num)), np.empty((J, 3, num))) if out is None else out
    parent = np.zeros(J, bool)
    parent[parents[parents >= 0]] = True
    for j in range(J):  # J is small (tens); each step is vectorised over all frames
        p = parents[j]
        wanted = leaf_rotations or parent[j]
        if p < 0:
            world_p[j] = translation_of(j)
            if wanted:
                world_r[j] = rotation_of(j)
            continue
        rot.rotate_rows(world_r[p], translation_of(j), out=world_p[j])
        world_p[j] += world_p[p]  # p + rotate(...) and rotate(...) + p: IEEE addition commutes exactly
        if wanted:
            rot.multiply_rows(world_r[p], rotation_of(j), out=world_r[j])
    return world_r, world_p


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
    scratch = Scratch()  # the blocks share their rows: fresh pages only for the first
    for lo in range(0, N, step):
        hi = min(N, lo + step)
        if scales is None:
            _unscaled(parents, rotations[lo:hi], translations[lo:hi], scratch=scratch, out=out[lo:hi])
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
