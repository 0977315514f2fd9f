"""The figure mesh: one small bipyramid ("bone shape") per bone, rigidly skinned to its joint.

The mesh exists so that any viewer shows the motion; it is kept tiny (20
bytes a vertex, 6 vertices and 8 triangles a bone) so that it does not eat the
file-size gain of the key-frame compression.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["figure_mesh"]

# A bipyramid along +z from 0 to 1: a tip, a square ring at 20 % of the length, the far tip.
_RING_AT = 0.2
_RING_RADIUS = 0.08  # of the bone length
_TRIANGLES = np.array(
    # Counter-clockwise seen from outside (glTF front faces).
    [[0, 3, 2], [0, 4, 3], [0, 5, 4], [0, 2, 5], [1, 2, 3], [1, 3, 4], [1, 4, 5], [1, 5, 2]],
    dtype=np.int64,
)


def _frame(d: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two unit vectors perpendicular to unit ``d (3,)`` and to each other, right-handed with ``d``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(d, u)


def figure_mesh(
    parents: NDArray[np.int64], positions: NDArray[np.float64], min_length: float
) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.int64]]:
    """Bone shapes of a skeleton in its bind pose.

    Every joint with a parent gets a bipyramid from the parent's origin to its
    own, skinned to the parent (the bone turns with the parent's rotation).
    Bones shorter than ``min_length`` are skipped; a skeleton with no bone long
    enough gets one small octahedron at the first root so the mesh is never empty.

    Parameters
    ----------
    parents : ndarray of int, shape (J,)
    positions : ndarray, shape (J, 3)
        Bind-pose world position of every joint (metres).
    min_length : float
        Shortest bone drawn, in the units of ``positions``.

    Returns
    -------
    vertices : ndarray of float32, shape (V, 3)
    joints : ndarray of int, shape (V,)
        The one joint each vertex is bound to (weight 1).
    triangles : ndarray of int, shape (T, 3)
    """
    verts: list[NDArray[np.float64]] = []
    owners: list[int] = []
    tris: list[NDArray[np.int64]] = []
    for j, p in enumerate(parents):
        if p < 0:
            continue
        a, b = positions[p], positions[j]
        length = float(np.linalg.norm(b - a))
        if length < min_length:
            continue
        d = (b - a) / length
        u, v = _frame(d)
        r = _RING_RADIUS * length
        c = a + _RING_AT * length * d
        ring = [c + r * u, c + r * v, c - r * u, c - r * v]
        tris.append(_TRIANGLES + len(verts))
        verts.extend([a, b, *ring])
        owners.extend([int(p)] * 6)
    if not verts:
        # Degenerate skeleton (one joint, or every bone of zero length): an octahedron at the root.
        root = int(np.nonzero(parents < 0)[0][0])
        size = max(min_length, 0.05)
        c = positions[root]
        e = np.eye(3) * size
        verts = [c - e[2], c + e[2], c + e[0], c + e[1], c - e[0], c - e[1]]
        owners = [root] * 6
        tris = [_TRIANGLES]
    return (
        np.asarray(verts, np.float32),
        np.asarray(owners, np.int64),
        np.concatenate(tris).astype(np.int64),
    )
