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
  :class:`CompressionStats`, :class:`Conversion`).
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
"""

from __future__ import annotations

from importlib import metadata as _metadata

from mocapcompress import errors, euler, figure, jsonvalue, kinematics, model, rotations, units
from mocapcompress.batching.run import batch
from mocapcompress.compression.pipeline import compress
from mocapcompress.compression.settings import CompressionSettings
from mocapcompress.conversion import Conversion, convert, read, to_keyframed, write
from mocapcompress.errors import (
    FormatError,
    MissingDependencyError,
    MocapError,
    OptionError,
    PluginError,
    UnknownFormatError,
    UnsupportedFeatureError,
)
from mocapcompress.host.hookspecs import Compressor, Option, Reader, Writer, hookimpl
from mocapcompress.metrics import CompressionStats
from mocapcompress.model import Clip, KeyframedClip, Skeleton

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
    "batch",
    "compress",
    "convert",
    "read",
    "to_keyframed",
    "write",
]

# The version lives in pyproject.toml only; an installed distribution reports it.
try:
    __version__ = _metadata.version("mocapcompress")
except _metadata.PackageNotFoundError:  # a source tree on sys.path, never installed
    __version__ = "0+unknown"
