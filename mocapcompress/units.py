"""Scene units: what a metre is in a clip whose format does not say.

``metadata["unit"]`` (metres per scene unit) is authoritative when a reader
sets it (ASF/AMC, USD, glTF). BVH stores no unit, so writers that need metres
(glTF) and ``mocapcompress info`` fall back to :func:`guess_unit`.
"""

from __future__ import annotations

import math

import numpy as np

from mocapcompress import kinematics
from mocapcompress.model import Clip, KeyframedClip

__all__ = ["HUMAN_HEIGHT_M", "COMMON_UNITS", "UNIT_SOURCES", "known_unit", "guess_unit", "settle_unit"]

#: Height assumed for a skeleton whose unit is unknown (an adult human).
HUMAN_HEIGHT_M = 1.7

#: Units capture files are commonly in, metres per unit, tried before an exact fit.
#: "CMU units" is the CMU database's (ASF ``length 0.45``: 1/0.45 inch), which its BVH conversions keep.
COMMON_UNITS = {"m": 1.0, "cm": 0.01, "in": 0.0254, "mm": 0.001, "CMU units (1/0.45 in)": 0.0254 / 0.45}

# A candidate unit is accepted when it makes the figure this tall (metres).
_PLAUSIBLE = (1.0, 2.5)


def known_unit(clip: Clip | KeyframedClip) -> float | None:
    """``metadata["unit"]`` when it is a finite positive number, else None."""
    unit = clip.metadata.get("unit")
    try:
        value = float(unit)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) and value > 0 else None


def _first_pose_extent(clip: Clip | KeyframedClip) -> float:
    first = Clip(
        clip.skeleton,
        clip.fps,
        clip.rotations[:1],
        clip.translations[:1],
        None if clip.scales is None else clip.scales[:1],
    )
    p = kinematics.world_positions(first)[0]
    return float(np.max(p.max(axis=0) - p.min(axis=0)))


def guess_unit(clip: Clip | KeyframedClip) -> tuple[float, str]:
    """Metres per scene unit for a clip of unknown unit, and what was assumed.

    The first pose's largest extent ``h`` is taken as a human figure: the common
    unit (m, cm, in, mm, CMU units) that makes it 1 to 2.5 m tall, closest to
    1.7 m on a log scale; if none does, ``1.7 / h`` (the figure is made 1.7 m
    tall); a degenerate pose keeps 1.

    Returns
    -------
    scale : float
        Metres per scene unit, finite and positive.
    how : str
        A sentence saying what was assumed, for ``info``, stats and file extras.
    """
    h = _first_pose_extent(clip)
    if h <= 0:
        return 1.0, "heuristic: degenerate first pose, unit assumed metres"
    fits = {n: s for n, s in COMMON_UNITS.items() if _PLAUSIBLE[0] <= h * s <= _PLAUSIBLE[1]}
    if fits:
        name = min(fits, key=lambda n: abs(math.log(h * fits[n] / HUMAN_HEIGHT_M)))
        s = fits[name]
        return s, f"heuristic: unit unknown, figure {h:.4g} units tall taken as {name} ({h * s:.3g} m)"
    s = HUMAN_HEIGHT_M / h
    return s, f"heuristic: unit unknown, figure {h:.4g} units tall scaled to {HUMAN_HEIGHT_M} m"


#: Where a clip's ``metadata["unit"]`` came from, in ``metadata["unit:source"]``.
UNIT_SOURCES = ("file", "user", "guess")


def settle_unit(clip: Clip | KeyframedClip) -> Clip | KeyframedClip:
    """``clip`` with its one unit decision made: the unit it has, or :func:`guess_unit`'s, reported as a guess.

    Sets ``metadata["unit"]`` (metres per scene unit), ``metadata["unit:source"]``
    (one of :data:`UNIT_SOURCES`) and ``metadata["unit:how"]`` (a sentence).
    A clip that has a unit keeps it; ``unit:source`` defaults to ``"file"``.
    """
    from dataclasses import replace

    unit = known_unit(clip)
    if unit is not None:
        if clip.metadata.get("unit:source") in UNIT_SOURCES:
            return clip
        return replace(clip, metadata={**clip.metadata, "unit:source": "file"})
    scale, how = guess_unit(clip)
    return replace(clip, metadata={**clip.metadata, "unit": scale, "unit:source": "guess", "unit:how": how})
