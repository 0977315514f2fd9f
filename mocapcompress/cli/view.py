"""``mocapcompress view ORIGINAL [COMPRESSED]``: one self-contained web page comparing the two.

Without COMPRESSED, ORIGINAL is compressed with the same flags ``convert``
takes. The page (``-O``, default ``./<ORIGINAL stem>_view.html``) works offline;
``docs/viewer.md`` describes it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any, TextIO

from mocapcompress.cli.common import (
    add_compression_arguments,
    add_format_options,
    add_input_arguments,
    compress_options,
    detail,
    global_flags,
    reader_options,
    tell_read,
)
from mocapcompress.errors import OptionError

__all__ = ["add_parser", "run"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "a web page playing the compressed clip over the original"

_EPILOG = """\
The page plays the compressed clip with three.js (GLTFLoader + AnimationMixer on
the glTF writer's .glb) over the original, coloured by joint error; it needs no
network. The input flags and -o KEY=VALUE apply to ORIGINAL; COMPRESSED is read
by its extension. See docs/viewer.md.
"""


def _reader_pair(text: str) -> str:
    """A ``-o`` value: KEY=VALUE; a path is refused with the flag it was meant for (``-O`` is the page)."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=VALUE: use --output/-O for the page")
    return text


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``view`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser(
        "view", parents=[global_flags()], help=HELP,
        description="Write one self-contained HTML page that plays the compression of ORIGINAL "
                    "(or COMPRESSED) with three.js over the original, with the joint error in colour.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", type=Path, metavar="ORIGINAL", help="motion file (any format a reader handles)")
    p.add_argument("compressed", type=Path, nargs="?", metavar="COMPRESSED",
                   help="its compression, in any readable format (default: compress ORIGINAL with the flags below)")
    p.add_argument("-O", "--output", type=Path, metavar="PAGE",
                   help="the page to write (default ./<ORIGINAL stem>_view.html)")
    p.add_argument("--open", action="store_true", help="open the page in the default web browser")
    r = p.add_argument_group("reading")
    add_input_arguments(r, title=None, read_option_help="reader option for ORIGINAL (repeatable)")
    add_format_options(r, "it goes to ORIGINAL's reader (view writes no motion file)", type=_reader_pair)
    add_compression_arguments(p)
    return p


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``view`` command; the written page's path goes to ``out``."""
    from mocapcompress.viewer import prepare, write_page

    output: Path = args.output or Path(f"{args.input.stem}_view.html")
    if output.suffix.lower() not in (".html", ".htm"):
        raise OptionError(f"{output}: the page is HTML; give -O a .html name")
    opts = compress_options(args)
    if args.compressed is not None and (opts or args.method):
        raise OptionError("view: compression flags apply only without COMPRESSED (it is already compressed)")
    start = time.perf_counter()
    clips = prepare(args.input, args.compressed, from_format=args.from_format, read_options=reader_options(args),
                    method=args.method, **opts)
    tell_read(args, err, args.input)
    page = write_page(output, clips, title=f"{args.input.name} - mocapcompress viewer")
    kb = page.stat().st_size / 1024
    for c in clips:
        detail(args, err, f"{c.name}: {len(c.keys)} keys of {c.error.shape[0]} frames, "
                          f"max joint error {c.error.max() * 100:.2f} cm")
    detail(args, err, f"wrote {page} ({kb:.0f} KiB) in {time.perf_counter() - start:.3f} s")
    print(page, file=out)
    if args.open:
        import webbrowser

        webbrowser.open(page.absolute().as_uri())
    return 0
