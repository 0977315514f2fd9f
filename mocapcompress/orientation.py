"""Up axes: which way a clip's world is up, and turning a clip to another up axis.

A reader reports its source's up axis in ``metadata["up_axis"]`` (``"Y"`` or
``"Z"``) and where that came from in ``metadata["up_axis:source"]``
(``"file"`` when the format declares it, ``"format"`` when the format fixes it,
``"user"`` for a reader option, ``"guess"``). A clip without the entry is
Y-up. A writer whose format is up along one axis by definition (glTF: +Y)
declares it on its :class:`~mocapcompress.host.hookspecs.Writer`, and the host
turns the clip with :func:`reorient` before the writer sees it.

Turning is done on the root joints only: every root's rotation, translation
(and their tangents), rest rotation and rest offset are rotated by one
quaternion. The joints below keep their local values, so the motion means the
same; only the world it stands in turns.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip, Skeleton

__all__ = ["UP_AXES", "up_axis_of", "turn_between", "reorient", "reorient_skeleton"]

#: The up axes a clip may declare.
UP_AXES = ("Y", "Z")

_HALF = np.sqrt(0.5)
#: The quaternion (xyzw) taking a world whose up is the first axis to one whose up is the second: a quarter
#: turn about X, the axis both conventions share. Z-up -> Y-up maps (x, y, z) to (x, z, -y), as Blender's and
#: Maya's glTF exporters do, so a figure facing -Y in a Z-up scene faces +Z in glTF.
_TURNS = {
    ("Z", "Y"): np.array([-_HALF, 0.0, 0.0, _HALF]),
    ("Y", "Z"): np.array([_HALF, 0.0, 0.0, _HALF]),
}

C = TypeVar("C", Clip, KeyframedClip)


def up_axis_of(clip: Clip | KeyframedClip) -> str:
    """The clip's up axis: ``metadata["up_axis"]`` upper-cased, ``"Y"`` when absent.

    Raises
    ------
    ValueError
        When the metadata names an axis other than Y or Z.
    """
    axis = str(clip.metadata.get("up_axis", "Y")).upper()
    if axis not in UP_AXES:
        raise ValueError(f"up axis {clip.metadata.get('up_axis')!r} is not one of {', '.join(UP_AXES)}")
    return axis


def turn_between(source: str, target: str) -> NDArray[np.float64] | None:
    """The quaternion (xyzw, shape (4,)) turning a ``source``-up world into a ``target``-up one; None if equal."""
    source, target = source.upper(), target.upper()
    for axis in (source, target):
        if axis not in UP_AXES:
            raise ValueError(f"up axis {axis!r} is not one of {', '.join(UP_AXES)}")
    return None if source == target else _TURNS[(source, target)].copy()


def reorient_skeleton(skeleton: Skeleton, turn: NDArray[np.float64]) -> Skeleton:
    """``skeleton`` with every root's rest offset and rest rotation turned by ``turn`` (xyzw, shape (4,))."""
    roots = skeleton.parents < 0
    offsets = np.array(skeleton.offsets)
    rest = np.array(skeleton.rest_rotations)
    offsets[roots] = rot.rotate(turn, offsets[roots])
    rest[roots] = rot.multiply(turn, rest[roots])
    return Skeleton(skeleton.names, skeleton.parents, offsets, rest, skeleton.is_end)


def reorient(clip: C, up_axis: str) -> C:
    """``clip`` standing in a ``up_axis``-up world (``metadata["up_axis"]`` updated); itself if already so.

    Parameters
    ----------
    clip : Clip or KeyframedClip
    up_axis : {"Y", "Z"}

    Returns
    -------
    Clip or KeyframedClip
        The same type. Roots' rotations ``(N, R, 4)`` become ``turn * q``,
        their translations ``(N, R, 3)`` ``turn (t)``; cubic tangents follow
        (both maps are linear), scales are local and unchanged.
    """
    turn = turn_between(up_axis_of(clip), up_axis)
    if turn is None:
        return clip
    roots = np.nonzero(clip.skeleton.parents < 0)[0]
    rotations = np.array(clip.rotations)
    translations = np.array(clip.translations)
    rotations[:, roots] = rot.multiply(turn, rotations[:, roots])
    translations[:, roots] = rot.rotate(turn, translations[:, roots])
    changes: dict[str, object] = {
        "skeleton": reorient_skeleton(clip.skeleton, turn),
        "rotations": rotations,
        "translations": translations,
        "metadata": {**clip.metadata, "up_axis": up_axis.upper()},
    }
    if isinstance(clip, KeyframedClip) and clip.interpolation == "cubic":
        assert clip.rotation_tangents is not None and clip.translation_tangents is not None
        rt = np.array(clip.rotation_tangents)
        tt = np.array(clip.translation_tangents)
        rt[:, :, roots] = rot.multiply(turn, rt[:, :, roots])
        tt[:, :, roots] = rot.rotate(turn, tt[:, :, roots])
        changes["rotation_tangents"], changes["translation_tangents"] = rt, tt
    return replace(clip, **changes)  # type: ignore[arg-type]
