"""Error-driven key placement (compress/refine.py)."""

from __future__ import annotations

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion
from mocapcompress.compression.cubic import fit_cubic
from mocapcompress.compression.pipeline import select
from mocapcompress.compression.refine import MAX_RISE, refine_keys
from mocapcompress.metrics import Reference, reconstruction_errors
from mocapcompress.model import Clip
from mocapcompress.testing import make_clip


def _burst_clip() -> Clip:
    """Calm motion with one fast burst: uniform keys waste most of their budget on the calm part."""
    clip = make_clip(frames=300, fps=60)
    r = np.array(clip.rotations)
    burst = np.zeros(300)
    burst[200:240] = np.sin(np.linspace(0, 6 * np.pi, 40)) * 0.6
    r[:, 1, 0] += burst
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    return Clip(clip.skeleton, clip.fps, r, clip.translations, metadata=clip.metadata)


@pytest.mark.parametrize("method", ["uniform", "saliency", "decimate"])
def test_same_count_lower_mean_no_higher_max(method: str) -> None:
    clip = _burst_clip()
    keys, _, _ = select(clip, method, ratio=0.05)
    ref = Reference(clip)
    better = refine_keys(ref, keys)
    assert better.size == keys.size and better[0] == 0 and better[-1] == 299
    assert np.all(np.diff(better) > 0)
    before = reconstruction_errors(clip.keyframed(keys), ref)
    after = reconstruction_errors(clip.keyframed(better), ref)
    assert after.mean() <= before.mean()
    assert after.max() <= before.max() + 1e-12


def test_refine_with_a_builder_optimises_its_playback() -> None:
    clip = _burst_clip()
    keys, _, _ = select(clip, "uniform", ratio=0.04)
    ref = Reference(clip)
    refined = refine_keys(ref, keys, build=fit_cubic)
    assert refined.size == keys.size
    assert (reconstruction_errors(fit_cubic(clip, refined), ref).mean()
            <= reconstruction_errors(fit_cubic(clip, keys), ref).mean())


def test_tiny_key_sets_are_returned_as_is() -> None:
    clip = make_clip(frames=20)
    np.testing.assert_array_equal(refine_keys(Reference(clip), np.array([0, 19])), [0, 19])
    every = np.arange(20)
    np.testing.assert_array_equal(refine_keys(Reference(clip), every), every)


@pytest.mark.realdata
def test_compress_option_refine_on_a_walk(shared_data) -> None:
    clip = conversion.read(shared_data / "bvh" / "02_01.bvh")
    plain, s0 = mc.compress(clip, ratio=0.04, fit=True)
    moved, s1 = mc.compress(clip, ratio=0.04, fit=True, refine="yes")
    assert moved.num_keys == plain.num_keys and s1.mean_error <= s0.mean_error
    assert s1.max_error <= s0.max_error * (1 + MAX_RISE)  # a budget has no bound: only the rise
    assert moved.metadata["compress:params"]["refine"] is True


def test_the_max_may_rise_by_max_rise_and_never_past_the_bound() -> None:
    clip = _burst_clip()
    keys, _, _ = select(clip, "uniform", ratio=0.05)
    ref = Reference(clip)

    def errors(k: np.ndarray) -> np.ndarray:
        return reconstruction_errors(clip.keyframed(k), ref)

    start = errors(keys)
    loose = errors(refine_keys(ref, keys, max_rise=1.0))
    # The rise is used on this clip (the start's max alone blocks those swaps), and bounded by it.
    assert start.max() < loose.max() <= 2.0 * start.max()
    assert loose.mean() <= errors(refine_keys(ref, keys)).mean() <= start.mean()
    bound = 0.5 * (start.max() + loose.max())
    held = errors(refine_keys(ref, keys, max_rise=1.0, bound=bound))
    assert held.max() <= bound and held.mean() <= start.mean()
    # A bound far above holds nothing back: max_rise alone limits the rise (this clip's first kept
    # swap wants 6%, so 5% keeps the start's max, where a rise up to the bound would not).
    small = errors(refine_keys(ref, keys, max_rise=0.05, bound=10.0 * start.max()))
    assert small.max() <= 1.05 * start.max()
    # A bound the start is already past allows no rise at all.
    past = errors(refine_keys(ref, keys, max_rise=1.0, bound=0.5 * start.max()))
    assert past.max() <= start.max() + 1e-12 and past.mean() <= start.mean()


@pytest.mark.realdata
def test_refine_under_the_error_cap_moves_05_06s_keys(shared_data) -> None:
    # The steps within the cap are left to it, so 05_06's worst joint sits beside one: each swap tried
    # lowered the mean by 2-22% and raised that max (the least by 0.08%), and no rise refused them all.
    clip = conversion.read(shared_data / "bvh" / "05_06.bvh")
    plain, s0 = mc.compress(clip)
    moved, s1 = mc.compress(clip, refine=True)
    assert moved.num_keys == plain.num_keys and not np.array_equal(moved.keys, plain.keys)
    assert s1.mean_error < 0.9 * s0.mean_error
    assert s1.max_error <= s0.max_error * (1 + MAX_RISE) and s1.max_error_pct <= 15.0  # the error cap


def test_refine_holds_a_tolerance() -> None:
    clip = make_clip(frames=600, fps=120, seed=3)
    kclip, stats = mc.compress(clip, tolerance="3%", refine=True, fit=False)
    assert stats.max_error_pct <= 3.0
