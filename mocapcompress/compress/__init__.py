"""The key-frame compression stage.

:func:`compress` is pure and deterministic: it reads a :class:`~mocapcompress.model.Clip`
and returns a :class:`~mocapcompress.model.KeyframedClip` with the
:class:`~mocapcompress.metrics.CompressionStats` that measure it. Compressors
are plugins (``mocap_compressors``); the built-in ones live in
:mod:`mocapcompress.compress.builtin`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import OptionError
from ..metrics import CompressionStats, measure
from ..model import Clip, KeyframedClip
from ..options import resolve_options

__all__ = ["compress", "DEFAULT_METHOD"]

DEFAULT_METHOD = "none"


def compress(
    clip: Clip,
    method: str | None = None,
    **options: Any,
) -> tuple[KeyframedClip, CompressionStats]:
    """Select key frames of ``clip`` with ``method`` and measure the result.

    Parameters
    ----------
    clip : Clip
        The dense input; never modified.
    method : str, optional
        A registered compressor name (``mocapcompress formats`` lists them).
    **options
        The compressor's own options (text values are converted).

    Returns
    -------
    kclip : KeyframedClip
        The original poses at the selected keys.
    stats : CompressionStats
    """
    from ..registry import get_registry

    name = method or DEFAULT_METHOD
    provided = get_registry().compressor(name)
    opts = resolve_options(f"compressor {name!r}", provided.item.options, options)
    keys = np.asarray(provided.item.select(clip, **opts), dtype=np.int64)
    if keys.ndim != 1 or keys.size == 0 or keys[0] != 0 or keys[-1] != clip.num_frames - 1:
        raise OptionError(f"compressor {name!r} returned keys that do not span the clip")
    kclip = clip.keyframed(keys, **{"compress:method": name})
    return kclip, measure(clip, kclip, method=name)
