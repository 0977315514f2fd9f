"""The compressors that ship with the host, registered as an internal plugin."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress.host.hookspecs import Compressor, Option, hookimpl
from mocapcompress.model import Clip
from mocapcompress.compression.methods.curve_simplify import simplify_keys
from mocapcompress.compression.methods.decimate import decimate_keys
from mocapcompress.compression.methods.saliency import DEFAULTS, saliency_keys, saliency_rank
from mocapcompress.compression.stream import local_saliency_keys
from mocapcompress.compression.methods.uniform import uniform_keys


def _keep_all(clip: Clip) -> NDArray[np.int64]:
    return np.arange(clip.num_frames)


_SALIENCY_OPTIONS = {
    "sigma": Option(float, DEFAULTS["sigma"], "Gaussian scale in seconds (the coarse one is 2 sigma)"),
    "min_gap": Option(float, DEFAULTS["min_gap"], "minimum seconds between keys; closer keys compete by importance"),
    "root_translation": Option(bool, DEFAULTS["root_translation"], "count the root translation curves"),
    "euler_order": Option(str, DEFAULTS["euler_order"], "Euler order for joints the source gives no channels for"),
    "smooth_extrema": Option(bool, DEFAULTS["smooth_extrema"],
                             "find run extrema on the curve smoothed at sigma (false: the raw curve)"),
}

_COUNT = Option(int, 0, "exact number of keys (0: the method's own stopping rule)")
_EPSILON = Option(float, 1.0, "stop when the pose-curve chord error is at this % of body height")


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [
        Compressor(
            name="none",
            select=_keep_all,
            rank=None,
            description="keep every frame (lossless reference)",
        ),
        Compressor(
            name="saliency",
            select=saliency_keys,
            rank=saliency_rank,
            options=_SALIENCY_OPTIONS,
            description="curve saliency key frames (Bulut & Capin 2007), the default",
        ),
        Compressor(
            name="saliency-local",
            select=local_saliency_keys,
            options={k: v for k, v in _SALIENCY_OPTIONS.items() if k != "smooth_extrema"},
            description="saliency with local thresholds: what compress_stream() selects with bounded latency",
        ),
        Compressor(
            name="uniform",
            select=uniform_keys,
            options={"interval": Option(float, 0.25, "seconds between keys"), "num_keys": _COUNT},
            description="every k-th frame (baseline)",
        ),
        Compressor(
            name="curve-simplify",
            select=simplify_keys,
            options={"epsilon": _EPSILON, "num_keys": _COUNT},
            description="Douglas-Peucker split of the pose curve (baseline, Lim & Thalmann 2001)",
        ),
        Compressor(
            name="decimate",
            select=decimate_keys,
            options={"epsilon": _EPSILON, "num_keys": _COUNT},
            description="drop the cheapest frame repeatedly (baseline, Togawa & Okuda 2005)",
        ),
    ]
