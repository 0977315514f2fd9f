"""Sparse BVH (issue 7): key poses + NAME.keys.json, the dense option, and plain-BVH compatibility."""

from __future__ import annotations

import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from realdata import cmu_clips  # tests/realdata.py

import mocapcompress as mc
from mocapcompress import conversion, kinematics
from mocapcompress.cli import main
from mocapcompress.metrics import CompressionStats, measure
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.testing import assert_poses_close, make_clip

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


CMU = [SHARED / p for p in cmu_clips((".bvh",))]


def compressed(clip: Clip) -> tuple[KeyframedClip, CompressionStats]:
    """The compression stage's output with its stats attached, as ``convert`` passes it to writers."""
    kclip, stats = mc.compress(clip)
    return replace(kclip, metadata={**kclip.metadata, "compress:stats": stats.as_dict()}), stats


def minimal_parse(text: str) -> tuple[int, int, float, np.ndarray]:
    """An independent BVH reader that knows nothing of this project: (channels, frames, frame time, values)."""
    tokens = text.split()
    assert tokens[0] == "HIERARCHY"
    i, depth, channels = 1, 0, 0
    while tokens[i] != "MOTION":
        tok = tokens[i]
        if tok == "{":
            depth += 1
        elif tok == "}":
            depth -= 1
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            assert all(t[1:] in ("position", "rotation") and t[0] in "XYZ" for t in tokens[i + 2 : i + 2 + n])
            channels += n
            i += 1 + n
        i += 1
    assert depth == 0
    assert tokens[i + 1] == "Frames:" and tokens[i + 3 : i + 5] == ["Frame", "Time:"]
    frames, frame_time = int(tokens[i + 2]), float(tokens[i + 5])
    lines = text[text.index("Frame Time:") :].splitlines()[1:]
    rows = [[float(v) for v in line.split()] for line in lines if line.strip()]
    assert len(rows) == frames and all(len(r) == channels for r in rows)
    return channels, frames, frame_time, np.array(rows)


def test_sparse_write_and_read_back(tmp_path: Path) -> None:
    clip = make_clip(frames=61, fps=30.0)
    keys = np.r_[0:61:10]
    kclip = clip.keyframed(keys, **{"compress:method": "uniform"})
    out = tmp_path / "walk.bvh"
    side = tmp_path / "walk.keys.json"
    assert conversion.write(out, kclip) == [out.absolute(), side.absolute()]
    doc = json.loads(side.read_text())
    assert doc["format"] == "mocapcompress-bvh-keys" and doc["version"] == 1
    assert doc["keys"] == keys.tolist() and doc["source_frames"] == 61
    assert doc["fps"] == 30.0 and doc["interpolation"] == "linear" and doc["method"] == "uniform"
    assert doc["bvh"] == "walk.bvh" and doc["stats"] is None
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip)
    np.testing.assert_array_equal(back.keys, keys)
    assert back.num_frames == 61 and back.fps == 30.0
    err = np.linalg.norm(kinematics.world_positions(back.sample()) - kinematics.world_positions(kclip.sample()), axis=-1)
    assert err.max() <= 1e-6 * kinematics.body_height(clip)
    plain = conversion.read(out, sparse=False)
    assert isinstance(plain, Clip) and plain.num_frames == keys.size


def test_keys_option_and_every_frame_a_key(tmp_path: Path) -> None:
    clip = make_clip(frames=21)
    out = tmp_path / "a.bvh"
    conversion.write(out, clip.keyframed([0, 5, 20]))
    moved = tmp_path / "elsewhere.json"
    (tmp_path / "a.keys.json").rename(moved)
    assert isinstance(conversion.read(out), Clip)  # no sidecar beside it: a plain 3-frame clip
    back = conversion.read(out, keys=str(moved))
    assert isinstance(back, KeyframedClip) and back.keys.tolist() == [0, 5, 20]
    full = tmp_path / "full.bvh"
    assert conversion.write(full, clip) == [full.absolute()]  # lossless case: no sidecar


def test_dense_write_over_a_sparse_one_removes_its_stale_sidecar(tmp_path: Path) -> None:
    clip = make_clip(frames=21)
    out = tmp_path / "a.bvh"
    conversion.write(out, clip.keyframed([0, 5, 20]))
    assert (tmp_path / "a.keys.json").exists()
    conversion.write(out, clip.keyframed([0, 5, 20]), dense=True)
    assert not (tmp_path / "a.keys.json").exists()
    back = conversion.read(out)
    assert isinstance(back, Clip) and back.num_frames == 21


def test_a_bvh_under_another_name_never_claims_the_inputs_sidecar(tmp_path: Path) -> None:
    clip = make_clip(frames=21)
    src = tmp_path / "walk.bvh"
    conversion.write(src, clip.keyframed([0, 5, 20]))
    before = (tmp_path / "walk.keys.json").read_bytes()
    conversion.convert(src, tmp_path / "walk.v2", to_format="bvh", method="uniform", ratio=0.5)
    assert (tmp_path / "walk.keys.json").read_bytes() == before
    assert (tmp_path / "walk.v2.keys.json").exists()
    assert isinstance(conversion.read(src), KeyframedClip) and isinstance(conversion.read(tmp_path / "walk.v2", "bvh"), KeyframedClip)


