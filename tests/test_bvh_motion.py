"""The BVH motion block parser: the chunked pass against the original whole-block path.

Every case runs with a tiny chunk size, so chunk boundaries fall inside the
block, and must give bit-identical values, or the identical error, to
``_whole_block`` (the parser as it was: one ``loadtxt`` call and the token scan).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion
from mocapcompress.errors import FormatError
from mocapcompress_bvh import _motion
from mocapcompress_bvh._hierarchy import Source

C = 6
LABELS = [f"J{c // 3} {'XYZ'[c % 3]}rotation" for c in range(C)]


def _block(lines: list[str], frames: int | None = None, newline: str = "\n") -> tuple[Source, int]:
    """A Source holding a MOTION section; returns it and the offset just past ``MOTION``."""
    head = f"MOTION{newline}Frames: {len(lines) if frames is None else frames}{newline}Frame Time: 0.01{newline}"
    text = "HIERARCHY" + newline + head + newline.join(lines)
    return Source("x.bvh", text.encode()), len("HIERARCHY" + newline + "MOTION")


def _both(src: Source, pos: int, lenient: bool = True) -> tuple[bytes | str, bytes | str]:
    """(values and shape, or the error text) of the chunked parser and of the original whole-block path."""
    out: list[bytes | str] = []
    chunked = _motion._chunked
    for whole in (False, True):
        # The original path is what parse_motion does when the chunked pass declines: make it decline.
        _motion._chunked = (lambda *args: None) if whole else chunked  # type: ignore[assignment]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                values = _motion.parse_motion(src, pos, C, LABELS, lenient=lenient).values
            out.append(values.tobytes() + repr(values.shape).encode())
        except FormatError as exc:
            out.append(str(exc))
        finally:
            _motion._chunked = chunked  # type: ignore[assignment]
    return out[0], out[1]


def _header_end(src: Source, pos: int) -> int:
    """Offset just past the Frame Time value (where the value block starts)."""
    _, _, pos = _motion._header_value(src, _motion._FRAMES, pos, "Frames:")
    _, _, pos = _motion._header_value(src, _motion._FRAME_TIME, pos, "Frame Time:")
    return pos


@pytest.fixture(autouse=True)
def tiny_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_motion, "CHUNK_BYTES", 40)  # a few lines per chunk


def _rows(n: int, seed: int = 0) -> list[str]:
    rng = np.random.default_rng(seed)
    values = rng.normal(0, 50, (n, C))
    values[::3, 1] = -0.0
    return [" ".join(f"{v:.6f}" for v in row) for row in values]


ODD_VALUES = ["1e-5", "-0", "+3.5", ".25", "7.", "1E+2", "-0.000000", "123456789.123456789", "0.1000000000000000055511"]


@pytest.mark.parametrize("case", [
    "plain", "crlf", "tabs", "blank_lines", "trailing_spaces", "odd_numbers", "one_line", "mac_cr", "one_frame",
    "no_final_newline",
])
def test_values_are_bit_identical_to_the_whole_block_path(case: str) -> None:
    lines = _rows(25)
    newline = "\n"
    if case == "crlf":
        newline = "\r\n"
    elif case == "tabs":
        lines = [line.replace(" ", "\t") for line in lines]
    elif case == "blank_lines":
        lines = [*lines[:5], "", "   ", *lines[5:], ""]
    elif case == "trailing_spaces":
        lines = [line + "   " for line in lines]
    elif case == "odd_numbers":
        lines = [" ".join(ODD_VALUES[(i + k) % len(ODD_VALUES)] for k in range(C)) for i in range(20)]
    elif case == "one_line":
        lines = [" ".join(lines)]
        src, pos = _block(lines, frames=25)
        chunked, whole = _both(src, pos)
        assert chunked == whole and isinstance(chunked, bytes)
        return
    elif case == "mac_cr":
        newline = "\r"
    elif case == "one_frame":
        lines = lines[:1]
    elif case == "no_final_newline":
        lines = [*lines, lines[0]]
    src, pos = _block(lines, frames=sum(1 for x in lines if x.strip()), newline=newline)
    chunked, whole = _both(src, pos)
    assert chunked == whole
    if case != "mac_cr":  # old Mac line ends: the scan decides, as before
        assert isinstance(chunked, bytes)


@pytest.mark.parametrize("defect", ["word", "nan", "inf", "huge", "short", "long", "glued", "comma"])
@pytest.mark.parametrize("where", [0, 7, 24])
def test_a_defect_in_any_chunk_gives_the_original_message(defect: str, where: int) -> None:
    lines = _rows(25)
    tokens = lines[where].split()
    if defect == "word":
        tokens[3] = "abc"
    elif defect == "nan":
        tokens[2] = "nan"
    elif defect == "inf":
        tokens[5] = "-inf"
    elif defect == "huge":
        tokens[0] = "1e200"
    elif defect == "short":
        tokens = tokens[:-1]
    elif defect == "long":
        tokens.append("1.0")
    elif defect == "glued":
        tokens[1] = tokens[1] + "-2.5"
    elif defect == "comma":
        tokens[4] = tokens[4] + ","
    lines[where] = " ".join(tokens)
    src, pos = _block(lines)
    chunked, whole = _both(src, pos)
    assert isinstance(chunked, str) and chunked == whole
    assert chunked.startswith(f"x.bvh:{where + 5}:")  # HIERARCHY, MOTION, Frames, Frame Time: line 5 is frame 1


@pytest.mark.parametrize("frames", [0, 10, 25, 40, 10**15])
def test_a_wrong_frames_count_reads_the_data_leniently_and_fails_otherwise(frames: int) -> None:
    lines = _rows(25)
    src, pos = _block(lines, frames=frames)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        motion = _motion.parse_motion(src, pos, C, LABELS, lenient=True)
    assert motion.values.shape == (25, C) and motion.values.flags.c_contiguous
    assert motion.values.tobytes() == _motion._whole_block(src, _header_end(src, pos), C, LABELS).tobytes()
    if frames != 25:
        with pytest.raises(FormatError, match=f"Frames: says {frames} but the motion block holds 25 frames"):
            _motion.parse_motion(src, pos, C, LABELS)


def test_an_empty_block_is_the_original_error() -> None:
    src, pos = _block(["", "  "], frames=3)
    chunked, whole = _both(src, pos)
    assert chunked == whole and "holds no frames" in str(chunked)


def test_the_result_owns_no_oversized_buffer() -> None:
    # Frames: too large, read leniently: the values must not keep the preallocated rows alive.
    src, pos = _block(_rows(5), frames=1000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        values = _motion.parse_motion(src, pos, C, LABELS, lenient=True).values
    assert values.shape == (5, C) and (values.base is None or values.base.nbytes == values.nbytes)


@pytest.mark.realdata
def test_shared_bvh_files_read_identically_with_small_chunks(
    shared_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from mocapcompress_bvh import _read

    files = sorted((shared_data / "bvh").glob("*.bvh"))[:8]
    assert files
    for path in files:
        data = path.read_bytes()
        src = Source(str(path), data)
        end = _read.motion_offset(data)
        h = _read.parse_hierarchy(src, end)
        labels = [""] * h.num_channels
        monkeypatch.setattr(_motion, "CHUNK_BYTES", 1 << 16)
        chunked = _motion.parse_motion(src, end, h.num_channels, labels, lenient=True).values
        whole = _motion._whole_block(src, _header_end(src, end), h.num_channels, labels)
        assert chunked.shape == whole.shape and chunked.tobytes() == whole.tobytes(), path.name
    assert conversion.read(files[0]).num_frames > 0
