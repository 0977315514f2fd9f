"""Exception taxonomy.

Everything the library raises on purpose derives from :class:`MocapError`; the
CLI turns it into one line on stderr and exit code 1. Any other exception is a
bug.
"""

from __future__ import annotations

import os

__all__ = [
    "MocapError",
    "FormatError",
    "UnsupportedFeatureError",
    "UnknownFormatError",
    "MissingDependencyError",
    "PluginError",
    "OptionError",
]


class MocapError(Exception):
    """Base class of every error raised on purpose by mocapcompress."""


class FormatError(MocapError):
    """A file does not follow its format.

    The message reads ``path:line:column: message`` where line and column are
    known (1-based), the way compilers report, so editors can jump to it.

    Parameters
    ----------
    message : str
        What is wrong, without the location.
    path : str or os.PathLike, optional
        The offending file.
    line, column : int, optional
        1-based position of the offending token.
    """

    def __init__(
        self,
        message: str,
        path: str | os.PathLike[str] | None = None,
        line: int | None = None,
        column: int | None = None,
    ) -> None:
        self.message = message
        self.path = None if path is None else os.fspath(path)
        self.line = line
        self.column = column
        super().__init__(self._format())

    def _format(self) -> str:
        location = [str(p) for p in (self.path, self.line, self.column) if p is not None]
        return ":".join(location) + ": " + self.message if location else self.message


class UnsupportedFeatureError(FormatError):
    """A valid file uses something this tool does not handle (yet)."""


class UnknownFormatError(MocapError):
    """No reader or writer matches the requested name, extension or content."""


class MissingDependencyError(MocapError):
    """An optional dependency is needed; the message gives the pip command."""

    def __init__(self, package: str, extra: str, purpose: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"{purpose} needs the '{package}' package: pip install 'mocapcompress[{extra}]'"
        )


class PluginError(MocapError):
    """A plugin is broken or conflicts with another plugin."""


class OptionError(MocapError):
    """An option passed to a reader, writer or compressor is unknown or invalid."""
