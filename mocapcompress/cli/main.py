"""The command line: ``mocapcompress convert | info | bench | batch | plot | formats | plugins``.

Each subcommand is a module of this package with ``add_parser(subparsers)``
and ``run(args, out, err) -> int``; this module builds the parser from them
and runs the chosen one.

Exit codes: 0 success, 1 a :class:`~mocapcompress.errors.MocapError` (one line
on stderr), 2 a usage error (one line ``mocapcompress: error: ...`` after the
usage). ``--traceback`` shows the stack of an error; ``-q`` silences warnings
and progress, ``-v`` adds detail; all three may come before or after the
subcommand.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Sequence
from contextlib import redirect_stderr, redirect_stdout
from types import ModuleType
from typing import TextIO

# Each subcommand's module, imported by its own name: never through the package being initialised.
import mocapcompress.cli.batch as batch
import mocapcompress.cli.bench as bench
import mocapcompress.cli.convert as convert
import mocapcompress.cli.formats as formats
import mocapcompress.cli.info as info
import mocapcompress.cli.plot as plot
import mocapcompress.cli.plugins as plugins
import mocapcompress.cli.view as view
from mocapcompress.cli.common import (
    PROG,
    Parser,
    add_global_flags,
    add_version_flag,
    bind_optional_values,
    one_line_warnings,
    selected_parser,
    unknown_arguments,
)
from mocapcompress.errors import MocapError

__all__ = ["main", "build_parser"]

#: The subcommands in the order ``--help`` lists them.
SUBCOMMANDS: dict[str, ModuleType] = {
    "convert": convert,
    "info": info,
    "bench": bench,
    "formats": formats,
    "plugins": plugins,
    "batch": batch,
    "plot": plot,
    "view": view,
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line: every subcommand with its arguments (``main`` parses with it).

    With ``command``, only that subcommand gets its arguments; the others are registered by name
    and help alone, which is all the top-level parser shows (``--help``) and checks (an unknown
    command). ``main`` passes the command it finds in its arguments: building the seven other
    subcommands' parsers is ~4 ms of every start-up.
    """
    parser = Parser(
        prog=PROG,
        description="Convert motion capture between formats and compress it to its key frames.",
    )
    add_version_flag(parser)
    add_global_flags(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        if command is None or name == command:
            module.add_parser(sub)
        else:
            sub.add_parser(name, help=module.HELP)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` selects: its first word that is no option, if that names one (else None).

    The top-level options take no values, so that word is the one the top-level parser hands to a
    subcommand; when it is no subcommand the top-level parser reports it, seeing every name.
    """
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in SUBCOMMANDS else None


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """Parse ``argv`` with the parser of the subcommand it names; a usage error prints its one line and
    raises ``SystemExit(2)``."""
    bound = bind_optional_values(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command(bound))
    args, extras = parser.parse_known_args(bound)
    if extras:  # parse_known_args, so the suggestion can come from the subcommand's own options
        unknown_arguments(parser, args, extras)
    if args.quiet and args.verbose:
        selected_parser(parser, args).error("-q/--quiet and -v/--verbose cannot be used together")
    return args


_exit_hooked = False


def _leave_the_exit_collections() -> None:
    """Have the interpreter's exit skip its garbage collections over what is alive then (once per process;
    only when :func:`main` runs as the program, ``argv`` from the command line: a program that calls
    it with arguments keeps its own exit as it was).

    Finalisation runs full collections over every object still tracked: with numpy, the plugins
    and a clip's arrays that is ~20 ms of a convert's exit (~11 ms of ``import numpy``'s), for
    objects the process drops anyway. ``gc.freeze`` as an exit handler moves them out of those
    passes. It runs after every exit handler registered later (a library's cleanup); files are
    closed by then (the writers close theirs, the interpreter flushes stdout and stderr itself),
    and Python never promised ``__del__`` to objects alive at exit.
    """
    global _exit_hooked
    if not _exit_hooked:
        import atexit
        import gc

        atexit.register(gc.freeze)
        _exit_hooked = True


def main(argv: Sequence[str] | None = None, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """Run the CLI; returns the exit code instead of exiting.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).
    out, err : text streams, optional
        Where output and messages go (default stdout and stderr); ``--help``
        and usage errors go there too.
    """
    out = out or sys.stdout
    err = err or sys.stderr
    if argv is None:
        _leave_the_exit_collections()
    try:
        with redirect_stdout(out), redirect_stderr(err):  # argparse prints to sys.stdout/stderr itself
            args = _parse(argv)
    except SystemExit as exc:  # argparse: 0 for --help/--version, 2 for usage errors
        return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
    # SIGTERM (kill, a CI timeout) raises in the main thread like Ctrl-C, so every `finally` and
    # the output stage's cleanup run: no hidden .part file survives a terminated convert.
    terminated: list[int] = []

    def on_term(signum: int, frame: object) -> None:
        terminated.append(signum)
        raise KeyboardInterrupt

    previous = None
    if threading.current_thread() is threading.main_thread() and hasattr(signal, "SIGTERM"):
        previous = signal.signal(signal.SIGTERM, on_term)
    try:
        with one_line_warnings(err, quiet=args.quiet, verbose=args.verbose):
            code = _run(args, out, err)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 128 + terminated[0] if terminated else code


def _run(args: argparse.Namespace, out: TextIO, err: TextIO) -> int:
    """The chosen subcommand, every failure turned into its exit code and one line."""
    try:
        return SUBCOMMANDS[args.command].run(args, out, err)
    except MocapError as exc:
        if args.traceback:
            import traceback  # only for --traceback: the module (and linecache) stay out of start-up

            traceback.print_exc(file=err)
        print(f"{PROG}: error: {exc}", file=err)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=err)
        return 130
    except BrokenPipeError:
        # The reader of our output went away (`mocapcompress bench ... | head`): stop quietly, like
        # other command-line tools, and keep the interpreter's final flush from failing too.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # noqa: BLE001 - a bug still gets the one-line contract
        if args.traceback:
            import traceback

            traceback.print_exc(file=err)
        where = f" ({args.input})" if getattr(args, "input", None) else ""
        print(f"{PROG}: internal error{where}: {type(exc).__name__}: {exc} "
              f"(a bug: please report it with the output of --traceback)", file=err)
        return 1
