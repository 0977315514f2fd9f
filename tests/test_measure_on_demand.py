"""Issue 18, "measure only when asked": the error report runs for --stats, --report, a tolerance or
contacts and batch's summary, once; a default conversion records what it knows without measuring."""

from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress import conversion, metrics
from mocapcompress.cli import main
from mocapcompress.testing import make_clip


@pytest.fixture
def src(tmp_path: Path) -> Path:
    path = tmp_path / "walk.bvh"
    conversion.write(path, make_clip(frames=120, fps=30.0, seed=3))
    return path


def _no_measurement(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any error report from here on fails the test (measure() and the report under it)."""
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the conversion measured its compression")

    monkeypatch.setattr(metrics, "measure", refuse)
    monkeypatch.setattr(metrics, "error_report", refuse)


def _counting(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the calls of metrics.measure (each call's clip length), measuring as before."""
    calls: list[int] = []
    real: Callable[..., metrics.CompressionStats] = metrics.measure

    def counted(clip: mc.Clip, *args: Any, **kwargs: Any) -> metrics.CompressionStats:
        calls.append(clip.num_frames)
        return real(clip, *args, **kwargs)

    monkeypatch.setattr(metrics, "measure", counted)
    return calls


def _glb_extras(path: Path) -> dict[str, Any]:
    data = path.read_bytes()
    (n,) = struct.unpack_from("<I", data, 12)
    return dict(json.loads(data[20:20 + n])["asset"]["extras"])


def test_compress_without_measuring_gives_the_same_clip_and_no_stats(monkeypatch: pytest.MonkeyPatch) -> None:
    clip = make_clip(frames=90, seed=1)
    measured, stats = mc.compress(clip, ratio=0.1)
    _no_measurement(monkeypatch)
    kclip, none = mc.compress(clip, ratio=0.1, measure=False)
    assert none is None and stats.num_keys == kclip.num_keys == 9
    np.testing.assert_array_equal(kclip.keys, measured.keys)
    np.testing.assert_array_equal(kclip.rotations, measured.rotations)
    np.testing.assert_array_equal(kclip.translations, measured.translations)
    assert kclip.metadata == measured.metadata  # method and params are known without measuring


def test_a_default_convert_does_not_measure_and_records_method_params_and_keys(
        src: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _no_measurement(monkeypatch)
    bvh, glb = tmp_path / "out.bvh", tmp_path / "out.glb"
    done = conversion.convert(src, bvh)
    assert done.stats is None
    (w,) = done.written
    assert w.method == "saliency" and 2 <= w.num_keys < w.num_frames == 120 and w.fps == 30.0
    side = json.loads((tmp_path / "out.keys.json").read_text())
    assert side["stats"] is None and side["method"] == "saliency" and isinstance(side["params"], dict)
    assert len(side["keys"]) == w.num_keys and side["source_frames"] == 120
    back = conversion.read(bvh)
    assert isinstance(back, mc.KeyframedClip) and back.num_keys == w.num_keys
    assert back.metadata["compress:method"] == "saliency" and "compress:stats" not in back.metadata
    assert conversion.is_a_compression(back)  # a later convert keeps these keys

    conversion.convert(src, glb)
    extras = _glb_extras(glb)
    assert "compress:stats" not in extras and extras["compress:method"] == "saliency"
    assert extras["mocapcompress:clip"]["keys"] == w.num_keys and extras["mocapcompress:clip"]["num_frames"] == 120


def test_the_cli_default_convert_does_not_measure(src: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    _no_measurement(monkeypatch)
    assert main(["convert", str(src), str(tmp_path / "out.glb")]) == 0
    assert main(["convert", "-v", "--skip-rest-pose", str(src), str(tmp_path / "out.bvh")]) == 0
    err = capsys.readouterr().err
    # -v and the rest pose line say what is known without a measurement
    assert "compressed with saliency:" in err and "of 120 frames kept" in err and "rest pose" in err


def test_stats_json_measures_once_prints_and_embeds_the_stats(src: Path, tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    calls = _counting(monkeypatch)
    out = tmp_path / "out.glb"
    assert main(["convert", str(src), str(out), "--stats", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert calls == [120]  # the every-frame size reference beside it is not measured
    assert doc["max_error"] > 0 and doc["compressed"] is True
    stats = _glb_extras(out)["compress:stats"]
    assert stats["num_keys"] == doc["keys"] and doc["error_unit"] == "cm"
    assert 100 * stats["unit"] * stats["max_error"] == pytest.approx(doc["max_error"], rel=1e-3)  # 4 digits kept


def test_stats_text_prints_the_table_and_the_bvh_sidecar_records_it(src: Path, tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out.bvh"
    assert main(["convert", str(src), str(out), "--stats"]) == 0
    err = capsys.readouterr().err
    assert "max error" in err and "angle error" in err
    side = json.loads((tmp_path / "out.keys.json").read_text())
    assert side["stats"]["max_error"] > 0 and side["stats"]["num_keys"] == len(side["keys"])
    assert conversion.read(out).metadata["compress:stats"] == side["stats"]


def test_measure_true_returns_and_embeds_the_stats(src: Path, tmp_path: Path) -> None:
    done = conversion.convert(src, tmp_path / "out.bvh", measure=True)
    assert done.stats is not None and done.stats.num_keys == done.written[0].num_keys
    recorded = json.loads((tmp_path / "out.keys.json").read_text())["stats"]
    assert recorded["max_error"] == done.stats.max_error and "seconds" not in recorded


@pytest.mark.parametrize("options", [{"tolerance": "10%"}, {"contacts": "true"}])
def test_a_tolerance_or_contacts_conversion_measures_once_and_records_it(
        src: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, options: dict[str, str]) -> None:
    calls = _counting(monkeypatch)
    done = conversion.convert(src, tmp_path / "out.glb", **options)
    assert calls == [120]
    assert done.stats is not None and done.stats.num_keys < 120
    if "tolerance" in options:
        assert done.stats.max_error_pct <= 10.0 + 1e-9
    recorded = _glb_extras(tmp_path / "out.glb")["compress:stats"]
    assert recorded["num_keys"] == done.stats.num_keys
    assert recorded["max_error"] == pytest.approx(done.stats.max_error, rel=1e-3)  # 4 digits kept


def test_contacts_without_measure_still_checks_the_slide_but_returns_no_stats(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _counting(monkeypatch)
    kclip, stats = mc.compress(make_clip(frames=90, seed=2), contacts=True, measure=False)
    assert stats is None and calls == [90]  # the slide warning needs the measurement


def test_batch_keeps_its_per_file_summary(src: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = _counting(monkeypatch)
    (result,) = mc.batch([src], tmp_path / "out", to="bvh", jobs=1)
    assert result.status == "ok" and calls == [120]
    assert result.keys is not None and result.frames == 120
    assert result.max_error is not None and result.mean_error is not None and result.error_unit == "cm"


def test_a_report_measures_once_and_the_file_records_it(src: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("matplotlib")
    calls = _counting(monkeypatch)
    done = conversion.convert(src, tmp_path / "out.glb", report=tmp_path / "report.png")
    assert calls == [120] and (tmp_path / "report.png").stat().st_size > 0
    assert done.stats is not None
    assert _glb_extras(tmp_path / "out.glb")["compress:stats"]["num_keys"] == done.stats.num_keys
