"""Start-up cost: ``import mocapcompress`` and the CLI's argument parsing stay free of heavy imports.

Each check runs in a fresh interpreter, since this test process has long since
imported numpy and the plugins.
"""

from __future__ import annotations

import io
import subprocess
import sys
import time
from pathlib import Path

import pytest

import mocapcompress as mc
from mocapcompress.cli import progress

ROOT = Path(__file__).resolve().parents[1]
#: What must not be loaded before a command needs it: the array stack, the plugins and their format libraries.
HEAVY = ("numpy", "scipy", "pxr", "pygltflib", "pluggy", "matplotlib", "mocapcompress_bvh", "mocapcompress_gltf",
         "mocapcompress_usd", "mocapcompress_asfamc")


def _loaded_after(code: str) -> list[str]:
    """The heavy top-level packages in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    script = code + (
        "\nimport sys\n"
        f"print(' '.join(sorted({{m.partition('.')[0] for m in sys.modules}} & set({HEAVY!r}))))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_import_loads_nothing_heavy() -> None:
    assert _loaded_after("import mocapcompress") == []


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["convert", "--help"], ["batch", "--help"],
                                  ["plot", "saliency", "--help"], ["info", "--help"]])
def test_cli_parsing_and_help_load_nothing_heavy(argv: list[str]) -> None:
    code = f"import io\nfrom mocapcompress.cli import main\nassert main({argv!r}, io.StringIO(), io.StringIO()) == 0"
    assert _loaded_after(code) == []


def test_a_bvh_to_glb_conversion_loads_only_what_it_uses(tmp_path: Path) -> None:
    # No scipy (the default compression is NumPy only), no USD, no ASF/AMC parser: each costs start-up time.
    out = tmp_path / "w.glb"
    code = (f"import io\nfrom mocapcompress.cli import main\n"
            f"assert main(['convert', {str(ROOT / 'fixtures' / 'walk.bvh')!r}, {str(out)!r}], io.StringIO(), "
            "io.StringIO()) == 0")
    loaded = _loaded_after(code)
    assert out.exists()
    assert "scipy" not in loaded and "pxr" not in loaded and "matplotlib" not in loaded, loaded
    assert "pygltflib" not in loaded, loaded  # the writer prints its own JSON; only the reader parses with it
    # Plugins load lazily: registering a format imports its hooks only, a read or write the modules it uses.
    script = code + "\nimport sys\nprint(' '.join(sorted(m for m in sys.modules if m.startswith('mocapcompress_'))))\n"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    modules = set(done.stdout.split())
    assert "mocapcompress_bvh._read" in modules and "mocapcompress_gltf._write" in modules
    unused = {"mocapcompress_bvh._write", "mocapcompress_bvh._sidecar", "mocapcompress_asfamc._read",
              "mocapcompress_asfamc._asf", "mocapcompress_asfamc._amc", "mocapcompress_usd._read",
              "mocapcompress_usd._write"}
    assert not modules & unused, sorted(modules & unused)


def test_the_console_script_path_loads_nothing_heavy_for_help() -> None:
    # ``python -m mocapcompress`` runs the same main() the console script does; -X importtime lists every import.
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "mocapcompress", "--help"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0 and "usage: mocapcompress" in done.stdout
    imported = {line.rsplit("|", 1)[-1].strip().partition(".")[0] for line in done.stderr.splitlines()
                if line.startswith("import time:")}
    assert imported and not imported & set(HEAVY), sorted(imported & set(HEAVY))


def test_a_public_name_imports_its_module_on_first_use() -> None:
    model = _loaded_after("from mocapcompress import Clip\nassert Clip.__module__ == 'mocapcompress.model'")
    assert "numpy" in model and "pluggy" not in model  # the data model, not the plugin machinery
    assert _loaded_after("import mocapcompress as mc\nassert mc.hookimpl.project_name == 'mocapcompress'") == [
        "pluggy"]


def test_every_public_name_resolves_and_is_listed() -> None:
    names = dir(mc)
    for name in mc.__all__:
        assert name in names
        assert getattr(mc, name) is not None
    assert "__version__" in names
    assert mc.Clip is __import__("mocapcompress.model", fromlist=["Clip"]).Clip
    assert mc.read is __import__("mocapcompress.conversion", fromlist=["read"]).read


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        _ = mc.nonexistent  # type: ignore[attr-defined]
    with pytest.raises(ImportError):
        exec("from mocapcompress import nonexistent", {})


# --- progress of a long convert (mocapcompress/cli/progress.py) ---------------------------------


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True

    def fileno(self) -> int:
        return 2


def test_progress_stays_silent_for_a_quick_command(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress, "DELAY", 5.0)
    for stream in (io.StringIO(), _Terminal()):
        with progress.Elapsed(stream, "converting a -> b"):
            pass
        assert stream.getvalue() == ""


def test_progress_plain_lines_off_a_terminal(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(progress, "DELAY", 0.02)
    with open(tmp_path / "log", "w+") as stream:  # a log file: a descriptor, not a terminal
        with progress.Elapsed(stream, "converting a.bvh -> b.glb"):
            time.sleep(0.3)
        stream.seek(0)
        text = stream.read()
    lines = text.splitlines()
    assert lines[0] == "mocapcompress: converting a.bvh -> b.glb ..."
    assert lines[-1].startswith("mocapcompress: converted a.bvh -> b.glb in ") and lines[-1].endswith(" s")
    assert "\r" not in text


def test_progress_leaves_an_in_memory_stream_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress, "DELAY", 0.0)
    stream = io.StringIO()  # captured messages must not depend on how fast the machine is
    with progress.Elapsed(stream, "converting a -> b"):
        time.sleep(0.1)
    assert stream.getvalue() == ""


def test_progress_bar_on_a_terminal_is_cleared_at_the_end(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(progress, "DELAY", 0.02)
    monkeypatch.setenv("TERM", "xterm")
    stream = _Terminal()
    with progress.Elapsed(stream, "converting a.bvh -> b.glb"):
        time.sleep(0.3)
    text = stream.getvalue()
    assert "[" in text and "#####" in text and "converting a.bvh -> b.glb" in text
    assert text.endswith("\r\x1b[K") and "\n" not in text


def test_convert_shows_progress_unless_quiet(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from mocapcompress.cli import main

    monkeypatch.setattr(progress, "DELAY", 0.0)
    src = ROOT / "fixtures" / "walk.bvh"
    for quiet, name in ((False, "a.glb"), (True, "b.glb")):
        with open(tmp_path / f"{name}.err", "w+") as err:
            argv = ["-q"] * quiet + ["convert", str(src), str(tmp_path / name)]
            assert main(argv, io.StringIO(), err) == 0
            err.seek(0)
            text = err.read()
        if quiet:
            assert text == ""
        else:
            assert text.splitlines()[0] == f"mocapcompress: converting walk.bvh -> {name} ..."
