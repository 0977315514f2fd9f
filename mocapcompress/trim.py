"""Trimming a clip before compression: a frame range, and a leading rest (T-) pose frame.

Frame numbers are the source's (0-based, as ``info`` and ``plot`` count them),
also with ``skip_rest_pose``: ``frames=(0, 99)`` with a rest pose at frame 0
keeps source frames 1..99. A trimmed clip keeps its fps; its frame 0 is
source frame ``metadata["trim:first_frame"]``.

The rest pose test (:func:`detect_rest_pose`) asks two things of frame 0, both
measured as the mean over the rotating joints (end sites excluded) of the
angle between two local rotations:

- it is close to the skeleton's rest (bind) rotations: at most
  :data:`REST_POSE_DEGREES` away (identity local rotations for BVH; the CMU
  cgspeed T-pose frame is 1.4-3.4 degrees from it, their first motion frames
  19-30 degrees);
- it jumps to frame 1: the change from frame 0 to 1 is at least
  :data:`JUMP_FACTOR` times the clip's typical (median) frame-to-frame change,
  and at least :data:`JUMP_FLOOR_DEGREES`. A recording that starts in its
  rest pose and moves out of it smoothly keeps its first frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mocapcompress import rotations as rot
from mocapcompress.errors import OptionError
from mocapcompress.model import Clip, KeyframedClip

__all__ = ["trim", "detect_rest_pose", "RestPose", "FrameRangeError", "REST_POSE_DEGREES", "JUMP_FACTOR",
           "JUMP_FLOOR_DEGREES"]

#: Largest mean angle (degrees) between frame 0's local rotations and the rest's for a rest pose.
REST_POSE_DEGREES = 5.0
#: How many times the median frame-to-frame change the step from frame 0 to frame 1 must be.
JUMP_FACTOR = 5.0
#: Smallest step (mean degrees per joint) from frame 0 to frame 1 that counts as a jump.
JUMP_FLOOR_DEGREES = 1.0


class FrameRangeError(OptionError):
    """A frame range the clip does not have (its message gives the clip's frame count)."""


@dataclass(frozen=True)
class RestPose:
    """What :func:`detect_rest_pose` found at frame 0.

    Attributes
    ----------
    found : bool
        Frame 0 is a rest pose prepended to the motion.
    from_rest : float
        Mean angle (degrees) of frame 0's local rotations from the rest rotations.
    jump : float
        Mean angle (degrees) from frame 0 to frame 1 (0 for a one-frame clip).
    typical : float
        Median over the later frames of the same change between neighbours (degrees).
    reason : str
        One clause saying why frame 0 is or is not a rest pose.
    """

    found: bool
    from_rest: float
    jump: float
    typical: float
    reason: str


def detect_rest_pose(clip: Clip | KeyframedClip) -> RestPose:
    """Whether ``clip``'s frame 0 is a rest (T-) pose prepended to the motion (see the module's docstring).

    Parameters
    ----------
    clip : Clip or KeyframedClip
        A sparse clip is sampled first.
    """
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    moving = ~dense.skeleton.is_end
    if not moving.any():
        return RestPose(False, 0.0, 0.0, 0.0, "the skeleton has no rotating joint")
    r = dense.rotations[:, moving]  # (F, M, 4)
    rest = dense.skeleton.rest_rotations[moving]  # (M, 4)
    from_rest = float(np.degrees(rot.angle_between(r[0], rest)).mean())
    F = dense.num_frames
    if F < 3:
        return RestPose(False, from_rest, 0.0, 0.0,
                        f"the clip has {F} frame{'s' if F != 1 else ''}: too few to tell a rest pose from the motion")
    steps = np.degrees(rot.angle_between(r[1:], r[:-1])).mean(axis=1)  # (F-1,): mean change per joint
    jump, typical = float(steps[0]), float(np.median(steps[1:]))
    measured = (f"{from_rest:.3g} deg from the rest on average, {jump:.3g} deg to frame 1 against a typical "
                f"{typical:.3g} deg per frame")
    if from_rest > REST_POSE_DEGREES:
        return RestPose(False, from_rest, jump, typical, f"frame 0 is not the rest pose ({measured})")
    if jump < max(JUMP_FLOOR_DEGREES, JUMP_FACTOR * typical):
        return RestPose(False, from_rest, jump, typical,
                        f"frame 0 is near the rest pose but the motion continues from it ({measured})")
    return RestPose(True, from_rest, jump, typical, f"frame 0 is a rest pose ({measured})")


def _check_range(frames: tuple[int, int], F: int, where: str) -> tuple[int, int]:
    start, end = int(frames[0]), int(frames[1])
    has = f"the clip has {F} frame{'s' if F != 1 else ''} (0:{F - 1})"
    if start > end:
        raise FrameRangeError(f"{where}frames {start}:{end}: START is after END; {has}")
    if start < 0 or end > F - 1:
        raise FrameRangeError(f"{where}frames {start}:{end} are outside the clip: {has}")
    return start, end


def trim(clip: Clip | KeyframedClip, *, frames: tuple[int, int] | None = None,
         skip_rest_pose: bool = False, source: str | os.PathLike[str] | None = None) -> Clip | KeyframedClip:
    """``clip`` cut to ``frames`` (inclusive) and without a leading rest pose; itself when neither is asked.

    Parameters
    ----------
    clip : Clip or KeyframedClip
        A sparse clip that gets cut is sampled first (the result is dense, to be
        compressed again); one only tested for a rest pose that has none is
        returned with its keys.
    frames : (int, int), optional
        First and last source frame to keep, 0-based, inclusive.
    skip_rest_pose : bool
        Drop frame 0 when :func:`detect_rest_pose` finds a rest pose there.
    source : path, optional
        The file, for messages (default ``metadata["source"]``).

    Returns
    -------
    Clip or KeyframedClip
        The same fps; ``metadata`` gains ``trim:first_frame`` and
        ``trim:last_frame`` (source frames kept), ``trim:source_frames``, and
        with ``skip_rest_pose`` ``trim:dropped`` (0 or 1 rest pose frame dropped)
        and ``trim:rest_pose`` (what the test found, one sentence).

    Raises
    ------
    FrameRangeError
        (an :class:`OptionError`) A range outside the clip, START after END, or nothing left after the
        rest pose is dropped; one line giving the clip's frame count.
    """
    if frames is None and not skip_rest_pose:
        return clip
    name = source if source is not None else clip.metadata.get("source")
    where = f"{os.fspath(name)}: " if name else ""
    F = clip.num_frames
    start, end = (0, F - 1) if frames is None else _check_range(frames, F, where)
    meta: dict[str, Any] = {}
    # A sparse clip is sampled once: whole for the rest pose test, else only the span kept.
    dense = clip.sample() if isinstance(clip, KeyframedClip) and skip_rest_pose else None
    if skip_rest_pose:
        found = detect_rest_pose(clip if dense is None else dense)
        drop = found.found and start == 0
        if drop and end == 0:
            raise FrameRangeError(f"{where}frames 0:0 hold only the rest pose that skip_rest_pose drops; "
                              f"the clip has {F} frames (0:{F - 1})")
        meta["trim:dropped"] = int(drop)
        outcome = ("dropped" if drop else "outside the frames kept anyway") if found.found else "nothing dropped"
        meta["trim:rest_pose"] = f"{found.reason}: {outcome}"
        start += int(drop)
    meta.update({"trim:first_frame": start, "trim:last_frame": end, "trim:source_frames": F})
    if isinstance(clip, KeyframedClip):
        if frames is None and start == 0:  # tested, nothing to drop: the keys stay
            return clip.with_metadata(**meta)
        if dense is None:  # only the kept span: a long sparse clip never exists dense at full length
            clip = clip.sample(np.arange(start, end + 1))
            start, end = 0, clip.num_frames - 1
        else:
            clip = dense
    cut = slice(start, end + 1)
    return replace(
        clip,
        rotations=clip.rotations[cut],
        translations=clip.translations[cut],
        scales=None if clip.scales is None else clip.scales[cut],
        metadata={**clip.metadata, **meta},
    )
