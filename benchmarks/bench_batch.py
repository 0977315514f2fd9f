"""Batch conversion wall time: in-process (-j 1), process pool (-j 2), Dask LocalCluster (2 workers).

Usage::

    python benchmarks/bench_batch.py [REPEATS] [--to FORMAT]

Converts every CMU BVH clip listed in ../shared/data/MANIFEST.tsv (read in
place; outputs go to a temporary folder) with the default compression method,
in one run per configuration, repeated REPEATS times (default 3; the best and
the median are reported, with the load average: the machine may be shared). Dask is measured twice: end to end (``dask="local"``: cluster
start, conversion, shutdown), and on an already running cluster whose
workers have imported mocapcompress and loaded its plugins, with the cluster
start, the worker warm-up and the shutdown timed on their own; the
difference is the overhead of starting Dask. Every configuration must produce the same bytes as
-j 1.
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import mocapcompress
from mocapcompress.batching.run import batch
from mocapcompress.compression.pipeline import DEFAULT_METHOD

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def cmu_clips() -> list[Path]:
    """The BVH files whose provenance in MANIFEST.tsv is the CMU database."""
    with open(DATA / "MANIFEST.tsv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    return sorted(DATA / r["local_path"] for r in rows
                  if r["local_path"].startswith("bvh/") and "CMU" in r["license_note"])


def _tree(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and not p.name.startswith(".")}


def _warm_worker() -> int:
    """Import the host and load every plugin, as a worker's first job would."""
    from mocapcompress.host.registry import get_registry

    return len(get_registry().readers)


def _timed(fn) -> tuple[float, object]:
    t0 = time.perf_counter()
    value = fn()
    return time.perf_counter() - t0, value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("repeats", nargs="?", type=int, default=3)
    ap.add_argument("--to", default="bvh")
    args = ap.parse_args()
    import distributed

    clips = cmu_clips()
    frames = 0
    for clip in clips:
        frames += mocapcompress.read(clip).num_frames
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{len(clips)} CMU clips, {frames} frames, -> {args.to}, method {DEFAULT_METHOD!r}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}, distributed {distributed.__version__}")

    times: dict[str, list[float]] = {k: [] for k in ("j1", "j2", "dask_e2e", "dask_start", "dask_warm", "dask_run", "dask_stop")}
    work = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        for rep in range(args.repeats):
            outs = {k: work / f"{k}{rep}" for k in ("j1", "j2", "dask_e2e", "dask_run")}
            t, results = _timed(lambda: batch(clips, outs["j1"], args.to, jobs=1))
            assert all(r.ok for r in results), [r.error for r in results if not r.ok]
            times["j1"].append(t)
            times["j2"].append(_timed(lambda: batch(clips, outs["j2"], args.to, jobs=2))[0])
            times["dask_e2e"].append(_timed(lambda: batch(clips, outs["dask_e2e"], args.to, dask="local", jobs=2))[0])
            t, cluster = _timed(lambda: distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR))
            t2, client = _timed(lambda: distributed.Client(cluster))
            times["dask_start"].append(t + t2)
            times["dask_warm"].append(_timed(lambda: client.run(_warm_worker))[0])
            times["dask_run"].append(_timed(lambda: batch(clips, outs["dask_run"], args.to, dask=cluster.scheduler_address))[0])
            times["dask_stop"].append(_timed(lambda: (client.close(), cluster.close()))[0])
            reference = _tree(outs["j1"])
            for name, out in outs.items():
                tree = _tree(out)
                differ = sorted(k for k in reference.keys() | tree.keys() if reference.get(k) != tree.get(k))
                assert not differ, f"{name} differs from -j 1 in {differ}"
    finally:
        shutil.rmtree(work)

    med = {k: statistics.median(v) for k, v in times.items()}
    best = {k: min(v) for k, v in times.items()}
    print(f"\n{args.repeats} runs (all outputs byte-identical to -j 1); load average after: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print("| configuration | best s | median s | speed-up vs -j 1 (best) | files/s (best) |")
    print("|---|--:|--:|--:|--:|")
    rows = [
        ("-j 1 (in-process)", "j1"),
        ("-j 2 (process pool)", "j2"),
        ("--dask local, 2 workers, end to end", "dask_e2e"),
        ("Dask, 2 workers, cluster running and warm", "dask_run"),
    ]
    for label, k in rows:
        print(f"| {label} | {best[k]:.2f} | {med[k]:.2f} | {best['j1'] / best[k]:.2f}x | {len(clips) / best[k]:.1f} |")
    print(f"\nbest (median): LocalCluster + Client start {best['dask_start']:.2f} ({med['dask_start']:.2f}) s; "
          f"worker warm-up (import, plugins) {best['dask_warm']:.2f} ({med['dask_warm']:.2f}) s; "
          f"shutdown {best['dask_stop']:.2f} ({med['dask_stop']:.2f}) s; "
          f"end to end minus warm run {best['dask_e2e'] - best['dask_run']:.2f} ({med['dask_e2e'] - med['dask_run']:.2f}) s")
    print("raw:", {k: [round(x, 3) for x in v] for k, v in times.items()})


if __name__ == "__main__":
    main()
