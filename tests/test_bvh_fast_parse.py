"""The BVH motion block through Arrow's CSV reader (the optional ``fast`` extra) against ``loadtxt``.

Arrow may only speed the parse up: for every input the read must give the
bits, or the one-line error with line and column, that the ``loadtxt`` path
gives. Each case reads twice, once with the fast path forced (``FAST_BYTES =
0``, so even a tiny block takes it) and once with it disabled, as when
``pyarrow`` is not installed.
"""

from __future__ import annotations

import sys
import threading
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mocapcompress import conversion
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip
from mocapcompress_bvh import _motion, _read
from mocapcompress_bvh._hierarchy import Source

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
WALK = FIXTURES / "walk.bvh"

try:
    import pyarrow.csv  # noqa: F401
except ImportError:  # the fast extra is not installed: only the fallback tests run
    HAVE_ARROW = False
else:
    HAVE_ARROW = True
needs_arrow = pytest.mark.skipif(not HAVE_ARROW, reason="pyarrow (the 'fast' extra) is not installed")

#: A two-joint hierarchy (root: 6 channels, child: 3): 9 values per frame.
HEAD = b"""HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
"""
C = 9


def _outcome(path: Path, fast: bool, lenient: bool = False) -> bytes | str:
    """The clip's arrays and metadata as bytes, or the error and warning text, of one read of ``path``."""
    with pytest.MonkeyPatch.context() as m:
        if fast:
            m.setattr(_motion, "FAST_BYTES", 0)
        else:
            m.setattr(_motion, "_fast_parser", lambda size, C: None)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                clip = conversion.read(path, sparse=False, lenient=lenient)
        except FormatError as exc:
            return f"FormatError: {exc}"
    assert isinstance(clip, Clip)
    notes = "".join(str(w.message) for w in caught)
    return (clip.rotations.tobytes() + clip.translations.tobytes() + repr(clip.rotations.shape).encode()
            + repr(sorted(clip.metadata.items())).encode() + notes.encode())


def _same_both_ways(path: Path, lenient: bool = False) -> bytes | str:
    fast, slow = _outcome(path, True, lenient), _outcome(path, False, lenient)
    assert fast == slow
    return fast


def _accepted(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Rows of each chunk Arrow's parser vouched for (its None answers left out), filled as reads run."""
    rows: list[int] = []
    real = _motion._ArrowLines.__call__

    def counting(self: _motion._ArrowLines, data: bytes, start: int = 0, stop: int | None = None) -> np.ndarray | None:
        values = real(self, data, start, stop)
        if values is not None:
            rows.append(len(values))
        return values

    monkeypatch.setattr(_motion._ArrowLines, "__call__", counting)
    return rows


def _file(tmp_path: Path, lines: list[str], frames: int | None = None, newline: str = "\n") -> Path:
    path = tmp_path / "x.bvh"
    head = f"Frames: {len(lines) if frames is None else frames}{newline}Frame Time: 0.01{newline}"
    path.write_bytes(HEAD.replace(b"\n", newline.encode()) + head.encode() + newline.join(lines).encode() + b"\n")
    return path


def _rows(n: int, seed: int = 0) -> list[str]:
    rng = np.random.default_rng(seed)
    values = rng.normal(0, 60, (n, C))
    values[::4, 2] = -0.0
    return [" ".join(f"{v:.6f}" for v in row) for row in values]


@pytest.fixture(autouse=True)
def _stream_small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "STREAM_BYTES", 0)  # the streamed path, as a long file takes it
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 1 << 10)  # several chunks per small file


@needs_arrow
def test_a_regular_block_takes_the_fast_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = _accepted(monkeypatch)
    path = _file(tmp_path, _rows(300))
    _same_both_ways(path)
    assert sum(rows) == 300 and len(rows) > 1  # every chunk, in the fast read only


@needs_arrow
@pytest.mark.parametrize("case", ["trailing_space", "leading_space", "crlf", "crlf_trailing", "blank_lines",
                                  "no_final_newline", "exponents"])
