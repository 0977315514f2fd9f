"""What every subcommand shares: the parser class, the flags declared once, messages and warnings.

Each flag several subcommands take is declared here, once: the global flags
(``--traceback -q -v``), the input flags (``--from --read-option --skeleton
--fps``), the format options (``-o KEY=VALUE``), ``--to``, ``--report`` and the
compression group. The subcommand modules only add what is their own.

This module stays light (no numpy user, no plugin loading at import) so that
``mocapcompress --help`` is quick: at import the CLI modules load only the
standard library and :mod:`mocapcompress.errors`; ``host`` (pluggy), the
registry and the rest are imported in the functions that use them.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TextIO

from mocapcompress.errors import OptionError, UnknownFormatError

if TYPE_CHECKING:
    from mocapcompress.host.hookspecs import Writer

__all__ = [
    "PROG",
    "Parser",
    "add_compression_arguments",
    "add_format_options",
    "add_global_flags",
    "add_input_arguments",
    "add_report_argument",
    "add_to_argument",
    "add_trim_arguments",
    "add_version_flag",
    "compress_options",
    "detail",
    "did_you_mean",
    "frame_range",
    "global_flags",
    "installed_version",
    "is_quiet",
    "is_verbose",
    "one_line_warnings",
    "reader_options",
    "reader_shortcuts",
    "route_options",
    "tell_read",
    "selected_parser",
    "trim_options",
    "unknown_arguments",
    "writer_name",
]

PROG = "mocapcompress"

_COMPRESSION_FLAGS = ("ratio", "tolerance", "sigma", "min_gap")

#: ``--report`` kinds by extension, as ``conversion.convert`` (``plot.report``) writes them.
CONVERT_REPORTS = {
    ".html": "a web page with both plots embedded",
    ".htm": "a web page with both plots embedded",
    ".png": "both plots stacked in one picture",
    ".svg": "both plots stacked in one picture",
    ".pdf": "both plots stacked in one picture",
}
#: ``--report`` kinds by extension, as ``batching.run.batch`` writes them.
BATCH_REPORTS = {".json": "every result and the summary"}


# --- the parser -----------------------------------------------------------------------------


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or ``""`` when none is close."""
    import difflib  # only for a message: ~1 ms of every start-up otherwise

    close = difflib.get_close_matches(word, list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors end in one line ``mocapcompress: error: ...`` (exit 2).

    Subparsers are made of this class too (``add_subparsers`` uses the
    parent's class), so a subcommand's error shows that subcommand's usage but
    is still prefixed by the program name alone, as scripts grep for it.
    """

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        sys.stderr.write(f"{PROG}: error: {message.replace(chr(10), ' ')}\n")  # one line, always
        raise SystemExit(2)

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        # argparse (3.11) has no suggestions; this is where it rejects a choice, so suggest here.
        if action.choices is None or value in action.choices:
            return
        names = [str(c) for c in action.choices]
        hint = did_you_mean(str(value), names) or f" (choose from {', '.join(names)})"
        if isinstance(action, argparse._SubParsersAction):
            what = str(action.metavar or "command").lower()
            where = self.prog.removeprefix(PROG).strip()
            raise argparse.ArgumentError(None, f"unknown {where + ' ' if where else ''}{what} {value!r}{hint}")
        raise argparse.ArgumentError(action, f"invalid choice: {value!r}{hint}")


def selected_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost (sub)parser ``args`` went through: ``plot saliency``'s for ``plot saliency ...``."""
    while True:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        name = getattr(args, subs[0].dest, None) if subs else None
        if name not in (subs[0].choices if subs else {}):
            return parser
        parser = subs[0].choices[name]


def unknown_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace, extras: Sequence[str]) -> None:
    """Refuse what no parser recognised, suggesting the closest real option; exits 2.

    The suggestions come from the subcommand the arguments selected and the
    global flags, so ``convert ... --tolerence 1%`` suggests ``--tolerance``.
    """
    selected = selected_parser(parser, args)
    options = [o for o in (*parser._option_string_actions, *selected._option_string_actions) if o.startswith("--")]
    for extra in extras:
        if extra.startswith("-") and len(extra) > 1 and not _is_number(extra):
            flag = extra.split("=", 1)[0]
            selected.error(f"unknown option {flag!r}{did_you_mean(flag, options)}")
    selected.error(f"unrecognized arguments: {' '.join(extras)}")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class _VersionAction(argparse.Action):
    """``--version``: the installed distribution's version, looked up only when asked."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: Any = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        print(f"{PROG} {installed_version()}", file=sys.stdout)
        parser.exit()


def installed_version() -> str:
    """The version in the installed distribution's metadata (``pip install`` wrote it)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(PROG)
    except PackageNotFoundError:  # a source tree on sys.path, never installed
        return "(not installed)"


def add_version_flag(p: argparse.ArgumentParser) -> None:
    """``--version`` on the top-level parser."""
    p.add_argument("--version", action=_VersionAction, help="print the installed version and exit")


# --- flags every subcommand takes -----------------------------------------------------------


def add_global_flags(p: argparse.ArgumentParser, *, top: bool = False) -> None:
    """``--traceback``, ``-q/--quiet``, ``-v/--verbose`` on ``p``.

    On the top-level parser (``top``) they default to off; on a subcommand
    the default is suppressed, so the flag given before the subcommand is not
    overwritten by the subcommand's own default: both positions work.
    """
    default: Any = False if top else argparse.SUPPRESS
    p.add_argument("--traceback", action="store_true", default=default, help="show the full stack on errors")
    p.add_argument("-q", "--quiet", action="store_true", default=default,
                   help="no warnings, no progress (errors and asked-for output such as --stats still show)")
    p.add_argument("-v", "--verbose", action="store_true", default=default,
                   help="more detail on stderr: which reader, writer and plugin handled each file, stage timings")


def global_flags() -> argparse.ArgumentParser:
    """A parent parser giving a subcommand the global flags (see :func:`add_global_flags`)."""
    p = argparse.ArgumentParser(add_help=False)
    add_global_flags(p)
    return p


def is_quiet(args: argparse.Namespace) -> bool:
    """Whether ``-q`` was given (before or after the subcommand)."""
    return bool(getattr(args, "quiet", False))


def is_verbose(args: argparse.Namespace) -> bool:
    """Whether ``-v`` was given (before or after the subcommand)."""
    return bool(getattr(args, "verbose", False))


def detail(args: argparse.Namespace, err: TextIO, message: str) -> None:
    """One ``mocapcompress: message`` line on ``err``, only with ``-v``."""
    if is_verbose(args):
        print(f"{PROG}: {message}", file=err)


def tell_read(args: argparse.Namespace, err: TextIO, path: Path, seconds: float | None = None) -> None:
    """``-v``: which reader (and plugin) read ``path``, and in how long when known."""
    if not is_verbose(args):
        return
    from mocapcompress.host.registry import get_registry

    # Resolved again after the reading: by name or extension it is a lookup; sniffing reads 4 KB.
    reader = get_registry().reader_for(path, getattr(args, "from_format", None))
    took = "" if seconds is None else f" in {seconds:.3f} s"
    detail(args, err, f"read {path} with reader {reader.item.name!r} (plugin {reader.plugin}){took}")


# --- input, format options, --to, --report --------------------------------------------------


def add_input_arguments(
    p: Any,
    *,
    title: str | None = "input",
    from_format: bool = True,
    read_option_help: str = "reader option only (repeatable), e.g. --read-option lenient=true",
    skeleton_help: str = "skeleton file for formats that keep it apart (ASF for AMC)",
) -> None:
    """``--from --read-option --skeleton --fps``: how the input is read (see :func:`reader_shortcuts`)."""
    g: Any = p.add_argument_group(title) if title else p
    if from_format:
        g.add_argument("--from", dest="from_format", metavar="NAME",
                       help="reader name (default: by extension, then content)")
    g.add_argument("--read-option", action="append", default=[], metavar="KEY=VALUE", help=read_option_help)
    g.add_argument("--skeleton", type=Path, metavar="FILE", help=skeleton_help)
    g.add_argument("--fps", type=float, help="frame rate for formats that do not store one (AMC)")


def add_format_options(p: Any, goes_to: str, *, type: Callable[[str], str] = str) -> None:
    """``-o/--option KEY=VALUE`` (repeatable): a reader or writer option; ``goes_to`` says whose."""
    p.add_argument("-o", "--option", action="append", default=[], metavar="KEY=VALUE", type=type,
                   help=f"format option (repeatable), e.g. -o dense=true: {goes_to} "
                        f"('formats --options' lists them)")


def add_to_argument(p: Any, *, required: bool = False, default: str = "") -> None:
    """``--to NAME``: a writer name or one of its extensions, the same in every subcommand."""
    p.add_argument("--to", dest="to_format", metavar="FORMAT", required=required,
                   help="writer name or one of its extensions, e.g. bvh, gltf, glb, .usdc"
                        + (f" (default: {default})" if default else ""))


def _report_type(kinds: Mapping[str, str]) -> Callable[[str], Path]:
    def report_path(text: str) -> Path:
        if Path(text).suffix.lower() not in kinds:
            raise argparse.ArgumentTypeError(
                f"{text!r}: the extension picks the report's kind; use one of {', '.join(kinds)}")
        return Path(text)

    return report_path


def add_report_argument(p: Any, kinds: Mapping[str, str], what: str) -> None:
    """``--report FILE``: ``what`` is written there, in the kind ``FILE``'s extension picks among ``kinds``.

    A wrong extension is a usage error, so it fails before any work is done.
    """
    by_kind: dict[str, list[str]] = {}
    for ext, kind in kinds.items():
        by_kind.setdefault(kind, []).append(ext)
    listed = ", ".join(f"{' '.join(exts)} ({kind})" for kind, exts in by_kind.items())
    p.add_argument("--report", type=_report_type(kinds), metavar="FILE",
                   help=f"also write {what}; the kind follows FILE's extension: {listed}".replace("%", "%%"))


def writer_name(to: str) -> str:
    """The writer a ``--to`` value names: a writer name, or an extension one writer claims.

    ``glb``, ``.glb`` and ``gltf`` all give ``gltf``. (Until
    ``Registry.writer_for`` accepts an extension as a name, the CLI resolves it
    here, so ``convert`` and ``batch`` accept the same values.)

    Raises
    ------
    UnknownFormatError
        When nothing is named so or claims the extension, or two writers claim it.
    """
    from mocapcompress.host.registry import get_registry

    writers = get_registry().writers
    if to in writers:
        return to
    ext = "." + to.lstrip(".").lower()
    claim = [name for name, p in writers.items() if ext in (e.lower() for e in p.item.extensions)]
    if len(claim) == 1:
        return claim[0]
    if claim:
        raise UnknownFormatError(f"--to {to}: the extension {ext} is claimed by the writers {', '.join(claim)}; "
                                 f"name one of them")
    exts = sorted({e for p in writers.values() for e in p.item.extensions})
    hint = did_you_mean(to, [*writers, *exts, *(e.lstrip(".") for e in exts)])
    raise UnknownFormatError(f"no writer named or with the extension {to!r}{hint}; "
                             f"writers: {', '.join(writers) or 'none'}; extensions: {' '.join(exts) or 'none'}")


# --- frames ---------------------------------------------------------------------------------


def frame_range(text: str) -> tuple[int, int]:
    """An argparse type: ``START:END``, two frame numbers (0-based, inclusive), as ``plot`` and ``convert`` take.

    Only the form is checked here (a usage error, exit 2); the range is checked
    against the clip once it is read (:func:`mocapcompress.trim.trim`, exit 1).
    """
    start, sep, end = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(start), int(end)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} must look like START:END (frame numbers)") from None


