"""The saliency method on synthetic curves with known answers."""

from __future__ import annotations

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import rotations as rot
from mocapcompress.compression.curves import euler_curves, joint_orders, motion_curves
from mocapcompress.compression.methods.saliency import _suppress_close, saliency_analysis, saliency_keys
from mocapcompress.model import Clip, Skeleton
from mocapcompress.testing import make_clip


def _one_joint_clip(angles_deg: np.ndarray, fps: float = 120.0, root_path: np.ndarray | None = None,
                    metadata: dict | None = None) -> Clip:
    """A root with an end site; the root turns about Z by ``angles_deg`` (F,)."""
    F = angles_deg.shape[0]
    sk = Skeleton(["root", "tip"], np.array([-1, 0]), np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0]]),
                  is_end=np.array([False, True]))
    euler = np.zeros((F, 3))
    euler[:, 0] = angles_deg  # ZYX: first angle is about Z
    r = np.zeros((F, 2, 4))
    r[:, 0] = rot.from_euler(euler, "ZYX")
    r[:, 1] = rot.IDENTITY
    t = np.zeros((F, 2, 3))
    t[:, 1] = [0.0, 10.0, 0.0]
    if root_path is not None:
        t[:, 0] = root_path
    return Clip(sk, fps, r, t, metadata=metadata or {"unit": 0.01})


def test_sine_keeps_its_peaks_and_troughs():
    fps, F = 120.0, 961  # 8 s of a 0.5 Hz sine: period 240 frames
    frames = np.arange(F)
    clip = _one_joint_clip(40.0 * np.sin(2 * np.pi * 0.5 * frames / fps), fps)
    keys = saliency_keys(clip)
    peaks = np.arange(60, F, 240)
    troughs = np.arange(180, F, 240)
    assert keys.tolist() == sorted([0, F - 1, *peaks, *troughs])


def test_sine_keys_follow_the_frame_rate():
    # The same motion at 30 fps keeps the same instants (parameters are in seconds).
    fps, F = 30.0, 241
    t = np.arange(F) / fps
    keys = saliency_keys(_one_joint_clip(40.0 * np.sin(2 * np.pi * 0.5 * t), fps))
    assert keys.tolist() == sorted([0, F - 1, *np.arange(15, F, 60), *np.arange(45, F, 60)])


def test_constant_clip_keeps_first_and_last():
    clip = _one_joint_clip(np.full(300, 25.0))
    assert saliency_keys(clip).tolist() == [0, 299]


@pytest.mark.parametrize("where", [37, 150, 262])
def test_single_spike_is_kept(where):
    angles = np.zeros(300)
    angles[where] = 30.0
    keys = saliency_keys(_one_joint_clip(angles))
    assert where in keys.tolist()
    assert keys[0] == 0 and keys[-1] == 299


def test_root_translation_curves_count_only_when_asked():
    F = 300
    path = np.zeros((F, 3))
    path[:, 1] = np.exp(-0.5 * ((np.arange(F) - 140) / 3.0) ** 2)  # a hop at frame 140
    clip = _one_joint_clip(np.zeros(F), root_path=path)
    with_root = saliency_keys(clip, root_translation=True)
    assert 140 in with_root.tolist()
    assert saliency_keys(clip, root_translation=False).tolist() == [0, F - 1]


def test_min_gap_keeps_the_more_important_of_two_close_keys():
    F = 400
    angles = np.zeros(F)
    angles[200] = 10.0
    angles[215] = 30.0  # larger spike: more salient
    clip = _one_joint_clip(angles)
    apart = saliency_keys(clip, sigma=0.01, min_gap=0.05)  # 6 frames apart allowed
    assert {200, 215} <= set(apart.tolist())
    close = saliency_keys(clip, sigma=0.01, min_gap=0.175)  # 21 frames
    assert 215 in close.tolist() and 200 not in close.tolist()


def test_no_keys_closer_than_min_gap_except_none():
    clip = make_clip(frames=600, fps=120, seed=3)
    for gap in (0.05, 0.175, 0.5):
        keys = saliency_keys(clip, min_gap=gap)
        assert np.diff(keys).min() >= round(gap * 120)


def test_suppression_matches_one_at_a_time_greedy():
    rng = np.random.default_rng(5)
    for _ in range(50):
        F = 200
        keys = np.unique(rng.integers(0, F, size=40))
        prio = rng.random(F)
        gap = int(rng.integers(2, 15))
        got = _suppress_close(keys, prio, gap, F, fixed=np.array([0, F - 1]))
        kept: list[int] = [0, F - 1]
        for k in sorted(keys, key=lambda k: (-prio[k], k)):
            if all(abs(k - o) >= gap for o in kept):
                kept.append(k)
        assert got.tolist() == sorted(kept)


