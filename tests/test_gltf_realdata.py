"""Acceptance on real BVH files: BVH -> compress -> glTF -> read back, and the file-size gain."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion, kinematics
from mocapcompress.model import KeyframedClip
from mocapcompress.orientation import reorient

pytestmark = pytest.mark.realdata
pygltflib = pytest.importorskip("pygltflib")

from mocapcompress_gltf import asset_extras as summary  # noqa: E402
from mocapcompress_gltf import resolve_unit_scale  # noqa: E402


def _bvh_files() -> list[str]:
    folder = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"
    return sorted(p.name for p in folder.glob("*.bvh")) or ["absent"]


@pytest.mark.parametrize("name", _bvh_files())
def test_bvh_to_gltf_reads_back_the_compressed_reconstruction(shared_data: Path, tmp_path: Path, name: str) -> None:
    kclip, _ = mc.compress(conversion.read(shared_data / "bvh" / name))
    scale, _ = resolve_unit_scale(kclip)
    # glTF is +Y up: a Z-up source (three shared BVHs) is turned at its roots, so the truth is the turned clip.
    truth = kinematics.world_positions(reorient(kclip, "Y").sample()) * scale
    height = kinematics.body_height(kclip.sample()) * scale
    from mocapcompress_gltf._write import CHANNEL_TOLERANCE, THINNING_ERROR_SHARE, error_tolerance

    # Every pose key in every channel: the quantized rotations alone (1.5e-5 a component, adding up along
    # a chain: measured up to 1.1e-4 of body height on ja_compoundRotationTest); the default per-channel
    # keys hold each channel's displacement to 0.1% of body height, or to the playback's own mean error
    # where that is larger (errors add along a chain).
    tol = error_tolerance(kclip, CHANNEL_TOLERANCE, THINNING_ERROR_SHARE)
    for options, bound in (({"channel_tolerance": 0}, 2e-4), ({}, 5 * tol)):
        out = tmp_path / (Path(name).stem + ".glb")
        conversion.write(out, kclip, **options)
        back = conversion.read(out)
        assert isinstance(back, KeyframedClip)
        np.testing.assert_array_equal(back.keys, kclip.keys)
        assert back.skeleton.names == kclip.skeleton.names
        got = kinematics.world_positions(back.sample())
        err = np.linalg.norm(got - truth, axis=-1).max()
        assert err <= bound * height, f"{name} {options}: {err:.3g} m, {err / height:.3g} of body height"


def test_convert_05_06_is_ten_times_smaller_than_every_frame(shared_data: Path, tmp_path: Path) -> None:
    """Default conversion against every frame a key: 10x smaller than the float32 every-frame file (what an
    exporter without key reduction writes); the recorded ratio is against every frame at the same encoding."""
    src = shared_data / "bvh" / "05_06.bvh"
    sparse, dense, plain = tmp_path / "05_06.glb", tmp_path / "05_06_none.glb", tmp_path / "05_06_float.glb"
    done = conversion.convert(src, sparse)
    conversion.convert(src, dense, method="none", write_options={"channel_tolerance": 0})
    conversion.convert(src, plain, method="none", write_options={"channel_tolerance": 0, "quantize": False})
    ratio = plain.stat().st_size / sparse.stat().st_size
    assert ratio >= 10, f"only {ratio:.2f}x smaller"
    extras = summary(sparse)
    size = extras["mocapcompress:size"]
    assert size["bytes"] == sparse.stat().st_size
    # The writer's own estimate (the reconstruction with every frame a key) is the real dense file's size
    # within the bytes of the differing extras.
    assert abs(size["dense_bytes"] - dense.stat().st_size) < 200
    assert size["ratio"] == pytest.approx(dense.stat().st_size / sparse.stat().st_size, rel=1e-3)
    assert extras["source"] == "05_06.bvh" and extras["compress:method"] == "saliency"
    # A default conversion measures nothing (issue 18): the file records the keys, not error stats.
    assert "compress:stats" not in extras
    assert done.written[0].num_keys == json.loads(json.dumps(extras))["mocapcompress:clip"]["keys"]


def test_unknown_unit_is_recorded(shared_data: Path, tmp_path: Path) -> None:
    clip = conversion.read(shared_data / "bvh" / "05_06.bvh")
    kclip = conversion.to_keyframed(replace(clip, metadata={k: v for k, v in clip.metadata.items() if k != "unit"}))
    out = tmp_path / "u.glb"
    conversion.write(out, kclip.sample().keyframed([0, kclip.num_frames - 1]))
    info = summary(out)["mocapcompress:clip"]
    assert info["unit_from"].startswith("heuristic")
    height_m = kinematics.body_height(clip) * info["metres_per_unit"]
    assert 1.0 <= height_m <= 2.5
