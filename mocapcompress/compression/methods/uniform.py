"""Baseline ``uniform``: every k-th frame, the ends always kept."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress.compression.methods.common import COUNT_OPTION
from mocapcompress.host.hookspecs import Compressor, Option, hookimpl
from mocapcompress.model import Clip

__all__ = ["uniform_keys", "evenly_spaced"]


def evenly_spaced(num_frames: int, num_keys: int) -> NDArray[np.int64]:
    """``num_keys`` frames spread evenly over ``[0, num_frames - 1]``, shape (K,).

    ``floor(x + 0.5)`` rather than numpy's half-to-even rounding: spacing is at
    least one frame, and this rounding keeps such values distinct.
    """
    n = max(1, min(int(num_keys), num_frames))
    if n == 1 or num_frames == 1:
        return np.unique(np.array([0, num_frames - 1], np.int64))
    return np.floor(np.linspace(0.0, num_frames - 1, n) + 0.5).astype(np.int64)


def uniform_keys(clip: Clip, interval: float = 0.25, num_keys: int = 0) -> NDArray[np.int64]:
    """Keys every ``interval`` seconds (stretched to end on the last frame), or exactly ``num_keys``."""
    F = clip.num_frames
    if num_keys <= 0:
        if not interval > 0:
            raise ValueError(f"interval must be positive seconds, got {interval}")
        num_keys = int(np.ceil((F - 1) / (interval * clip.fps))) + 1
    return evenly_spaced(F, max(2, num_keys))


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [Compressor(
        name="uniform",
        select=uniform_keys,
        options={"interval": Option(float, 0.25, "seconds between keys"), "num_keys": COUNT_OPTION},
        description="every k-th frame (baseline)",
    )]
