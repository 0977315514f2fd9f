"""Motion curves: the scalar time series the saliency method looks at.

A clip becomes a matrix ``(F, C)`` of curves: the three Euler angles of every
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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import rotations as rot
from ..model import Clip

__all__ = ["MotionCurves", "motion_curves", "joint_orders", "DEFAULT_ORDER"]

# BVH's most common layout (Zrotation Yrotation Xrotation, the CMU/MotionBuilder one).
DEFAULT_ORDER = "ZYX"

# Curves whose peak-to-peak range is below this are constant: no salient frame.
_ANGLE_EPS = 1e-6  # degrees
_TRANSLATION_EPS = 1e-9  # relative to the curve's magnitude


@dataclass(frozen=True)
class MotionCurves:
    """Curves of one clip, column by column.

    Attributes
    ----------
    values : ndarray, shape (F, C)
        Degrees for angles, scene units for translations.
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
        return self.values.shape[1]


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


def joint_orders(clip: Clip, default_order: str = DEFAULT_ORDER) -> list[str]:
    """Intrinsic Euler order of every joint, as upper-case letters (``"ZYX"``).

    A joint with fewer than three rotation channels gets its channel axes first,
    then the missing axes in x, y, z order; a joint with no known layout gets
    ``default_order``.
    """
    default_order = default_order.upper()
    if sorted(default_order) != ["X", "Y", "Z"]:
        raise ValueError(f"euler order must be a permutation of XYZ, got {default_order!r}")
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


def _animated(values: NDArray[np.float64], eps: NDArray[np.float64] | float) -> NDArray[np.bool_]:
    return np.ptp(values, axis=0) > eps


def motion_curves(
    clip: Clip,
    default_order: str = DEFAULT_ORDER,
    root_translation: bool = True,
) -> MotionCurves:
    """The non-constant motion curves of ``clip``.

    Parameters
    ----------
    clip : Clip
    default_order : str
        Euler order for joints whose source has no rotation channels.
    root_translation : bool
        Whether the root joints' translation curves count.

    Returns
    -------
    MotionCurves
        ``values`` has shape (F, C); C can be 0 for a motionless clip.
    """
    sk = clip.skeleton
    F = clip.num_frames
    orders = joint_orders(clip, default_order)
    animated_joints = np.nonzero(~sk.is_end)[0]
    blocks: list[NDArray[np.float64]] = []
    joints: list[NDArray[np.int64]] = []
    labels: list[str] = []
    # One scipy call per distinct order (a handful), not per joint.
    for order in sorted({orders[j] for j in animated_joints}):
        js = np.array([j for j in animated_joints if orders[j] == order], dtype=np.int64)
        angles = rot.to_euler(clip.rotations[:, js], order, degrees=True, axis=0)  # (F, n, 3)
        values = angles.reshape(F, -1)
        keep = _animated(values, _ANGLE_EPS)
        owner = np.repeat(js, 3)
        names = [f"{sk.names[j]}.{a}rot" for j in js for a in order]
        blocks.append(values[:, keep])
        joints.append(owner[keep])
        labels += [n for n, k in zip(names, keep) if k]
    if root_translation:
        roots = np.nonzero(sk.parents < 0)[0]
        values = clip.translations[:, roots].reshape(F, -1)
        scale = 1.0 + np.abs(values).max(axis=0) if F else 1.0
        keep = _animated(values, _TRANSLATION_EPS * scale)
        owner = np.repeat(roots, 3)
        names = [f"{sk.names[j]}.{a}pos" for j in roots for a in "XYZ"]
        blocks.append(values[:, keep])
        joints.append(owner[keep])
        labels += [n for n, k in zip(names, keep) if k]
    if blocks:
        values = np.concatenate(blocks, axis=1)
        owners = np.concatenate(joints)
    else:
        values, owners = np.zeros((F, 0)), np.zeros(0, np.int64)
    return MotionCurves(values=values, joints=owners, labels=tuple(labels))
