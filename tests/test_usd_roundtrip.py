"""Round trips through USD: BVH -> USD against UsdSkel, USD -> USD, and USD -> BVH -> USD on the shared files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pxr", reason="usd-core is an optional dependency (mocapcompress[usd])")

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.errors import UnsupportedFeatureError
from mocapcompress.testing import world_error
from mocapcompress_usd._check import usdskel_positions, validation_errors

# Shared BVH files of different shapes: CMU 31 joints, 30 fps, DAZ 43 joints, Blender 71 joints, CRLF + tabs.
BVH_FILES = ["05_01.bvh", "16_01_30fps.bvh", "02_01_daz.bvh", "blender_export_cmu_01-01_v01.bvh", "20tab_test_mocapbank_crlf.bvh"]

USD_READABLE = [
    "CesiumMan.usdz",
    "RiggedFigure.usdz",
    "RiggedSimple.usdz",
    "assimp_simple-skin-animation-test.usda",
    "openusd_bakeSkinning_dqs.usda",
    "openusd_bakeSkinning_lbs.usda",
    "openusd_imagingGL_skeleton.usda",
    "openusd_imagingGL_twoBends.usda",
    "openusd_usdview_arm.usda",
]

# USD -> BVH outcome per readable shared file (BVH has no scale channels).
USD_TO_BVH = {
    "openusd_imagingGL_skeleton.usda": (UnsupportedFeatureError, "BVH has no scale channels"),
}


def _sparse(clip: mc.Clip, every: int = 25) -> mc.KeyframedClip:
    keys = np.unique(np.r_[np.arange(0, clip.num_frames, every), clip.num_frames - 1])
    return clip.keyframed(keys)


def _dense(clip: mc.Clip | mc.KeyframedClip) -> mc.Clip:
    return clip.sample() if isinstance(clip, mc.KeyframedClip) else clip


def _max_relative_error(a: mc.Clip | mc.KeyframedClip, b: mc.Clip | mc.KeyframedClip) -> float:
    a, b = _dense(a), _dense(b)
    assert a.num_frames == b.num_frames
    return float(world_error(a, b).max() / kinematics.body_height(a))


@pytest.mark.realdata
@pytest.mark.parametrize("name", BVH_FILES)
@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usdz"])
def test_bvh_to_usd_usdskel_plays_the_reconstruction(shared_data: Path, tmp_path: Path, name: str, ext: str) -> None:
    clip = mc.read(shared_data / "bvh" / name)
    kclip = _sparse(_dense(clip))
    path = tmp_path / f"clip{ext}"
    mc.write(path, kclip)
    # UsdSkel's own joint transforms at every original frame against KeyframedClip.sample()'s FK.
    expected = kinematics.world_positions(kclip.sample())
    got = usdskel_positions(path, "/clip/Skeleton", [float(f) for f in range(kclip.num_frames)])
    height = kinematics.body_height(kclip.sample())
    err = np.abs(got - expected).max()
    assert err <= 1e-5 * height, f"{name}: {err:.3g} = {err / height:.3g} of height"
    from pxr import Usd, UsdSkel

    st = Usd.Stage.Open(str(path))
    anim = UsdSkel.Animation(st.GetPrimAtPath("/clip/Skeleton/Animation"))
    assert anim.GetRotationsAttr().GetTimeSamples() == [float(k) for k in kclip.keys]
    assert anim.GetTranslationsAttr().GetTimeSamples() == [float(k) for k in kclip.keys]
    assert validation_errors(path) == []
    back = mc.read(path)
    assert back.skeleton.names == clip.skeleton.names
    np.testing.assert_array_equal(back.keys, kclip.keys)


@pytest.mark.realdata
def test_bvh_to_usd_through_the_compression_stage(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "bvh" / "05_01.bvh"
    out = tmp_path / "walk.usdc"
    mc.convert(src, out)
    back = mc.read(out)
    assert isinstance(back, mc.KeyframedClip) and back.num_keys < back.num_frames
    kclip, _ = mc.compress(mc.read(src))
    np.testing.assert_array_equal(back.keys, kclip.keys)
    assert _max_relative_error(kclip, back) <= 1e-5
    assert validation_errors(out) == []


@pytest.mark.realdata
@pytest.mark.parametrize("name", USD_READABLE)
def test_usd_to_usd_keeps_names_keys_and_motion(shared_data: Path, tmp_path: Path, name: str) -> None:
    clip = mc.read(shared_data / "usd" / name)
    out = tmp_path / "again.usdc"
    mc.write(out, clip)
    back = mc.read(out)
    assert back.skeleton.names == clip.skeleton.names
    assert back.metadata["usd:upAxis"] == clip.metadata["usd:upAxis"] and back.metadata["unit"] == clip.metadata["unit"]
    if isinstance(clip, mc.KeyframedClip):
        np.testing.assert_array_equal(back.keys, clip.keys)
    assert _max_relative_error(clip, back) <= 1e-5
    assert validation_errors(out) == []


@pytest.mark.realdata
@pytest.mark.parametrize("name", USD_READABLE)
def test_usd_to_bvh_to_usd_keeps_joint_names_and_motion(shared_data: Path, tmp_path: Path, name: str) -> None:
    clip = mc.read(shared_data / "usd" / name)
    bvh = tmp_path / "via.bvh"
    if name in USD_TO_BVH:
        error, message = USD_TO_BVH[name]
        with pytest.raises(error, match=message):
            mc.write(bvh, clip)
        return
    mc.write(bvh, clip)
    out = tmp_path / "back.usda"
    mc.write(out, mc.read(bvh))
    back = mc.read(out)
    assert back.skeleton.names == clip.skeleton.names
    assert back.num_frames == clip.num_frames
    # BVH stores angles and offsets as decimal text: allow its rounding, far below visible motion.
    assert _max_relative_error(clip, back) <= 1e-5
    assert validation_errors(out) == []
