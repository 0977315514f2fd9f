"""Shared fixtures: the real-data folder, a clean plugin state per test, and Node.js for the glTF client checks."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from mocapcompress.host import manager as plugins

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
JS = Path(__file__).resolve().parent / "js"
SHARED_DATA = ROOT.parent / "shared" / "data"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if SHARED_DATA.is_dir():
        return
    if os.environ.get("MOCAPCOMPRESS_REQUIRE_REALDATA") == "1":
        # CI has the data: its absence there means the acceptance tests would silently not run.
        raise pytest.UsageError(f"MOCAPCOMPRESS_REQUIRE_REALDATA=1 but {SHARED_DATA} is absent")
    skip = pytest.mark.skip(reason=f"real data folder {SHARED_DATA} is absent")
    for item in items:
        if "realdata" in item.keywords:
            item.add_marker(skip)


# What the Node-based checks say when they skip because Node or its packages are missing.
NODE_MISSING = ("Node.js is not installed", "tests/js/node_modules")
# What the browser checks (tests/test_viewer*.py) say when they skip because chromium is missing.
BROWSER_MISSING = ("chromium is not installed",)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    """With MOCAPCOMPRESS_REQUIRE_NODE=1 (CI), a Node-based check may not skip for want of Node."""
    outcome = yield
    report = outcome.get_result()
    if not report.skipped:
        return
    reason = str(report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr)
    if "node" in item.keywords and os.environ.get("MOCAPCOMPRESS_REQUIRE_NODE") == "1":
        if any(marker in reason for marker in NODE_MISSING):
            report.outcome = "failed"
            report.longrepr = f"Node-based check skipped in CI, where it must run: {reason}"
    # With MOCAPCOMPRESS_REQUIRE_BROWSER=1 (CI), a browser check may not skip for want of chromium.
    if "browser" in item.keywords and os.environ.get("MOCAPCOMPRESS_REQUIRE_BROWSER") == "1":
        if any(marker in reason for marker in BROWSER_MISSING):
            report.outcome = "failed"
            report.longrepr = f"browser check skipped in CI, where it must run: {reason}"


@pytest.fixture
def thread_starts(monkeypatch: pytest.MonkeyPatch) -> list[threading.Thread]:
    """The threads started during the test, in order (``threading.Thread.start`` counted, then run)."""
    started: list[threading.Thread] = []
    real_start = threading.Thread.start

    def counting_start(self: threading.Thread) -> None:
        started.append(self)
        real_start(self)

    monkeypatch.setattr(threading.Thread, "start", counting_start)
    return started


@pytest.fixture
def modules_after() -> Callable[[str], set[str]]:
    """A function running Python ``code`` in a fresh interpreter (in the checkout) that gives the names of
    the modules it had imported when it ended."""

    def run(code: str) -> set[str]:
        script = code + "\nimport sys\nprint(' '.join(sorted(sys.modules)))\n"
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
        assert done.returncode == 0, done.stderr
        return set(done.stdout.split())

    return run


@pytest.fixture
def shared_data() -> Path:
    """``../shared/data`` beside the checkout (read-only: write outputs to tmp_path)."""
    return SHARED_DATA


@pytest.fixture
def fixtures_dir() -> Path:
    return FIXTURES


@pytest.fixture(autouse=True)
def _fresh_plugins(monkeypatch: pytest.MonkeyPatch):
    """Each test sees the plugins of its own environment (env vars, installed dists)."""
    plugins.reset()
    yield
    plugins.reset()


@pytest.fixture(scope="session")
def node() -> str:
    """The ``node`` executable, with tests/js's glTF-Validator and three.js installed (else the test skips)."""
    exe = shutil.which("node")
    if exe is None:
        pytest.skip("Node.js is not installed: the glTF-Validator and three.js checks need `node` on PATH")
    for pkg in ("gltf-validator", "three"):
        if not (JS / "node_modules" / pkg).is_dir():
            pytest.skip(f"tests/js/node_modules/{pkg} is missing: run `npm ci` in tests/js")
    return exe
