"""The entry points of one group, found as :mod:`importlib.metadata` finds them, without importing it.

Importing ``importlib.metadata`` costs 15-20 ms (it pulls in ``email``, ``zipfile``, ``csv``,
``importlib.resources`` and ``tempfile``), and ``entry_points(group=...)`` then parses the entry
points of every installed distribution into objects (~2.5 ms in a venv with the ``all`` extra);
every command that resolves a format pays both, for the few entry points of the ``mocapcompress``
group. :func:`entry_points` reads the same ``entry_points.txt`` files, in the same order, with the
same de-duplication of distributions, and hands the whole lookup to ``importlib.metadata``
whenever the environment holds something only that reads (a zip file on ``sys.path``, another
meta-path finder that lists distributions, an old ``.egg`` folder, a metadata folder named in
another case, a file it would fail on): what is found is always what it would find.

The rules copied from CPython 3.11-3.13 (``MetadataPathFinder``, ``FastPath``, ``Lookup``,
``PathDistribution``, ``Sectioned``):

- ``sys.path`` in order, each entry listed with :func:`os.listdir` (``""``: the current folder);
  a child whose lower-cased name ends in ``.dist-info`` or ``.egg-info`` is a distribution, named
  by what comes before its first ``-``, normalised (PEP 503, dashes as underscores);
- a distribution whose normalised name came earlier (on ``sys.path`` or in the same folder
  listing) is skipped;
- its ``entry_points.txt`` (UTF-8; missing or unreadable for the reasons importlib ignores: no
  entry points) is read line by line, stripped, without blank and ``#`` lines; ``[group]``
  starts a section and ``name = value`` lines before any section are ignored.
"""

from __future__ import annotations

import functools
import importlib
import os
import re
import sys
from collections.abc import Sequence
from importlib.machinery import PathFinder
from pathlib import Path
from typing import Any, Protocol

__all__ = ["EntryPointLike", "entry_points"]

#: ``importlib.metadata.EntryPoint.pattern``: ``module[:attr][ [extras]]``.
_PATTERN = re.compile(r"(?P<module>[\w.]+)\s*(:\s*(?P<attr>[\w.]+)\s*)?((?P<extras>\[.*\])\s*)?$")
#: A header line as ``email.feedparser`` recognises one (a continuation line starts with a blank).
_HEADER = re.compile(r"[\041-\071\073-\176]*:")
_INFO_SUFFIXES = (".dist-info", ".egg-info")
#: What ``PathDistribution.read_text`` treats as "no such file".
_ABSENT = (FileNotFoundError, IsADirectoryError, KeyError, NotADirectoryError, PermissionError)


class EntryPointLike(Protocol):
    """What the plugin manager uses of an entry point (``importlib.metadata.EntryPoint`` has it too)."""

    name: str
    value: str
    group: str

    @property
    def dist(self) -> Any: ...

    def load(self) -> Any: ...


class _Unusual(Exception):
    """Something this module does not read the way ``importlib.metadata`` would: let it do the lookup."""


def _normalize(name: str) -> str:
    """``importlib.metadata.Prepared.normalize``: PEP 503, then dashes as underscores."""
    return re.sub(r"[-_.]+", "-", name).lower().replace("-", "_")


def _read_text(path: str) -> str | None:
    """``PathDistribution.read_text``: the file as UTF-8 text, None where importlib finds none."""
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except _ABSENT:
        return None


class _Distribution:
    """A ``.dist-info`` (or ``.egg-info``) folder; :attr:`metadata` gives its ``Name`` and ``Version``."""

    def __init__(self, path: str) -> None:
        self.path = path  # a str: pathlib objects for every installed distribution cost ~0.5 ms
        self._metadata: Any = None

    @property
    def metadata(self) -> Any:
        """``{"Name": ..., "Version": ...}`` read from the headers, else ``importlib.metadata``'s message.

        The plain reading covers the files packaging tools write (one line per header); a
        folded, missing or odd header goes to ``importlib.metadata`` so the values, warnings
        and ``None`` for a missing one stay what it gives.
        """
        if self._metadata is None:
            text = _read_text(os.path.join(self.path, "METADATA")) or _read_text(os.path.join(self.path, "PKG-INFO"))
            found = _name_and_version(text) if text else None
            if found is None:
                from importlib import metadata

                self._metadata = metadata.PathDistribution(Path(self.path)).metadata
            else:
                self._metadata = found
        return self._metadata