@pytest.mark.parametrize("frames", [1, 2, 3, 4, 5, 8, 13])
def test_short_clips_keep_both_ends(frames):
    # At 120 fps the gap (21 frames) is longer than the clip: only the ends survive.
    keys = saliency_keys(make_clip(frames=frames, fps=120.0, seed=frames))
    assert keys.tolist() == sorted({0, frames - 1})
    # At 30 fps (gap 5 frames) inner keys may appear, but never within the gap of another.
    keys = saliency_keys(make_clip(frames=frames, fps=30.0, seed=frames))
    assert keys[0] == 0 and keys[-1] == frames - 1
    assert keys.size == 1 or np.diff(keys[1:-1]).min(initial=99) >= 5


def test_options_are_validated_through_compress():
    clip = make_clip(frames=50)
    with pytest.raises(mc.OptionError, match="sigma"):
        mc.compress(clip, "saliency", sigma=0)
    with pytest.raises(mc.OptionError, match="unknown option"):
        mc.compress(clip, "saliency", window=3)
    with pytest.raises(mc.OptionError, match="euler order"):
        mc.compress(clip, "saliency", euler_order="XXY")


def test_saliency_is_the_default_method():
    clip = make_clip(frames=200, fps=60)
    kclip, stats = mc.compress(clip)
    assert stats.method == "saliency"
    assert kclip.metadata["compress:method"] == "saliency"
    assert kclip.metadata["compress:params"]["sigma"] == pytest.approx(0.05)
    # the method's own keys, plus what the host adds by default (steps, the error cap)
    assert set(saliency_keys(clip).tolist()) <= set(kclip.keys.tolist())
    own, _ = mc.compress(clip, error_cap="off", steps=False)
    assert own.keys.tolist() == saliency_keys(clip).tolist()


# --- motion curves ---------------------------------------------------------------


def test_joint_orders_come_from_channels_with_a_default_otherwise():
    clip = make_clip(frames=5)
    J = clip.num_joints
    layout = [()] * J
    layout[0] = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    layout[1] = ("Yrotation",)
    layout[2] = ("rx", "rz")  # Acclaim dof names
    tagged = clip.with_metadata(**{"bvh:channels": tuple(layout)})
    orders = joint_orders(tagged, default_order="XYZ")
    assert orders[:4] == ["ZXY", "YXZ", "XZY", "XYZ"]
    assert joint_orders(clip, default_order="YXZ") == ["YXZ"] * J
    assert joint_orders(clip, default_order="yxz") == ["ZXY"] * J  # extrinsic, as in rotations.py
    with pytest.raises(ValueError, match="permutation"):
        joint_orders(clip, default_order="XyZ")


def test_euler_curves_invert_from_euler_in_every_order():
    rng = np.random.default_rng(2)
    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        angles = rng.uniform(-85, 85, size=(40, 2, 3))
        got = euler_curves(rot.from_euler(angles, order), order)  # (6, 40)
        np.testing.assert_allclose(got.reshape(2, 3, 40).transpose(2, 0, 1), angles, atol=1e-9)


def test_curves_are_unwrapped():
    F = 400
    spin = np.linspace(0.0, 1080.0, F)  # three full turns about Z
    clip = _one_joint_clip(spin)
    curves = motion_curves(clip)
    assert curves.labels == ("root.Zrot",)  # X, Y and translations are constant: skipped
    z = curves.values[0]
    assert np.abs(np.diff(z)).max() < 5.0
    assert z[-1] - z[0] == pytest.approx(1080.0)


def test_analysis_reports_candidates_and_importance():
    clip = make_clip(frames=300, fps=120, seed=1)
    res = saliency_analysis(clip)
    assert set(res.keys.tolist()) <= set(res.candidates.tolist())
    inner = res.candidates[1:-1]
    assert np.all(res.importance[inner] > 1.0)  # nominated frames are above their curve's mean


def test_explicit_euler_orders_win_over_channel_names() -> None:
    from mocapcompress.compression.curves import joint_orders
    from mocapcompress.testing import make_clip

    clip = make_clip(frames=5)
    J = clip.num_joints
    layout = tuple(("rx", "ry", "rz") for _ in range(J))
    assert joint_orders(clip.with_metadata(**{"asf:channels": layout})) == ["XYZ"] * J
    both = clip.with_metadata(**{"asf:channels": layout, "euler_orders": ("ZYX",) * J})
    assert joint_orders(both) == ["ZYX"] * J


@pytest.mark.parametrize("option", [{"sigma": float("inf")}, {"min_gap": float("inf")}, {"sigma": float("nan")},
                                    {"sigma": 1e300}, {"min_gap": -1.0}, {"sigma": 0.0}])
def test_unusable_scales_are_an_option_error(option: dict) -> None:
    import mocapcompress as mc
    from mocapcompress.testing import make_clip

    with pytest.raises(mc.OptionError, match="sigma|min_gap"):
        mc.compress(make_clip(frames=40), "saliency", **option)
