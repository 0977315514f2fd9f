"""Helpers shared by the benchmark scripts (run them as ``python benchmarks/bench_*.py``)."""

from __future__ import annotations

import csv
import json
import struct
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: ``../shared/data`` beside the checkout.
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
#: gltfpack from the Node tools of the tests (``cd tests/js && npm ci``).
GLTFPACK = Path(__file__).resolve().parents[1] / "tests" / "js" / "node_modules" / ".bin" / "gltfpack"
#: ``-kn`` keeps the joint names, so an engine (and these benchmarks) can bind the animation.
GLTFPACK_FLAGS = ("-kn",)
#: Errors in these tables are cm on a body this tall (error / body height x 170).
BODY_CM = 170.0
#: The checkout these scripts belong to.
ROOT = Path(__file__).resolve().parents[1]
#: gltfpack's input, our every-frame .glb (``method="none"``) written lossless: float32 rotations, every key of
#: every channel (the writer's defaults would quantise rotations and drop per-channel keys before gltfpack sees them).
EVERY_OPTIONS: dict[str, Any] = {"quantize": False, "channel_tolerance": 0.0}


def cmu_clips(shared: Path = SHARED) -> list[Path]:
    """The BVH files whose provenance in MANIFEST.tsv is the CMU Graphics Lab database (27 here)."""
    manifest = shared / "MANIFEST.tsv"
    if not manifest.is_file():
        return []
    with open(manifest, encoding="utf-8", newline="") as fh:
        rows = [r for r in csv.reader(fh, delimiter="\t") if r and r[0].startswith("bvh/")]
    return sorted(shared / r[0] for r in rows if "CMU Graphics Lab" in r[-1])



def best(fn: Callable[[], object], repeats: int, clock: Callable[[], float] = time.perf_counter) -> float:
    """The shortest of ``repeats`` runs of ``fn``, in seconds of ``clock``.

    The minimum is the least disturbed run; pass ``time.process_time`` for CPU
    time on a machine shared with other jobs.
    """
    times = []
    for _ in range(repeats):
        start = clock()
        fn()
        times.append(clock() - start)
    return min(times)


def put_section(results: Path, heading: str, text: str) -> None:
    """Replace the section of ``results`` (a RESULTS.md) that starts at the line ``heading`` with
    ``text``, up to the next ``## `` heading (other scripts' sections untouched), or append it."""
    old = results.read_text(encoding="utf-8")  # re-read now: other engineers append their own sections
    start = old.find(heading)
    if start < 0:
        new = old.rstrip("\n") + "\n\n" + text
    else:
        end = old.find("\n## ", start + len(heading))
        new = old[:start] + text + ("" if end < 0 else "\n" + old[end + 1:])
    results.write_text(new, encoding="utf-8")


def glb_json(path: Path) -> dict[str, Any]:
    """The JSON chunk of a .glb."""
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return dict(json.loads(data[20:20 + length]))


def gltfpack(src: Path, dst: Path, rate: int, cc: bool) -> None:
    """``gltfpack -i src -o dst -kn -af rate [-cc]``: gltfpack's animation resampling at ``rate`` Hz."""
    cmd = [str(GLTFPACK), "-i", str(src), "-o", str(dst), *GLTFPACK_FLAGS, "-af", str(rate)]
    if cc:
        cmd.append("-cc")
    subprocess.run(cmd, check=True, capture_output=True)


def metres_per_unit(path: Path) -> float:
    """The scene unit our writer recorded in a .glb (``asset.extras["mocapcompress:clip"]``)."""
    return float(glb_json(path)["asset"]["extras"]["mocapcompress:clip"]["metres_per_unit"])


def head_commit(root: Path = ROOT) -> str:
    """The checkout's short HEAD, or ``?`` without git."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True).stdout.strip()
    except OSError:
        return "?"
