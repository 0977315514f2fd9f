"""The command line: ``mocapcompress convert | info | bench | batch | plot | formats | plugins``.

Exit codes: 0 success, 1 a :class:`~mocapcompress.errors.MocapError` (one line
on stderr), 2 a usage error. ``--traceback`` shows the stack of an error.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from mocapcompress import __version__, conversion
from mocapcompress.cli import batch as cli_batch, plot as cli_plot
from mocapcompress.bench import DEFAULT_METHODS
from mocapcompress.errors import MocapError, OptionError
from mocapcompress.metrics import CompressionStats, stats_rows
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.cli.common import (
    add_compression_arguments,
    compress_options,
    reader_shortcuts,
    route_options,
    traceback_flag,
)
from mocapcompress.host.options import parse_option_pairs
from mocapcompress.units import guess_unit, known_unit

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The whole command line: every subcommand with its arguments (``main`` parses with it)."""
    parser = argparse.ArgumentParser(
        prog="mocapcompress",
        description="Convert motion capture between formats and compress it to its key frames.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--traceback", action="store_true", help="show the full stack on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("convert", parents=[traceback_flag()], help="read, compress and write one file")
    p.add_argument("input", type=Path)
    p.add_argument("output", type=Path)
    p.add_argument("--from", dest="from_format", metavar="NAME", help="reader name (default: by extension/content)")
    p.add_argument("--to", dest="to_format", metavar="NAME", help="writer name (default: by extension)")
    p.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                   help="reader or writer option (repeatable), e.g. -o dense=true; it goes to whichever "
                        "of the two declares it ('formats --options' lists them)")
    p.add_argument("--read-option", action="append", default=[], metavar="KEY=VALUE",
                   help="reader option only (repeatable), e.g. --read-option lenient=true")
    p.add_argument("--skeleton", type=Path, help="skeleton file for formats that keep it apart (ASF for AMC)")
    p.add_argument("--fps", type=float, help="frame rate for formats that do not store one (AMC)")
    add_compression_arguments(p)
    p.add_argument("--stats", action="store_true", help="print the compression stats on stderr")
    p.add_argument("--report", type=Path, metavar="FILE",
                   help="also write saliency and error plots of this conversion (.png, .svg, .pdf or .html)")

    p = sub.add_parser("info", parents=[traceback_flag()], help="describe a motion file")
    p.add_argument("input", type=Path)
    p.add_argument("--from", dest="from_format", metavar="NAME")
    p.add_argument("--read-option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--skeleton", type=Path)
    p.add_argument("--fps", type=float)

    p = sub.add_parser("bench", parents=[traceback_flag()], help="compare compressors on clips at the same key budget")
    p.add_argument("clips", nargs="+", type=Path, metavar="CLIP")
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                   help="comma-separated compressors; without --ratio the first sets the budget "
                        "(default: %(default)s)")
    p.add_argument("--ratio", type=float, help="budget max(2, round(R * frames)) keys for every method")
    p.add_argument("--unit", type=float, metavar="METRES",
                   help="metres per scene unit for clips whose format does not say (enables the cm columns)")
    p.add_argument("--from", dest="from_format", metavar="NAME")
    p.add_argument("--read-option", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--skip", type=int, default=0, metavar="N",
                   help="leave out each clip's first N frames (a T-pose lead-in, say)")
    p.add_argument("--json", action="store_true", help="print the rows and the summary as JSON")

    p = sub.add_parser("formats", parents=[traceback_flag()], help="list readers, writers and compressors")
    p.add_argument("--options", action="store_true", help="also list each one's options")

    sub.add_parser("plugins", parents=[traceback_flag()], help="list loaded plugins, their versions and hooks")
    cli_batch.add_parser(sub)
    cli_plot.add_parser(sub)
    return parser


