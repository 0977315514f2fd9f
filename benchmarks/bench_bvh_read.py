"""BVH read speed against bare ``numpy.loadtxt`` on the same motion block, in the same run.

    python benchmarks/bench_bvh_read.py [REPEATS] [--long FRAMES]

Files: a generated 10,000-frame, 31-joint BVH (96 channels, like the CMU
conversions) and every CMU file in ``../shared/data/bvh/`` (by the MANIFEST's
licence column). For each: best-of-REPEATS wall time of ``mocapcompress.read``
end to end (file read, hierarchy, motion block, Euler -> quaternions, ``Clip``
validation, unit and up-axis guesses) and of ``np.loadtxt(path, skiprows=header_lines)``
on the same file. Prints a Markdown table; the target (issue 18) is ``read / loadtxt <= 1.2``
on the generated file. Then the reader's stages on the generated file, plain and streamed
(the motion block converted chunk by chunk into the clip's arrays, what the reader does
for blocks of :data:`mocapcompress_bvh._read.STREAM_BYTES` or more).

``--long FRAMES`` also writes a FRAMES-frame BVH (same skeleton) and reads it once in a
fresh process, as the command line does: wall time and peak RSS (``wait4``'s
``ru_maxrss``), against ``np.loadtxt`` of its motion block and the clip's float64
rotation + translation arrays.
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from _common import best, cmu_clips  # benchmarks/_common.py: scripts run from this folder

from mocapcompress import conversion
from mocapcompress.testing import make_clip, make_skeleton

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"


def header_lines(path: Path) -> int:
    with open(path, "rb") as fh:
        for i, line in enumerate(fh, 1):
            if line.lstrip().lower().startswith(b"frame time"):
                return i
    raise ValueError(f"{path}: no Frame Time line")


def generated(folder: Path, frames: int = 10_000) -> Path:
    sk = make_skeleton(chain=6, branches=5)  # 31 joints with channels + 5 end sites
    clip = make_clip(frames=frames, fps=120.0, skeleton=sk)
    path = folder / f"generated_{frames}x31.bvh"
    conversion.write(path, clip, dense=True)
    return path


def stages(path: Path, repeats: int) -> dict[str, float]:
    """Best time of each reader stage (internal functions of the BVH plugin)."""
    from mocapcompress_bvh import _hierarchy, _motion, _read

    data = path.read_bytes()
    src = _hierarchy.Source(str(path), data)
    end = _read.motion_offset(data)
    h = _hierarchy.parse_hierarchy(src, end)
    labels = [""] * h.num_channels
    motion = _motion.parse_motion(src, end, h.num_channels, labels)

    def streamed() -> object:
        frames = _read._Frames(h)
        threshold, _read.STREAM_BYTES = _read.STREAM_BYTES, 0  # stream this block whatever its size
        try:
            m = _motion.parse_motion(src, end, h.num_channels, labels, sink=frames)
        finally:
            _read.STREAM_BYTES = threshold
        return _read._build_clip(h, m.values, 120.0, "x", frames if m.values is None else None)

    return {
        "hierarchy": best(lambda: _hierarchy.parse_hierarchy(src, end), repeats),
        "motion block": best(lambda: _motion.parse_motion(src, end, h.num_channels, labels), repeats),
        "quaternions + Clip": best(lambda: _read._build_clip(h, motion.values, 120.0, "x"), repeats),
        "streamed: motion block + quaternions + Clip": best(streamed, repeats),
    }


_GENERATE = """
import sys
from pathlib import Path
import mocapcompress as mc
from mocapcompress.testing import make_clip, make_skeleton
sk = make_skeleton(chain=6, branches=5)
mc.write(Path(sys.argv[1]), make_clip(frames=int(sys.argv[2]), fps=120.0, skeleton=sk), dense=True)
"""

_ONE_READ = """
import sys, time
import mocapcompress as mc
start = time.perf_counter()
clip = mc.read(sys.argv[1])
print(time.perf_counter() - start, clip.rotations.nbytes + clip.translations.nbytes)
"""


def long_read(path: Path) -> tuple[float, int, int]:
    """One ``mc.read`` of ``path`` in a fresh process: seconds, peak RSS bytes, the clip's array bytes."""
    proc = subprocess.Popen([sys.executable, "-c", _ONE_READ, str(path)], stdout=subprocess.PIPE, cwd=path.parent)
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage
    out = proc.stdout.read().decode().split() if proc.stdout else []
    if os.waitstatus_to_exitcode(status) != 0 or len(out) != 2:
        raise RuntimeError(f"reading {path} failed")
    return float(out[0]), usage.ru_maxrss * 1024, int(out[1])


