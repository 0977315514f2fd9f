"""Steps in the source are keyed on both sides, budgets count them and spread their keys."""

from __future__ import annotations

import numpy as np
import pytest
from realdata import cmu_clips  # tests/realdata.py

import mocapcompress as mc
from mocapcompress import rotations as rot
from mocapcompress.compression.discontinuities import STEP_FLOOR, step_frames, step_keys
from mocapcompress.compression.methods.saliency import saliency_keys
from mocapcompress.metrics import Reference
from mocapcompress.testing import make_clip


def _smooth(frames: int = 600) -> mc.Clip:
    """Smooth motion at a human pace (the synthetic clip slowed down 4x): nothing in it is a step."""
    clip = make_clip(frames=frames, fps=480, seed=4)
    return mc.Clip(clip.skeleton, 120.0, clip.rotations, clip.translations, metadata=clip.metadata)


def _with_flip(clip: mc.Clip, joint: int, start: int, stop: int, degrees: float = 170.0) -> mc.Clip:
    """``joint`` turned ``degrees`` about x from ``start`` to ``stop - 1``: two one-frame flips."""
    r = np.array(clip.rotations)
    turn = rot.from_euler(np.array([degrees, 0, 0]), "xyz")
    r[start:stop, joint] = rot.multiply(np.broadcast_to(turn, (stop - start, 4)), r[start:stop, joint])
    return mc.Clip(clip.skeleton, clip.fps, r, clip.translations, metadata=clip.metadata)


def _with_rest_pose(clip: mc.Clip) -> mc.Clip:
    """Frame 0 replaced by the rest pose (every joint unrotated), as CMU BVH files start."""
    r = np.array(clip.rotations)
    r[0] = rot.IDENTITY
    return mc.Clip(clip.skeleton, clip.fps, r, clip.translations, metadata=clip.metadata)


def test_smooth_motion_has_no_steps():
    frames, _ = step_frames(Reference(_smooth()))
    assert frames.size == 0


def test_a_one_frame_flip_and_back_is_two_steps_keyed_on_both_sides():
    clip = _with_flip(_smooth(), joint=1, start=200, stop=260)
    frames, size = step_frames(Reference(clip))
    assert frames.tolist() == [199, 259] and np.all(size > 0)
    assert step_keys(Reference(clip)).tolist() == [199, 200, 259, 260]
    kclip, stats = mc.compress(clip)
    assert {199, 200, 259, 260} <= set(kclip.keys.tolist())
    # without the step keys the flip is interpolated into a slow spin between distant keys
    _, plain = mc.compress(clip, steps=False, error_cap="off")
    assert stats.max_error < 0.5 * plain.max_error


def test_a_rest_pose_first_frame_is_a_step():
    clip = _with_rest_pose(_smooth())
    assert step_frames(Reference(clip))[0].tolist()[:1] == [0]
    kclip, _ = mc.compress(clip)
    assert kclip.keys[:2].tolist() == [0, 1]


def test_a_blend_out_of_the_rest_pose_keys_only_its_ends():
    clip = _smooth()
    r = np.array(clip.rotations)
    for f in range(4):  # frames 0..3 blend from the rest pose to frame 4 (DAZ exports do this)
        r[f] = rot.slerp(np.broadcast_to(rot.IDENTITY, r[4].shape), r[4], f / 4)
    clip = mc.Clip(clip.skeleton, clip.fps, r, clip.translations, metadata=clip.metadata)
    frames, _ = step_frames(Reference(clip))
    assert frames.tolist()[:4] == [0, 1, 2, 3]
    assert step_keys(Reference(clip)).tolist()[:2] == [0, 4]


def test_a_step_smaller_than_the_error_cap_is_left_to_the_cap():
    # Joint 3 turned 20 degrees moves its chain 9% of body height in one frame: a step, but
    # interpolating it cannot put a joint further off than the 15% cap, which holds it anyway.
    clip = _with_flip(_smooth(), joint=3, start=200, stop=260, degrees=20.0)
    ref = Reference(clip)
    frames, size = step_frames(ref)
    assert frames.tolist() == [199, 259] and np.all(size < 0.15 * ref.body_height)
    flip = {199, 200, 259, 260}
    assert step_keys(ref).tolist() == sorted(flip)
    assert step_keys(ref, bound=0.15 * ref.body_height).size == 0
    kclip, stats = mc.compress(clip)
    assert not flip & set(kclip.keys.tolist()) and stats.max_error_pct <= 15.0
    uncapped, _ = mc.compress(clip, error_cap="off")  # no bound to hold it: keyed both sides
    assert flip <= set(uncapped.keys.tolist())
    bigger = _with_flip(_smooth(), joint=3, start=200, stop=260, degrees=40.0)  # 19%: past the cap
    assert flip <= set(mc.compress(bigger)[0].keys.tolist())


