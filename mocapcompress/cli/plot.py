"""The ``plot`` subcommand: ``plot saliency | error | poses FILE``.

``add_parser(subparsers)`` registers it on the main parser; ``run(args, out,
err)`` executes it and returns the exit code. A
:class:`~mocapcompress.errors.MocapError` (unknown joint, matplotlib missing,
bad size) propagates to the caller, like every other subcommand.
``docs/plots.md`` shows each picture and the command that made it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from mocapcompress.cli.common import (
    add_compression_arguments,
    add_format_options,
    add_input_arguments,
    detail,
    frame_range,
    global_flags,
    reader_options,
    tell_read,
)
from mocapcompress.errors import OptionError

if TYPE_CHECKING:
    from mocapcompress.model import Clip, KeyframedClip

__all__ = ["add_parser", "run"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "pictures of what the compression did (needs the 'plot' extra)"

_EPILOG = """\
The picture format follows the extension of --output/-O: .png (default), .svg
or .pdf. Without it the picture is written to ./<FILE stem>_<kind>.png.
-o KEY=VALUE is a reader option, as in every subcommand. See docs/plots.md.
"""

_SIZES = {"saliency": (1200, 700), "error": (1200, 600), "poses": (1200, 800)}


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


def _reader_pair(text: str) -> str:
    """A ``-o`` value: KEY=VALUE; a path is refused with the flag it was meant for (``-o`` was the picture)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=VALUE: use --output/-O for the picture file")
    return text


def _window_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=frame_range, metavar="START:END",
                   help="show only frames START..END (inclusive); the computation still uses the whole clip")


def _common(p: argparse.ArgumentParser, kind: str) -> None:
    w, h = _SIZES[kind]
    p.add_argument("input", type=Path, metavar="FILE", help="motion file (any format a reader handles)")
    p.add_argument("-O", "--output", type=Path, metavar="PICTURE",
                   help=f"picture to write (.png, .svg, .pdf; default ./<FILE stem>_{kind}.png)")
    p.add_argument("--width", type=_positive_int, default=w, help=f"width in pixels (default {w})")
    p.add_argument("--height", type=_positive_int, default=h, help=f"height in pixels (default {h})")
    p.add_argument("--dpi", type=float, default=100.0, help="dots per inch: text size relative to the picture "
                   "(default 100; SVG/PDF sizes are width/dpi inches)")
    r = p.add_argument_group("reading")
    add_input_arguments(r, title=None, read_option_help="reader option (repeatable)")
    add_format_options(r, "it goes to the reader (plot writes no motion file)", type=_reader_pair)


def _saliency_arguments(p: argparse.ArgumentParser) -> None:
    add_compression_arguments(p, only=("sigma", "min_gap", "compress_option"), title="saliency",
                              helps={"compress_option": "any other saliency option (repeatable), "
                                                        "e.g. smooth_extrema=false"})


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``plot`` and its ``saliency``/``error``/``poses`` subcommands; returns the ``plot`` parser."""
    plot = subparsers.add_parser(
        "plot", parents=[global_flags()], help=HELP,
        description="Draw the saliency of a curve, the error of several methods, or the key poses.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = plot.add_subparsers(dest="plot_command", required=True, metavar="KIND")
    kind = {"parents": [global_flags()], "epilog": _EPILOG, "formatter_class": argparse.RawDescriptionHelpFormatter}

    p = sub.add_parser("saliency", help="a motion curve, its saliency, the mean threshold, clusters and keys", **kind)
    _common(p, "saliency")
    p.add_argument("--joint", metavar="NAME", help="joint name (default: the joint whose curves nominate most keys)")
    p.add_argument("--channel", metavar="CHANNEL",
                   help="Xrotation, Yrotation, Zrotation or, on the root, X/Y/Zposition "
                        "(default: the joint's most salient curve)")
    add_compression_arguments(p, only=("ratio",), title=None,
                              helps={"ratio": "show the keys of an exact budget, max(2, round(R * frames)) "
                                              "(default: the method's own keys)"})
    _window_argument(p)
    _saliency_arguments(p)

    p = sub.add_parser("error", help="world joint error over time per method, at one key budget", **kind)
    _common(p, "error")
    p.add_argument("--methods", default="saliency,uniform,curve-simplify,decimate", metavar="A,B,...",
                   help="compressors, comma separated (default: saliency,uniform,curve-simplify,decimate)")
    budget = p.add_mutually_exclusive_group()
    add_compression_arguments(budget, only=("ratio",), title=None,
                              helps={"ratio": "key budget as a fraction of the frames "
                                              "(default: as many keys as the first method keeps on its own)"})
    budget.add_argument("--num-keys", type=_positive_int, dest="num_keys", help="key budget as a count")
    p.add_argument("--unit", choices=("cm", "%", "units"),
                   help="error unit (default: cm when the file's unit is known, else %% of body height)")
    _window_argument(p)

    p = sub.add_parser("poses", help="contact sheet of the key poses as stick figures (front and side)", **kind)
    _common(p, "poses")
    p.add_argument("--max-poses", type=_positive_int, default=12, dest="max_poses", metavar="N",
                   help="at most N poses, evenly spread over the keys, first and last included (default 12)")
    add_compression_arguments(p, only=("method", "ratio"), title=None, helps={
        "method": "compressor for a dense FILE (default: saliency); "
                  "a sparse FILE shows its own keys unless --method or --ratio is given",
        "ratio": "key budget as a fraction of the frames"})
    p.add_argument("--up-axis", choices=("Y", "Z"), dest="up_axis", help="up axis (default: the file's, else Y)")
    _saliency_arguments(p)
    return plot


def _read(args: argparse.Namespace, err: TextIO) -> Clip | KeyframedClip:
    """The clip of ``args.input``: ``-o`` pairs, ``--read-option`` and the shortcuts all go to the reader."""
    from mocapcompress import conversion

    opts = reader_options(args)
    start = time.perf_counter()
    clip = conversion.read(args.input, args.from_format, **opts)
    tell_read(args, err, args.input, time.perf_counter() - start)
    return clip


def _saliency_options(args: argparse.Namespace) -> dict[str, Any]:
    """The saliency options given on the command line, typed by the compressor's own schema."""
    from mocapcompress.host.options import parse_option_pairs, resolve_options
    from mocapcompress.host.registry import get_registry

    given: dict[str, Any] = parse_option_pairs(args.compress_option)
    for key in ("sigma", "min_gap"):
        if getattr(args, key) is not None:
            given[key] = getattr(args, key)
    schema = get_registry().compressor("saliency").item.options
    unknown = sorted(set(given) - set(schema))
    if unknown:
        raise OptionError(f"unknown saliency option(s) {', '.join(unknown)}; known: {', '.join(schema)}")
    resolved = resolve_options("compressor 'saliency'", schema, given)
    return {k: resolved[k] for k in given}


