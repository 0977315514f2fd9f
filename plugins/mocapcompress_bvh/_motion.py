"""The MOTION section of a BVH file: ``Frames:``, ``Frame Time:`` and the value block.

The value block is parsed in one pass of whole-line chunks (about 1 MiB of
text each), each chunk written straight into an array sized from the
``Frames:`` count: no copy of the text block, no growing result, so a long
capture needs its text and its values and little more. A chunk is parsed by
Apache Arrow's CSV reader (C++, ``pyarrow.csv``; the optional ``fast`` extra)
when ``pyarrow`` is installed and the process has parsed enough motion text
to repay its import (:data:`FAST_BYTES`), else, and whenever Arrow's result is not exactly what
``loadtxt`` would give, by :func:`numpy.loadtxt` (C code). Arrow is taken at
its word only for lines of ``C`` float64 fields split by single spaces (a
blank column from a space leading or ending every line dropped) with no empty
field: no quoting, no inferred integers (they would lose ``-0``). Both round
decimal text correctly, so the bits are the same (checked on every shared
file); anything else (tabs, runs of spaces, lines of other lengths, CMU
05_06's mixed trailing spaces, a bad number) goes to ``loadtxt`` as before,
messages and accepted oddities included. Only when a chunk fails or its
result looks wrong does the block go through the original whole-block path
(one ``loadtxt`` call, then a slow Python scan whose only job is to find the
first offending token and report its line and column), so every error message
and every accepted oddity (old Mac ``\r`` line ends, all frames on one line)
stays exactly what it was.

A reader that builds its clip as the values arrive passes a :class:`FrameSink`:
each chunk's values go to it and are dropped, so the ``(F, C)`` block never
exists (at 200,000 frames that is 146 MiB less, and as many fresh pages fewer
to fault in, which on this machine costs about 2.5 ms per MiB). Streaming is
all or nothing: anything unusual (a chunk that fails, a count that disagrees
with ``Frames:``) drops what was streamed and takes the paths above, messages
and warnings included.

Why Arrow or ``loadtxt`` and not a tokeniser of our own: measured on a 10,000-frame,
96-channel block (CPU time, 2-core machine), ``np.fromstring(sep=" ")`` is
1.35x slower, a vectorised NumPy decimal parser (SWAR on 8-byte words, exact by
Clinger's fast path) 1.1x slower, ``float`` over ``bytes.split`` 1.9x and
``json.loads`` 3.9x; ``loadtxt`` also rounds exactly as before by construction.
Measured again for issue 18 (wall time, same run): a tokeniser on 16-byte
windows gathered at each token's end (dot removed by byte masks, two 8-digit
SWAR halves, one correctly rounded division by a power of ten; bit-identical
to ``loadtxt`` on all 50 shared files) is 1.4x slower on the generated
10,000-frame file and 2x slower on the CMU clips: some 45 NumPy passes over
the tokens cost more than ``loadtxt``'s one C loop. Apache Arrow's reader (a maintained C++ CSV
parser, fast_float for numbers) takes 26 ms against ``loadtxt``'s 51 ms on that block, single
threaded and with the GIL released; pandas' C reader 33 ms with ``sep=" "`` (57 ms splitting on
any whitespace) and 250 ms to import, polars 40-44 ms.

Arrow runs single-threaded, one block per chunk. On this 2-core machine, shared with other work,
its threads did not pay in a whole read (best of 15 interleaved, load ~1): 46.6 ms with 1 MiB
chunks single-threaded, 56.2 ms threaded with 256 KiB blocks, 50.5 ms with 4 MiB chunks of 1 MiB
blocks; only the whole block in one threaded call came out ahead (42.1 ms, 44.2 ms single), and
that gives up streaming. Its per-call cost (~0.3 ms for ``read_csv``, plus one ``to_tensor``) is
why a chunk stays one block of 1 MiB rather than many small ones. The reader's ``tan`` thread
(``_read._Frames``) would compete with Arrow, which unlike ``loadtxt`` lets go of the GIL, for the
second core: it now runs only where ``tan`` is slow enough to repay it.
"""

from __future__ import annotations

