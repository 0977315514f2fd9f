"""Trimming a clip before compression: a frame range, and a leading rest (T-) pose frame."""

from __future__ import annotations

from mocapcompress.model import Clip, KeyframedClip

__all__ = ["trim"]


def trim(clip: Clip | KeyframedClip, *, frames: tuple[int, int] | None = None,
         skip_rest_pose: bool = False) -> Clip | KeyframedClip:
    """``clip`` cut to ``frames`` (inclusive) and without a leading rest pose; itself when neither is asked."""
    if frames is None and not skip_rest_pose:
        return clip
    raise NotImplementedError("trimming is being built (issue 16)")
