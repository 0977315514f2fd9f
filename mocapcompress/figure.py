"""A stick figure for writers that carry a mesh: one bipyramid ("bone shape") per bone.

Formats such as glTF and UsdSkel show nothing of a bare skeleton in most viewers, so
their writers add a small figure rigidly skinned to it: for every joint with a parent,
a bipyramid from the parent's origin to the joint's, bound with weight 1 to the parent
(the bone turns with the parent's rotation). A bone is 6 vertices and 8 triangles::

    tip a (at the parent), a square ring of 4 at 20 % of the length, tip b (at the joint)

The geometry lives here; a writer only encodes it (accessors, USD attributes) and
decides what to do with a skeleton that has no bone long enough.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoneStyle", "FigureMesh", "bone_figure", "octahedron", "skeleton_extent"]

_RING_AT = 0.2  # of the bone length, from the parent

# One bone with vertices (tip a, ring 0..3, tip b), counter-clockwise seen from outside
# (glTF front faces; UsdGeom's default right-handed orientation).
_TRIANGLES_RING_BETWEEN = np.array(
    [[0, 2, 1], [0, 3, 2], [0, 4, 3], [0, 1, 4], [5, 1, 2], [5, 2, 3], [5, 3, 4], [5, 4, 1]], np.int64
)
# The same with vertices (tip a, tip b, ring 0..3): _TIPS_FIRST[k] is where vertex k moves.
_TIPS_FIRST = np.array([0, 2, 3, 4, 5, 1], np.int64)
_TRIANGLES_TIPS_FIRST = _TIPS_FIRST[_TRIANGLES_RING_BETWEEN]


class BoneStyle(enum.Enum):
    """How a bone is drawn.

    The two styles are the figures the glTF and USD writers have always drawn; each is
    pinned byte for byte by files already written (``tests/golden/outputs.tsv``), so
    they stay apart, down to the order of their floating-point operations, until a
    change re-records those files on purpose.

    SLIM
        Ring radius 8 % of the bone length; vertices (tip a, tip b, ring 0..3); the ring's
        first corner along ``bone x X`` (``bone x Y`` for a bone within ~25 degrees of X).
        Computed bone by bone.
    WIDE
        Ring radius 10 %; vertices (tip a, ring 0..3, tip b); the first corner along
        ``bone x A``, A the world axis least aligned with the bone. Computed for all
        bones at once.

    In both the second corner is along ``bone x first``, then the opposites of the two.
    """

    SLIM = "slim"
    WIDE = "wide"

    @property
    def radius(self) -> float:
        """Ring radius, as a fraction of the bone length."""
        return 0.08 if self is BoneStyle.SLIM else 0.1

    @property
    def triangles(self) -> NDArray[np.int64]:
        """The 8 triangles of one bone, ``(8, 3)`` indices into its 6 vertices."""
        return _TRIANGLES_TIPS_FIRST if self is BoneStyle.SLIM else _TRIANGLES_RING_BETWEEN

    def layout(self, tip_a: NDArray[np.float64], tip_b: NDArray[np.float64],
               ring: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
        """The 6 vertices of a bone in this style's order."""
        return [tip_a, tip_b, *ring] if self is BoneStyle.SLIM else [tip_a, *ring, tip_b]


@dataclass(frozen=True, eq=False)
class FigureMesh:
    """A figure in the bind pose.

    Attributes
    ----------
    points : ndarray, shape (V, 3)
        Vertex positions, in the space and unit of the joint positions it was built from.
    joints : ndarray of int, shape (V,)
        The one joint each vertex is bound to (weight 1).
    triangles : ndarray of int, shape (T, 3)
        Vertex indices, counter-clockwise seen from outside.
    """

    points: NDArray[np.float64]
    joints: NDArray[np.int64]
    triangles: NDArray[np.int64]

    def __len__(self) -> int:
        """The number of vertices (0 for a figure with no bone)."""
        return len(self.points)


def skeleton_extent(positions: NDArray[np.float64]) -> float:
    """The largest side of the joints' bounding box (0 for a single joint).

    Parameters
    ----------
    positions : ndarray, shape (J, 3)
    """
    return float(np.max(positions.max(axis=0) - positions.min(axis=0))) if len(positions) > 1 else 0.0