def test_accepted_oddities_read_to_the_same_bits(case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    lines, newline = _rows(60), "\n"
    if case == "trailing_space":  # most CMU files
        lines = [line + " " for line in lines]
    elif case == "leading_space":
        lines = [" " + line for line in lines]
    elif case == "crlf":
        newline = "\r\n"
    elif case == "crlf_trailing":
        lines, newline = [line + " " for line in lines], "\r\n"
    elif case == "blank_lines":
        lines = [*lines[:20], "", *lines[20:], ""]
    elif case == "exponents":
        lines = [" ".join(t.replace("0000", "e-2") if k % 2 else t for k, t in enumerate(line.split()))
                 for line in lines]
    rows = _accepted(monkeypatch)
    path = _file(tmp_path, lines, frames=60, newline=newline)
    assert isinstance(_same_both_ways(path), bytes)
    assert sum(rows) == 60  # Arrow took every row


@pytest.mark.parametrize("case", ["mixed_trailing", "tabs", "double_spaces", "space_only_line", "one_line", "quoted",
                                  "mac_cr", "word_ends_every_line", "value_ends_every_line", "value_starts_every_line"])
def test_what_arrow_cannot_take_falls_back_to_the_same_result(case: str, tmp_path: Path) -> None:
    lines, newline = _rows(60), "\n"
    if case == "mixed_trailing":  # as in CMU 05_06.bvh
        lines = [line + " " * (i % 2) for i, line in enumerate(lines)]
    elif case == "tabs":
        lines = [line.replace(" ", "\t") for line in lines]
    elif case == "double_spaces":
        lines = [line.replace(" ", "  ") for line in lines]
    elif case == "space_only_line":
        lines = [*lines[:30], "  ", *lines[30:]]
    elif case == "one_line":  # every frame on one line: an accepted oddity of the loadtxt path
        lines = [" ".join(lines)]
    elif case == "quoted":  # a quoted number is text to loadtxt and the scan, and must stay so
        lines[7] = " ".join(['"1.5"', *lines[7].split()[1:]])
    elif case == "mac_cr":  # old Mac line ends: one long line to the chunker, the scan decides
        newline = "\r"
    elif case == "word_ends_every_line":  # a column Arrow could take for nulls: an error all the same
        lines = [line + " NA" for line in lines]
    elif case == "value_ends_every_line":  # C + 1 values: only an all-blank column may be dropped
        lines = [line + " 1.5" for line in lines]
    elif case == "value_starts_every_line":
        lines = ["1.5 " + line for line in lines]
    path = _file(tmp_path, lines, frames=60, newline=newline)
    _same_both_ways(path)


@pytest.mark.parametrize("defect", ["word", "nan", "nan_payload", "inf", "huge", "overflow", "short", "long",
                                    "empty_field", "comma", "NA", "hex", "underscore"])
@pytest.mark.parametrize("where", [0, 37, 59])
def test_a_defect_gives_the_loadtxt_paths_message(defect: str, where: int, tmp_path: Path) -> None:
    lines = _rows(60)
    tokens = lines[where].split()
    bad = {"word": "abc", "nan": "nan", "nan_payload": "nan(7)", "inf": "-inf", "huge": "1e200",
           "overflow": "1e400", "comma": "1,5", "NA": "NA", "hex": "0x1p3", "underscore": "1_0"}
    if defect in bad:
        tokens[4] = bad[defect]
    elif defect == "short":
        tokens = tokens[:-1]
    elif defect == "long":
        tokens.append("1.0")
    elif defect == "empty_field":
        tokens[3] = ""
    lines[where] = " ".join(tokens)
    path = _file(tmp_path, lines)
    got = _same_both_ways(path)
    if defect not in ("empty_field", "underscore"):  # a doubled space is fine; Python's float() takes 1_0
        assert isinstance(got, str) and f"x.bvh:{where + 19}:" in got  # line 19 holds frame 1


@pytest.mark.parametrize("frames", [40, 80])
def test_a_wrong_frames_count_warns_or_fails_the_same(frames: int, tmp_path: Path) -> None:
    path = _file(tmp_path, _rows(60), frames=frames)
    assert isinstance(_same_both_ways(path), str)
    assert isinstance(_same_both_ways(path, lenient=True), bytes)


_TOKENS = st.sampled_from(["1", "-0", "0.5", "-12.25", "1e3", "1E-3", ".5", "5.", "+2", "nan", "inf", "x", "1e400",
                           '"3"', "0x10", "1,5", "NA", ""])
_SEPARATORS = st.sampled_from([" ", " ", " ", "  ", "\t", " \t"])


@needs_arrow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(st.tuples(_TOKENS, _SEPARATORS), min_size=C - 1, max_size=C + 1), min_size=1, max_size=4),
       st.sampled_from(["", " ", "\t"]), st.sampled_from(["\n", "\r\n"]))
