"""What the command line leaves out of its start-up, and that leaving it out changes no output.

- ``main`` builds only the parser of the subcommand its arguments name (the others by name and
  help): every ``--help``, usage error and suggestion must read as with the whole parser.
- A BVH -> glb conversion imports neither ``importlib.metadata`` (the plugins' entry points are
  read by ``host.discovery``) nor ``difflib``, ``secrets`` or ``random`` (only messages and the
  old temporary names used them), nor ``mocapcompress.trim`` without a trimming flag; ``--help``
  imports no ``dataclasses``.
- Once ``main`` ran, the interpreter's exit leaves what is alive out of its garbage collections.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from mocapcompress.cli.main import SUBCOMMANDS, build_parser, main

cli = sys.modules["mocapcompress.cli.main"]  # the module: the package's ``main`` attribute is the function

ROOT = Path(__file__).resolve().parents[1]

ARGVS = [
    ["--help"], ["-h"], [], ["-q"], ["--bogus"], ["conver"], ["Convert"], ["help"], ["convert"],
    ["convert", "--help"], ["-q", "convert", "--help"], ["--help", "convert"], ["convert", "a.bvh"],
    ["convert", "a.bvh", "b.glb", "--tolerence", "1"], ["-q", "-v", "convert", "a", "b"],
    ["convert", "a", "b", "-q", "-v"],
    ["-1", "convert"], ["-", "convert"], ["--", "convert", "--help"], ["--stats", "convert", "x", "y"],
    ["-o", "convert", "info"], ["--trace", "info", "--help"], ["--traceback=1", "formats"], ["formats", "extra"],
    ["convert", "--stats", "yaml", "a", "b"], ["plot"], ["plot", "errr"], ["plot", "saliency", "--help"],
    *([name, "--help"] for name in SUBCOMMANDS),
    *([name] for name in SUBCOMMANDS if name not in ("formats", "plugins")),  # a usage error each (those two run)
]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = main(argv, out, err)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("argv", ARGVS, ids=lambda a: " ".join(a) or "(none)")
def test_the_parser_of_one_subcommand_reads_like_the_whole_one(argv: list[str],
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "100")  # argparse wraps help to the terminal's width
    lazy = _run(argv)
    monkeypatch.setattr(cli, "build_parser", lambda command=None: build_parser())
    assert lazy == _run(argv)


def test_every_subcommand_declares_the_help_its_stub_shows() -> None:
    whole = build_parser()
    action = next(a for a in whole._actions if isinstance(a, argparse._SubParsersAction))
    assert {a.dest: a.help for a in action._choices_actions} == {name: m.HELP for name, m in SUBCOMMANDS.items()}


def test_a_bvh_to_glb_conversion_leaves_out_importlib_metadata_and_message_helpers(
        tmp_path: Path, modules_after: Callable[[str], set[str]]) -> None:
    out = tmp_path / "w.glb"
    loaded = modules_after(f"import io\nfrom mocapcompress.cli import main\n"
                           f"assert main(['convert', {str(ROOT / 'fixtures' / 'walk.bvh')!r}, {str(out)!r}], "
                           "io.StringIO(), io.StringIO()) == 0")
    assert out.exists()
    unwanted = {"importlib.metadata", "email", "zipfile", "csv", "tempfile", "difflib", "secrets", "random",
                "mocapcompress.trim"}  # trim only for --frames / --skip-rest-pose
    assert not loaded & unwanted, sorted(loaded & unwanted)
    assert "mocapcompress.host.discovery" in loaded


def test_help_leaves_out_dataclasses_and_importlib_metadata(modules_after: Callable[[str], set[str]]) -> None:
    loaded = modules_after("import io\nfrom mocapcompress.cli import main\n"
                           "assert main(['--help'], io.StringIO(), io.StringIO()) == 0")
    assert not loaded & {"dataclasses", "inspect", "importlib.metadata", "difflib"}, loaded


@pytest.mark.parametrize("as_program", [True, False])
def test_the_exit_collections_are_left_out_once_main_ran_as_the_program(tmp_path: Path, as_program: bool) -> None:
    # An exit handler registered before main() runs after main's gc.freeze (LIFO): it sees the objects frozen,
    # and files written at exit still reach the disk. A program calling main with its own arguments keeps its exit.
    marker = tmp_path / "at-exit.txt"
    call = ("sys.argv = ['mocapcompress', '--help']\nassert main(None, io.StringIO(), io.StringIO()) == 0\n"
            if as_program else "assert main(['--help'], io.StringIO(), io.StringIO()) == 0\n")
    code = ("import atexit, gc, io, sys\n"
            f"atexit.register(lambda: open({str(marker)!r}, 'w').write(str(gc.get_freeze_count() > 0)))\n"
            "from mocapcompress.cli import main\n" + call + call)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert marker.read_text() == str(as_program)
