"""A simple figure mesh: one octahedral bone between every joint and its parent.

Each bone is rigidly bound to its parent joint (one influence, weight 1), so
the figure follows the skeleton in any UsdSkel-aware viewer. Points are in
skeleton space at the bind pose; the geomBindTransform is the identity.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["figure_mesh"]

# Octahedron around the segment a -> b: tip a (0), a ring of 4 at 20% (1-4), tip b (5).
_TRIANGLES = np.array(
    [[0, 2, 1], [0, 3, 2], [0, 4, 3], [0, 1, 4], [5, 1, 2], [5, 2, 3], [5, 3, 4], [5, 4, 1]], np.int32
)
_RING_AT = 0.2
_WIDTH = 0.1  # ring half-width as a fraction of the bone length


def figure_mesh(
    positions: NDArray[np.float64], parents: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]] | None:
    """Bones for every joint with a parent at a distinct position.

    Parameters
    ----------
    positions : ndarray, shape (J, 3)
        World (skeleton-space) rest positions.
    parents : ndarray, shape (J,)

    Returns
    -------
    (points (6B, 3), triangles (8B, 3), joint_indices (6B,)) or None
        None when no bone has a length (a single joint, or all at one point).
    """
    child = np.nonzero(parents >= 0)[0]
    if child.size == 0:
        return None
    a = positions[parents[child]]
    b = positions[child]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    extent = float(np.max(np.ptp(positions, axis=0)))
    ok = length > 1e-6 * max(extent, 1e-12)
    if not np.any(ok):
        return None
    a, b, d, length, owner = a[ok], b[ok], d[ok], length[ok], parents[child][ok]
    axis = d / length[:, None]
    # A perpendicular: cross with the world axis least aligned with the bone.
    helper = np.eye(3)[np.argmin(np.abs(axis), axis=1)]
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axis, u)
    w = (_WIDTH * length)[:, None]
    ring = a + _RING_AT * d
    pts = np.stack([a, ring + w * u, ring + w * v, ring - w * u, ring - w * v, b], axis=1)  # (B, 6, 3)
    B = pts.shape[0]
    tris = (_TRIANGLES[None] + 6 * np.arange(B, dtype=np.int32)[:, None, None]).reshape(-1, 3)
    joints = np.repeat(owner.astype(np.int32), 6)
    return pts.reshape(-1, 3), tris, joints
