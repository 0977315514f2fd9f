"""mypy and ruff find nothing in the package and the built-in plugins.

Both are test dependencies (the ``test`` extra), so the README's plain ``pytest`` runs them
in CI; their settings are in ``pyproject.toml`` (``[tool.mypy]``, ``[tool.ruff]``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TREES = ["mocapcompress", "plugins"]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    # From the project root so that both tools read its pyproject.toml.
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_mypy_finds_nothing() -> None:
    done = _run("mypy", *TREES)
    assert done.returncode == 0, f"mypy:\n{done.stdout}{done.stderr}"


def test_ruff_finds_nothing() -> None:
    done = _run("ruff", "check", "--no-cache", "--output-format", "concise", *TREES)
    assert done.returncode == 0, f"ruff:\n{done.stdout}{done.stderr}"
