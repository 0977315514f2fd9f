"""The host's budget and error modes, and the baselines' own rules."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.compression.budget import budget_count, fill_to_count, refine_to_tolerance
from mocapcompress.compression.methods.curve_simplify import simplify_positions
from mocapcompress.compression.methods.decimate import decimate_positions
from mocapcompress.compression.methods.uniform import evenly_spaced
from mocapcompress.compression.posecurve import chord_error
from mocapcompress.compression.settings import Tolerance
from mocapcompress.metrics import Reference, error_report
from mocapcompress.testing import make_clip


@pytest.mark.parametrize(("ratio", "frames", "want"), [(0.04, 1000, 40), (0.001, 100, 2), (1.0, 7, 7), (0.5, 3, 2)])
def test_budget_count(ratio, frames, want):
    assert budget_count(ratio, frames) == want


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5])
def test_ratio_out_of_range_is_an_option_error(bad):
    with pytest.raises(mc.OptionError, match="ratio"):
        mc.compress(make_clip(frames=20), ratio=bad)


def test_ratio_and_tolerance_together_is_an_error():
    with pytest.raises(mc.OptionError, match="only one"):
        mc.compress(make_clip(frames=20), ratio=0.5, tolerance="1cm")


def parse_tolerance(value, clip):
    return Tolerance.parse(value).scene_units(Reference(clip))


def test_parse_tolerance_units():
    clip = make_clip(frames=10)  # unit 0.01 m: scene units are cm
    height = kinematics.body_height(clip)
    assert parse_tolerance("1cm", clip) == pytest.approx(1.0)
    assert parse_tolerance("5mm", clip) == pytest.approx(0.5)
    assert parse_tolerance("0.02 m", clip) == pytest.approx(2.0)
    assert parse_tolerance("0.5%", clip) == pytest.approx(0.005 * height)
    assert parse_tolerance("3", clip) == 3.0
    assert parse_tolerance(0.25, clip) == 0.25
    unknown = clip.with_metadata(unit=None)
    with pytest.raises(mc.OptionError, match="unit is unknown"):
        parse_tolerance("1cm", unknown)
    with pytest.raises(mc.OptionError, match="must look like"):
        parse_tolerance("one cm", clip)


def test_tolerance_in_cm_against_the_metric():
    clip = make_clip(frames=240, fps=60, seed=4)
    for tol in (0.5, 2.0, 8.0):
        kclip, stats = mc.compress(clip, tolerance=f"{tol}cm")
        assert stats.max_error_cm <= tol * (1 + 1e-9)
    # Tighter bounds need more keys.
    counts = [mc.compress(clip, tolerance=f"{t}cm")[1].num_keys for t in (8.0, 2.0, 0.5)]
    assert counts == sorted(counts) and counts[0] < counts[-1]


def test_refine_matches_one_at_a_time_greedy():
    clip = make_clip(frames=90, fps=30, seed=7)
    tol = 0.8
    got = refine_to_tolerance(Reference(clip), np.array([0, 89]), tol)
    keys = [0, 89]
    while True:  # brute force: the worst frame of the whole clip, one at a time
        kc = clip.keyframed(sorted(keys))
        err = error_report(clip, kc).position.max(axis=1)
        if err.max() <= tol:
            break
        keys.append(int(np.argmax(err)))
    assert got.tolist() == sorted(keys)


def test_fill_to_count_is_nested_and_lowers_the_error():
    clip = make_clip(frames=200, fps=60, seed=2)
    start = np.array([0, 199])
    errs, previous = [], set()
    for n in (2, 5, 20, 60):
        keys = fill_to_count(Reference(clip), start, n)
        assert keys.size == n and keys[0] == 0 and keys[-1] == 199
        assert previous <= set(keys.tolist())  # a bigger budget only adds keys
        previous = set(keys.tolist())
        errs.append(error_report(clip, clip.keyframed(keys)).position.max())
    # An inserted key can raise the error a little elsewhere, but the trend is down.
    assert errs[-1] < 0.2 * errs[0]


def test_evenly_spaced():
    assert evenly_spaced(11, 3).tolist() == [0, 5, 10]
    assert evenly_spaced(5, 5).tolist() == [0, 1, 2, 3, 4]
    for F, n in itertools.product([2, 7, 100, 101], [2, 3, 7, 50]):
        k = evenly_spaced(F, n)
        assert k.size == min(n, F) and k[0] == 0 and k[-1] == F - 1 and np.all(np.diff(k) > 0)


def test_uniform_interval_in_seconds():
    clip = make_clip(frames=121, fps=120)
    kclip, _ = mc.compress(clip, "uniform", interval=0.25, error_cap="off", steps=False)
    assert kclip.keys.tolist() == [0, 30, 60, 90, 120]


def test_curve_simplify_matches_recursive_douglas_peucker():
    P = kinematics.world_positions(make_clip(frames=150, fps=30, seed=9))
    eps = 0.5

    def recurse(a, b, out):
        e, m = chord_error(P, a, b)
        if e > eps:
            recurse(a, m, out)
            out.append(m)
            recurse(m, b, out)

    keys = [0]
    recurse(0, 149, keys)
    keys.append(149)
    assert simplify_positions(P, max_error=eps).tolist() == keys


def test_decimate_matches_brute_force_greedy_removal():
    P = kinematics.world_positions(make_clip(frames=60, fps=30, seed=11))
    target = 8
    keys = list(range(60))
    while len(keys) > target:
        costs = [chord_error(P, keys[i - 1], keys[i + 1])[0] for i in range(1, len(keys) - 1)]
        del keys[1 + int(np.argmin(costs))]
    assert decimate_positions(P, num_keys=target).tolist() == keys


def test_decimate_error_rule_stops_at_epsilon():
    clip = make_clip(frames=120, fps=30, seed=12)
    P = kinematics.world_positions(clip)
    height = kinematics.body_height(clip)
    keys = mc.compress(clip, "decimate", epsilon=1.0, error_cap="off", steps=False)[0].keys
    worst = max(chord_error(P, a, b)[0] for a, b in zip(keys[:-1], keys[1:]))
    assert worst <= 0.01 * height


def test_methods_without_num_keys_are_trimmed_or_filled():
    clip = make_clip(frames=100, fps=30)
    assert mc.compress(clip, "none", ratio=0.1)[0].num_keys == 10  # trimmed by decimation
    assert mc.compress(clip, "saliency", ratio=0.9)[0].num_keys == 90  # topped up by error-driven insertion


def test_saliency_ratio_below_its_own_count_keeps_the_most_important():
    clip = make_clip(frames=600, fps=120, seed=5)
    own = mc.compress(clip, error_cap="off", steps=False)[0].keys
    fewer = mc.compress(clip, num_keys=own.size - 3, steps=False)[0].keys
    assert set(fewer.tolist()) < set(own.tolist())


def test_compress_params_are_recorded():
    clip = make_clip(frames=100, fps=30)
    kclip, _ = mc.compress(clip, "decimate", tolerance="1%")
    assert kclip.metadata["compress:method"] == "decimate"
    assert kclip.metadata["compress:params"] == {"epsilon": 1.0, "num_keys": 0, "tolerance": "1%"}


def test_modes_with_animated_scales():
    base = make_clip(frames=120, fps=30, seed=3)
    F, J = base.num_frames, base.num_joints
    scales = np.ones((F, J, 3))
    scales[:, 1] = 1.0 + 0.3 * np.sin(np.linspace(0, 6, F))[:, None]  # a breathing joint
    clip = mc.Clip(base.skeleton, base.fps, base.rotations, base.translations, scales, base.metadata)
    for method in ("saliency", "decimate", "curve-simplify"):
        kclip, stats = mc.compress(clip, method, tolerance="0.5%")
        assert stats.max_error_pct <= 0.5 * (1 + 1e-9)
        assert kclip.scales is not None
        assert mc.compress(clip, method, ratio=0.1)[0].num_keys == 12


def test_num_keys_below_first_and_last_is_refused() -> None:
    import mocapcompress as mc
    from mocapcompress.testing import make_clip

    with pytest.raises(mc.OptionError, match=r"num_keys must be >= 2 \(first and last frame\), got 1"):
        mc.compress(make_clip(frames=30), "uniform", num_keys=1)
    kclip, _ = mc.compress(make_clip(frames=1), "uniform", num_keys=1)  # a one-frame clip has one key
    assert kclip.num_keys == 1
