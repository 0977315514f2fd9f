"""``mocapcompress formats [--options]``: every reader, writer and compressor, and who provides it."""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from mocapcompress.cli.common import global_flags

__all__ = ["add_parser", "run"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "list readers, writers and compressors"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``formats`` on an ``argparse`` subparsers object and return its parser."""
    p = subparsers.add_parser("formats", parents=[global_flags()], help=HELP,
                              description="List the readers, writers and compressors, their extensions "
                                          "and the plugin providing each.")
    p.add_argument("--options", action="store_true", help="also list each one's options")
    return p


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``formats`` command; the tables go to ``out``."""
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
        from mocapcompress.compression.settings import BUDGET_OPTIONS, STAGE_OPTIONS

        print("options the host takes for every compressor (docs/algorithm.md, docs/beyond.md)", file=out)
        print("      " + ", ".join([*BUDGET_OPTIONS, *(f"{k}={v!r}" for k, v in STAGE_OPTIONS.items())]), file=out)
    return 0
