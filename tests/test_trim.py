"""mocapcompress.trim: frame ranges and the leading rest (T-) pose frame, on fixtures and on the shared files."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from realdata import SHARED  # tests/realdata.py

from mocapcompress import conversion
from mocapcompress import rotations as rot
from mocapcompress.errors import OptionError
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.testing import make_clip
from mocapcompress.trim import JUMP_FACTOR, detect_rest_pose, trim


def _with_rest_frame(clip: Clip) -> Clip:
    """``clip`` with its skeleton's rest pose prepended as frame 0 (as cgspeed's CMU BVH files have it)."""
    rest = np.broadcast_to(clip.skeleton.rest_rotations, (1, clip.num_joints, 4))
    return replace(clip, rotations=np.concatenate([rest, clip.rotations]),
                   translations=np.concatenate([clip.translations[:1], clip.translations]))


def test_nothing_asked_is_the_same_clip() -> None:
    clip = make_clip(frames=20)
    assert trim(clip) is clip


def test_frames_keep_the_inclusive_range_and_fps() -> None:
    clip = make_clip(frames=60, fps=24.0)
    cut = trim(clip, frames=(10, 19))
    assert isinstance(cut, Clip) and cut.num_frames == 10 and cut.fps == 24.0
    np.testing.assert_array_equal(cut.rotations, clip.rotations[10:20])
    np.testing.assert_array_equal(cut.translations, clip.translations[10:20])
    assert cut.metadata["trim:first_frame"] == 10 and cut.metadata["trim:last_frame"] == 19
    assert cut.metadata["trim:source_frames"] == 60 and cut.metadata["unit"] == 0.01
    assert "trim:dropped" not in cut.metadata  # the rest pose was not asked about
    assert trim(clip, frames=(7, 7)).num_frames == 1  # one frame is a range too


@pytest.mark.parametrize("frames, says", [
    ((10, 5), "frames 10:5: START is after END; the clip has 60 frames (0:59)"),
    ((0, 60), "frames 0:60 are outside the clip: the clip has 60 frames (0:59)"),
    ((-1, 5), "frames -1:5 are outside the clip: the clip has 60 frames (0:59)"),
    ((60, 60), "frames 60:60 are outside the clip"),
])
def test_bad_ranges_are_one_line_option_errors(frames: tuple[int, int], says: str) -> None:
    clip = make_clip(frames=60)
    with pytest.raises(OptionError) as info:
        trim(clip, frames=frames, source="walk.bvh")
    assert str(info.value).startswith("walk.bvh: " + says) and "\n" not in str(info.value)


def test_a_sparse_clip_is_sampled_then_cut() -> None:
    dense = make_clip(frames=50)
    kclip = dense.keyframed([0, 12, 30, 49])
    cut = trim(kclip, frames=(5, 40))
    assert isinstance(cut, Clip) and cut.num_frames == 36
    np.testing.assert_allclose(cut.rotations, kclip.sample().rotations[5:41], atol=1e-12)


def test_a_sparse_clip_without_a_rest_pose_keeps_its_keys() -> None:
    kclip = make_clip(frames=50).keyframed([0, 12, 30, 49])
    kept = trim(kclip, skip_rest_pose=True)
    assert isinstance(kept, KeyframedClip)
    np.testing.assert_array_equal(kept.keys, kclip.keys)
    assert kept.metadata["trim:dropped"] == 0 and "nothing dropped" in kept.metadata["trim:rest_pose"]


def test_a_sparse_clip_with_a_rest_pose_comes_back_dense_without_it() -> None:
    dense = _with_rest_frame(make_clip(frames=50))
    kclip = dense.keyframed(np.arange(dense.num_frames))
    cut = trim(kclip, skip_rest_pose=True)
    assert isinstance(cut, Clip) and cut.num_frames == 50
    np.testing.assert_allclose(cut.rotations, dense.rotations[1:], atol=1e-12)


def test_a_prepended_rest_pose_is_dropped_and_said() -> None:
    clip = make_clip(frames=80)
    cut = trim(_with_rest_frame(clip), skip_rest_pose=True)
    assert cut.num_frames == 80 and cut.metadata["trim:dropped"] == 1 and cut.metadata["trim:first_frame"] == 1
    assert cut.metadata["trim:rest_pose"].startswith("frame 0 is a rest pose (")
    assert cut.metadata["trim:rest_pose"].endswith(": dropped")
    np.testing.assert_array_equal(cut.rotations, clip.rotations)


def test_no_rest_pose_is_said_too() -> None:
    clip = make_clip(frames=80)
    same = trim(clip, skip_rest_pose=True)
    assert same.num_frames == 80 and same.metadata["trim:dropped"] == 0
    assert same.metadata["trim:rest_pose"].startswith("frame 0 is not the rest pose")
    assert same.metadata["trim:rest_pose"].endswith("nothing dropped")


def test_a_motion_that_starts_at_rest_and_moves_on_smoothly_keeps_its_first_frame() -> None:
    clip = make_clip(frames=90)
    rest = np.broadcast_to(clip.skeleton.rest_rotations, clip.rotations.shape)
    ramp = np.linspace(0.0, 1.0, 90)[:, None]  # frame 0 is the rest, then a steady blend
    eased = replace(clip, rotations=rot.slerp(rest, clip.rotations, ramp))
    found = detect_rest_pose(eased)
    assert found.from_rest < 1e-6 and not found.found and "continues from it" in found.reason
    assert trim(eased, skip_rest_pose=True).num_frames == 90


def test_a_jump_that_is_no_rest_pose_is_kept() -> None:
    clip = make_clip(frames=80)
    r = clip.rotations.copy()
    r[0] = rot.from_euler(np.full((clip.num_joints, 3), 40.0), "ZYX")  # a glitch far from the rest
    found = detect_rest_pose(replace(clip, rotations=r))
    assert not found.found and found.jump > JUMP_FACTOR * found.typical and "not the rest pose" in found.reason


def test_rest_pose_with_frames_counts_in_source_frames() -> None:
    clip = _with_rest_frame(make_clip(frames=80))
    head = trim(clip, frames=(0, 9), skip_rest_pose=True)
    assert head.num_frames == 9 and head.metadata["trim:first_frame"] == 1 and head.metadata["trim:dropped"] == 1
    later = trim(clip, frames=(5, 9), skip_rest_pose=True)
    assert later.num_frames == 5 and later.metadata["trim:dropped"] == 0
    assert later.metadata["trim:rest_pose"].endswith("outside the frames kept anyway")
    with pytest.raises(OptionError, match="frames 0:0 hold only the rest pose.*81 frames"):
        trim(clip, frames=(0, 0), skip_rest_pose=True)


def test_too_short_clips_are_never_trimmed() -> None:
    for frames in (1, 2):
        clip = make_clip(frames=frames)
        assert trim(clip, skip_rest_pose=True).num_frames == frames


# --- the shared files -------------------------------------------------------------------------

#: The shared files whose frame 0 is a prepended T-pose: the CMU conversions of B. Hahne (cgspeed),
#: MotionBuilder- and DAZ-friendly releases. Where the AMC of the same trial is shared, the BVH has
#: exactly one frame more (MANIFEST.tsv says so for 01_01). The cgspeed 3dsMax release (131_*) and
#: the copies from other converters (02_01.bvh, 05_06, 141_16, 16_01_30fps, 16_11) have none.
T_POSE = {
    "01_01.bvh", "01_03.bvh", "02_01_daz.bvh", "02_03_daz.bvh", "02_04_daz.bvh", "03_01_daz.bvh", "05_01.bvh",
    "05_18.bvh", "05_20_mb.bvh", "06_10.bvh", "06_14.bvh", "07_01_daz.bvh", "08_01_daz.bvh", "09_01_daz.bvh",
    "10_04_daz.bvh", "12_01.bvh", "12_02_daz.bvh", "13_11_daz.bvh", "13_39_daz.bvh", "14_07_daz.bvh",
}


#: Shared USD files with no joint animation (blend shapes only): the reader refuses them, on purpose.
NO_JOINT_ANIMATION = {"openusd_bakeSkinning_blendshapes.usda", "openusd_skelCache_populate.usda"}


def _shared_motion_files() -> list[str]:
    if not SHARED.is_dir():
        return []
    found = [p for pattern in ("bvh/*.bvh", "asfamc/*.amc", "gltf/*.gl*", "usd/*.usd*") for p in SHARED.glob(pattern)]
    return sorted(str(p.relative_to(SHARED)) for p in found if p.name not in NO_JOINT_ANIMATION)


def _read(path: Path) -> Clip | KeyframedClip:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # several shared files warn on purpose (odd frame times, lenient parts)
        return conversion.read(path)


@pytest.mark.realdata
@pytest.mark.parametrize("rel", _shared_motion_files())
def test_every_shared_t_pose_is_found_and_nothing_else(shared_data: Path, rel: str) -> None:
    clip = _read(shared_data / rel)
    found = detect_rest_pose(clip)
    assert found.found == (Path(rel).name in T_POSE), found.reason
    cut = trim(clip, skip_rest_pose=True)
    assert cut.num_frames == clip.num_frames - found.found and cut.metadata["trim:dropped"] == int(found.found)


@pytest.mark.realdata
@pytest.mark.parametrize("bvh, amc", [
    ("01_01.bvh", "01_01.amc"), ("02_01_daz.bvh", "02_01.amc"), ("02_03_daz.bvh", "02_03.amc"),
    ("02_04_daz.bvh", "02_04.amc"), ("03_01_daz.bvh", "03_01.amc"), ("02_01.bvh", "02_01.amc"),
])
def test_without_its_t_pose_a_bvh_has_the_frames_of_its_amc(shared_data: Path, bvh: str, amc: str) -> None:
    cut = trim(_read(shared_data / "bvh" / bvh), skip_rest_pose=True)
    assert cut.num_frames == _read(shared_data / "asfamc" / amc).num_frames


@pytest.mark.realdata
def test_01_01_without_its_t_pose_is_its_amc_frame_for_frame(shared_data: Path) -> None:
    """The cgspeed conversion scales the AMC's root height: after the drop, the two agree at every frame."""
    cut = trim(_read(shared_data / "bvh/01_01.bvh"), skip_rest_pose=True)
    amc = _read(shared_data / "asfamc/01_01.amc")
    y_bvh, y_amc = cut.translations[:, 0, 1], amc.translations[:, 0, 1]
    fit = np.polyval(np.polyfit(y_amc, y_bvh, 1), y_amc)
    assert np.abs(fit - y_bvh).max() < 1e-3 * np.ptp(y_bvh)
    shifted = np.polyval(np.polyfit(y_amc[:-1], y_bvh[1:], 1), y_amc[:-1])  # one frame off is visibly worse
    assert np.abs(shifted - y_bvh[1:]).max() > 10 * np.abs(fit - y_bvh).max() + 1e-2 * np.ptp(y_bvh)
