"""Time the USD writer on a 10,000-frame, 31-joint clip (recorded in RESULTS.md).

Usage: python benchmarks/bench_usd_write.py [repeats]
Writes the clip with every frame a key (dense) and with every 25th frame plus
the last (4% of frames, the compression stage's typical ratio) as .usdc,
.usda and .usdz, and reports the best-of-N wall time of ``mocapcompress.write``
(stage building + time samples + serialisation + staging rename), the file
size, and the best-of-N time of reading it back with ``mocapcompress.read``.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from _common import best  # benchmarks/_common.py: scripts run from this folder

import mocapcompress as mc
from mocapcompress.testing import make_clip, make_skeleton

FRAMES = 10_000


def main(repeats: int = 3) -> None:
    skeleton = make_skeleton(chain=5, branches=5)  # 1 + 5 * 6 = 31 joints
    clip = make_clip(frames=FRAMES, fps=120.0, skeleton=skeleton)
    variants = {
        "dense": clip.keyframed(np.arange(FRAMES)),
        "every 25th": clip.keyframed(np.unique(np.r_[np.arange(0, FRAMES, 25), FRAMES - 1])),
    }
    print(f"{skeleton.num_joints} joints, {FRAMES} frames, best of {repeats}")
    print(f"{'keys':<12}{'ext':<7}{'K':>7}{'write s':>9}{'MiB':>8}{'read s':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, kclip in variants.items():
            for ext in (".usdc", ".usda", ".usdz"):
                path = Path(tmp) / f"bench{ext}"
                t_write = best(lambda: mc.write(path, kclip), repeats)
                size = path.stat().st_size / 2**20
                t_read = best(lambda: mc.read(path), repeats)
                print(f"{label:<12}{ext:<7}{kclip.num_keys:>7}{t_write:>9.3f}{size:>8.2f}{t_read:>8.3f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