import importlib
import io
import re
import sys
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from mocapcompress.model import FPS_RANGE

from ._hierarchy import MAX_VALUE, Source, show

__all__ = ["FrameSink", "Motion", "parse_motion"]

_FRAMES = re.compile(rb"\s*Frames\s*:[ \t]*(\S*)", re.IGNORECASE)
_FRAME_TIME = re.compile(rb"\s*Frame\s+Time\s*:[ \t]*(\S*)", re.IGNORECASE)
_TOKEN = re.compile(rb"\S+")

#: Text per ``loadtxt`` call in the chunked pass: large enough that the per-call cost vanishes
#: (1 MiB parses as fast as 4 MiB or the whole block), small enough that the chunk's copy and its
#: decoded form are noise next to the clip, and that a streamed clip's Euler conversion of one chunk
#: overlaps the parse of the next (see ``_read._Frames``) for all but the last MiB of a file.
CHUNK_BYTES = 1 << 20


@dataclass(frozen=True)
class Motion:
    """Parsed motion: ``values (F, C)`` (None when they went to a sink), the frame time as written and
    as a number, and F."""

    values: NDArray[np.float64] | None
    frame_time_text: str
    frame_time: float
    num_frames: int


class FrameSink(Protocol):
    """Takes the value block chunk by chunk, in order (see :func:`parse_motion`)."""

    def begin(self, frames: int) -> bool:
        """Get ready for ``frames`` rows (the ``Frames:`` count); False declines streaming."""
        ...

    def feed(self, values: NDArray[np.float64]) -> None:
        """The next rows, ``(n, C)``; a view into a chunk that is dropped after the call."""
        ...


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
    src: Source, pos: int, num_channels: int, labels: Sequence[str], lenient: bool = False,
    sink: FrameSink | None = None,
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
    sink : FrameSink, optional
        Stream the values to it instead of returning them, when the block is
        regular and holds exactly ``Frames:`` rows (``Motion.values`` is then
        None). Otherwise what it was fed is to be dropped: the values come
        back in ``Motion.values`` as without a sink.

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

    if sink is not None and num_channels and _streamed(src.data, pos, num_channels, declared, sink):
        return Motion(None, tok.decode("ascii", "replace"), frame_time, declared)
    values = _values(src, pos, num_channels, labels, declared)
    found = values.shape[0]
    if found == 0:
        raise src.error(f"the motion block holds no frames (Frames: {declared}); a clip needs at least one", frames_off)
    if found != declared:
        message = f"Frames: says {declared} but the motion block holds {found} frames"
        if not lenient:
            raise src.error(message + " (the reader option lenient=true accepts the data as it is)", frames_off)
        line, column = src.where(frames_off)
        warnings.warn(f"{src.path}:{line}:{column}: {message}; reading {found} frames", UserWarning, stacklevel=4)
    return Motion(values, tok.decode("ascii", "replace"), frame_time, found)


def _values(src: Source, pos: int, C: int, labels: Sequence[str], declared: int = 0) -> NDArray[np.float64]:
    """The value block as ``(F, C)``; one line per frame, or every value on one line.

    ``declared`` (the ``Frames:`` count) sizes the result up front; it is only a hint.
    """
    if C == 0:
        tok = _TOKEN.search(src.data, pos)
        if tok is not None:
            raise src.error(f"unexpected value {show(tok.group())}: the hierarchy declares no channels", tok.start())
        return np.zeros((0, 0))
    values = _chunked(src.data, pos, C, declared)
    if values is None:  # something unusual: the whole-block path decides, with its exact messages
        return _whole_block(src, pos, C, labels)
    return values


