"""glTF in, glTF out: the source asset survives, only its animation data is replaced (issue 16).

Every shared glTF file (Khronos samples: Fox.glb with three animations and an embedded PNG,
RiggedFigure, RiggedSimple as .glb and as .gltf with a .bin, SimpleSkin with data URIs) goes
through :func:`mocapcompress.conversion.convert` with the defaults, and the output is checked
against the input: the same meshes, materials, textures, images (their bytes), samplers, skins,
nodes, scenes and animation names; fewer keys; the Khronos validator; three.js playing every
animation (tests/js/three_play_all.mjs) close to the input played the same way.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mocapcompress import conversion
from mocapcompress.cli import main
from mocapcompress.model import KeyframedClip

pytest.importorskip("pygltflib")
from mocapcompress_gltf._container import Asset, load  # noqa: E402

JS = Path(__file__).resolve().parent / "js"
FILES = ("Fox.glb", "RiggedFigure.glb", "RiggedSimple.glb", "RiggedSimple_gltf/RiggedSimple.gltf", "SimpleSkin.gltf")


def _accessor_values(asset: Asset, index: int) -> tuple[Any, ...]:
    """What an accessor means (its type and values), whatever view or offset holds it."""
    acc = asset.doc["accessors"][index]
    meta = {k: v for k, v in acc.items() if k not in ("bufferView", "byteOffset", "sparse")}
    return json.dumps(meta, sort_keys=True), asset.accessor(index, "test").tobytes()


def _resolved(asset: Asset, value: Any, key: str = "") -> Any:
    """``value`` (a piece of the JSON) with accessor indices replaced by what they hold."""
    if isinstance(value, dict):
        return {k: _resolved(asset, v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [_resolved(asset, v) for v in value]
    if key in ("inverseBindMatrices", "indices", "POSITION", "NORMAL", "TANGENT") or key.startswith(
            ("TEXCOORD_", "COLOR_", "JOINTS_", "WEIGHTS_")):
        return _accessor_values(asset, value)
    return value


def _image_bytes(asset: Asset, image: dict[str, Any]) -> bytes:
    if "bufferView" in image:
        view = asset.doc["bufferViews"][image["bufferView"]]
        off = view.get("byteOffset", 0)
        return asset.buffers[view["buffer"]][off:off + view["byteLength"]]
    return (asset.path.parent / image["uri"]).read_bytes()


def _names(src: Path) -> list[str]:
    """The reader's list of the file's animations (its ``animations`` hook)."""
    listing = conversion._reader_for(src, None).animations
    assert listing is not None
    return list(listing(src))


def _channel_keys(asset: Asset) -> list[int]:
    """Per animation, the keys over all its channels (sum of the samplers' input counts)."""
    out = []
    for anim in asset.doc.get("animations", []):
        out.append(sum(asset.doc["accessors"][anim["samplers"][c["sampler"]]["input"]]["count"]
                       for c in anim["channels"]))
    return out


@pytest.fixture(scope="module")
def converted(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Path, Path, conversion.Conversion]]:
    """Every shared glTF file converted with the defaults to .glb, plus the .gltf ones to .gltf elsewhere."""
    from realdata import SHARED

    data = SHARED / "gltf"
    if not data.is_dir():
        pytest.skip(f"{data} is missing")
    out_dir = tmp_path_factory.mktemp("asset")
    other = tmp_path_factory.mktemp("elsewhere")
    done = []
    for name in FILES:
        src = data / name
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the asset is rewritten: no fallback warning
            dst = out_dir / (Path(name).stem + src.suffix.replace(".", "_") + ".glb")  # two RiggedSimple inputs
            done.append((src, dst, conversion.convert(src, dst, measure=True)))  # the stats bound the tests
            if src.suffix == ".gltf":
                dst = other / (Path(name).stem + ".gltf")
                done.append((src, dst, conversion.convert(src, dst, measure=True)))
    return done


_SAME = ("meshes", "materials", "textures", "samplers", "skins", "nodes", "scenes", "scene", "cameras",
         "extensionsUsed", "extensionsRequired", "extras", "extensions")


