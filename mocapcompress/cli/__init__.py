"""The command line, one module per subcommand; :func:`main` runs it."""

from __future__ import annotations

from mocapcompress.cli.main import build_parser, main

__all__ = ["main", "build_parser"]
