"""BVH writer: lossless BVH -> BVH round trips, default layouts, Euler continuity, refusals."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import UnsupportedFeatureError
from mocapcompress.model import Clip, Skeleton
from mocapcompress.testing import assert_poses_close, make_clip, make_skeleton
from mocapcompress_bvh._write import DEFAULT_JOINT, DEFAULT_ROOT

SHARED_BVH = sorted((Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bvh").glob("*.bvh"))


def motion_block(path: Path) -> tuple[list[str], np.ndarray]:
    """The header lines and the motion values of a BVH this project wrote (one frame per line)."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame Time:")) + 1
    return lines[:start], np.loadtxt(lines[start:], ndmin=2)


def rotation_columns(path: Path) -> np.ndarray:
    """Boolean mask of the rotation columns of a motion line, from the CHANNELS lines."""
    mask: list[bool] = []
    for line in path.read_text().splitlines():
        words = line.split()
        if words and words[0] == "CHANNELS":
            mask += [w.endswith("rotation") for w in words[2:]]
    return np.array(mask)


def round_trip(clip: Clip, tmp_path: Path, name: str = "out.bvh") -> Clip:
    out = tmp_path / name
    assert conversion.write(out, clip) == [out.absolute()]  # every frame a key: no sidecar
    back = conversion.read(out)
    assert isinstance(back, Clip)
    return back


@pytest.mark.realdata
@pytest.mark.parametrize("path", SHARED_BVH, ids=lambda p: p.name)
def test_bvh_to_bvh_keeps_world_positions_and_channel_layout(path: Path, tmp_path: Path) -> None:
    clip = conversion.read(path)
    back = round_trip(clip, tmp_path)
    assert back.num_frames == clip.num_frames
    assert back.skeleton.names == clip.skeleton.names
    assert back.skeleton.is_end.tolist() == clip.skeleton.is_end.tolist()
    np.testing.assert_array_equal(back.skeleton.offsets, clip.skeleton.offsets)
    for key in ("bvh:channels", "bvh:orders", "bvh:frame_time"):
        assert back.metadata[key] == clip.metadata[key], key
    assert back.fps == clip.fps
    assert_poses_close(back, clip, rel=1e-6)


def test_fixture_round_trip_is_stable(fixtures_dir: Path, tmp_path: Path) -> None:
    clip = conversion.read(fixtures_dir / "bvh_mixed_orders.bvh")
    back = round_trip(clip, tmp_path, "a.bvh")
    assert back.metadata["bvh:channels"] == clip.metadata["bvh:channels"]
    assert_poses_close(back, clip, rel=1e-9)
    again = round_trip(back, tmp_path, "b.bvh")
    # Writing what we read reproduces the same bytes: the layout and numbers are settled.
    assert (tmp_path / "a.bvh").read_bytes() == (tmp_path / "b.bvh").read_bytes()
    assert again.skeleton.names == clip.skeleton.names


def test_clip_from_another_format_gets_the_default_layout(tmp_path: Path) -> None:
    clip = make_clip(frames=40)  # no bvh:* metadata, root translates
    back = round_trip(clip, tmp_path)
    sk = back.skeleton
    layout = back.metadata["bvh:channels"]
    assert layout[0] == DEFAULT_ROOT
    assert all(layout[j] == DEFAULT_JOINT for j in range(1, sk.num_joints) if not sk.is_end[j])
    assert all(layout[j] == () for j in range(sk.num_joints) if sk.is_end[j])
    assert sk.is_end.tolist() == clip.skeleton.is_end.tolist()
    assert sk.names[-1] == "b1_j2_end"  # end sites are renamed <parent>_end on the way back
    err = np.linalg.norm(kinematics.world_positions(back) - kinematics.world_positions(clip), axis=-1)
    assert err.max() <= 1e-6 * kinematics.body_height(clip)


