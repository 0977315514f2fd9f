"""The plugin manager: built-ins and third-party plugins, all through entry points.

Plugins are distributions that declare an entry point in the ``mocapcompress``
group. Each one is loaded on its own, so a plugin that is broken is recorded
(with its entry-point name and the error) instead of taking the others down.
Broken means any of:

- it fails to import, or pluggy refuses to register it (a hook with the wrong
  arguments);
- it implements a hook this host does not specify (``mocap_reader`` for
  ``mocap_readers``): ``pm.check_pending()`` finds it, and the whole plugin is
  unregistered, exactly like an import failure. A plugin with a misspelt hook
  is half-working at best, so it is refused visibly rather than left to lose
  its readers silently;
- one of its hooks raises when called: that hook's descriptors are missing,
  its other hooks still count (see :func:`hook_results`).

``MOCAPCOMPRESS_DISABLE_PLUGINS=a,b`` blocks plugins by entry-point name
before they are imported.

This module is the bottom of ``host/``: it imports nothing from the registry
(the registry builds itself from :func:`hook_results` and notices a
:func:`reset` by the identity of :func:`get_plugin_manager`).
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import pluggy

from mocapcompress.errors import PluginError
from mocapcompress.host import discovery, hookspecs
from mocapcompress.host.hookspecs import PROJECT

__all__ = [
    "DISABLE_ENV",
    "PluginFailure",
    "PluginInfo",
    "disabled_plugins",
    "get_plugin_manager",
    "hook_results",
    "plugin_failures",
    "plugin_infos",
    "plugin_label",
    "reset",
]

DISABLE_ENV = "MOCAPCOMPRESS_DISABLE_PLUGINS"

# Plugins registered directly rather than through an entry point. None today: the built-in
# compressors register by entry point like the built-in formats (pyproject.toml).
_INTERNAL_PLUGINS: tuple[str, ...] = ()

#: The hooks this host specifies, for refusing and correcting misspelt ones.
HOOK_NAMES = tuple(sorted(n for n in vars(hookspecs) if n.startswith("mocap_")))


@dataclass(frozen=True)
class PluginFailure:
    """A plugin that could not be loaded, or one of whose hooks raised.

    ``value`` is the entry point's target (the module) for a load failure and
    the hook's name for a hook that raised.
    """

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


# State of the current manager; emptied whenever a new one is loaded.
_failures: list[PluginFailure] = []
_dists: dict[str, tuple[str, str]] = {}  # entry-point name -> (distribution, version)
_results: dict[str, list[tuple[str, list[Any]]]] = {}  # hook name -> [(plugin name, descriptors)]


def disabled_plugins() -> set[str]:
    """Entry-point names listed in ``MOCAPCOMPRESS_DISABLE_PLUGINS``."""
    return {n.strip() for n in os.environ.get(DISABLE_ENV, "").split(",") if n.strip()}


def _record(failure: PluginFailure) -> None:
    if failure not in _failures:
        _failures.append(failure)


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


@lru_cache(maxsize=1)
def get_plugin_manager() -> pluggy.PluginManager:
    """The process-wide plugin manager, loaded on first use.

    Call :func:`reset` after changing the environment or installed
    distributions (tests do).
    """
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(hookspecs)
    _failures.clear()
    _dists.clear()
    _results.clear()
    for name in disabled_plugins():
        pm.set_blocked(name)
    targets: dict[str, str] = {}  # plugin name -> what it was loaded from, for failure records
    for modname in _INTERNAL_PLUGINS:
        pm.register(importlib.import_module(modname), name=modname)
        targets[modname] = modname
    seen: set[str] = set()
    # importlib.metadata's lookup without its import (~20 ms of every command that resolves a format)
    found = discovery.entry_points(PROJECT)
    # (name, version) per distribution: every built-in plugin is an entry point of the host's one
    # distribution, and each read of a distribution's metadata parses its METADATA file again.
    dist_ids: dict[int, tuple[str, str]] = {}
    for ep in found:
        if ep.name in seen or pm.is_blocked(ep.name):
            continue  # the same distribution can be visible twice on sys.path
        seen.add(ep.name)
        try:
            plugin = ep.load()
            pm.register(plugin, name=ep.name)
        except Exception as exc:  # noqa: BLE001 - any import error must be isolated
            _record(PluginFailure(ep.name, ep.value, _error_text(exc)))
            continue
        targets[ep.name] = ep.value
        if ep.dist is not None:
            if id(ep.dist) not in dist_ids:
                meta = ep.dist.metadata
                dist_ids[id(ep.dist)] = (meta["Name"], meta["Version"])
            _dists[ep.name] = dist_ids[id(ep.dist)]
    _drop_unknown_hooks(pm, targets)
    if disabled_plugins():
        _warn_unknown_disabled(set(targets) | {ep.name for ep in found})
    return pm


def _warn_unknown_disabled(known: set[str]) -> None:
    """Warn about names in MOCAPCOMPRESS_DISABLE_PLUGINS that no entry point has (a typo disables nothing)."""
    import difflib
    import warnings

    for name in sorted(disabled_plugins() - known):
        close = difflib.get_close_matches(name, sorted(known), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else f" (plugins: {', '.join(sorted(known)) or 'none'})"
        warnings.warn(f"{DISABLE_ENV}: no plugin is named {name!r}, so it disables nothing{hint}",
                      UserWarning, stacklevel=2)


def _drop_unknown_hooks(pm: pluggy.PluginManager, targets: dict[str, str]) -> None:
    """Unregister, and record as failed, every plugin implementing a hook this host does not specify."""
    while True:
        try:
            pm.check_pending()
            return
        except pluggy.PluginValidationError as exc:
            plugin = exc.plugin
        name = pm.get_name(plugin) or repr(plugin)
        unknown = sorted(
            caller.name
            for caller in pm.get_hookcallers(plugin) or ()
            if not caller.has_spec() and any(i.plugin is plugin and not i.optionalhook for i in caller.get_hookimpls())
        )
        pm.unregister(plugin)
        error = PluginError(f"plugin {_label(name)} implements {_unknown_hooks_text(unknown)}; "
                            f"the hooks are {', '.join(HOOK_NAMES)}")
        _record(PluginFailure(name, targets.get(name, getattr(plugin, "__name__", repr(plugin))), _error_text(error)))
        _dists.pop(name, None)


def _unknown_hooks_text(unknown: list[str]) -> str:
    """``unknown hook 'mocap_reader' (did you mean 'mocap_readers'?)``, for each misspelt hook."""
    import difflib

    parts = []
    for hook in unknown:
        close = difflib.get_close_matches(hook, HOOK_NAMES, n=1)
        parts.append(f"unknown hook {hook!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
    return ", ".join(parts) or "an unknown hook"


def hook_results(hook_name: str) -> list[tuple[str, list[Any]]]:
    """``[(plugin name, descriptors)]`` from every plugin implementing ``hook_name``.

    Each implementation is called on its own, once per loaded manager: one that
    raises is recorded as a failure (see :func:`plugin_failures`) and left out,
    and the others still count.
    """
    pm = get_plugin_manager()
    if hook_name not in _results:
        found = []
        for impl in getattr(pm.hook, hook_name).get_hookimpls():
            try:
                items = list(impl.function() or [])
            except Exception as exc:  # noqa: BLE001 - one broken plugin must not take the others down
                _record(PluginFailure(impl.plugin_name, hook_name, _error_text(exc)))
                continue
            found.append((impl.plugin_name, items))
        _results[hook_name] = found
    return _results[hook_name]


def plugin_failures() -> list[PluginFailure]:
    """Plugins that failed to load, or whose hooks raised, in the current manager."""
    for hook_name in HOOK_NAMES:
        hook_results(hook_name)  # a hook's failure is only known once it has been called
    return list(_failures)


def _host_version() -> str | None:
    from importlib import metadata

    try:
        return metadata.version(PROJECT)
    except metadata.PackageNotFoundError:
        return None


def _distribution(name: str) -> tuple[str | None, str | None]:
    """(distribution, version) of the loaded plugin ``name``; the host's own for its internal plugins."""
    if name in _INTERNAL_PLUGINS:
        return PROJECT, _host_version()
    return _dists.get(name, (None, None))


