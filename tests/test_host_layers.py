"""The plugin host is a lower layer: it imports nothing above it, and nothing in it imports in a circle.

Imports are read from the source with ``ast``, at any depth: one inside a function
(a "lazy" import) or under ``if TYPE_CHECKING`` counts like one at the top, because a
lazy import back is still a dependency back.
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
HOST = "mocapcompress.host"
# The layers above the host: it may use none of them (the built-in plugins' modules are
# loaded through entry points, by name, never imported).
UPPER = ("mocapcompress.compression", "mocapcompress.conversion", "mocapcompress.batching",
         "mocapcompress.cli", "mocapcompress.plot")


def _modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name)."""
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        found[".".join(parts)] = path
    return found


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its source."""
    is_package = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package, one level up per extra dot
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                # "from pkg import sub" imports the submodule pkg.sub when there is one
                sub = f"{module}.{alias.name}"
                out.add(sub if sub in modules else module)
    return {m for m in out if m in modules}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module, or a module importing itself (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_lazy_import_back(tmp_path: Path) -> None:
    """The checks below can fail: a function-level import back is an edge, and edges both ways a cycle."""
    probe = tmp_path / "manager.py"
    probe.write_text("import os\n\ndef reset():\n    from mocapcompress.host import registry\n")
    known = {"mocapcompress.host.registry": PACKAGE / "host" / "registry.py"}
    assert _imports("mocapcompress.host.manager", probe, known) == {"mocapcompress.host.registry"}
    graph = {"a": {"b"}, "b": {"a"}, "c": {"a"}, "d": {"d"}}
    assert _cycles(graph) == [["a", "b"], ["d"]]


def test_no_import_cycle_goes_through_the_host() -> None:
    graph = _graph()
    through_host = [c for c in _cycles(graph) if any(m.startswith(HOST) for m in c)]
    assert through_host == []
    # the direction is registry -> manager, never back
    assert "mocapcompress.host.manager" in graph["mocapcompress.host.registry"]
    assert "mocapcompress.host.registry" not in graph["mocapcompress.host.manager"]


def test_the_host_imports_no_layer_above_it() -> None:
    graph = _graph()
    upward = {
        name: sorted(m for m in deps if m.startswith(UPPER))
        for name, deps in graph.items()
        if name.startswith(HOST)
    }
    assert {name: deps for name, deps in upward.items() if deps} == {}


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
