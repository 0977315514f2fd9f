"""Beyond the paper: optimised values, error-driven placement and cubic keys on the CMU clips.

Usage: python benchmarks/bench_beyond.py [DATA_DIR] [--ratio 0.04] [--json out.json]

Every variant keeps exactly ``round(ratio * F)`` keys. Units as in the
"Key-frame compression" section of RESULTS.md: 1 unit = 5.644 cm for the
MotionBuilder/3ds Max releases and 16_01_30fps, 1 cm for the DAZ releases.
Errors are world joint position errors (cm) over every frame and joint,
end sites included, of the playback (``KeyframedClip.sample()``).
Times are wall clock for key selection plus the variant's own work.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import mocapcompress as mc
from mocapcompress import conversion

CMU = re.compile(r"^\d+_\d+")
VARIANTS = [
    ("uniform", "uniform", {}),
    ("paper", "saliency", {}),
    ("+fit", "saliency", {"fit": True}),
    ("+fit+refine", "saliency", {"fit": True, "refine": True}),
    ("+fit+refine+cubic", "saliency", {"fit": True, "refine": True, "interpolation": "cubic"}),
]


def main() -> None:
    here = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default=str(here.parent / "shared" / "data" / "bvh"))
    ap.add_argument("--ratio", type=float, default=0.04)
    ap.add_argument("--json")
    args = ap.parse_args()
    clips = sorted(p for p in Path(args.data).glob("*.bvh") if CMU.match(p.name))
    rows = []
    head = "| clip | frames | keys | " + " | ".join(f"{v} mean / max cm" for v, _, _ in VARIANTS) + \
        " | best/paper mean | time fit, +refine, +cubic (ms) |"
    print(head)
    print("|---|---:|---:|" + "---:|" * (len(VARIANTS) + 2))
    for path in clips:
        unit = 0.01 if "_daz" in path.name else 0.0564444
        clip = conversion.read(path).with_metadata(unit=unit)
        row = {"clip": path.name, "frames": clip.num_frames}
        for label, method, opts in VARIANTS:
            t0 = time.perf_counter()
            kclip, stats = mc.compress(clip, method, ratio=args.ratio, **opts)
            row[label] = {"mean_cm": stats.mean_error_cm, "max_cm": stats.max_error_cm, "keys": kclip.num_keys,
                          "ms": 1000 * (time.perf_counter() - t0), "max_foot_slide_cm": stats.max_foot_slide_cm}
        row["keys"] = row["paper"]["keys"]
        rows.append(row)
        cells = " | ".join(f"{row[v]['mean_cm']:.2f} / {row[v]['max_cm']:.1f}" for v, _, _ in VARIANTS)
        best = row["+fit+refine+cubic"]["mean_cm"] / row["paper"]["mean_cm"]
        times = ", ".join(f"{row[v]['ms']:.0f}" for v in ("+fit", "+fit+refine", "+fit+refine+cubic"))
        print(f"| {path.name} | {clip.num_frames} | {row['keys']} | {cells} | {best:.3f} | {times} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
