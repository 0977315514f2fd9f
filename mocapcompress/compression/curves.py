"""Motion curves: the scalar time series the saliency method looks at.

A clip becomes a matrix ``(C, F)`` of curves: the three Euler angles of every
joint in the joint's own rotation order (unwrapped, so no curve jumps by 360
degrees), plus the root translation. Constant curves carry no information and
are dropped.

The Euler order of a joint comes from the source's channel layout, stored by
readers as ``metadata["<format>:channels"]`` (one tuple of channel names per
joint, e.g. ``("Xposition", "Yposition", "Zposition", "Zrotation",
"Yrotation", "Xrotation")``, empty for end sites). Sources without channels
(USD, glTF) use ``default_order``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress.model import Clip

__all__ = ["MotionCurves", "motion_curves", "curve_blocks", "euler_curves", "joint_orders", "DEFAULT_ORDER"]

# BVH's most common layout (Zrotation Yrotation Xrotation, the CMU/MotionBuilder one).
DEFAULT_ORDER = "ZYX"

# Curves whose peak-to-peak range is below this are constant: no salient frame.
_ANGLE_EPS = 1e-6  # degrees
_TRANSLATION_EPS = 1e-9  # relative to the curve's magnitude


@dataclass(frozen=True)
class MotionCurves:
    """Curves of one clip (or of a block of its joints), one curve per row.

    Attributes
    ----------
    values : ndarray, shape (C, F)
        Degrees for angles, scene units for translations. Rows are contiguous
        in memory so filters along time run along memory.
    joints : ndarray of int, shape (C,)
        The joint each curve belongs to.
    labels : tuple of str, length C
        ``"<joint>.<axis>rot"`` or ``"<joint>.<axis>pos"``, for messages and docs.
    """

    values: NDArray[np.float64]
    joints: NDArray[np.int64]
    labels: tuple[str, ...]

    @property
    def num_curves(self) -> int:
        return self.values.shape[0]


def _channel_layout(metadata: Mapping[str, Any], num_joints: int) -> Sequence[Sequence[str]] | None:
    """The per-joint channel names from ``"<format>:channels"`` metadata, BVH's first."""
    keys = sorted(k for k in metadata if k.endswith(":channels"))
    keys.sort(key=lambda k: k != "bvh:channels")
    for key in keys:
        layout = metadata[key]
        if isinstance(layout, (list, tuple)) and len(layout) == num_joints:
            return layout
    return None


def _axis_of(channel: str, kind: str) -> str | None:
    """``"Zrotation"`` -> ``"Z"`` for kind ``"rotation"``; also the Acclaim ``"rz"``/``"tx"`` forms."""
    c = str(channel).strip().lower()
    if c.endswith(kind) and len(c) == len(kind) + 1 and c[0] in "xyz":
        return c[0].upper()
    short = {"rotation": "r", "position": "t"}[kind]
    if len(c) == 2 and c[0] == short and c[1] in "xyz":
        return c[1].upper()
    return None


def _checked_order(order: str) -> str:
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"metadata['euler_orders'] entries must be intrinsic orders like 'ZYX', got {order!r}")
    return order


def joint_orders(clip: Clip, default_order: str = DEFAULT_ORDER) -> list[str]:
    """Intrinsic Euler order of every joint, as upper-case letters (``"ZYX"``).

    ``default_order`` follows :mod:`mocapcompress.rotations`: upper case is
    intrinsic, lower case extrinsic (``"xyz"`` is read as ``"ZYX"``).

    ``metadata["euler_orders"]`` (one intrinsic order per joint), when a
    reader sets it, wins over channel names.
    A joint with fewer than three rotation channels gets its channel axes first,
    then the missing axes in x, y, z order; a joint with no known layout gets
    ``default_order``.
    """
    given = default_order
    # Lower case is extrinsic (scipy's convention, as in rotations.py): the same
    # three angles as the intrinsic order read backwards.
    default_order = given[::-1].upper() if given.islower() else given
    if sorted(default_order) != ["X", "Y", "Z"]:
        raise ValueError(f"euler order must be a permutation of XYZ (upper case: intrinsic), got {given!r}")
    explicit = clip.metadata.get("euler_orders")
    if isinstance(explicit, (list, tuple)) and len(explicit) == clip.num_joints:
        # A reader that knows each joint's own order says so directly (ASF/AMC:
        # fixed-axis "rx ry rz" is intrinsic ZYX, which channel names alone would misread).
        return [_checked_order(str(o)) for o in explicit]
    layout = _channel_layout(clip.metadata, clip.num_joints)
    orders = []
    for j in range(clip.num_joints):
        axes = [] if layout is None else [a for a in (_axis_of(c, "rotation") for c in layout[j]) if a]
        if not axes:
            orders.append(default_order)
            continue
        axes = list(dict.fromkeys(axes))  # a repeated axis cannot be an Euler order
        orders.append("".join(axes + [a for a in "XYZ" if a not in axes]))
    return orders


