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
