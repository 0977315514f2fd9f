"""The key-frame compression stage.

:func:`compress` is pure and deterministic: it reads a :class:`~mocapcompress.model.Clip`
and returns a :class:`~mocapcompress.model.KeyframedClip` with the
:class:`~mocapcompress.metrics.CompressionStats` that measure it. Compressors
are plugins (``mocap_compressors``); the built-in ones live in
:mod:`mocapcompress.compression.methods.builtin`. The budget and error modes (``ratio``,
``num_keys``, ``tolerance``) belong to the host and work with every
compressor (:mod:`mocapcompress.compression.budget`).

Beyond the paper (``docs/beyond.md``), also host options for every compressor:
``refine`` (error-driven key placement at the same count), ``contacts`` with
``slide_tolerance`` (keys so planted feet do not slide), ``fit`` (optimised
key values) and ``interpolation=cubic`` (fitted Hermite tangents).
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any

import numpy as np

from mocapcompress.errors import OptionError
from mocapcompress.metrics import CompressionStats, measure
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.host.options import parse_bool, resolve_options
from mocapcompress.compression.budget import budget_count, select_keys

__all__ = ["compress", "select", "DEFAULT_METHOD", "HOST_OPTIONS", "BEYOND_OPTIONS", "builder"]

DEFAULT_METHOD = "saliency"

#: Options the host handles itself, for every compressor.
HOST_OPTIONS = ("ratio", "num_keys", "tolerance")
#: Post-selection options (``docs/beyond.md``), also the host's, with their defaults.
BEYOND_OPTIONS = {"fit": False, "refine": False, "interpolation": "linear", "contacts": False,
                  "slide_tolerance": "0.5%"}


def beyond_options(options: dict[str, Any]) -> dict[str, Any]:
    """Pop and check the post-selection options from ``options``; returns them with defaults filled."""
    out = {k: options.pop(k, v) for k, v in BEYOND_OPTIONS.items()}
    for k in ("fit", "refine", "contacts"):
        out[k] = parse_bool(out[k], k)
    interp = str(out["interpolation"]).strip().lower()
    if interp not in ("linear", "cubic"):
        raise OptionError(f"interpolation must be linear or cubic, got {out['interpolation']!r}")
    out["interpolation"] = interp
    return out


def builder(fit: bool, interpolation: str) -> Any:
    """``build(clip, keys) -> KeyframedClip`` for these options."""
    if interpolation == "cubic":
        from mocapcompress.compression.cubic import fit_cubic

        return lambda clip, keys: fit_cubic(clip, keys, fit_values=fit)
    if fit:
        from mocapcompress.compression.fit import fit_linear

        return fit_linear
    return lambda clip, keys: clip.keyframed(keys)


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
    from mocapcompress.host.registry import get_registry

    name = method or DEFAULT_METHOD
    provided = get_registry().compressor(name)
    host = {k: options.pop(k) for k in HOST_OPTIONS if options.get(k) is not None}
    for k in (*HOST_OPTIONS, *BEYOND_OPTIONS):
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
        if num_keys < min(2, clip.num_frames):  # the first and last frame are always keys
            raise OptionError(f"num_keys must be >= {min(2, clip.num_frames)} (first and last frame), got {num_keys}")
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
    fit : bool, optional
        Optimised key values (:func:`~mocapcompress.compression.fit.fit_linear`).
        With ``tolerance``, keys are added until the fitted playback is
        within the bound too (for ``cubic``, also grown from the compressor's
        own keys; the smaller key set wins).
    refine : bool, optional
        Error-driven key placement at the same count
        (:func:`~mocapcompress.compression.refine.refine_keys`).
    interpolation : {"linear", "cubic"}, optional
        ``cubic``: Hermite tangents fitted by least squares
        (:func:`~mocapcompress.compression.cubic.fit_cubic`).
    contacts : bool, optional
        Add keys so planted feet slide at most ``slide_tolerance`` (same forms
        as ``tolerance``; default ``0.5%`` of body height).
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
    extra = beyond_options(options)
    keys, name, params = select(clip, method, **options)
    changed = {k: v for k, v in extra.items() if v != BEYOND_OPTIONS[k]}
    build = builder(extra["fit"], extra["interpolation"])
    reshaped = extra["fit"] or extra["interpolation"] != "linear" or extra["contacts"]
    truth = bound = None
    if extra["refine"] or extra["contacts"] or ("tolerance" in params and reshaped):
        from mocapcompress.compression.budget import parse_tolerance
        from mocapcompress.compression.posecurve import world_positions_chunked

        truth = world_positions_chunked(clip)
        if "tolerance" in params:  # plain tolerance mode was fully met by select()
            bound = parse_tolerance(params["tolerance"], clip, truth)
    if extra["refine"]:
        from mocapcompress.compression.refine import refine_keys

        keys = refine_keys(clip, keys, build=build, truth=truth)
    if bound is not None and (extra["fit"] or extra["interpolation"] != "linear"):
        # The host met the bound with the original poses; hold it for the fitted playback too.
        # Cubic playback usually needs far fewer keys: also grow the compressor's own keys until
        # it is within the bound, and keep the smaller set.
        from mocapcompress.compression.refine import hold_tolerance

        keys = hold_tolerance(clip, keys, build, bound, truth)
        if extra["interpolation"] == "cubic":
            own, _, _ = select(clip, method, **{k: v for k, v in options.items() if k != "tolerance"})
            grown = hold_tolerance(clip, own, build, bound, truth)
            keys = grown if grown.size < keys.size else keys
    slide_bound = None
    if extra["contacts"]:
        # After the tolerance stage, so the contact keys are added to the set that is kept.
        from mocapcompress.compression.contacts import enforce_contacts

        slide_bound = parse_tolerance(extra["slide_tolerance"], clip, truth, what="slide_tolerance")
        keys = enforce_contacts(clip, keys, build, slide_bound, truth=truth)
        if bound is not None:
            from mocapcompress.compression.refine import hold_tolerance

            keys = hold_tolerance(clip, keys, build, bound, truth)  # new keys move fitted values too
    meta = {"compress:method": name, "compress:params": {**params, **changed}}
    if changed.keys() - {"slide_tolerance"}:
        kclip = build(clip, keys)
        kclip = replace(kclip, metadata={**clip.metadata, **meta})
    else:
        kclip = clip.keyframed(keys, **meta)
    stats = measure(clip, kclip, method=name)
    if slide_bound is not None and stats.max_foot_slide > slide_bound * (1 + 1e-9):
        # Fitted values are a global fit: a key added in a contact moves other keys too, so the
        # bound can stay out of reach. Say so rather than pretend (the stats carry the slide).
        warnings.warn(
            f"contacts: a planted foot still slides {stats.max_foot_slide:.4g} scene units, more than "
            f"slide_tolerance {slide_bound:.4g}, after {kclip.num_keys} keys"
            + (" (fit=true moves the values at every key; try without it)" if extra["fit"] else ""),
            UserWarning, stacklevel=2)
    return kclip, stats
