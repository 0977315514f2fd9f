"""Format lookup: every reader, writer and compressor the plugins provide.

Resolution order for a file: an explicit format name, then the file
extension, then content sniffing of the first bytes (readers only), else
:class:`~mocapcompress.errors.UnknownFormatError` listing what exists.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Generic, TypeVar

from mocapcompress.errors import PluginError, UnknownFormatError
from mocapcompress.host.hookspecs import Compressor, Reader, Writer
from mocapcompress.host.manager import get_plugin_manager, record_failure

__all__ = ["Registry", "Provided", "get_registry"]

SNIFF_BYTES = 4096
D = TypeVar("D", Reader, Writer, Compressor)


@dataclass(frozen=True)
class Provided(Generic[D]):
    """A descriptor together with the plugin that provided it."""

    item: D
    plugin: str


def _collect(hook_name: str, kind: str) -> dict[str, Provided]:
    pm = get_plugin_manager()
    found: dict[str, Provided] = {}
    for impl in getattr(pm.hook, hook_name).get_hookimpls():
        try:
            items = list(impl.function() or [])
        except Exception as exc:  # noqa: BLE001 - one broken plugin must not take the others down
            record_failure(impl.plugin_name, hook_name, f"{type(exc).__name__}: {exc}")
            continue
        for item in items:
            if item.name in found:
                other = found[item.name].plugin
                raise PluginError(
                    f"{kind} name {item.name!r} is provided by both plugin {other!r} and plugin {impl.plugin_name!r}; "
                    f"disable one with MOCAPCOMPRESS_DISABLE_PLUGINS"
                )
            found[item.name] = Provided(item, impl.plugin_name)
    return dict(sorted(found.items()))


def _suffixes(path: Path) -> list[str]:
    """Candidate extensions, longest first: ``a.keys.json`` -> ``.keys.json``, ``.json``."""
    name = path.name.lower()
    parts = name.split(".")[1:]
    return ["." + ".".join(parts[i:]) for i in range(len(parts))]


class Registry:
    """Readers, writers and compressors by name, with file-format resolution."""

    def __init__(self) -> None:
        self.readers: dict[str, Provided[Reader]] = _collect("mocap_readers", "reader")
        self.writers: dict[str, Provided[Writer]] = _collect("mocap_writers", "writer")
        self.compressors: dict[str, Provided[Compressor]] = _collect("mocap_compressors", "compressor")

    def _by_name(self, table: dict[str, Provided], name: str, kind: str) -> Provided:
        if name in table:
            return table[name]
        known = ", ".join(table) or "none installed"
        raise UnknownFormatError(f"no {kind} named {name!r} (available: {known})")

    def _by_extension(self, table: dict[str, Provided], path: Path) -> Provided | None:
        """The one entry claiming the longest matching extension of ``path``.

        Two plugins claiming the same extension make it ambiguous: rather than
        let one silently win (a plugin taking over ``.bvh``), resolution stops
        and names both, so the user picks with ``--from``/``--to``.
        """
        for ext in _suffixes(path):
            claims = [p for p in table.values() if ext in (e.lower() for e in p.item.extensions)]
            if len(claims) > 1:
                names = " and ".join(f"{p.item.name!r} (plugin {p.plugin!r})" for p in claims)
                raise UnknownFormatError(f"{path}: extension {ext} is claimed by {names}; choose one with --from/--to")
            if claims:
                return claims[0]
        return None

    def compressor(self, name: str) -> Provided[Compressor]:
        """The compressor called ``name`` (UnknownFormatError listing the installed ones)."""
        return self._by_name(self.compressors, name, "compressor")

    def reader_for(self, path: str | os.PathLike[str], name: str | None = None) -> Provided[Reader]:
        """The reader for ``path``: by ``name``, extension, then content."""
        if name:
            return self._by_name(self.readers, name, "reader")
        path = Path(path)
        found = self._by_extension(self.readers, path)
        if found:
            return found
        try:
            with open(path, "rb") as fh:
                head = fh.read(SNIFF_BYTES)
        except OSError:
            head = b""
        for provided in self.readers.values():
            sniff = provided.item.sniff
            if sniff is not None and _safe_sniff(sniff, head):
                return provided
        raise UnknownFormatError(
            f"{path}: cannot tell the format from the extension or the content; "
            f"use --from with one of: {', '.join(self.readers) or 'none installed'}"
        )

    def writer_for(self, path: str | os.PathLike[str], name: str | None = None) -> Provided[Writer]:
        """The writer for ``path``: by ``name``, then extension."""
        if name:
            return self._by_name(self.writers, name, "writer")
        found = self._by_extension(self.writers, Path(path))
        if found:
            return found
        exts = sorted({e for p in self.writers.values() for e in p.item.extensions})
        raise UnknownFormatError(
            f"{path}: no writer for this extension; use --to with one of: "
            f"{', '.join(self.writers) or 'none installed'} (extensions: {' '.join(exts)})"
        )


def _safe_sniff(sniff, head: bytes) -> bool:
    try:
        return bool(sniff(head))
    except Exception:  # noqa: BLE001 - a sniffer must never break resolution
        return False


@lru_cache(maxsize=1)
def get_registry() -> Registry:
    """The registry built from the current plugin manager."""
    return Registry()
