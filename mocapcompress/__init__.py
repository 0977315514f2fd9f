"""mocapcompress: motion-capture format conversion with key-frame compression.

Quick use::

    import mocapcompress as mc
    clip = mc.read("walk.bvh")
    kclip, stats = mc.compress(clip)
    mc.write("walk.glb", kclip)

What a plugin may import
------------------------
``__all__`` is the public surface, the one a format or compressor plugin
builds on and that keeps working across minor versions:

- from ``mocapcompress`` itself: the descriptors :class:`Reader`,
  :class:`Writer`, :class:`Compressor`, :class:`Option` and the marker
  ``hookimpl``; the data model :class:`Clip`, :class:`KeyframedClip`,
  :class:`Skeleton`; the errors (:class:`MocapError` and its subclasses, of
  which a reader raises :class:`FormatError`); and the Python API
  (:func:`read`, :func:`write`, :func:`compress`, :func:`convert`,
  :func:`batch`, :func:`to_keyframed`, :class:`CompressionSettings`,
  :class:`CompressionStats`, :class:`Conversion` and its :class:`Written`).
- these modules, whole: :mod:`mocapcompress.model` (also ``FPS_RANGE``,
  ``INTERPOLATIONS``, ``UNIT_TOLERANCE``, ``check_rotations``),
  :mod:`mocapcompress.rotations` (quaternions, scalar-last ``xyzw``),
  :mod:`mocapcompress.euler` (quaternions back to continuous Euler angles),
  :mod:`mocapcompress.kinematics` (world positions), :mod:`mocapcompress.units`
  (scene units and their guesses), :mod:`mocapcompress.errors`,
  :mod:`mocapcompress.figure` (the stick-figure mesh writers may show) and
  :mod:`mocapcompress.jsonvalue` (metadata as plain JSON).
- for a plugin's tests, :mod:`mocapcompress.testing` (``make_clip`` and the
  other helpers this project's own tests use).

Everything else (``host``, ``compression``, ``batching``, ``cli``, ``plot``,
``conversion``, ``metrics``, ``atomic``) is the host's own layering and may
change in any release; import the names above from ``mocapcompress`` instead.

Importing is lazy (PEP 562): ``import mocapcompress`` loads only
:mod:`mocapcompress.errors`; each other name imports its module on first
access, so the command line parses its arguments without numpy, scipy or any
format library.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# The errors are plain Python (stdlib only) and every caller's ``except`` needs them: eager.
from mocapcompress.errors import (
    FormatError,
    MissingDependencyError,
    MocapError,
    OptionError,
    PluginError,
    UnknownFormatError,
    UnsupportedFeatureError,
)

if TYPE_CHECKING:  # the real imports, for type checkers and IDEs; at run time __getattr__ does them
    from mocapcompress import errors, euler, figure, jsonvalue, kinematics, model, rotations, units
    from mocapcompress.batching.run import batch
    from mocapcompress.compression.pipeline import compress
    from mocapcompress.compression.settings import CompressionSettings
    from mocapcompress.conversion import Conversion, Written, convert, read, to_keyframed, write
    from mocapcompress.host.hookspecs import Compressor, Option, Reader, Writer, hookimpl
    from mocapcompress.metrics import CompressionStats
    from mocapcompress.model import Clip, KeyframedClip, Skeleton

    __version__: str

__all__ = [
    # descriptors a plugin returns from its hooks, and the marker for them
    "Compressor",
    "Option",
    "Reader",
    "Writer",
    "hookimpl",
    # the data model
    "Clip",
    "KeyframedClip",
    "Skeleton",
    # errors
    "FormatError",
    "MissingDependencyError",
    "MocapError",
    "OptionError",
    "PluginError",
    "UnknownFormatError",
    "UnsupportedFeatureError",
    # the public modules
    "errors",
    "euler",
    "figure",
    "jsonvalue",
    "kinematics",
    "model",
    "rotations",
    "units",
    # the Python API
    "CompressionSettings",
    "CompressionStats",
    "Conversion",
    "Written",
    "batch",
    "compress",
    "convert",
    "read",
    "to_keyframed",
    "write",
]

#: Where each lazily imported name lives: ``(module, attribute)``, attribute None for a module itself.
_LAZY: dict[str, tuple[str, str | None]] = {
    **{name: ("mocapcompress.host.hookspecs", name) for name in ("Compressor", "Option", "Reader", "Writer",
                                                                  "hookimpl")},
    **{name: ("mocapcompress.model", name) for name in ("Clip", "KeyframedClip", "Skeleton")},
    **{name: (f"mocapcompress.{name}", None) for name in ("errors", "euler", "figure", "jsonvalue", "kinematics",
                                                          "model", "rotations", "units")},
    "CompressionSettings": ("mocapcompress.compression.settings", "CompressionSettings"),
    "CompressionStats": ("mocapcompress.metrics", "CompressionStats"),
    "batch": ("mocapcompress.batching.run", "batch"),
    "compress": ("mocapcompress.compression.pipeline", "compress"),
    **{name: ("mocapcompress.conversion", name) for name in ("Conversion", "Written", "convert", "read",
                                                             "to_keyframed", "write")},
}


def _version() -> str:
    # The version lives in pyproject.toml only; an installed distribution reports it.
    from importlib import metadata

    try:
        return metadata.version("mocapcompress")
    except metadata.PackageNotFoundError:  # a source tree on sys.path, never installed
        return "0+unknown"


def __getattr__(name: str) -> Any:
    """Import a public name on first use (PEP 562) and cache it in the module's namespace.

    Raises
    ------
    AttributeError
        For a name that is not part of the public surface.
    """
    if name == "__version__":
        value: Any = _version()
    elif name in _LAZY:
        module, attribute = _LAZY[name]
        value = importlib.import_module(module)
        if attribute is not None:
            value = getattr(value, attribute)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # the next lookup is a plain dict hit, __getattr__ no longer runs
    return value


def __dir__() -> list[str]:
    """The public names and the module's own, whether imported yet or not."""
    return sorted({*globals(), *__all__, "__version__"})