@pytest.mark.realdata
def test_the_asset_is_kept_and_only_the_animation_data_replaced(converted: list) -> None:
    for src, dst, result in converted:
        a, b = load(src), load(dst)
        for key in _SAME:
            assert _resolved(a, a.doc.get(key)) == _resolved(b, b.doc.get(key)), f"{dst.name}: {key} differs"
        head_a = {k: v for k, v in a.doc["asset"].items() if k != "extras"}
        assert head_a == {k: v for k, v in b.doc["asset"].items() if k != "extras"}, dst.name
        assert len(a.doc.get("images", [])) == len(b.doc.get("images", [])), dst.name
        for ia, ib in zip(a.doc.get("images", []), b.doc.get("images", []), strict=True):
            assert {k: v for k, v in ia.items() if k != "bufferView"} == \
                {k: v for k, v in ib.items() if k != "bufferView"}, dst.name
            assert _image_bytes(a, ia) == _image_bytes(b, ib), f"{dst.name}: image bytes differ"
        names_a = [an.get("name") for an in a.doc["animations"]]
        assert names_a == [an.get("name") for an in b.doc["animations"]], dst.name
        for an_a, an_b in zip(a.doc["animations"], b.doc["animations"], strict=True):
            # The channels animate the nodes the source animated (a path may join where the motion needs it).
            targets = {(c["target"]["node"], c["target"]["path"]) for c in an_a["channels"]}
            assert targets <= {(c["target"]["node"], c["target"]["path"]) for c in an_b["channels"]}, dst.name
        # One packed buffer: every view is used and no byte of buffer 0 lies outside a view.
        assert len(b.doc["buffers"]) == 1, dst.name
        spans = sorted((v.get("byteOffset", 0), v.get("byteOffset", 0) + v["byteLength"])
                       for v in b.doc["bufferViews"])
        gaps = sum(max(0, lo - hi) for (_, hi), (lo, _) in zip(spans, spans[1:], strict=False)) + spans[0][0]
        assert gaps <= 3 * len(spans) and b.doc["buffers"][0]["byteLength"] - spans[-1][1] <= 3, dst.name
        # The source's own .bin is not referenced by the output: its data is in the output's buffer.
        if dst.suffix == ".gltf":
            assert b.doc["buffers"][0]["uri"] == dst.with_suffix(".bin").name
        assert dst in result.outputs


#: Inputs whose every key is needed (kept, not fewer): RiggedSimple.gltf (the hand-cleaned one) animates one
#: rotation with 3 keys, rest - bend - rest. (SimpleSkin.gltf's 12 keys half a second apart are samples of a
#: sine, so convert compresses them like any sampled input: fewer keys.)
_MINIMAL = ("RiggedSimple.gltf",)


@pytest.mark.realdata
def test_each_animation_has_fewer_keys(converted: list) -> None:
    rows = []
    for src, dst, _ in converted:
        keys_in, keys_out = _channel_keys(load(src)), _channel_keys(load(dst))
        a = load(src)
        for i, (k_in, k_out) in enumerate(zip(keys_in, keys_out, strict=True)):
            per_track = max(a.doc["accessors"][s["input"]]["count"] for s in a.doc["animations"][i]["samplers"])
            rows.append((dst.name, i, k_in, k_out, src.stat().st_size, dst.stat().st_size))
            if per_track > 2 and src.name not in _MINIMAL:
                assert k_out < k_in, f"{dst.name} animation {i}: {k_out} keys out, {k_in} in"
            else:
                assert k_out <= k_in, f"{dst.name} animation {i}: {k_out} keys out, {k_in} in"
    print("\n".join(map(str, rows)))


