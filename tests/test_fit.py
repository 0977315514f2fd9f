"""Optimised key values (compress/fit.py): least squares on the interpolated curves."""

from __future__ import annotations

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import rotations as rot
from mocapcompress.compression.fit import fit_linear, linear_basis, quat_exp, quat_log
from mocapcompress.metrics import measure
from mocapcompress.model import Clip
from mocapcompress.testing import make_clip


def _mse(clip: Clip, kclip) -> float:
    recon = kclip.sample()
    return float(np.mean((recon.translations - clip.translations) ** 2))


def test_basis_rows_are_the_hat_functions() -> None:
    keys = np.array([0, 4, 10])
    B = linear_basis(keys, 11).toarray()
    np.testing.assert_allclose(B.sum(axis=1), 1.0)
    np.testing.assert_allclose(B[2], [0.5, 0.5, 0.0])
    np.testing.assert_allclose(B[7], [0.0, 0.5, 0.5])
    np.testing.assert_allclose(B[keys], np.eye(3))


def test_log_exp_invert_each_other() -> None:
    rng = np.random.default_rng(1)
    r = rng.normal(size=(50, 3))
    r *= rng.uniform(0, 3.1, size=(50, 1)) / np.linalg.norm(r, axis=1, keepdims=True)  # angles below pi
    np.testing.assert_allclose(quat_log(quat_exp(r)), r, atol=1e-12)
    np.testing.assert_allclose(quat_log(quat_exp(np.zeros((1, 3)))), 0.0)


def test_translations_are_the_least_squares_optimum() -> None:
    clip = make_clip(frames=80, fps=30)
    keys = np.array([0, 13, 30, 51, 79])
    fitted = fit_linear(clip, keys)
    # The normal equations' solution beats the originals and any perturbation of it.
    base = _mse(clip, fitted)
    assert base < _mse(clip, clip.keyframed(keys))
    rng = np.random.default_rng(0)
    for _ in range(5):
        tr = np.array(fitted.translations)
        tr[:, 0] += rng.normal(scale=1e-3, size=(5, 3))
        moved = fitted.__class__(clip.skeleton, clip.fps, 80, keys, fitted.rotations, tr)
        assert _mse(clip, moved) > base


def test_rotations_stay_unit_continuous_and_improve() -> None:
    clip = make_clip(frames=120, fps=30)
    keys = np.array([0, 20, 41, 60, 85, 119])
    fitted = fit_linear(clip, keys)
    np.testing.assert_allclose(np.linalg.norm(fitted.rotations, axis=-1), 1.0, atol=1e-12)
    assert np.all(np.sum(fitted.rotations[1:] * fitted.rotations[:-1], axis=-1) > 0)
    plain = measure(clip, clip.keyframed(keys), "plain")
    best = measure(clip, fitted, "fit")
    assert best.mean_error < 0.95 * plain.mean_error
    assert best.mean_angle_error_deg < plain.mean_angle_error_deg
    # Gauss-Newton minimises the squared rotation angle: its steps lower that over the component fit.
    def sq_angle(k):
        return float(np.mean(rot.angle_between(clip.rotations, k.sample().rotations) ** 2))

    assert sq_angle(fitted) <= sq_angle(fit_linear(clip, keys, steps=0))
    fine = make_clip(frames=240, fps=120)
    fkeys = np.arange(0, 240, 12)
    fkeys[-1] = 239
    clip = fine
    assert sq_angle(fit_linear(fine, fkeys)) < sq_angle(fit_linear(fine, fkeys, steps=0))


def test_every_frame_a_key_reproduces_the_clip() -> None:
    clip = make_clip(frames=30)
    fitted = fit_linear(clip, np.arange(30))
    np.testing.assert_allclose(fitted.rotations, clip.rotations, atol=1e-9)
    np.testing.assert_allclose(fitted.translations, clip.translations, atol=1e-9)


def test_still_channels_stay_exact_and_scales_fit() -> None:
    clip = make_clip(frames=60)
    scales = np.ones((60, clip.num_joints, 3))
    scales[:, 2] = (1 + 0.3 * np.sin(np.linspace(0, 4, 60)))[:, None]
    clip = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations, scales, clip.metadata)
    keys = np.array([0, 20, 40, 59])
    fitted = fit_linear(clip, keys)
    end = int(np.flatnonzero(clip.skeleton.is_end)[0])
    np.testing.assert_array_equal(fitted.rotations[:, end], clip.rotations[keys, end])
    np.testing.assert_array_equal(fitted.scales[:, 0], 1.0)
    plain = np.mean((clip.keyframed(keys).sample().scales - scales) ** 2)
    assert np.mean((fitted.sample().scales - scales) ** 2) < plain


def test_compress_option_fit_is_recorded_and_helps() -> None:
    clip = make_clip(frames=200, fps=60)
    plain, s0 = mc.compress(clip, ratio=0.05, fit="false")
    fitted, s1 = mc.compress(clip, ratio=0.05)  # fitted values are the default
    np.testing.assert_array_equal(plain.keys, fitted.keys)
    assert plain.metadata["compress:params"]["fit"] is False  # a non-default choice is recorded
    assert "fit" not in fitted.metadata["compress:params"]
    assert s1.mean_error < s0.mean_error


def test_bad_flag_is_an_option_error() -> None:
    from mocapcompress.errors import OptionError

    with pytest.raises(OptionError, match="fit=.maybe. must be true or false"):
        mc.compress(make_clip(frames=20), ratio=0.2, fit="maybe")
    with pytest.raises(OptionError, match="interpolation"):
        mc.compress(make_clip(frames=20), ratio=0.2, interpolation="bezier")


def test_long_clips_take_one_gauss_newton_step(monkeypatch: pytest.MonkeyPatch) -> None:
    from mocapcompress.compression import fit

    clip = make_clip(frames=300, fps=60)
    keys = np.r_[0:290:23, 299]
    three = fit_linear(clip, keys)
    assert np.array_equal(three.rotations, fit_linear(clip, keys, steps=3).rotations)
    monkeypatch.setattr(fit, "LONG_CLIP_FRAMES", 299)  # 300 frames is now a long clip
    assert np.array_equal(fit_linear(clip, keys).rotations, fit_linear(clip, keys, steps=1).rotations)
    assert np.array_equal(fit_linear(clip, keys, steps=3).rotations, three.rotations)


def test_a_fit_of_some_joints_is_their_part_of_the_fit_of_all() -> None:
    # Joints are fitted independently (in groups, the finished ones dropped): same bits either way.
    from mocapcompress.compression import fit

    clip = make_clip(frames=400, fps=60)
    keys = np.r_[0:400:17, 399]
    B = fit._Hats(keys, clip.num_frames)
    every = fit._fit_rotations(clip, keys, B, 3)
    some = np.zeros(clip.num_joints, bool)
    some[[1, 4]] = True
    part = fit._fit_rotations(clip, keys, fit._Hats(keys, clip.num_frames), 3, moving=some)
    assert np.array_equal(part[:, some], every[:, some])
    one = np.zeros(clip.num_joints, bool)
    one[2] = True
    alone = fit._fit_rotations(clip, keys, fit._Hats(keys, clip.num_frames), 3, moving=one)
    assert np.array_equal(alone[:, one], every[:, one])
