"""Parsing Acclaim motion files (AMC) against the channels of their skeleton.

An AMC file is a header (``:FULLY-SPECIFIED``, ``:DEGREES`` or ``:RADIANS``),
then frames: a line holding the frame number, followed by one line per bone,
``name v1 v2 ...`` with the values in the bone's ``dof`` order (the root's in
its ``order``). The text scan is one light pass over the lines that only
splits and checks counts; the numbers of each bone are converted in one
vectorised call over all frames, and only when that fails is the offending
line searched for, so good files pay nothing for precise error messages.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mocapcompress.errors import FormatError

from ._text import is_number, read_text, strip_comment

__all__ = ["Amc", "parse_amc", "HEADERS"]

HEADERS = (":FULLY-SPECIFIED", ":DEGREES", ":RADIANS")
#: Largest magnitude a channel value may have: beyond it, sums and float32 output overflow.
MAX_VALUE = 1e12


@dataclass(frozen=True)
class Amc:
    """Parsed motion: per-bone value arrays and the header flags.

    ``values[name]`` has shape (F, n) with ``n`` the bone's channel count, in
    the skeleton's dof order; bones without channels have shape (F, 0).
    ``degrees`` is None when the file states no angle unit.
    """

    path: str
    frame_numbers: NDArray[np.int64]
    values: dict[str, NDArray[np.float64]]
    degrees: bool | None
    fully_specified: bool

    @property
    def num_frames(self) -> int:
        return int(self.frame_numbers.shape[0])


def _column(raw: str, token: str, after: int = 0) -> int:
    """1-based column of ``token`` in ``raw``, searching from character ``after``."""
    at = raw.find(token, after)
    return at + 1 if at >= 0 else 1


def parse_amc(
    path: str | os.PathLike[str], channels: Mapping[str, tuple[str, ...]], skeleton: str = "the skeleton"
) -> Amc:
    """Parse the AMC file at ``path`` for a skeleton with ``channels``.

    Parameters
    ----------
    path : str or PathLike
    channels : mapping of str to tuple of str
        Every bone's channel names in file order (``"root"`` included); a
        bone with channels must appear in every frame, one without may be
        omitted or given with no values.
    skeleton : str
        How to name the skeleton in messages (its file name).

    Raises
    ------
    FormatError
        With file and line (and column for a bad number): a bone the skeleton
        lacks, a wrong number of values, a non-numeric or non-finite value, a
        bone given twice or missing in a frame, frame numbers out of sequence,
        an unknown header keyword.
    """
    path = os.fspath(path)
    lines = read_text(path).splitlines()
    counts = {name: len(ch) for name, ch in channels.items()}
    required = [name for name, n in counts.items() if n > 0]
    tokens: dict[str, list[str]] = {name: [] for name in counts}
    where: dict[str, list[int]] = {name: [] for name in counts}  # line number per frame
    frame_numbers: list[int] = []
    frame_lines: list[int] = []
    degrees: bool | None = None
    fully = False
    seen: set[str] = set()

    def close_frame() -> None:
        if frame_numbers and len(seen) < len(counts):
            for name in required:
                if name not in seen:
                    raise FormatError(
                        f"frame {frame_numbers[-1]} has no line for bone {name!r} "
                        f"(its dof {' '.join(channels[name])} needs {_values(counts[name])})",
                        path, frame_lines[-1],
                    )

    for no, raw in enumerate(lines, 1):
        parts = (strip_comment(raw) if "#" in raw else raw).split()
        if not parts:
            continue
        head = parts[0]
        if head[0] == ":":
            if frame_numbers:
                raise FormatError(f"header keyword {head!r} after the first frame", path, no)
            key = head.upper()
            if key not in HEADERS:
                raise FormatError(f"unknown header keyword {head!r} (known: {', '.join(HEADERS)})", path, no)
            if key == ":FULLY-SPECIFIED":
                fully = True
            else:
                degrees = key == ":DEGREES"
            continue
        if len(parts) == 1 and head.isascii() and head.isdigit():  # not '²' (str.isdigit accepts it)
            if len(head) > 18:  # beyond int64 (and, past 4,300 digits, beyond what int() converts)
                raise FormatError(f"frame number {head[:12]}... ({len(head)} digits) is too large", path, no, 1)
            number = int(head)
            if frame_numbers and number != frame_numbers[-1] + 1:
                raise FormatError(
                    f"frame {number} follows frame {frame_numbers[-1]}; frames must be consecutive", path, no
                )
            close_frame()
            frame_numbers.append(number)
            frame_lines.append(no)
            seen = set()
            continue
        if not frame_numbers:
            raise FormatError(f"bone line {head!r} before the first frame number", path, no)
        n = counts.get(head)
        if n is None:
            raise FormatError(f"bone {head!r} is not in {skeleton}", path, no, _column(raw, head))
        if head in seen:
            raise FormatError(f"bone {head!r} appears twice in frame {frame_numbers[-1]}", path, no)
        if len(parts) - 1 != n:
            dof = " ".join(channels[head]) or "none"
            raise FormatError(f"bone {head!r} has {_values(len(parts) - 1)}, its dof ({dof}) needs {n}", path, no)
        seen.add(head)
        if n:
            tokens[head].extend(parts[1:])
            where[head].append(no)
    if not frame_numbers:
        raise FormatError("no frames", path, len(lines) or 1)
    close_frame()

    F = len(frame_numbers)
    values: dict[str, NDArray[np.float64]] = {}
    for name, n in counts.items():
        if n == 0:
            values[name] = np.zeros((F, 0))
            continue
        try:
            arr = np.array(tokens[name], dtype=np.float64).reshape(F, n)
        except ValueError:
            _raise_bad_number(path, lines, name, tokens[name], where[name], n, finite=False)
        if not np.all(np.abs(arr) <= MAX_VALUE):  # also False for NaN
            _raise_bad_number(path, lines, name, tokens[name], where[name], n, finite=True)
        values[name] = arr
    return Amc(path, np.array(frame_numbers, np.int64), values, degrees, fully)


def _raise_bad_number(
    path: str, lines: list[str], name: str, tokens: list[str], where: list[int], n: int, finite: bool
) -> None:
    """Find the first bad value of bone ``name`` and raise with its line and column (slow path)."""
    for i, text in enumerate(tokens):
        try:
            ok = bool(abs(float(text)) <= MAX_VALUE) or not finite
        except ValueError:
            ok = False
        if not ok:
            no = where[i // n]
            raw = lines[no - 1]
            col = _column(raw, text, raw.find(name) + len(name))
            what = "is not a number"
            if finite and is_number(text):
                what = "is not finite" if not np.isfinite(float(text)) else f"is beyond +-{MAX_VALUE:g}"
            raise FormatError(f"bone {name!r}: value {text!r} {what}", path, no, col)
    raise AssertionError("unreachable: a value failed to convert but none is bad")  # pragma: no cover


def _values(n: int) -> str:
    return f"{n} value" if n == 1 else f"{n} values"