@pytest.mark.node
@pytest.mark.realdata
def test_validator_reports_no_errors(converted: list, node: str) -> None:
    files = [str(dst) for _, dst, _ in converted] + [str(src) for src, _, _ in converted]
    run = subprocess.run([node, str(JS / "validate.mjs"), *files], capture_output=True, text=True, timeout=600,
                         check=False)
    assert run.returncode == 0, run.stderr
    reports = {r["file"]: r for r in map(json.loads, run.stdout.splitlines())}
    for src, dst, _ in converted:
        out, inp = reports[str(dst)], reports[str(src)]
        # RiggedFigure's own mesh has weights that do not sum to 1 (31 errors in the input): kept as they are,
        # they are the only errors allowed, and no issue may be new.
        issues = {(m["code"], m["pointer"], m["message"]) for m in inp["messages"]}
        new = [m for m in out["messages"] if (m["code"], m["pointer"], m["message"]) not in issues
               and m["severity"] <= 1]
        assert not new, f"{dst.name}: {new[:5]}"
        assert out["errors"] <= inp["errors"] and out["warnings"] <= inp["warnings"], dst.name
        if inp["errors"] == 0:
            assert out["errors"] == 0, dst.name


@pytest.mark.node
@pytest.mark.realdata
def test_three_plays_every_animation_like_the_input(converted: list, tmp_path: Path, node: str) -> None:
    jobs = []
    for i, (src, dst, _) in enumerate(converted):
        names = _names(src)
        clips = [conversion.read(src, animation=str(a)) for a in range(len(names))]
        times = [(np.arange(c.num_frames) / c.fps).tolist() for c in clips]
        for tag, f in (("in", src), ("out", dst)):
            jobs.append({"file": str(f), "times": times, "out": str(tmp_path / f"{i}_{tag}.json")})
    (tmp_path / "jobs.json").write_text(json.dumps(jobs))
    run = subprocess.run([node, str(JS / "three_play_all.mjs"), str(tmp_path / "jobs.json")], capture_output=True,
                         text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr
    for i, (_, dst, result) in enumerate(converted):
        played_in = json.loads((tmp_path / f"{i}_in.json").read_text())
        played_out = json.loads((tmp_path / f"{i}_out.json").read_text())
        assert played_in["names"] == played_out["names"]
        stats = dict(result.animations) if result.animations else {"": result.stats}
        for a, (pin, pout) in enumerate(zip(played_in["animations"], played_out["animations"], strict=True)):
            assert pin["name"] == pout["name"] and abs(pin["duration"] - pout["duration"]) < 1e-5, dst.name
            w_in, w_out = np.asarray(pin["world"]), np.asarray(pout["world"])
            assert w_in.shape == w_out.shape and w_in.size, dst.name
            err = float(np.linalg.norm(w_in - w_out, axis=-1).max())
            height = float(np.ptp(w_in.reshape(-1, 3), axis=0).max())
            s = list(stats.values())[a] if len(stats) > 1 else next(iter(stats.values()))
            # The compressor's own bound (its measured max error; none for a sparse input passed through),
            # plus the writer's per-channel removal (1e-3 of body height) and float32 / quantization.
            bound = (s.max_error if s is not None else 0.0) + 2e-3 * max(height, 1e-9) + 1e-5
            print(f"{dst.name} {pin['name']}: max joint error {err:.4g} (height {height:.4g}, bound {bound:.4g})")
            assert err <= bound, f"{dst.name} {pin['name']}: three.js poses differ by {err:.3g} (bound {bound:.3g})"


@pytest.mark.realdata
def test_a_changed_source_gives_a_new_figure_with_a_warning(shared_data: Path, tmp_path: Path) -> None:
    src = tmp_path / "Fox.glb"
    shutil.copy(shared_data / "gltf" / "Fox.glb", src)
    clips = [conversion.read(src, animation=str(i)) for i in range(3)]
    with open(src, "ab") as f:
        f.write(b"\0\0\0\0")  # the file is not what was read any more
    with pytest.warns(UserWarning, match="changed since it was read"):
        conversion.write(tmp_path / "out.glb", clips[0])
    doc = load(tmp_path / "out.glb").doc
    assert [m["name"] for m in doc["meshes"]] == ["figure"]  # the writer's own figure, not the fox


@pytest.mark.realdata
def test_fox_to_usd_gives_three_skel_animations(shared_data: Path, tmp_path: Path) -> None:
    pxr = pytest.importorskip("pxr")
    out = tmp_path / "fox.usda"
    result = conversion.convert(shared_data / "gltf" / "Fox.glb", out)
    assert [n for n, _ in result.animations] == ["Survey", "Walk", "Run"]
    stage = pxr.Usd.Stage.Open(str(out))
    anims = [p for p in stage.Traverse() if p.IsA(pxr.UsdSkel.Animation)]
    assert [p.GetName() for p in anims] == ["Survey", "Walk", "Run"]
    skel = next(p for p in stage.Traverse() if p.IsA(pxr.UsdSkel.Skeleton))
    source = pxr.UsdSkel.BindingAPI(skel).GetAnimationSourceRel().GetTargets()
    assert source == [anims[0].GetPath()]


@pytest.mark.realdata
def test_fox_to_bvh_warns_listing_the_others_and_writes_the_first(shared_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "fox.bvh"
    with pytest.warns(UserWarning, match=r"3 animations \('Survey', 'Walk', 'Run'\)"):
        conversion.convert(shared_data / "gltf" / "Fox.glb", out)
    first = conversion.read(shared_data / "gltf" / "Fox.glb", animation="Survey")
    assert conversion.read(out).num_frames == first.num_frames == 83


@pytest.mark.realdata
def test_option_animation_picks_walk(shared_data: Path, tmp_path: Path) -> None:
    out = tmp_path / "walk.bvh"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # one animation chosen: no warning about the others
        assert main(["convert", str(shared_data / "gltf" / "Fox.glb"), str(out), "-o", "animation=Walk"]) == 0
    assert conversion.read(out).num_frames == 18
    glb = tmp_path / "walk.glb"
    assert main(["convert", str(shared_data / "gltf" / "Fox.glb"), str(glb), "-o", "animation=Walk"]) == 0
    doc = load(glb).doc
    assert [a["name"] for a in doc["animations"]] == ["Walk"]
    assert [m["name"] for m in doc["meshes"]] == ["fox1"]


def test_several_takes_without_a_source_share_one_figure_and_unnamed_ones_get_labels(tmp_path: Path) -> None:
    from mocapcompress.testing import make_clip

    clip = make_clip(frames=20)
    takes = [clip.keyframed(np.arange(20), animation="a"), clip.keyframed([*range(0, 20, 2), 19], animation="b")]
    written = tmp_path / "two.gltf"
    conversion._write(written, takes[0], None, (), {"embed": True}, (takes[1],))
    doc = json.loads(written.read_text())
    assert [a["name"] for a in doc["animations"]] == ["a", "b"] and len(doc["skins"]) == 1
    del doc["animations"][1]["name"]
    src = tmp_path / "unnamed.gltf"
    src.write_text(json.dumps(doc))
    names = _names(src)
    assert names == ["a", "animation 1"]
    assert conversion.read(src, animation="1").metadata["animation"] == "animation 1"
    back = conversion.read(src, animation="animation 1")
    assert isinstance(back, KeyframedClip) and back.num_keys == 11


def _fox_as_gltf_with_image_file(shared_data: Path, folder: Path) -> Path:
    """Fox.glb as a .gltf with its buffer in fox.bin and its texture as the file fox.png beside it."""
    asset = load(shared_data / "gltf" / "Fox.glb")
    doc = json.loads(json.dumps(asset.doc))
    image = doc["images"][0]
    (folder / "fox.png").write_bytes(_image_bytes(asset, image))
    del image["bufferView"], image["mimeType"]
    image["uri"] = "fox.png"
    (folder / "fox.bin").write_bytes(asset.buffers[0])
    doc["buffers"][0]["uri"] = "fox.bin"
    src = folder / "fox.gltf"
    src.write_text(json.dumps(doc))
    return src


@pytest.mark.realdata
def test_image_files_stay_files_named_from_the_output_folder(shared_data: Path, tmp_path: Path, node: str) -> None:
    (tmp_path / "src").mkdir()
    (tmp_path / "out" / "deeper").mkdir(parents=True)
    src = _fox_as_gltf_with_image_file(shared_data, tmp_path / "src")
    for dst, uri in ((tmp_path / "src" / "fox_small.gltf", "fox.png"),
                     (tmp_path / "out" / "deeper" / "fox.glb", "../../src/fox.png")):
        conversion.convert(src, dst)
        doc = load(dst).doc
        assert doc["images"] == [{"uri": uri}], dst
        assert (dst.parent / uri).read_bytes() == (tmp_path / "src" / "fox.png").read_bytes()
        assert [a["name"] for a in doc["animations"]] == ["Survey", "Walk", "Run"]
    run = subprocess.run([node, str(JS / "validate.mjs"), str(tmp_path / "out" / "deeper" / "fox.glb")],
                         capture_output=True, text=True, timeout=600, check=False)
    report = json.loads(run.stdout)
    assert report["errors"] == 0 and report["warnings"] == 0, report["messages"][:5]


@pytest.mark.realdata
@pytest.mark.parametrize("options", [{"meshopt": True}, {"quantize": False}, {"channel_tolerance": 0},
                                     {"embed": True}], ids=["meshopt", "float", "every-key", "embed"])
def test_writer_options_apply_to_the_rewritten_animation_data(shared_data: Path, tmp_path: Path,
                                                               options: dict[str, Any]) -> None:
    src = shared_data / "gltf" / "Fox.glb"
    dst = tmp_path / ("fox.gltf" if options.get("embed") else "fox.glb")
    conversion.convert(src, dst, write_options=options)
    out = load(dst)
    assert [m["name"] for m in out.doc["meshes"]] == ["fox1"]
    anim_views = {out.doc["accessors"][s["output"]]["bufferView"] for a in out.doc["animations"]
                  for s in a["samplers"]}
    rot_types = {out.doc["accessors"][s["output"]]["componentType"] for a in out.doc["animations"]
                 for s, c in zip(a["samplers"], a["channels"], strict=True) if c["target"]["path"] == "rotation"}
    if options.get("meshopt"):
        assert out.doc["extensionsRequired"] == ["EXT_meshopt_compression"]
        assert all("EXT_meshopt_compression" in out.doc["bufferViews"][v]["extensions"] for v in anim_views)
        assert "extensions" not in out.doc["bufferViews"][out.doc["images"][0]["bufferView"]]  # only animation data
    else:
        assert "extensionsUsed" not in out.doc
    assert rot_types == ({5126} if options.get("quantize") is False else {5122})
    if options.get("channel_tolerance") == 0:
        # every pose key in every channel the source animated
        for a, take in zip(out.doc["animations"], [conversion.read(src, animation=str(i)) for i in range(3)],
                           strict=True):
            counts = {out.doc["accessors"][s["input"]]["count"] for s in a["samplers"]}
            assert max(counts) <= take.num_frames
    if options.get("embed"):
        assert out.doc["buffers"][0]["uri"].startswith("data:application/octet-stream;base64,")
    if shutil.which("node") and (JS / "node_modules" / "three").is_dir():
        jobs = [{"file": str(dst), "times": [[0.0, 0.5], [0.0, 0.5], [0.0, 0.5]], "out": str(tmp_path / "p.json")}]
        (tmp_path / "jobs.json").write_text(json.dumps(jobs))
        run = subprocess.run(["node", str(JS / "three_play_all.mjs"), str(tmp_path / "jobs.json")],
                             capture_output=True, text=True, timeout=600, check=False)
        assert run.returncode == 0, run.stderr
        played = json.loads((tmp_path / "p.json").read_text())
        assert [a["name"] for a in played["animations"]] == ["Survey", "Walk", "Run"]


def _fox_doc(shared_data: Path, folder: Path) -> tuple[dict[str, Any], Asset]:
    """Fox.glb's JSON with its buffer as folder/fox.bin (the caller edits the JSON and saves it)."""
    asset = load(shared_data / "gltf" / "Fox.glb")
    doc = json.loads(json.dumps(asset.doc))
    (folder / "fox.bin").write_bytes(asset.buffers[0])
    doc["buffers"][0]["uri"] = "fox.bin"
    return doc, asset


@pytest.mark.realdata
def test_channels_off_the_skin_are_kept_with_their_data(shared_data: Path, tmp_path: Path) -> None:
    doc, asset = _fox_doc(shared_data, tmp_path)
    # A marker node outside the skin, moved by Survey with a translation track of its own.
    doc["nodes"].append({"name": "marker", "extras": {"note": "kept"}})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    survey = doc["animations"][0]
    vec3 = next(s for s in survey["samplers"] if doc["accessors"][s["output"]]["type"] == "VEC3")
    survey["samplers"].append(dict(vec3))
    survey["channels"].append({"sampler": len(survey["samplers"]) - 1,
                               "target": {"node": len(doc["nodes"]) - 1, "path": "translation"}})
    survey["extras"] = {"take": 3}
    src = tmp_path / "fox.gltf"
    src.write_text(json.dumps(doc))
    dst = tmp_path / "out.glb"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        conversion.convert(src, dst)
    out = load(dst)
    survey_out = out.doc["animations"][0]
    assert survey_out["extras"] == {"take": 3}
    marker = [(c, survey_out["samplers"][c["sampler"]]) for c in survey_out["channels"]
              if c["target"]["node"] == len(doc["nodes"]) - 1]
    assert len(marker) == 1 and marker[0][0]["target"]["path"] == "translation"
    s = marker[0][1]
    src_asset = load(src)
    np.testing.assert_array_equal(out.accessor(s["input"], "t"), src_asset.accessor(vec3["input"], "t"))
    np.testing.assert_array_equal(out.accessor(s["output"], "v"), src_asset.accessor(vec3["output"], "v"))
    assert out.doc["nodes"][-1] == {"name": "marker", "extras": {"note": "kept"}}


@pytest.mark.realdata
def test_an_animated_node_between_joints_gives_a_new_figure_with_a_warning(shared_data: Path,
                                                                            tmp_path: Path) -> None:
    doc, _ = _fox_doc(shared_data, tmp_path)
    # Node 0 ('root') is above the root joint, not a joint: its motion is folded into the joint.
    walk = doc["animations"][1]
    rot = next(s for s in walk["samplers"] if doc["accessors"][s["output"]]["type"] == "VEC4")
    walk["samplers"].append(dict(rot))
    walk["channels"].append({"sampler": len(walk["samplers"]) - 1, "target": {"node": 0, "path": "rotation"}})
    src = tmp_path / "fox.gltf"
    src.write_text(json.dumps(doc))
    with pytest.warns(UserWarning, match="animates node 0, which is not a joint"):
        conversion.convert(src, tmp_path / "out.glb")
    assert [m["name"] for m in load(tmp_path / "out.glb").doc["meshes"]] == ["figure"]


@pytest.mark.realdata
def test_an_unknown_extension_keeps_every_index_and_says_so(shared_data: Path, tmp_path: Path) -> None:
    doc, _ = _fox_doc(shared_data, tmp_path)
    doc["extensionsUsed"] = ["VENDOR_refers_by_index"]
    doc["nodes"][1]["extensions"] = {"VENDOR_refers_by_index": {"accessor": 4}}  # the skin's matrices, say
    src = tmp_path / "fox.gltf"
    src.write_text(json.dumps(doc))
    dst = tmp_path / "out.glb"
    with pytest.warns(UserWarning, match="VENDOR_refers_by_index, which may refer to accessors"):
        conversion.convert(src, dst)
    out = load(dst).doc
    # Nothing renumbered: the vendor's index still names the same accessor, old animation data included.
    assert out["accessors"][:len(doc["accessors"])] == doc["accessors"]
    assert [{k: v for k, v in view.items() if k != "byteOffset"} for view in out["bufferViews"][:8]] == \
        [{k: v for k, v in view.items() if k != "byteOffset"} for view in doc["bufferViews"]]
    assert out["nodes"][1]["extensions"] == {"VENDOR_refers_by_index": {"accessor": 4}}
    assert out["extensionsUsed"] == ["VENDOR_refers_by_index"]
    assert len(out["accessors"]) > len(doc["accessors"])  # the new animation data follows