def test_a_moving_joint_gets_position_channels(tmp_path: Path) -> None:
    clip = make_clip(frames=20)
    t = np.array(clip.translations)
    t[:, 2] += np.linspace(0, 0.5, 20)[:, None]  # joint b0_j0 slides along its bone
    moved = Clip(clip.skeleton, clip.fps, clip.rotations, t, metadata=clip.metadata)
    back = round_trip(moved, tmp_path)
    assert back.metadata["bvh:channels"][2] == DEFAULT_ROOT
    np.testing.assert_allclose(back.translations, t, atol=1e-8)


def test_stale_layout_metadata_does_not_lose_motion(fixtures_dir: Path, tmp_path: Path) -> None:
    clip = conversion.read(fixtures_dir / "bvh_mixed_orders.bvh")
    t = np.array(clip.translations)
    t[1, 1, 0] += 2.0  # rig:Spine has no position channels in its layout
    back = round_trip(Clip(clip.skeleton, clip.fps, clip.rotations, t, metadata=clip.metadata), tmp_path)
    assert back.metadata["bvh:channels"][1][:3] == ("Xposition", "Yposition", "Zposition")
    np.testing.assert_allclose(back.translations, t, atol=1e-8)


def test_scales_other_than_one_are_refused(tmp_path: Path) -> None:
    clip = make_clip(frames=10)
    scales = np.ones((10, clip.num_joints, 3))
    scales[4, 3] = [1.0, 2.0, 1.0]
    scaled = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, scales)
    out = tmp_path / "scaled.bvh"
    with pytest.raises(UnsupportedFeatureError, match=r"BVH has no scale channels: joint 'b0_j2' has scale \(1, 2, 1\) at key frame 4$"):
        conversion.write(out, scaled)
    assert list(tmp_path.iterdir()) == []
    ones = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, np.ones((10, clip.num_joints, 3)))
    back = round_trip(ones, tmp_path)
    err = np.linalg.norm(kinematics.world_positions(back) - kinematics.world_positions(clip), axis=-1)
    assert err.max() <= 1e-6 * kinematics.body_height(clip)


def test_rest_rotations_are_not_needed_for_the_pose(tmp_path: Path) -> None:
    # rest_rotations describe a bind pose only; local rotations already hold the whole pose.
    base = make_skeleton()
    rest = rot.from_euler(np.tile([30.0, 0.0, 0.0], (base.num_joints, 1)), "ZYX")
    sk = Skeleton(base.names, base.parents, base.offsets, rest_rotations=rest, is_end=base.is_end)
    clip = make_clip(frames=12, skeleton=sk)
    back = round_trip(clip, tmp_path)
    err = np.linalg.norm(kinematics.world_positions(back) - kinematics.world_positions(clip), axis=-1)
    assert err.max() <= 1e-6 * kinematics.body_height(clip)


@pytest.mark.parametrize("order", ["ZYX", "XYZ", "ZXY", "YZX", "YXZ", "XZY"])
def test_euler_curves_stay_continuous_through_gimbal_lock(order: str, tmp_path: Path) -> None:
    F = 241
    t = np.linspace(0, 1, F)
    angles = np.zeros((F, 2, 3))
    angles[:, 0] = np.c_[40 * np.sin(6 * t) + 170 * t, np.linspace(30, 150, F), -50 * np.cos(5 * t)]
    angles[120, 0, 1] = 90.0  # an exact gimbal-lock frame; the middle angle passes +90 degrees
    angles[:, 1] = np.c_[np.linspace(-200, 200, F), 90.0 * np.ones(F), 20 * t]  # locked throughout
    sk = Skeleton(["a", "b", "b_end"], np.array([-1, 0, 1]), np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0.0]]),
                  is_end=np.array([False, False, True]))
    q = np.concatenate([rot.from_euler(angles, order), np.tile(rot.IDENTITY, (F, 1, 1))], axis=1)
    channels = (DEFAULT_ROOT[:3] + tuple(f"{a}rotation" for a in order), tuple(f"{a}rotation" for a in order), ())
    clip = Clip(sk, 30.0, q, np.broadcast_to(sk.offsets, (F, 3, 3)), metadata={"bvh:channels": channels})
    back = round_trip(clip, tmp_path)
    assert rot.angle_between(back.rotations, clip.rotations).max() < 1e-6
    _, values = motion_block(tmp_path / "out.bvh")
    jumps = np.abs(np.diff(values[:, rotation_columns(tmp_path / "out.bvh")], axis=0))
    # Source steps are below 3 degrees per frame; a branch flip would show as ~180.
    assert jumps.max() < 5.0, jumps.max()


