"""``mocapcompress convert IN OUT``: read one file, compress it, write it in another format."""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from mocapcompress.cli.common import (
    CONVERT_REPORTS,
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
    tell_read,
    trim_options,
    writer_name,
)
from mocapcompress.cli.progress import Elapsed

if TYPE_CHECKING:
    from mocapcompress.conversion import Conversion
    from mocapcompress.host.hookspecs import Writer
    from mocapcompress.host.registry import Provided
    from mocapcompress.metrics import CompressionStats

__all__ = ["add_parser", "run", "format_stats", "stats_document", "STATS_SCHEMA"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "read, compress and write one file"

#: ``schema`` of the ``--stats json`` object; raised when a key changes meaning or goes away.
STATS_SCHEMA = 1

_EPILOG = f"""\
Without --stats, --report, --tolerance or contacts=true, convert does
not measure the errors of its compression: OUT records the method, its options,
the keys and frames, and no error stats.

--stats prints the stats as a table on stderr; --stats json prints one JSON
object on stdout instead (nothing else goes to stdout), with stable keys:

  schema         {STATS_SCHEMA}; raised only when a key changes meaning or goes away
  input, output  the paths given; files: every file written (main file first)
  writer         the writer's name
  bytes          bytes of every file written (main and side files)
  every_frame_bytes  bytes of the same clip with every frame a key, written by
                 the same writer and options (null if that could not be written)
  bytes_percent  100 * bytes / every_frame_bytes
  animations     one object per animation written (glTF and USD inputs may
                 hold several), each with the keys below; the first one's keys
                 are also at the top level
    name, method, compressed (false: the input's own keys were kept)
    keys, frames, key_percent, fps   of the output's timeline
    first_frame, source_frames       the source frame of frame 0, and how many
                 the source has (--frames, --skip-rest-pose)
    rest_pose_dropped                true/false, null without --skip-rest-pose
    unit, unit_source                metres per scene unit; file, user or guess
    error_unit   cm when the unit is known (guessed too: see unit_source), else
                 units (scene units); every distance below is in it
    mean_error, rms_error, max_error, max_error_frame, max_error_joint
                 world joint position error at every frame (frame: the output's)
    mean_error_pct, max_error_pct    in percent of the body height
    mean_angle_error_deg, max_angle_error_deg, max_angle_error_joint
    foot_contacts, max_foot_slide
    file_mean_error, file_max_error, file_max_error_frame, file_max_error_joint,
    file_mean_error_pct, file_max_error_pct
                 the same errors of OUT itself, read back with its format's
                 reader: what the writer's rounding and per-channel keys add
                 (null where OUT could not be read back, or the input's own
                 keys were kept)
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``convert`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser("convert", parents=[global_flags()], help=HELP,
                              description="Read IN, compress it to its key frames and write OUT.",
                              epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", type=Path, metavar="IN")
    p.add_argument("output", type=Path, metavar="OUT")
    add_to_argument(p, default="by OUT's extension")
    add_format_options(p, "it goes to whichever of the reader and the writer declares it (both if both do)")
    add_input_arguments(p)
    add_trim_arguments(p)
    add_compression_arguments(p)
    p.add_argument("--stats", nargs="?", const="text", choices=("text", "json"), metavar="text|json",
                   help="measure the compression and OUT as it plays (read back), and print the stats (even "
                        "with -q): a table on stderr, or with 'json' one JSON object on stdout (its keys are "
                        "listed below); the stats are then recorded in OUT too")
    add_report_argument(p, CONVERT_REPORTS, "saliency and error plots of this conversion")
    return p


def format_stats(stats: CompressionStats, only: tuple[str, ...] | None = None) -> str:
    """The stats as an aligned two-column table (``only``: these rows)."""
    from mocapcompress.metrics import stats_rows

    rows = [r for r in stats_rows(stats) if only is None or r[0] in only]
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
    trimming = trim_options(args)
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
            measure=bool(args.stats),  # the error report only when it is printed (a --report measures anyway)
            **trimming,
            **compress_options(args),
        )
    if is_verbose(args):
        _tell(args, err, done, time.perf_counter() - start, writer)
    if args.skip_rest_pose and not is_quiet(args) and args.stats != "text":  # the table has a row for it
        for w in done.written:  # said even when nothing was dropped: the flag asked a question
            what = f" (animation {w.name!r})" if w.name else ""
            print(f"{PROG}: {args.input}{what}: {w.rest_pose}", file=err)
    if args.stats:
        measured = _measured(args, done, read_opts, trimming)
        size = sum(path.stat().st_size for path in done.outputs)
        every = _every_frame_bytes(args, writer.item.name, read_opts, write_opts, trimming)
        if args.stats == "json":
            doc = stats_document(measured, args.input, args.output, writer.item.name, done.outputs, size, every)
            print(json.dumps(doc, indent=2, allow_nan=False), file=out)
        else:
            print(_stats_text(measured, size, every), file=err)
    return 0


def _measured(args: argparse.Namespace, done: Conversion, read_opts: dict[str, Any],
              trimming: dict[str, Any]) -> list[tuple[str, CompressionStats, bool]]:
    """``(animation name, stats, compressed)`` of every animation written.

    An input whose own keys were kept (a sparse input, no method or budget) has
    no stats from the conversion: it is read again and its keys measured
    against their own playback, as the ``--report`` of such a conversion is.
    """
    from mocapcompress import conversion
    from mocapcompress.metrics import measure
    from mocapcompress.model import KeyframedClip
    from mocapcompress.trim import trim

    takes = list(done.animations) or [("", done.stats)]
    out: list[tuple[str, CompressionStats, bool]] = []
    for index, (name, stats) in enumerate(takes):
        if stats is not None:
            out.append((name, stats, True))
            continue
        opts = dict(read_opts) if len(takes) == 1 else {**read_opts, "animation": str(index)}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the conversion already said whatever the reading warns
            clip = trim(conversion.read(args.input, args.from_format, **opts), **trimming)
        kclip = clip if isinstance(clip, KeyframedClip) else conversion.to_keyframed(clip)
        method = str(kclip.metadata.get("compress:method", "input keys"))
        out.append((name, measure(kclip.sample(), kclip, method=method), False))
    return out


def _every_frame_bytes(args: argparse.Namespace, writer: str, read_opts: dict[str, Any],
                       write_opts: dict[str, Any], trimming: dict[str, Any]) -> int | None:
    """Bytes of the same conversion with every frame a key (method ``none``), in a temporary folder.

    The same reader and writer options and frames, so the sizes compare; None
    when that output cannot be written (it is a reference, never a reason to fail).
    """
    import tempfile

    from mocapcompress import conversion
    from mocapcompress.errors import MocapError

    with tempfile.TemporaryDirectory(prefix="mocapcompress-every-frame-") as tmp:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # said once already, by the real conversion
                ref = conversion.convert(args.input, Path(tmp) / args.output.name, from_format=args.from_format,
                                         to_format=writer, method="none", read_options=dict(read_opts),
                                         write_options=dict(write_opts), **trimming)
        except MocapError:
            return None
        return sum(path.stat().st_size for path in ref.outputs)


def stats_document(measured: list[tuple[str, CompressionStats, bool]], src: Path, dst: Path, writer: str,
                   outputs: tuple[Path, ...], size: int, every: int | None) -> dict[str, Any]:
    """The ``--stats json`` object (the keys are listed in ``convert --help``)."""
    from mocapcompress.jsonvalue import json_value
    from mocapcompress.metrics import stats_fields

    animations = []
    for name, stats, compressed in measured:
        fields = stats_fields(stats, name)
        animations.append({"name": fields.pop("name"), "method": fields.pop("method"), "compressed": compressed,
                           **fields})
    doc: dict[str, Any] = {
        "schema": STATS_SCHEMA,
        "input": str(src),
        "output": str(dst),
        "writer": writer,
        "files": [str(p) for p in outputs],
        "bytes": size,
        "every_frame_bytes": every,
        "bytes_percent": 100.0 * size / every if every else None,
        **animations[0],
        "animations": animations,
    }
    return dict(json_value(doc))


def _stats_text(measured: list[tuple[str, CompressionStats, bool]], size: int, every: int | None) -> str:
    """The ``--stats`` table: one per animation when there are several, the output's size once."""
    from dataclasses import replace  # dataclasses imports inspect: ~10 ms of --help otherwise

    if len(measured) == 1:
        _, stats, _ = measured[0]
        return format_stats(replace(stats, bytes=size, every_frame_bytes=every))
    parts = [f"animation {name!r}\n" + format_stats(stats) for name, stats, _ in measured]
    parts.append(format_stats(replace(measured[0][1], bytes=size, every_frame_bytes=every), only=("size",)))
    return "\n\n".join(parts)


def _tell(args: argparse.Namespace, err: TextIO, done: Conversion, seconds: float, writer: Provided[Writer]) -> None:
    """The ``-v`` lines: who read and wrote which file, and what took how long."""
    tell_read(args, err, args.input)
    for path in done.inputs[1:]:
        detail(args, err, f"also read {path}")
    compressing = None
    measured = [s for _, s in done.animations] if done.animations else [done.stats]
    for w, s in zip(done.written, measured, strict=True):
        what = f"animation {w.name!r}: " if w.name else ""
        if w.method is None:
            detail(args, err, f"{what}kept the input's own keys (a key selection, no --method or budget given)")
            continue
        spent = None if s is None else s.seconds  # filled in only where the pipeline times the selection
        if spent is not None:
            compressing = (compressing or 0.0) + spent
        took = "" if spent is None else f" in {spent:.3f} s"
        detail(args, err, f"{what}compressed with {w.method}: {w.num_keys} of {w.num_frames} frames kept{took}")
    if done.outputs:
        detail(args, err, f"wrote {done.outputs[0]} with writer {writer.item.name!r} (plugin {writer.plugin})")
    for path in done.outputs[1:]:
        detail(args, err, f"also wrote {path}")
    if args.report is not None:
        detail(args, err, f"wrote the report {args.report}")
    rest = "" if compressing is None else f" ({seconds - compressing:.3f} s reading, writing and reporting)"
    detail(args, err, f"done in {seconds:.3f} s{rest}")
