"""The package's layers: no import circle, and no import from a lower layer up to a higher one.

Every ``import`` counts, at module level or inside a function, and under
``TYPE_CHECKING`` too: a lazy import back up is still a dependency, only a hidden one.
docs/architecture.md describes the layers this test holds the code to.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "mocapcompress"

#: Lowest first. A module may import its own layer and the ones below it, never above.
LAYERS: list[tuple[str, ...]] = [
    ("errors", "model", "rotations", "euler", "atomic", "jsonvalue", "figure", "scratch", "threads"),  # data
    ("kinematics", "units", "contacts", "orientation", "trim", "alignment"),  # math on the data
    ("metrics",),  # error of a reconstruction against the original
    ("host",),  # hookspecs, options, plugin manager, registry
    ("compression",),  # settings, pipeline, stages, methods
    ("plot",),  # the data behind each picture, and its drawing
    ("conversion",),  # read / write / convert
    ("batching", "bench", "testing", "viewer"),  # many files; comparisons; plugin authors' helpers; the web page
    ("cli",),  # the command line
    ("", "__main__"),  # the package itself: its public surface
]


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(name: str, path: Path) -> set[str]:
    """Modules of this package that ``name`` imports, anywhere in its source."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            # `from pkg import sub` imports the module pkg.sub when there is one
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
        else:
            continue
        out.update(t for t in targets if t in MODULES and t != name)
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(name: str) -> int:
    top = name.split(".")[1] if "." in name else ""
    for i, members in enumerate(LAYERS):
        if top in members:
            return i
    raise AssertionError(f"{name}: not in any layer of tests/test_layers.py (add it to LAYERS and the docs)")


def test_every_module_has_a_layer():
    for name in MODULES:
        _layer(name)


def test_no_import_goes_up_a_layer():
    upward = sorted(f"{a} -> {b}" for a, deps in GRAPH.items() for b in deps if _layer(b) > _layer(a))
    assert upward == []


def test_no_import_circles():
    # Tarjan's strongly connected components: any component with more than one module is a circle.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(GRAPH[v]):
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
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert circles == []


def test_the_registry_depends_on_the_plugin_manager_not_back():
    assert "mocapcompress.host.manager" in GRAPH["mocapcompress.host.registry"]
    assert "mocapcompress.host.registry" not in GRAPH["mocapcompress.host.manager"]


def test_the_checker_sees_lazy_and_relative_imports(tmp_path):
    # The test above is only as good as the import finder: check it on a module written for it.
    src = tmp_path / "probe.py"
    src.write_text("from . import metrics\n"
                   "def f():\n    from mocapcompress.compression import pipeline\n"
                   "if False:\n    import mocapcompress.cli.main\n")
    found = _imports("mocapcompress.probe", src)
    assert {"mocapcompress.metrics", "mocapcompress.compression.pipeline", "mocapcompress.cli.main"} <= found
