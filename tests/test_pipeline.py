"""The compression pipeline: settings checked once, the original's forward kinematics run once, stages in order."""

from __future__ import annotations

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.compression import pipeline
from mocapcompress.compression.settings import CompressionSettings, Tolerance
from mocapcompress.testing import make_clip, make_skeleton

MODES = [
    ("saliency", {}),
    ("saliency", {"ratio": 0.1}),
    ("saliency", {"num_keys": 12}),
    ("saliency", {"tolerance": "1%"}),
    ("saliency", {"fit": True}),
    ("saliency", {"refine": True}),
    ("saliency", {"interpolation": "cubic"}),
    ("saliency", {"contacts": True}),
    ("saliency", {"steps": False, "error_cap": "off"}),  # no stage needs the original's positions
    ("saliency", {"tolerance": "0.5%", "fit": True, "contacts": True}),
    ("saliency", {"tolerance": "1%", "interpolation": "cubic", "contacts": True, "refine": True}),
    ("uniform", {"ratio": 0.2}),
    ("decimate", {}),
    ("decimate", {"ratio": 0.05}),
    ("curve-simplify", {"tolerance": "0.5%"}),
    ("none", {}),
]


def _count_fk_frames_of(clip, monkeypatch):
    """Patch the forward-kinematics kernels to count the frames of ``clip``'s own arrays they process."""
    seen = {"frames": 0}
    for name in ("_unscaled", "_scaled"):
        kernel = getattr(kinematics, name)

        def counting(parents, rotations, *rest, _kernel=kernel, **options):
            if np.may_share_memory(rotations, clip.rotations):
                seen["frames"] += rotations.shape[0]
            return _kernel(parents, rotations, *rest, **options)

        monkeypatch.setattr(kinematics, name, counting)
    return seen


@pytest.mark.parametrize("scaled", [False, True], ids=["trs", "scaled"])
@pytest.mark.parametrize("method,options", MODES, ids=lambda v: v if isinstance(v, str) else ",".join(v) or "-")
def test_forward_kinematics_of_the_original_runs_once_per_compress(method, options, scaled, monkeypatch):
    clip = make_clip(frames=9000 if method == "saliency" and not options else 700, fps=120, seed=3)
    if scaled:  # the scaled kernel is a separate code path
        clip = mc.Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations,
                       np.full(clip.translations.shape, 1.0), metadata=clip.metadata)
    seen = _count_fk_frames_of(clip, monkeypatch)
    kclip, stats = mc.compress(clip, method, **options)
    assert seen["frames"] == clip.num_frames, f"{seen['frames'] / clip.num_frames:.2f} passes"
    assert stats.num_keys == kclip.num_keys


def test_the_error_estimate_is_the_mean_error_and_the_same_measured_or_not():
    from mocapcompress.metrics import PROBE_FRAMES
    from mocapcompress.model import MEAN_ERROR_ESTIMATE

    short = make_clip(frames=PROBE_FRAMES, fps=120, seed=5)  # every frame probed: the exact mean
    kclip, stats = mc.compress(short)
    assert kclip.metadata[MEAN_ERROR_ESTIMATE] * 100 == pytest.approx(stats.mean_error_pct, rel=1e-9)
    long = make_clip(frames=20 * PROBE_FRAMES, fps=120, seed=5)
    for options in ({}, {"steps": False, "error_cap": "off"}, {"ratio": 0.01}):
        kclip, stats = mc.compress(long, **options)
        unmeasured, _ = mc.compress(long, measure=False, **options)
        estimate = kclip.metadata[MEAN_ERROR_ESTIMATE]
        assert unmeasured.metadata[MEAN_ERROR_ESTIMATE] == estimate  # a file does not depend on --stats
        assert estimate * 100 == pytest.approx(stats.mean_error_pct, rel=0.1), options
    exact, _ = mc.compress(long, "none")
    assert exact.metadata[MEAN_ERROR_ESTIMATE] < 1e-9


def test_the_probe_runs_forward_kinematics_only_at_its_frames(monkeypatch):
    from mocapcompress.metrics import PROBE_FRAMES, ErrorProbe, Reference

    clip = make_clip(frames=10 * PROBE_FRAMES, fps=120, seed=2)
    frames = []
    for name in ("_unscaled", "_scaled"):
        kernel = getattr(kinematics, name)

        def counting(parents, rotations, *rest, _kernel=kernel, **options):
            frames.append(rotations.shape[0])
            return _kernel(parents, rotations, *rest, **options)

        monkeypatch.setattr(kinematics, name, counting)
    reference = Reference(clip)
    probe = ErrorProbe.of(reference)
    assert "positions" not in reference.__dict__
    assert probe.frames.size == PROBE_FRAMES and probe.frames[0] == 0 and probe.frames[-1] == clip.num_frames - 1
    assert sum(frames) == PROBE_FRAMES  # its frames only: the first of them gives the body height
    np.testing.assert_allclose(probe.truth, kinematics.world_positions(clip)[probe.frames], rtol=0, atol=1e-12)
    assert probe.body_height == reference.body_height


