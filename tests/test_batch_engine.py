"""The batch engine with a tiny reader/writer plugin: planning, resume rules, pools, progress, CLI.

The plugin is not a real format: ``.fake`` files hold ``{"frames": N, "seed": S}``
and become :func:`mocapcompress.testing.make_clip` clips; ``.fout`` outputs
hold the keys and key rotations as JSON. It keeps these tests independent of
the real format plugins (the acceptance tests in test_batch.py use BVH).
"""

from __future__ import annotations

import io
import json
import os
import sys
import textwrap
from pathlib import Path

import pytest

from mocapcompress.batching.plan import LOCK_NAME, MANIFEST_NAME, OutputLock
from mocapcompress.batching.progress import (
    LogProgress,
    TerminalProgress,
    format_summary,
    make_progress,
    summarize,
)
from mocapcompress.batching.run import BatchResult, batch
from mocapcompress.cli import main
from mocapcompress.errors import MissingDependencyError, MocapError, OptionError


def main_batch(argv, out=None, err=None) -> int:
    """``mocapcompress batch ARGV...`` through the real CLI entry point."""
    return main(["batch", *argv], out, err)


PLUGIN_SOURCE = '''
import json
import os
from pathlib import Path

import numpy as np

from mocapcompress import FormatError, Option, Reader, Writer, hookimpl
from mocapcompress.testing import make_clip


def _read(path, *, seed_offset=0):
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        frames = int(doc["frames"])
    except (ValueError, KeyError, TypeError):
        raise FormatError("not a fake clip", path, 1, 1) from None
    if frames < 0:
        os._exit(3)  # a worker that dies (segfault, out of memory)
    return make_clip(frames=frames, seed=int(doc.get("seed", 0)) + seed_offset)


def _write(path, kclip, *, stage, note=""):
    doc = {"keys": kclip.keys.tolist(), "frames": kclip.num_frames,
           "rotations": np.round(kclip.rotations, 9).tolist(), "note": note}
    stage(path).write_text(json.dumps(doc), encoding="utf-8")


@hookimpl
def mocap_readers():
    return [Reader(name="fake", extensions=(".fake",), read=_read,
                   options={"seed_offset": Option(int, 0, "added to the seed")})]


@hookimpl
def mocap_writers():
    return [Writer(name="fout", extensions=(".fout", ".fout2"), write=_write,
                   options={"note": Option(str, "", "copied into the file")})]
'''


def _install(site: Path) -> None:
    """Lay the plugin out as an installed distribution under ``site`` (on sys.path)."""
    (site / "batchfake_mod.py").write_text(textwrap.dedent(PLUGIN_SOURCE), encoding="utf-8")
    info = site / "batchfake-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: batchfake\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[mocapcompress]\nbatchfake = batchfake_mod\n")


@pytest.fixture
def fake(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The fake plugin installed; returns a scratch folder for the test."""
    site = tmp_path / "site"
    site.mkdir()
    _install(site)
    monkeypatch.syspath_prepend(str(site))
    work = tmp_path / "work"
    work.mkdir()
    return work


def _clip_file(path: Path, frames: int = 40, seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"frames": frames, "seed": seed}))
    return path


def _library(root: Path) -> dict[str, Path]:
    """a.fake, sub/b.fake, sub/deep/c.fake, plus things that are not inputs."""
    files = {
        "a": _clip_file(root / "a.fake", 40, 1),
        "b": _clip_file(root / "sub" / "b.fake", 50, 2),
        "c": _clip_file(root / "sub" / "deep" / "c.fake", 30, 3),
    }
    (root / "sub" / "02.asf").write_text("skeleton, not a job")
    (root / "sub" / "b.keys.json").write_text("{}")
    (root / "README.txt").write_text("not motion")
    (root / ".hidden.fake").write_text("{}")
    return files


def _tree(out: Path) -> dict[str, bytes]:
    """Every file under ``out`` except the batch's own bookkeeping."""
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and not p.name.startswith(".mocapcompress-batch")
    }


# -- planning ------------------------------------------------------------------------------------


