"""All-or-nothing output."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mocapcompress.atomic import OutputStage


def test_commit_moves_all_files_with_normal_permissions(tmp_path: Path) -> None:
    a, b = tmp_path / "a.gltf", tmp_path / "a.bin"
    with OutputStage() as stage:
        stage(a).write_text("A")
        stage(b).write_text("B")
        assert not a.exists() and not b.exists()
        assert stage(a).suffix == ".gltf"  # the final suffix stays last
    assert a.read_text() == "A" and b.read_text() == "B"
    umask = os.umask(0)
    os.umask(umask)
    assert a.stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "a.gltf"]


def test_failure_leaves_existing_file_untouched_and_no_temporaries(tmp_path: Path) -> None:
    target = tmp_path / "out.bvh"
    target.write_text("precious")
    with pytest.raises(RuntimeError):
        with OutputStage() as stage:
            stage(target).write_text("half")
            raise RuntimeError("writer crashed")
    assert target.read_text() == "precious"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bvh"]
