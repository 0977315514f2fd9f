"""Real glTF clients on the writer's output: Khronos glTF-Validator and three.js, in Node (tests/js).

These skip, saying why, where Node.js or ``tests/js/node_modules`` (``npm ci`` in
tests/js) is missing; CI sets MOCAPCOMPRESS_REQUIRE_NODE=1 so they cannot skip there.
Each check runs its files in one Node process.
"""

from __future__ import annotations

import json
import re
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip, Skeleton
from mocapcompress.testing import make_clip

pytestmark = pytest.mark.node
pytest.importorskip("pygltflib")

JS = Path(__file__).resolve().parent / "js"
CMU = re.compile(r"^\d+_\d+")  # CMU trial names: 05_06.bvh, 02_01_daz.bvh, 16_01_30fps.bvh, ...


def _validate(node: str, files: list[Path]) -> list[dict]:
    run = subprocess.run([node, str(JS / "validate.mjs"), *map(str, files)], capture_output=True, text=True,
                         timeout=900, check=False)
    assert run.returncode == 0, run.stderr
    return [json.loads(line) for line in run.stdout.splitlines()]


def _three(node: str, tmp: Path, jobs: list[tuple[Path, np.ndarray]], skinned: bool = False) -> list[dict]:
    spec = [{"file": str(f), "times": t.tolist(), "out": str(tmp / f"{f.stem}.three.json"), "skinned": skinned}
            for f, t in jobs]
    (tmp / "jobs.json").write_text(json.dumps(spec))
    run = subprocess.run([node, str(JS / "three_sample.mjs"), str(tmp / "jobs.json")], capture_output=True,
                         text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr
    return [json.loads(Path(s["out"]).read_text()) for s in spec]


def _clean(report: dict) -> None:
    bad = [m for m in report["messages"] if m["severity"] <= 1]
    assert report["errors"] == 0 and report["warnings"] == 0, f"{report['file']}: {bad[:5]}"


def _assert_plays_like_sample(played: dict, kclip: KeyframedClip, scale: float, where: str) -> None:
    ref = kclip.sample()
    r = np.asarray(played["rotations"])
    t = np.asarray(played["translations"])
    assert r.shape == ref.rotations.shape, where
    sign = np.where(np.sum(r * ref.rotations, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    dr = np.abs(r * sign - ref.rotations).max()
    dt = np.abs(t - ref.translations * scale).max()
    # Key times are float32 in the file: a frame time lands up to ~1e-7 s beside its key, which on a
    # one-frame step segment (keys f and f + 1, a 170-degree flip) moves the rotation by ~1e-5.
    assert dr <= 1e-4 and dt <= 1e-5, f"{where}: three.js differs from sample() by {dr:.3g} (rot), {dt:.3g} m"


def _assert_world_like(played: dict, expect: np.ndarray, height: float, bound: float, where: str) -> None:
    """three.js world joint positions (metres) equal ``expect`` (F, J, 3) within ``bound`` x body height."""
    w = np.asarray(played["world"])
    assert w.shape == expect.shape, where
    err = np.linalg.norm(w - expect, axis=-1).max()
    assert err <= bound * height, f"{where}: three.js world positions differ by {err:.3g} m ({err / height:.3g} h)"


def _synthetic() -> list[tuple[str, KeyframedClip]]:
    """Edge cases: scales, several roots, one frame, no mesh is an option below."""
    clip = make_clip(frames=90)
    out = [("plain", clip.keyframed([0, 10, 11, 40, 89]))]
    scales = np.ones((90, clip.num_joints, 3))
    scales[:, 1] = np.linspace(1, 2, 90)[:, None]
    scaled = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, scales, clip.metadata)
    out.append(("scaled", scaled.keyframed([0, 45, 89])))
    sk = Skeleton(["a", "b", "c"], [-1, -1, 1], [[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]])
    rots = rot.from_euler(np.linspace(0, 60, 5)[:, None, None] * np.ones((5, 3, 3)), "ZYX")
    two_roots = Clip(sk, 10, rots, np.broadcast_to(sk.offsets, (5, 3, 3)), metadata={"unit": 1.0})
    out.append(("two_roots", two_roots.keyframed([0, 2, 4])))
    out.append(("one_frame", make_clip(frames=1).keyframed([0])))
    return out


def test_validator_on_synthetic_clips(node: str, tmp_path: Path) -> None:
    files = []
    for name, kclip in _synthetic():
        for suffix, opts in ((".glb", {}), (".gltf", {}), ("_embed.gltf", {"embed": True}), ("_nomesh.glb", {"mesh": False}),
                             ("_float.glb", {"quantize": False}), ("_meshq.glb", {"mesh_quantization": True}),
                             ("_meshopt.glb", {"meshopt": True}),
                             ("_meshopt.gltf", {"meshopt": True})):
            f = tmp_path / f"{name}{suffix}"
            conversion.write(f, kclip, **opts)
            files.append(f)
    spaced = tmp_path / "a walk (1).gltf"  # the buffer URI is percent-encoded
    conversion.write(spaced, _synthetic()[0][1])
    files.append(spaced)
    reports = _validate(node, files)
    assert len(reports) == len(files)
    for rep in reports:
        _clean(rep)
        # Without the mesh nothing references the skin (kept for the joint list): one UNUSED_OBJECT info.
        expected = [("UNUSED_OBJECT", "/skins/0")] if "_nomesh" in rep["file"] else []
        if "_meshopt" in rep["file"]:
            # The validator does not know EXT_meshopt_compression, so it cannot see buffer 0 (the compressed
            # data) used: two infos, no warning.
            # (KHR_mesh_quantization, which comes with it, is known: extensionsUsed/0).
            expected = [("UNSUPPORTED_EXTENSION", "/extensionsUsed/1"), ("UNUSED_OBJECT", "/buffers/0")]
        assert [(m["code"], m["pointer"]) for m in rep["messages"]] == expected, rep["file"]


@pytest.mark.parametrize("options", [{"channel_tolerance": 0}, {"channel_tolerance": 0, "quantize": False},
                                     {"channel_tolerance": 0, "meshopt": True}], ids=["quantized", "float", "meshopt"])
def test_three_plays_synthetic_clips(node: str, tmp_path: Path, options: dict) -> None:
    cases = [(n, k) for n, k in _synthetic() if n != "one_frame"]
    jobs = []
    for name, kclip in cases:
        f = tmp_path / f"{name}.glb"
        conversion.write(f, kclip, **options)
        jobs.append((f, np.arange(kclip.num_frames) / kclip.fps))
    for (name, kclip), played in zip(cases, _three(node, tmp_path, jobs)):
        scale = kclip.metadata["unit"]
        # Normalized shorts put each quaternion component within 1.5e-5 of the float: rotations within 1e-4.
        _assert_plays_like_sample(played, kclip, scale, name)
        expect = kinematics.world_positions(kclip.sample()) * scale
        height = kinematics.body_height(kclip.sample()) * scale
        _assert_world_like(played, expect, height, 1e-4 if options.get("quantize", True) else 1e-5, name)


def test_quantized_figure_mesh_skins_like_the_float_one(node: str, tmp_path: Path) -> None:
    """KHR_mesh_quantization's dequantization lives in the inverse bind matrices (a skinned mesh's node
    transform is ignored): three.js must put every skinned vertex where the float32 mesh puts it."""
    kclip = make_clip(frames=90).keyframed([0, 10, 11, 40, 89])
    files = {}
    # every pose key in every track (meshopt's rotations then at 16 bits): the files differ in the mesh only
    for name, opts in (("float", {}), ("quantized", {"mesh_quantization": True}), ("meshopt", {"meshopt": True})):
        files[name] = tmp_path / f"{name}.glb"
        conversion.write(files[name], kclip, channel_tolerance=0, **opts)
    for report in _validate(node, list(files.values())):
        _clean(report)
    doc = json.loads(files["quantized"].read_bytes()[20:20 + int.from_bytes(files["quantized"].read_bytes()[12:16],
                                                                             "little")])
    assert doc["extensionsRequired"] == ["KHR_mesh_quantization"]
    assert doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["componentType"] == 5123
    assert files["quantized"].stat().st_size < files["float"].stat().st_size
    times = np.array([0.0, 0.2, 0.6, (kclip.num_frames - 1) / kclip.fps])
    played = _three(node, tmp_path, [(f, times) for f in files.values()], skinned=True)
    ref = np.asarray(played[0]["skinned"])
    height = kinematics.body_height(kclip.sample()) * kclip.metadata["unit"]
    assert ref.shape[0] == len(times) and ref.shape[1] > 0
    for name, p in zip(list(files)[1:], played[1:]):
        got = np.asarray(p["skinned"])
        assert got.shape == ref.shape, name
        if name == "meshopt":
            # meshopt files reorder the vertices for the codec: each one is matched to the float mesh's
            # nearest, both ways, at every time (the same mesh, in another order)
            d = np.linalg.norm(got[:, :, None] - ref[:, None], axis=-1)
            err = max(d.min(axis=2).max(), d.min(axis=1).max())
        else:
            err = np.linalg.norm(got - ref, axis=-1).max()
        assert err <= 1e-4 * height, f"{name}: skinned vertices {err:.3g} m from the float32 mesh's"


@pytest.fixture(scope="module")
def cmu_outputs(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Path, KeyframedClip, float]]:
    """Every CMU clip in ../shared/data/bvh, compressed with the default method, written as .glb and .gltf."""
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"  # the shared_data fixture's folder
    bvh = sorted(p for p in data.glob("*.bvh") if CMU.match(p.name))
    assert bvh, f"no CMU clips in {data}"
    tmp = tmp_path_factory.mktemp("cmu_gltf")
    out = []
    for src in bvh:
        kclip, _ = mc.compress(conversion.read(src))
        kclip = kclip.__class__(**{**kclip.__dict__, "metadata": {**kclip.metadata, "source": src.name}})
        glb, gltf = tmp / f"{src.stem}.glb", tmp / f"{src.stem}.gltf"
        conversion.write(glb, kclip)
        conversion.write(gltf, kclip)
        # every pose key in every channel (three.js = sample()), quantized; float32; meshopt
        conversion.write(tmp / f"{src.stem}_keys.glb", kclip, channel_tolerance=0)
        conversion.write(tmp / f"{src.stem}_float.glb", kclip, quantize=False)
        conversion.write(tmp / f"{src.stem}_meshopt.glb", kclip, meshopt=True, channel_tolerance=0)
        conversion.write(tmp / f"{src.stem}_meshopt12.glb", kclip, meshopt=True)  # the filter's bits from the budget
        from mocapcompress_gltf import resolve_unit_scale

        out.append((glb, kclip, resolve_unit_scale(kclip)[0]))
    return out


_VARIANTS = ("", "_keys", "_float", "_meshopt", "_meshopt12")


@pytest.mark.realdata
def test_validator_on_every_cmu_clip(node: str, cmu_outputs: list) -> None:
    files = [p for glb, _, _ in cmu_outputs
             for p in (glb.with_suffix(".gltf"), *(glb.with_name(glb.stem + v + ".glb") for v in _VARIANTS))]
    reports = _validate(node, files)
    assert [r["file"] for r in reports] == [str(f) for f in files]
    for rep in reports:
        _clean(rep)
    plain = [r for r in reports if "_meshopt" not in r["file"]]
    assert sum(r["infos"] for r in plain) == 0, [r["messages"] for r in plain if r["infos"]][:2]
    for rep in reports:
        if "_meshopt" in rep["file"]:
            assert {m["code"] for m in rep["messages"]} == {"UNSUPPORTED_EXTENSION", "UNUSED_OBJECT"}, rep["file"]


@pytest.mark.realdata
def test_three_plays_every_cmu_clip_like_sample(node: str, cmu_outputs: list, tmp_path: Path) -> None:
    """Every pose key kept (quantized, and meshopt): three.js = sample() within 1e-4 of body height (world
    positions); the default file (per-channel keys) and the default meshopt file (filtered rotations) play
    in three.js as this reader reads them."""
    jobs = []
    for glb, k, _ in cmu_outputs:
        for v in ("_keys", "_meshopt", "", "_meshopt12"):
            jobs.append((glb.with_name(glb.stem + v + ".glb"), np.arange(k.num_frames) / k.fps))
    played_all = iter(_three(node, tmp_path, jobs))
    from mocapcompress_gltf._write import CHANNEL_TOLERANCE, THINNING_ERROR_SHARE, error_tolerance

    for glb, kclip, scale in cmu_outputs:
        expect = kinematics.world_positions(kclip.sample()) * scale
        height = kinematics.body_height(kclip.sample()) * scale
        tol = error_tolerance(kclip, CHANNEL_TOLERANCE, THINNING_ERROR_SHARE)
        for v in ("_keys", "_meshopt"):
            played = next(played_all)
            assert played["names"] == list(kclip.skeleton.names), glb.name
            _assert_plays_like_sample(played, kclip, scale, glb.name + v)
            _assert_world_like(played, expect, height, 1e-4, glb.name + v)
        for v in ("", "_meshopt12"):
            played = next(played_all)
            path = glb.with_name(glb.stem + v + ".glb")
            back = conversion.read(path)
            # three.js does not renormalize the decoded shorts (|q| is 1 within ~3e-5): within 1e-4, not 1e-5
            _assert_world_like(played, kinematics.world_positions(back.sample()), height, 1e-4, path.name)
            # per channel: channel_tolerance (0.1%) or the playback's own mean error, adding up along chains
            _assert_world_like(played, expect, height, max(2e-2, 5 * tol), path.name)


@pytest.mark.realdata
def test_validator_on_clips_from_other_sources(node: str, shared_data: Path, tmp_path: Path) -> None:
    """Re-written Khronos samples (metres, unnamed joints) and BVH quirks: colons in names, 6-channel joints,
    no End Site, one frame, a 2-frame fixture."""
    sources = [shared_data / "gltf" / n for n in ("RiggedFigure.glb", "RiggedSimple.glb", "SimpleSkin.gltf")]
    sources += [shared_data / "bvh" / n for n in ("20tab_test_freebvh.bvh", "blender_export_cmu_01-01_v01.bvh",
                                                  "fairmotion_sinusoidal.bvh", "dme_rest_1frame.bvh",
                                                  "bvh_anim_test_simple.bvh", "brekel_kinect_body1.bvh")]
    files = []
    for src in sources:
        f = tmp_path / f"{src.stem}.glb"
        clip = conversion.read(src)
        # Without its provenance a clip read from glTF gets this writer's own figure (with it, the source
        # asset is rewritten instead: tests/test_gltf_asset.py), which is what is checked here.
        meta = {k: v for k, v in clip.metadata.items() if k != "gltf:source"}
        conversion.write(f, replace(clip, metadata=meta))
        files.append(f)
    for rep in _validate(node, files):
        _clean(rep)
        assert rep["infos"] == 0, rep["messages"]


@pytest.mark.realdata
def test_reader_agrees_with_three_on_sample_files(node: str, shared_data: Path, tmp_path: Path) -> None:
    """Third-party files: the reader's world joint positions equal three.js playback at the same times."""
    files = [shared_data / "gltf" / n for n in ("RiggedFigure.glb", "RiggedSimple.glb", "SimpleSkin.gltf")]
    clips = [conversion.read(f, sparse=False) for f in files]
    played = _three(node, tmp_path, [(f, np.arange(c.num_frames) / c.fps) for f, c in zip(files, clips)])
    for f, clip, p in zip(files, clips, played):
        # The reader orders joints parents-first; map three's skin order onto it by node name.
        where = {(n or f"node{j}"): i for i, (n, j) in enumerate(zip(p["names"], p["joints"]))}
        order = [where[n] for n in clip.skeleton.names]
        ours = kinematics.world_positions(clip)
        theirs = np.asarray(p["world"])[:, order]
        np.testing.assert_allclose(ours, theirs, atol=1e-5, err_msg=f.name)


def _cubic_cases() -> list[tuple[str, KeyframedClip]]:
    """Fitted cubic keys (CUBICSPLINE): a synthetic walk, with scales, and the minimum of two keys."""
    from mocapcompress.compression.cubic import fit_cubic

    clip = make_clip(frames=90)
    scales = np.ones((90, clip.num_joints, 3))
    scales[:, 1] = (1.0 + 0.5 * np.sin(np.linspace(0, 3, 90)))[:, None]
    scaled = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, scales, clip.metadata)
    return [
        ("cubic", fit_cubic(clip, np.array([0, 10, 11, 40, 89]))),
        ("cubic_scaled", fit_cubic(scaled, np.array([0, 30, 60, 89]))),
        ("cubic_two_keys", fit_cubic(clip, np.array([0, 89]), fit_values=False)),
    ]