def add_trim_arguments(p: Any, *, title: str | None = "frames", each: str = "") -> None:
    """``--frames START:END`` and ``--skip-rest-pose``: which source frames are converted (``each``: "of each file")."""
    g: Any = p.add_argument_group(title) if title else p
    of = f" {each}" if each else ""
    g.add_argument("--frames", type=frame_range, metavar="START:END",
                   help=f"convert only source frames START..END{of} (0-based, inclusive; the frame numbers "
                        f"of 'info' and 'plot', also with --skip-rest-pose); the output starts at its frame 0")
    g.add_argument("--skip-rest-pose", action="store_true",
                   help=f"drop frame 0{of} when it is a rest (T-) pose prepended to the motion, as in the CMU "
                        f"BVH conversions; says on stderr what was dropped, or that nothing was")


def trim_options(args: argparse.Namespace) -> dict[str, Any]:
    """``frames`` and ``skip_rest_pose`` for :func:`mocapcompress.conversion.convert`, only those given."""
    opts: dict[str, Any] = {}
    if getattr(args, "frames", None) is not None:
        opts["frames"] = tuple(args.frames)
    if getattr(args, "skip_rest_pose", False):
        opts["skip_rest_pose"] = True
    return opts


# --- compression ----------------------------------------------------------------------------

