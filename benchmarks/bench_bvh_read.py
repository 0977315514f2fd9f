"""BVH read speed against bare ``numpy.loadtxt`` on the same motion block, in the same run.

    python benchmarks/bench_bvh_read.py [REPEATS]

Files: a generated 10,000-frame, 31-joint BVH (96 channels, like the CMU
conversions) and every CMU file in ``../shared/data/bvh/`` (by the MANIFEST's
licence column). For each: best-of-REPEATS wall time of ``mocapcompress.read``
end to end (file read, hierarchy, motion block, Euler -> quaternions, ``Clip``
validation) and of ``np.loadtxt(path, skiprows=header_lines)`` on the same
file. Prints a Markdown table; the target is ``read / loadtxt <= 1.5``.
"""

from __future__ import annotations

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


def generated(folder: Path) -> Path:
    sk = make_skeleton(chain=6, branches=5)  # 31 joints with channels + 5 end sites
    clip = make_clip(frames=10_000, fps=120.0, skeleton=sk)
    path = folder / "generated_10000x31.bvh"
    conversion.write(path, clip)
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
    return {
        "hierarchy": best(lambda: _hierarchy.parse_hierarchy(src, end), repeats),
        "motion block": best(lambda: _motion.parse_motion(src, end, h.num_channels, labels), repeats),
        "quaternions + Clip": best(lambda: _read._build_clip(h, motion.values, 120.0, "x"), repeats),
    }


def main(repeats: int = 5) -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = [generated(Path(tmp))] + cmu_clips()
        for path in files:
            skip = header_lines(path)
            conversion.read(path)  # warm caches and imports
            t_read = best(lambda: conversion.read(path), repeats)
            t_loadtxt = best(lambda: np.loadtxt(path, skiprows=skip, comments=None), repeats)
            clip = conversion.read(path)
            rows.append((path.name, clip.num_frames, path.stat().st_size / 2**20, t_read, t_loadtxt))
            if path.name.startswith("generated"):
                split = stages(path, repeats)
    print(f"best of {repeats}; Python {sys.version.split()[0]}, NumPy {np.__version__}\n")
    print("| file | frames | MiB | read ms | loadtxt ms | read / loadtxt |")
    print("|------|-------:|----:|--------:|-----------:|---------------:|")
    for name, frames, mib, t_read, t_lt in rows:
        print(f"| {name} | {frames} | {mib:.2f} | {1e3 * t_read:.1f} | {1e3 * t_lt:.1f} | {t_read / t_lt:.2f} |")
    print("\nstages of the generated file: " + ", ".join(f"{k} {1e3 * v:.1f} ms" for k, v in split.items()))
    ratios = np.array([r[3] / r[4] for r in rows])
    print(f"\nratio: median {np.median(ratios):.2f}, max {ratios.max():.2f}, "
          f"total {sum(r[3] for r in rows) / sum(r[4] for r in rows):.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
