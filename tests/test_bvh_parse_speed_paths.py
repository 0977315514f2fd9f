"""The BVH reader's streamed path (values go to the clip's arrays chunk by chunk) against the plain path.

The plain path is the reader with streaming declined (``_Frames.begin`` returns
False): the whole ``(F, C)`` block is parsed, then converted. Both must give
bit-identical clips (signed zeros included: the Euler angle reduction is decided
per block of frames, so the streamed path must keep the same block boundaries
however the chunks fall), and the identical one-line error, with line and
column, when a number is bad.
"""

from __future__ import annotations

import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip
from mocapcompress_bvh import _motion, _read

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
SPARE_CPU = _read.spare_cpu  # the real test, before the fixture below replaces it
WALK = FIXTURES / "walk.bvh"


@pytest.fixture(autouse=True)
def stream_everything(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "STREAM_BYTES", 0)  # the fixtures are small: stream them all the same
    monkeypatch.setattr(_read, "spare_cpu", lambda: True)  # the tan thread, whatever the load


def _read_both(path: Path, monkeypatch: pytest.MonkeyPatch, lenient: bool = False) -> tuple[Clip, Clip, int]:
    """(streamed clip, plain clip, rows the streamed read fed to its sink while parsing)."""
    fed = 0
    real_feed = _read._Frames.feed
    real_streamed = _motion._streamed

    def streamed_feed(self: _read._Frames, values: np.ndarray) -> None:
        nonlocal fed
        fed += len(values)
        real_feed(self, values)

    def counting(data: bytes, pos: int, C: int, declared: int, sink: _motion.FrameSink) -> bool:
        with monkeypatch.context() as m:  # only what the parse streams, not the plain conversion after it
            m.setattr(_read._Frames, "feed", streamed_feed)
            return real_streamed(data, pos, C, declared, sink)

    with monkeypatch.context() as m:
        m.setattr(_motion, "_streamed", counting)
        streamed = conversion.read(path, sparse=False, lenient=lenient)
    streamed_fed = fed
    with monkeypatch.context() as m:
        m.setattr(_read._Frames, "begin", lambda self, frames: False)
        plain = conversion.read(path, sparse=False, lenient=lenient)
    assert isinstance(streamed, Clip) and isinstance(plain, Clip)
    return streamed, plain, streamed_fed


def _same(a: Clip, b: Clip) -> None:
    for what in ("rotations", "translations"):
        x, y = getattr(a, what), getattr(b, what)
        assert x.shape == y.shape and x.tobytes() == y.tobytes(), what
    assert a.metadata == b.metadata and a.fps == b.fps


@pytest.mark.parametrize("chunk, block", [(40, 7), (300, 16), (1 << 22, 512)])
def test_streamed_clip_is_bit_identical_to_the_plain_one(chunk: int, block: int,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    # Small chunks end inside blocks (the remainder waits for the next chunk); small blocks make many.
    monkeypatch.setattr(_motion, "CHUNK_BYTES", chunk)
    monkeypatch.setattr(_read, "BLOCK", block)
    streamed, plain, fed = _read_both(WALK, monkeypatch)
    assert fed == streamed.num_frames == 180  # it did stream, every row
    _same(streamed, plain)


def _with_turns(tmp_path: Path) -> Path:
    """walk.bvh with angles beyond +-360 degrees in a few frames (the reduction's blocks) and -0 elsewhere."""
    lines = WALK.read_bytes().split(b"\n")
    start = next(i for i, line in enumerate(lines) if line.startswith(b"Frame Time")) + 1
    for f in (3, 40, 41, 150):
        values = lines[start + f].split()
        values[3] = b"725.5"  # Hips Zrotation: two turns and a bit
        values[7] = b"-400"
        lines[start + f] = b" ".join(values)
    path = tmp_path / "turns.bvh"
    path.write_bytes(b"\n".join(lines))
    return path


def test_signed_zeros_follow_the_same_blocks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _with_turns(tmp_path)
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 500)  # about two lines a chunk: never on a block boundary
    monkeypatch.setattr(_read, "BLOCK", 8)
    streamed, plain, fed = _read_both(path, monkeypatch)
    assert fed == 180
    _same(streamed, plain)
    # The reduction did change signed zeros somewhere, so the blocks matter: with blocks of 180 frames
    # (one block, reduced throughout) the plain path gives other bits.
    monkeypatch.setattr(_read, "BLOCK", 180)
    with monkeypatch.context() as m:
        m.setattr(_read._Frames, "begin", lambda self, frames: False)
        one_block = conversion.read(path, sparse=False)
    assert one_block.rotations.tobytes() != plain.rotations.tobytes()
    assert np.array_equal(one_block.rotations, plain.rotations)  # equal as numbers: only zeros' signs differ