def _name_and_version(text: str) -> dict[str, str] | None:
    """``Name`` and ``Version`` of a metadata file's header block, or None where email would read more.

    ``email`` (``compat32``) returns a header's first occurrence, its value after the colon with
    leading blanks dropped; a folded value, a line that is not a header, a carriage return or a
    missing field is left to it.
    """
    if "\r" in text:
        return None
    wanted = {"name": "Name", "version": "Version"}
    found: dict[str, str] = {}
    last = ""
    for line in text.split("\n"):
        if not line:
            break  # the end of the headers
        if line[0] in " \t":
            if last in wanted.values():
                return None  # a folded Name or Version
            continue
        if line.startswith("From ") or not _HEADER.match(line):
            return None
        key, _, value = line.partition(":")
        field = wanted.get(key.lower())
        last = field if field is not None and field not in found else ""
        if last:
            found[last] = value.lstrip(" \t")
    return found if len(found) == 2 else None


class _EntryPoint:
    """One ``name = value`` line of a distribution's ``group`` section."""

    __slots__ = ("name", "value", "group", "dist")

    def __init__(self, name: str, value: str, group: str, dist: _Distribution) -> None:
        self.name = name
        self.value = value
        self.group = group
        self.dist = dist

    def load(self) -> Any:
        """The module (or its attribute) the value names, as ``importlib.metadata.EntryPoint.load``."""
        match = _PATTERN.match(self.value)
        if match is None:  # importlib's own error for a malformed value
            from importlib import metadata

            return metadata.EntryPoint(self.name, self.value, self.group).load()
        module = importlib.import_module(match.group("module"))
        attrs = filter(None, (match.group("attr") or "").split("."))
        return functools.reduce(getattr, attrs, module)

    def __repr__(self) -> str:
        return f"EntryPoint(name={self.name!r}, value={self.value!r}, group={self.group!r})"


def _children(root: str) -> list[str]:
    """``FastPath.children``: the folder's names; [] where importlib finds nothing either."""
    try:
        return os.listdir(root or ".")
    except OSError:
        if os.path.isfile(root):
            raise _Unusual(root) from None  # a zip archive: importlib lists its members
        return []


def _group_entries(text: str, group: str, dist: _Distribution) -> list[_EntryPoint]:
    """``Sectioned.section_pairs`` of ``entry_points.txt``, the ``group`` section's entries only."""
    out = []
    section = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("[") and line.endswith("]"):
            section = line.strip("[]")
            continue
        if section is None:
            continue
        name, eq, value = line.partition("=")
        if not eq:
            raise _Unusual(line)  # importlib fails on it (for any group): let it say so
        if section == group:
            out.append(_EntryPoint(name.strip(), value.strip(), group, dist))
    return out


def _scan(group: str) -> list[_EntryPoint]:
    """The entry points of ``group``; raises :class:`_Unusual` for what only importlib reads right."""
    if any(f is not PathFinder and getattr(f, "find_distributions", None) for f in sys.meta_path):
        raise _Unusual("a meta-path finder of its own distributions")
    seen: set[str] = set()
    found: list[_EntryPoint] = []
    for root in list(sys.path):
        if not isinstance(root, str):
            raise _Unusual(repr(root))
        egg_folder = os.path.basename(root).lower().endswith(".egg")
        for child in _children(root):
            low = child.lower()
            if egg_folder and low == "egg-info":
                raise _Unusual(root)
            if not low.endswith(_INFO_SUFFIXES):
                continue
            filename, ext = os.path.splitext(child)
            name = filename.partition("-")[0]
            if ext not in _INFO_SUFFIXES or not name:
                raise _Unusual(child)  # importlib would name it by its metadata
            normalized = _normalize(name)
            if normalized in seen:
                continue
            seen.add(normalized)
            dist = _Distribution(os.path.join(root, child))
            try:
                text = _read_text(os.path.join(dist.path, "entry_points.txt"))
            except (OSError, ValueError) as exc:  # not a file importlib skips, or not UTF-8
                raise _Unusual(child) from exc
            if text:
                found.extend(_group_entries(text, group, dist))
    return found


def entry_points(group: str) -> Sequence[EntryPointLike]:
    """The entry points in ``group``, in ``importlib.metadata.entry_points(group=group)``'s order.

    Each has ``name``, ``value``, ``group``, ``load()`` and ``dist.metadata["Name"]`` /
    ``["Version"]``, like ``importlib.metadata``'s; they are its own objects when the
    environment needed it (see the module docstring).
    """
    try:
        return _scan(group)
    except _Unusual:
        from importlib import metadata

        return tuple(metadata.entry_points(group=group))
