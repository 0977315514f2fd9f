"""Batch conversion acceptance: real CMU files with the real BVH and ASF/AMC plugins.

The shared files are copied into tmp_path at test time (the shared folder is
read-only and never copied into the project).
"""

from __future__ import annotations

import io
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.batching.plan import MANIFEST_NAME
from mocapcompress.batching.run import batch
from mocapcompress.cli import main
from mocapcompress.kinematics import world_positions
from mocapcompress.model import KeyframedClip


def main_batch(argv, out=None, err=None) -> int:
    """``mocapcompress batch ARGV...`` through the real CLI entry point."""
    return main(["batch", *argv], out, err)


def main_batch(argv, out=None, err=None) -> int:
    """``mocapcompress batch ARGV...`` through the real CLI entry point."""
    return main(["batch", *argv], out, err)

pytestmark = pytest.mark.realdata

# Small CMU clips (149-343 frames): MotionBuilder and DAZ skeletons, CRLF and LF.
SMALL = ("02_01.bvh", "02_03_daz.bvh", "09_01_daz.bvh")
ROOT = Path(__file__).resolve().parents[1]


def _real_library(shared: Path, root: Path, folders: int = 1) -> list[Path]:
    """Copies of the SMALL clips: ``root/a.bvh``, ``root/sub/b.bvh``, ... in ``folders`` folders."""
    copied = []
    for i in range(folders):
        for k, name in enumerate(SMALL):
            rel = Path(f"set{i}") if folders > 1 else Path()
            dst = root / rel / ("sub" if k == 2 else "") / name
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shared / "bvh" / name, dst)
            copied.append(dst)
    return copied


def _tree(out: Path) -> dict[str, bytes]:
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and not p.name.startswith(".mocapcompress-batch")
    }


def _partials(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if ".part" in p.name]


