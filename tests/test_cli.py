"""CLI behaviour that does not depend on a particular format."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mocapcompress.cli import main


def test_usage_error_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["convert"]) == 2
    assert "usage:" in capsys.readouterr().err
    assert main(["no-such-command"]) == 2


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    assert "convert" in capsys.readouterr().out


def test_missing_input_is_one_line_and_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.bvh"
    assert main(["convert", str(missing), str(tmp_path / "out.bvh")]) == 1
    err = capsys.readouterr().err
    assert err == f"mocapcompress: error: {missing}: no such file\n"
    assert not (tmp_path / "out.bvh").exists()


def test_unknown_extension_lists_what_exists(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "data.xyz"
    src.write_bytes(b"\x00\x01 not motion")
    assert main(["info", str(src)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"mocapcompress: error: {src}: cannot tell the format") and "--from" in err
    assert err.count("\n") == 1


def test_traceback_flag_shows_the_stack(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--traceback", "info", str(tmp_path / "nope.bvh")]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_bad_option_pair_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "a.bvh"
    src.write_text("x")
    assert main(["convert", str(src), str(tmp_path / "b.bvh"), "-o", "dense"]) == 1
    assert "must look like key=value" in capsys.readouterr().err


def test_python_dash_m_runs_the_cli() -> None:
    done = subprocess.run([sys.executable, "-m", "mocapcompress", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.startswith("mocapcompress ")


ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "fixtures" / "walk.bvh"


def test_option_goes_to_the_reader_or_writer_that_declares_it(tmp_path: Path) -> None:
    import mocapcompress as mc

    out = tmp_path / "dense.bvh"
    # 'dense' is a writer option, 'lenient' a reader option: both through -o
    assert main(["convert", str(WALK), str(out), "-o", "dense=true", "-o", "lenient=true"]) == 0
    back = mc.read(out)
    assert isinstance(back, mc.Clip) and back.num_frames == 180
    assert not (tmp_path / "dense.keys.json").exists()


def test_option_declared_by_neither_names_both(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.bvh"
    assert main(["convert", str(WALK), str(out), "-o", "colour=red"]) == 1
    err = capsys.readouterr().err
    assert "unknown option colour" in err and "reader 'bvh' takes: " in err and "writer 'bvh' takes: dense" in err
    assert not out.exists()


def test_convert_report_writes_html_with_embedded_images(tmp_path: Path) -> None:
    report = tmp_path / "report.html"
    assert main(["convert", str(WALK), str(tmp_path / "w.bvh"), "--report", str(report)]) == 0
    page = report.read_text()
    assert page.count("data:image/png;base64,") == 2
    assert "saliency" in page


def test_convert_report_with_bad_extension_fails_before_any_output(tmp_path: Path, capsys) -> None:
    out = tmp_path / "w.bvh"
    report = tmp_path / "r.docx"
    # A usage error now (exit 2), found by the parser: nothing is read, written or drawn.
    assert main(["convert", str(WALK), str(out), "--report", str(report)]) == 2
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"mocapcompress: error: argument --report: '{report}': the extension picks the report's kind; "
        f"use one of .html, .htm, .png, .svg, .pdf")
    assert not out.exists()


def test_info_says_when_the_unit_is_a_guess(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(WALK)]) == 0
    out = capsys.readouterr().out
    assert "frames    180 at 60 fps (2.983 s)" in out
    assert "unit      0.01 m per unit (guess: heuristic: unit unknown, figure " in out and "taken as cm" in out
    assert "up axis   Y (guess: guessed from " in out
    assert "Hips  [Xposition Yposition Zposition Zrotation Xrotation Yrotation]" in out


def test_traceback_flag_may_follow_the_subcommand(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path / "nope.bvh"), "--traceback"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_a_bug_still_gets_one_line_and_exit_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from mocapcompress import conversion

    def broken(*args, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(conversion, "read", broken)
    assert main(["info", str(WALK)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"mocapcompress: internal error ({WALK}): ZeroDivisionError: boom")


def test_formats_options_lists_the_host_compression_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["formats", "--options"]) == 0
    out = capsys.readouterr().out
    assert "dense=False (bool)" in out  # a writer's own option
    tail = out.split("options the host takes for every compressor")[1]
    for key in ("ratio", "tolerance", "fit=True", "interpolation='linear'", "contacts=False"):
        assert key in tail


def test_a_closed_output_pipe_ends_quietly() -> None:
    """``mocapcompress formats | head -1``: the reader leaving is no error worth a message."""
    proc = subprocess.Popen([sys.executable, "-m", "mocapcompress", "formats", "--options"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the child has imported anything, let alone written
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 141
    assert err == b""