def format_stats(stats: CompressionStats) -> str:
    """The stats as an aligned two-column table."""
    rows = stats_rows(stats)
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def _route_options(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """(read options, write options) for ``convert``: each ``-o`` pair to whichever declares it."""
    from mocapcompress.host.registry import get_registry

    reg = get_registry()
    reader = reg.reader_for(args.input, args.from_format).item
    writer = reg.writer_for(args.output, args.to_format).item
    return route_options(parse_option_pairs(args.option), reader_shortcuts(args), reader.options,
                         f"reader {reader.name!r} takes", writer)


def _cmd_convert(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    options = parse_option_pairs(args.option)  # malformed pairs fail before any file is opened
    read_opts, write_opts = _route_options(args) if options else (reader_shortcuts(args), {})
    stats = conversion.convert(
        args.input,
        args.output,
        from_format=args.from_format,
        to_format=args.to_format,
        method=args.method,
        read_options=read_opts,
        write_options=write_opts,
        report=args.report,
        **compress_options(args),
    ).stats
    if args.stats and stats is not None:
        try:
            ratio = args.output.stat().st_size / args.input.stat().st_size
        except (OSError, ZeroDivisionError):
            ratio = None
        print(format_stats(replace(stats, file_size_ratio=ratio)), file=err)
    return 0


def _tree_lines(clip: Clip | KeyframedClip) -> list[str]:
    sk = clip.skeleton
    depth = sk.depths()
    layouts = {k: v for k, v in clip.metadata.items() if k.endswith(":channels") and len(v) == sk.num_joints}
    lines = []
    for j, name in enumerate(sk.names):
        label = "End Site" if sk.is_end[j] else name
        note = ""
        for layout in layouts.values():
            if layout[j]:
                note = "  [" + " ".join(layout[j]) + "]"
        lines.append("  " * (depth[j] + 1) + label + note)
    return lines


def _cmd_info(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    clip = conversion.read(args.input, args.from_format, **reader_shortcuts(args))
    sparse = isinstance(clip, KeyframedClip)
    frames = clip.num_frames
    duration = (frames - 1) / clip.fps
    joints = int((~clip.skeleton.is_end).sum())
    ends = clip.skeleton.num_joints - joints
    print(f"file      {args.input}", file=out)
    print(f"frames    {frames} at {clip.fps:.6g} fps ({duration:.3f} s)", file=out)
    if sparse:
        print(f"keys      {clip.num_keys} ({100 * clip.num_keys / frames:.2f}% of frames)", file=out)
    print(f"joints    {joints} joints, {ends} end sites", file=out)
    unit = known_unit(clip)
    if unit is not None:
        source = clip.metadata.get("unit:source", "from the file")
        print(f"unit      {unit:g} m per unit ({source})", file=out)
    else:
        guess, how = guess_unit(clip)
        print(f"unit      not stored; writers that need metres assume {guess:g} m per unit ({how})", file=out)
    print("skeleton", file=out)
    for line in _tree_lines(clip):
        print(line, file=out)
    return 0


def _cmd_bench(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    import json

    from mocapcompress import bench

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise OptionError("--methods needs at least one compressor name")
    rows = bench.run_bench(args.clips, methods, ratio=args.ratio, unit=args.unit,
                           from_format=args.from_format, read_options=parse_option_pairs(args.read_option),
                           skip=args.skip)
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


def _cmd_formats(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from mocapcompress.host.registry import get_registry

    reg = get_registry()
    for title, table in (("readers", reg.readers), ("writers", reg.writers), ("compressors", reg.compressors)):
        print(title, file=out)
        for name, provided in table.items():
            exts = " ".join(getattr(provided.item, "extensions", ()))
            print(f"  {name:<16} {exts:<24} {provided.plugin:<28} {provided.item.description}".rstrip(), file=out)
            if args.options:
                for key, opt in provided.item.options.items():
                    print(f"      {key}={opt.default!r} ({opt.type.__name__}): {opt.help}", file=out)
    if args.options:
        from mocapcompress.compression.pipeline import BEYOND_OPTIONS, HOST_OPTIONS

        print("options the host takes for every compressor (docs/algorithm.md, docs/beyond.md)", file=out)
        print("      " + ", ".join([*HOST_OPTIONS, *(f"{k}={v!r}" for k, v in BEYOND_OPTIONS.items())]), file=out)
    return 0


def _cmd_plugins(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from mocapcompress.host.manager import plugin_failures, plugin_infos

    for info in plugin_infos():
        version = f"{info.distribution} {info.version}" if info.distribution else "(not installed)"
        print(f"{info.name:<28} {version:<28} {', '.join(info.hooks)}", file=out)
    for failure in plugin_failures():
        print(f"{failure.name:<28} FAILED ({failure.value}): {failure.error}", file=out)
    return 0


_COMMANDS = {
    "convert": _cmd_convert,
    "info": _cmd_info,
    "bench": _cmd_bench,
    "formats": _cmd_formats,
    "plugins": _cmd_plugins,
    "batch": cli_batch.run,
    "plot": cli_plot.run,
}


def main(argv: Sequence[str] | None = None, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Run the CLI; returns the exit code instead of exiting."""
    out = out or sys.stdout
    err = err or sys.stderr
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: 0 for --help/--version, 2 for usage errors
        return int(exc.code or 0)
    try:
        return _COMMANDS[args.command](args, out, err)
    except MocapError as exc:
        if args.traceback:
            traceback.print_exc(file=err)
        print(f"mocapcompress: error: {exc}", file=err)
        return 1
    except KeyboardInterrupt:
        print("mocapcompress: interrupted", file=err)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (`mocapcompress bench ... | head`): stop quietly, like
        # other command-line tools, and keep the interpreter's final flush from failing too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # noqa: BLE001 - a bug still gets the one-line contract
        if args.traceback:
            traceback.print_exc(file=err)
        where = f" ({args.input})" if getattr(args, "input", None) else ""
        print(f"mocapcompress: internal error{where}: {type(exc).__name__}: {exc} "
              f"(a bug: please report it with the output of --traceback)", file=err)
        return 1
