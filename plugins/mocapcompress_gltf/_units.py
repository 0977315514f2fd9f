"""Scene units to metres for the glTF writer (glTF is metres, by specification)."""

from __future__ import annotations

import math

from mocapcompress.errors import OptionError
from mocapcompress.model import KeyframedClip
from mocapcompress.units import HUMAN_HEIGHT_M, guess_unit, known_unit

__all__ = ["HUMAN_HEIGHT_M", "resolve_unit_scale"]


def resolve_unit_scale(kclip: KeyframedClip, unit_scale: float | None = None) -> tuple[float, str]:
    """Metres per scene unit for ``kclip``, and how it was found.

    Order: the ``unit_scale`` option; ``metadata["unit"]`` (which the host
    always sets, :func:`mocapcompress.units.settle_unit`); else the core's
    :func:`mocapcompress.units.guess_unit` heuristic (a human figure of a
    common unit, or scaled to 1.7 m). A unit the host guessed reports its
    ``metadata["unit:how"]`` (``"heuristic: ..."``), not ``"metadata"``.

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
            raise OptionError(f"writer 'gltf': option unit_scale={unit_scale!r} must be a positive number")
        return s, "option"
    meta = known_unit(kclip)
    if meta is not None:
        how = kclip.metadata.get("unit:how")
        if kclip.metadata.get("unit:source") == "guess" and isinstance(how, str):
            return meta, how
        return meta, "metadata"
    return guess_unit(kclip)