def test_convert_refuses_to_replace_the_inputs_sidecar(tmp_path: Path) -> None:
    from mocapcompress.errors import MocapError

    clip = make_clip(frames=21)
    src = tmp_path / "walk.bvh"
    conversion.write(src, clip.keyframed([0, 5, 20]))
    side = tmp_path / "walk.keys.json"
    before = side.read_bytes()
    # walk.BVH is another file on a case-sensitive file system, but its sidecar is walk.keys.json
    with pytest.raises(MocapError, match="refusing to write the output onto the input file .*walk.keys.json"):
        conversion.convert(src, tmp_path / "walk.BVH", method="uniform", ratio=0.5)
    assert side.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.bvh", "walk.keys.json"]


def test_cli_sparse_in_sparse_out_keeps_the_keys(tmp_path: Path) -> None:
    clip = make_clip(frames=41)
    src = tmp_path / "src.bvh"
    conversion.write(src, clip.keyframed([0, 7, 19, 40], **{"compress:method": "uniform"}))
    dst = tmp_path / "dst.bvh"
    err = io.StringIO()
    assert main(["convert", str(src), str(dst)], out=io.StringIO(), err=err) == 0, err.getvalue()
    assert json.loads((tmp_path / "dst.keys.json").read_text())["keys"] == [0, 7, 19, 40]
    out = io.StringIO()
    assert main(["info", str(dst)], out=out, err=io.StringIO()) == 0
    assert "frames    41 at 30 fps" in out.getvalue() and "keys      4 (9.76% of frames)" in out.getvalue()


@pytest.mark.realdata
@pytest.mark.parametrize("path", CMU, ids=lambda p: p.name)
def test_sparse_bvh_with_sidecar_reproduces_the_compressed_clip(path: Path, tmp_path: Path) -> None:
    clip = conversion.read(path)
    kclip, stats = compressed(clip)
    assert kclip.num_keys < clip.num_frames
    out = tmp_path / "clip.bvh"
    conversion.write(out, kclip)
    back = conversion.read(out)
    assert isinstance(back, KeyframedClip)
    np.testing.assert_array_equal(back.keys, kclip.keys)
    assert back.num_frames == clip.num_frames and back.fps == clip.fps
    assert back.metadata["compress:stats"] == stats.as_dict()
    assert back.metadata["compress:method"] == kclip.metadata["compress:method"]
    assert back.metadata["bvh:channels"] == clip.metadata["bvh:channels"]
    assert_poses_close(back.sample(), kclip.sample(), rel=1e-6)


@pytest.mark.realdata
@pytest.mark.parametrize("path", CMU, ids=lambda p: p.name)
def test_dense_bvh_error_equals_the_reported_error(path: Path, tmp_path: Path) -> None:
    clip = conversion.read(path)
    kclip, stats = compressed(clip)
    out = tmp_path / "dense.bvh"
    assert conversion.write(out, kclip, dense=True) == [out.absolute()]
    dense = conversion.read(out)
    assert isinstance(dense, Clip) and dense.num_frames == clip.num_frames
    truth = kinematics.world_positions(clip)
    err = np.linalg.norm(kinematics.world_positions(dense) - truth, axis=-1)  # (F, J)
    expected = np.linalg.norm(kinematics.world_positions(kclip.sample()) - truth, axis=-1)
    # frame by frame and joint by joint, not only the maximum
    assert np.abs(err - expected).max() <= 1e-6 * stats.body_height
    assert abs(err.max() - stats.max_error) <= 1e-6 * stats.body_height
    assert abs(measure(clip, conversion.to_keyframed(dense), "x").max_error - stats.max_error) <= 1e-6 * stats.body_height


@pytest.mark.realdata
@pytest.mark.parametrize("path", CMU[:6], ids=lambda p: p.name)
def test_sparse_bvh_without_its_sidecar_is_a_valid_k_frame_bvh(path: Path, tmp_path: Path) -> None:
    clip = conversion.read(path)
    kclip, _ = compressed(clip)
    out = tmp_path / "keys_only.bvh"
    conversion.write(out, kclip)
    (tmp_path / "keys_only.keys.json").unlink()
    ours = conversion.read(out)
    assert isinstance(ours, Clip) and ours.num_frames == kclip.num_keys
    stored = Clip(kclip.skeleton, kclip.fps, kclip.rotations, kclip.translations)
    assert_poses_close(ours, stored, rel=1e-6)
    channels, frames, frame_time, values = minimal_parse(out.read_text())
    assert frames == kclip.num_keys and values.shape == (frames, channels)
    assert frame_time == float(clip.metadata["bvh:frame_time"])
    # The root's first three channels are its position in these files: the key poses' root positions.
    assert clip.metadata["bvh:channels"][0][:3] == ("Xposition", "Yposition", "Zposition")
    np.testing.assert_allclose(values[:, :3], kclip.translations[:, 0], atol=1e-6)


@pytest.mark.parametrize("ext, module", [(".glb", "pygltflib"), (".usda", "pxr")])
def test_sparse_bvh_to_other_formats_keeps_the_original_timing(ext: str, module: str, tmp_path: Path) -> None:
    pytest.importorskip(module)
    clip = make_clip(frames=61, fps=30.0)
    src = tmp_path / "sparse.bvh"
    conversion.write(src, clip.keyframed([0, 10, 33, 60]))
    dst = tmp_path / f"out{ext}"
    assert conversion.convert(src, dst).stats is None  # a sparse input passes through with its own keys
    back = conversion.read(dst)
    assert isinstance(back, KeyframedClip)
    assert back.keys.tolist() == [0, 10, 33, 60] and back.num_frames == 61 and back.fps == pytest.approx(30.0)