def test_a_long_clip_is_one_pass_in_chunks(monkeypatch):
    clip = make_clip(frames=3 * kinematics.CHUNK + 5, fps=120, skeleton=make_skeleton(chain=2, branches=2))
    seen = _count_fk_frames_of(clip, monkeypatch)
    calls = []
    kernel = kinematics._unscaled

    def block_of(parents, rotations, translations, **options):
        calls.append(len(rotations))
        return kernel(parents, rotations, translations, **options)

    monkeypatch.setattr(kinematics, "_unscaled", block_of)
    mc.compress(clip, ratio=0.01)
    assert seen["frames"] == clip.num_frames
    assert max(calls) <= kinematics.CHUNK  # no block of forward kinematics is longer than a chunk


def test_settings_from_keywords_and_settings_object_compress_the_same():
    clip = make_clip(frames=240, fps=60, seed=5)
    settings = CompressionSettings.from_options("saliency", {"tolerance": "1%", "fit": "true", "sigma": "0.04"})
    assert settings.fit is True and settings.method_options["sigma"] == 0.04
    assert settings.tolerance == Tolerance(1.0, "%", "1%")
    a, sa = mc.compress(clip, settings)
    b, sb = mc.compress(clip, "saliency", tolerance="1%", fit=True, sigma=0.04)
    np.testing.assert_array_equal(a.keys, b.keys)
    assert sa == sb
    assert a.metadata["compress:params"] == {**settings.method_options, "tolerance": "1%"}  # fit=true: the default


@pytest.mark.parametrize("options,message", [
    ({"ratio": 0.5, "num_keys": 3}, "give only one of ratio, num_keys, tolerance"),
    ({"ratio": "half"}, "ratio 'half' must be a number"),
    ({"ratio": 2}, r"ratio must be in \(0, 1\]"),
    ({"num_keys": "many"}, "num_keys 'many' must be an integer"),
    ({"num_keys": 2.5}, "num_keys 2.5 must be an integer"),
    ({"tolerance": "1 inch"}, "must look like 1cm, 5mm, 0.5%"),
    ({"tolerance": -1.0}, "must be a non-negative number"),
    ({"fit": "maybe"}, "fit='maybe' must be true or false"),
    ({"interpolation": "bezier"}, "interpolation must be linear or cubic"),
    ({"slide_tolerance": "lots"}, "slide_tolerance 'lots' must look like"),
    ({"sigmaa": 0.1}, "unknown option sigmaa"),
    ({"sigma": "wide"}, "option sigma='wide' must be float"),
])
def test_every_value_is_checked_when_the_settings_are_built(options, message):
    with pytest.raises(mc.OptionError, match=message):
        CompressionSettings.from_options("saliency", options)


def test_a_bad_option_fails_before_the_input_is_read(tmp_path):
    missing = tmp_path / "absent.bvh"  # would be 'no such file' if it were read first
    with pytest.raises(mc.OptionError, match="give only one"):
        mc.convert(missing, tmp_path / "out.glb", ratio=0.1, tolerance="1%")


def test_settings_and_extra_options_together_are_refused():
    with pytest.raises(TypeError, match="beside a CompressionSettings"):
        mc.compress(make_clip(frames=20), CompressionSettings(), ratio=0.5)


def test_a_metric_tolerance_needs_a_known_unit():
    clip = make_clip(frames=60).with_metadata(unit=None)
    with pytest.raises(mc.OptionError, match="unit is unknown"):
        mc.compress(clip, tolerance="1cm")


def test_a_stage_is_one_function_and_one_line(monkeypatch):
    clip = make_clip(frames=200, fps=60, seed=1)
    plain, _ = mc.compress(clip)
    assert 100 not in plain.keys

    def key_frame_100(work, keys):
        return np.union1d(keys, [100])

    monkeypatch.setattr(pipeline, "STAGES", (*pipeline.STAGES, key_frame_100))
    kclip, stats = mc.compress(clip)
    assert 100 in kclip.keys and stats.num_keys == plain.num_keys + 1


def test_a_metric_tolerance_on_a_guessed_unit_warns_once_and_uses_it():
    clip = make_clip(frames=120, seed=3).with_metadata(unit=0.01, **{"unit:source": "guess", "unit:how": "by test"})
    with pytest.warns(UserWarning, match=r"guessed unit \(by test\).*-o unit=") as caught:
        guessed, _ = mc.compress(clip, tolerance="1cm")
    assert len([w for w in caught if "guessed unit" in str(w.message)]) == 1
    # The guess is used, exactly as a declared unit would be: 1 cm at 0.01 m per unit is 1 scene unit.
    declared, _ = mc.compress(clip.with_metadata(**{"unit:source": "user"}), tolerance="1cm")
    assert np.array_equal(guessed.keys, declared.keys)
    assert np.array_equal(declared.keys, mc.compress(clip, tolerance=1.0)[0].keys)