def plugin_label(name: str) -> str:
    """How messages name plugin ``name``: its entry-point name and version.

    ``mocapcompress-bvh 0.1.0`` (the built-ins share the host's distribution
    and version), ``mocapcompress-jsonpose 0.1.0`` for an entry point named
    like its distribution, else ``myformat (mocapcompress-myformat 1.2)`` so
    both the name ``MOCAPCOMPRESS_DISABLE_PLUGINS`` takes and the distribution
    to report to are there.
    """
    get_plugin_manager()  # distributions are known once the plugins are loaded
    return _label(name)


def _label(name: str) -> str:
    dist, version = _distribution(name)
    if dist is None:
        return name
    if dist in (name, PROJECT):
        return f"{name} {version}" if version else name
    return f"{name} ({dist} {version})" if version else f"{name} ({dist})"


def plugin_infos() -> list[PluginInfo]:
    """Every registered plugin with its distribution, version and hooks."""
    pm = get_plugin_manager()
    infos = []
    for name, plugin in pm.list_name_plugin():
        if plugin is None:
            continue
        hooks = tuple(sorted(h.name for h in pm.get_hookcallers(plugin) or ()))
        dist, version = _distribution(name)
        if name in _INTERNAL_PLUGINS and version is None:
            dist = None  # running from a source tree: there is no distribution to name
        infos.append(PluginInfo(name, getattr(plugin, "__name__", repr(plugin)), dist, version, hooks))
    return infos


def reset() -> None:
    """Forget the loaded plugins; the registry rebuilds itself from the next manager."""
    get_plugin_manager.cache_clear()
    _failures.clear()
    _dists.clear()
    _results.clear()
