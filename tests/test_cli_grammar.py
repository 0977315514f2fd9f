"""One CLI grammar: the package layout, shared flags, suggestions, warnings, -q/-v, --to, --report, --version.

Everything goes through ``main([...], out, err)`` and checks the exit code and
the exact line a user sees.
"""

from __future__ import annotations

import ast
import importlib.metadata
import io
import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import mocapcompress as mc
from mocapcompress.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
CLI = ROOT / "mocapcompress" / "cli"
WALK = ROOT / "fixtures" / "walk.bvh"
MISMATCH = ROOT / "fixtures" / "bad" / "frames_mismatch.bvh"  # Frames: 4, three frames of motion
SUBCOMMANDS = ("convert", "info", "bench", "formats", "plugins", "batch", "plot")


def run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(list(argv), out, err)
    return code, out.getvalue(), err.getvalue()


def last_line(text: str) -> str:
    return text.splitlines()[-1] if text else ""


# --- the package -------------------------------------------------------------------------------


def test_every_subcommand_is_its_own_module() -> None:
    import importlib

    for name in SUBCOMMANDS:
        module = importlib.import_module(f"mocapcompress.cli.{name}")
        assert callable(module.add_parser) and callable(module.run), name


def test_no_submodule_imports_the_package_it_is_part_of() -> None:
    """``from mocapcompress.cli import x`` inside the package runs half-initialised: siblings by full name."""
    offenders = []
    for path in sorted(CLI.glob("*.py")):
        if path.name == "__init__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.level or node.module == "mocapcompress.cli"):
                offenders.append(f"{path.name}:{node.lineno}")
            if isinstance(node, ast.Import) and any(a.name == "mocapcompress.cli" for a in node.names):
                offenders.append(f"{path.name}:{node.lineno}")
    assert offenders == []


