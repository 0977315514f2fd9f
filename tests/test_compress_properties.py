"""Hypothesis properties of every compressor and of the host's budget and error modes."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mocapcompress as mc
from mocapcompress import rotations as rot
from mocapcompress.metrics import error_report
from mocapcompress.model import Clip
from mocapcompress.testing import make_clip, make_skeleton

METHODS = ["saliency", "uniform", "curve-simplify", "decimate", "none"]
SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def clips(draw, min_frames: int = 1, max_frames: int = 160) -> Clip:
    """Smooth synthetic clips, or jittery random walks (capture noise, sudden turns)."""
    frames = draw(st.integers(min_frames, max_frames))
    fps = draw(st.sampled_from([24.0, 30.0, 60.0, 120.0]))
    seed = draw(st.integers(0, 2**16))
    sk = make_skeleton(chain=draw(st.integers(1, 3)), branches=draw(st.integers(1, 2)))
    if draw(st.booleans()):
        return make_clip(frames=frames, fps=fps, seed=seed, skeleton=sk)
    rng = np.random.default_rng(seed)
    J = sk.num_joints
    angles = np.cumsum(rng.normal(0, draw(st.sampled_from([0.5, 5.0, 40.0])), size=(frames, J, 3)), axis=0)
    angles[:, sk.is_end] = 0.0
    translations = np.broadcast_to(sk.offsets, (frames, J, 3)).copy()
    translations[:, 0] = np.cumsum(rng.normal(0, 0.05, size=(frames, 3)), axis=0)
    unit = draw(st.sampled_from([None, 0.01, 1.0]))
    return Clip(sk, fps, rot.from_euler(angles, "ZYX"), translations, metadata={} if unit is None else {"unit": unit})


def _snapshot(clip: Clip) -> tuple[np.ndarray, np.ndarray, dict]:
    return clip.rotations.copy(), clip.translations.copy(), dict(clip.metadata)


@SETTINGS
@given(clip=clips(), method=st.sampled_from(METHODS))
def test_keys_span_the_clip_strictly_increasing(clip, method):
    kclip, stats = mc.compress(clip, method, fit=False)  # the key values checked below are the original poses
    keys = kclip.keys
    assert keys[0] == 0 and keys[-1] == clip.num_frames - 1
    assert np.all(np.diff(keys) > 0)
    assert stats.num_keys == keys.size
    # Key values are the original poses at the key frames.
    np.testing.assert_array_equal(kclip.translations, clip.translations[keys])
    np.testing.assert_allclose(np.abs(np.sum(kclip.rotations * clip.rotations[keys], axis=-1)), 1.0, atol=1e-12)


@SETTINGS
@given(clip=clips(), method=st.sampled_from(METHODS), ratio=st.floats(0.01, 1.0))
def test_input_unchanged_and_deterministic(clip, method, ratio):
    before = _snapshot(clip)
    first, _ = mc.compress(clip, method)
    again, _ = mc.compress(clip, method)
    budget, _ = mc.compress(clip, method, ratio=ratio)
    budget_again, _ = mc.compress(clip, method, ratio=ratio)
    after = _snapshot(clip)
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_array_equal(before[1], after[1])
    assert before[2] == after[2]
    assert first.keys.tolist() == again.keys.tolist()
    assert budget.keys.tolist() == budget_again.keys.tolist()


@SETTINGS
@given(clip=clips(min_frames=2), method=st.sampled_from(METHODS), ratio=st.floats(0.001, 1.0))
def test_ratio_gives_exactly_the_asked_count(clip, method, ratio):
    kclip, stats = mc.compress(clip, method, ratio=ratio)
    want = max(2, round(ratio * clip.num_frames))
    assert kclip.num_keys == want
    assert kclip.keys[0] == 0 and kclip.keys[-1] == clip.num_frames - 1
    assert np.all(np.diff(kclip.keys) > 0)
    assert kclip.metadata["compress:params"]["ratio"] == ratio


@SETTINGS
@given(clip=clips(), method=st.sampled_from(METHODS), pct=st.floats(0.0, 5.0))
def test_tolerance_is_honoured_at_every_frame(clip, method, pct):
    kclip, stats = mc.compress(clip, method, tolerance=f"{pct}%")
    bound = pct / 100.0 * stats.body_height
    err = error_report(clip, kclip).position
    assert err.max() <= bound * (1 + 1e-9) + 1e-12
    # Never fewer keys than the method's own choice: tolerance only adds.
    own, _ = mc.compress(clip, method)
    assert set(own.keys.tolist()) <= set(kclip.keys.tolist())


def test_single_frame_clip():
    clip = make_clip(frames=1)
    for method in METHODS:
        assert mc.compress(clip, method)[0].keys.tolist() == [0]
        assert mc.compress(clip, method, ratio=0.5)[0].keys.tolist() == [0]
        assert mc.compress(clip, method, tolerance="1cm")[0].keys.tolist() == [0]
