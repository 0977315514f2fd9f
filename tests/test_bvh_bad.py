"""Bad BVH input: one defect per file in fixtures/bad/, golden messages, and the CLI contract."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from mocapcompress import conversion
from mocapcompress.cli import main
from mocapcompress.errors import FormatError

BAD = Path(__file__).resolve().parents[1] / "fixtures" / "bad"

#: fixture -> "line:column: message" (the message is prefixed by the file's path).
GOLDEN = {
    "empty.bvh": "1:1: empty file: expected 'HIERARCHY'",
    "binary_garbage.bvh": "2:1: binary data (byte 0x1a), not a BVH text file",
    "not_bvh.bvh": "1:1: expected 'HIERARCHY' at the start of a BVH file, found 'ROOT'",
    "truncated_hierarchy.bvh": "9:43: unexpected end of file in joint 'Spine' (the hierarchy is truncated)",
    "unbalanced_braces.bvh": "15:1: unbalanced braces: joint 'Hips' (line 2) is not closed before MOTION",
    "extra_brace.bvh": "16:1: unbalanced braces: '}' without a matching '{'",
    "missing_motion.bvh": "15:2: expected MOTION after the hierarchy, found the end of the file",
    "stray_token.bvh": "8:17: unexpected number '7' in joint 'Spine'",
    "unknown_keyword.bvh": "9:3: unknown keyword 'SCALE' in joint 'Spine' "
    "(expected OFFSET, CHANNELS, JOINT, End Site or '}')",
    "channels_count.bvh": "10:3: CHANNELS in joint 'Spine' declares 4 channels but lists 3: 'End' is not a channel name",
    "channels_too_many.bvh": "9:34: CHANNELS in joint 'Spine' declares 2 channels but lists more names",
    "unknown_channel.bvh": "9:34: unknown channel 'Wrotation' in joint 'Spine' "
    "(channels are Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation)",
    "offset_not_number.bvh": "8:12: OFFSET value must be a number, found 'ten'",
    "duplicate_joint.bvh": "6:8: duplicate joint name 'Hips' (first defined on line 2)",
    "motion_line_short.bvh": "20:18: frame 2 has 8 values, expected 9 (one per channel)",
    "motion_line_long.bvh": "20:21: frame 2 has 10 values, expected 9 (one per channel)",
    "non_numeric.bvh": "20:12: non-numeric value 'abc' in frame 2, channel 6 (Hips Xrotation)",
    "nan_value.bvh": "21:15: non-finite value 'nan' in frame 3, channel 7 (Spine Zrotation)",
    "inf_value.bvh": "21:11: non-finite value '-inf' in frame 3, channel 5 (Hips Yrotation)",
    "frame_time_zero.bvh": "18:13: Frame Time must be a positive number of seconds, found '0'",
    "frame_time_negative.bvh": "18:13: Frame Time must be a positive number of seconds, found '-0.033333'",
    "frames_mismatch.bvh": "17:9: Frames: says 4 but the motion block holds 3 frames "
    "(the reader option lenient=true accepts the data as it is)",
}

#: Sparse BVHs whose sidecar disagrees: the error names the sidecar (and its line).
GOLDEN_SIDECAR = {
    "sidecar_bad_json.bvh": "10:3: invalid JSON in the sidecar: Expecting ',' delimiter",
    "sidecar_key_count.bvh": "11: the sidecar lists 2 keys but the BVH holds 3 frames (one frame per key)",
    "sidecar_unsorted.bvh": "11: keys are not strictly increasing: keys[0] = 5, keys[1] = 0",
    "sidecar_out_of_range.bvh": "11: key frame index 12 (keys[2]) is outside the source frames 0..9",
    "sidecar_fps.bvh": "6: sidecar fps 24 disagrees with the BVH Frame Time 0.033333 s (30 fps)",
}


def test_every_bad_bvh_fixture_has_a_golden_message() -> None:
    on_disk = {p.name for p in BAD.glob("*.bvh")}
    assert on_disk == set(GOLDEN) | set(GOLDEN_SIDECAR)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_message(name: str) -> None:
    path = BAD / name
    with pytest.raises(FormatError) as info:
        conversion.read(path)
    assert str(info.value) == f"{path}:{GOLDEN[name]}"
    assert info.value.path == str(path) and info.value.line is not None and info.value.column is not None


@pytest.mark.parametrize("name", sorted(GOLDEN_SIDECAR))
def test_golden_sidecar_message(name: str) -> None:
    path = BAD / name
    sidecar = path.with_name(path.stem + ".keys.json")
    with pytest.raises(FormatError) as info:
        conversion.read(path)
    assert str(info.value) == f"{sidecar}:{GOLDEN_SIDECAR[name]}"
    # The BVH itself is valid: without the sidecar it reads as its 3 stored poses.
    assert conversion.read(path, sparse=False).num_frames == 3


def test_given_sidecar_path_that_does_not_exist(tmp_path: Path) -> None:
    missing = tmp_path / "nope.keys.json"
    with pytest.raises(FormatError) as info:
        conversion.read(BAD / "sidecar_key_count.bvh", keys=str(missing))
    assert str(info.value) == f"{missing}: sidecar not found (reader option keys=...)"


@pytest.mark.parametrize("name", sorted(GOLDEN) + sorted(GOLDEN_SIDECAR))
def test_cli_one_line_exit_1_and_no_output(name: str, tmp_path: Path) -> None:
    out, err = io.StringIO(), io.StringIO()
    target = tmp_path / "out.bvh"
    assert main(["convert", str(BAD / name), str(target)], out=out, err=err) == 1
    message = err.getvalue()
    assert message.count("\n") == 1 and message.startswith("mocapcompress: error: ")
    assert str(BAD) in message
    assert list(tmp_path.iterdir()) == []  # no output, no temporary file left behind


@pytest.mark.parametrize("name", ["truncated_hierarchy.bvh", "nan_value.bvh", "sidecar_unsorted.bvh"])
def test_cli_leaves_an_existing_output_untouched(name: str, tmp_path: Path) -> None:
    target = tmp_path / "out.bvh"
    side = tmp_path / "out.keys.json"
    target.write_bytes(b"previous output\r\n")
    side.write_bytes(b'{"previous": true}')
    err = io.StringIO()
    assert main(["convert", str(BAD / name), str(target)], out=io.StringIO(), err=err) == 1
    assert target.read_bytes() == b"previous output\r\n"
    assert side.read_bytes() == b'{"previous": true}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bvh", "out.keys.json"]


def test_cli_lenient_read_option_accepts_a_frames_mismatch(tmp_path: Path) -> None:
    target = tmp_path / "out.bvh"
    err = io.StringIO()
    with pytest.warns(UserWarning, match="Frames: says 4"):
        code = main(["convert", str(BAD / "frames_mismatch.bvh"), str(target), "--read-option", "lenient=true",
                     "--method", "none"],
                    out=io.StringIO(), err=err)
    assert code == 0, err.getvalue()
    assert conversion.read(target).num_frames == 3


def test_a_value_beyond_1e12_is_an_error_at_its_token(tmp_path: Path, fixtures_dir: Path) -> None:
    lines = (fixtures_dir / "walk.bvh").read_text().split("\n")
    at = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 1
    values = lines[at].split()
    values[0] = "1e200"
    lines[at] = " ".join(values)
    bad = tmp_path / "huge.bvh"
    bad.write_text("\n".join(lines))
    with pytest.raises(FormatError) as info:
        conversion.read(bad)
    assert str(info.value) == f"{bad}:{at + 1}:1: value '1e200' in frame 1, channel 1 (Hips Xposition) is beyond +-1e+12"
