"""The plugin manager: built-ins and third-party plugins, all through entry points.

Plugins are distributions that declare an entry point in the ``mocapcompress``
group. Each one is imported on its own so a plugin that fails to import is
recorded (with its entry-point name and the error) instead of taking the
others down. ``MOCAPCOMPRESS_DISABLE_PLUGINS=a,b`` blocks plugins by
entry-point name before they are imported.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata

import pluggy

from mocapcompress.host import hookspecs
from mocapcompress.host.hookspecs import PROJECT

__all__ = [
    "PluginFailure", "PluginInfo", "get_plugin_manager", "plugin_failures", "plugin_infos", "record_failure", "reset",
]

DISABLE_ENV = "MOCAPCOMPRESS_DISABLE_PLUGINS"

# The host's own compressors are registered directly, like pytest's built-ins.
_INTERNAL_PLUGINS = ("mocapcompress.compression.methods.builtin",)


@dataclass(frozen=True)
class PluginFailure:
    """A plugin that could not be loaded."""

    name: str
    value: str
    error: str


@dataclass(frozen=True)
class PluginInfo:
    """A loaded plugin, for ``mocapcompress plugins``."""

    name: str
    module: str
    distribution: str | None
    version: str | None
    hooks: tuple[str, ...]


_failures: list[PluginFailure] = []
_dists: dict[str, tuple[str, str]] = {}  # entry-point name -> (distribution, version)


def disabled_plugins() -> set[str]:
    """Entry-point names listed in ``MOCAPCOMPRESS_DISABLE_PLUGINS``."""
    return {n.strip() for n in os.environ.get(DISABLE_ENV, "").split(",") if n.strip()}


@lru_cache(maxsize=1)
def get_plugin_manager() -> pluggy.PluginManager:
    """The process-wide plugin manager, loaded on first use.

    Call :func:`reset` after changing the environment or installed
    distributions (tests do).
    """
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(hookspecs)
    blocked = disabled_plugins()
    for name in blocked:
        pm.set_blocked(name)
    for modname in _INTERNAL_PLUGINS:
        pm.register(importlib.import_module(modname), name=modname)
    _failures.clear()
    seen: set[str] = set()
    for ep in metadata.entry_points(group=PROJECT):
        if ep.name in seen or pm.is_blocked(ep.name):
            continue  # the same distribution can be visible twice on sys.path
        seen.add(ep.name)
        try:
            plugin = ep.load()
            pm.register(plugin, name=ep.name)
        except Exception as exc:  # noqa: BLE001 - any import error must be isolated
            _failures.append(PluginFailure(ep.name, ep.value, f"{type(exc).__name__}: {exc}"))
            continue
        if ep.dist is not None:
            _dists[ep.name] = (ep.dist.metadata["Name"], ep.dist.version)
    return pm


def record_failure(name: str, value: str, error: str) -> None:
    """Note a plugin that failed after loading (a hook that raised), for ``mocapcompress plugins``."""
    failure = PluginFailure(name, value, error)
    if failure not in _failures:
        _failures.append(failure)


def plugin_failures() -> list[PluginFailure]:
    """Plugins that failed to import, or whose hooks raised, in the current manager."""
    from mocapcompress.errors import PluginError
    from mocapcompress.host.registry import get_registry

    try:
        get_registry()  # hooks run when the registry is built
    except PluginError:
        pass  # a name clash: the plugins themselves still loaded
    return list(_failures)


def plugin_infos() -> list[PluginInfo]:
    """Every registered plugin with its distribution, version and hooks."""
    pm = get_plugin_manager()
    infos = []
    for name, plugin in pm.list_name_plugin():
        if plugin is None:
            continue
        hooks = tuple(sorted(h.name for h in pm.get_hookcallers(plugin) or ()))
        dist, version = _dists.get(name, (None, None))
        if name in _INTERNAL_PLUGINS:
            dist, version = PROJECT, metadata.version(PROJECT) if _installed() else None
        infos.append(PluginInfo(name, getattr(plugin, "__name__", repr(plugin)), dist, version, hooks))
    return infos


def _installed() -> bool:
    try:
        metadata.version(PROJECT)
    except metadata.PackageNotFoundError:
        return False
    return True


def reset() -> None:
    """Forget the loaded plugins (and the registry built from them)."""
    get_plugin_manager.cache_clear()
    _dists.clear()
    _failures.clear()
    from mocapcompress.host import registry

    registry.get_registry.cache_clear()