_COMPRESSION_ARGUMENTS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "method": (("--method",), {
        "metavar": "NAME", "help": "compressor name ('formats' lists them); default: the built-in default"}),
    "ratio": (("--ratio",), {
        "type": float, "metavar": "R", "help": "keep exactly max(2, round(R * frames)) keys"}),
    "tolerance": (("--tolerance",), {
        "metavar": "ERROR", "help": "maximum world joint error: '1cm', '0.5%%' of body height, or scene units"}),
    "sigma": (("--sigma",), {
        "type": float, "metavar": "S", "help": "saliency scale in seconds"}),
    "min_gap": (("--min-gap",), {
        "type": float, "dest": "min_gap", "metavar": "S", "help": "minimum seconds between keys"}),
    "compress_option": (("--compress-option",), {
        "action": "append", "metavar": "KEY=VALUE", "default": [],
        "help": "any other compressor option (repeatable), e.g. fit=true"}),
}


def add_compression_arguments(
    p: Any,
    *,
    only: Collection[str] | None = None,
    title: str | None = "compression",
    helps: Mapping[str, str] | None = None,
) -> Any:
    """``--method --ratio --tolerance --sigma --min-gap --compress-option`` on ``p``.

    Parameters
    ----------
    p : parser or argument group
    only : collection of str, optional
        The flags to add, by destination (``"ratio"``, ``"min_gap"``, ...); default all.
    title : str or None
        The help section they are listed under; None adds them to ``p`` itself
        (a mutually exclusive group, say).
    helps : mapping, optional
        A subcommand's own help text for some of them (``plot``'s ``--ratio``).

    Returns
    -------
    The group the flags were added to.
    """
    g = p.add_argument_group(title) if title else p
    for key, (flags, spec) in _COMPRESSION_ARGUMENTS.items():
        if only is None or key in only:
            spec = dict(spec)
            if helps and key in helps:
                spec["help"] = helps[key]
            g.add_argument(*flags, **spec)
    return g


