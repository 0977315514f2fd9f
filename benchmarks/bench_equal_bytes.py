"""Cubic keys against linear keys at the same file size, not only the same key count.

A CUBICSPLINE glTF stores an in-tangent, the value and an out-tangent per key,
so cubic keys cost about three times the bytes of linear ones. This script
writes, per CMU clip, the cubic variant at 4% of frames (``fit=true
interpolation=cubic``), then the linear variant with fitted values
(``fit=true``) at the largest key ratio whose .glb is not larger, and compares
their errors.

    python benchmarks/bench_equal_bytes.py [--json out.json]
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from _common import cmu_clips  # benchmarks/_common.py: scripts run from this folder

import mocapcompress as mc


def glb_size(kclip: mc.KeyframedClip, folder: Path) -> int:
    out = folder / "x.glb"
    mc.write(out, kclip, size_ratio=False)
    return out.stat().st_size


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for path in cmu_clips():
            clip = mc.read(path)
            cubic, cs = mc.compress(clip, ratio=0.04, fit=True, interpolation="cubic")
            budget = glb_size(cubic, folder)
            best = None
            for ratio in np.arange(0.04, 0.30, 0.01):
                kclip, stats = mc.compress(clip, ratio=float(ratio), fit=True)
                size = glb_size(kclip, folder)
                if size > budget:
                    break
                best = (float(ratio), size, stats)
            ratio, size, ls = best
            rows.append({"clip": path.name, "cubic_bytes": budget, "cubic_mean_pct": cs.mean_error_pct,
                         "cubic_max_pct": cs.max_error_pct, "linear_ratio": ratio, "linear_bytes": size,
                         "linear_mean_pct": ls.mean_error_pct, "linear_max_pct": ls.max_error_pct})
            r = rows[-1]
            print(f"| {r['clip']} | {r['cubic_bytes']} | {r['cubic_mean_pct']:.3f} / {r['cubic_max_pct']:.2f} | "
                  f"{100 * ratio:.0f}% | {r['linear_bytes']} | {r['linear_mean_pct']:.3f} / {r['linear_max_pct']:.2f} |",
                  flush=True)
    mean_wins = sum(r["cubic_mean_pct"] < r["linear_mean_pct"] for r in rows)
    max_wins = sum(r["cubic_max_pct"] < r["linear_max_pct"] for r in rows)
    print(f"cubic has the lower mean error on {mean_wins} of {len(rows)} clips, the lower max on {max_wins}")
    if "--json" in sys.argv:
        Path(sys.argv[sys.argv.index("--json") + 1]).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
