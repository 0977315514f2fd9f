"""``mocapcompress plugins``: the loaded plugins, their distributions, versions and hooks."""

from __future__ import annotations

import argparse
from typing import Any, TextIO

from mocapcompress.cli.common import global_flags

__all__ = ["add_parser", "run"]

#: What ``mocapcompress --help`` says of this subcommand (also without building its parser).
HELP = "list loaded plugins, their versions and hooks"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``plugins`` on an ``argparse`` subparsers object and return its parser."""
    return subparsers.add_parser("plugins", parents=[global_flags()],
                                 help=HELP,
                                 description="List the loaded plugins with their versions and hooks, "
                                             "and the plugins that failed to load.")


def run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """Run a parsed ``plugins`` command; the list goes to ``out``."""
    from mocapcompress.host.manager import plugin_failures, plugin_infos

    for info in plugin_infos():
        version = f"{info.distribution} {info.version}" if info.distribution else "(not installed)"
        print(f"{info.name:<28} {version:<28} {', '.join(info.hooks)}", file=out)
    for failure in plugin_failures():
        print(f"{failure.name:<28} FAILED ({failure.value}): {failure.error}", file=out)
    return 0
