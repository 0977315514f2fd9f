"""``mocapcompress bench CLIP...``: every compressor at the same key budget, the paper's Figure 8."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, TextIO

from mocapcompress.cli.common import (
    add_compression_arguments,
    add_format_options,
    add_input_arguments,
    detail,
    global_flags,
    reader_options,
    tell_read,
)
from mocapcompress.errors import OptionError

__all__ = ["add_parser", "run", "DEFAULT_METHODS"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "compare compressors on clips at the same key budget"

#: ``mocapcompress.bench.DEFAULT_METHODS``, spelled out so ``--help`` need not import the bench
#: (a test keeps the two equal).
DEFAULT_METHODS = "saliency,uniform,curve-simplify,decimate"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``bench`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser("bench", parents=[global_flags()],
                              help=HELP,
                              description="Compare compressors on clips at the same key budget: "
                                          "mean, RMS and max world joint error of each.")
    p.add_argument("clips", nargs="+", type=Path, metavar="CLIP")
    p.add_argument("--methods", default=DEFAULT_METHODS, metavar="A,B,...",
                   help="comma-separated compressors; without --ratio the first sets the budget "
                        "(default: %(default)s)")
    add_compression_arguments(p, only=("ratio",), title=None,
                              helps={"ratio": "budget max(2, round(R * frames)) keys for every method"})
    p.add_argument("--unit", type=float, metavar="METRES",
                   help="metres per scene unit for clips whose format does not say (enables the cm columns)")
    p.add_argument("--skip", type=int, default=0, metavar="N",
                   help="leave out each clip's first N frames (a T-pose lead-in, say)")
    p.add_argument("--json", action="store_true", help="print the rows and the summary as JSON")
    add_input_arguments(p)
    add_format_options(p, "it goes to the reader")
    return p


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``bench`` command; the table (or JSON) goes to ``out``."""
    import json

    from mocapcompress import bench

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise OptionError("--methods needs at least one compressor name")
    start = time.perf_counter()
    rows = bench.run_bench(args.clips, methods, ratio=args.ratio, unit=args.unit,
                           from_format=args.from_format, read_options=reader_options(args), skip=args.skip)
    for clip in args.clips:
        tell_read(args, err, clip)
    detail(args, err, f"{len(rows)} runs on {len(args.clips)} clips in {time.perf_counter() - start:.3f} s "
                      f"(each run's own time is the 'ms' column)")
    summary = bench.summarize(rows)
    if args.json:
        json.dump({"rows": [r.as_dict() for r in rows], "summary": summary}, out, indent=2)
        print(file=out)
        return 0
    print(bench.format_table(rows), file=out)
    if len({r.clip for r in rows}) > 1:
        print(file=out)
        for s in summary:
            cm = "" if s["mean_error_cm"] is None else f", {s['mean_error_cm']:.3f} / {s['max_error_cm']:.2f} cm"
            print(f"{s['method']:<16} mean / max error {s['mean_error_pct']:.3f} / {s['max_error_pct']:.2f} % of height"
                  f"{cm}; lowest mean on {s['best_mean']} of {s['clips']} clips, lowest max on {s['best_max']}",
                  file=out)
    return 0