def test_a_one_frame_spike_moves_nothing_and_is_not_keyed_as_a_step():
    clip = _with_flip(_smooth(), joint=1, start=300, stop=301)  # out at frame 300, back at 301
    ref = Reference(clip)
    frames, size = step_frames(ref)
    assert frames.tolist() == [299, 300] and np.all(size > 0.3 * ref.body_height)
    # Frames 299 and 301 differ by two frames of smooth motion: keys there would not reproduce frame
    # 300 between them, so the run is below the floor whatever the bound, under a budget too.
    assert step_keys(ref).size == 0 and step_keys(ref, most=24).size == 0
    # The spike frame itself is past the error cap: the cap (or the method, which finds it salient)
    # keys it, so the default still plays it within the cap.
    capped, stats = mc.compress(clip)
    assert 300 in capped.keys.tolist() and stats.max_error_pct <= 15.0


def test_at_240_fps_a_step_below_the_floor_but_past_the_speed_limit_is_keyed():
    # 5% of body height in 1/240 s is past 10 heights per second (4.2% a frame): a step, and a run
    # that moves the figure as far as a single step must, so it keeps its two keys.
    clip = make_clip(frames=1200, fps=960, seed=4)
    clip = mc.Clip(clip.skeleton, 240.0, clip.rotations, clip.translations, metadata=clip.metadata)
    clip = _with_flip(clip, joint=3, start=400, stop=520, degrees=11.0)
    ref = Reference(clip)
    frames, size = step_frames(ref)
    assert frames.tolist() == [399, 519] and np.all(size < STEP_FLOOR * ref.body_height)
    assert step_keys(ref).tolist() == [399, 400, 519, 520]
    uncapped, _ = mc.compress(clip, error_cap="off")
    assert {399, 400, 519, 520} <= set(uncapped.keys.tolist())


def test_cubic_values_keep_every_step_the_cap_would_leave():
    # The cap is held on linear playback; a cubic curve across an unkeyed step overshoots it.
    clip = _with_flip(_smooth(), joint=3, start=200, stop=260, degrees=20.0)
    cubic, _ = mc.compress(clip, interpolation="cubic")
    assert {199, 200, 259, 260} <= set(cubic.keys.tolist())


def test_steps_can_be_turned_off():
    clip = _with_flip(_smooth(), joint=1, start=200, stop=260)
    kclip, _ = mc.compress(clip, steps=False, error_cap="off")
    assert not {199, 259} <= set(kclip.keys.tolist())
    assert kclip.metadata["compress:params"]["steps"] is False


def test_a_budget_counts_the_step_keys_and_spends_at_most_a_quarter_on_them():
    clip = _with_flip(_smooth(), joint=1, start=200, stop=260)
    kclip, stats = mc.compress(clip, num_keys=24)
    assert kclip.num_keys == 24 and {199, 200, 259, 260} <= set(kclip.keys.tolist())
    tight, _ = mc.compress(clip, num_keys=10)  # room for (10 - 2) // 4 = 2 step keys: one step
    assert tight.num_keys == 10 and len({199, 200, 259, 260} & set(tight.keys.tolist())) >= 2


def test_a_budget_leaves_no_gap_wider_than_the_method_or_twice_the_average():
    clip = _smooth(1200)
    count = 24
    own = saliency_keys(clip)
    kclip, _ = mc.compress(clip, num_keys=count)
    assert kclip.num_keys == count
    assert np.diff(kclip.keys).max() <= max(np.diff(own).max(), 2 * (clip.num_frames - 1) / (count - 1))


@pytest.mark.realdata
def test_the_flips_of_05_06_are_found(shared_data):
    frames, _ = step_frames(Reference(mc.read(shared_data / "bvh" / "05_06.bvh")))
    assert {127, 145, 155, 164, 191} <= set(frames.tolist())


@pytest.mark.realdata
def test_a_two_percent_budget_covers_all_of_05_06(shared_data):
    clip = mc.read(shared_data / "bvh" / "05_06.bvh")
    kclip, stats = mc.compress(clip, ratio=0.02)
    assert np.diff(kclip.keys).max() <= 2 * (clip.num_frames - 1) / (kclip.num_keys - 1)
    assert np.any((kclip.keys > 564) & (kclip.keys < 884))  # the stretch rank alone left empty


@pytest.mark.realdata
@pytest.mark.parametrize("name", cmu_clips())
def test_no_joint_is_a_quarter_of_body_height_off_at_the_defaults(shared_data, name):
    clip = mc.read(shared_data / name)
    kclip, stats = mc.compress(clip)
    assert stats.max_error_pct <= 25.0, f"frame {stats.worst_frame}, {stats.worst_joint}"
    if clip.fps > 100:
        assert stats.key_percent >= 3.0
        # The 3-5% target is missed on three clips, for keys the issue asks for (RESULTS, bench_steps.py):
        # 05_06's nine flips past the cap, and two clips 149 and 174 frames long, where the T-pose blend
        # and the cap take a key each (0.6-0.7% of the frames apiece) on top of the paper's 4.6-4.7%.
        over = {"05_06.bvh": 6.0, "09_01_daz.bvh": 6.1, "02_03_daz.bvh": 5.8}
        assert stats.key_percent <= over.get(name.split("/")[-1], 5.0)
