"""The numbers behind the pictures equal what the compression stage computes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocapcompress import conversion, kinematics
from mocapcompress.compression.budget import budget_count
from mocapcompress.compression.curves import motion_curves
from mocapcompress.compression.methods.saliency import DEFAULTS, curve_saliency, saliency_analysis
from mocapcompress.compression.pipeline import compress
from mocapcompress.errors import OptionError
from mocapcompress.metrics import joint_errors
from mocapcompress.plot.data import (
    curve_channels,
    error_data,
    most_informative_joint,
    pick_poses,
    poses_data,
    saliency_data,
)
from mocapcompress.testing import make_clip


@pytest.fixture(scope="module")
def clip():
    return make_clip(frames=240, fps=60.0, seed=3)


@pytest.fixture
def bvh_clip(tmp_path: Path):
    """A synthetic clip through the BVH writer and reader (Euler channels, as real files have)."""
    path = tmp_path / "synthetic.bvh"
    conversion.write(path, make_clip(frames=200, fps=50.0, seed=7))
    return conversion.read(path)


def _direct(clip, label, **options):
    """The curve and its saliency straight from the compression module."""
    opts = {**DEFAULTS, **options}
    mc = motion_curves(clip, opts["euler_order"], opts["root_translation"])
    row = mc.labels.index(label)
    S, _ = curve_saliency(np.ascontiguousarray(mc.values[row : row + 1]), opts["sigma"] * clip.fps)
    return mc.values[row], S[0]


def _all_picks(clip, **options):
    picks = [np.array([0, clip.num_frames - 1])]
    for j, name in enumerate(clip.skeleton.names):
        for ch in curve_channels(clip, name, **options):
            picks.append(saliency_data(clip, name, ch, **options).picks)
    return np.unique(np.concatenate(picks))


@pytest.mark.parametrize("joint, channel", [("b0_j1", "Yrotation"), ("root", "Xposition"), ("b1_j2", None)])
def test_saliency_curve_threshold_and_keys_match_the_method(clip, joint, channel) -> None:
    d = saliency_data(clip, joint, channel)
    x, S = _direct(clip, d.label)
    # make_clip is in cm (unit 0.01): translations draw in cm, factor 1.
    np.testing.assert_allclose(d.curve, x)
    np.testing.assert_allclose(d.saliency, S)
    assert d.threshold == pytest.approx(S.mean())
    np.testing.assert_array_equal(d.keys, saliency_analysis(clip).keys)
    np.testing.assert_array_equal(d.keys, compress(clip, error_cap="off", steps=False)[0].keys)
    # The clusters cover exactly the frames above the mean, as maximal runs.
    covered = np.zeros(clip.num_frames, bool)
    for a, b in d.runs:
        covered[a : b + 1] = True
    np.testing.assert_array_equal(covered, S > S.mean())
    assert np.all(d.runs[1:, 0] > d.runs[:-1, 1] + 1)
    # One pick per cluster, inside it, and the method counted it as a candidate of this strength.
    assert d.picks.size == len(d.runs)
    assert np.all((d.picks >= d.runs[:, 0]) & (d.picks <= d.runs[:, 1]))
    res = saliency_analysis(clip)
    assert np.isin(d.picks, res.candidates).all()
    assert np.all(res.importance[d.picks] >= S[d.picks] / S.mean() - 1e-12)


def test_picks_of_every_curve_are_exactly_the_methods_candidates(clip) -> None:
    np.testing.assert_array_equal(_all_picks(clip), saliency_analysis(clip).candidates)


def test_picks_match_with_other_options(bvh_clip) -> None:
    opts = {"sigma": 0.08, "smooth_extrema": False, "root_translation": False}
    np.testing.assert_array_equal(_all_picks(bvh_clip, **opts), saliency_analysis(bvh_clip, **opts).candidates)
    d = saliency_data(bvh_clip, "b0_j0", "Zrotation", **opts)
    assert d.sigma_frames == pytest.approx(0.08 * 50.0)
    np.testing.assert_array_equal(d.keys, saliency_analysis(bvh_clip, **opts).keys)


def test_budgeted_keys_are_shown_as_given(clip) -> None:
    keys = compress(clip, "saliency", ratio=0.1)[0].keys
    d = saliency_data(clip, "b0_j0", keys=keys)
    np.testing.assert_array_equal(d.keys, keys)
    assert d.keys.size == budget_count(0.1, clip.num_frames)
    np.testing.assert_array_equal(d.kept_picks, np.intersect1d(d.picks, keys))


def test_default_channel_is_the_most_salient(clip) -> None:
    d = saliency_data(clip, "b0_j2")
    means = [saliency_data(clip, "b0_j2", ch).threshold for ch in curve_channels(clip, "b0_j2")]
    assert d.threshold == pytest.approx(max(means))
    assert d.unit == "deg" and d.channel.endswith("rotation")


def test_translation_unit_follows_the_clip(clip) -> None:
    metres = clip.with_metadata(unit=1.0)  # same numbers, now metres: 100 cm per unit
    d = saliency_data(metres, "root", "Xposition")
    assert d.unit == "cm"
    np.testing.assert_allclose(d.curve, 100.0 * clip.translations[:, 0, 0])
    unknown = clip.with_metadata(unit=None)
    assert saliency_data(unknown, "root", "Xposition").unit == "units"


def test_bad_joint_channel_and_option(clip) -> None:
    with pytest.raises(OptionError, match="no joint 'nope'"):
        saliency_data(clip, "nope")
    with pytest.raises(OptionError, match="no moving 'Xposition' curve; it has: Zrotation"):
        saliency_data(clip, "b0_j0", "Xposition")
    with pytest.raises(OptionError, match="has no motion curve"):
        saliency_data(clip, "b0_end")
    with pytest.raises(OptionError, match="unknown saliency option"):
        saliency_data(clip, "root", bogus=1)


def test_most_informative_joint_nominates_the_most_keys(clip) -> None:
    best = most_informative_joint(clip)
    keys = saliency_analysis(clip).keys

    def nominated(name):
        return sum(np.isin(saliency_data(clip, name, ch).picks, keys).sum() for ch in curve_channels(clip, name))

    counts = {n: nominated(n) for n, e in zip(clip.skeleton.names, clip.skeleton.is_end) if not e}
    assert counts[best] == max(counts.values())


@pytest.mark.parametrize("budget", [{}, {"ratio": 0.08}, {"num_keys": 15}])
def test_error_curves_are_the_reconstruction_errors_at_one_budget(clip, budget) -> None:
    methods = ["saliency", "uniform", "decimate"]
    data = error_data(clip, methods, **budget)
    own = compress(clip, "saliency")[0].num_keys
    want = {"ratio": budget_count(0.08, clip.num_frames), "num_keys": 15}.get(next(iter(budget), ""), own)
    assert data.num_keys == want and data.unit == "cm"
    for m, got in zip(methods, data.methods):
        kclip, stats = compress(clip, m, num_keys=want)
        np.testing.assert_array_equal(got.keys, kclip.keys)
        assert got.keys.size == want
        err = joint_errors(clip, kclip.sample()) * 100.0 * clip.metadata["unit"]
        np.testing.assert_allclose(got.max_error, err.max(axis=1))
        np.testing.assert_allclose(got.mean_error, err.mean(axis=1))
        assert got.max_error.max() == pytest.approx(stats.max_error_cm)



def test_error_curves_are_zero_at_the_keys_with_the_original_poses(clip) -> None:
    data = error_data(clip, ["saliency", "uniform"], num_keys=15, options={"saliency": {"fit": False},
                                                                          "uniform": {"fit": False}})
    for got in data.methods:
        np.testing.assert_allclose(got.max_error[got.keys], 0.0, atol=1e-9)


def test_error_in_percent_of_body_height(clip) -> None:
    data = error_data(clip.with_metadata(unit=None), ["uniform"], num_keys=10)
    stats = data.methods[0].stats
    assert data.unit == "%"
    assert data.methods[0].max_error.max() == pytest.approx(stats.max_error_pct)
    with pytest.raises(OptionError, match="unit is unknown"):
        error_data(clip.with_metadata(unit=None), ["uniform"], unit="cm")
    with pytest.raises(OptionError, match="only one"):
        error_data(clip, ["uniform"], ratio=0.1, num_keys=3)


def test_pick_poses_spreads_and_keeps_the_ends() -> None:
    keys = np.arange(0, 100, 3)
    got = pick_poses(keys, 6)
    assert got.size == 6 and got[0] == 0 and got[-1] == keys[-1]
    assert np.isin(got, keys).all() and np.all(np.diff(got) > 0)
    gaps = np.diff(np.searchsorted(keys, got))
    assert gaps.max() - gaps.min() <= 1  # evenly spread over the key list
    np.testing.assert_array_equal(pick_poses(keys[:4], 6), keys[:4])
    with pytest.raises(OptionError):
        pick_poses(keys, 0)


def test_poses_are_the_original_world_positions_at_the_keys(clip) -> None:
    kclip, _ = compress(clip, fit=False)
    data = poses_data(kclip, limit=5)
    assert data.frames.size == 5
    np.testing.assert_array_equal(data.keys, kclip.keys)
    np.testing.assert_allclose(data.positions, kinematics.world_positions(clip)[data.frames], atol=1e-9)
    assert (data.up, data.front, data.side) == (1, (0, 1), (2, 1))
    for meta in ({"up_axis": "Z"}, {"usd:upAxis": "Z"}):
        z = poses_data(kclip.__class__(**{**kclip.__dict__, "metadata": meta}), limit=3)
        assert (z.up, z.front, z.side) == (2, (0, 2), (1, 2))
    with pytest.raises(OptionError, match="up axis"):
        poses_data(kclip, up_axis="X")