def bone_figure(
    parents: NDArray[np.int64], positions: NDArray[np.float64], style: BoneStyle, min_length: float
) -> FigureMesh:
    """A bone shape for every joint whose parent is at least ``min_length`` away.

    Parameters
    ----------
    parents : ndarray of int, shape (J,)
        Parent of every joint, -1 for a root.
    positions : ndarray, shape (J, 3)
        Bind-pose position of every joint.
    style : BoneStyle
    min_length : float
        Shortest bone drawn, in the unit of ``positions``.

    Returns
    -------
    FigureMesh
        6 vertices and 8 triangles a bone, in the order of the joints; empty (no
        vertex) when no bone is long enough.
    """
    child = np.nonzero(parents >= 0)[0]
    owner = parents[child].astype(np.int64)
    a, b = positions[owner], positions[child]
    build = _slim if style is BoneStyle.SLIM else _wide
    keep, ring = build(a, b, min_length)
    a, b, owner = a[keep], b[keep], owner[keep]
    per_bone = np.stack(style.layout(a, b, ring), axis=1)  # (B, 6, 3)
    triangles = style.triangles[None] + 6 * np.arange(len(a), dtype=np.int64)[:, None, None]
    return FigureMesh(per_bone.reshape(-1, 3), np.repeat(owner, 6), triangles.reshape(-1, 3))


def _slim(
    a: NDArray[np.float64], b: NDArray[np.float64], min_length: float
) -> tuple[NDArray[np.bool_], list[NDArray[np.float64]]]:
    """Which bones are kept and their ring corners (4 arrays ``(B_kept, 3)``), bone by bone.

    One bone at a time with 1-D norms (a BLAS dot product, which rounds differently
    from a row-wise sum), exactly as the SLIM figure was always computed.
    """
    keep = np.zeros(len(a), bool)
    corners: list[list[NDArray[np.float64]]] = [[], [], [], []]
    for i in range(len(a)):
        length = float(np.linalg.norm(b[i] - a[i]))
        if length < min_length:
            continue
        keep[i] = True
        d = (b[i] - a[i]) / length
        side = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(d, side)
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        r = BoneStyle.SLIM.radius * length
        c = a[i] + _RING_AT * length * d
        for k, corner in enumerate((c + r * u, c + r * v, c - r * u, c - r * v)):
            corners[k].append(corner)
    return keep, [np.array(c, np.float64).reshape(-1, 3) for c in corners]


def _wide(
    a: NDArray[np.float64], b: NDArray[np.float64], min_length: float
) -> tuple[NDArray[np.bool_], list[NDArray[np.float64]]]:
    """Which bones are kept and their ring corners (4 arrays ``(B_kept, 3)``), all bones at once."""
    d = b - a
    length = np.linalg.norm(d, axis=1)
    keep = length >= min_length
    a, d, length = a[keep], d[keep], length[keep]
    axis = d / length[:, None]
    side = np.eye(3)[np.argmin(np.abs(axis), axis=1)]
    u = np.cross(axis, side)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axis, u)
    r = (BoneStyle.WIDE.radius * length)[:, None]
    c = a + _RING_AT * d
    return keep, [c + r * u, c + r * v, c - r * u, c - r * v]


def octahedron(centre: NDArray[np.float64], size: float, joint: int, style: BoneStyle) -> FigureMesh:
    """A regular octahedron bound to ``joint``: a marker for a figure with no bone.

    Laid out as one bone of ``style`` from ``centre - size Z`` to ``centre + size Z``
    whose ring, in the plane of ``centre``, has its corners at +X, +Y, -X, -Y.

    Parameters
    ----------
    centre : ndarray, shape (3,)
    size : float
        Distance from the centre to every vertex.
    joint : int
    style : BoneStyle
    """
    e = np.eye(3) * size
    ring = [centre + e[0], centre + e[1], centre - e[0], centre - e[1]]
    points = np.array(style.layout(centre - e[2], centre + e[2], ring), np.float64)
    return FigureMesh(points, np.full(6, joint, np.int64), style.triangles.copy())
