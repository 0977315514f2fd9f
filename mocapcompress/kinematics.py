"""Forward kinematics, vectorised over frames (the only loop is over joints)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip

__all__ = ["world_transforms", "world_positions", "body_height"]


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
        return _world_transforms_scaled(clip)
    parents = clip.skeleton.parents
    F, J = clip.num_frames, clip.num_joints
    world_rot = np.empty((F, J, 4))
    world_pos = np.empty((F, J, 3))
    for j in range(J):  # J is small (tens); each step is vectorised over all frames
        p = parents[j]
        if p < 0:
            world_rot[:, j] = clip.rotations[:, j]
            world_pos[:, j] = clip.translations[:, j]
        else:
            world_pos[:, j] = world_pos[:, p] + rot.rotate(world_rot[:, p], clip.translations[:, j])
            world_rot[:, j] = rot.multiply(world_rot[:, p], clip.rotations[:, j])
    return world_rot, world_pos


def _world_transforms_scaled(clip: Clip) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World transforms with scales, through 3x3 matrices so non-uniform scales stay exact.

    The rotation returned is the rotation part of each world matrix (polar
    decomposition), which equals the composed rotations when scales are uniform
    and positive.
    """
    parents = clip.skeleton.parents
    F, J = clip.num_frames, clip.num_joints
    local = rot.to_matrix(clip.rotations) * clip.scales[:, :, None, :]  # R @ diag(S)
    world = np.empty((F, J, 3, 3))
    world_pos = np.empty((F, J, 3))
    for j in range(J):
        p = parents[j]
        if p < 0:
            world[:, j] = local[:, j]
            world_pos[:, j] = clip.translations[:, j]
        else:
            world[:, j] = world[:, p] @ local[:, j]
            world_pos[:, j] = world_pos[:, p] + np.einsum("fab,fb->fa", world[:, p], clip.translations[:, j])
    u, _, vt = np.linalg.svd(world)
    polar = u @ vt
    # A reflection (negative scale) has det -1: flip one axis to get a rotation.
    polar[np.linalg.det(polar) < 0] *= -1.0
    return rot.from_matrix(polar), world_pos


def world_positions(clip: Clip) -> NDArray[np.float64]:
    """World joint positions, shape (F, J, 3); see :func:`world_transforms`."""
    return world_transforms(clip)[1]


def body_height(clip: Clip, positions: NDArray[np.float64] | None = None) -> float:
    """Largest extent of the first pose's joints (a scale for relative errors).

    Returns 1.0 for a degenerate pose (every joint at one point) so relative
    errors stay defined.
    """
    p = world_positions(clip)[0] if positions is None else positions[0]
    extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
    return extent if extent > 0 else 1.0
