"""The compression side of the CLI: convert --stats and bench."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import mocapcompress as mc
from mocapcompress.cli import main
from mocapcompress.testing import make_clip


@pytest.fixture
def two_clips(tmp_path: Path) -> list[Path]:
    paths = []
    for i, frames in enumerate((240, 180)):
        path = tmp_path / f"clip{i}.bvh"
        mc.write(path, make_clip(frames=frames, fps=120, seed=i))
        paths.append(path)
    return paths


def test_convert_prints_stats_on_stderr(two_clips, tmp_path, capsys):
    out = tmp_path / "out.bvh"
    code = main(["convert", str(two_clips[0]), str(out), "--ratio", "0.05", "--stats"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.out == ""
    assert "method       saliency" in captured.err
    assert "12 of 240 frames (5.00%)" in captured.err
    assert "max error" in captured.err and "% of height" in captured.err and "angle error" in captured.err
    # The size against the same output with every frame a key, not against the input's (another format's) bytes.
    assert "the same output takes with every frame a key" in captured.err and "of the input" not in captured.err


def test_convert_passes_saliency_options(two_clips, tmp_path, capsys):
    out = tmp_path / "out.bvh"
    assert main(["convert", str(two_clips[0]), str(out), "--sigma", "0.02", "--min-gap", "0.5", "--stats",
                 "--compress-option", "error_cap=off"]) == 0
    err = capsys.readouterr().err
    keys = int(err.split("keys")[1].split("of")[0])
    assert keys <= 240 / (0.5 * 120) + 2  # at most one key per min-gap, plus the ends


def test_convert_with_an_unknown_compressor_option_fails(two_clips, tmp_path, capsys):
    code = main(["convert", str(two_clips[0]), str(tmp_path / "o.bvh"), "--method", "uniform", "--sigma", "0.1"])
    assert code == 1
    assert "unknown option sigma" in capsys.readouterr().err


def test_bench_json_same_budget_for_every_method(two_clips, capsys):
    assert main(["bench", *map(str, two_clips), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    rows = data["rows"]
    assert {r["method"] for r in rows} == {"saliency", "uniform", "curve-simplify", "decimate"}
    for clip in {r["clip"] for r in rows}:
        mine = [r for r in rows if r["clip"] == clip]
        assert len({r["keys"] for r in mine}) == 1  # the same key budget
        assert mine[0]["method"] == "saliency"
        assert all(r["mean_error_cm"] is not None for r in mine) or all(r["mean_error_cm"] is None for r in mine)
    assert [s["method"] for s in data["summary"]] == ["saliency", "uniform", "curve-simplify", "decimate"]


def test_bench_ratio_and_methods_table(two_clips, capsys):
    assert main(["bench", str(two_clips[0]), "--methods", "uniform,decimate", "--ratio", "0.1", "--unit", "0.01"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:4] == ["clip", "method", "frames", "keys"]
    assert [line.split()[1] for line in out[1:]] == ["uniform", "decimate"]
    assert all(line.split()[3] == "24" for line in out[1:])


def test_bench_unknown_method_is_an_error(two_clips, capsys):
    assert main(["bench", str(two_clips[0]), "--methods", "saliency,nope"]) == 1
    assert "no compressor named 'nope'" in capsys.readouterr().err


def test_bench_skip_drops_the_lead_in(two_clips, capsys):
    assert main(["bench", str(two_clips[0]), "--methods", "uniform", "--skip", "40", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"][0]["frames"] == 200
    assert main(["bench", str(two_clips[0]), "--skip", "240"]) == 1
    assert "cannot skip 240" in capsys.readouterr().err