def _output(args: argparse.Namespace) -> Path:
    return args.output if args.output is not None else Path(f"{args.input.stem}_{args.plot_command}.png")


def _dense(clip: Clip | KeyframedClip) -> Clip:
    from mocapcompress.model import KeyframedClip

    return clip.sample() if isinstance(clip, KeyframedClip) else clip


def _cmd_saliency(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from mocapcompress.compression.pipeline import compress
    from mocapcompress.plot.data import most_informative_joint
    from mocapcompress.plot.saliency import plot_saliency

    clip = _dense(_read(args, err))
    opts = _saliency_options(args)
    keys = None
    if args.ratio is not None:
        keys = compress(clip, "saliency", ratio=args.ratio, **opts)[0].keys
    joint = args.joint or most_informative_joint(clip, keys, **opts)
    path, data = plot_saliency(clip, _output(args), joint, args.channel, keys=keys, window=args.frames,
                               width=args.width, height=args.height, dpi=args.dpi, **opts)
    print(f"wrote {path}: {data.label}, {len(data.runs)} candidate clusters, "
          f"{data.kept_picks.size} of {data.keys.size} keys nominated by this curve", file=out)
    return 0


def _cmd_error(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from mocapcompress.plot.error import plot_error

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise OptionError("--methods needs at least one compressor name")
    path, data = plot_error(_read(args, err), _output(args), methods, ratio=args.ratio, num_keys=args.num_keys,
                            unit=args.unit, window=args.frames, width=args.width, height=args.height, dpi=args.dpi)
    suffix = "%" if data.unit == "%" else f" {data.unit}"
    summary = ", ".join(f"{m.method} max {m.max_error.max():.3g}{suffix}" for m in data.methods)
    print(f"wrote {path}: {data.num_keys} keys each; {summary}", file=out)
    return 0


def _cmd_poses(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    from mocapcompress.compression.pipeline import compress
    from mocapcompress.model import KeyframedClip
    from mocapcompress.plot.poses import plot_poses

    clip = _read(args, err)
    opts = _saliency_options(args) if (args.method or "saliency") == "saliency" else {}
    if args.method is None and args.ratio is None and isinstance(clip, KeyframedClip):
        kclip = clip
        if args.compress_option or args.sigma is not None or args.min_gap is not None:
            raise OptionError("FILE is already sparse: saliency options need --method or --ratio to re-compress it")
    else:
        budget = {} if args.ratio is None else {"ratio": args.ratio}
        kclip, _ = compress(_dense(clip), args.method, **opts, **budget)
    path, data = plot_poses(kclip, _output(args), limit=args.max_poses, up_axis=args.up_axis,
                            width=args.width, height=args.height, dpi=args.dpi)
    print(f"wrote {path}: {data.frames.size} of {data.keys.size} key poses", file=out)
    return 0


_KINDS = {"saliency": _cmd_saliency, "error": _cmd_error, "poses": _cmd_poses}


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``plot`` command; the written path and a one-line summary go to ``out``."""
    start = time.perf_counter()
    code = _KINDS[args.plot_command](args, out, err)
    detail(args, err, f"plot {args.plot_command} done in {time.perf_counter() - start:.3f} s (reading included)")
    return code
