"""mocapcompress: motion-capture format conversion with key-frame compression.

Quick use::

    import mocapcompress as mc
    clip = mc.read("walk.bvh")
    kclip, stats = mc.compress(clip)
    mc.write("walk.glb", kclip)
"""

from __future__ import annotations

from mocapcompress.conversion import compress, convert, read, to_keyframed, write
from mocapcompress.batching.run import batch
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
    "Clip",
    "CompressionStats",
    "Compressor",
    "FormatError",
    "KeyframedClip",
    "MissingDependencyError",
    "MocapError",
    "Option",
    "OptionError",
    "PluginError",
    "Reader",
    "Skeleton",
    "UnknownFormatError",
    "UnsupportedFeatureError",
    "Writer",
    "batch",
    "compress",
    "convert",
    "hookimpl",
    "read",
    "to_keyframed",
    "write",
]

__version__ = "0.1.0"
