"""USD reader: shared real files, project fixtures, and UsdSkel's own joint transforms as the reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pxr", reason="usd-core is an optional dependency (mocapcompress[usd])")

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.errors import FormatError, UnsupportedFeatureError
from mocapcompress_usd._check import usdskel_positions

# Every file in ../shared/data/usd/ and what the reader does with it (and why).
SHARED_OUTCOMES = {
    "CesiumMan.usdz": ("reads", "19 joints, a key at each of 48 integer time codes"),
    "RiggedFigure.usdz": ("reads", "19 joints, 2 samples at t=0 and t=30: 2 keys over 31 frames"),
    "RiggedSimple.usdz": ("reads", "2 joints, 50 samples"),
    "assimp_simple-skin-animation-test.usda": ("reads", "Blender export, 2 joints, Z up"),
    "openusd_bakeSkinning_dqs.usda": ("reads", "3 joints, 30 samples"),
    "openusd_bakeSkinning_lbs.usda": ("reads", "3 joints, 30 samples"),
    "openusd_imagingGL_skeleton.usda": ("reads", "66 joints with negative and non-unit scales (kept as clip scales)"),
    "openusd_imagingGL_twoBends.usda": ("reads", "default values only: one frame; 2 of 4 joints animated, others at rest"),
    "openusd_usdview_arm.usda": ("reads", "anim drives 1 of 3 joints (subset), rotations only time-sampled"),
    "openusd_bakeSkinning_blendshapes.usda": (
        UnsupportedFeatureError,
        "Skeleton </TestPlane/Skel> has no joints; its SkelAnimation </TestPlane/Skel/Anim> animates blend shapes only",
    ),
    "openusd_skelCache_populate.usda": (
        UnsupportedFeatureError,
        "no Skeleton has joint animation to read: Skeleton </Skel1> has no joints",
    ),
}

READS = sorted(name for name, (outcome, _) in SHARED_OUTCOMES.items() if outcome == "reads")


def _time_codes(clip: mc.Clip | mc.KeyframedClip) -> tuple[list[float | None], np.ndarray]:
    """USD time codes of every frame of the clip's timeline, and the frame positions."""
    meta = clip.metadata
    if meta["usd:startTimeCode"] is None:
        return [None], np.zeros(1)
    step = meta["usd:timeCodesPerSecond"] / meta["usd:framesPerSecond"]
    frames = np.arange(clip.num_frames, dtype=np.float64)
    return list(meta["usd:startTimeCode"] + frames * step), frames


def _assert_matches_usdskel(path: Path, clip: mc.Clip | mc.KeyframedClip, extra_frames: np.ndarray | None = None) -> None:
    """Our FK positions equal UsdSkel's ComputeJointSkelTransforms at every time code, within 1e-5 of height."""
    times, frames = _time_codes(clip)
    if extra_frames is not None and times[0] is not None:
        step = clip.metadata["usd:timeCodesPerSecond"] / clip.metadata["usd:framesPerSecond"]
        frames = np.concatenate([frames, extra_frames])
        times = list(clip.metadata["usd:startTimeCode"] + frames * step)
    dense = clip.sample(frames) if isinstance(clip, mc.KeyframedClip) else clip
    ours = kinematics.world_positions(dense)
    ref = usdskel_positions(path, clip.metadata["usd:skeleton"], times)
    height = kinematics.body_height(dense)
    err = np.abs(ours - ref).max()
    assert err <= 1e-5 * height, f"{path.name}: max joint error {err:.3g} is {err / height:.3g} of height {height:.4g}"


@pytest.mark.realdata
def test_every_shared_usd_file_has_an_expected_outcome(shared_data: Path) -> None:
    present = sorted(p.name for p in (shared_data / "usd").iterdir())
    assert present == sorted(SHARED_OUTCOMES)


@pytest.mark.realdata
@pytest.mark.parametrize("name", sorted(SHARED_OUTCOMES))
def test_shared_usd_file_reads_or_fails_clearly(shared_data: Path, name: str) -> None:
    path = shared_data / "usd" / name
    outcome, why = SHARED_OUTCOMES[name]
    if outcome == "reads":
        clip = mc.read(path)
        assert clip.num_joints == len(clip.metadata["usd:joints"]) > 0
        assert clip.metadata["usd:skeleton"].startswith("/")
    else:
        with pytest.raises(outcome) as info:
            mc.read(path)
        assert why in str(info.value)
        assert str(info.value).startswith(str(path))