def test_cubic_output_validates_and_plays_like_sample(node: str, tmp_path: Path) -> None:
    cases = _cubic_cases()
    files, jobs = [], []
    for name, kclip in cases:
        for suffix in (".glb", ".gltf"):
            f = tmp_path / f"{name}{suffix}"
            conversion.write(f, kclip)
            files.append(f)
        jobs.append((tmp_path / f"{name}.glb", np.linspace(0, (kclip.num_frames - 1) / kclip.fps, 301)))
    for rep in _validate(node, files):
        _clean(rep)
        assert rep["infos"] == 0, rep["messages"]
    for (name, kclip), played in zip(cases, _three(node, tmp_path, jobs)):
        # Fractional frames too: the spline between keys, not only at frames.
        frames = np.linspace(0, kclip.num_frames - 1, 301)
        ref = kclip.sample(frames)
        dense = KeyframedClip(kclip.skeleton, kclip.fps, 301, np.arange(301), ref.rotations, ref.translations)
        _assert_plays_like_sample(played, dense, kclip.metadata["unit"], name)


@pytest.mark.realdata
def test_cubic_cmu_clips_validate_and_play_like_sample(node: str, shared_data: Path, tmp_path: Path) -> None:
    """Fitted, refined cubic keys at 4% on three CMU clips (both releases): validator clean, three.js = sample()."""
    from mocapcompress_gltf import resolve_unit_scale

    files, jobs, kclips = [], [], []
    for name in ("05_06.bvh", "02_01_daz.bvh", "16_11.bvh"):
        kclip, _ = mc.compress(conversion.read(shared_data / "bvh" / name), ratio=0.04, fit=True, refine=True,
                                interpolation="cubic")
        assert kclip.interpolation == "cubic"
        f = tmp_path / f"{Path(name).stem}.glb"
        conversion.write(f, kclip)
        files.append(f)
        jobs.append((f, np.arange(kclip.num_frames) / kclip.fps))
        kclips.append(kclip)
    for rep in _validate(node, files):
        _clean(rep)
    for f, kclip, played in zip(files, kclips, _three(node, tmp_path, jobs)):
        # Steep tangents (05_06 has a foot turning ~180 degrees in 3 frames) make the float32
        # rounding of the key *times* visible (1.5e-5 at exact frame times): compare at the curve
        # parameter the player computes from the stored float32 times.
        times = (kclip.keys / kclip.fps).astype(np.float32).astype(np.float64)
        t = np.arange(kclip.num_frames) / kclip.fps
        i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, kclip.num_keys - 2)
        u = np.clip((t - times[i]) / (times[i + 1] - times[i]), 0.0, 1.0)
        frames = kclip.keys[i] + u * (kclip.keys[i + 1] - kclip.keys[i])
        ref = kclip.sample(frames)
        dense = KeyframedClip(kclip.skeleton, kclip.fps, kclip.num_frames, np.arange(kclip.num_frames),
                              ref.rotations, ref.translations)
        _assert_plays_like_sample(played, dense, resolve_unit_scale(kclip)[0], f.name)
