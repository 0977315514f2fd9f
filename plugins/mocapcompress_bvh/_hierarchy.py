"""The HIERARCHY section of a BVH file: tokens with positions, and a recursive-descent parser.

The parser works on the raw bytes so that every error can name the line and
column (1-based, in bytes; a tab counts as one column) of the offending token.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mocapcompress.errors import FormatError

__all__ = ["Hierarchy", "Source", "parse_hierarchy", "CHANNEL_NAMES", "canonical_channel"]

#: Channel names as the writer spells them; the reader accepts any capitalisation.
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CANONICAL = {n.lower(): n for n in CHANNEL_NAMES}
_TOKEN = re.compile(rb"\S+")
#: Largest magnitude accepted for an OFFSET or motion value: far beyond any real capture
#: (positions in any unit, angles in degrees), and small enough that every later step (FK,
#: float32 output, JSON) stays finite.
MAX_VALUE = 1e12

#: Words that cannot start a joint name, and end one (a name may hold spaces); case-sensitive:
#: a joint may well be called "root".
NAME_STOPS = {b"OFFSET", b"CHANNELS", b"JOINT", b"}", b"{", b"ROOT", b"MOTION"}


def canonical_channel(token: str) -> str | None:
    """``'Xposition'`` for ``'XPOSITION'`` or ``'xposition'``; None for anything else."""
    return _CANONICAL.get(token.lower())


class Source:
    """A file's bytes with its name, turning byte offsets into ``FormatError`` locations."""

    def __init__(self, path: str, data: bytes) -> None:
        self.path = path
        self.data = data

    def where(self, offset: int) -> tuple[int, int]:
        """1-based (line, column) of byte ``offset``."""
        line = self.data.count(b"\n", 0, offset) + 1
        column = offset - (self.data.rfind(b"\n", 0, offset) + 1) + 1
        return line, column

    def error(self, message: str, offset: int) -> FormatError:
        line, column = self.where(offset)
        return FormatError(message, self.path, line, column)


def show(token: bytes) -> str:
    """A token quoted for a message, shortened when long."""
    text = token.decode("utf-8", "replace")
    return repr(text if len(text) <= 24 else text[:21] + "...")


def decode_name(token: bytes) -> str:
    """A joint name from the file's bytes: UTF-8, or Latin-1 for older exporters' files."""
    try:
        return token.decode("utf-8")
    except UnicodeDecodeError:
        return token.decode("latin-1")


@dataclass
class Hierarchy:
    """A parsed hierarchy: joints in file (depth-first) order, end sites included.

    ``channels[j]`` lists joint ``j``'s channel names in canonical spelling
    (empty for end sites); ``columns[j]`` is the index of its first value in a
    motion line. ``name_offsets[j]`` is where its name appears (-1 for end sites).
    """

    names: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[tuple[float, float, float]] = field(default_factory=list)
    is_end: list[bool] = field(default_factory=list)
    channels: list[tuple[str, ...]] = field(default_factory=list)
    columns: list[int] = field(default_factory=list)
    name_offsets: list[int] = field(default_factory=list)
    num_channels: int = 0

    def offsets_array(self) -> NDArray[np.float64]:
        return np.array(self.offsets, dtype=np.float64).reshape(-1, 3)


@dataclass
class _OpenJoint:
    """A joint whose block is being parsed: what has been seen inside it so far."""

    j: int
    name: str
    name_off: int
    have_offset: bool = False
    have_channels: bool = False


