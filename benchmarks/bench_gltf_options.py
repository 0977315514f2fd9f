"""What each glTF writer option costs: bytes, JSON, track keys and error, per clip (docs/formats/gltf.md).

Usage: python benchmarks/bench_gltf_options.py

Each clip is read from ../shared/data/bvh, compressed once with the default method
(``measure=False``: the errors are measured here) and written as ``.glb`` with every
option set below. Each file is read back by this project's reader. Errors are world
joint positions, in % of body height, mean and max over frames and joints: against
the original every-frame clip (the compressor's error plus the encoding's), and the
max against ``KeyframedClip.sample()`` of the pose keys (the encoding's alone: what
quantization, per-channel keys and the meshopt filter add). ``track keys`` is the
number of keys over all written tracks; ``JSON`` the GLB JSON chunk.
"""

from __future__ import annotations

import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

import mocapcompress as mc
from mocapcompress import kinematics
from mocapcompress.model import Clip, KeyframedClip

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"
CLIPS = ("05_06.bvh", "02_01.bvh", "13_11_daz.bvh", "16_11.bvh")
#: (label, writer options); the first is the every-pose-key float32 file the others are measured beside.
OPTIONS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("`quantize=false channel_tolerance=0`", {"quantize": False, "channel_tolerance": 0}),
    ("`channel_tolerance=0`", {"channel_tolerance": 0}),
    ("default", {}),
    ("`channel_tolerance=0.003`", {"channel_tolerance": 0.003}),
    ("`mesh_quantization=true`", {"mesh_quantization": True}),
    ("`meshopt=true`", {"meshopt": True}),
    ("`meshopt=true channel_tolerance=0`", {"meshopt": True, "channel_tolerance": 0}),
    ("`meshopt=true quantize=false`", {"meshopt": True, "quantize": False}),
)


def json_bytes(path: Path) -> int:
    """Length of a GLB's JSON chunk."""
    return int(struct.unpack_from("<I", path.read_bytes(), 12)[0])


def world(clip: Clip | KeyframedClip) -> np.ndarray:
    """World joint positions ``(F, J, 3)`` in metres."""
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    return kinematics.world_positions(dense) * float(dense.metadata["unit"])


def main() -> None:
    from mocapcompress_gltf._write import encode

    print("| clip | options | bytes | JSON | track keys | mean % | max % | max vs sample() % |")
    print("|------|---------|------:|-----:|-----------:|-------:|------:|------------------:|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in CLIPS:
            clip = mc.read(DATA / name)
            kclip, _ = mc.compress(clip, measure=False)
            truth, keyed = world(clip), world(kclip)
            height = kinematics.body_height(clip) * float(clip.metadata["unit"])
            for label, opts in OPTIONS:
                out = Path(tmp) / f"{Path(name).stem}.glb"
                main_bytes, _, info = encode(kclip, ".glb", **opts)
                out.write_bytes(main_bytes)
                back = world(mc.read(out))
                vs_truth = np.linalg.norm(back - truth, axis=-1) / height * 100
                vs_keys = np.linalg.norm(back - keyed, axis=-1).max() / height * 100
                print(f"| {Path(name).stem} | {label} | {len(main_bytes)} | {json_bytes(out)} | "
                      f"{info['channel_keys']} | {vs_truth.mean():.3f} | {vs_truth.max():.2f} | {vs_keys:.2g} |",
                      flush=True)


if __name__ == "__main__":
    main()