def compress_options(args: argparse.Namespace) -> dict[str, Any]:
    """The compressor options the parsed arguments ask for (only those given)."""
    from mocapcompress.host.options import parse_option_pairs

    opts: dict[str, Any] = parse_option_pairs(getattr(args, "compress_option", None))
    for key in _COMPRESSION_FLAGS:
        value = getattr(args, key, None)
        if value is not None:
            opts[key] = value
    return opts


def reader_shortcuts(args: argparse.Namespace) -> dict[str, Any]:
    """``--read-option`` pairs plus ``--skeleton`` and ``--fps`` as reader options."""
    from mocapcompress.host.options import parse_option_pairs

    opts: dict[str, Any] = parse_option_pairs(getattr(args, "read_option", None))
    if getattr(args, "skeleton", None) is not None:
        opts["skeleton"] = str(args.skeleton.absolute())
    if getattr(args, "fps", None) is not None:
        opts["fps"] = args.fps
    return opts


def reader_options(args: argparse.Namespace) -> dict[str, Any]:
    """Every reader option of a command that writes nothing (``info``, ``bench``, ``plot``).

    ``-o`` pairs join ``--read-option`` and the shortcuts: there is no writer to
    share them with, and the reader checks the keys against its own options,
    so a typo is still its one-line error.
    """
    from mocapcompress.host.options import parse_option_pairs

    return {**reader_shortcuts(args), **parse_option_pairs(getattr(args, "option", None))}