def test_folder_source_mirrors_tree_and_skips_non_inputs(fake: Path) -> None:
    files = _library(fake / "lib")
    results = batch(fake / "lib", fake / "out", "fout", jobs=1)
    assert [r.status for r in results] == ["ok"] * 3
    assert sorted(_tree(fake / "out")) == ["a.fout", "sub/b.fout", "sub/deep/c.fout"]
    assert [r.src for r in results] == [str(files[k].absolute()) for k in "abc"]
    doc = json.loads((fake / "out" / "sub" / "b.fout").read_text())
    assert doc["frames"] == 50 and doc["keys"][0] == 0 and doc["keys"][-1] == 49
    by_src = {Path(r.src).name: r for r in results}
    assert by_src["b.fake"].frames == 50 and by_src["b.fake"].keys == len(doc["keys"])
    assert by_src["b.fake"].error_unit == "cm"  # make_clip is in cm: errors are reported in cm


def test_glob_and_file_sources_keep_paths_relative_to_their_roots(fake: Path) -> None:
    _library(fake / "lib")
    single = _clip_file(fake / "elsewhere" / "solo.fake")
    results = batch([str(fake / "lib" / "**" / "*.fake"), single], fake / "out", "fout", jobs=1)
    assert [r.status for r in results] == ["ok"] * 4
    assert sorted(_tree(fake / "out")) == ["a.fout", "solo.fout", "sub/b.fout", "sub/deep/c.fout"]