def test_random_lines_read_the_same_either_way(tmp_path: Path, odd: list[list[tuple[str, str]]], tail: str,
                                               newline: str) -> None:
    lines = _rows(40)
    for k, tokens in enumerate(odd):  # a few odd lines spread over the block, the rest regular
        lines[k * 9 + 3] = "".join(t + s for t, s in tokens).rstrip(" \t") + tail
    _same_both_ways(_file(tmp_path, lines, frames=40, newline=newline))


def test_without_pyarrow_the_loadtxt_path_reads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyarrow.csv", None)  # `import pyarrow.csv` raises ImportError
    monkeypatch.setattr(_motion, "_CSV", False)  # not looked for yet
    monkeypatch.setattr(_motion, "FAST_BYTES", 0)
    assert _motion._fast_parser(1 << 30, C) is None
    clip = conversion.read(_file(tmp_path, _rows(50)), sparse=False)
    assert clip.num_frames == 50
    with pytest.raises(FormatError, match=r"x\.bvh:21:\d+: non-numeric value 'abc' in frame 3, channel 1"):
        conversion.read(_file(tmp_path, [*_rows(2), "abc" + " 1" * (C - 1)]), sparse=False)


def test_fixtures_read_the_same_either_way() -> None:
    files = sorted(FIXTURES.rglob("*.bvh"))
    assert WALK in files
    for path in files:
        _same_both_ways(path)


@needs_arrow
@pytest.mark.realdata
def test_shared_files_parse_to_loadtxts_bits(shared_data: Path) -> None:
    import pyarrow.csv as csv

    files = sorted((shared_data / "bvh").glob("*.bvh"))
    assert len(files) >= 50
    took = 0
    for path in files:
        data = path.read_bytes()
        start = data.index(b"\n", data.lower().index(b"frame time")) + 1
        block = data[start:]
        C = _read.parse_hierarchy(Source(str(path), data), _read.motion_offset(data)).num_channels
        values = _motion._ArrowLines(csv, C)(block)
        if values is None:
            continue
        took += 1
        expected = _motion._loadtxt(block)
        assert values.shape == expected.shape, path.name
        assert np.array_equal(values, expected) and np.ascontiguousarray(values).tobytes() == expected.tobytes()
    assert took >= 46  # all but the few with runs of spaces, tabs or mixed trailing spaces


@needs_arrow
@pytest.mark.realdata
def test_shared_files_read_the_same_either_way(shared_data: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 1 << 16)  # chunk boundaries inside every file
    rows = _accepted(monkeypatch)
    frames = 0
    for path in sorted((shared_data / "bvh").glob("*.bvh")):
        got = _same_both_ways(path, lenient=True)
        frames += conversion.read(path, sparse=False, lenient=True).num_frames if isinstance(got, bytes) else 0
    assert sum(rows) > 0.95 * frames  # the fast path did nearly all the work


def _arrow(modules: set[str]) -> set[str]:
    return {m for m in modules if m.partition(".")[0] == "pyarrow"}


def test_start_up_and_short_reads_do_not_import_pyarrow(tmp_path: Path, modules_after: Callable[[str], set[str]]
                                                         ) -> None:
    assert _arrow(modules_after("import io\nfrom mocapcompress.cli import main\nassert main(['--help'], io.StringIO(), "
                                "io.StringIO()) == 0")) == set()
    out = tmp_path / "w.glb"
    code = (f"import io\nfrom mocapcompress.cli import main\nassert main(['convert', {str(WALK)!r}, {str(out)!r}], "
            "io.StringIO(), io.StringIO()) == 0")
    assert _arrow(modules_after(code)) == set()  # a short block: the import would cost more than Arrow saves


