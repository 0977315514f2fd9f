"""``saliency-local``: saliency with local thresholds, the keys that
:func:`~mocapcompress.compression.stream.compress_stream` selects with bounded latency, over a whole clip."""

from __future__ import annotations

from mocapcompress.compression.methods.saliency import OPTIONS
from mocapcompress.compression.stream import local_saliency_keys
from mocapcompress.host.hookspecs import Compressor, hookimpl


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [Compressor(
        name="saliency-local",
        select=local_saliency_keys,
        options={k: v for k, v in OPTIONS.items() if k != "smooth_extrema"},
        description="saliency with local thresholds: what compress_stream() selects with bounded latency",
    )]