def route_options(
    pairs: dict[str, Any],
    read_opts: dict[str, Any],
    reader_keys: Collection[str],
    readers_say: str,
    writer: Writer | None,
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
    writer : Writer or None
        None where nothing is written (``plot``): every pair is then a reader's.

    Raises
    ------
    OptionError
        For a key neither side declares, naming what each accepts: a typo never passes silently.
    """
    read_opts, write_opts = dict(read_opts), {}
    writer_keys = writer.options if writer is not None else {}
    for key, value in pairs.items():
        if key not in reader_keys and key not in writer_keys:
            names = ", ".join(sorted(reader_keys)) or "none"
            hint = did_you_mean(key, [*reader_keys, *writer_keys])
            if writer is None:
                raise OptionError(f"unknown option {key}{hint} ({readers_say}: {names})")
            raise OptionError(
                f"unknown option {key}{hint} ({readers_say}: {names}; "
                f"writer {writer.name!r} takes: {', '.join(writer.options) or 'none'})"
            )
        if key in reader_keys:
            read_opts[key] = value
        if key in writer_keys:
            write_opts[key] = value
    return read_opts, write_opts


# --- warnings -------------------------------------------------------------------------------


def _is_default_impl(impl: Any) -> bool:
    return getattr(impl, "__module__", None) == "warnings" and getattr(impl, "__name__", "") == "_showwarnmsg_impl"


@contextmanager
def one_line_warnings(err: TextIO, *, quiet: bool = False, verbose: bool = False) -> Iterator[None]:
    """While in the block, every warning is one ``mocapcompress: warning: ...`` line on ``err``.

    Python's form (``file.py:12: UserWarning: ...`` and the source line) is
    noise to a command-line user; numpy's RuntimeWarnings go the same way.
    ``quiet`` drops warnings; ``verbose`` adds the category and where it was
    raised. The previous ``warnings.showwarning`` and filters come back on exit.
    """
    with warnings.catch_warnings():
        if quiet:
            warnings.simplefilter("ignore")
        # A caller recording warnings (pytest.warns, catch_warnings(record=True)) still gets them:
        # replacing showwarning would otherwise bypass its recorder.
        recorder = warnings._showwarnmsg_impl  # type: ignore[attr-defined]
        forward = None if _is_default_impl(recorder) else recorder

        def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                 file: TextIO | None = None, line: str | None = None) -> None:
            text = " ".join(str(message).split())
            where = f" ({category.__name__} at {filename}:{lineno})" if verbose else ""
            try:
                print(f"{PROG}: warning: {text}{where}", file=err)
            except (OSError, ValueError):  # a closed stderr must not turn a warning into an error
                pass
            if forward is not None:
                forward(warnings.WarningMessage(message, category, filename, lineno, file, line))

        warnings.showwarning = show
        yield


#: Flags whose value may be left out (argparse ``nargs="?"``), with the values they take. A bare
#: flag before a positional argument (``convert --stats IN OUT``) must not swallow ``IN`` as its
#: value: :func:`bind_optional_values` writes such a flag as ``--flag=<const>`` first.
OPTIONAL_VALUES: dict[str, tuple[str, ...]] = {"--stats": ("text", "json")}


def _looks_like_a_path(token: str) -> bool:
    # No flag value has a dot or a separator; a file name nearly always does (or exists).
    return "." in token or "/" in token or "\\" in token or Path(token).exists()


def bind_optional_values(argv: Sequence[str]) -> list[str]:
    """``argv`` with every bare flag of :data:`OPTIONAL_VALUES` that is followed by a path (or nothing)
    bound to its first value (``["--stats", "in.bvh"]`` -> ``["--stats=text", "in.bvh"]``). A
    following word that is no path stays the flag's value, so ``--stats yaml`` is still refused as
    an invalid choice. Nothing after ``--`` is touched."""
    out = list(argv)
    for i, token in enumerate(out):
        if token == "--":
            break
        values = OPTIONAL_VALUES.get(token)
        if values is not None and (i + 1 == len(out) or (out[i + 1] not in values and _looks_like_a_path(out[i + 1]))):
            out[i] = f"{token}={values[0]}"
    return out
