"""A clip read back from a written file, put where its original stands: its joints, up axis and unit.

A writer changes the frame the values live in: glTF is +Y up and in metres, a BVH keeps the
source's unit, a USD stage takes the ``up_axis`` and ``meters_per_unit`` it is given. What a reader
then reports of the frame is not always what was written (a BVH has no field for either, so its
reader assumes +Y and guesses a unit), so :func:`align_to` trusts no metadata: the scale is the
ratio of the two skeletons' bone lengths, and the turn is whichever of the turns a writer applies
(none, +Y up to +Z up, or back) puts the file's roots at the first key where the original's are.
"""

from __future__ import annotations

from typing import overload

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import reorient

__all__ = ["align_to"]

#: Bones shorter than this fraction of the longest are left out of the scale (rounding dominates them).
_SHORT_BONE = 1e-3


def align_to(back: Clip | KeyframedClip, like: Clip | KeyframedClip) -> KeyframedClip:
    """``back`` on ``like``'s skeleton, up axis and unit, same timeline.

    Parameters
    ----------
    back : Clip or KeyframedClip
        The clip read from a written file.
    like : Clip or KeyframedClip
        The original the file was written from.

    Returns
    -------
    KeyframedClip
        ``back``'s keys and interpolation; rotations ``(K, J, 4)``, translations ``(K, J, 3)`` (and
        scales and tangents when ``back`` has them) of ``like``'s joints in ``like``'s order, turned
        and scaled into ``like``'s frame. Joints are matched by name, and a joint the file renamed
        (BVH names a leaf joint's end site after its parent) by being the one unmatched child of
        its matched parent.

    Raises
    ------
    ValueError
        With the reason, when ``back`` lacks one of ``like``'s joints, links them otherwise, or has
        another timeline.
    """
    kback = back if isinstance(back, KeyframedClip) else back.keyframed(np.arange(back.num_frames))
    idx = _joint_map(kback, like)
    if kback.num_frames != like.num_frames or not np.isclose(kback.fps, like.fps, rtol=1e-6):
        raise ValueError(f"the file plays {kback.num_frames} frames at {kback.fps:g} fps, "
                         f"the original {like.num_frames} at {like.fps:g}")
    k = _scale(kback, like, idx)
    # A turn is applied at the roots (orientation.reorient), so it shows in their rotations whatever the
    # pose: a 90-degree difference where the right turn leaves the compression's few degrees. Positions
    # would not tell a lone root at the origin, or a first pose on one line, from its turned self.
    roots = np.flatnonzero(like.skeleton.parents < 0)
    key0 = Clip(kback.skeleton, kback.fps, kback.rotations[:1], kback.translations[:1])
    turns = (("Y", "Y"), ("Y", "Z"), ("Z", "Y"))  # the turns a writer may have applied, undone
    misfits = [float(rot.angle_between(reorient(key0.with_metadata(up_axis=source), target).rotations[0, idx[roots]],
                                       like.rotations[0, roots]).mean())
               for source, target in turns]
    source, target = turns[int(np.argmin(misfits))]  # the first of equals: no turn when none fits better
    return _picked(reorient(kback.with_metadata(up_axis=source), target), like, idx, k)


def _picked(turned: KeyframedClip, like: Clip | KeyframedClip, idx: NDArray[np.int64], k: float) -> KeyframedClip:
    """``turned``'s values of ``like``'s joints (``idx`` into ``turned``), lengths times ``k``, on ``like``'s
    skeleton."""

    @overload
    def pick(values: NDArray[np.float64], scale: float = 1.0) -> NDArray[np.float64]: ...
    @overload
    def pick(values: None, scale: float = 1.0) -> None: ...
    def pick(values: NDArray[np.float64] | None, scale: float = 1.0) -> NDArray[np.float64] | None:
        """``like``'s joints of ``values`` (joints on the second-to-last axis), times ``scale``."""
        return None if values is None else values[..., idx, :] * scale

    return KeyframedClip(
        like.skeleton, like.fps, like.num_frames, turned.keys, pick(turned.rotations),
        pick(turned.translations, k), pick(turned.scales), turned.interpolation,
        {**turned.metadata, "unit": like.metadata.get("unit")},
        rotation_tangents=pick(turned.rotation_tangents),
        translation_tangents=pick(turned.translation_tangents, k),
        scale_tangents=pick(turned.scale_tangents))


def _scale(back: KeyframedClip, like: Clip | KeyframedClip, idx: NDArray[np.int64]) -> float:
    """The factor from the file's lengths to the original's.

    The median ratio of the two skeletons' bones (each joint's translation from its parent) at the
    first key: a length no writer changes but by the unit (a fit keeps a still channel's value
    exactly; rounding moves it by float32's 1e-7). A figure with no bone at that key (joints on top of
    each other, a lone root) falls back on the roots' translations, then on the units the two clips
    record, when the file's was not a guess; else 1.
    """
    theirs = np.linalg.norm(back.translations[0, idx], axis=-1)
    ours = np.linalg.norm(like.translations[0], axis=-1)
    longest = ours.max(initial=0.0)
    usable = (ours > _SHORT_BONE * longest) & (theirs > 0)
    for pick in (usable & (like.skeleton.parents >= 0), usable):
        if pick.any():
            return float(np.median(ours[pick] / theirs[pick]))
    unit_back, unit_like = back.metadata.get("unit"), like.metadata.get("unit")
    if unit_back is not None and unit_like is not None and back.metadata.get("unit:source") != "guess":
        return float(unit_back) / float(unit_like)
    return 1.0


def _joint_map(back: KeyframedClip, like: Clip | KeyframedClip) -> NDArray[np.int64]:
    """Index in ``back`` of each of ``like``'s joints, shape (J,) (see :func:`align_to`)."""
    index = {n: i for i, n in enumerate(back.skeleton.names)}
    theirs = back.skeleton.parents
    idx = np.full(like.num_joints, -1, np.int64)
    taken = np.zeros(back.num_joints, bool)
    for j, name in enumerate(like.skeleton.names):
        if name in index:
            idx[j] = index[name]
            taken[index[name]] = True
    # Parents come before their children: a renamed joint is found under its already matched parent.
    for j, p in enumerate(like.skeleton.parents):
        if idx[j] >= 0:
            continue
        under = -1 if p < 0 else idx[p]
        free = np.flatnonzero(~taken & (theirs == under)) if (p < 0 or under >= 0) else np.zeros(0, np.int64)
        if free.size != 1:
            raise ValueError(f"the file has no joint {like.skeleton.names[j]!r}")
        idx[j] = int(free[0])
        taken[idx[j]] = True
    parents = like.skeleton.parents
    ours = np.where(parents >= 0, idx[np.maximum(parents, 0)], -1)
    if not np.array_equal(theirs[idx], ours):
        j = int(np.nonzero(theirs[idx] != ours)[0][0])
        raise ValueError(f"joint {like.skeleton.names[j]!r} has another parent in the file")
    return idx