class _Parser:
    def __init__(self, src: Source, end: int) -> None:
        self.src = src
        self.tokens = [(m.group(), m.start()) for m in _TOKEN.finditer(src.data, 0, end)]
        self.pos = 0
        self.end = end
        self.h = Hierarchy()
        self.seen: dict[str, int] = {}

    # -- token stream -------------------------------------------------------
    def peek(self) -> tuple[bytes, int] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def next(self, context: str) -> tuple[bytes, int]:
        tok = self.peek()
        if tok is None:
            raise self.src.error(f"unexpected end of file {context} (the hierarchy is truncated)", self._eof())
        self.pos += 1
        return tok

    def _eof(self) -> int:
        # Point just past the last token: where the missing text should be.
        return self.tokens[-1][1] + len(self.tokens[-1][0]) if self.tokens else 0

    def expect(self, word: bytes, context: str) -> int:
        tok, off = self.next(context)
        if tok.upper() != word:
            raise self.src.error(f"expected {word.decode()!r} {context}, found {show(tok)}", off)
        return off

    def number(self, what: str, context: str) -> float:
        tok, off = self.next(context)
        try:
            value = float(tok)
        except ValueError:
            raise self.src.error(f"{what} must be a number, found {show(tok)}", off) from None
        if not np.isfinite(value):
            raise self.src.error(f"{what} must be finite, found {show(tok)}", off)
        if abs(value) > MAX_VALUE:
            raise self.src.error(f"{what} {show(tok)} is beyond +-{MAX_VALUE:g}", off)
        return value

    def offset(self, context: str) -> tuple[float, float, float]:
        """The three numbers after an OFFSET keyword."""
        x = self.number("OFFSET value", context)
        y = self.number("OFFSET value", context)
        return x, y, self.number("OFFSET value", context)

    # -- grammar --------------------------------------------------------------
    def parse(self) -> Hierarchy:
        if not self.tokens:
            raise self.src.error("empty file: expected 'HIERARCHY'", 0)
        self.expect(b"HIERARCHY", "at the start of a BVH file")
        tok = self.peek()
        while tok is not None and tok[0].upper() == b"ROOT":
            self.pos += 1
            self.joint(-1, "ROOT")
            tok = self.peek()
        if not self.h.names:
            if tok is None:
                raise self.src.error("unexpected end of file after HIERARCHY (the hierarchy is truncated)", self._eof())
            raise self.src.error(f"expected 'ROOT' after HIERARCHY, found {show(tok[0])}", tok[1])
        if tok is None:
            raise self.src.error("expected MOTION after the hierarchy, found the end of the file", self._eof())
        word = tok[0]
        if word.upper() == b"MOTION":
            return self.h
        if word == b"}":
            raise self.src.error("unbalanced braces: '}' without a matching '{'", tok[1])
        raise self.src.error(f"unexpected token {show(word)} after the hierarchy (expected MOTION)", tok[1])

    def joint_name(self, keyword: str) -> tuple[str, int]:
        context = f"after {keyword}"
        words: list[bytes] = []
        first = -1
        while True:
            tok, off = self.next(context)
            if tok == b"{":
                break
            if words and tok in NAME_STOPS:
                raise self.src.error(
                    f"expected '{{' after {keyword} {decode_name(b' '.join(words))}, found {show(tok)}", off
                )
            if not words:
                if tok in NAME_STOPS and tok != b"MOTION":
                    raise self.src.error(f"expected a joint name after {keyword}, found {show(tok)}", off)
                first = off
            words.append(tok)
        if not words:
            raise self.src.error(f"expected a joint name after {keyword}, found '{{'", off)
        # Names with spaces are joined back with single spaces.
        return decode_name(b" ".join(words)), first

    def joint(self, parent: int, keyword: str) -> None:
        """A ROOT or JOINT block and everything nested in it.

        Iterative (an explicit stack of open joints), so a hierarchy nested
        thousands of joints deep is parsed like any other, not a RecursionError.
        """
        stack = [self._open_joint(parent, keyword)]
        while stack:
            frame = stack[-1]
            j, name, name_off = frame.j, frame.name, frame.name_off
            context = f"in joint {name!r}"
            tok, off = self.next(context)
            word = tok.upper()
            if word == b"}":
                if not frame.have_offset:
                    raise self.src.error(f"joint {name!r} has no OFFSET", name_off)
                stack.pop()
            elif word == b"OFFSET":
                if frame.have_offset:
                    raise self.src.error(f"second OFFSET {context}", off)
                self.h.offsets[j] = self.offset(context)
                frame.have_offset = True
            elif word == b"CHANNELS":
                if frame.have_channels:
                    raise self.src.error(f"second CHANNELS {context}", off)
                self.channels(j, context)
                frame.have_channels = True
            elif word == b"JOINT":
                stack.append(self._open_joint(j, "JOINT"))
            elif word == b"END":
                self.end_site(j, off)
            elif word == b"MOTION":
                line, _ = self.src.where(name_off)
                raise self.src.error(
                    f"unbalanced braces: joint {name!r} (line {line}) is not closed before MOTION", off
                )
            elif canonical_channel(tok.decode("latin-1")) is not None and frame.have_channels:
                raise self.src.error(
                    f"CHANNELS {context} declares {len(self.h.channels[j])} channels but lists more names", off
                )
            elif _looks_numeric(tok):
                raise self.src.error(f"unexpected number {show(tok)} {context}", off)
            else:
                raise self.src.error(
                    f"unknown keyword {show(tok)} {context} (expected OFFSET, CHANNELS, JOINT, End Site or '}}')", off
                )

    def _open_joint(self, parent: int, keyword: str) -> _OpenJoint:
        name, name_off = self.joint_name(keyword)
        if name in self.seen:
            line, _ = self.src.where(self.h.name_offsets[self.seen[name]])
            raise self.src.error(f"duplicate joint name {name!r} (first defined on line {line})", name_off)
        j = self._add(name, parent, False, name_off)
        self.seen[name] = j
        return _OpenJoint(j, name, name_off)

    def channels(self, j: int, context: str) -> None:
        tok, off = self.next(context)
        try:
            count = int(tok)
        except ValueError:
            raise self.src.error(f"CHANNELS count must be a whole number, found {show(tok)}", off) from None
        if not 0 <= count <= 6:
            raise self.src.error(f"CHANNELS count must be 0 to 6, found {count}", off)
        names: list[str] = []
        for i in range(count):
            tok, toff = self.next(context)
            name = canonical_channel(tok.decode("latin-1"))
            if name is None and tok not in NAME_STOPS and tok.upper() != b"END":
                raise self.src.error(
                    f"unknown channel {show(tok)} {context} (channels are {', '.join(CHANNEL_NAMES)})", toff
                )
            if name is None:
                raise self.src.error(
                    f"CHANNELS {context} declares {count} channels but lists {i}: {show(tok)} is not a channel name",
                    toff,
                )
            if name in names:
                raise self.src.error(f"channel {name} is listed twice {context}", toff)
            names.append(name)
        self.h.channels[j] = tuple(names)
        self.h.columns[j] = self.h.num_channels
        self.h.num_channels += count

    def end_site(self, parent: int, off: int) -> None:
        context = "in End Site"
        tok, soff = self.next("after End")
        if tok.upper() != b"SITE":
            raise self.src.error(f"expected 'Site' after 'End', found {show(tok)}", soff)
        self.expect(b"{", "after End Site")
        j = self._add("", parent, True, -1)
        tok, toff = self.next(context)
        if tok.upper() != b"OFFSET":
            raise self.src.error(f"expected OFFSET {context}, found {show(tok)}", toff)
        self.h.offsets[j] = self.offset(context)
        tok, toff = self.next(context)
        if tok != b"}":
            raise self.src.error(f"expected '}}' closing End Site, found {show(tok)}", toff)

    def _add(self, name: str, parent: int, end: bool, name_off: int) -> int:
        h = self.h
        h.names.append(name)
        h.parents.append(parent)
        h.offsets.append((0.0, 0.0, 0.0))
        h.is_end.append(end)
        h.channels.append(())
        h.columns.append(h.num_channels)
        h.name_offsets.append(name_off)
        return len(h.names) - 1


def _looks_numeric(tok: bytes) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def name_end_sites(h: Hierarchy) -> None:
    """Name end sites ``<parent>_end`` (``<parent>_end2``, ... when taken), in place."""
    taken = {n for n, e in zip(h.names, h.is_end, strict=True) if not e}
    for j, end in enumerate(h.is_end):
        if not end:
            continue
        base = f"{h.names[h.parents[j]]}_end"
        name, k = base, 1
        while name in taken:
            k += 1
            name = f"{base}{k}"
        taken.add(name)
        h.names[j] = name


def parse_hierarchy(src: Source, end: int) -> Hierarchy:
    """Parse ``src.data[:end]`` (up to and including the MOTION keyword) into a :class:`Hierarchy`.

    Raises
    ------
    FormatError
        With the line and column of the first token that breaks the grammar.
    """
    h = _Parser(src, end).parse()
    name_end_sites(h)
    return h
