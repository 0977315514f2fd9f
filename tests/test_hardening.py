"""Hardening: numerical guards, output safety, and a golden message for every bad fixture.

See docs/hardening.md for the rules these tests pin down.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.errors import FormatError, MocapError, UnsupportedFeatureError
from mocapcompress.host.registry import get_registry
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.testing import make_clip

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
BAD = FIXTURES / "bad"


def _error(path: Path, **options: object) -> FormatError:
    with pytest.raises(MocapError) as info:
        mc.read(path, **options)
    assert isinstance(info.value, FormatError), f"{type(info.value).__name__}: {info.value}"
    assert str(info.value).startswith(f"{path}:"), str(info.value)
    return info.value


# ----------------------------------------------------------------------------------------------
# Golden messages: glTF and USD bad fixtures (BVH and ASF/AMC have theirs in their own suites)

#: fixture -> (error type, line, column, message); None where the format has no line for it
#: (a glTF JSON pointer or a USD prim path in the message is the location then).
GOLDEN = {
    "gltf_bad_base64.gltf": (FormatError, None, None, "buffers[0]: broken base64 data URI (Only base64 data is allowed)"),
    "gltf_matrix_animated.gltf": (FormatError, None, None,
                                  "animations[0].channels[0] animates the rotation of nodes[1] ('knee'), which has a "
                                  "'matrix'; glTF only animates nodes given by translation/rotation/scale"),
    "gltf_missing_bin.gltf": (FormatError, None, None,
                              "buffers[0]: cannot read 'gltf_missing_bin.bin' (No such file or directory)"),
    "gltf_no_animation.gltf": (UnsupportedFeatureError, None, None,
                               "no animation: this file has no animations; the glTF reader reads skinned animations"),
    "gltf_no_skin.gltf": (UnsupportedFeatureError, None, None,
                          "no skin: this file has no skins; the glTF reader reads skinned animations"),
    "gltf_short_buffer.gltf": (FormatError, None, None, "buffers[0] is truncated: byteLength 80, but 40 bytes are there"),
    "gltf_syntax.gltf": (FormatError, 35, 12, "glTF JSON: invalid JSON: Expecting value"),
    "gltf_times_decreasing.gltf": (FormatError, None, None,
                                   "animations[0].channels[0]: key times must be finite and strictly increasing"),
    "gltf_truncated.glb": (FormatError, None, None, "GLB file truncated: the header says 832 bytes, the file has 812"),
    "usd_anim_of_other_joints.usda": (UnsupportedFeatureError, None, None,
                                      "SkelAnimation </Root/Skel/Anim> drives none of the joints of Skeleton </Root/Skel>"),
    "usd_anim_without_scales.usda": (UnsupportedFeatureError, None, None,
                                     "SkelAnimation </Root/Skel/Anim> has no scales; UsdSkel needs all three to compute "
                                     "joint transforms"),
    "usd_blend_shapes_only.usda": (UnsupportedFeatureError, None, None,
                                   "Skeleton </Face/Skel> has no joints; its SkelAnimation </Face/Skel/Anim> animates "
                                   "blend shapes only (smile, blink)"),
    "usd_no_animation.usda": (UnsupportedFeatureError, None, None,
                              "Skeleton </Root/Skel> has no SkelAnimation bound through skel:animationSource"),
    "usd_no_skeleton.usda": (UnsupportedFeatureError, None, None,
                             "the stage has no Skeleton prim, so no joint animation to read"),
    "usd_syntax_error.usda": (FormatError, 7, 42,
                              "not a readable USD file: parse error matching ListValueClose at '\"Spine\"]' in "
                              "</Root/Skel.joints>"),
}


def test_every_bad_fixture_has_a_golden_message() -> None:
    from test_asfamc import BAD as ASFAMC
    from test_bvh_bad import GOLDEN as BVH
    from test_bvh_bad import GOLDEN_SIDECAR

    sidecars = {n.removesuffix(".bvh") + ".keys.json" for n in GOLDEN_SIDECAR}
    covered = set(GOLDEN) | set(BVH) | set(GOLDEN_SIDECAR) | sidecars | set(ASFAMC)
    on_disk = {p.name for p in BAD.iterdir()}
    assert on_disk == covered, f"without a golden message: {sorted(on_disk - covered)}; gone: {sorted(covered - on_disk)}"


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_message(name: str) -> None:
    pytest.importorskip("pygltflib" if name.startswith("gltf") else "pxr")
    kind, line, column, message = GOLDEN[name]
    path = BAD / name
    with pytest.raises(MocapError) as info:
        mc.read(path)
    exc = info.value
    assert type(exc) is kind
    assert (exc.path, exc.line, exc.column, exc.message) == (str(path), line, column, message)
    where = "".join(f":{v}" for v in (line, column) if v is not None)
    assert str(exc) == f"{path}{where}: {message}"


# ----------------------------------------------------------------------------------------------
# Numerical guards: NaN / inf, absurd frame rates, huge values


BVH = (FIXTURES / "bvh_mixed_orders.bvh").read_text()


def _bvh(tmp_path: Path, text: str, name: str = "x.bvh") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _line_of(text: str, needle: str) -> int:
    return text[: text.index(needle)].count("\n") + 1


@pytest.mark.parametrize("frame_time, fps", [("0.000000001", "1e+09"), ("10000", "0.0001")])
def test_bvh_absurd_frame_rate_is_an_error_at_its_token(tmp_path: Path, frame_time: str, fps: str) -> None:
    text = re.sub(r"Frame Time:\s*\S+", f"Frame Time: {frame_time}", BVH)
    exc = _error(_bvh(tmp_path, text))
    assert exc.line == _line_of(text, "Frame Time:") and exc.column == 13
    assert exc.message == f"Frame Time '{frame_time}' s is {fps} fps, outside 0.001..100000 fps"


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_bvh_non_finite_offset_is_an_error(tmp_path: Path, value: str) -> None:
    text = BVH.replace("OFFSET 0 10 0", f"OFFSET 0 {value} 0", 1)
    exc = _error(_bvh(tmp_path, text))
    assert exc.line == _line_of(text, f"OFFSET 0 {value}")
    assert exc.message == f"OFFSET value must be finite, found '{value}'"


def test_bvh_huge_angles_still_make_unit_rotations(tmp_path: Path) -> None:
    # 1e11 degrees (within the 1e12 bound) is reduced to a rotation, not garbage.
    lines = BVH.rstrip("\n").split("\n")
    lines[-1] = " ".join("1e11" for _ in lines[-1].split())
    clip = mc.read(_bvh(tmp_path, "\n".join(lines) + "\n"))
    assert np.allclose(np.linalg.norm(clip.rotations, axis=-1), 1.0)


def test_bvh_value_beyond_the_bound_is_an_error_like_amc(tmp_path: Path) -> None:
    lines = BVH.rstrip("\n").split("\n")
    vals = lines[-1].split()
    vals[3] = "1e15"
    lines[-1] = " ".join(vals)
    with pytest.raises(FormatError, match=r":\d+:\d+: value '1e15' in frame 2, channel 4 .* is beyond \+-1e\+12"):
        mc.read(_bvh(tmp_path, "\n".join(lines) + "\n"))


def test_amc_value_beyond_the_bound_is_an_error_with_line_and_column(tmp_path: Path) -> None:
    (tmp_path / "acclaim.asf").write_bytes((FIXTURES / "acclaim.asf").read_bytes())
    lines = (FIXTURES / "acclaim_01.amc").read_text().split("\n")
    i = next(k for k, ln in enumerate(lines) if ln.startswith("root "))
    parts = lines[i].split(" ")
    parts[1] = "1e300"
    lines[i] = " ".join(parts)
    amc = tmp_path / "acclaim_01.amc"
    amc.write_text("\n".join(lines))
    exc = _error(amc)
    assert (exc.line, exc.column) == (i + 1, 6)
    assert exc.message == "bone 'root': value '1e300' is beyond +-1e+12"


@pytest.mark.parametrize("value, kind", [("nan", "is not finite"), ("1e400", "is not finite"),
                                         ("1e20", "is beyond +-1e+12")])
def test_asf_number_guards(tmp_path: Path, value: str, kind: str) -> None:
    text = (FIXTURES / "acclaim.asf").read_text()
    m = re.search(r"length\s+(\S+)", text[text.index(":bonedata"):])
    start = text.index(":bonedata") + m.start(1)
    bad = text[:start] + value + text[start + len(m.group(1)):]
    exc = _error(_bvh(tmp_path, bad, "acclaim.asf"))
    assert exc.line == bad[:start].count("\n") + 1
    assert exc.message.endswith(f"length: '{value}' {kind}")


def test_amc_absurd_fps_option_is_an_error(tmp_path: Path) -> None:
    exc = _error(FIXTURES / "acclaim_01.amc", fps=1e9)
    assert "fps must lie within 0.001..100000" in exc.message


def test_model_refuses_absurd_rates() -> None:
    clip = make_clip()
    with pytest.raises(ValueError, match=r"fps must lie within 0.001..100000, got 1000000.0"):
        Clip(clip.skeleton, 1e6, clip.rotations, clip.translations)
    k = clip.keyframed(np.arange(clip.num_frames))
    with pytest.raises(ValueError, match="fps must lie within"):
        KeyframedClip(k.skeleton, 1e-4, k.num_frames, k.keys, k.rotations, k.translations)


def test_read_refuses_a_sparse_clip_with_non_finite_keys(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """KeyframedClip may hold NaN (writers refuse it with their own message); conversion.read never returns one."""
    k = make_clip().keyframed([0, 30, 59])
    bad = k.translations.copy()
    bad[1, 2, 0] = np.nan
    nan_clip = KeyframedClip(k.skeleton, k.fps, k.num_frames, k.keys, k.rotations, bad)
    provided = get_registry().reader_for(FIXTURES / "walk.bvh")
    fake = dataclasses.replace(provided, item=dataclasses.replace(provided.item, read=lambda path, **o: nan_clip))
    monkeypatch.setattr(get_registry(), "reader_for", lambda path, fmt=None: fake)
    path = FIXTURES / "walk.bvh"
    with pytest.raises(MocapError) as info:
        mc.read(path)
    assert str(info.value) == f"{path}: translations has a non-finite value at key 1 (frame 30), joint {k.skeleton.names[2]!r}"


# glTF: the two-joint fixture's rotation output is two float32 quaternions after two key times.

def _gltf_with_rotations(tmp_path: Path, quats: np.ndarray) -> Path:
    doc = json.loads((FIXTURES / "gltf_two_joints.gltf").read_text())
    head, payload = doc["buffers"][0]["uri"].split(",", 1)
    raw = bytearray(base64.b64decode(payload))
    raw[8:40] = np.asarray(quats, np.float32).tobytes()
    doc["buffers"][0]["uri"] = head + "," + base64.b64encode(bytes(raw)).decode()
    path = tmp_path / "q.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_gltf_non_unit_quaternions_are_normalised(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    q = np.array([[0, 0, 0, 3.0], [0, 0, 2 * 0.70710677, 2 * 0.70710677]])
    clip = mc.read(_gltf_with_rotations(tmp_path, q), sparse=False, fps=4)
    ref = mc.read(FIXTURES / "gltf_two_joints.gltf", sparse=False, fps=4)
    np.testing.assert_allclose(clip.rotations, ref.rotations, atol=1e-6)


@pytest.mark.parametrize("quat, message", [
    ([0, 0, 0, 0], "animations[0].channels[0]: rotation output has a zero-length quaternion at key 1"),
    ([0, 0, np.nan, 1], "animations[0].channels[0]: rotation output has a non-finite value at element 1"),
])
def test_gltf_zero_or_nan_quaternion_is_an_error(tmp_path: Path, quat: list[float], message: str) -> None:
    pytest.importorskip("pygltflib")
    q = np.array([[0, 0, 0, 1.0], quat])
    exc = _error(_gltf_with_rotations(tmp_path, q))
    assert exc.message == message


def test_gltf_absurd_fps_option_is_an_error() -> None:
    pytest.importorskip("pygltflib")
    exc = _error(FIXTURES / "gltf_two_joints.gltf", fps=1e7, sparse=False)
    assert "fps must lie within 0.001..100000" in exc.message


def test_gltf_wrongly_typed_property_names_its_json_pointer(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    doc = json.loads((FIXTURES / "gltf_two_joints.gltf").read_text())
    doc["animations"][0]["channels"][0]["sampler"] = "0"
    path = tmp_path / "t.gltf"
    path.write_text(json.dumps(doc))
    assert _error(path).message == 'animations[0].channels[0].sampler must be an index (integer >= 0), got "0"'


# USD: rotations of the 48-time-code fixture

USDA = (FIXTURES / "usd_timecodes_48.usda").read_text()


def _usda(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.usda"
    path.write_text(text)
    return path


def test_usd_non_unit_quaternions_are_normalised(tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    text = USDA.replace("8: [(0.9961947, 0, 0.0871557, 0)", "8: [(1.9923894, 0, 0.1743114, 0)")
    assert text != USDA
    np.testing.assert_allclose(mc.read(_usda(tmp_path, text)).rotations,
                               mc.read(FIXTURES / "usd_timecodes_48.usda").rotations, atol=1e-6)


def test_usd_zero_quaternion_is_an_error(tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    text = USDA.replace("8: [(0.9961947, 0, 0.0871557, 0)", "8: [(0, 0, 0, 0)")
    assert _error(_usda(tmp_path, text)).message == (
        "SkelAnimation </Root/Skel/Anim>: zero-length rotation of joint 'Hips' at time code 8.0")


def test_usd_nan_translation_is_an_error(tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    text = USDA.replace("8: [(5, 91, 0)", "8: [(5, nan, 0)")
    assert _error(_usda(tmp_path, text)).message == (
        "SkelAnimation </Root/Skel/Anim>: non-finite translation of joint 'Hips' at time code 8.0")


@pytest.mark.parametrize("field, value", [("framesPerSecond", "1e9"), ("timeCodesPerSecond", "0.00001")])
def test_usd_absurd_rates_are_errors(tmp_path: Path, field: str, value: str) -> None:
    pytest.importorskip("pxr")
    text = re.sub(rf"{field} = \S+", f"{field} = {value}", USDA)
    exc = _error(_usda(tmp_path, text))
    assert exc.line == _line_of(text, f"{field} =")
    assert exc.message == f"the stage's {field} is {float(value):g}; it must lie within 0.001..100000"


def test_usd_singular_bind_transform_is_an_error(tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    text = USDA.replace("uniform matrix4d[] restTransforms", "uniform matrix4d[] unusedRest")
    text = text.replace("((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 90, 0, 1)),\n            ((1, 0, 0, 0), (0, 1, 0, 0), "
                        "(0, 0, 1, 0), (10, 50, 0, 1))", "((0, 0, 0, 0), (0, 0, 0, 0), (0, 0, 0, 0), (0, 90, 0, 1)),\n"
                        "            ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (10, 50, 0, 1))", 1)
    exc = _error(_usda(tmp_path, text))
    assert exc.message == "Skeleton </Root/Skel>: the bindTransforms matrix of joint 0 is singular"


# ----------------------------------------------------------------------------------------------
# Output safety


def _small_clip() -> Clip:
    return mc.read(FIXTURES / "bvh_mixed_orders.bvh")


@pytest.mark.parametrize("name", ["out.bvh", "out.gltf", "out.glb", "out.usda"])
def test_failing_writer_leaves_no_file_and_keeps_the_old_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                 name: str) -> None:
    if name.startswith("out.gl"):
        pytest.importorskip("pygltflib")
    if name.endswith(".usda"):
        pytest.importorskip("pxr")
    target = tmp_path / name
    target.write_bytes(b"the previous output")
    provided = get_registry().writer_for(target)
    real = provided.item.write
    staged: list[Path] = []

    def write_then_fail(path, kclip, *, stage, **options):  # the whole output is staged, then the writer fails
        real(path, kclip, stage=lambda p: staged.append(stage(p)) or staged[-1], **options)
        assert all(p.exists() and p.stat().st_size > 0 for p in staged)
        raise OSError(28, "No space left on device")

    failing = dataclasses.replace(provided, item=dataclasses.replace(provided.item, write=write_then_fail))
    monkeypatch.setattr(get_registry(), "writer_for", lambda path, fmt=None: failing)
    clip = _small_clip()
    keyed = clip.keyframed([0, clip.num_frames - 1]) if clip.num_frames > 1 else clip
    with pytest.raises(MocapError, match="No space left on device"):
        mc.write(target, keyed)
    assert staged, "the writer staged nothing"
    assert target.read_bytes() == b"the previous output"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name], "a temporary or side file was left behind"


def test_successful_write_replaces_the_old_output_whole(tmp_path: Path) -> None:
    target = tmp_path / "out.bvh"
    target.write_bytes(b"x" * 100_000)  # longer than the new file: no stale tail may survive
    mc.write(target, _small_clip(), dense=True)
    assert mc.read(target).num_frames == _small_clip().num_frames
    assert b"x" * 10 not in target.read_bytes()


def test_convert_refuses_the_input_as_output(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_bytes((FIXTURES / "bvh_mixed_orders.bvh").read_bytes())
    before = src.read_bytes()
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(src, src)
    link = tmp_path / "link.bvh"
    link.symlink_to(src)
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(src, link)
    hard = tmp_path / "hard.bvh"
    os.link(src, hard)
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(src, hard)
    sub = tmp_path / "sub"
    sub.symlink_to(tmp_path, target_is_directory=True)
    with pytest.raises(MocapError, match="refusing to write the output onto the input file"):
        mc.convert(src, sub / "in.bvh")
    assert src.read_bytes() == before


def test_convert_refuses_a_side_file_that_would_overwrite_the_input(tmp_path: Path) -> None:
    pytest.importorskip("pygltflib")
    # A BVH named out.bin (found by content): writing out.gltf would put its buffer in out.bin.
    src = tmp_path / "out.bin"
    src.write_bytes((FIXTURES / "bvh_mixed_orders.bvh").read_bytes())
    before = src.read_bytes()
    with pytest.raises(MocapError, match=r"out.bin: refusing to write the output onto the input file"):
        mc.convert(src, tmp_path / "out.gltf", from_format="bvh")
    assert src.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_convert_refuses_to_overwrite_the_sidecar_it_read(tmp_path: Path) -> None:
    clip = mc.read(FIXTURES / "walk.bvh")
    bvh, keys = mc.write(tmp_path / "walk.bvh", clip.keyframed(np.r_[0:clip.num_frames - 1:10, clip.num_frames - 1]))
    before = keys.read_bytes()
    # Output "walk" (BVH by option) is another file, but its sidecar would be the input's walk.keys.json.
    with pytest.raises(MocapError, match=r"walk.keys.json: refusing to write the output onto the input file"):
        mc.convert(bvh, tmp_path / "walk", to_format="bvh")
    assert keys.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.bvh", "walk.keys.json"]


# ----------------------------------------------------------------------------------------------
# Large inputs: the error measurement runs in chunks of frames and gives the same numbers


def test_chunked_error_report_equals_the_whole_clip_one(monkeypatch: pytest.MonkeyPatch) -> None:
    from mocapcompress import metrics

    clip = make_clip(frames=50)
    kclip = clip.keyframed([0, 7, 20, 33, 49])
    whole = metrics.error_report(clip, kclip)
    monkeypatch.setattr(metrics, "_CHUNK", 8)  # 7 chunks, the last one short
    parts = metrics.error_report(clip, kclip)
    np.testing.assert_allclose(parts.position, whole.position, atol=1e-12)
    np.testing.assert_allclose(parts.angle, whole.angle, atol=1e-9)
    assert parts.body_height == whole.body_height and parts.position.max() > 0
