"""Hostile and odd runs: a killed batch or convert, a batch into its own source folder, a misspelt plugin name.

Every input is generated here (see docs/hardening.md).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.batching.run import batch
from mocapcompress.errors import MocapError
from mocapcompress.testing import make_clip

ROOT = Path(__file__).resolve().parents[1]


def _library(folder: Path, n: int, frames: int = 400) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    mc.write(folder / "c0.bvh", make_clip(frames=frames))
    data = (folder / "c0.bvh").read_bytes()
    for i in range(1, n):
        (folder / f"c{i}.bvh").write_bytes(data)
    return folder


def _children(pid: int) -> set[int]:
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(entry))
    return out


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="worker pids are found through /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_batch_leaves_no_worker_and_resume_runs(tmp_path: Path, sig: signal.Signals) -> None:
    lib = _library(tmp_path / "lib", 12, frames=600)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mocapcompress", "batch", str(lib), "--out", str(out), "--to", "usda", "-j", "2",
           "--progress", "none", "-q"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: set[int] = set()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(workers) < 2:
        workers |= _children(proc.pid)
        time.sleep(0.05)
    assert workers, "the batch started no worker"
    proc.send_signal(sig)
    proc.wait(timeout=60)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_running(w) for w in workers):
        time.sleep(0.1)
    assert not any(_running(w) for w in workers), "a worker outlived the batch"
    resumed = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert len(list(out.glob("*.usda"))) == 12
    assert not [p for p in out.iterdir() if ".part" in p.name or ".old" in p.name]


def test_a_stale_lock_of_a_dead_batch_does_not_block(tmp_path: Path) -> None:
    import fcntl

    lib = _library(tmp_path / "lib", 2, frames=20)
    out = tmp_path / "out"
    out.mkdir()
    dead = os.fork()
    if dead == 0:
        os._exit(0)
    os.waitpid(dead, 0)
    lock = out / ".mocapcompress-batch.lock"
    lock.write_text(f"{dead}\n")
    # An orphan still holding the old lock file (as a worker that ignored its parent's death would).
    r, w = os.pipe()
    holder = os.fork()
    if holder == 0:
        fh = open(lock, "a")
        fcntl.flock(fh, fcntl.LOCK_EX)
        os.write(w, b"x")
        time.sleep(30)
        os._exit(0)
    os.read(r, 1)
    try:
        results = batch(lib, out, "bvh", jobs=1)
        assert [x.status for x in results] == ["ok", "ok"]
    finally:
        os.kill(holder, signal.SIGKILL)
        os.waitpid(holder, 0)


def test_a_live_batchs_lock_still_blocks(tmp_path: Path) -> None:
    from mocapcompress.batching.plan import OutputLock

    lib = _library(tmp_path / "lib", 1, frames=20)
    out = tmp_path / "out"
    out.mkdir()
    with OutputLock(out):
        with pytest.raises(MocapError, match=rf"another batch is writing into this folder \(process {os.getpid()}\)"):
            batch(lib, out, "bvh", jobs=1)


@pytest.mark.parametrize("where", ["same", "parent"])
def test_out_equal_to_or_holding_a_source_folder_is_a_clear_error(tmp_path: Path, where: str) -> None:
    lib = _library(tmp_path / "lib" / "sub", 2, frames=20)
    out = lib if where == "same" else tmp_path / "lib"
    with pytest.raises(MocapError, match="the output folder (is|holds) the source folder"):
        batch(lib, out, "glb", jobs=1)
    assert sorted(p.name for p in lib.iterdir()) == ["c0.bvh", "c1.bvh"]


def test_files_named_one_by_one_may_be_written_beside_themselves(tmp_path: Path) -> None:
    lib = _library(tmp_path / "lib", 1, frames=20)
    results = batch([lib / "c0.bvh"], lib, "usda", jobs=1)
    pytest.importorskip("pxr")
    assert [r.status for r in results] == ["ok"] and (lib / "c0.usda").is_file()


def test_a_misspelt_disabled_plugin_is_warned_about_with_a_suggestion(monkeypatch: pytest.MonkeyPatch) -> None:
    from mocapcompress.host import manager

    monkeypatch.setenv("MOCAPCOMPRESS_DISABLE_PLUGINS", "mocapcompress-bhv")
    manager.reset()
    try:
        with pytest.warns(UserWarning,
                          match="no plugin is named 'mocapcompress-bhv'.*did you mean 'mocapcompress-bvh'"):
            manager.get_plugin_manager()
    finally:
        monkeypatch.delenv("MOCAPCOMPRESS_DISABLE_PLUGINS")
        manager.reset()


SLOW_CONVERT = """
import sys, time
import mocapcompress_bvh._write as w
real = w.bvh_chunks
def slow(*args, **kwargs):
    for chunk in real(*args, **kwargs):
        yield chunk
        print("writing", flush=True)
        time.sleep(60)
w.bvh_chunks = slow
from mocapcompress.cli.main import main
sys.exit(main(["convert", "-q", "--method", "none", sys.argv[1], sys.argv[2]]))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_terminated_convert_leaves_no_part_file(tmp_path: Path, sig: signal.Signals) -> None:
    src = tmp_path / "in.bvh"
    mc.write(src, make_clip(frames=30))
    out = tmp_path / "out" / "o.bvh"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CONVERT, str(src), str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    assert [p.name for p in out.parent.iterdir()][0].endswith(".part.bvh")
    proc.send_signal(sig)
    assert proc.wait(timeout=30) == 128 + sig
    assert list(out.parent.iterdir()) == []


def test_a_killed_converts_part_file_is_swept_by_the_next_run(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    mc.write(src, make_clip(frames=30))
    out = tmp_path / "out" / "o.bvh"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CONVERT, str(src), str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    proc.kill()
    proc.wait(timeout=30)
    assert len(list(out.parent.iterdir())) == 1  # the hidden .part of the killed writer
    mc.convert(src, out, method="none")
    assert [p.name for p in out.parent.iterdir()] == ["o.bvh"]
    assert np.isfinite(mc.read(out).rotations).all()


def test_an_amc_timeline_beyond_memory_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mocapcompress.errors import FormatError

    fixtures = ROOT / "fixtures"
    monkeypatch.setenv("MOCAPCOMPRESS_MEMORY_LIMIT", "2000")
    amc = tmp_path / "acclaim_01.amc"
    amc.write_bytes((fixtures / "acclaim_01.amc").read_bytes())
    (tmp_path / "acclaim.asf").write_bytes((fixtures / "acclaim.asf").read_bytes())
    with pytest.raises(FormatError,
                       match=r"frames x \d+ joints would need about .* more than the 2 KB available") as info:
        mc.read(amc)
    assert str(info.value).startswith(f"{amc}:")


def test_an_amc_frame_number_of_4400_digits_is_a_format_error(tmp_path: Path) -> None:
    from mocapcompress.errors import FormatError

    fixtures = ROOT / "fixtures"
    amc = tmp_path / "acclaim_01.amc"
    text = (fixtures / "acclaim_01.amc").read_text()
    amc.write_text(text.replace("\n1\n", "\n" + "9" * 4400 + "\n", 1))
    (tmp_path / "acclaim.asf").write_bytes((fixtures / "acclaim.asf").read_bytes())
    with pytest.raises(FormatError, match=r"\(4400 digits\) is too large") as info:
        mc.read(amc)
    assert re.match(rf"{re.escape(str(amc))}:\d+:1: ", str(info.value))