@pytest.mark.parametrize("frame, token", [(2, b"abc"), (170, b"1.2.3"), (170, b"nan"), (179, b"-inf"), (90, b"1e999")])
def test_a_bad_number_late_in_the_block_gives_the_plain_error(frame: int, token: bytes, tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    lines = WALK.read_bytes().split(b"\n")
    start = next(i for i, line in enumerate(lines) if line.startswith(b"Frame Time")) + 1
    values = lines[start + frame - 1].split()
    values[0] = token
    lines[start + frame - 1] = b" ".join(values)
    path = tmp_path / "walk.bvh"
    path.write_bytes(b"\n".join(lines))
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 300)  # rows before the bad one were already streamed
    messages = []
    for stream in (True, False):
        with monkeypatch.context() as m:
            if not stream:
                m.setattr(_read._Frames, "begin", lambda self, frames: False)
            with pytest.raises(FormatError) as info:
                conversion.read(path)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
    line = start + frame  # 1-based line of the bad frame
    kind = "non-numeric" if token in (b"abc", b"1.2.3") else "non-finite" if token != b"1e999" else None
    assert messages[0].startswith(f"{path}:{line}:1: ")
    if kind:
        assert f"{kind} value '{token.decode()}' in frame {frame}, channel 1 (Hips Xposition)" in messages[0]


def test_a_frames_count_below_the_data_falls_back_with_the_lenient_warning(tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "short.bvh"
    path.write_bytes(WALK.read_bytes().replace(b"Frames: 180", b"Frames: 170"))
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 300)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        streamed, plain, _ = _read_both(path, monkeypatch, lenient=True)
    assert streamed.num_frames == plain.num_frames == 180
    _same(streamed, plain)
    said = [str(w.message) for w in caught if "Frames: says 170" in str(w.message)]
    assert len(said) == 2 and said[0] == said[1]  # one per read, the same words


def test_a_joint_with_two_rotation_channels_is_not_streamed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = WALK.read_bytes()
    # Spine: 3 rotation channels -> 2 (its third value per frame dropped from every line).
    text = text.replace(b"CHANNELS 3 Zrotation Xrotation Yrotation", b"CHANNELS 2 Zrotation Xrotation", 1)
    lines = text.split(b"\n")
    start = next(i for i, line in enumerate(lines) if line.startswith(b"Frame Time")) + 1
    for i in range(start, len(lines)):
        values = lines[i].split()
        if values:
            lines[i] = b" ".join(values[:8] + values[9:])
    path = tmp_path / "two.bvh"
    path.write_bytes(b"\n".join(lines))
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 300)
    streamed, plain, fed = _read_both(path, monkeypatch)
    assert fed == 0  # declined: converted over all frames at once, as before
    _same(streamed, plain)


@pytest.mark.realdata
def test_small_blocks_take_the_plain_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "STREAM_BYTES", 180 * 48 * 8 + 1)  # walk.bvh: 180 frames of 48 values, one byte short
    streamed, plain, fed = _read_both(WALK, monkeypatch)
    assert fed == 0
    _same(streamed, plain)
    monkeypatch.setattr(_read, "STREAM_BYTES", 180 * 48 * 8)
    assert _read_both(WALK, monkeypatch)[2] == 180


@pytest.mark.realdata
def test_every_shared_bvh_reads_the_same_streamed_and_plain(shared_data: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    files = sorted((shared_data / "bvh").glob("*.bvh"))
    assert files, f"no BVH files in {shared_data / 'bvh'}"
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 1 << 15)  # several chunks per file, ending mid-block
    streamed_any = False
    for path in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            streamed, plain, fed = _read_both(path, monkeypatch)
        streamed_any |= fed > 0
        _same(streamed, plain)
    assert streamed_any


@pytest.mark.parametrize("chunk, block", [(300, 8), (2000, 16), (1 << 20, 512)])
def test_tangents_on_a_thread_give_the_same_bits(tmp_path: Path, chunk: int, block: int,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 thread_starts: list[threading.Thread]) -> None:
    # Every chunk's np.tan on a thread of its own (overlapping the next chunk's parse), turns included.
    monkeypatch.setattr(_read, "OVERLAP_VALUES", 1)
    monkeypatch.setattr(_motion, "CHUNK_BYTES", chunk)
    monkeypatch.setattr(_read, "BLOCK", block)
    for path in (WALK, _with_turns(tmp_path)):
        thread_starts.clear()
        streamed, plain, fed = _read_both(path, monkeypatch)
        assert fed == 180 and thread_starts
        _same(streamed, plain)


@pytest.mark.realdata
def test_every_shared_bvh_reads_the_same_with_tangents_on_threads(shared_data: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "OVERLAP_VALUES", 1)
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 1 << 16)
    for path in sorted((shared_data / "bvh").glob("*.bvh")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            streamed, plain, _ = _read_both(path, monkeypatch)
        _same(streamed, plain)


def test_a_busy_machine_reads_serially(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_read, "spare_cpu", SPARE_CPU)
    monkeypatch.setattr(_read.os, "getloadavg", lambda: (64.0, 64.0, 64.0))
    assert not _read.spare_cpu()
    monkeypatch.setattr(_read.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert _read.spare_cpu() == (len(_read.os.sched_getaffinity(0)) >= 2)
