"""The glTF reader: round trips, interpolation modes, root transforms, real sample files, bad input."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import FormatError, UnsupportedFeatureError
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.testing import make_clip

pytest.importorskip("pygltflib")

from mocapcompress_gltf._read import infer_fps  # noqa: E402


@pytest.fixture
def kclip() -> KeyframedClip:
    clip = make_clip(frames=60)
    return clip.keyframed([0, 5, 13, 14, 30, 44, 59])


def _metres(clip: Clip | KeyframedClip, scale: float) -> np.ndarray:
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    return kinematics.world_positions(dense) * scale


@pytest.mark.parametrize("name, options", [("a.glb", {}), ("a.gltf", {}), ("a.gltf", {"embed": True})])
def test_round_trip_restores_keys_exactly(tmp_path: Path, kclip: KeyframedClip, name: str, options: dict) -> None:
    out = tmp_path / name
    conversion.write(out, kclip, quantize=False, channel_tolerance=0, **options)
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip)
    assert back.skeleton.names == kclip.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, kclip.skeleton.parents)
    np.testing.assert_array_equal(back.skeleton.is_end, kclip.skeleton.is_end)
    np.testing.assert_array_equal(back.keys, kclip.keys)
    assert back.fps == kclip.fps and back.metadata["unit"] == 1.0
    np.testing.assert_allclose(back.translations, kclip.translations * 0.01, atol=1e-6)
    np.testing.assert_allclose(rot.angle_between(back.rotations, kclip.rotations), 0, atol=1e-6)
    err = np.abs(_metres(back, 1.0) - _metres(kclip, 0.01)).max()
    assert err < 1e-6 * kinematics.body_height(kclip.sample()) * 0.01 * 10


def test_dense_and_fps_options(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "a.glb"
    conversion.write(out, kclip, quantize=False, channel_tolerance=0)
    dense = conversion.read(out, sparse=False)
    assert isinstance(dense, Clip) and dense.num_frames == 60 and dense.fps == 30.0
    np.testing.assert_allclose(_metres(dense, 1.0), _metres(kclip, 0.01), atol=1e-7)
    half = conversion.read(out, sparse="false", fps="15")
    assert half.fps == 15.0 and half.num_frames == 30
    np.testing.assert_allclose(_metres(half, 1.0), _metres(kclip.sample(np.arange(0, 60, 2.0)), 0.01), atol=1e-7)


def _edit(path: Path, change) -> Path:
    """Rewrite a .gltf's JSON with ``change(doc)``."""
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    return path


