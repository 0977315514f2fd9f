"""The glTF writer: document structure, channels, units, files, extras (synthetic clips)."""

from __future__ import annotations

import base64
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import MissingDependencyError, MocapError, OptionError
from mocapcompress.model import Clip, KeyframedClip, Skeleton
from mocapcompress.testing import make_clip, make_skeleton

pygltflib = pytest.importorskip("pygltflib")


def _keys(clip: Clip, step: int = 7) -> KeyframedClip:
    return clip.keyframed(sorted({*range(0, clip.num_frames, step), clip.num_frames - 1}))


def _doc(path: Path) -> tuple[dict, bytes]:
    """JSON document and binary buffer of a written .glb/.gltf (parsed here, independently of the reader)."""
    raw = path.read_bytes()
    if raw[:4] == b"glTF":
        n = int.from_bytes(raw[12:16], "little")
        doc = json.loads(raw[20 : 20 + n])
        blob = raw[20 + n + 8 :]
        return doc, blob
    doc = json.loads(raw)
    uri = doc["buffers"][0]["uri"]
    if uri.startswith("data:"):
        return doc, base64.b64decode(uri.partition(",")[2])
    return doc, (path.parent / uri).read_bytes()


def _acc(doc: dict, blob: bytes, i: int) -> np.ndarray:
    a = doc["accessors"][i]
    v = doc["bufferViews"][a["bufferView"]]
    n = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a["type"]]
    dt = {5126: "<f4", 5121: "u1", 5122: "<i2", 5123: "<u2"}[a["componentType"]]
    off = v.get("byteOffset", 0) + a.get("byteOffset", 0)
    size = np.dtype(dt).itemsize * n
    stride = v.get("byteStride", size)  # the mesh's vertex view is interleaved
    rows = np.frombuffer(blob, np.uint8, count=stride * (a["count"] - 1) + size, offset=off)
    idx = np.arange(a["count"])[:, None] * stride + np.arange(size)
    out = rows[idx].view(dt).reshape(a["count"], n)
    if a.get("normalized") and a["componentType"] == 5122:
        return np.maximum(out / 32767.0, -1.0)  # glTF 2.0: normalized signed short
    return out


@pytest.fixture
def kclip() -> KeyframedClip:
    return _keys(make_clip(frames=60))


