"""Time the glTF writer and reader, and record the file-size gain (results in RESULTS.md).

Usage: python benchmarks/bench_gltf.py [repeats]

1. CMU clips from ../shared/data/bvh: read, compress with the default method, write
   ``.glb``; the same clip with every frame a key (method ``none``); the size ratio,
   best-of-N ``mocapcompress.write`` time (with and without the ``size_ratio`` record,
   which encodes the dense reconstruction once more) and ``mocapcompress.read`` time.
2. A synthetic 10,000-frame, 31-joint clip: dense and 4% keys, .glb and .gltf.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from _common import best  # benchmarks/_common.py: scripts run from this folder

import mocapcompress as mc
from mocapcompress.testing import make_clip, make_skeleton

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"
CLIPS = ("05_06.bvh", "01_01.bvh", "01_03.bvh", "16_11.bvh", "02_01_daz.bvh")


def cmu(tmp: Path, repeats: int) -> None:
    print("| clip | frames | keys | .glb bytes | every-frame bytes | ratio | write ms | write ms (no size_ratio) | read ms |")
    print("|------|-------:|-----:|-----------:|------------------:|------:|---------:|-------------------------:|--------:|")
    for name in CLIPS:
        src = DATA / name
        if not src.is_file():
            continue
        clip = mc.read(src)
        kclip, _ = mc.compress(clip)
        sparse, dense = tmp / "s.glb", tmp / "d.glb"
        w = best(lambda: mc.write(sparse, kclip), repeats)
        w_plain = best(lambda: mc.write(sparse, kclip, size_ratio=False), repeats)
        mc.write(sparse, kclip)
        mc.write(dense, clip, size_ratio=False)
        r = best(lambda: mc.read(sparse), repeats)
        a, b = sparse.stat().st_size, dense.stat().st_size
        print(f"| {name} | {clip.num_frames} | {kclip.num_keys} | {a} | {b} | {b / a:.1f} | {w * 1e3:.1f} | "
              f"{w_plain * 1e3:.1f} | {r * 1e3:.1f} |")


def synthetic(tmp: Path, repeats: int) -> None:
    frames = 10_000
    clip = make_clip(frames=frames, fps=120.0, skeleton=make_skeleton(chain=5, branches=5))
    variants = {
        "dense (every frame)": clip.keyframed(np.arange(frames)),
        "every 25th + last (4%)": clip.keyframed(np.unique(np.r_[np.arange(0, frames, 25), frames - 1])),
    }
    print()
    print("| keys | ext | K | write s | MiB | read s |")
    print("|------|-----|--:|--------:|----:|-------:|")
    for label, kclip in variants.items():
        for ext in (".glb", ".gltf"):
            out = tmp / f"syn{ext}"
            w = best(lambda: mc.write(out, kclip, size_ratio=False), repeats)
            total = sum(p.stat().st_size for p in (out, out.with_suffix(".bin")) if p.exists())
            r = best(lambda: mc.read(out), repeats)
            print(f"| {label} | {ext} | {kclip.num_keys} | {w:.3f} | {total / 2**20:.2f} | {r:.3f} |")
            out.with_suffix(".bin").unlink(missing_ok=True)


def main(repeats: int = 3) -> None:
    with tempfile.TemporaryDirectory() as d:
        cmu(Path(d), repeats)
        synthetic(Path(d), repeats)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