def test_each_submodule_imports_first_in_a_fresh_interpreter() -> None:
    """No import cycle: whichever CLI module is imported first, it loads."""
    names = [f"mocapcompress.cli.{p.stem}" for p in sorted(CLI.glob("*.py")) if p.stem != "__init__"]
    code = (
        "import importlib, sys\n"
        f"for name in {names!r}:\n"
        "    for key in [k for k in sys.modules if k == 'mocapcompress' or k.startswith('mocapcompress.')]:\n"
        "        del sys.modules[key]\n"
        "    importlib.import_module(name)\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0 and done.stdout == "ok\n", done.stderr


def test_help_imports_no_heavy_module() -> None:
    """``--help`` builds every parser but runs nothing: no bench, plot, matplotlib or plugin loading."""
    code = (
        "import sys, io\n"
        "import mocapcompress\n"
        "before = set(sys.modules)\n"
        "from mocapcompress.cli import main\n"
        "for argv in (['--help'], ['convert', '--help'], ['plot', 'saliency', '--help'], ['batch', '--help']):\n"
        "    assert main(argv, io.StringIO(), io.StringIO()) == 0, argv\n"
        "new = set(sys.modules) - before\n"
        "print(' '.join(sorted(m for m in new if m.startswith(('mocapcompress', 'matplotlib')))))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    loaded = done.stdout.split()
    assert loaded and all(m.startswith("mocapcompress.cli") for m in loaded), loaded


# --- flags declared once ---------------------------------------------------------------------

SHARED = ("--from", "--read-option", "--skeleton", "--fps", "--option", "-o", "--to", "--report", "--method",
          "--ratio", "--tolerance", "--sigma", "--min-gap", "--compress-option", "--traceback", "-q", "--quiet",
          "-v", "--verbose")


def test_shared_flags_are_declared_only_in_common() -> None:
    """No subcommand module spells a shared flag itself: each takes it from common.py."""
    spelled: dict[str, list[str]] = {}
    for path in sorted(CLI.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument":
                for arg in node.args:
                    if isinstance(arg, ast.Constant) and arg.value in SHARED:
                        spelled.setdefault(arg.value, []).append(path.name)
    assert {flag: files for flag, files in spelled.items() if set(files) != {"common.py"}} == {}
    common = {n.value for n in ast.walk(ast.parse((CLI / "common.py").read_text(encoding="utf-8")))
              if isinstance(n, ast.Constant)}
    assert set(SHARED) <= common


def _parsers() -> dict[str, object]:
    """Every leaf (sub)parser by its command line: ``convert``, ``plot saliency``, ..."""
    import argparse

    out = {}

    def walk(parser: argparse.ArgumentParser, words: tuple[str, ...]) -> None:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out[" ".join(words)] = parser
        for sub in subs:
            for name, child in sub.choices.items():
                walk(child, (*words, name))

    walk(build_parser(), ())
    return out


def test_the_same_input_flags_wherever_a_file_is_read() -> None:
    for command, parser in _parsers().items():
        flags = set(parser._option_string_actions)
        assert {"--traceback", "-q", "--quiet", "-v", "--verbose"} <= flags, command
        if command not in ("formats", "plugins"):  # every command that reads a file
            assert {"--read-option", "--skeleton", "--fps", "-o", "--option"} <= flags, command
            assert ("--from" in flags) == (command != "batch"), command  # a batch picks a reader per file


@pytest.mark.parametrize("command", ["formats", "plugins"])
def test_global_flags_before_or_after_the_subcommand(command: str) -> None:
    for argv in (["-q", command], [command, "-q"], ["-v", command], [command, "--verbose"], [command, "--traceback"]):
        code, out, err = run(*argv)
        assert code == 0 and out and err == "", argv


def test_quiet_and_verbose_together_is_a_usage_error() -> None:
    code, out, err = run("-q", "formats", "-v")
    assert code == 2
    assert last_line(err) == "mocapcompress: error: -q/--quiet and -v/--verbose cannot be used together"


# --- did you mean --------------------------------------------------------------------------


@pytest.mark.parametrize("argv, line", [
    (["conver", "a", "b"], "unknown command 'conver' (did you mean 'convert'?)"),
    (["bacth", "x"], "unknown command 'bacth' (did you mean 'batch'?)"),
    (["sideways"], "unknown command 'sideways' (choose from convert, info, bench, formats, plugins, batch, plot, view)"),
    (["convert", "a.bvh", "b.glb", "--tolerence", "1%"], "unknown option '--tolerence' (did you mean '--tolerance'?)"),
    (["convert", "a.bvh", "b.glb", "--tolerence=1%"], "unknown option '--tolerence' (did you mean '--tolerance'?)"),
    (["--verbsoe", "formats"], "unknown option '--verbsoe' (did you mean '--verbose'?)"),
    (["plot", "salency", "a.bvh"], "unknown plot kind 'salency' (did you mean 'saliency'?)"),
    (["plot", "error", "a.bvh", "--num-key", "5", "--methds", "x"],
     "unknown option '--methds' (did you mean '--methods'?)"),
    (["batch", "src", "--out", "o", "--to", "bvh", "--progress", "bra"],
     "argument --progress: invalid choice: 'bra' (did you mean 'bar'?)"),
    (["convert", "a.bvh", "b.glb", "--zzz"], "unknown option '--zzz'"),
    (["info", "a.bvh", "b.bvh"], "unrecognized arguments: b.bvh"),
])
def test_usage_errors_are_one_line_with_a_suggestion(argv: list[str], line: str) -> None:
    code, out, err = run(*argv)
    assert code == 2 and out == ""
    assert last_line(err) == f"mocapcompress: error: {line}"
    assert err.startswith("usage: mocapcompress")


def test_an_unknown_format_option_suggests_the_declared_one(tmp_path: Path) -> None:
    code, out, err = run("convert", str(WALK), str(tmp_path / "w.bvh"), "-o", "lenent=true")
    assert code == 1
    assert err == ("mocapcompress: error: unknown option lenent (did you mean 'lenient'?) "
                   "(reader 'bvh' takes: keys, lenient, sparse, unit, up; writer 'bvh' takes: dense)\n")


# --- plot: -o is a format option, -O the picture ------------------------------------------------


def test_plot_refuses_a_picture_path_after_dash_o(tmp_path: Path) -> None:
    code, out, err = run("plot", "saliency", str(WALK), "-o", str(tmp_path / "s.png"))
    assert code == 2
    assert last_line(err) == (f"mocapcompress: error: argument -o/--option: '{tmp_path / 's.png'}' is not KEY=VALUE: "
                              f"use --output/-O for the picture file")
    assert not (tmp_path / "s.png").exists()


def test_info_and_bench_take_dash_o_for_the_reader(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run("info", str(MISMATCH), "-o", "lenient=true")
    assert code == 0 and out.startswith("file ") and "frames    3 at" in out
    code, out, err = run("bench", str(MISMATCH), "-o", "lenient=true", "--methods", "uniform", "--json")
    assert code == 0 and json.loads(out)["rows"][0]["frames"] == 3
    code, out, err = run("info", str(WALK), "-o", "dense=true")  # a writer's option: info writes nothing
    assert code == 1
    assert err == "mocapcompress: error: reader 'bvh': unknown option dense (known: keys, lenient, sparse, unit, up)\n"


def test_plot_dash_o_goes_to_the_reader(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    picture = tmp_path / "e.png"
    code, out, err = run("plot", "error", str(MISMATCH), "-o", "lenient=true", "--output", str(picture),
                         "--methods", "uniform", "--width", "300", "--height", "200")
    assert code == 0, err
    assert picture.exists() and out.startswith(f"wrote {picture}: ")
    assert "Frames: says 4" in err  # lenient read it, with its one-line warning
    code, out, err = run("plot", "error", str(WALK), "-o", "colour=red", "-O", str(tmp_path / "f.png"))
    assert code == 1
    assert err == "mocapcompress: error: reader 'bvh': unknown option colour (known: keys, lenient, sparse, unit, up)\n"


# --- --to: the same names and extensions in convert and batch ---------------------------------


@pytest.mark.parametrize("to", ["glb", ".glb", "gltf", "GLB"])
def test_convert_to_by_name_or_extension(tmp_path: Path, to: str) -> None:
    pytest.importorskip("pygltflib")
    out = tmp_path / "w.glb"
    code, _, err = run("convert", str(WALK), str(out), "--to", to, "--ratio", "0.1")
    assert code == 0, err
    assert out.read_bytes()[:4] == b"glTF"
    assert mc.read(out).num_keys == 18


@pytest.mark.parametrize("to, ext", [("glb", ".glb"), (".gltf", ".gltf"), ("gltf", ".glb")])
def test_batch_to_by_name_or_extension(tmp_path: Path, to: str, ext: str) -> None:
    pytest.importorskip("pygltflib")
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(WALK, src / "walk.bvh")
    code, _, err = run("batch", str(src), "--out", str(tmp_path / "out"), "--to", to, "-j", "1", "--progress", "none")
    assert code == 0, err
    assert mc.read(tmp_path / "out" / f"walk{ext}").num_frames == 180


@pytest.mark.parametrize("command", ["convert", "batch"])
def test_an_unknown_to_is_the_same_error_in_both(tmp_path: Path, command: str) -> None:
    argv = ([str(WALK), str(tmp_path / "w.glb")] if command == "convert"
            else [str(WALK), "--out", str(tmp_path / "o")])
    code, out, err = run(command, *argv, "--to", "glbb")
    assert code == 1
    assert err.startswith("mocapcompress: error: no writer named or with the extension 'glbb' (did you mean 'glb'?); "
                          "writers: ") and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []  # refused before anything was read or created


# --- --report --------------------------------------------------------------------------------


def test_report_help_says_which_kinds_and_that_the_extension_picks() -> None:
    for command, kinds in (("convert", (".html", ".png", ".svg", ".pdf")), ("batch", (".json",))):
        code, out, _ = run(command, "--help")
        assert code == 0
        text = " ".join(out.split())
        assert "the kind follows FILE's extension" in text, command
        assert all(k in text.split("--report FILE")[-1] for k in kinds), command
    convert = " ".join(run("convert", "--help")[1].split())
    assert ("the kind follows FILE's extension: .html .htm (a web page with both plots embedded), "
            ".png .svg .pdf (both plots stacked in one picture)") in convert


def test_batch_report_with_a_wrong_extension_is_a_usage_error(tmp_path: Path) -> None:
    report = tmp_path / "r.html"
    code, out, err = run("batch", str(WALK), "--out", str(tmp_path / "o"), "--to", "bvh", "--report", str(report))
    assert code == 2
    assert last_line(err) == (f"mocapcompress: error: argument --report: '{report}': the extension picks the "
                              f"report's kind; use one of .json")
    assert list(tmp_path.iterdir()) == []


# --- warnings --------------------------------------------------------------------------------


def test_a_warning_is_one_line_and_quiet_drops_it(tmp_path: Path) -> None:
    argv = ["convert", str(MISMATCH), str(tmp_path / "o.bvh"), "-o", "lenient=true", "--method", "none"]
    code, out, err = run(*argv)
    assert code == 0
    assert err == (f"mocapcompress: warning: {MISMATCH}:17:9: Frames: says 4 but the motion block holds 3 frames; "
                   f"reading 3 frames\n")
    code, out, err = run(*argv, "-q")
    assert (code, out, err) == (0, "", "")


def test_verbose_says_where_a_warning_came_from(tmp_path: Path) -> None:
    code, out, err = run("-v", "convert", str(MISMATCH), str(tmp_path / "o.bvh"), "-o", "lenient=true")
    assert code == 0
    line = next(x for x in err.splitlines() if "warning" in x)
    assert line.startswith("mocapcompress: warning: ") and "(UserWarning at " in line


def test_numpy_runtime_warnings_are_one_line_too(monkeypatch: pytest.MonkeyPatch) -> None:
    import numpy as np

    from mocapcompress import conversion

    real = conversion.read

    def noisy(*args, **kwargs):
        np.log(np.zeros(1))  # RuntimeWarning: divide by zero encountered in log
        return real(*args, **kwargs)

    monkeypatch.setattr(conversion, "read", noisy)
    code, out, err = run("info", str(WALK))
    assert code == 0 and out.startswith("file ")
    assert err == "mocapcompress: warning: divide by zero encountered in log\n"


def test_showwarning_is_restored_and_recorders_still_record(tmp_path: Path) -> None:
    before = warnings.showwarning
    with pytest.warns(UserWarning, match="Frames: says 4"):  # a Python caller recording warnings still gets them
        code, _, err = run("convert", str(MISMATCH), str(tmp_path / "o.bvh"), "-o", "lenient=true")
    assert code == 0 and err.startswith("mocapcompress: warning: ")
    assert warnings.showwarning is before


# --- -q and -v ------------------------------------------------------------------------------


def test_verbose_convert_names_reader_writer_and_plugins(tmp_path: Path) -> None:
    out = tmp_path / "w.bvh"
    code, stdout, err = run("convert", str(WALK), str(out), "--ratio", "0.1", "-v")
    assert code == 0 and stdout == ""
    lines = err.splitlines()
    assert lines[0] == f"mocapcompress: read {WALK} with reader 'bvh' (plugin mocapcompress-bvh)"
    assert lines[1] == "mocapcompress: compressed with saliency: 18 of 180 frames kept"
    assert lines[2] == f"mocapcompress: wrote {out} with writer 'bvh' (plugin mocapcompress-bvh)"
    assert lines[3] == f"mocapcompress: also wrote {tmp_path / 'w.keys.json'}"
    assert lines[4].startswith("mocapcompress: done in ") and lines[4].endswith(" s")


def test_quiet_convert_still_prints_the_stats_asked_for(tmp_path: Path) -> None:
    code, out, err = run("-q", "convert", str(WALK), str(tmp_path / "w.bvh"), "--ratio", "0.1", "--stats")
    assert code == 0
    assert "method       saliency" in err and "warning" not in err


def test_verbose_info_times_the_read() -> None:
    code, out, err = run("info", str(WALK), "-v")
    assert code == 0 and out.startswith(f"file      {WALK}")
    assert err.startswith(f"mocapcompress: read {WALK} with reader 'bvh' (plugin mocapcompress-bvh) in ")
    assert err.count("\n") == 1


@pytest.fixture
def two_sources(tmp_path: Path) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(WALK, src / "walk.bvh")
    (src / "broken.bvh").write_text("not a BVH\n")
    return src


def test_quiet_batch_shows_only_failures(tmp_path: Path, two_sources: Path) -> None:
    report = tmp_path / "r.json"
    code, out, err = run("batch", str(two_sources), "--out", str(tmp_path / "out"), "--to", "bvh", "-j", "1",
                         "--progress", "log", "--report", str(report), "-q")
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"mocapcompress: error: {two_sources / 'broken.bvh'}")
    assert json.loads(report.read_text())["summary"]["ok"] == 1  # the work and its report are the same
    # without -q: a line per file and the summary
    code, out, err = run("batch", str(two_sources), "--out", str(tmp_path / "out2"), "--to", "bvh", "-j", "1",
                         "--progress", "log")
    assert code == 1 and "files" in err and "walk.bvh" in err


def test_verbose_batch_names_each_files_reader_and_writer(tmp_path: Path, two_sources: Path) -> None:
    code, out, err = run("-v", "batch", str(two_sources / "walk.bvh"), "--out", str(tmp_path / "out"),
                         "--to", "bvh", "-j", "1", "--progress", "log")
    assert code == 0
    line = next(x for x in err.splitlines() if x.startswith("mocapcompress: "))
    assert line.startswith(f"mocapcompress: {two_sources / 'walk.bvh'}: reader 'bvh' (plugin mocapcompress-bvh), "
                           f"writer 'bvh' (plugin mocapcompress-bvh), ok in ")


# --- --version, defaults kept in step -----------------------------------------------------------


def test_version_comes_from_the_installed_metadata() -> None:
    code, out, err = run("--version")
    assert code == 0 and err == ""
    assert out == f"mocapcompress {importlib.metadata.version('mocapcompress')}\n"


def test_bench_default_methods_match_the_bench() -> None:
    from mocapcompress import bench
    from mocapcompress.cli import bench as cli_bench

    assert cli_bench.DEFAULT_METHODS == ",".join(bench.DEFAULT_METHODS)


def test_convert_report_kinds_match_what_the_report_writes() -> None:
    from mocapcompress.cli.common import CONVERT_REPORTS
    from mocapcompress.plot._figure import FORMATS

    assert set(CONVERT_REPORTS) == {".html", ".htm", *FORMATS}
