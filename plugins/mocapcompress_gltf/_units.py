"""Scene units to metres for the glTF writer (glTF is metres, by specification)."""

from __future__ import annotations

import math

import numpy as np

from mocapcompress import kinematics
from mocapcompress.model import Clip, KeyframedClip

__all__ = ["HUMAN_HEIGHT_M", "resolve_unit_scale"]

#: Height assumed for a skeleton whose unit is unknown (an adult human).
HUMAN_HEIGHT_M = 1.7

# Units a capture file is commonly in, metres per unit, tried before an exact fit.
# "CMU" is the CMU mocap database's unit (ASF ``length 0.45``: 1/0.45 inch), which its BVH conversions keep.
_COMMON_UNITS = {"m": 1.0, "cm": 0.01, "in": 0.0254, "mm": 0.001, "CMU units (1/0.45 in)": 0.0254 / 0.45}
# A candidate unit is accepted when it makes the figure this tall (metres).
_PLAUSIBLE = (1.0, 2.5)


def _first_pose_height(kclip: KeyframedClip) -> float:
    """Largest extent of the first key pose, in scene units (0 for a single point)."""
    first = Clip(
        kclip.skeleton,
        kclip.fps,
        kclip.rotations[:1],
        kclip.translations[:1],
        None if kclip.scales is None else kclip.scales[:1],
    )
    p = kinematics.world_positions(first)[0]
    return float(np.max(p.max(axis=0) - p.min(axis=0)))


def resolve_unit_scale(kclip: KeyframedClip, unit_scale: float | None = None) -> tuple[float, str]:
    """Metres per scene unit for ``kclip``, and how it was found.

    Order: the ``unit_scale`` option; ``metadata["unit"]``; else a heuristic on
    the first pose's extent ``h``: the common unit (m, cm, in, mm, or the CMU
    database's 1/0.45 in) that makes the figure between 1 and 2.5 m tall,
    closest to 1.7 m (log scale); if none does,
    ``1.7 / h`` (the figure is made 1.7 m tall); a degenerate pose keeps 1.

    Returns
    -------
    scale : float
        Metres per scene unit, finite and positive.
    how : str
        ``"option"``, ``"metadata"`` or ``"heuristic: ..."`` saying what was assumed.
    """
    if unit_scale is not None:
        s = float(unit_scale)
        if not math.isfinite(s) or s <= 0:
            from mocapcompress.errors import OptionError

            raise OptionError(f"writer 'gltf': option unit_scale={unit_scale!r} must be a positive number")
        return s, "option"
    meta = kclip.metadata.get("unit")
    if meta is not None and math.isfinite(float(meta)) and float(meta) > 0:
        return float(meta), "metadata"
    h = _first_pose_height(kclip)
    if h <= 0:
        return 1.0, "heuristic: degenerate first pose, unit assumed metres"
    fits = {n: s for n, s in _COMMON_UNITS.items() if _PLAUSIBLE[0] <= h * s <= _PLAUSIBLE[1]}
    if fits:
        name = min(fits, key=lambda n: abs(math.log(h * fits[n] / HUMAN_HEIGHT_M)))
        s = fits[name]
        return s, f"heuristic: unit unknown, figure {h:.4g} units tall taken as {name} ({h * s:.3g} m)"
    s = HUMAN_HEIGHT_M / h
    return s, f"heuristic: unit unknown, figure {h:.4g} units tall scaled to {HUMAN_HEIGHT_M} m"