def _loadtxt(text: bytes) -> NDArray[np.float64]:
    """``loadtxt`` of whitespace-separated lines, no comment character, always 2-D; ValueError when it fails."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
        return np.loadtxt(io.BytesIO(text), dtype=np.float64, comments=None, ndmin=2)


#: Motion text a process parses with ``loadtxt`` before it imports ``pyarrow`` (this block included):
#: the import costs ~31 ms after NumPy here (best of 10 fresh processes) and Arrow saves ~2.65 ms a
#: MiB (51 against 26 ms on 9.4 MiB), so it pays from ~12 MiB. As in renting skis until the rent
#: would have bought them: a one-off short read never pays for the import, a long block imports at
#: once, and a process reading many files loses at most about the import's cost. Once imported (by
#: anything), every block takes Arrow.
FAST_BYTES = 12 << 20
#: Motion text parsed so far without Arrow because ``pyarrow`` was not imported (see :data:`FAST_BYTES`).
_SLOW_BYTES = 0


def _arrow_csv() -> ModuleType | None:
    """``pyarrow.csv``, imported on the first call; None when it is not installed (or fails to import)."""
    global _CSV
    if _CSV is False:
        try:
            csv = importlib.import_module("pyarrow.csv")
            major = int(importlib.import_module("pyarrow").__version__.split(".")[0])
        except Exception:  # absent, or built for another NumPy: an accelerator never breaks a read
            csv, major = None, 0
        _CSV = csv if major >= 16 else None  # 16: RecordBatch.to_tensor(row_major=True)
    return _CSV


_CSV: ModuleType | None | Literal[False] = False  # False: not looked for yet


class _ArrowLines:
    """Arrow's CSV reader set up for lines of ``C`` space-separated numbers (:meth:`__call__`)."""

    def __init__(self, csv: ModuleType, C: int) -> None:
        pa = importlib.import_module("pyarrow")
        self.C = C
        self.float64 = pa.float64()
        self.error: type[Exception] = pa.ArrowException
        self.buffer_reader, self.py_buffer = pa.BufferReader, pa.py_buffer
        self.read_options = csv.ReadOptions
        # No quoting (a quoted number is no number to loadtxt); null is an empty field only, so an
        # all-null column is one of blanks (a leading or trailing space), never 'NA' or 'nan' text;
        # every column float64, as loadtxt parses it (inferred integers would lose -0 and rounding).
        self.parse_options = csv.ParseOptions(delimiter=" ", quote_char=False)
        self.convert_options = csv.ConvertOptions(
            column_types={f"f{k}": self.float64 for k in range(C + 2)}, null_values=[""],
            strings_can_be_null=False, quoted_strings_can_be_null=False)
        self.read_csv = csv.read_csv

    def __call__(self, data: bytes, start: int = 0, stop: int | None = None) -> NDArray[np.float64] | None:
        """The values of the whole lines ``data[start:stop]``, ``(n, C)``, or None when
        Arrow cannot give exactly what ``loadtxt`` would: then ``loadtxt`` decides, with its messages.

        Accepted: every line split by single spaces into ``C`` float64 fields (after dropping a column
        that is empty on every line, from a space that leads or ends each line) and no empty field.
        Arrow rounds decimal text correctly (fast_float), as ``loadtxt`` does: the same bits.
        """
        text = memoryview(data)[start:stop]  # no copy: Arrow reads the file's own bytes
        # One block for the whole text, so one record batch; single-threaded (see the module docstring).
        options = self.read_options(autogenerate_column_names=True, use_threads=False, block_size=len(text) + 1)
        try:
            table = self.read_csv(self.buffer_reader(self.py_buffer(text)), read_options=options,
                                  parse_options=self.parse_options, convert_options=self.convert_options)
            lo, hi = 0, table.num_columns
            if hi > self.C and table.column(0).null_count == table.num_rows:  # spaces leading every line
                lo += 1
            if hi - lo > self.C and table.column(hi - 1).null_count == table.num_rows:  # ... or ending it
                hi -= 1
            if hi - lo != self.C:
                return None
            batches = table.select(range(lo, hi)).combine_chunks().to_batches()
            # Row-major (n, C) in one C++ pass; a null anywhere (an empty field) raises.
            values = batches[0].to_tensor(null_to_nan=False, row_major=True).to_numpy() if batches else None
        except self.error:  # runs of spaces, tabs between values, a line of another length, a bad number...
            return None
        if values is None or values.dtype != np.float64 or values.shape != (table.num_rows, self.C):
            return None
        return values


