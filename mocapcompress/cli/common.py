"""Arguments several commands share: compression settings and reader shortcuts."""

from __future__ import annotations

import argparse
from collections.abc import Collection
from typing import Any

from mocapcompress.errors import OptionError
from mocapcompress.host.hookspecs import Writer
from mocapcompress.host.options import parse_option_pairs

__all__ = ["add_compression_arguments", "compress_options", "reader_shortcuts", "route_options", "traceback_flag"]

_COMPRESSION_FLAGS = ("ratio", "tolerance", "sigma", "min_gap")


def traceback_flag() -> argparse.ArgumentParser:
    """A parent parser giving a subcommand ``--traceback`` (so it may follow the subcommand too).

    The default is suppressed, so the flag given before the subcommand is not
    overwritten by the subcommand's own default.
    """
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS,
                   help="show the full stack on errors")
    return p


def add_compression_arguments(p: argparse.ArgumentParser) -> None:
    """``--method --ratio --tolerance --sigma --min-gap --compress-option`` on ``p``."""
    g = p.add_argument_group("compression")
    g.add_argument("--method", help="compressor name (see 'formats'); default: the built-in default")
    g.add_argument("--ratio", type=float, help="keep exactly max(2, round(R * frames)) keys")
    g.add_argument("--tolerance", help="maximum world joint error: '1cm', '0.5%%' of body height, or scene units")
    g.add_argument("--sigma", type=float, help="saliency scale in seconds")
    g.add_argument("--min-gap", type=float, dest="min_gap", help="minimum seconds between keys")
    g.add_argument("--compress-option", action="append", metavar="KEY=VALUE", default=[],
                   help="any other compressor option (repeatable), e.g. fit=true")


def compress_options(args: argparse.Namespace) -> dict[str, Any]:
    """The compressor options the parsed arguments ask for (only those given)."""
    opts: dict[str, Any] = parse_option_pairs(args.compress_option)
    for key in _COMPRESSION_FLAGS:
        value = getattr(args, key)
        if value is not None:
            opts[key] = value
    return opts


def reader_shortcuts(args: argparse.Namespace) -> dict[str, Any]:
    """``--read-option`` pairs plus ``--skeleton`` and ``--fps`` as reader options."""
    opts: dict[str, Any] = parse_option_pairs(getattr(args, "read_option", None))
    if getattr(args, "skeleton", None) is not None:
        opts["skeleton"] = str(args.skeleton.absolute())
    if getattr(args, "fps", None) is not None:
        opts["fps"] = args.fps
    return opts


def route_options(
    pairs: dict[str, Any],
    read_opts: dict[str, Any],
    reader_keys: Collection[str],
    readers_say: str,
    writer: Writer,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Send each ``-o key=value`` pair to the reader side, the writer, or both, by who declares it.

    Parameters
    ----------
    pairs : dict
        The ``-o`` pairs.
    read_opts : dict
        Reader options already given (``--read-option``, shortcuts); updated copy returned.
    reader_keys : collection of str
        The option names the reader(s) declare.
    readers_say : str
        How the error names the reader side ("reader 'bvh' takes", "readers take").
    writer : Writer

    Raises
    ------
    OptionError
        For a key neither side declares, naming what each accepts: a typo never passes silently.
    """
    read_opts, write_opts = dict(read_opts), {}
    for key, value in pairs.items():
        if key not in reader_keys and key not in writer.options:
            raise OptionError(
                f"unknown option {key} ({readers_say}: {', '.join(sorted(reader_keys)) or 'none'}; "
                f"writer {writer.name!r} takes: {', '.join(writer.options) or 'none'})"
            )
        if key in reader_keys:
            read_opts[key] = value
        if key in writer.options:
            write_opts[key] = value
    return read_opts, write_opts
