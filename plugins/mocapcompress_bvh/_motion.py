"""The MOTION section of a BVH file: ``Frames:``, ``Frame Time:`` and the value block.

The value block is parsed in one vectorised call (:func:`numpy.loadtxt`, C
code). Only when that call fails or its result looks wrong does a slow Python
scan run, and its only job is to find the first offending token and report its
line and column.
"""

from __future__ import annotations

import io
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mocapcompress.model import FPS_RANGE

from ._hierarchy import MAX_VALUE, Source, show

__all__ = ["Motion", "parse_motion"]

_FRAMES = re.compile(rb"\s*Frames\s*:[ \t]*(\S*)", re.IGNORECASE)
_FRAME_TIME = re.compile(rb"\s*Frame\s+Time\s*:[ \t]*(\S*)", re.IGNORECASE)
_TOKEN = re.compile(rb"\S+")


@dataclass(frozen=True)
class Motion:
    """Parsed motion: ``values (F, C)``, the frame time as written and as a number."""

    values: NDArray[np.float64]
    frame_time_text: str
    frame_time: float


def _header_value(src: Source, pattern: re.Pattern[bytes], pos: int, label: str) -> tuple[bytes, int, int]:
    m = pattern.match(src.data, pos)
    if m is None:
        tok = _TOKEN.search(src.data, pos)
        if tok is None:
            raise src.error(f"expected '{label}' after MOTION, found the end of the file", len(src.data))
        raise src.error(f"expected '{label}', found {show(tok.group())}", tok.start())
    if not m.group(1):
        raise src.error(f"'{label}' has no value", m.end())
    return m.group(1), m.start(1), m.end(1)


def parse_motion(
    src: Source, pos: int, num_channels: int, labels: Sequence[str], lenient: bool = False
) -> Motion:
    """Parse the MOTION section starting at byte ``pos`` (just after the MOTION keyword).

    Parameters
    ----------
    src : Source
    pos : int
    num_channels : int
        C, the number of values per frame declared by the hierarchy.
    labels : sequence of str, length C
        ``"Joint Xrotation"`` per channel, for messages.
    lenient : bool
        Accept a ``Frames:`` count that disagrees with the data, with a warning.

    Returns
    -------
    Motion
    """
    tok, frames_off, pos = _header_value(src, _FRAMES, pos, "Frames:")
    try:
        declared = int(tok)
    except ValueError:
        raise src.error(f"Frames: must be a whole number, found {show(tok)}", frames_off) from None
    if declared < 0:
        raise src.error(f"Frames: must not be negative, found {declared}", frames_off)
    tok, ft_off, pos = _header_value(src, _FRAME_TIME, pos, "Frame Time:")
    try:
        frame_time = float(tok)
    except ValueError:
        raise src.error(f"Frame Time must be a number, found {show(tok)}", ft_off) from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise src.error(f"Frame Time must be a positive number of seconds, found {show(tok)}", ft_off)
    lo, hi = 1.0 / FPS_RANGE[1], 1.0 / FPS_RANGE[0]
    if not lo <= frame_time <= hi:
        raise src.error(f"Frame Time {show(tok)} s is {1.0 / frame_time:.6g} fps, outside "
                        f"{FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} fps", ft_off)

    values = _values(src, pos, num_channels, labels)
    found = values.shape[0]
    if found == 0:
        raise src.error(f"the motion block holds no frames (Frames: {declared}); a clip needs at least one", frames_off)
    if found != declared:
        message = f"Frames: says {declared} but the motion block holds {found} frames"
        if not lenient:
            raise src.error(message + " (the reader option lenient=true accepts the data as it is)", frames_off)
        line, column = src.where(frames_off)
        warnings.warn(f"{src.path}:{line}:{column}: {message}; reading {found} frames", UserWarning, stacklevel=4)
    return Motion(values, tok.decode("ascii", "replace"), frame_time)


def _values(src: Source, pos: int, C: int, labels: Sequence[str]) -> NDArray[np.float64]:
    """The value block as ``(F, C)``; one line per frame, or every value on one line."""
    if C == 0:
        tok = _TOKEN.search(src.data, pos)
        if tok is not None:
            raise src.error(f"unexpected value {show(tok.group())}: the hierarchy declares no channels", tok.start())
        return np.zeros((0, 0))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            values = np.loadtxt(io.BytesIO(src.data[pos:]), dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        return _scan(src, pos, C, labels)
    if values.size == 0:
        return values.reshape(0, C)
    if values.shape[1] != C:
        if values.shape[0] != 1 or values.shape[1] % C:
            return _scan(src, pos, C, labels)
        values = values.reshape(-1, C)  # all motion on one line
    if not (np.abs(values) <= MAX_VALUE).all():  # also catches NaN and inf
        return _scan(src, pos, C, labels)
    return values


def _scan(src: Source, pos: int, C: int, labels: Sequence[str]) -> NDArray[np.float64]:
    """The slow path: walk the block token by token and raise at the first defect.

    Returns the values when there is none (inputs numpy cannot split, such as
    old Mac ``\\r`` line ends).
    """
    lines: list[list[tuple[bytes, int]]] = []
    start = pos
    for raw in src.data[pos:].splitlines(keepends=True):
        toks = [(m.group(), start + m.start()) for m in _TOKEN.finditer(raw)]
        if toks:
            lines.append(toks)
        start += len(raw)
    one_line = len(lines) == 1
    out: list[float] = []
    for i, toks in enumerate(lines):
        for k, (tok, off) in enumerate(toks):
            frame, chan = (k // C, k % C) if one_line else (i, k)
            where = f"frame {frame + 1}" + (f", channel {chan + 1} ({labels[chan]})" if chan < C else "")
            try:
                value = float(tok)
            except ValueError:
                raise src.error(f"non-numeric value {show(tok)} in {where}", off) from None
            if not np.isfinite(value):
                raise src.error(f"non-finite value {show(tok)} in {where}", off)
            if abs(value) > MAX_VALUE:
                raise src.error(f"value {show(tok)} in {where} is beyond +-{MAX_VALUE:g}", off)
            out.append(value)
        n = len(toks)
        if one_line and n % C:
            last, off = toks[-1]
            raise src.error(f"the single motion line holds {n} values, not a whole number of {C}-value frames",
                            off + len(last))
        if not one_line and n != C:
            off = toks[C][1] if n > C else toks[-1][1] + len(toks[-1][0])
            raise src.error(f"frame {i + 1} has {n} values, expected {C} (one per channel)", off)
    return np.array(out, dtype=np.float64).reshape(-1, C)