@pytest.mark.realdata
@pytest.mark.parametrize("path", SHARED_BVH, ids=lambda p: p.name)
def test_reconstructed_angle_curves_have_no_jumps(path: Path, tmp_path: Path) -> None:
    """Euler curves move no more than the rotation they encode demands.

    Near gimbal lock (middle angle beta near +-90 degrees) the outer angles must
    swing by up to d_theta / cos(beta) for a rotation step d_theta; anything
    beyond twice that (plus 0.5 degree of rounding) is a branch flip or a wrap,
    i.e. jitter the conversion added.
    """
    clip = conversion.read(path)
    keys = np.unique(np.r_[np.arange(0, clip.num_frames, 25), clip.num_frames - 1])
    out = tmp_path / "dense.bvh"
    conversion.write(out, clip.keyframed(keys), dense=True)
    _, values = motion_block(out)
    assert values.shape[0] == clip.num_frames
    mask = rotation_columns(out)
    assert mask.size == values.shape[1]
    if clip.num_frames < 2:
        return
    back = conversion.read(out)
    step = np.degrees(rot.angle_between(back.rotations[1:], back.rotations[:-1]))  # (F-1, J)
    column = 0
    for j, channels in enumerate(back.metadata["bvh:channels"]):
        cols = [column + i for i, c in enumerate(channels) if c.endswith("rotation")]
        column += len(channels)
        if len(cols) != 3:
            continue
        angles = values[:, cols]
        cos_beta = np.maximum(np.abs(np.cos(np.radians(angles[:, 1]))), 1e-3)
        allowed = 2.0 * step[:, j] / np.minimum(cos_beta[1:], cos_beta[:-1]) + 0.5
        jumps = np.abs(np.diff(angles, axis=0)).max(axis=1)
        f = int(np.argmax(jumps - allowed))
        assert jumps[f] <= allowed[f], (
            f"joint {back.skeleton.names[j]!r}, frame {f}->{f + 1}: Euler jump {jumps[f]:.2f} deg for a "
            f"{step[f, j]:.2f} deg rotation step (allowed {allowed[f]:.2f})"
        )


def test_numbers_and_frame_time_are_written_exactly(fixtures_dir: Path, tmp_path: Path) -> None:
    clip = conversion.read(fixtures_dir / "bvh_line_endings.bvh")
    round_trip(clip, tmp_path)
    header, values = motion_block(tmp_path / "out.bvh")
    assert header[-1] == "Frame Time: .0083333"  # the source text, not a re-rounded 1 / fps
    assert header[-2] == "Frames: 3"
    assert "\t\tOFFSET 0 7.5 0" in header
    np.testing.assert_allclose(values[1], [1, 10, 0, 0, 0, 90, 0, 45, 0], atol=1e-6)


def test_new_frame_time_for_a_clip_without_one(tmp_path: Path) -> None:
    clip = make_clip(frames=5, fps=24.0)
    back = round_trip(clip, tmp_path)
    assert back.fps == pytest.approx(24.0, rel=1e-15)


