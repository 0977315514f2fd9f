"""Time the ASF/AMC reader on the CMU files in ../shared/data (recorded in RESULTS.md).

Usage: python benchmarks/bench_asfamc.py [repeats]
Reports, per AMC file, the best-of-N wall time of ``mocapcompress.read`` and of
its two stages (AMC text parse, conversion to the model), and the peak
traced memory of one read.
"""

from __future__ import annotations

import sys
import tracemalloc
from pathlib import Path

from _common import best  # benchmarks/_common.py: scripts run from this folder

import mocapcompress as mc
from mocapcompress_asfamc._amc import parse_amc
from mocapcompress_asfamc._asf import parse_asf
from mocapcompress_asfamc._convert import to_clip

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "asfamc"


def main(repeats: int = 5) -> None:
    print(f"{'file':<14}{'frames':>7}{'read ms':>9}{'parse ms':>10}{'convert ms':>12}{'peak MiB':>10}")
    for amc in sorted(DATA.glob("*.amc")):
        asf = parse_asf(DATA / (amc.stem.split("_")[0] + ".asf"))
        channels = {"root": asf.root.order, **{n: b.dof for n, b in asf.bones.items()}}
        parsed = parse_amc(amc, channels)
        t_read = best(lambda: mc.read(amc), repeats)
        t_parse = best(lambda: parse_amc(amc, channels), repeats)
        t_conv = best(lambda: to_clip(asf, parsed.values, 120.0, True, {}), repeats)
        tracemalloc.start()
        mc.read(amc)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        print(f"{amc.name:<14}{parsed.num_frames:>7}{1e3 * t_read:>9.1f}{1e3 * t_parse:>10.1f}{1e3 * t_conv:>12.1f}{peak:>10.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
