"""Reading Acclaim text files: decoding and comment stripping shared by ASF and AMC."""

from __future__ import annotations

import os
from pathlib import Path

from mocapcompress.errors import FormatError

__all__ = ["read_text", "strip_comment", "is_number"]


def read_text(path: str | os.PathLike[str]) -> str:
    """The file's text, UTF-8 (with or without BOM) or else Latin-1.

    Acclaim files are ASCII in practice, but VICON tools write Windows paths
    and notes into comments, so an undecodable byte must not fail the read.
    ``str.splitlines`` later handles LF, CRLF and mixed line endings.
    """
    data = Path(path).read_bytes()
    if b"\x00" in data[:4096]:
        raise FormatError("binary data (NUL bytes): not an Acclaim text file", path, 1)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def strip_comment(line: str) -> str:
    """``line`` without its ``#`` comment (the spec: ignore text to end of line)."""
    cut = line.find("#")
    return line if cut < 0 else line[:cut]


def is_number(text: str) -> bool:
    """Whether ``float(text)`` accepts ``text`` (finite or not: callers check the range)."""
    try:
        float(text)
    except ValueError:
        return False
    return True