def _fast_parser(size: int, C: int) -> _ArrowLines | None:
    """Arrow's parser for a block of ``size`` bytes of ``C``-value lines, or None (``loadtxt`` only).

    ``pyarrow`` is imported here, once :data:`FAST_BYTES` of motion text, this block included, were
    parsed: never at start-up.
    """
    global _SLOW_BYTES
    if "pyarrow.csv" not in sys.modules and _SLOW_BYTES + size < FAST_BYTES:
        _SLOW_BYTES += size
        return None
    csv = _arrow_csv()
    if csv is None:
        return None
    parser = _PARSERS.get(C)
    if parser is None:
        parser = _PARSERS[C] = _ArrowLines(csv, C)
    return parser


_PARSERS: dict[int, _ArrowLines] = {}


def _capacity(data: bytes, pos: int, C: int, declared: int) -> int:
    """Rows to allocate for ``declared`` frames: each value takes at least two bytes (a digit and a
    separator), which caps a wild ``Frames:`` count."""
    return max(0, min(declared, (len(data) - pos) // (2 * C) + 1))


def _chunks(data: bytes, pos: int, C: int) -> Iterator[NDArray[np.float64] | None]:
    """The block's values, ``(n, C)`` per chunk of whole lines; a final None when it is not regular.

    Regular means: every chunk parses, every non-blank line holds exactly ``C``
    values, and every value is within ``+-MAX_VALUE`` (so finite). Blank chunks
    yield nothing.
    """
    end = len(data)
    fast = _fast_parser(end - pos, C)
    while pos < end:
        stop = data.rfind(b"\n", pos, pos + CHUNK_BYTES) + 1 if pos + CHUNK_BYTES < end else end
        whole_lines = stop > pos
        if not whole_lines:  # one line longer than a chunk: take it whole (all frames on one line?)
            stop = data.find(b"\n", pos + CHUNK_BYTES) + 1 or end
        chunk = fast(data, pos, stop) if fast is not None and whole_lines else None
        if chunk is None:  # no fast parse, or one it cannot vouch for: loadtxt decides, as before
            try:
                chunk = _loadtxt(data[pos:stop])
            except ValueError:
                yield None
                return
        pos = stop
        if chunk.size == 0:
            continue
        # max/min rather than abs: no temporary; NaN fails both comparisons, inf the bound
        if chunk.shape[1] != C or not (chunk.max() <= MAX_VALUE and chunk.min() >= -MAX_VALUE):
            yield None
            return
        yield chunk


def _chunked(data: bytes, pos: int, C: int, declared: int) -> NDArray[np.float64] | None:
    """The block parsed chunk by chunk into one preallocated ``(F, C)`` array; None when it is not regular.

    See :func:`_chunks`. Anything irregular returns None without raising, for
    :func:`_whole_block` to report or accept.
    """
    capacity = _capacity(data, pos, C, declared)
    out = np.empty((capacity, C))
    extra: list[NDArray[np.float64]] = []  # frames beyond the declared count (a lenient read)
    rows = 0
    for chunk in _chunks(data, pos, C):
        if chunk is None:
            return None
        room = min(len(chunk), capacity - rows)
        out[rows : rows + room] = chunk[:room]
        rows += room
        if room < len(chunk):
            extra.append(chunk[room:])
    if extra:
        return np.concatenate([out, *extra])
    return out if rows == capacity else out[:rows].copy()


def _streamed(data: bytes, pos: int, C: int, declared: int, sink: FrameSink) -> bool:
    """Feed the block to ``sink``; True when it was regular and held exactly ``declared`` (> 0) rows."""
    if declared == 0 or _capacity(data, pos, C, declared) < declared or not sink.begin(declared):
        return False
    rows = 0
    for chunk in _chunks(data, pos, C):
        if chunk is None or rows + len(chunk) > declared:
            return False
        sink.feed(chunk)
        rows += len(chunk)
    return rows == declared


def _whole_block(src: Source, pos: int, C: int, labels: Sequence[str]) -> NDArray[np.float64]:
    """The original path: one ``loadtxt`` of the whole block, and the token scan for anything it rejects."""
    try:
        values = _loadtxt(src.data[pos:])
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
