"""Acceptance (issue 16): one scale for every writer. Every shared BVH of a human figure converted with the
defaults to ``.glb`` and to ``.usdc`` has the same height in metres in both files, within 1%, and a human
one (1.3 to 2.1 m). Heights are measured in the written files, read back by the project's readers: glTF in
metres along +Y, USD in stage units times ``metersPerUnit`` along the stage's up axis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from realdata import SHARED  # tests/realdata.py

from mocapcompress import conversion
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import reference_joints, sample_poses, up_axis_of

pytestmark = pytest.mark.realdata

#: Shared BVH files that are no human figure, with the reason.
NOT_HUMAN = {
    "bvh_anim_test_simple.bvh": "2-joint, 2-frame test chain",
    "fairmotion_sinusoidal.bvh": "synthetic 4-joint chain",
    "ja_compoundRotationTest.bvh": "hand-made 4-joint rotation test chain",
    "ja_oneFrame.bvh": "minimal 4-joint chain",
    "pybvh_full_precision_frame_time.bvh": "2-joint Frame Time fixture",
    "tmoco_arm_frametime1.bvh": "3-joint arm",
}

BVH = sorted(p.name for p in (SHARED / "bvh").glob("*.bvh")) if (SHARED / "bvh").is_dir() else []


def figure_height_m(clip: Clip | KeyframedClip) -> float:
    """Metres from the lowest to the highest body joint along the clip's up axis: the 90th percentile over 64
    poses spread over the clip (a crouch or a raised arm in some frames does not decide it)."""
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    up = "XYZ".index(up_axis_of(dense))
    p = sample_poses(dense, 64)[:, ~reference_joints(dense.skeleton), up]
    return float(np.percentile(p.max(axis=1) - p.min(axis=1), 90)) * float(dense.metadata["unit"])


def test_the_exceptions_are_shared_files() -> None:
    assert set(NOT_HUMAN) <= set(BVH)
    assert len(set(BVH) - set(NOT_HUMAN)) >= 40


@pytest.mark.parametrize("name", [n for n in BVH if n not in NOT_HUMAN])
def test_glb_and_usdc_agree_on_a_human_height(name: str, tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    src = SHARED / "bvh" / name
    glb, usdc = tmp_path / "out.glb", tmp_path / "out.usdc"
    conversion.convert(src, glb)
    conversion.convert(src, usdc)
    g = conversion.read(glb)
    u = conversion.read(usdc)
    assert g.metadata["unit"] == 1.0 and up_axis_of(g) == "Y"  # glTF: metres, +Y up
    h_glb, h_usd = figure_height_m(g), figure_height_m(u)
    assert h_usd == pytest.approx(h_glb, rel=0.01), (name, h_glb, h_usd, u.metadata.get("unit"), up_axis_of(u))
    assert 1.3 <= h_glb <= 2.1, (name, h_glb)


def test_the_new_guess_is_what_the_old_got_wrong_on_a_floor_reference_root(tmp_path: Path) -> None:
    """A Bandai-style file (reference root on the floor at the origin, hips 3.8 m away): written as BVH from a
    real clip, it converts to a figure of the clip's own height in both formats."""
    pytest.importorskip("pxr")
    from mocapcompress import rotations as rot
    from mocapcompress.model import Skeleton

    clip = conversion.read(SHARED / "bvh" / "02_01_daz.bvh")  # cm
    assert isinstance(clip, Clip)
    sk = clip.skeleton
    names = ("Reference", *sk.names)
    parents = np.array([-1, *(p + 1 if p >= 0 else 0 for p in sk.parents)])
    offsets = np.vstack([[0.0, 0.0, 0.0], sk.offsets])
    offsets[1] += [380.0, 0.0, 0.0]
    ref_sk = Skeleton(names, parents, offsets, is_end=np.array([False, *sk.is_end]))
    F = clip.num_frames
    rotations = np.concatenate([np.tile(rot.IDENTITY, (F, 1, 1)), clip.rotations], axis=1)
    translations = np.concatenate([np.zeros((F, 1, 3)), clip.translations], axis=1)
    translations[:, 1] += [380.0, 0.0, 0.0]
    bandai = Clip(ref_sk, clip.fps, rotations, translations)
    src = tmp_path / "bandai.bvh"
    conversion.write(src, bandai.keyframed(np.arange(F)))
    read = conversion.read(src)
    assert read.metadata["unit"] == 0.01, read.metadata["unit:how"]
    glb, usdc = tmp_path / "b.glb", tmp_path / "b.usdc"
    conversion.convert(src, glb)
    conversion.convert(src, usdc)
    want = figure_height_m(clip)
    assert figure_height_m(conversion.read(glb)) == pytest.approx(want, rel=0.01)
    assert figure_height_m(conversion.read(usdc)) == pytest.approx(want, rel=0.01)
