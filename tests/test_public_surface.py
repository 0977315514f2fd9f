"""The public surface a plugin builds on, and the version's one home.

(The host's place in the layers, and the absence of import circles through it, are
checked with the rest of the package in tests/test_layers.py.)
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import mocapcompress as mc

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mocapcompress"


# ----------------------------------------------------------------------------------------------
# The public surface


def test_every_public_name_exists_and_the_math_modules_are_there() -> None:
    missing = [n for n in mc.__all__ if not hasattr(mc, n)]
    assert missing == []
    for module in ("rotations", "model", "errors", "units", "kinematics", "euler"):
        assert module in mc.__all__ and getattr(mc, module).__name__ == f"mocapcompress.{module}"
    for name in ("Reader", "Writer", "Compressor", "Option", "hookimpl", "Clip", "KeyframedClip", "Skeleton",
                 "MocapError", "FormatError", "PluginError"):
        assert name in mc.__all__
    assert mc.hookimpl is __import__("mocapcompress.host.hookspecs", fromlist=["hookimpl"]).hookimpl


def test_the_example_plugin_imports_only_the_public_surface() -> None:
    source = ROOT / "examples" / "mocapcompress-jsonpose" / "mocapcompress_jsonpose" / "__init__.py"
    used = set()
    for node in ast.walk(ast.parse(source.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mocapcompress"):
            if node.module == "mocapcompress":
                assert {a.name for a in node.names} <= set(mc.__all__), ast.unparse(node)
            used.add(node.module)
    public_modules = {"mocapcompress", *(f"mocapcompress.{m}" for m in ("rotations", "model", "errors", "units",
                                                                         "kinematics", "euler"))}
    assert used and used <= public_modules


def test_version_comes_from_the_installed_metadata_of_pyproject() -> None:
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert mc.__version__ == metadata.version("mocapcompress") == declared


def test_version_without_an_installed_distribution() -> None:
    script = (
        "import importlib.metadata as m\n"
        "def missing(name):\n"
        "    raise m.PackageNotFoundError(name)\n"
        "m.version = missing\n"
        "import mocapcompress\n"
        "print(mocapcompress.__version__)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.strip() == "0+unknown"