def test_writer_extension_selects_writer_and_extension(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake")
    batch(fake / "lib", fake / "out", "fout2", jobs=1)
    assert sorted(_tree(fake / "out")) == ["x.fout2"]


@pytest.mark.parametrize(
    "source, message",
    [("missing", "no such file or folder"), ("nomatch/*.fake", "matches no file"), ("empty", "no input files")],
)
def test_a_source_that_names_nothing_is_an_error(fake: Path, source: str, message: str) -> None:
    (fake / "empty").mkdir()
    (fake / "empty" / "notes.txt").write_text("x")
    with pytest.raises(MocapError, match=message):
        batch(str(fake / source), fake / "out", "fout", jobs=1)


def test_unknown_writer_is_an_error(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake")
    with pytest.raises(MocapError, match="no writer named or with the extension 'nope'"):
        batch(fake / "lib", fake / "out", "nope")


def test_two_inputs_with_one_output_fail_the_second(fake: Path) -> None:
    _clip_file(fake / "one" / "x.fake", seed=1)
    _clip_file(fake / "two" / "x.fake", seed=2)
    results = batch([fake / "one", fake / "two"], fake / "out", "fout", jobs=1)
    statuses = {Path(r.src).parent.name: r for r in results}
    assert statuses["one"].status == "ok"
    assert statuses["two"].status == "failed" and "also the output of" in statuses["two"].error


def test_outputs_inside_a_source_folder_are_not_inputs(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake")
    first = batch(fake / "lib", fake / "lib" / "out", "fout", jobs=1)
    assert len(first) == 1
    # The fake writer's outputs are not .fake, so make one that is: a leftover .fake in out/.
    _clip_file(fake / "lib" / "out" / "stale.fake")
    again = batch(fake / "lib", fake / "lib" / "out", "fout", jobs=1)
    assert [Path(r.src).name for r in again] == ["x.fake"]


def test_read_and_write_options_reach_the_plugins(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake", frames=40, seed=0)
    batch(fake / "lib", fake / "a", "fout", jobs=1, write_options={"note": "hi"})
    batch(fake / "lib", fake / "b", "fout", jobs=1, read_options={"seed_offset": 5})
    a = json.loads((fake / "a" / "x.fout").read_text())
    b = json.loads((fake / "b" / "x.fout").read_text())
    assert a["note"] == "hi" and b["note"] == ""
    assert a["rotations"] != b["rotations"]  # another seed: another clip


def test_read_option_no_reader_declares_is_an_error(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake")
    with pytest.raises(OptionError, match="unknown read option colour"):
        batch(fake / "lib", fake / "out", "fout", jobs=1, read_options={"colour": "red"})


def test_compress_options_reach_the_compressor(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake", frames=100)
    (r,) = batch(fake / "lib", fake / "out", "fout", jobs=1, method="uniform", num_keys=5)
    assert r.keys == 5 and len(json.loads((fake / "out" / "x.fout").read_text())["keys"]) == 5


# -- failures ------------------------------------------------------------------------------------


def test_bad_files_are_reported_and_the_rest_converted(fake: Path) -> None:
    _library(fake / "lib")
    (fake / "lib" / "sub" / "bad.fake").write_text("garbage")
    results = batch(fake / "lib", fake / "out", "fout", jobs=1)
    bad = [r for r in results if r.status == "failed"]
    assert [Path(r.src).name for r in bad] == ["bad.fake"]
    assert bad[0].error == f"{fake / 'lib' / 'sub' / 'bad.fake'}:1:1: not a fake clip"
    assert sum(r.ok for r in results) == 3
    assert not (fake / "out" / "sub" / "bad.fout").exists()


def test_fail_fast_stops_at_the_first_failure(fake: Path) -> None:
    (fake / "lib").mkdir()
    (fake / "lib" / "a_bad.fake").write_text("garbage")
    _clip_file(fake / "lib" / "b.fake")
    _clip_file(fake / "lib" / "c.fake")
    results = batch(fake / "lib", fake / "out", "fout", jobs=1, fail_fast=True)
    assert [(Path(r.src).name, r.status) for r in results] == [
        ("a_bad.fake", "failed"), ("b.fake", "skipped"), ("c.fake", "skipped")]
    assert results[1].error == "not run (--fail-fast)"
    assert _tree(fake / "out") == {}


def test_a_worker_that_dies_fails_only_the_job_that_killed_it(fake: Path) -> None:
    for i in range(6):
        _clip_file(fake / "lib" / f"a{i}.fake", seed=i)
    _clip_file(fake / "lib" / "a2_crash.fake", frames=-1)  # sorted among the others: in flight with them
    results = batch(fake / "lib", fake / "out", "fout", jobs=2)
    assert {Path(r.src).name: r.status for r in results} == {
        **{f"a{i}.fake": "ok" for i in range(6)}, "a2_crash.fake": "failed"}
    crash = next(r for r in results if r.status == "failed")
    assert crash.error == "worker process died (killed, out of memory or crashed)"
    assert len(_tree(fake / "out")) == 6


def test_missing_dask_says_how_to_install_it(fake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _clip_file(fake / "lib" / "x.fake")
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'mocapcompress\[dask\]'"):
        batch(fake / "lib", fake / "out", "fout", dask="local")
    assert not (fake / "out").exists()


def test_process_pool_gives_the_same_outputs_as_in_process(fake: Path) -> None:
    _library(fake / "lib")
    one = batch(fake / "lib", fake / "j1", "fout", jobs=1)
    two = batch(fake / "lib", fake / "j2", "fout", jobs=2)
    assert _tree(fake / "j1") == _tree(fake / "j2") and len(_tree(fake / "j1")) == 3
    assert [(r.status, r.keys) for r in one] == [(r.status, r.keys) for r in two]


# -- resume --------------------------------------------------------------------------------------


def _statuses(results: list[BatchResult]) -> dict[str, str]:
    return {Path(r.src).name: r.status for r in results}


def test_resume_skips_completed_outputs_and_keeps_their_stats(fake: Path) -> None:
    _library(fake / "lib")
    first = batch(fake / "lib", fake / "out", "fout", jobs=1)
    again = batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True)
    assert set(_statuses(again).values()) == {"skipped"}
    assert [(r.frames, r.keys, r.max_error) for r in again] == [(r.frames, r.keys, r.max_error) for r in first]


def test_without_resume_everything_is_redone(fake: Path) -> None:
    _library(fake / "lib")
    batch(fake / "lib", fake / "out", "fout", jobs=1)
    assert set(_statuses(batch(fake / "lib", fake / "out", "fout", jobs=1)).values()) == {"ok"}


def test_resume_redoes_an_output_it_did_not_complete(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake")
    _clip_file(fake / "lib" / "b.fake")
    (fake / "out").mkdir()
    (fake / "out" / "a.fout").write_text("left by some other process, newer than its input")
    results = batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True)
    assert _statuses(results) == {"a.fake": "ok", "b.fake": "ok"}
    assert json.loads((fake / "out" / "a.fout").read_text())["frames"] == 40


def test_resume_redoes_an_output_changed_since(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake")
    _clip_file(fake / "lib" / "b.fake")
    batch(fake / "lib", fake / "out", "fout", jobs=1)
    (fake / "out" / "a.fout").write_text("overwritten")
    assert _statuses(batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True)) == {
        "a.fake": "ok", "b.fake": "skipped"}


def test_resume_redoes_an_input_changed_since(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake")
    _clip_file(fake / "lib" / "b.fake")
    batch(fake / "lib", fake / "out", "fout", jobs=1)
    out_mtime = (fake / "out" / "a.fout").stat().st_mtime_ns
    _clip_file(fake / "lib" / "a.fake", frames=41)
    os.utime(fake / "lib" / "a.fake", ns=(out_mtime + 10**9, out_mtime + 10**9))  # newer than its output
    results = batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True)
    assert _statuses(results) == {"a.fake": "ok", "b.fake": "skipped"}
    assert json.loads((fake / "out" / "a.fout").read_text())["frames"] == 41


def test_resume_redoes_outputs_made_with_other_settings(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake", frames=100)
    batch(fake / "lib", fake / "out", "fout", jobs=1, method="uniform", num_keys=5)
    (r,) = batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True, method="uniform", num_keys=7)
    assert r.status == "ok" and r.keys == 7


def test_resume_tolerates_a_record_cut_short(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake")
    _clip_file(fake / "lib" / "b.fake")
    batch(fake / "lib", fake / "out", "fout", jobs=1)
    record = fake / "out" / MANIFEST_NAME
    lines = record.read_text().splitlines(keepends=True)
    assert len(lines) == 2
    record.write_text(lines[0] + lines[1][: len(lines[1]) // 2])  # killed while appending b
    assert _statuses(batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True)) == {
        "a.fake": "skipped", "b.fake": "ok"}


def test_staging_files_left_by_a_killed_run_are_swept(fake: Path) -> None:
    _clip_file(fake / "lib" / "sub" / "a.fake")
    (fake / "out" / "sub").mkdir(parents=True)
    stale = fake / "out" / "sub" / ".a.k3x_9abc.part.fout"
    stale.write_text("half a file")
    keep = fake / "out" / "sub" / ".notes"
    keep.write_text("not ours")
    batch(fake / "lib", fake / "out", "fout", jobs=1)
    assert not stale.exists() and keep.exists()
    assert sorted(_tree(fake / "out")) == ["sub/.notes", "sub/a.fout"]


def test_two_batches_cannot_write_into_one_folder(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake")
    (fake / "out").mkdir()
    with OutputLock(fake / "out"):
        with pytest.raises(MocapError, match="another batch is writing into this folder"):
            batch(fake / "lib", fake / "out", "fout", jobs=1)
    assert (fake / "out" / LOCK_NAME).exists()
    assert batch(fake / "lib", fake / "out", "fout", jobs=1)[0].ok  # released


# -- progress, summary, report, CLI --------------------------------------------------------------


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_a_bar_on_a_terminal_and_log_lines_otherwise(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TERM", "xterm")
    assert isinstance(make_progress(_Tty()), TerminalProgress)
    assert isinstance(make_progress(io.StringIO()), LogProgress)
    assert make_progress(_Tty(), "none") is None


def test_bar_shows_count_current_file_rate_and_eta(fake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TERM", "xterm")
    _library(fake / "lib")
    (fake / "lib" / "bad.fake").write_text("garbage")
    stream = _Tty()
    batch(fake / "lib", fake / "out", "fout", jobs=1, progress=make_progress(stream))
    text = stream.getvalue()
    assert "\r" in text and "/4" in text and "files/s" in text and "ETA" in text
    assert "c.fake" in text  # the current file
    assert f"FAILED {fake / 'lib' / 'bad.fake'}:1:1: not a fake clip\n" in text  # failures stay on screen
    assert "files       4 (3 converted, 0 skipped, 1 failed)" in text


def test_log_lines_name_each_file(fake: Path) -> None:
    files = _library(fake / "lib")
    stream = io.StringIO()
    batch(fake / "lib", fake / "out", "fout", jobs=1, progress=make_progress(stream))
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert lines[0].startswith(f"[1/3] ok      {files['a'].absolute()} -> {fake / 'out' / 'a.fout'} (")
    assert lines[3].startswith("files")


def test_summary_totals_come_from_the_results() -> None:
    results = [
        BatchResult("/l/a.bvh", "/o/a.bvh", "ok", frames=100, keys=5, mean_error=1.0, max_error=4.0, error_unit="cm"),
        BatchResult("/l/b.bvh", "/o/b.bvh", "skipped", "already done (resume)", frames=300, keys=30,
                    mean_error=2.0, max_error=3.0, error_unit="cm", unit_source="guess"),
        BatchResult("/l/c.bvh", "/o/c.bvh", "ok", frames=10, keys=2, mean_error=0.5, max_error=0.7, error_unit="units"),
        BatchResult("/l/d.bvh", "/o/d.bvh", "failed", "/l/d.bvh:3:1: unexpected token 'x'"),
    ]
    s = summarize(results)
    assert (s["files"], s["ok"], s["skipped"], s["failed"]) == (4, 2, 1, 1)
    assert (s["frames_in"], s["keys_out"]) == (410, 37)
    assert s["mean_ratio"] == pytest.approx((0.05 + 0.1 + 0.2) / 3)
    assert s["error_cm"] == {"clips": 2, "mean": 1.5, "max": 4.0, "max_src": "/l/a.bvh", "unit_guessed": 1}
    assert s["error_units"]["max"] == 0.7
    table = format_summary(results, wall=2.0)
    assert "mean ratio  11.67% of frames kept" in table
    assert "max error   4 cm (a.bvh)" in table and "0.7 units" in table
    assert "(unit guessed for 1 of 2 clips)" in table
    assert table.endswith("failures\n  /l/d.bvh:3:1: unexpected token 'x'")


def test_report_holds_every_result_and_the_summary(fake: Path) -> None:
    _library(fake / "lib")
    (fake / "lib" / "bad.fake").write_text("garbage")
    results = batch(fake / "lib", fake / "out", "fout", jobs=1, report=fake / "report.json")
    doc = json.loads((fake / "report.json").read_text())
    assert doc["results"] == [r.as_dict() for r in results]
    assert doc["summary"]["failed"] == 1 and doc["summary"]["ok"] == 3


def test_cli_exit_codes(fake: Path) -> None:
    _library(fake / "lib")
    out, err = io.StringIO(), io.StringIO()
    assert main_batch([str(fake / "lib"), "--out", str(fake / "out"), "--to", "fout", "-j", "1"], out, err) == 0
    assert "files       3 (3 converted" in err.getvalue()
    (fake / "lib" / "bad.fake").write_text("garbage")
    err = io.StringIO()
    args = [str(fake / "lib"), "--out", str(fake / "out"), "--to", "fout", "-j", "1", "--resume", "--progress", "log"]
    assert main_batch(args, out, err) == 1
    assert "3 skipped, 1 failed" in err.getvalue()
    err = io.StringIO()
    assert main_batch([str(fake / "nothing"), "--out", str(fake / "o2"), "--to", "fout"], out, err) == 1
    assert err.getvalue().startswith("mocapcompress: error: ") and "no such file or folder" in err.getvalue()
    assert main_batch([str(fake / "lib"), "--to", "fout"], out, io.StringIO()) == 2  # --out is required
    assert main_batch([str(fake / "lib"), "--out", "o", "--to", "fout", "-j", "0"], out, io.StringIO()) == 2


def test_cli_passes_every_option_through(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake", frames=100)
    args = [str(fake / "lib"), "--out", str(fake / "out"), "--to", "fout", "-j", "1", "-o", "note=cli",
            "--read-option", "seed_offset=2", "--method", "uniform", "--compress-option", "num_keys=6",
            "--report", str(fake / "r.json")]
    assert main_batch(args, io.StringIO(), io.StringIO()) == 0
    doc = json.loads((fake / "out" / "x.fout").read_text())
    assert doc["note"] == "cli" and len(doc["keys"]) == 6
    assert json.loads((fake / "r.json").read_text())["results"][0]["keys"] == 6


def test_unreachable_dask_scheduler_is_one_error(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake")
    with pytest.raises(MocapError, match="cannot reach the Dask scheduler at 'not-an-address::::'"):
        batch(fake / "lib", fake / "out", "fout", dask="not-an-address::::")


def test_output_folder_that_is_a_file_is_one_error(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake")
    (fake / "out").write_text("a file")
    with pytest.raises(MocapError, match="cannot create the output folder"):
        batch(fake / "lib", fake / "out", "fout", jobs=1)


def test_record_lines_that_are_not_entries_are_ignored(fake: Path) -> None:
    _clip_file(fake / "lib" / "a.fake")
    batch(fake / "lib", fake / "out", "fout", jobs=1)
    record = fake / "out" / MANIFEST_NAME
    record.write_text('[1, 2]\n{"dst": "a.fout"}\n"text"\n' + record.read_text())
    (r,) = batch(fake / "lib", fake / "out", "fout", jobs=1, resume=True)
    assert r.status == "skipped"


def test_cli_without_dask_names_the_extra(fake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _clip_file(fake / "lib" / "x.fake")
    monkeypatch.setitem(sys.modules, "distributed", None)
    err = io.StringIO()
    code = main_batch([str(fake / "lib"), "--out", str(fake / "out"), "--to", "fout", "--dask", "local"],
                      io.StringIO(), err)
    assert code == 1
    assert err.getvalue() == (
        "mocapcompress: error: batch conversion on Dask (--dask) needs the 'distributed' package: "
        "pip install 'mocapcompress[dask]'\n")


def test_cli_option_goes_to_whichever_declares_it(fake: Path) -> None:
    _clip_file(fake / "lib" / "x.fake", frames=40)
    base = [str(fake / "lib"), "--to", "fout", "-j", "1"]
    assert main_batch([*base, "--out", str(fake / "a"), "--read-option", "seed_offset=3"], io.StringIO(), io.StringIO()) == 0
    assert main_batch([*base, "--out", str(fake / "b"), "-o", "seed_offset=3", "-o", "note=n"],
                      io.StringIO(), io.StringIO()) == 0
    a, b = (json.loads((fake / d / "x.fout").read_text()) for d in "ab")
    assert a["rotations"] == b["rotations"] and (a["note"], b["note"]) == ("", "n")
    err = io.StringIO()
    assert main_batch([*base, "--out", str(fake / "c"), "-o", "colour=red"], io.StringIO(), err) == 1
    assert "unknown option colour (readers take: " in err.getvalue() and "writer 'fout' takes: note)" in err.getvalue()
    assert not (fake / "c").exists()


def test_a_killed_commits_old_links_are_swept_too(tmp_path: Path) -> None:
    from mocapcompress.batching.plan import sweep_partials

    out = tmp_path / "out"
    out.mkdir()
    for name in (".walk.ab12cd34.old.bvh", ".walk.ab12cd34.part.bvh", "walk.bvh", ".walk.notours.bvh"):
        (out / name).write_text("x")
    removed = sorted(p.name for p in sweep_partials(out, [str(out / "walk.bvh")]))
    assert removed == [".walk.ab12cd34.old.bvh", ".walk.ab12cd34.part.bvh"]
    assert sorted(p.name for p in out.iterdir()) == [".walk.notours.bvh", "walk.bvh"]