def motion_block(path: Path) -> bytes:
    """The text after the ``Frame Time:`` line."""
    data = path.read_bytes()
    at = data.lower().index(b"frame time")
    return data[data.index(b"\n", at) + 1:]


def main(repeats: int = 5, long: int = 0) -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = [generated(Path(tmp))] + cmu_clips()
        for path in files:
            skip = header_lines(path)
            conversion.read(path)  # warm caches and imports
            t_read = best(lambda p=path: conversion.read(p), repeats)
            t_loadtxt = best(lambda p=path, k=skip: np.loadtxt(p, skiprows=k, comments=None), repeats)
            clip = conversion.read(path)
            rows.append((path.name, clip.num_frames, path.stat().st_size / 2**20, t_read, t_loadtxt))
            if path.name.startswith("generated"):
                split = stages(path, repeats)
        if long:
            # Written by a child and read before this process loads the block: a child's ru_maxrss
            # starts at its parent's peak (the exec records the vfork-shared memory's high-water mark).
            big = Path(tmp) / f"generated_{long}x31.bvh"
            subprocess.run([sys.executable, "-c", _GENERATE, str(big), str(long)], check=True, cwd=tmp)
            runs = [long_read(big) for _ in range(min(repeats, 3))]
            t_big, peak, arrays = min(r[0] for r in runs), min(r[1] for r in runs), runs[0][2]
            block = motion_block(big)
            t_long_lt = best(lambda: np.loadtxt(io.BytesIO(block), comments=None, ndmin=2), min(repeats, 3))
            del block
    print(f"best of {repeats}; Python {sys.version.split()[0]}, NumPy {np.__version__}\n")
    print("| file | frames | MiB | read ms | loadtxt ms | read / loadtxt |")
    print("|------|-------:|----:|--------:|-----------:|---------------:|")
    for name, frames, mib, t_read, t_lt in rows:
        print(f"| {name} | {frames} | {mib:.2f} | {1e3 * t_read:.1f} | {1e3 * t_lt:.1f} | {t_read / t_lt:.2f} |")
    print("\nstages of the generated file: " + ", ".join(f"{k} {1e3 * v:.1f} ms" for k, v in split.items()))
    ratios = np.array([r[3] / r[4] for r in rows])
    print(f"\nratio: median {np.median(ratios):.2f}, max {ratios.max():.2f}, "
          f"total {sum(r[3] for r in rows) / sum(r[4] for r in rows):.2f}")
    if long:
        print(f"\n{long:,}-frame file, one read in a fresh process (best of {min(repeats, 3)}): "
              f"{t_big:.2f} s = {t_big / t_long_lt:.2f}x `np.loadtxt` of its motion block ({t_long_lt:.2f} s); "
              f"peak RSS {peak / 2**20:.0f} MiB = {peak / arrays:.2f}x the clip's rotations + translations "
              f"({arrays / 2**20:.0f} MiB)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("repeats", nargs="?", type=int, default=5)
    ap.add_argument("--long", type=int, default=0, metavar="FRAMES", help="also read a FRAMES-frame file")
    args = ap.parse_args()
    main(args.repeats, args.long)
