"""The ``batch`` subcommand: convert whole folders, globs and file lists.

``add_parser(subparsers)`` registers it on the main parser; ``run(args, out,
err)`` executes it and returns the exit code (0: every file converted or
already done, 1: something failed). A :class:`~mocapcompress.errors.MocapError`
raised before any file is converted (no inputs, unknown writer, Dask missing)
propagates to the caller, like every other subcommand.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, TextIO

from mocapcompress.cli.common import (
    add_compression_arguments,
    compress_options,
    reader_shortcuts,
    route_options,
    traceback_flag,
)
from mocapcompress.host.options import parse_option_pairs

__all__ = ["add_parser", "run"]

_EPILOG = """\
Outputs mirror each source's tree under --out. --resume skips files whose
output a previous batch completed (see docs/batch.md). With --dask the
workers open the input and output paths themselves: use paths every worker
can read and write (a shared file system).
"""


def _jobs(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``batch`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser(
        "batch", parents=[traceback_flag()], help="convert many files (folders, globs) in parallel",
        description="Convert many motion files, in parallel, into a mirrored output tree.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sources", nargs="+", metavar="SRC", help="files, folders (recursive) or quoted globs")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created)")
    p.add_argument("--to", required=True, dest="to_format", metavar="FORMAT",
                   help="writer name or extension (e.g. bvh, gltf, glb)")
    p.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                   help="writer or reader option (repeatable): it goes to the writer if the writer declares it, "
                        "and to every reader that declares it")
    p.add_argument("--read-option", action="append", default=[], metavar="KEY=VALUE",
                   help="reader option only (repeatable); each reader gets the ones it declares")
    p.add_argument("--skeleton", type=Path, help="one skeleton for every AMC file (default: SUBJECT.asf beside it)")
    p.add_argument("--fps", type=float, help="frame rate for formats that do not store one (AMC)")
    add_compression_arguments(p)
    r = p.add_argument_group("execution")
    r.add_argument("-j", "--jobs", type=_jobs, metavar="N",
                   help="worker processes (default: number of cores; 1 = in this process)")
    r.add_argument("--dask", metavar="ADDRESS|local",
                   help="run on a Dask scheduler at ADDRESS, or on a new local cluster (-j workers, default 2)")
    r.add_argument("--resume", action="store_true", help="skip outputs a previous batch completed")
    r.add_argument("--fail-fast", action="store_true", help="stop at the first failure")
    r.add_argument("--report", type=Path, metavar="FILE.json", help="write every result and the summary as JSON")
    r.add_argument("--progress", choices=("auto", "bar", "log", "none"), default="auto",
                   help="a bar on a terminal, log lines otherwise (default: auto)")
    return p


def _route_options(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """(read options, write options): ``-o`` pairs go to whichever declares them, as for ``convert``."""
    from mocapcompress.batching.plan import writer_for_batch
    from mocapcompress.host.registry import get_registry

    pairs = parse_option_pairs(args.option)
    if not pairs:
        return reader_shortcuts(args), {}
    reg = get_registry()
    writer = reg.writers[writer_for_batch(args.to_format)[0]].item
    reader_keys = {k for p in reg.readers.values() for k in p.item.options}
    return route_options(pairs, reader_shortcuts(args), reader_keys, "readers take", writer)


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``batch`` command; progress and the summary go to ``err``."""
    from mocapcompress.batching.run import batch
    from mocapcompress.batching.progress import make_progress

    read_opts, write_opts = _route_options(args)
    results = batch(
        args.sources,
        args.out,
        args.to_format,
        method=args.method,
        jobs=args.jobs,
        dask=args.dask,
        resume=args.resume,
        fail_fast=args.fail_fast,
        report=args.report,
        write_options=write_opts,
        read_options=read_opts,
        progress=make_progress(err, args.progress),
        **compress_options(args),
    )
    return 1 if any(r.status == "failed" for r in results) else 0