@needs_arrow
def test_pyarrow_is_imported_once_enough_motion_text_was_parsed(modules_after: Callable[[str], set[str]]) -> None:
    # walk.bvh's block is ~39 KB: with the threshold at 2.5 blocks the third read imports pyarrow.
    code = ("import mocapcompress as mc, sys\nfrom mocapcompress_bvh import _motion\n"
            f"data = open({str(WALK)!r}, 'rb').read()\nblock = len(data) - data.index(b'Frame Time')\n"
            "_motion.FAST_BYTES = int(2.5 * block)\nseen = []\n"
            f"for _ in range(4):\n    mc.read({str(WALK)!r}); seen.append('pyarrow.csv' in sys.modules)\n"
            "assert seen == [False, False, True, True], seen\n")
    assert "pyarrow.csv" in modules_after(code)


@pytest.mark.parametrize("seconds, threads", [(1e-9, False), (30e-9, True)])
def test_the_tan_thread_runs_only_where_tan_is_slow(seconds: float, threads: bool, monkeypatch: pytest.MonkeyPatch,
                                                     thread_starts: list[threading.Thread]) -> None:
    # NumPy's SIMD tan (~1 ns a value) makes a thread cost more than it hides; a scalar one (~30 ns) does not.
    monkeypatch.setattr(_read, "_TAN_SECONDS", seconds)
    monkeypatch.setattr(_read, "OVERLAP_SECONDS", 1e-3)
    monkeypatch.setattr(_read, "spare_cpu", lambda: True)
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 1 << 20)
    frames = _read._Frames(_read.parse_hierarchy(_source(WALK), _read.motion_offset(WALK.read_bytes())))
    assert frames.begin(100_000)
    # A 1 MiB chunk of the 96-channel benchmark file holds ~90,000 angles.
    assert frames.overlap == int(1e-3 / seconds) and (frames.overlap <= 90_000) == threads
    monkeypatch.setattr(_read, "OVERLAP_VALUES", 1 if threads else 10**12)  # walk.bvh's chunks are short
    fast, slow = _outcome(WALK, True), _outcome(WALK, False)
    assert fast == slow and bool(thread_starts) == threads


def _source(path: Path) -> Source:
    return Source(str(path), path.read_bytes())


def test_tan_seconds_is_measured_once(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "_TAN_SECONDS", None)
    first = _read.tan_seconds()
    assert 0 < first < 1e-6 and _read.tan_seconds() == first
    monkeypatch.setattr(_read, "OVERLAP_VALUES", None)
    assert _read.overlap_values() == max(1, int(_read.OVERLAP_SECONDS / first))


@pytest.mark.parametrize("shape", [(10_000, 36, 4), (4097, 3, 4), (1, 1, 4), (0, 5, 4)])
def test_squared_norms_are_einsums_bits(shape: tuple[int, int, int]) -> None:
    from mocapcompress import model

    rng = np.random.default_rng(3)
    r = rng.normal(size=shape) * rng.uniform(0, 3, size=shape)
    for view in (r, r[::2], r[:, ::-1]):
        got = model._squared_norms(view)
        assert got.shape == view.shape[:2] and got.tobytes() == np.einsum("fjc,fjc->fj", view, view).tobytes()


def _misfit_as_before(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """``orientation._mirror_misfit`` as it was written before its temporaries went in place."""
    norms = np.einsum("kc,kc->k", points, points)
    mirrored = points[None] - 2.0 * (points @ normals.T).T[:, :, None] * normals[:, None, :]
    dots = (mirrored.reshape(-1, 3) @ points.T).reshape(len(normals), len(points), len(points))
    sq = norms[None, :, None] + norms[None, None, :] - 2.0 * dots
    return np.sqrt(np.maximum(sq.min(axis=2), 0.0)).mean(axis=1)


def test_mirror_misfit_keeps_its_bits() -> None:
    from mocapcompress import orientation
    from mocapcompress.testing import make_skeleton

    rng = np.random.default_rng(5)
    skeleton = make_skeleton(chain=6, branches=5)  # the benchmark's: no axis fits, all 259 normals are tried
    clouds = [orientation.rest_positions(skeleton), rng.normal(size=(36, 3)), rng.normal(size=(400, 3))]
    for points in clouds:
        got = orientation._mirror_misfit(points, orientation._MIRRORS)
        assert got.tobytes() == _misfit_as_before(points, orientation._MIRRORS).tobytes()