def test_nodes_skin_and_bind_pose(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "walk.glb"
    conversion.write(out, kclip)
    doc, blob = _doc(out)
    sk = kclip.skeleton
    J = sk.num_joints
    assert [n["name"] for n in doc["nodes"][:J]] == list(sk.names)
    skin = doc["skins"][0]
    assert skin["joints"] == list(range(J))
    for j in range(J):
        assert sorted(doc["nodes"][j].get("children", [])) == sk.children(j)
    # The mesh node sits at the scene root, untransformed (glTF ignores it for skinned meshes).
    mesh_node = [i for i, n in enumerate(doc["nodes"]) if "mesh" in n]
    assert len(mesh_node) == 1 and mesh_node[0] in doc["scenes"][0]["nodes"]
    assert not {"translation", "rotation", "scale", "matrix"} & set(doc["nodes"][mesh_node[0]])
    # Inverse bind matrices undo the rest pose (offsets, in metres: cm clip -> x 0.01).
    ibm = _acc(doc, blob, skin["inverseBindMatrices"]).reshape(J, 4, 4).transpose(0, 2, 1)
    rest = Clip(sk, 30, sk.rest_rotations[None], sk.offsets[None] * 0.01)
    wr, wp = kinematics.world_transforms(rest)
    world = np.zeros((J, 4, 4))
    world[:, :3, :3] = rot.to_matrix(wr[0])
    world[:, :3, 3] = wp[0]
    world[:, 3, 3] = 1
    np.testing.assert_allclose(ibm @ world, np.broadcast_to(np.eye(4), (J, 4, 4)), atol=1e-6)
    # The mesh: every vertex on one joint with weight exactly 1.
    prim = doc["meshes"][0]["primitives"][0]
    w = _acc(doc, blob, prim["attributes"]["WEIGHTS_0"])
    assert np.all(w[:, 0] == 255) and np.all(w[:, 1:] == 0)
    pos = _acc(doc, blob, prim["attributes"]["POSITION"])
    a = doc["accessors"][prim["attributes"]["POSITION"]]
    # shortest decimals of the float32 bounds
    assert np.array_equal(np.float32(a["min"]), pos.min(axis=0))
    assert np.array_equal(np.float32(a["max"]), pos.max(axis=0))


@pytest.mark.parametrize("quantize", [True, False])
def test_one_shared_time_accessor_and_linear_channels(tmp_path: Path, kclip: KeyframedClip, quantize: bool) -> None:
    out = tmp_path / "walk.glb"
    conversion.write(out, kclip, channel_tolerance=0, quantize=quantize)
    doc, blob = _doc(out)
    (anim,) = doc["animations"]
    inputs = {s["input"] for s in anim["samplers"]}
    assert len(inputs) == 1
    (t_index,) = inputs
    times = _acc(doc, blob, t_index)[:, 0]
    np.testing.assert_allclose(times, kclip.keys / kclip.fps, rtol=1e-7)
    assert times[0] == 0 and np.all(np.diff(times) > 0)
    acc = doc["accessors"][t_index]
    assert np.float32(acc["min"]) == times[0] and np.float32(acc["max"]) == times[-1]
    assert {s.get("interpolation", "LINEAR") for s in anim["samplers"]} == {"LINEAR"}
    by_path: dict[str, list[int]] = {}
    for ch in anim["channels"]:
        by_path.setdefault(ch["target"]["path"], []).append(ch["target"]["node"])
        q = _acc(doc, blob, anim["samplers"][ch["sampler"]]["output"])
        if ch["target"]["path"] == "rotation":
            acc = doc["accessors"][anim["samplers"][ch["sampler"]]["output"]]
            # normalized shorts by default (8 bytes a key), float32 with quantize=false
            assert (acc["componentType"], acc.get("normalized", False)) == ((5122, True) if quantize else (5126, False))
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-4 if quantize else 1e-6)
            assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0), "sign flip between keys"
    sk = kclip.skeleton
    # Every joint with motion is animated; end sites (constant) are not; only the root translates.
    assert sorted(by_path["rotation"]) == [j for j in range(sk.num_joints) if not sk.is_end[j]]
    assert by_path["translation"] == [0]
    assert "scale" not in by_path


def test_constant_channels_are_written_on_the_node(tmp_path: Path) -> None:
    clip = make_clip(frames=40)
    rotations = clip.rotations.copy()
    fixed = rot.from_euler([20.0, -35.0, 10.0], "ZYX")
    rotations[:, 2] = fixed  # a constant non-identity rotation on a joint with children
    clip = Clip(clip.skeleton, clip.fps, rotations, clip.translations, metadata=clip.metadata)
    kclip = _keys(clip, 9)
    out = tmp_path / "c.gltf"
    conversion.write(out, kclip)
    doc, _ = _doc(out)
    animated = {(c["target"]["node"], c["target"]["path"]) for c in doc["animations"][0]["channels"]}
    assert (2, "rotation") not in animated
    want = fixed * np.sign(fixed[3] * kclip.rotations[0, 2, 3])
    # Beside quantized channels the node's rotation is rounded to 6 places (a 60th of the channels' step,
    # shorter JSON); quantize=false keeps float32.
    np.testing.assert_allclose(doc["nodes"][2]["rotation"], want, atol=5e-7 + 1e-9)
    assert all(len(repr(c).split(".")[-1]) <= 6 for c in doc["nodes"][2]["rotation"])
    exact = tmp_path / "exact.gltf"
    conversion.write(exact, kclip, quantize=False)
    np.testing.assert_allclose(_doc(exact)[0]["nodes"][2]["rotation"], want, atol=1e-7)
    assert any(len(repr(c).split(".")[-1]) > 6 for c in _doc(exact)[0]["nodes"][2]["rotation"])
    # Non-root translations are the constant offsets, on the nodes, in metres.
    np.testing.assert_allclose(doc["nodes"][3]["translation"], clip.skeleton.offsets[3] * 0.01, rtol=1e-6)
    assert (3, "translation") not in animated