def _interp_file(tmp_path: Path, interpolation: str) -> tuple[Path, np.ndarray]:
    """Root translation keys x = t^3 at t = 0, 0.5, 1, 1.5 s (one channel), with the given interpolation."""
    sk_clip = make_clip(frames=2, fps=4.0)
    kc = sk_clip.keyframed([0, 1])
    out = tmp_path / "i.gltf"
    conversion.write(out, kc, embed=True, size_ratio=False)
    t = np.array([0.0, 0.5, 1.0, 1.5], np.float32)
    x = t.astype(np.float64) ** 3
    vals = np.zeros((4, 3), np.float32)
    vals[:, 0] = x
    if interpolation == "CUBICSPLINE":
        tang = np.zeros((4, 3), np.float32)
        tang[:, 0] = 3 * t.astype(np.float64) ** 2
        vals = np.stack([tang, vals, tang], axis=1).reshape(12, 3)

    def change(doc: dict) -> None:
        blob = base64.b64decode(doc["buffers"][0]["uri"].partition(",")[2])
        extra = t.tobytes() + vals.astype(np.float32).tobytes()
        off = len(blob)
        blob += extra
        doc["buffers"][0] = {"byteLength": len(blob),
                             "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}
        doc["bufferViews"].append({"buffer": 0, "byteOffset": off, "byteLength": len(extra)})
        bv = len(doc["bufferViews"]) - 1
        doc["accessors"].append({"bufferView": bv, "componentType": 5126, "count": 4, "type": "SCALAR",
                                 "min": [0.0], "max": [1.5]})
        doc["accessors"].append({"bufferView": bv, "byteOffset": 16, "componentType": 5126,
                                 "count": len(vals), "type": "VEC3"})
        n = len(doc["accessors"])
        doc["animations"][0] = {"samplers": [{"input": n - 2, "output": n - 1, "interpolation": interpolation}],
                                "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}
        doc["asset"].pop("extras", None)

    return _edit(out, change), x


def test_step_interpolation(tmp_path: Path) -> None:
    path, x = _interp_file(tmp_path, "STEP")
    clip = conversion.read(path, fps=4)
    assert isinstance(clip, Clip) and clip.num_frames == 7  # STEP is not sparse-exact: dense
    expect = np.repeat(x, 2)[:7]  # frames at 0, .25, .5, ...: each key holds until the next
    np.testing.assert_allclose(clip.translations[:, 0, 0], expect, atol=1e-6)


def test_cubicspline_interpolation(tmp_path: Path) -> None:
    path, _ = _interp_file(tmp_path, "CUBICSPLINE")
    clip = conversion.read(path, fps=8)
    t = np.arange(13) / 8.0
    # Hermite segments with the exact derivative reproduce the cubic t^3 exactly.
    np.testing.assert_allclose(clip.translations[:, 0, 0], t**3, atol=1e-5)


def test_linear_fps_inferred_from_keys(tmp_path: Path) -> None:
    path, x = _interp_file(tmp_path, "LINEAR")
    clip = conversion.read(path)
    assert isinstance(clip, KeyframedClip) and clip.fps == 24.0 and clip.num_frames == 37
    np.testing.assert_array_equal(clip.keys, [0, 12, 24, 36])
    np.testing.assert_allclose(clip.translations[:, 0, 0], x, atol=1e-6)


def test_infer_fps() -> None:
    assert infer_fps([np.array([0.0, 1.25])]) == 24.0
    assert infer_fps([np.arange(5) / 30.0]) == 30.0
    assert infer_fps([np.arange(0, 50, 7) / 120.0]) == 120.0
    assert infer_fps([np.arange(900) / 120.005]) == pytest.approx(120.005)
    assert infer_fps([np.array([0.0])]) == 30.0


def test_ancestor_transforms_fold_into_the_root(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "p.gltf"
    conversion.write(out, kclip, embed=True, quantize=False, channel_tolerance=0)
    q = rot.from_euler([90.0, 0.0, 0.0], "XYZ")  # Z-up to Y-up style parent, plus an offset

    def change(doc: dict) -> None:
        doc["nodes"].append({"name": "Armature", "children": [0], "rotation": q.tolist(), "translation": [1, 2, 3]})
        scene = doc["scenes"][0]["nodes"]
        scene[scene.index(0)] = len(doc["nodes"]) - 1

    _edit(out, change)
    back = conversion.read(out)
    assert back.skeleton.names == kclip.skeleton.names
    world = _metres(kclip, 0.01)
    expect = rot.rotate(q, world) + [1, 2, 3]
    np.testing.assert_allclose(_metres(back, 1.0), expect, atol=1e-6)
    assert isinstance(back, KeyframedClip)  # a static rigid parent keeps the keys exact


@pytest.mark.realdata
def test_reads_every_sample_file(shared_data: Path) -> None:
    files = sorted((shared_data / "gltf").rglob("*.gl*"))
    assert len(files) >= 4
    for f in files:
        clip = conversion.read(f)
        dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
        doc_skin = len(clip.skeleton.names)
        assert doc_skin >= 2 and dense.num_frames >= 2, f
        assert np.all(np.isfinite(kinematics.world_positions(dense))), f
        # Moves: some joint's local rotation changes over the clip.
        assert rot.angle_between(dense.rotations, dense.rotations[:1]).max() > 1e-2, f


@pytest.mark.realdata
def test_sample_file_holds_its_first_key_from_time_zero(shared_data: Path) -> None:
    """RiggedSimple: keys start at 1/24 s; the clip starts at t = 0 holding the first key."""
    clip = conversion.read(shared_data / "gltf" / "RiggedSimple_gltf" / "RiggedSimple.gltf", sparse=False)
    assert clip.fps == 24.0 and clip.num_frames == 51  # keys at 1/24 .. 50/24 s on a 24 fps grid
    # Frame 0 (t = 0) holds the first key (t = 1/24): equal poses.
    np.testing.assert_allclose(clip.rotations[0], clip.rotations[1], atol=1e-7)


# --- bad input --------------------------------------------------------------------------------------------


@pytest.fixture
def good_gltf(tmp_path: Path, kclip: KeyframedClip) -> Path:
    out = tmp_path / "g.gltf"
    conversion.write(out, kclip)
    return out


def test_no_skin(good_gltf: Path) -> None:
    _edit(good_gltf, lambda d: (d.pop("skins"), d["nodes"][-1].pop("skin")))
    with pytest.raises(UnsupportedFeatureError, match=r"g\.gltf: no skin"):
        conversion.read(good_gltf)


def test_no_animation(good_gltf: Path) -> None:
    _edit(good_gltf, lambda d: d.pop("animations"))
    with pytest.raises(UnsupportedFeatureError, match=r"g\.gltf: no animation"):
        conversion.read(good_gltf)


def test_matrix_animated_node(good_gltf: Path) -> None:
    def change(doc: dict) -> None:
        node = doc["nodes"][1]
        for k in ("translation", "rotation", "scale"):
            node.pop(k, None)
        node["matrix"] = np.eye(4).ravel().tolist()

    _edit(good_gltf, change)
    with pytest.raises(FormatError, match=r"animates the rotation of nodes\[1\] \('b0_j0'\), which has a 'matrix'"):
        conversion.read(good_gltf)


def test_missing_and_truncated_buffer(good_gltf: Path) -> None:
    side = good_gltf.with_suffix(".bin")
    data = side.read_bytes()
    side.write_bytes(data[:100])
    with pytest.raises(FormatError, match=r"buffers\[0\] is truncated: byteLength \d+, but 100 bytes"):
        conversion.read(good_gltf)
    side.unlink()
    with pytest.raises(FormatError, match=r"buffers\[0\]: cannot read 'g.bin'"):
        conversion.read(good_gltf)


def test_broken_data_uri(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "e.gltf"
    conversion.write(out, kclip, embed=True)
    _edit(out, lambda d: d["buffers"][0].update(uri=d["buffers"][0]["uri"][:-7] + "!!!"))
    with pytest.raises(FormatError, match="broken base64"):
        conversion.read(out)


def test_accessor_past_its_buffer_view(good_gltf: Path) -> None:
    _edit(good_gltf, lambda d: d["accessors"][-1].update(count=10_000))
    with pytest.raises(FormatError, match=r"accessors\[\d+\] .*run past bufferViews"):
        conversion.read(good_gltf)


def test_truncated_glb(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "t.glb"
    conversion.write(out, kclip)
    raw = out.read_bytes()
    out.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FormatError, match=r"t\.glb: GLB file truncated: the header says \d+ bytes"):
        conversion.read(out)


def test_invalid_json_names_line_and_column(tmp_path: Path) -> None:
    bad = tmp_path / "bad.gltf"
    bad.write_text('{\n  "asset": {"version": "2.0"},\n  "nodes": [,]\n}\n')
    with pytest.raises(FormatError, match=r"bad\.gltf:3:13: glTF JSON: invalid JSON"):
        conversion.read(bad)


def test_unsupported_version_and_interpolation(good_gltf: Path) -> None:
    doc = json.loads(good_gltf.read_text())
    _edit(good_gltf, lambda d: d["animations"][0]["samplers"][0].update(interpolation="BEZIER"))
    with pytest.raises(UnsupportedFeatureError, match="interpolation 'BEZIER'"):
        conversion.read(good_gltf)
    doc["asset"]["version"] = "1.0"
    good_gltf.write_text(json.dumps(doc))
    with pytest.raises(UnsupportedFeatureError, match="only glTF 2.0"):
        conversion.read(good_gltf)


def test_bad_node_values(good_gltf: Path) -> None:
    _edit(good_gltf, lambda d: d["nodes"][8].update(rotation=[0, 0, 0, 0]))
    with pytest.raises(FormatError, match=r"g\.gltf: node 'b1_end': .*rotation non-zero"):
        conversion.read(good_gltf)


def test_non_finite_key_values(good_gltf: Path) -> None:
    side = good_gltf.with_suffix(".bin")
    doc = json.loads(good_gltf.read_text())
    anim = doc["animations"][0]
    out = doc["accessors"][anim["samplers"][-1]["output"]]
    offset = doc["bufferViews"][out["bufferView"]].get("byteOffset", 0) + out.get("byteOffset", 0)
    data = bytearray(side.read_bytes())
    data[offset : offset + 4] = np.float32(np.nan).tobytes()
    side.write_bytes(bytes(data))
    # As another program would write it: no digest record, so the edited .bin is not refused as a torn pair.
    del doc["buffers"][0]["extras"]
    good_gltf.write_text(json.dumps(doc))
    message = r"g\.gltf: animations\[0\]\.channels\[\d+\]: translation output has a non-finite value at element 0"
    with pytest.raises(FormatError, match=message):
        conversion.read(good_gltf)


def test_compressed_buffer_views_are_refused(good_gltf: Path) -> None:
    # EXT_meshopt_compression is decoded (tests/test_gltf_encoding.py); the KHR successor is not.
    _edit(good_gltf, lambda d: d.update(extensionsUsed=["KHR_meshopt_compression"],
                                        extensionsRequired=["KHR_meshopt_compression"]))
    with pytest.raises(UnsupportedFeatureError, match="required extension KHR_meshopt_compression"):
        conversion.read(good_gltf)


def test_unknown_skin_option(good_gltf: Path) -> None:
    with pytest.raises(FormatError, match=r"no skin 'hero'; the file has 0:'skeleton'"):
        conversion.read(good_gltf, skin="hero")
    assert conversion.read(good_gltf, skin="skeleton").num_joints == conversion.read(good_gltf, skin="0").num_joints


# --- property: any skeleton and key set survives the round trip -------------------------------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def _sparse_clips(draw) -> KeyframedClip:
    from mocapcompress.model import Skeleton

    J = draw(st.integers(1, 7))
    parents = [-1] + [draw(st.integers(-1 if j > 1 else 0, j - 1)) for j in range(1, J)]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    sk = Skeleton([f"j{j} :x" for j in range(J)], parents, rng.normal(size=(J, 3)),
                  rest_rotations=rot.normalize(rng.normal(size=(J, 4))))
    F = draw(st.integers(1, 40))
    inner = draw(st.sets(st.integers(1, max(F - 2, 1)), max_size=8)) if F > 2 else set()
    keys = sorted({0, F - 1, *inner})
    K = len(keys)
    q = rot.make_continuous(rot.normalize(rng.normal(size=(K, J, 4))), axis=0)
    t = rng.normal(size=(K, J, 3)) * 10
    scales = rng.uniform(0.5, 2.0, size=(K, J, 3)) if draw(st.booleans()) else None
    unit = draw(st.sampled_from([0.01, 1.0, 0.0254]))
    fps = draw(st.sampled_from([24.0, 30.0, 120.0, 23.976]))
    return KeyframedClip(sk, fps, F, keys, q, t, scales, metadata={"unit": unit})


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kclip=_sparse_clips(), suffix=st.sampled_from([".glb", ".gltf"]))
def test_round_trip_property(tmp_path: Path, kclip: KeyframedClip, suffix: str) -> None:
    out = tmp_path / f"p{suffix}"
    conversion.write(out, kclip, size_ratio=False, quantize=False, channel_tolerance=0)
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip)
    assert back.skeleton.names == kclip.skeleton.names and back.num_frames == kclip.num_frames
    np.testing.assert_array_equal(back.keys, kclip.keys)
    unit = kclip.metadata["unit"]
    np.testing.assert_allclose(back.translations, kclip.translations * unit, atol=1e-5 * max(1.0, 10 * unit))
    sign = np.where(np.sum(back.rotations * kclip.rotations, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(back.rotations * sign, kclip.rotations, atol=1e-6)
    if kclip.scales is not None:
        np.testing.assert_allclose(back.scales, kclip.scales, atol=1e-6)


def test_long_clip_keys_stay_on_the_grid(tmp_path: Path) -> None:
    """100,000 frames at 120 fps: float32 key times drift ~1e-2 frame from the grid; the keys still come back."""
    clip = make_clip(frames=20, fps=120.0)
    F = 100_000
    keys = np.array([0, 7, 50_001, 99_998, F - 1])
    kc = KeyframedClip(clip.skeleton, 120.0, F, keys, clip.rotations[:5], clip.translations[:5],
                       metadata={"unit": 0.01})
    out = tmp_path / "long.glb"
    conversion.write(out, kc, size_ratio=False)
    _edit_glb_drop_extras(out)
    back = conversion.read(out)  # fps inferred: 120 from the 1-frame gap... and the grid holds every key
    assert isinstance(back, KeyframedClip) and back.fps == 120.0 and back.num_frames == F
    np.testing.assert_array_equal(back.keys, keys)


def _edit_glb_drop_extras(path: Path) -> None:
    """Remove asset.extras from a .glb so the reader has to infer fps and length from the key times."""
    import struct

    raw = path.read_bytes()
    n = int.from_bytes(raw[12:16], "little")
    doc = json.loads(raw[20 : 20 + n])
    doc["asset"].pop("extras")
    j = json.dumps(doc).encode()
    j += b" " * (-len(j) % 4)
    rest = raw[20 + n :]
    path.write_bytes(b"glTF" + struct.pack("<II", 2, 20 + len(j) + len(rest)) + struct.pack("<I", len(j)) + b"JSON"
                     + j + rest)


def test_content_sniffing(tmp_path: Path, kclip: KeyframedClip) -> None:
    from mocapcompress_gltf import _sniff

    glb, gltf = tmp_path / "a.glb", tmp_path / "b.gltf"
    conversion.write(glb, kclip)
    conversion.write(gltf, kclip, embed=True)
    assert _sniff(glb.read_bytes()[:4096]) and _sniff(gltf.read_bytes()[:4096])
    assert not _sniff(b"HIERARCHY\nROOT Hips\n") and not _sniff(b'{"joints": [], "fps": 30}')
    long = tmp_path / "long.gltf"  # "asset" comes after kilobytes of accessors
    from mocapcompress.testing import make_skeleton

    conversion.write(long, make_clip(frames=30, skeleton=make_skeleton(chain=6, branches=6)).keyframed([0, 9, 29]))
    assert b'"asset"' not in long.read_bytes()[:4096] and _sniff(long.read_bytes()[:4096])
    renamed = tmp_path / "clip.data"
    renamed.write_bytes(glb.read_bytes())
    assert conversion.read(renamed).num_keys == kclip.num_keys  # no extension match: found by content
