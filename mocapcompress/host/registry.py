"""Format lookup: every reader, writer and compressor the plugins provide.

Resolution order for a file: an explicit format name (for writers, also one of
their extensions: ``--to glb``), then the file extension, then content
sniffing of the first bytes (readers only), else
:class:`~mocapcompress.errors.UnknownFormatError` listing what exists.

Calls into plugin code are attributed to their plugin: the registry hands out
descriptors whose ``read``, ``side_files``, ``animations``, ``write``, ``select`` and ``rank``
turn an unexpected exception into a :class:`~mocapcompress.errors.PluginError`
naming the plugin and its version (see :class:`PluginCall`).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

import pluggy

from mocapcompress.errors import MocapError, PluginError, UnknownFormatError
from mocapcompress.host.hookspecs import Compressor, Reader, Writer
from mocapcompress.host.manager import get_plugin_manager, hook_results, plugin_failures, plugin_label
from mocapcompress.model import Clip, KeyframedClip

__all__ = ["Registry", "Provided", "PluginCall", "get_registry"]

SNIFF_BYTES = 4096
D = TypeVar("D", Reader, Writer, Compressor)


@dataclass(frozen=True)
class Provided(Generic[D]):
    """A descriptor together with the plugin that provided it.

    ``label`` names the plugin in messages, with its version
    (``mocapcompress-bvh 0.1.0``; see
    :func:`~mocapcompress.host.manager.plugin_label`).
    """

    item: D
    plugin: str
    label: str = ""


class PluginCall:
    """A plugin's callable whose unexpected exceptions are reported against the plugin.

    An exception other than :class:`~mocapcompress.errors.MocapError` (raised
    on purpose), :class:`OSError` (the file system; the host reports it
    against the file) and the types in ``passthrough`` is a bug of the plugin:
    it becomes ``PluginError("plugin <label>: <Type>: <message>")``, chained
    from the original so ``--traceback`` shows where it was raised. So is a
    result that is not one of ``returns``, when given.
    """

    def __init__(self, func: Callable[..., Any], label: str, passthrough: tuple[type[Exception], ...] = (),
                 returns: tuple[type, ...] | None = None, what: str = "") -> None:
        functools.update_wrapper(self, func)  # name, docstring and signature stay the plugin's
        self.func = func
        self.label = label
        self._expected: tuple[type[Exception], ...] = (MocapError, OSError, *passthrough)
        self._returns = returns
        self._what = what

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        try:
            result = self.func(*args, **kwargs)
        except self._expected:
            raise
        except Exception as exc:
            text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            raise PluginError(f"plugin {self.label}: {text}") from exc
        if self._returns is not None and not isinstance(result, self._returns):
            wanted = " or ".join(t.__name__ for t in self._returns)
            raise PluginError(f"plugin {self.label}: {self._what} returned {type(result).__name__}, not {wanted}")
        return result

    def __repr__(self) -> str:
        return f"PluginCall({self.func!r}, {self.label!r})"


def _guarded(item: D, label: str) -> D:
    """``item`` with its plugin code wrapped in :class:`PluginCall` (``sniff`` already never raises)."""
    changes: dict[str, Any] = {}
    if isinstance(item, Reader):
        changes["read"] = PluginCall(item.read, label, returns=(Clip, KeyframedClip), what=f"reader {item.name!r}")
        if item.side_files is not None:
            changes["side_files"] = PluginCall(item.side_files, label)
        if item.animations is not None:
            changes["animations"] = PluginCall(item.animations, label)
    elif isinstance(item, Writer):
        changes["write"] = PluginCall(item.write, label)
    else:
        # A compressor rejects an option value with ValueError, which the compression
        # pipeline reports as an OptionError naming the compressor: that stays as it is.
        changes["select"] = PluginCall(item.select, label, (ValueError,))
        if item.rank is not None:
            changes["rank"] = PluginCall(item.rank, label, (ValueError,))
    return dataclasses.replace(item, **changes)


def _collect(hook_name: str, kind: str) -> dict[str, Provided]:
    found: dict[str, Provided] = {}
    for plugin, items in hook_results(hook_name):
        label = plugin_label(plugin)
        for item in items:
            if item.name in found:
                other = found[item.name].plugin
                raise PluginError(
                    f"{kind} name {item.name!r} is provided by both plugin {other!r} and plugin {plugin!r}; "
                    f"disable one with MOCAPCOMPRESS_DISABLE_PLUGINS"
                )
            found[item.name] = Provided(_guarded(item, label), plugin, label)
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
        raise UnknownFormatError(f"no {kind} named {name!r} (available: {known}){_failed_hint()}")

    def _claiming(self, table: dict[str, Provided], ext: str, where: str, choose: str) -> Provided | None:
        """The one entry claiming extension ``ext`` (lower case), None if none does.

        Two plugins claiming the same extension make it ambiguous: rather than
        let one silently win (a plugin taking over ``.bvh``), resolution stops
        and names both, so the user picks one by name.
        """
        claims = [p for p in table.values() if ext in (e.lower() for e in p.item.extensions)]
        if len(claims) > 1:
            names = " and ".join(f"{p.item.name!r} (plugin {p.plugin!r})" for p in claims)
            raise UnknownFormatError(f"{where}extension {ext} is claimed by {names}; {choose}")
        return claims[0] if claims else None

    def _by_extension(self, table: dict[str, Provided], path: Path) -> Provided | None:
        """The one entry claiming the longest matching extension of ``path`` (see :meth:`_claiming`)."""
        for ext in _suffixes(path):
            found = self._claiming(table, ext, f"{path}: ", "choose one with --from/--to")
            if found:
                return found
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
            f"use --from with one of: {', '.join(self.readers) or 'none installed'}{_failed_hint()}"
        )

    def writer_for(self, path: str | os.PathLike[str] | None, name: str | None = None) -> Provided[Writer]:
        """The writer for ``path``: by ``name``, then the extension of ``path``.

        Parameters
        ----------
        path : str or PathLike, optional
            The output file; only its extension is used, and only without ``name``.
        name : str, optional
            A writer name (``gltf``) or one of a writer's extensions, with or
            without the dot and in any case (``glb``, ``.glb``, ``GLB``), so
            ``--to`` takes what a user would type. A writer name wins over an
            extension; an extension two writers claim is an error naming both.

        Raises
        ------
        UnknownFormatError
            Nothing matches, or an extension is claimed by more than one writer.
        """
        if name:
            if name in self.writers:
                return self.writers[name]
            ext = "." + name.strip().lstrip(".").lower()
            found = self._claiming(self.writers, ext, "", "choose one by its writer name with --to")
            if found:
                return found
            raise UnknownFormatError(f"no writer named or with the extension {name!r} ({self._writer_choices()})"
                                     f"{_failed_hint()}")
        if path is None:
            raise UnknownFormatError(f"no output file or writer name given ({self._writer_choices()})")
        found = self._by_extension(self.writers, Path(path))
        if found:
            return found
        raise UnknownFormatError(f"{path}: no writer for this extension; use --to with one of: "
                                 f"{self._writer_choices()}{_failed_hint()}")

    def _writer_choices(self) -> str:
        exts = sorted({e for p in self.writers.values() for e in p.item.extensions})
        return f"writers: {', '.join(self.writers) or 'none installed'}; extensions: {' '.join(exts) or 'none'}"


def _failed_hint() -> str:
    """A note for "not found" messages when a plugin that might have provided it is broken."""
    names = sorted({f.name for f in plugin_failures()})
    if not names:
        return ""
    which = ("plugin " if len(names) == 1 else "plugins ") + ", ".join(repr(n) for n in names)
    return f"; {which} failed to load or raised (see mocapcompress plugins)"


def _safe_sniff(sniff: Callable[[bytes], bool], head: bytes) -> bool:
    try:
        return bool(sniff(head))
    except Exception:  # noqa: BLE001 - a sniffer must never break resolution
        return False


# The registry of the current plugin manager. Keyed by the manager itself, so that
# manager.reset() (a new manager) rebuilds it without the manager knowing the registry.
_current: tuple[pluggy.PluginManager, Registry] | None = None


def get_registry() -> Registry:
    """The registry built from the current plugin manager (rebuilt after :func:`~mocapcompress.host.manager.reset`)."""
    global _current
    pm = get_plugin_manager()
    if _current is None or _current[0] is not pm:
        _current = (pm, Registry())
    return _current[1]
