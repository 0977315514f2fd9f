"""Large input: a generated 1,000,000-frame, 31-joint BVH converted to glTF; peak RSS and time per stage.

The BVH (about 0.75 GB of text) is generated in a temporary folder and deleted
afterwards. Each stage runs in a fresh subprocess so its peak RSS
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``) is its own:

- ``read``: ``mocapcompress.read`` of the BVH (the dense Clip);
- ``compress``: read + ``mocapcompress.compression.pipeline`` (saliency, the default);
- ``convert``: ``mocapcompress.convert`` BVH -> .glb, the whole pipeline;
- ``convert-nosize``: the same with the glTF writer option ``size_ratio=false``
  (by default the writer also builds the every-frame file to record the size ratio).

The target is a peak RSS of at most 4x the clip's float64 arrays
(rotations F*J*4*8 + translations F*J*3*8 bytes = 1.74 GB here).

Usage::

    python benchmarks/bench_large.py [--frames 1000000] [--stages read,compress,convert,convert-nosize]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

JOINTS = 31
CYCLE = 1000  # distinct frames; the motion repeats them (the text is tiled, not formatted per frame)


def hierarchy(joints: int = JOINTS) -> str:
    """A 31-joint tree: the root (6 channels), five limbs of five joints (3 ZYX rotations) and an end site each."""
    lines = ["HIERARCHY", "ROOT Hips", "{", "\tOFFSET 0.0 0.0 0.0",
             "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"]
    limbs = 5
    per = (joints - 1) // limbs - 1  # joints per limb, besides its end site
    for limb in range(limbs):
        depth = 1
        for k in range(per):
            ind = "\t" * depth
            lines += [f"{ind}JOINT L{limb}J{k}", f"{ind}{{", f"{ind}\tOFFSET {limb - 2:.1f} {5.0 + k:.1f} 0.5",
                      f"{ind}\tCHANNELS 3 Zrotation Yrotation Xrotation"]
            depth += 1
        ind = "\t" * depth
        lines += [f"{ind}End Site", f"{ind}{{", f"{ind}\tOFFSET 0.0 2.0 0.0", f"{ind}}}"]
        for k in range(per):
            depth -= 1
            lines.append("\t" * depth + "}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def generate(path: Path, frames: int) -> int:
    """Write the BVH; returns its size in bytes."""
    rng = np.random.default_rng(0)
    channels = 6 + 3 * (JOINTS - 1 - 5)
    t = np.arange(CYCLE)[:, None] * (2 * np.pi / CYCLE)
    phase = rng.uniform(0, 2 * np.pi, channels)
    amp = rng.uniform(5, 40, channels)
    block = amp * np.sin(t * rng.integers(1, 4, channels) + phase)
    block[:, :3] = np.c_[np.sin(t[:, 0]) * 50, 90 + np.cos(t[:, 0]) * 3, t[:, 0] * 10]
    text = "\n".join(" ".join(f"{v:.4f}" for v in row) for row in block) + "\n"
    with open(path, "w") as f:
        f.write(hierarchy())
        f.write(f"MOTION\nFrames: {frames}\nFrame Time: 0.008333\n")
        full, rest = divmod(frames, CYCLE)
        for _ in range(full):
            f.write(text)
        if rest:
            f.write("\n".join(text.split("\n")[:rest]) + "\n")
    return path.stat().st_size


STAGE = r"""
import json, resource, sys, time
import mocapcompress as mc
src, dst, stage = sys.argv[1], sys.argv[2], sys.argv[3]
out = {}
t0 = time.perf_counter()
if stage.startswith("convert"):
    # convert-nosize: the glTF writer without its size_ratio record (which builds an every-frame file too)
    mc.convert(src, dst, write_options={"size_ratio": False} if stage == "convert-nosize" else None)
    out["convert_s"] = time.perf_counter() - t0
else:
    clip = mc.read(src)
    out["read_s"] = time.perf_counter() - t0
    out["frames"], out["joints"] = clip.num_frames, clip.num_joints
    if stage == "compress":
        t1 = time.perf_counter()
        kclip, stats = mc.compress(clip)
        out["compress_s"] = time.perf_counter() - t1
        out["keys"] = int(kclip.num_keys)
out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps(out))
"""


def run_stage(src: Path, dst: Path, stage: str) -> dict[str, float]:
    proc = subprocess.run([sys.executable, "-c", STAGE, str(src), str(dst), stage], capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--stages", default="read,compress,convert,convert-nosize")
    args = ap.parse_args(argv)
    arrays = args.frames * JOINTS * (4 + 3) * 8
    with tempfile.TemporaryDirectory(prefix="mc-large-") as tmp:
        src, dst = Path(tmp) / "large.bvh", Path(tmp) / "large.glb"
        t0 = time.perf_counter()
        size = generate(src, args.frames)
        print(f"generated {args.frames} frames x {JOINTS} joints: {size / 2**20:.0f} MiB in {time.perf_counter() - t0:.1f} s")
        print(f"clip float64 arrays (rotations + translations): {arrays / 2**20:.0f} MiB; target peak <= "
              f"{4 * arrays / 2**20:.0f} MiB")
        for stage in args.stages.split(","):
            res = run_stage(src, dst, stage)
            if "peak_rss_bytes" in res:
                res["peak_rss_MiB"] = round(res.pop("peak_rss_bytes") / 2**20)
                res["peak_over_arrays"] = round(res["peak_rss_MiB"] * 2**20 / arrays, 2)
            if stage.startswith("convert") and dst.exists():
                res["glb_MiB"] = round(dst.stat().st_size / 2**20, 1)
            print(stage, json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in res.items()}))


if __name__ == "__main__":
    main()
