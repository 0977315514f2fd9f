"""The key-frame compression stage.

:func:`compress` is pure and deterministic: it reads a :class:`~mocapcompress.model.Clip`
and returns a :class:`~mocapcompress.model.KeyframedClip` with the
:class:`~mocapcompress.metrics.CompressionStats` that measure it. Compressors
are plugins (``mocap_compressors``); the built-in ones live in
:mod:`mocapcompress.compress.builtin`. The budget and error modes (``ratio``,
``num_keys``, ``tolerance``) belong to the host and work with every
compressor (:mod:`mocapcompress.compress.budget`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import OptionError
from ..metrics import CompressionStats, measure
from ..model import Clip, KeyframedClip
from ..options import resolve_options
from .budget import budget_count, select_keys

__all__ = ["compress", "select", "DEFAULT_METHOD", "HOST_OPTIONS"]

DEFAULT_METHOD = "saliency"

#: Options the host handles itself, for every compressor.
HOST_OPTIONS = ("ratio", "num_keys", "tolerance")


def select(clip: Clip, method: str | None = None, **options: Any) -> tuple[np.ndarray, str, dict[str, Any]]:
    """The key frames ``method`` picks on ``clip``, without building or measuring the sparse clip.

    Takes the same arguments as :func:`compress`.

    Returns
    -------
    keys : ndarray of int, shape (K,)
        Strictly increasing, first and last frame included.
    method : str
        The compressor used.
    params : dict
        Its resolved options plus the host mode given (``ratio``, ``num_keys`` or ``tolerance``).
    """
    from ..registry import get_registry

    name = method or DEFAULT_METHOD
    provided = get_registry().compressor(name)
    host = {k: options.pop(k) for k in HOST_OPTIONS if options.get(k) is not None}
    for k in HOST_OPTIONS:
        options.pop(k, None)
    if len(host) > 1:
        raise OptionError(f"give only one of {', '.join(HOST_OPTIONS)} (got {', '.join(sorted(host))})")
    opts = resolve_options(f"compressor {name!r}", provided.item.options, options)
    num_keys = None
    if "ratio" in host:
        try:
            ratio = float(host["ratio"])
        except (TypeError, ValueError):
            raise OptionError(f"ratio {host['ratio']!r} must be a number in (0, 1]") from None
        num_keys = budget_count(ratio, clip.num_frames)
    elif "num_keys" in host:
        try:
            num_keys = int(host["num_keys"])
        except (TypeError, ValueError):
            raise OptionError(f"num_keys {host['num_keys']!r} must be an integer") from None
        if num_keys < 1:
            raise OptionError(f"num_keys must be >= 1, got {num_keys}")
    try:
        keys = select_keys(clip, provided.item, opts, num_keys=num_keys, tolerance=host.get("tolerance"))
    except ValueError as exc:  # a compressor rejecting an option value
        raise OptionError(f"compressor {name!r}: {exc}") from exc
    keys = np.asarray(keys, dtype=np.int64)
    F = clip.num_frames
    if keys.ndim != 1 or keys.size == 0 or keys[0] != 0 or keys[-1] != F - 1 or np.any(np.diff(keys) <= 0):
        raise OptionError(f"compressor {name!r} returned keys that are not strictly increasing from 0 to {F - 1}")
    return keys, name, {**opts, **host}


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
        A registered compressor name (``mocapcompress formats`` lists them);
        ``saliency`` by default.
    ratio : float, optional
        Keep exactly ``max(2, round(ratio * frames))`` keys.
    num_keys : int, optional
        Keep exactly this many keys.
    tolerance : str or float, optional
        Largest world joint error allowed at any frame: ``"1cm"``, ``"5mm"``,
        ``"0.5%"`` of body height, or a number in scene units.
    **options
        The compressor's own options (text values are converted).

    Returns
    -------
    kclip : KeyframedClip
        The original poses at the selected keys; ``metadata`` gains
        ``"compress:method"`` and ``"compress:params"``.
    stats : CompressionStats
        Deterministic (no timings), so outputs that embed it are reproducible.
    """
    keys, name, params = select(clip, method, **options)
    kclip = clip.keyframed(keys, **{"compress:method": name, "compress:params": params})
    return kclip, measure(clip, kclip, method=name)