def _wrap_free(angles: NDArray[np.float64]) -> NDArray[np.float64]:
    """Remove 2*pi jumps between neighbouring samples along the last axis (rows ``(..., F)``)."""
    d = np.diff(angles, axis=-1)
    turns = np.round(d / (2.0 * np.pi))
    if not turns.any():
        return angles
    out = angles.copy()
    out[..., 1:] -= 2.0 * np.pi * np.cumsum(turns, axis=-1)
    return out


def euler_curves(q: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Intrinsic Euler angles of quaternions, as unwrapped curves in degrees.

    Parameters
    ----------
    q : ndarray, shape (F, n, 4)
        ``xyzw`` quaternions of ``n`` joints.
    order : str
        Upper-case intrinsic Tait-Bryan order (``"ZYX"``: ``R = Rz(a) Ry(b) Rx(c)``),
        the convention of :func:`mocapcompress.rotations.from_euler`.

    Returns
    -------
    ndarray, shape (3 n, F)
        Rows ``a, b, c`` of joint 0, then joint 1, ...; the middle angle lies
        within +-90 degrees, the outer two are continuous in time.

    Notes
    -----
    Closed form from the rotation matrix (:func:`_euler_radians`), then unwrapped.
    """
    angles = _euler_radians(q, order).reshape(-1, q.shape[0])  # (3n, F)
    return np.degrees(_wrap_free(angles))


def _euler_radians(q: NDArray[np.float64], order: str, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """The Euler angles of :func:`euler_curves` before unwrapping, radians, shape ``(n, 3, F)`` (into ``out``
    when given: no stacked copy).

    On (n, F) rows so the work runs along memory: for axes ``i, j, k`` with ``s = +1`` for a
    cyclic order, ``b = asin(s R[i,k])``, ``a = atan2(-s R[j,k], R[k,k])``,
    ``c = atan2(-s R[i,j], R[i,i])``. At gimbal lock (``|b| = 90``) only ``a +- c`` is defined;
    the split there is arbitrary but exact. Every value is one frame's: blocks of frames give
    the same numbers.
    """
    i, j, k = ("XYZ".index(a) for a in order)
    s = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    x, y, z, w = (np.ascontiguousarray(q[..., c].T) for c in range(4))  # (n, F) each

    def m(r: int, c: int) -> NDArray[np.float64]:
        # Entry (r, c) of the rotation matrix of a unit quaternion.
        v = (x, y, z)
        if r == c:
            a, b = v[(r + 1) % 3], v[(r + 2) % 3]
            return 1.0 - 2.0 * (a * a + b * b)
        sign = 1.0 if (c - r) % 3 == 1 else -1.0
        t = v[3 - r - c]
        return 2.0 * (v[r] * v[c] - sign * t * w)

    if out is None:
        out = np.empty((x.shape[0], 3, x.shape[1]))
    np.arcsin(np.clip(s * m(i, k), -1.0, 1.0), out=out[:, 1])
    np.arctan2(-s * m(j, k), m(k, k), out=out[:, 0])
    np.arctan2(-s * m(i, j), m(i, i), out=out[:, 2])
    return out


#: Frames per block of the Euler angles in curve_blocks: a block's rows stay in cache.
_EULER_FRAMES = 8192
#: Numbers per group of joints whose Euler angles curve_blocks computes together (32 MB).
_GROUP_VALUES = 1 << 22


def _grouped_radians(rotations: NDArray[np.float64], js: NDArray[np.int64], order: str) -> NDArray[np.float64]:
    """:func:`_euler_radians` of joints ``js`` of ``rotations`` ``(F, J, 4)``, shape ``(n, 3, F)``, a block
    of frames at a time: each block's gather reads a few contiguous joints per frame, where one
    joint's curves over the whole clip read a strided column of every frame."""
    F = rotations.shape[0]
    out = np.empty((js.size, 3, F))
    # Consecutive joints (the usual case) are read through a view of the block: no gathered copy first.
    joints: slice | NDArray[np.int64] = slice(js[0], js[-1] + 1) if js.size and js[-1] - js[0] == js.size - 1 else js
    for lo in range(0, F, _EULER_FRAMES):
        hi = min(F, lo + _EULER_FRAMES)
        _euler_radians(rotations[lo:hi, joints], order, out=out[:, :, lo:hi])
    return out


def _animated(values: NDArray[np.float64], eps: NDArray[np.float64] | float) -> NDArray[np.bool_]:
    return np.ptp(values, axis=-1) > eps


def curve_blocks(
    clip: Clip,
    default_order: str = DEFAULT_ORDER,
    root_translation: bool = True,
    block_values: int = 1 << 18,
) -> Iterator[MotionCurves]:
    """The non-constant motion curves of ``clip``, a few joints at a time.

    Blocks hold about ``block_values`` numbers, so the temporaries of the
    saliency filters stay in cache however long the clip is (the per-frame
    cost stays flat from a thousand frames to a hundred thousand).

    Parameters
    ----------
    clip : Clip
    default_order : str
        Euler order for joints whose source has no rotation channels.
    root_translation : bool
        Whether the root joints' translation curves count.
    block_values : int
        Target size of a block, in numbers.

    Yields
    ------
    MotionCurves
        Blocks with at least one curve.
    """
    sk = clip.skeleton
    F = clip.num_frames
    orders = joint_orders(clip, default_order)
    animated = np.nonzero(~sk.is_end)[0]
    per_block = max(1, block_values // (3 * F))
    # The angles are computed for a group of blocks at once, frame block by frame block (the same
    # numbers as euler_curves of each block), and unwrapped block by block.
    per_group = per_block * max(1, _GROUP_VALUES // (3 * F * per_block))
    for order in sorted({orders[j] for j in animated}):
        js_all = np.array([j for j in animated if orders[j] == order], dtype=np.int64)
        for g0 in range(0, js_all.size, per_group):
            group = js_all[g0 : g0 + per_group]
            yield from _order_blocks(clip, group, order, per_block, _grouped_radians(clip.rotations, group, order))
    if root_translation:
        roots = np.nonzero(sk.parents < 0)[0]
        values = np.ascontiguousarray(clip.translations[:, roots].reshape(F, -1).T)
        scale = 1.0 + np.abs(values).max(axis=-1)
        keep = _animated(values, _TRANSLATION_EPS * scale)
        if keep.any():
            names = [f"{sk.names[j]}.{a}pos" for j in roots for a in "XYZ"]
            yield MotionCurves(values[keep], np.repeat(roots, 3)[keep],
                               tuple(n for n, k in zip(names, keep, strict=True) if k))


def _order_blocks(clip: Clip, group: NDArray[np.int64], order: str, per_block: int,
                  radians: NDArray[np.float64]) -> Iterator[MotionCurves]:
    """The blocks of ``per_block`` joints of ``group`` (all of Euler ``order``), from their angles
    ``radians`` ``(n, 3, F)`` (:func:`_euler_radians`): unwrapped, in degrees, constant curves dropped."""
    names_of = clip.skeleton.names
    for lo in range(0, group.size, per_block):
        js = group[lo : lo + per_block]
        values = np.degrees(_wrap_free(radians[lo : lo + per_block].reshape(-1, clip.num_frames)))
        keep = _animated(values, _ANGLE_EPS)
        if keep.any():
            names = [f"{names_of[j]}.{a}rot" for j in js for a in order]
            yield MotionCurves(values if keep.all() else values[keep], np.repeat(js, 3)[keep],
                               tuple(n for n, k in zip(names, keep, strict=True) if k))


def motion_curves(
    clip: Clip,
    default_order: str = DEFAULT_ORDER,
    root_translation: bool = True,
) -> MotionCurves:
    """All non-constant motion curves of ``clip`` in one block; see :func:`curve_blocks`.

    Returns
    -------
    MotionCurves
        ``values`` has shape (C, F); C can be 0 for a motionless clip.
    """
    blocks = list(curve_blocks(clip, default_order, root_translation, block_values=1 << 62))
    if not blocks:
        return MotionCurves(np.zeros((0, clip.num_frames)), np.zeros(0, np.int64), ())
    return MotionCurves(
        np.concatenate([b.values for b in blocks]),
        np.concatenate([b.joints for b in blocks]),
        tuple(n for b in blocks for n in b.labels),
    )