def test_write_through_the_cli_options(fixtures_dir: Path, tmp_path: Path) -> None:
    from mocapcompress.cli import main

    out = tmp_path / "copy.bvh"
    err = io.StringIO()
    code = main(["convert", str(fixtures_dir / "bvh_mixed_orders.bvh"), str(out), "--method", "none",
                 "--option", "dense=true"], out=io.StringIO(), err=err)
    assert code == 0, err.getvalue()
    assert_poses_close(conversion.read(out), conversion.read(fixtures_dir / "bvh_mixed_orders.bvh"), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    order=st.sampled_from(["ZYX", "XYZ", "ZXY", "YZX", "YXZ", "XZY"]),
    angles=hnp.arrays(np.float64, (5, 3), elements=st.floats(-720, 720, allow_nan=False)),
    lock=st.booleans(),
)
def test_any_angles_round_trip_through_the_euler_writer(order: str, angles: np.ndarray, lock: bool) -> None:
    import tempfile

    if lock:
        angles[:, 1] = 90.0
    sk = Skeleton(["a", "a_end"], np.array([-1, 0]), np.array([[0, 0, 0], [0, 1, 0.0]]),
                  is_end=np.array([False, True]))
    q = np.concatenate([rot.from_euler(angles[:, None], order), np.tile(rot.IDENTITY, (5, 1, 1))], axis=1)
    channels = (tuple(f"{a}rotation" for a in order), ())
    clip = Clip(sk, 10.0, q, np.broadcast_to(sk.offsets, (5, 2, 3)), metadata={"bvh:channels": channels})
    with tempfile.TemporaryDirectory() as tmp:
        back = round_trip(clip, Path(tmp))
    # 6 decimals of a degree is 1e-8 rad; angle_between itself resolves ~5e-8 near zero.
    assert rot.angle_between(back.rotations, clip.rotations).max() < 5e-7


def test_partial_rotation_channels_grow_when_the_written_rotation_needs_them(tmp_path: Path, fixtures_dir: Path) -> None:
    """rig:Hand has CHANNELS 2 Zrotation Yposition: slerped or fitted poses need all three axes."""
    from mocapcompress import rotations as rot
    from mocapcompress.testing import assert_poses_close

    src = conversion.read(fixtures_dir / "bvh_mixed_orders.bvh")
    hand = src.skeleton.index("rig:Hand")
    # a pose the source layout cannot hold: a twist about X on the one-axis joint
    r = np.array(src.rotations)
    r[:, hand] = rot.multiply(r[:, hand], rot.from_euler(np.tile([[0.0, 25.0, 40.0]], (src.num_frames, 1)), "ZYX"))
    twisted = Clip(src.skeleton, src.fps, r, src.translations, metadata=src.metadata)
    out = tmp_path / "twisted.bvh"
    conversion.write(out, twisted)
    back = conversion.read(out)
    assert_poses_close(twisted, back, rel=1e-6)
    layout = back.metadata["bvh:channels"][hand]
    assert layout[:2] == ("Zrotation", "Yposition") and sorted(c for c in layout if c.endswith("rotation")) == [
        "Xrotation", "Yrotation", "Zrotation"]
    # an untouched round trip keeps the source's own two channels
    conversion.write(tmp_path / "same.bvh", src)
    assert conversion.read(tmp_path / "same.bvh").metadata["bvh:channels"][hand] == ("Zrotation", "Yposition")


@pytest.mark.parametrize("keyword", ["ROOT", "JOINT", "OFFSET", "CHANNELS"])
def test_a_joint_named_like_a_keyword_is_refused_before_writing(keyword: str, tmp_path: Path) -> None:
    sk = make_skeleton()
    names = list(sk.names)
    names[1] = keyword
    clip = make_clip(frames=5, skeleton=Skeleton(names, sk.parents, sk.offsets, is_end=sk.is_end))
    out = tmp_path / "kw.bvh"
    with pytest.raises(UnsupportedFeatureError, match=f"starts with the BVH keyword '{keyword}'"):
        conversion.write(out, clip)
    assert not out.exists()


def test_blocked_formatting_writes_the_same_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mocapcompress_bvh._write as bvh_write

    clip = make_clip(frames=50)
    conversion.write(tmp_path / "one.bvh", clip)
    monkeypatch.setattr(bvh_write, "FORMAT_BLOCK", 7)  # 50 frames in 8 blocks, the last one short
    conversion.write(tmp_path / "blocks.bvh", clip)
    assert (tmp_path / "one.bvh").read_bytes() == (tmp_path / "blocks.bvh").read_bytes()
    assert conversion.read(tmp_path / "blocks.bvh").num_frames == 50