@pytest.mark.realdata
@pytest.mark.parametrize("name", READS)
def test_shared_positions_equal_usdskel_at_every_time_code(shared_data: Path, name: str) -> None:
    path = shared_data / "usd" / name
    clip = mc.read(path)
    # Half-frame positions too: our interpolation between keys against UsdSkel's.
    _assert_matches_usdskel(path, clip, extra_frames=np.arange(clip.num_frames - 1) + 0.5)


@pytest.mark.realdata
def test_sparse_samples_come_in_as_keys(shared_data: Path) -> None:
    clip = mc.read(shared_data / "usd" / "RiggedFigure.usdz")
    assert isinstance(clip, mc.KeyframedClip)
    assert clip.keys.tolist() == [0, 30]
    assert clip.num_frames == 31 and clip.fps == 24.0


@pytest.mark.realdata
def test_unit_and_up_axis_metadata(shared_data: Path) -> None:
    z_up = mc.read(shared_data / "usd" / "assimp_simple-skin-animation-test.usda")
    assert z_up.metadata["usd:upAxis"] == "Z" and z_up.metadata["unit"] == 1.0
    # The host's conventions (mocapcompress.orientation, units.settle_unit): both declared by the stage.
    assert z_up.metadata["up_axis"] == "Z" and z_up.metadata["up_axis:source"] == "file"
    assert z_up.metadata["unit:source"] == "file"
    y_up = mc.read(shared_data / "usd" / "CesiumMan.usdz")
    assert y_up.metadata["up_axis"] == "Y" and y_up.metadata["up_axis:source"] == "file"
    unauthored = mc.read(shared_data / "usd" / "openusd_usdview_arm.usda")
    # metersPerUnit not authored: USD's own fallback, centimetres.
    assert unauthored.metadata["unit"] == 0.01 and unauthored.metadata["usd:metersPerUnitAuthored"] is False
    assert unauthored.metadata["unit:source"] == "file"  # USD's fallback is the format's rule, not a guess


@pytest.mark.realdata
def test_negative_and_uniform_scales_are_kept(shared_data: Path) -> None:
    clip = mc.read(shared_data / "usd" / "openusd_imagingGL_skeleton.usda")
    assert clip.scales is not None
    flat = clip.scales.reshape(-1, 3)
    assert np.any(np.all(np.isclose(flat, -1.0), axis=1))
    assert np.any(np.all(np.isclose(flat, 3.44, atol=1e-2), axis=1))


def test_joint_subset_keeps_rest_pose_for_undriven_joints(fixtures_dir: Path) -> None:
    path = fixtures_dir / "usd_joint_subset.usda"
    clip = mc.read(path)
    assert clip.skeleton.names == ("Shoulder", "Elbow", "Hand")
    assert clip.keys.tolist() == [0, 5, 10]
    # Shoulder's rest is a 90-degree turn about Z, Hand's rest a uniform scale of 2.
    np.testing.assert_allclose(np.abs(clip.rotations[:, 0]), np.tile([0, 0, np.sqrt(0.5), np.sqrt(0.5)], (3, 1)), atol=1e-7)
    np.testing.assert_allclose(clip.scales[:, 2], 2.0)
    np.testing.assert_allclose(clip.skeleton.offsets, [[0, 0, 1], [0, 2, 0], [0, 2, 0]])
    _assert_matches_usdskel(path, clip, extra_frames=np.array([1.5, 7.25]))


def test_non_integer_time_codes_are_resampled_on_the_frame_grid(fixtures_dir: Path) -> None:
    path = fixtures_dir / "usd_fractional_times.usda"
    clip = mc.read(path)
    assert isinstance(clip, mc.Clip) and clip.metadata["usd:resampled"] is True
    # Samples at 0, 2.5, 7.25 -> frames 0..8, the last grid frame at or after 7.25.
    assert clip.num_frames == 9 and clip.fps == 30.0
    _assert_matches_usdskel(path, clip)


def test_time_codes_per_second_differs_from_frames_per_second(fixtures_dir: Path) -> None:
    path = fixtures_dir / "usd_timecodes_48.usda"
    clip = mc.read(path)
    # 48 time codes per second, 24 frames per second: time codes 4, 8, 14 are frames 0, 2, 5.
    assert isinstance(clip, mc.KeyframedClip)
    assert clip.keys.tolist() == [0, 2, 5] and clip.fps == 24.0 and clip.num_frames == 6
    _assert_matches_usdskel(path, clip, extra_frames=np.array([0.5, 3.25, 4.5]))


