"""What registering the ASF/AMC readers needs: the CMU rate, the skeleton beside a motion, the sniffers.

Stdlib only, so that registering the format (every command does) imports none of the parsers.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CMU_FPS", "default_skeleton", "sniff_amc", "sniff_asf"]

#: Frames per second of the CMU captures; AMC files store no rate.
CMU_FPS = 120.0


def default_skeleton(amc: str | os.PathLike[str]) -> Path:
    """``SUBJECT.asf`` beside ``SUBJECT_TRIAL.amc`` (CMU naming: ``02_01.amc`` uses ``02.asf``)."""
    amc = Path(amc)
    return amc.with_name(amc.stem.split("_", 1)[0] + ".asf")


def _head_lines(head: bytes) -> list[str]:
    text = head.decode("latin-1", errors="replace")
    return [line.strip() for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def sniff_amc(head: bytes) -> bool:
    """True when the first non-comment line is an AMC header keyword."""
    try:
        lines = _head_lines(head)
        return bool(lines) and lines[0].upper() in (":FULLY-SPECIFIED", ":DEGREES", ":RADIANS")
    except Exception:  # sniff must never raise
        return False


def sniff_asf(head: bytes) -> bool:
    """True when the head holds ASF section keywords (``:version``/``:units``/``:root``/``:bonedata``)."""
    try:
        keys = {line.split()[0].lower() for line in _head_lines(head) if line.startswith(":")}
        return len(keys & {":version", ":name", ":units", ":root", ":bonedata"}) >= 2
    except Exception:  # sniff must never raise
        return False
