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
from typing import TYPE_CHECKING, Any, TextIO

from mocapcompress.cli.common import (
    BATCH_REPORTS,
    PROG,
    add_compression_arguments,
    add_format_options,
    add_input_arguments,
    add_report_argument,
    add_to_argument,
    add_trim_arguments,
    compress_options,
    detail,
    global_flags,
    is_quiet,
    is_verbose,
    reader_shortcuts,
    route_options,
    trim_options,
    writer_name,
)

if TYPE_CHECKING:
    from mocapcompress.batching.run import BatchResult, Job

__all__ = ["add_parser", "run"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "convert many files (folders, globs) in parallel"

_EPILOG = """\
Outputs mirror each source's tree under --out. --resume skips files whose
output a previous batch completed with the same settings (--frames and
--skip-rest-pose included; see docs/batch.md). A file shorter than --frames
fails with its frame count; the others are converted. With --dask the
workers open the input and output paths themselves: use paths every worker
can read and write (a shared file system). -q shows only the failures; -v
adds, per file, the reader and writer that handled it.
"""


def _jobs(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``batch`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser(
        "batch", parents=[global_flags()], help=HELP,
        description="Convert many motion files, in parallel, into a mirrored output tree.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("sources", nargs="+", metavar="SRC", help="files, folders (recursive) or quoted globs")
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created)")
    add_to_argument(p, required=True)
    add_format_options(p, "it goes to the writer if the writer declares it, and to every reader that declares it")
    add_input_arguments(p, from_format=False,
                        read_option_help="reader option only (repeatable); each reader gets the ones it declares",
                        skeleton_help="one skeleton for every AMC file (default: SUBJECT.asf beside it)")
    add_trim_arguments(p, each="of each file")
    add_compression_arguments(p)
    r = p.add_argument_group("execution")
    r.add_argument("-j", "--jobs", type=_jobs, metavar="N",
                   help="worker processes (default: number of cores; 1 = in this process)")
    r.add_argument("--dask", metavar="ADDRESS|local",
                   help="run on a Dask scheduler at ADDRESS, or on a new local cluster (-j workers, default 2)")
    r.add_argument("--resume", action="store_true", help="skip outputs a previous batch completed")
    r.add_argument("--fail-fast", action="store_true", help="stop at the first failure")
    add_report_argument(r, BATCH_REPORTS, "a JSON report of the batch")
    r.add_argument("--progress", choices=("auto", "bar", "log", "none"), default="auto",
                   help="a bar on a terminal, log lines otherwise (default: auto; -q: none)")
    return p


def _route_options(args: argparse.Namespace, writer: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(read options, write options): ``-o`` pairs go to whichever declares them, as for ``convert``."""
    from mocapcompress.host.options import parse_option_pairs
    from mocapcompress.host.registry import get_registry

    pairs = parse_option_pairs(args.option)
    if not pairs:
        return reader_shortcuts(args), {}
    reg = get_registry()
    reader_keys = {k for p in reg.readers.values() for k in p.item.options}
    return route_options(pairs, reader_shortcuts(args), reader_keys, "readers take", reg.writers[writer].item)


class _Quiet:
    """``-q``: no bar, no log lines, no summary; a failure is still one error line each."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream

    def finished(self, result: BatchResult, done: int, total: int) -> None:
        from mocapcompress.batching.progress import failure_line

        if result.status == "failed":
            print(f"{PROG}: error: {failure_line(result)}", file=self.stream, flush=True)


class _Verbose:
    """``-v``: the chosen progress, plus one line per finished file naming its reader and writer."""

    def __init__(self, inner: Any, args: argparse.Namespace, stream: TextIO, writer: str) -> None:
        from mocapcompress.batching.progress import TerminalProgress
        from mocapcompress.host.registry import get_registry

        self.inner, self.args, self.stream = inner, args, stream
        self.bar = isinstance(inner, TerminalProgress)  # its line is redrawn: clear it first
        provided = get_registry().writers[writer]
        self.writer = f"writer {writer!r} (plugin {provided.plugin})"

    def start(self, total: int) -> None:
        if hasattr(self.inner, "start"):
            self.inner.start(total)

    def started(self, job: Job) -> None:
        if hasattr(self.inner, "started"):
            self.inner.started(job)

    def finished(self, result: BatchResult, done: int, total: int) -> None:
        if self.inner is not None:
            self.inner.finished(result, done, total)
        if result.status == "skipped":
            return
        from mocapcompress.host.registry import get_registry

        try:
            reader = get_registry().reader_for(result.src)
            by = f"reader {reader.item.name!r} (plugin {reader.plugin})"
        except Exception:  # noqa: BLE001 - an unreadable file has its failure line already
            by = "no reader"
        if self.bar:
            self.stream.write("\r\x1b[K")
        detail(self.args, self.stream, f"{result.src}: {by}, {self.writer}, {result.status} in {result.seconds:.3f} s")

    def close(self, results: list[BatchResult]) -> None:
        if hasattr(self.inner, "close"):
            self.inner.close(results)


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``batch`` command; progress and the summary go to ``err``."""
    from mocapcompress.batching.progress import make_progress
    from mocapcompress.batching.run import batch

    writer = writer_name(args.to_format)  # the same names and extensions as convert --to, checked first
    # An extension also picks the outputs' extension (--to .gltf: .gltf files, not the writer's first, .glb).
    to = writer if args.to_format == writer else args.to_format
    read_opts, write_opts = _route_options(args, writer)
    progress: Any
    if is_quiet(args):
        progress = _Quiet(err)
    else:
        progress = make_progress(err, args.progress)
        if is_verbose(args):
            progress = _Verbose(progress, args, err, writer)
    results = batch(
        args.sources,
        args.out,
        to,
        method=args.method,
        jobs=args.jobs,
        dask=args.dask,
        resume=args.resume,
        fail_fast=args.fail_fast,
        report=args.report,
        write_options=write_opts,
        read_options=read_opts,
        progress=progress,
        **trim_options(args),
        **compress_options(args),
    )
    return 1 if any(r.status == "failed" for r in results) else 0