def test_several_skeletons_default_and_option(fixtures_dir: Path) -> None:
    path = fixtures_dir / "usd_two_skeletons.usda"
    default = mc.read(path)
    assert default.metadata["usd:skeleton"] == "/Second/Skel"  # /First/Skel has no animation
    third = mc.read(path, skeleton="/Third/Skel")
    assert third.metadata["usd:skeleton"] == "/Third/Skel" and third.skeleton.names == ("P", "Q", "R")
    _assert_matches_usdskel(path, third)
    with pytest.raises(UnsupportedFeatureError, match=r"Skeleton </First/Skel> has no SkelAnimation"):
        mc.read(path, skeleton="/First/Skel")
    with pytest.raises(FormatError, match=r"no Skeleton prim at that path \(Skeletons: /First/Skel, /Second/Skel, /Third/Skel\)"):
        mc.read(path, skeleton="/Second")


def test_rest_pose_from_bind_transforms_when_rest_is_missing(fixtures_dir: Path) -> None:
    path = fixtures_dir / "usd_bind_only.usda"
    clip = mc.read(path)
    np.testing.assert_allclose(clip.skeleton.offsets, [[0, 90, 0], [0, 45, 0]], atol=1e-9)
    _assert_matches_usdskel(path, clip, extra_frames=np.array([1.5]))


@pytest.mark.parametrize(
    "name, error, message",
    [
        ("usd_anim_without_scales.usda", UnsupportedFeatureError, r"SkelAnimation </Root/Skel/Anim> has no scales"),
        ("usd_no_animation.usda", UnsupportedFeatureError, r"Skeleton </Root/Skel> has no SkelAnimation bound"),
        ("usd_no_skeleton.usda", UnsupportedFeatureError, r"the stage has no Skeleton prim"),
        (
            "usd_blend_shapes_only.usda",
            UnsupportedFeatureError,
            r"Skeleton </Face/Skel> has no joints; its SkelAnimation </Face/Skel/Anim> animates blend shapes only \(smile, blink\)",
        ),
        (
            "usd_anim_of_other_joints.usda",
            UnsupportedFeatureError,
            r"SkelAnimation </Root/Skel/Anim> drives none of the joints of Skeleton </Root/Skel>",
        ),
        ("usd_syntax_error.usda", FormatError, r"usd_syntax_error.usda:7:42: not a readable USD file: parse error"),
    ],
)
def test_bad_files_give_specific_errors(fixtures_dir: Path, name: str, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        mc.read(fixtures_dir / "bad" / name)


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usdz"])
def test_usd_content_under_another_extension_is_sniffed_and_read(tmp_path: Path, fixtures_dir: Path, ext: str) -> None:
    source = mc.read(fixtures_dir / "usd_timecodes_48.usda")
    real = tmp_path / f"anim{ext}"
    mc.write(real, source)
    disguised = tmp_path / "anim.motion"
    disguised.write_bytes(real.read_bytes())
    clip = mc.read(disguised)
    assert clip.metadata["source"] == "anim.motion"
    np.testing.assert_array_equal(clip.keys, source.keys)
    assert clip.skeleton.names == source.skeleton.names


def test_sniffed_file_that_fails_names_the_given_path(tmp_path: Path) -> None:
    bad = tmp_path / "broken.motion"
    bad.write_text('#usda 1.0\ndef Skeleton "S"\n{\n    uniform token[] joints = ["a" "b"]\n}\n')
    with pytest.raises(FormatError) as info:
        mc.read(bad)
    assert str(info.value).startswith(f"{bad}:4:")
    assert "parse error" in str(info.value)


def test_skeletons_inside_instances_are_read_through_instance_proxies(fixtures_dir: Path) -> None:
    path = fixtures_dir / "usd_instanced.usda"
    first = mc.read(path)
    assert first.metadata["usd:skeleton"] == "/Crowd/A/Skel"  # the class prim itself is not traversed
    second = mc.read(path, skeleton="/Crowd/B/Skel")
    assert second.metadata["usd:skeleton"] == "/Crowd/B/Skel"
    assert second.keys.tolist() == [0, 4]
    _assert_matches_usdskel(path, second, extra_frames=np.array([1.5, 2.5]))