def test_real_and_broken_files(shared_data: Path, tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    good = _real_library(shared_data, lib)
    source = (shared_data / "bvh" / SMALL[0]).read_bytes()
    broken = {
        "garbage.bvh": b"this is not a BVH file\n",
        "sub/empty.bvh": b"",
        "sub/truncated.bvh": source[: len(source) * 2 // 3],  # cut inside the MOTION block
        "sub/no_motion.bvh": source[: source.index(b"MOTION")],
    }
    for rel, data in broken.items():
        (lib / rel).write_bytes(data)
    out = tmp_path / "out"
    err = io.StringIO()
    code = main_batch([str(lib), "--out", str(out), "--to", "bvh", "-j", "2", "--compress-option", "fit=false",
                       "--report", str(tmp_path / "report.json")], io.StringIO(), err)  # original poses, checked below
    assert code == 1

    results = {Path(r["src"]).relative_to(lib).as_posix(): r for r in json.loads((tmp_path / "report.json").read_text())["results"]}
    assert set(results) == {p.relative_to(lib).as_posix() for p in good} | set(broken)
    for rel in broken:
        r = results[rel]
        assert r["status"] == "failed"
        # One line, from the reader, naming the file (FormatError: path:line:col: message).
        assert r["error"].startswith(str(lib / rel)) and "\n" not in r["error"]
        assert not (out / rel).exists()
        assert f"  {r['error']}" in err.getvalue()  # listed in the summary's failures
    assert "4 failed" in err.getvalue()

    for path in good:
        rel = path.relative_to(lib).as_posix()
        r = results[rel]
        assert r["status"] == "ok", r
        dense = mc.read(path)
        back = mc.read(out / rel)  # finds its NAME.keys.json sidecar: the sparse clip
        assert isinstance(back, KeyframedClip)
        assert back.num_frames == dense.num_frames == r["frames"]
        assert back.num_keys == r["keys"] and 2 <= r["keys"] < dense.num_frames
        # The key poses are the source poses at the key frames (BVH stores 6 decimals).
        got = world_positions(back.sample(back.keys.astype(float)))
        want = world_positions(dense)[back.keys]
        assert np.abs(got - want).max() < 1e-3 * np.ptp(want[0], axis=0).max()
    assert _partials(out) == []


def _run_cli(args: list[str]) -> subprocess.Popen:
    code = "import sys; from mocapcompress.cli import main; sys.exit(main(['batch', *sys.argv[1:]]))"
    return subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=ROOT)


def _recorded(out: Path) -> int:
    try:
        return (out / MANIFEST_NAME).read_text().count("\n")
    except FileNotFoundError:
        return 0


def test_killed_batch_resumes_to_the_same_outputs(shared_data: Path, tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    files = _real_library(shared_data, lib, folders=8)
    reference = tmp_path / "reference"
    assert all(r.ok for r in batch(lib, reference, "bvh", jobs=1))

    out = tmp_path / "out"
    args = [str(lib), "--out", str(out), "--to", "bvh", "-j", "1", "--progress", "log"]
    proc = _run_cli(args)
    deadline = time.monotonic() + 120
    while _recorded(out) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    done = _recorded(out)
    assert 2 <= done < len(files), f"not killed mid-way ({done} of {len(files)} done)"

    resumed = _run_cli([*args, "--resume"])
    _, stderr = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, stderr.decode()
    log = stderr.decode()
    assert log.count("skipped") >= done  # the completed ones were not redone
    assert f"{done} skipped" in log
    assert _tree(out) == _tree(reference)  # byte for byte, sidecars included
    assert len(_tree(out)) == 2 * len(files)
    assert _partials(out) == []


def test_dask_local_and_process_pool_match_in_process(shared_data: Path, tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    _real_library(shared_data, lib)
    runs = {}
    for name, extra in (("j1", ["-j", "1"]), ("j2", ["-j", "2"]), ("dask", ["--dask", "local"])):
        report = tmp_path / f"{name}.json"
        args = [str(lib), "--out", str(tmp_path / name), "--to", "bvh", "--report", str(report), *extra]
        assert main_batch(args, io.StringIO(), io.StringIO()) == 0, name
        runs[name] = json.loads(report.read_text())["results"]
        assert [r["status"] for r in runs[name]] == ["ok"] * len(SMALL), name
    reference = _tree(tmp_path / "j1")
    assert len(reference) == 2 * len(SMALL)
    assert _tree(tmp_path / "j2") == reference
    assert _tree(tmp_path / "dask") == reference
    stats = [(Path(r["src"]).name, r["frames"], r["keys"], r["max_error"]) for r in runs["j1"]]
    assert [(Path(r["src"]).name, r["frames"], r["keys"], r["max_error"]) for r in runs["dask"]] == stats


def test_dask_scheduler_address(shared_data: Path, tmp_path: Path) -> None:
    import logging

    import distributed  # the test extra installs it
    lib = tmp_path / "lib"
    _real_library(shared_data, lib)
    reference = batch(lib, tmp_path / "j1", "bvh", jobs=1)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        results = batch(lib, tmp_path / "remote", "bvh", dask=cluster.scheduler_address)
        assert [r.keys for r in results] == [r.keys for r in reference]
        # The batch closes its own client only: the cluster keeps serving.
        with distributed.Client(cluster) as client:
            assert client.submit(sum, [1, 2]).result() == 3
    assert _tree(tmp_path / "remote") == _tree(tmp_path / "j1")


def test_dask_local_reports_bad_files_too(shared_data: Path, tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    _real_library(shared_data, lib)
    (lib / "bad.bvh").write_text("HIERARCHY\nROOT\n")
    results = batch(lib, tmp_path / "out", "bvh", dask="local", jobs=2)
    assert sorted(r.status for r in results) == ["failed"] + ["ok"] * len(SMALL)
    bad = next(r for r in results if r.status == "failed")
    assert bad.error.startswith(str(lib / "bad.bvh") + ":")


def test_asf_amc_pairs_in_a_batch(shared_data: Path, tmp_path: Path) -> None:
    lib = tmp_path / "cmu"
    for subject, names in (("02", ("02.asf", "02_01.amc", "02_03.amc")), ("35", ("35.asf", "35_01.amc"))):
        (lib / subject).mkdir(parents=True)
        for name in names:
            shutil.copyfile(shared_data / "asfamc" / name, lib / subject / name)
    results = batch(lib, tmp_path / "out", "bvh", jobs=2)
    assert sorted(Path(r.src).relative_to(lib).as_posix() for r in results) == [
        "02/02_01.amc", "02/02_03.amc", "35/35_01.amc"]  # skeletons are not jobs
    assert all(r.ok for r in results), [r.error for r in results]
    assert sorted(_tree(tmp_path / "out")) == [
        "02/02_01.bvh", "02/02_01.keys.json", "02/02_03.bvh", "02/02_03.keys.json",
        "35/35_01.bvh", "35/35_01.keys.json"]
    assert {Path(r.src).name: r.frames for r in results} == {"02_01.amc": 343, "02_03.amc": 173, "35_01.amc": 358}
    assert {r.error_unit for r in results} == {"cm"}  # ASF units are known
    back = mc.read(tmp_path / "out" / "02" / "02_01.bvh")
    assert back.num_frames == 343


def test_amc_reader_options_pass_through(shared_data: Path, tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    lib.mkdir()
    shutil.copyfile(shared_data / "asfamc" / "02_03.amc", lib / "walk.amc")  # no 02.asf beside it
    shutil.copyfile(shared_data / "bvh" / SMALL[0], lib / "clip.bvh")
    (failed,) = [r for r in batch(lib, tmp_path / "a", "bvh", jobs=1) if Path(r.src).name == "walk.amc"]
    assert failed.status == "failed"
    skeleton = str(shared_data / "asfamc" / "02.asf")
    # 'skeleton' goes to the AMC reader only: the BVH reader does not declare it.
    results = batch(lib, tmp_path / "b", "bvh", jobs=1, read_options={"skeleton": skeleton, "fps": "60"})
    assert [r.status for r in results] == ["ok", "ok"], [r.error for r in results]
    assert mc.read(tmp_path / "b" / "walk.bvh").fps == 60
    # The same through the CLI shortcuts.
    args = [str(lib), "--out", str(tmp_path / "c"), "--to", "bvh", "-j", "1", "--skeleton", skeleton, "--fps", "60"]
    assert main_batch(args, io.StringIO(), io.StringIO()) == 0
    assert _tree(tmp_path / "c") == _tree(tmp_path / "b")


def test_resume_redoes_a_job_whose_side_file_or_skeleton_changed(tmp_path: Path, fixtures_dir: Path) -> None:
    """Every file a job wrote (the sidecar too) and read (the ASF too) is part of 'completed'."""
    from mocapcompress.batching.run import batch

    src = tmp_path / "src"
    src.mkdir()
    for name in ("acclaim.asf", "acclaim_01.amc"):
        shutil.copy(fixtures_dir / name, src / name)
    out = tmp_path / "out"
    first = batch([src], out, "bvh", method="uniform", ratio=0.7, jobs=1)
    assert [r.status for r in first] == ["ok"]
    sidecar = out / "acclaim_01.keys.json"
    assert sidecar.exists() and str(sidecar) in first[0].outputs and str(src / "acclaim.asf") in first[0].inputs
    assert [r.status for r in batch([src], out, "bvh", method="uniform", ratio=0.7, jobs=1, resume=True)] == ["skipped"]

    sidecar.unlink()  # an incomplete output: the BVH without its sidecar
    assert [r.status for r in batch([src], out, "bvh", method="uniform", ratio=0.7, jobs=1, resume=True)] == ["ok"]
    assert sidecar.exists()

    asf = src / "acclaim.asf"  # the skeleton the job read changed
    asf.write_text(asf.read_text() + "\n# edited\n")
    assert [r.status for r in batch([src], out, "bvh", method="uniform", ratio=0.7, jobs=1, resume=True)] == ["ok"]
