"""``mocapcompress convert IN OUT``: read one file, compress it, write it in another format."""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from mocapcompress.cli.common import (
    CONVERT_REPORTS,
    add_compression_arguments,
    add_format_options,
    add_input_arguments,
    add_report_argument,
    add_to_argument,
    compress_options,
    detail,
    global_flags,
    is_quiet,
    is_verbose,
    reader_shortcuts,
    route_options,
    tell_read,
    writer_name,
)
from mocapcompress.cli.progress import Elapsed

if TYPE_CHECKING:
    from mocapcompress.conversion import Conversion
    from mocapcompress.host.hookspecs import Writer
    from mocapcompress.host.registry import Provided
    from mocapcompress.metrics import CompressionStats

__all__ = ["add_parser", "run", "format_stats"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``convert`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser("convert", parents=[global_flags()], help="read, compress and write one file",
                              description="Read IN, compress it to its key frames and write OUT.")
    p.add_argument("input", type=Path, metavar="IN")
    p.add_argument("output", type=Path, metavar="OUT")
    add_to_argument(p, default="by OUT's extension")
    add_format_options(p, "it goes to whichever of the reader and the writer declares it (both if both do)")
    add_input_arguments(p)
    add_compression_arguments(p)
    p.add_argument("--stats", action="store_true", help="print the compression stats on stderr (even with -q)")
    add_report_argument(p, CONVERT_REPORTS, "saliency and error plots of this conversion")
    return p


def format_stats(stats: CompressionStats) -> str:
    """The stats as an aligned two-column table."""
    from mocapcompress.metrics import stats_rows

    rows = stats_rows(stats)
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``convert`` command; ``--stats`` and ``-v`` detail go to ``err``."""
    from mocapcompress import conversion
    from mocapcompress.host.options import parse_option_pairs
    from mocapcompress.host.registry import get_registry

    pairs = parse_option_pairs(args.option)  # malformed pairs fail before any file is opened
    reg = get_registry()
    to = writer_name(args.to_format) if args.to_format else None
    writer = reg.writer_for(args.output, to)  # an unknown OUT extension fails before the reading
    if pairs:
        reader = reg.reader_for(args.input, args.from_format).item
        read_opts, write_opts = route_options(pairs, reader_shortcuts(args), reader.options,
                                              f"reader {reader.name!r} takes", writer.item)
    else:
        read_opts, write_opts = reader_shortcuts(args), {}
    start = time.perf_counter()
    with Elapsed(err, f"converting {args.input.name} -> {args.output.name}", quiet=is_quiet(args)):
        done = conversion.convert(
            args.input,
            args.output,
            from_format=args.from_format,
            to_format=writer.item.name,
            method=args.method,
            read_options=read_opts,
            write_options=write_opts,
            report=args.report,
            **compress_options(args),
        )
    if is_verbose(args):
        _tell(args, err, done, time.perf_counter() - start, writer)
    if args.stats and done.stats is not None:
        try:
            ratio = args.output.stat().st_size / args.input.stat().st_size
        except (OSError, ZeroDivisionError):
            ratio = None
        print(format_stats(replace(done.stats, file_size_ratio=ratio)), file=err)
    return 0


def _tell(args: argparse.Namespace, err: TextIO, done: Conversion, seconds: float, writer: Provided[Writer]) -> None:
    """The ``-v`` lines: who read and wrote which file, and what took how long."""
    tell_read(args, err, args.input)
    for path in done.inputs[1:]:
        detail(args, err, f"also read {path}")
    compressing = None
    if done.stats is None:
        detail(args, err, "kept the input's own keys (a sparse input, no --method or budget given)")
    else:
        s = done.stats
        compressing = s.seconds  # filled in only where the pipeline times the selection
        took = "" if compressing is None else f" in {compressing:.3f} s"
        detail(args, err, f"compressed with {s.method}: {s.num_keys} of {s.num_frames} frames kept{took}")
    if done.outputs:
        detail(args, err, f"wrote {done.outputs[0]} with writer {writer.item.name!r} (plugin {writer.plugin})")
    for path in done.outputs[1:]:
        detail(args, err, f"also wrote {path}")
    if args.report is not None:
        detail(args, err, f"wrote the report {args.report}")
    rest = "" if compressing is None else f" ({seconds - compressing:.3f} s reading, writing and reporting)"
    detail(args, err, f"done in {seconds:.3f} s{rest}")
