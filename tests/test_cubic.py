"""Cubic Hermite keys: KeyframedClip playback (glTF CUBICSPLINE), the tangent fit, and the writers."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion
from mocapcompress import rotations as rot
from mocapcompress.compression.cubic import fit_cubic, hermite_design
from mocapcompress.compression.fit import fit_linear
from mocapcompress.metrics import measure
from mocapcompress.model import Clip, KeyframedClip, Skeleton
from mocapcompress.testing import make_clip


def _two_joint(frames: int = 31, fps: float = 30.0) -> Clip:
    sk = Skeleton(["root", "arm"], [-1, 0], [[0, 0, 0], [0, 1, 0]])
    t = np.arange(frames) / fps
    tr = np.zeros((frames, 2, 3))
    tr[:, 1] = [0, 1, 0]
    tr[:, 0, 0] = 0.5 * t**3 - t**2 + 0.25 * t + 1.0  # a cubic polynomial: representable exactly
    angles = np.zeros((frames, 2, 3))
    angles[:, 1, 0] = 40 * np.sin(2 * t)
    return Clip(sk, fps, rot.from_euler(angles, "ZYX"), tr, metadata={"unit": 1.0})


def test_sample_is_the_gltf_cubicspline_formula() -> None:
    clip = _two_joint()
    rng = np.random.default_rng(3)
    keys = np.array([0, 12, 30])
    r_tan = rng.normal(size=(2, 3, 2, 4))
    t_tan = rng.normal(size=(2, 3, 2, 3))
    kc = KeyframedClip(clip.skeleton, clip.fps, 31, keys, clip.rotations[keys], clip.translations[keys],
                       interpolation="cubic", rotation_tangents=r_tan, translation_tangents=t_tan)
    f = 20.0  # segment 1: keys 12..30, d = 18 frames = 0.6 s
    s, d = (f - 12) / 18, 18 / 30
    h = [2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2]
    p = h[0] * kc.translations[1] + h[1] * d * t_tan[1, 1] + h[2] * kc.translations[2] + h[3] * d * t_tan[0, 2]
    q = h[0] * kc.rotations[1] + h[1] * d * r_tan[1, 1] + h[2] * kc.rotations[2] + h[3] * d * r_tan[0, 2]
    out = kc.sample([f])
    np.testing.assert_allclose(out.translations[0], p, atol=1e-12)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    sign = np.sign(np.sum(q * out.rotations[0], axis=-1, keepdims=True))
    np.testing.assert_allclose(out.rotations[0], q * sign, atol=1e-12)
    # At keys the values come back.
    np.testing.assert_allclose(kc.sample(keys.astype(float)).translations, kc.translations, atol=1e-12)


def test_cubic_keys_are_stored_as_given_and_sampled_by_the_gltf_formula() -> None:
    """A key with a flipped sign stays flipped: CUBICSPLINE interpolates the stored components."""
    clip = _two_joint()
    keys = np.array([0, 15, 30])
    kc = fit_cubic(clip, keys)
    flipped = np.array(kc.rotations)
    flipped[1] *= -1
    tan = np.array(kc.rotation_tangents)
    tan[:, 1] *= -1
    again = KeyframedClip(kc.skeleton, kc.fps, 31, keys, flipped, kc.translations, interpolation="cubic",
                          rotation_tangents=tan, translation_tangents=kc.translation_tangents)
    np.testing.assert_array_equal(again.rotations, flipped)
    # glTF 2.0, Appendix C: p(s) = (2s^3 - 3s^2 + 1) v_k + td (s^3 - 2s^2 + s) b_k
    #                              + (-2s^3 + 3s^2) v_k+1 + td (s^3 - s^2) a_k+1, then normalised
    f = 18.0  # (at u = 0.5 a flipped still joint would pass through zero, as in any glTF player)
    td = (keys[2] - keys[1]) / kc.fps
    u = (f - keys[1]) / (keys[2] - keys[1])
    p = ((2 * u**3 - 3 * u**2 + 1) * flipped[1] + td * (u**3 - 2 * u**2 + u) * tan[1, 1]
         + (-2 * u**3 + 3 * u**2) * flipped[2] + td * (u**3 - u**2) * tan[0, 2])
    expected = p / np.linalg.norm(p, axis=-1, keepdims=True)
    got = again.sample([f]).rotations[0]
    np.testing.assert_allclose(np.abs(np.sum(got * expected, axis=-1)), 1.0, atol=1e-12)


def test_tangents_need_cubic_and_shapes_are_checked() -> None:
    clip = _two_joint()
    with pytest.raises(ValueError, match="only meaningful"):
        KeyframedClip(clip.skeleton, 30, 31, [0, 30], clip.rotations[[0, 30]], clip.translations[[0, 30]],
                      rotation_tangents=np.zeros((2, 2, 2, 4)))
    with pytest.raises(ValueError, match="rotation_tangents must have shape"):
        KeyframedClip(clip.skeleton, 30, 31, [0, 30], clip.rotations[[0, 30]], clip.translations[[0, 30]],
                      interpolation="cubic", rotation_tangents=np.zeros((2, 3, 2, 4)))


def test_design_matrix_reproduces_a_cubic_exactly() -> None:
    clip = _two_joint()
    kc = fit_cubic(clip, np.array([0, 30]))
    np.testing.assert_allclose(kc.sample().translations, clip.translations, atol=1e-9)
    A = hermite_design(np.array([0, 10, 30]), 31)
    assert A.shape == (31, 9) and A.getnnz(axis=1).max() <= 4


def test_cubic_beats_linear_and_keeps_unit_keys() -> None:
    clip = make_clip(frames=240, fps=60)
    keys = np.r_[np.arange(0, 240, 20), 239]
    lin = measure(clip, fit_linear(clip, keys), "lin")
    kc = fit_cubic(clip, keys)
    cub = measure(clip, kc, "cubic")
    assert cub.mean_error < 0.5 * lin.mean_error
    np.testing.assert_allclose(np.linalg.norm(kc.rotations, axis=-1), 1.0, atol=1e-12)
    tangents_only = fit_cubic(clip, keys, fit_values=False)
    np.testing.assert_array_equal(tangents_only.translations, clip.translations[keys])
    assert measure(clip, tangents_only, "t").mean_error < lin.mean_error


def test_compress_interpolation_cubic() -> None:
    clip = make_clip(frames=200, fps=60)
    kc, stats = mc.compress(clip, ratio=0.05, interpolation="cubic", fit="true")
    assert kc.interpolation == "cubic" and kc.metadata["compress:params"]["interpolation"] == "cubic"
    _, plain = mc.compress(clip, ratio=0.05)
    assert stats.mean_error < plain.mean_error


def test_gltf_writes_cubicspline_and_reads_back(tmp_path: Path) -> None:
    import json

    clip = make_clip(frames=90)
    kc = fit_cubic(clip, np.array([0, 10, 11, 40, 89]))
    out = tmp_path / "c.gltf"
    conversion.write(out, kc)
    doc = json.loads(out.read_text())
    samplers = doc["animations"][0]["samplers"]
    assert {s["interpolation"] for s in samplers} == {"CUBICSPLINE"}
    assert {doc["accessors"][s["output"]]["count"] for s in samplers} == {15}
    back = conversion.read(out, sparse=False)  # the reader evaluates CUBICSPLINE itself, in metres
    ref = kc.sample()
    assert back.metadata["unit"] == 1.0
    np.testing.assert_allclose(back.translations, ref.translations * kc.metadata["unit"], atol=1e-6)
    sign = np.sign(np.sum(back.rotations * ref.rotations, axis=-1, keepdims=True))
    np.testing.assert_allclose(back.rotations * sign, ref.rotations, atol=1e-5)


def test_usd_densifies_cubic_with_a_warning(tmp_path: Path) -> None:
    pytest.importorskip("pxr")
    clip = make_clip(frames=40)
    kc = fit_cubic(clip, np.array([0, 13, 39]))
    out = tmp_path / "c.usda"
    with pytest.warns(UserWarning, match="written as every frame"):
        conversion.write(out, kc)
    back = conversion.read(out)
    dense = back.sample() if isinstance(back, KeyframedClip) else back
    assert dense.num_frames == 40
    ref = kc.sample()
    sign = np.sign(np.sum(dense.rotations * ref.rotations, axis=-1, keepdims=True))
    np.testing.assert_allclose(dense.rotations * sign, ref.rotations, atol=1e-5)


def test_bvh_densifies_cubic(tmp_path: Path) -> None:
    clip = make_clip(frames=40)
    kc = fit_cubic(clip, np.array([0, 13, 39]))
    out = tmp_path / "c.bvh"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        conversion.write(out, kc)
    assert "Frames: 40" in out.read_text()
    assert not any(p.name != "c.bvh" for p in tmp_path.iterdir())  # no sidecar: every frame is written
    back = conversion.read(out)
    dense = back.sample() if isinstance(back, KeyframedClip) else back
    ref = kc.sample()
    sign = np.sign(np.sum(dense.rotations * ref.rotations, axis=-1, keepdims=True))
    np.testing.assert_allclose(dense.rotations * sign, ref.rotations, atol=1e-4)


@pytest.mark.parametrize("opts", [{"fit": True}, {"interpolation": "cubic"}, {"fit": True, "interpolation": "cubic"}])
def test_tolerance_holds_for_fitted_playback(opts: dict) -> None:
    clip = make_clip(frames=300, fps=60)
    plain, s0 = mc.compress(clip, tolerance="0.5%")
    kc, s1 = mc.compress(clip, tolerance="0.5%", **opts)
    assert s1.max_error_pct <= 0.5 and s0.max_error_pct <= 0.5
    assert kc.num_keys <= plain.num_keys
    if opts.get("interpolation") == "cubic":
        assert kc.num_keys < 0.5 * plain.num_keys  # smooth curves: cubic needs far fewer keys


def test_hold_tolerance_adds_keys_until_the_bound_holds() -> None:
    from mocapcompress.compression.refine import hold_tolerance
    from mocapcompress.metrics import Reference, reconstruction_errors

    clip = make_clip(frames=200, fps=60)
    ref = Reference(clip)
    keys = np.array([0, 100, 199])
    bound = 0.02
    held = hold_tolerance(ref, keys, fit_linear, bound)
    assert set(keys) <= set(held) and held.size > keys.size
    assert reconstruction_errors(fit_linear(clip, held), ref).max() <= bound


def test_constant_channels_stay_constant_and_unanimated_in_gltf(tmp_path) -> None:
    """A bone's fixed offset gets exact values and zero tangents, so no cubic channel is stored for it."""
    import json
    import struct

    import mocapcompress as mc
    from mocapcompress.testing import make_clip

    clip = make_clip(frames=90)  # only the root translates; every other offset is fixed
    kclip, _ = mc.compress(clip, "uniform", ratio=0.1, fit=True, interpolation="cubic")
    moving = np.nonzero(np.ptp(clip.translations, axis=0).max(axis=-1) > 0)[0].tolist()
    assert moving == [0]
    assert np.all(kclip.translation_tangents[:, :, 1:] == 0.0)
    assert np.all(kclip.translations[:, 1:] == clip.translations[0, 1:])
    out = tmp_path / "c.glb"
    mc.write(out, kclip)
    raw = out.read_bytes()
    doc = json.loads(raw[20 : 20 + struct.unpack("<I", raw[12:16])[0]])
    translated = [ch for ch in doc["animations"][0]["channels"] if ch["target"]["path"] == "translation"]
    assert len(translated) == 1