def test_scales_animated_where_they_change(tmp_path: Path) -> None:
    clip = make_clip(frames=30)
    scales = np.ones((30, clip.num_joints, 3))
    scales[:, 1] = np.linspace(1.0, 1.5, 30)[:, None]
    scales[:, 2] = [2.0, 1.0, 1.0]  # constant, not one: on the node
    clip = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, scales, clip.metadata)
    out = tmp_path / "s.glb"
    conversion.write(out, _keys(clip, 5))
    doc, _ = _doc(out)
    scaled = [c["target"]["node"] for c in doc["animations"][0]["channels"] if c["target"]["path"] == "scale"]
    assert scaled == [1]
    assert doc["nodes"][2]["scale"] == [2.0, 1.0, 1.0]
    assert "scale" not in doc["nodes"][3]


def test_units_metadata_option_and_heuristic(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "u.glb"
    conversion.write(out, kclip)
    doc, _ = _doc(out)
    info = doc["asset"]["extras"]["mocapcompress:clip"]
    assert info["metres_per_unit"] == 0.01 and info["unit_from"] == "metadata"
    root_t = np.asarray(doc["nodes"][0]["translation"])
    np.testing.assert_allclose(root_t, kclip.translations[0, 0] * 0.01, rtol=1e-6)

    conversion.write(out, kclip, unit_scale="0.5")
    doc, _ = _doc(out)
    assert doc["asset"]["extras"]["mocapcompress:clip"]["unit_from"] == "option"
    np.testing.assert_allclose(doc["nodes"][0]["translation"], kclip.translations[0, 0] * 0.5, rtol=1e-6)

    # Unknown unit: a figure ~170 units tall is taken as centimetres.
    big = make_skeleton()
    sk = Skeleton(big.names, big.parents, big.offsets * 40.0, is_end=big.is_end)
    c = make_clip(frames=10, skeleton=sk)
    c = Clip(sk, c.fps, c.rotations, c.translations, metadata={})
    height = kinematics.body_height(c)
    assert 100 < height < 250
    conversion.write(out, c.keyframed([0, 9]))
    doc, _ = _doc(out)
    info = doc["asset"]["extras"]["mocapcompress:clip"]
    assert info["metres_per_unit"] == 0.01 and info["unit_from"].startswith("heuristic")

    with pytest.raises(OptionError, match="unit_scale"):
        conversion.write(out, kclip, unit_scale=-1.0)


def test_gltf_with_side_bin_and_embedded(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "my walk.gltf"
    written = conversion.write(out, kclip)
    assert {p.name for p in written} == {"my walk.gltf", "my walk.bin"}
    doc = json.loads(out.read_text())
    assert doc["buffers"][0]["uri"] == "my%20walk.bin"
    assert doc["buffers"][0]["byteLength"] == (tmp_path / "my walk.bin").stat().st_size
    assert not list(tmp_path.glob(".*part*")), "staged temporaries left behind"

    emb = tmp_path / "emb.gltf"
    assert [p.name for p in conversion.write(emb, kclip, embed=True)] == ["emb.gltf"]
    doc_e, blob_e = _doc(emb)
    assert doc_e["buffers"][0]["uri"].startswith("data:application/octet-stream;base64,")
    assert blob_e == (tmp_path / "my walk.bin").read_bytes()


def test_glb_container_is_aligned(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "a.glb"
    conversion.write(out, kclip)
    raw = out.read_bytes()
    assert raw[:4] == b"glTF" and int.from_bytes(raw[4:8], "little") == 2
    assert int.from_bytes(raw[8:12], "little") == len(raw)
    n = int.from_bytes(raw[12:16], "little")
    assert raw[16:20] == b"JSON" and n % 4 == 0
    assert raw[20 + n + 4 : 20 + n + 8] == b"BIN\0"
    assert int.from_bytes(raw[20 + n : 20 + n + 4], "little") % 4 == 0


def test_extras_carry_source_method_and_stats(tmp_path: Path) -> None:
    clip = make_clip(frames=50).with_metadata(source="walk.bvh")
    kclip, _ = mc.compress(clip, "uniform")
    kclip = dataclasses.replace(kclip, metadata={**kclip.metadata, "compress:stats": {"max_error": 0.5}})
    out = tmp_path / "x.glb"
    conversion.write(out, kclip)
    extras = _doc(out)[0]["asset"]["extras"]
    assert extras["source"] == "walk.bvh"
    assert extras["compress:stats"] == {"max_error": 0.5}
    assert extras["compress:method"] == "uniform"
    assert _doc(out)[0]["animations"][0]["name"] == "walk"


def test_size_ratio_recorded(tmp_path: Path) -> None:
    clip = make_clip(frames=240)
    kclip = _keys(clip, 24)
    out = tmp_path / "r.glb"
    conversion.write(out, kclip)
    size = _doc(out)[0]["asset"]["extras"]["mocapcompress:size"]
    assert size["bytes"] == out.stat().st_size
    dense = tmp_path / "dense.glb"
    conversion.write(dense, kclip.sample().keyframed(np.arange(240)), size_ratio=False, channel_tolerance=0)
    # estimated from the buffer layout: exact but for the JSON digits of counts and offsets
    assert abs(size["dense_bytes"] - dense.stat().st_size) < 100
    assert size["ratio"] == pytest.approx(dense.stat().st_size / out.stat().st_size, rel=5e-3)
    assert size["ratio"] > 3
    from mocapcompress_gltf import encoded_size

    assert encoded_size(kclip) < out.stat().st_size  # the record itself costs a few bytes


def test_no_mesh_option(tmp_path: Path, kclip: KeyframedClip) -> None:
    out = tmp_path / "n.glb"
    conversion.write(out, kclip, mesh="false")
    doc, _ = _doc(out)
    assert "meshes" not in doc and len(doc["nodes"]) == kclip.num_joints


def test_several_roots_get_a_common_parent(tmp_path: Path) -> None:
    sk = Skeleton(["a", "b", "c"], [-1, -1, 1], [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = 5
    rots = rot.from_euler(np.linspace(0, 40, F)[:, None, None] * np.ones((F, 3, 3)), "ZYX")
    clip = Clip(sk, 10, rots, np.broadcast_to(sk.offsets, (F, 3, 3)), metadata={"unit": 1.0})
    out = tmp_path / "m.glb"
    conversion.write(out, clip.keyframed([0, 2, 4]))
    doc, _ = _doc(out)
    assert doc["nodes"][3] == {"name": "skeleton", "children": [0, 1]}
    assert doc["skins"][0]["skeleton"] == 3


def test_single_frame_clip(tmp_path: Path) -> None:
    clip = make_clip(frames=1)
    out = tmp_path / "one.glb"
    conversion.write(out, clip)
    doc, blob = _doc(out)
    anim = doc["animations"][0]
    assert len(anim["channels"]) >= 1
    assert _acc(doc, blob, anim["samplers"][0]["input"]).tolist() == [[0.0]]


def test_missing_pygltflib(tmp_path: Path, kclip: KeyframedClip, monkeypatch: pytest.MonkeyPatch) -> None:
    with_lib = tmp_path / "with.glb"
    conversion.write(with_lib, kclip)
    # The writer builds its JSON itself (plugins/mocapcompress_gltf/_document.py): the same bytes without
    # pygltflib; reading needs it and says how to install it.
    monkeypatch.setitem(sys.modules, "pygltflib", None)
    out = tmp_path / "x.glb"
    conversion.write(out, kclip)
    assert out.read_bytes() == with_lib.read_bytes()
    with pytest.raises(MissingDependencyError, match=r"pip install 'mocapcompress\[gltf\]'"):
        conversion.read(out)


def test_non_finite_values_are_refused(tmp_path: Path, kclip: KeyframedClip) -> None:
    from mocapcompress.errors import MocapError

    t = kclip.translations.copy()
    t[3, 0, 1] = np.inf
    bad = KeyframedClip(kclip.skeleton, kclip.fps, kclip.num_frames, kclip.keys, kclip.rotations, t)
    out = tmp_path / "x.glb"
    with pytest.raises(MocapError, match="translations has a non-finite value at key 3, joint 'root'"):
        conversion.write(out, bad)
    assert not out.exists()


def test_unknown_interpolation_is_refused(tmp_path: Path, kclip: KeyframedClip, monkeypatch: pytest.MonkeyPatch) -> None:
    from mocapcompress import model
    from mocapcompress.errors import UnsupportedFeatureError

    monkeypatch.setattr(model, "INTERPOLATIONS", ("linear", "cubic", "step"))
    step = KeyframedClip(kclip.skeleton, kclip.fps, kclip.num_frames, kclip.keys, kclip.rotations,
                         kclip.translations, interpolation="step")
    with pytest.raises(UnsupportedFeatureError, match="LINEAR or CUBICSPLINE keys; got 'step'"):
        conversion.write(tmp_path / "c.glb", step)


@pytest.mark.parametrize("height, unit, name", [(26.0, 0.0254 / 0.45, "CMU"), (66.0, 0.0254, "in"),
                                                 (1.8, 1.0, "m"), (5.0, 1.7 / 5.0, "scaled to 1.7 m")])
def test_unit_heuristic_candidates(height: float, unit: float, name: str) -> None:
    from mocapcompress_gltf import resolve_unit_scale

    sk = Skeleton(["a", "b"], [-1, 0], [[0, 0, 0], [0, height, 0]])
    clip = Clip(sk, 30, np.tile(rot.IDENTITY, (2, 2, 1)), np.broadcast_to(sk.offsets, (2, 2, 3)))
    scale, how = resolve_unit_scale(clip.keyframed([0, 1]))
    assert scale == pytest.approx(unit) and name in how


def test_keys_float32_cannot_separate_are_refused(tmp_path: Path, kclip: KeyframedClip) -> None:
    from mocapcompress.errors import UnsupportedFeatureError

    # At 120 fps, float32 seconds near 500,000 s are 1/32 s apart: of 3 neighbouring frames, 2 share a time.
    F = 60_000_001
    keys = [0, F - 3, F - 2, F - 1]
    long = KeyframedClip(kclip.skeleton, 120.0, F, keys, kclip.rotations[:4], kclip.translations[:4])
    with pytest.raises(UnsupportedFeatureError, match="too long for float32 key times at 120 fps"):
        conversion.write(tmp_path / "l.glb", long, size_ratio=False)


@pytest.mark.parametrize("suffix, options", [(".glb", {"interpolation": "cubic"}), (".gltf", {}),
                                             (".gltf", {"embed": True})])
def test_every_frame_size_estimate_matches_the_real_file(tmp_path: Path, suffix: str, options: dict) -> None:
    from mocapcompress_gltf import asset_extras

    clip = make_clip(frames=300)
    embed = options.get("embed", False)
    kclip, _ = mc.compress(clip, "uniform", ratio=0.05, fit=True, interpolation=options.get("interpolation", "linear"))
    out = tmp_path / f"s{suffix}"
    conversion.write(out, kclip, embed=embed) if suffix == ".gltf" else conversion.write(out, kclip)
    estimate = asset_extras(out)["mocapcompress:size"]["dense_bytes"]
    dense = tmp_path / f"d{suffix}"
    conversion.write(dense, kclip.sample(), size_ratio=False, channel_tolerance=0,
                     **({"embed": embed} if suffix == ".gltf" else {}))
    real = sum(p.stat().st_size for p in tmp_path.iterdir() if p.name.startswith("d"))
    assert abs(estimate - real) <= max(100, 0.002 * real), (estimate, real)


def test_values_beyond_float32_are_refused_with_a_message(tmp_path: Path) -> None:
    clip = make_clip(frames=5)
    t = np.array(clip.translations)
    t[2, 0, 1] = 1e35
    huge = Clip(clip.skeleton, clip.fps, clip.rotations, t, metadata=clip.metadata)
    out = tmp_path / "h.glb"
    with pytest.raises(MocapError, match="cannot write glTF: translations has a value beyond 1e"):
        conversion.write(out, huge)
    assert not out.exists()


@pytest.mark.parametrize("options", [{}, {"meshopt": True}, {"mesh_quantization": True}, {"quantize": False},
                                     {"embed": True}], ids=["default", "meshopt", "meshq", "float", "embed"])
def test_the_writer_prints_its_json_as_pygltflib_did(kclip: KeyframedClip, options: dict,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    # _document.py stands in for pygltflib's objects on the write side (same fields, order, defaults and
    # empty-value rule): with pygltflib's own classes in its place the writer prints the same bytes.
    if options.get("meshopt"):
        pytest.importorskip("meshopt")
    from mocapcompress_gltf import _write

    takes = (kclip.with_metadata(animation="again"),)
    ours = [_write.encode(kclip, suffix, others=takes, **options)[:2] for suffix in (".gltf", ".glb")]
    monkeypatch.setattr(_write, "_document", pygltflib)
    theirs = [_write.encode(kclip, suffix, others=takes, **options)[:2] for suffix in (".gltf", ".glb")]
    assert ours == theirs
    assert ours[0][0].count(b'"channels"') == 2  # both animations, in a document with every kind of object
