"""Steps in the source and the error cap: the default compression with and without them.

For every shared CMU clip (BVH and ASF/AMC), the default ``compress()`` against the same with
``steps=false, error_cap=off`` (the paper's keys alone, as before these options), and both again
at a 2% key budget: keys kept (% of frames), mean and worst joint error (% of body height), the
worst frame, and the longest gap between keys at 2%.

Targets (issue "smallest faithful glTF"): no joint at any frame more than 25% of body height off
at the defaults; the default keeps 3-5% of the frames of 120 fps clips.

    python benchmarks/bench_steps.py            # prints the Markdown table recorded in RESULTS.md
"""

from __future__ import annotations

import csv

import numpy as np
from _common import SHARED  # benchmarks/_common.py: scripts run from this folder

import mocapcompress as mc

PLAIN = {"steps": False, "error_cap": "off"}


def clips() -> list[str]:
    with open(SHARED / "MANIFEST.tsv", encoding="utf-8", newline="") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    return sorted(r["local_path"] for r in rows
                  if r["license_note"].startswith("CMU") and r["local_path"].endswith((".bvh", ".amc")))


def main() -> None:
    print("| clip | fps | keys % plain / default | mean % plain / default | max % plain / default "
          "| 2%: max % plain / default | 2%: longest gap plain / default |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    worst, percents = [], []
    for name in clips():
        clip = mc.read(SHARED / name)
        _, a = mc.compress(clip, **PLAIN)
        _, b = mc.compress(clip)
        ka, c = mc.compress(clip, ratio=0.02, **PLAIN)
        kb, d = mc.compress(clip, ratio=0.02)
        worst.append(b.max_error_pct)
        if clip.fps > 100:
            percents.append(b.key_percent)
        print(f"| {name.split('/')[-1]} | {clip.fps:.0f} | {a.key_percent:.2f} / {b.key_percent:.2f} "
              f"| {a.mean_error_pct:.2f} / {b.mean_error_pct:.2f} | {a.max_error_pct:.1f} / {b.max_error_pct:.1f} "
              f"| {c.max_error_pct:.1f} / {d.max_error_pct:.1f} "
              f"| {int(np.diff(ka.keys).max())} / {int(np.diff(kb.keys).max())} |")
    print()
    print(f"defaults: worst joint over all clips {max(worst):.1f}% of body height (target <= 25%); "
          f"keys at 120 fps {min(percents):.2f}-{max(percents):.2f}% (mean {np.mean(percents):.2f}%; "
          f"target 3-5%, {sum(p > 5 for p in percents)} of {len(percents)} clips above 5%)")


if __name__ == "__main__":
    main()
