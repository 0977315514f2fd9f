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


def test_a_failing_rename_puts_every_replaced_file_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    main, side = tmp_path / "walk.gltf", tmp_path / "walk.bin"
    main.write_text("old main")
    side.write_text("old side")
    real_replace = os.replace
    calls = []

    def flaky_replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:  # the second move fails: the first was already done
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    stage = OutputStage()
    stage(main).write_text("new main")
    stage(side).write_text("new side")
    monkeypatch.setattr(os, "replace", flaky_replace)
    with pytest.raises(OSError, match="No space left"):
        stage.commit(last=main)
    monkeypatch.setattr(os, "replace", real_replace)
    assert main.read_text() == "old main" and side.read_text() == "old side"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.bin", "walk.gltf"]
    assert calls[0] == side  # the side file moves before the main file


def test_removal_happens_only_with_a_successful_commit(tmp_path: Path) -> None:
    stale = tmp_path / "walk.keys.json"
    stale.write_text("{}")
    with pytest.raises(RuntimeError):
        with OutputStage() as stage:
            stage(tmp_path / "walk.bvh").write_text("dense")
            stage.remove(stale)
            raise RuntimeError("writer crashed")
    assert stale.exists() and not (tmp_path / "walk.bvh").exists()
    with OutputStage() as stage:
        stage(tmp_path / "walk.bvh").write_text("dense")
        stage.remove(stale)
    assert not stale.exists() and (tmp_path / "walk.bvh").read_text() == "dense"


def test_a_folder_in_the_way_fails_before_anything_moves(tmp_path: Path) -> None:
    main = tmp_path / "out.bvh"
    main.write_text("old")
    (tmp_path / "out.keys.json").mkdir()
    stage = OutputStage()
    stage(main).write_text("new")
    with pytest.raises(IsADirectoryError):
        stage(tmp_path / "out.keys.json")
    stage.discard()
    assert main.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bvh", "out.keys.json"]


def test_a_file_asked_first_is_moved_before_the_main_file_and_the_others(tmp_path, monkeypatch):
    from mocapcompress import atomic

    moved = []
    real = atomic.os.replace
    monkeypatch.setattr(atomic.os, "replace", lambda src, dst: (moved.append(Path(dst).name), real(src, dst)))
    stage = atomic.OutputStage()
    for name in ("a.bin", "main.gltf", "z.txt"):
        stage(tmp_path / name).write_text(name)
    stage.first(tmp_path / "main.gltf")
    stage.commit(last=tmp_path / "main.gltf")
    assert moved[0] == "main.gltf" and sorted(moved) == ["a.bin", "main.gltf", "z.txt"]
    moved.clear()
    stage = atomic.OutputStage()
    for name in ("main.gltf", "a.bin"):
        stage(tmp_path / name).write_text(name)
    stage.commit(last=tmp_path / "main.gltf")
    assert moved == ["a.bin", "main.gltf"]  # without it, the main file goes last
