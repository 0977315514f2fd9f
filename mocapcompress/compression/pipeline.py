"""The key-frame compression pipeline: settings in, a sparse clip and its stats out.

:func:`compress` is pure and deterministic. It checks the settings once
(:class:`~mocapcompress.compression.settings.CompressionSettings`), computes the
original's :class:`~mocapcompress.metrics.Reference` once (its forward kinematics,
body height and foot contacts), runs the :data:`STAGES` in order over
``(work, keys)``, builds the key values and measures the result against the same
reference.

Stages, in order (each a function ``stage(work, keys) -> keys``):

1. ``select_under_budget``: the compressor's keys under ``ratio`` / ``num_keys`` /
   ``tolerance`` (:mod:`~mocapcompress.compression.budget`);
2. ``refine_stage``: ``refine=true``, error-driven placement at the same count;
3. ``hold_bound``: a ``tolerance`` held for fitted or cubic values, not only for the
   original poses (:mod:`~mocapcompress.compression.refine`);
4. ``hold_contacts``: ``contacts=true``, keys so planted feet do not slide, then the
   tolerance held again (:mod:`~mocapcompress.compression.contacts`).

The key values are then built as the settings ask (original poses, ``fit``, cubic
tangents) and, unless ``measure=False``, measured (:func:`~mocapcompress.metrics.measure`,
about a fifth of a compression's time on a CMU clip).
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any, Literal, overload

import numpy as np
from numpy.typing import NDArray

from mocapcompress import metrics
from mocapcompress.compression.budget import select_under_budget
from mocapcompress.compression.contacts import hold_contacts
from mocapcompress.compression.refine import hold_bound, refine_stage
from mocapcompress.compression.settings import CompressionSettings
from mocapcompress.compression.stage import Builder, Stage, Work
from mocapcompress.host.registry import get_registry
from mocapcompress.metrics import CompressionStats, Reference
from mocapcompress.model import MEAN_ERROR_ESTIMATE, Clip, KeyframedClip

__all__ = ["compress", "select", "STAGES", "settings_of"]

#: The stages every compression runs, in order. A new stage is one module and one line here.
STAGES: tuple[Stage, ...] = (
    select_under_budget,
    refine_stage,
    hold_bound,
    hold_contacts,
)


def settings_of(method: str | CompressionSettings | None, options: dict[str, Any]) -> CompressionSettings:
    """``method`` if it is already settings (then no other option may be given), else settings built from both."""
    if isinstance(method, CompressionSettings):
        if options:
            raise TypeError(f"options {', '.join(sorted(options))} given beside a CompressionSettings")
        return method
    return CompressionSettings.from_options(method, options)


def _work(clip: Clip, settings: CompressionSettings, reference: Reference | None = None) -> Work:
    return Work(clip, settings, get_registry().compressor(settings.method).item, reference)


def select(
    clip: Clip,
    method: str | CompressionSettings | None = None,
    **options: Any,
) -> tuple[NDArray[np.int64], str, dict[str, Any]]:
    """The key frames ``method`` picks on ``clip`` under its budget, without the later stages or a measurement.

    Takes the same arguments as :func:`compress`.

    Returns
    -------
    keys : ndarray of int, shape (K,)
        Strictly increasing, first and last frame included.
    method : str
        The compressor used.
    params : dict
        Its resolved options plus the budget given (``ratio``, ``num_keys`` or ``tolerance``).
    """
    settings = settings_of(method, options)
    keys = select_under_budget(_work(clip, settings), np.zeros(0, np.int64))
    return keys, settings.method, settings.params(stages=False)


@overload
def compress(clip: Clip | KeyframedClip, method: str | CompressionSettings | None = None, *,
             measure: Literal[True] = True, reference: Reference | None = None,
             **options: Any) -> tuple[KeyframedClip, CompressionStats]: ...


@overload
def compress(clip: Clip | KeyframedClip, method: str | CompressionSettings | None = None, *,
             measure: Literal[False], reference: Reference | None = None,
             **options: Any) -> tuple[KeyframedClip, None]: ...


@overload
def compress(clip: Clip | KeyframedClip, method: str | CompressionSettings | None = None, *,
             measure: bool, reference: Reference | None = None,
             **options: Any) -> tuple[KeyframedClip, CompressionStats | None]: ...


def compress(
    clip: Clip | KeyframedClip,
    method: str | CompressionSettings | None = None,
    *,
    measure: bool = True,
    reference: Reference | None = None,
    **options: Any,
) -> tuple[KeyframedClip, CompressionStats | None]:
    """Select key frames of ``clip`` and, unless told not to, measure the result.

    Parameters
    ----------
    clip : Clip or KeyframedClip
        The input; never modified. A :class:`KeyframedClip` is first sampled to
        its dense timeline.
    method : str or CompressionSettings, optional
        A registered compressor name (``mocapcompress formats`` lists them),
        ``saliency`` by default; or complete settings (then give no other option).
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
    measure : bool
        Measure the result against the original (:func:`~mocapcompress.metrics.measure`):
        True by default. False skips the error report and returns None for the stats;
        what is known without measuring is in ``kclip`` (``num_keys``, ``num_frames``,
        ``fps``, ``metadata["compress:method"]`` and ``["compress:params"]``). With
        ``contacts=true`` the result is still measured for the foot-slide warning.
    reference : Reference, optional
        ``Reference(clip)`` of a dense ``clip`` (a :class:`KeyframedClip` is sampled here, so it
        takes none), for a caller that compares something else with the same original afterwards
        (:func:`~mocapcompress.conversion.convert` measures the written file): the stages fill it,
        so the original's forward kinematics still runs once.
    **options
        The compressor's own options (text values are converted).

    Returns
    -------
    kclip : KeyframedClip
        The key values; ``metadata`` gains ``"compress:method"`` and ``"compress:params"``.
    stats : CompressionStats or None
        Deterministic (no timings), so outputs that embed it are reproducible;
        None with ``measure=False``.
    """
    settings = settings_of(method, options)
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    if reference is not None and reference.clip is not dense:
        raise ValueError("reference must be the Reference of the (dense) clip given")
    work = _work(dense, settings, reference)
    keys = np.zeros(0, np.int64)
    for stage in STAGES:
        keys = stage(work, keys)
    meta = {"compress:method": settings.method, "compress:params": settings.params()}
    if not (measure or settings.contacts):
        probe = metrics.ErrorProbe.of(work.reference)
        build = work.build
        # Nothing compares with the original any more but the probe: the reference (world positions,
        # F x J x 3 numbers) goes before the key values are built, whose temporaries then reuse that memory
        # rather than grow the process (on the 200,000-frame clip the fit's peak sat 90 MB above the stages').
        del work
        return _estimated(_keyframed(dense, keys, settings, build, meta), probe), None
    # The measurement reads every frame's positions: the probe takes its frames from them.
    probe = metrics.ErrorProbe.of(work.reference, every_frame=True)
    kclip = _estimated(_keyframed(dense, keys, settings, work.build, meta), probe)
    # The contacts stage promises a slide bound it cannot always hold (fitted values): the measurement says.
    stats = metrics.measure(dense, kclip, method=settings.method, reference=work.reference)
    if settings.contacts:
        _warn_if_sliding(work, stats, kclip.num_keys)
    return kclip, stats if measure else None


def _keyframed(dense: Clip, keys: NDArray[np.int64], settings: CompressionSettings, build: Builder,
               meta: dict[str, Any]) -> KeyframedClip:
    """The key values the settings ask for (``build``: fitted, cubic or refined) or the original poses."""
    if settings.reshapes_values or settings.refine or settings.contacts:
        return replace(build(dense, keys), metadata={**dense.metadata, **meta})
    return dense.keyframed(keys, **meta)


def _estimated(kclip: KeyframedClip, probe: metrics.ErrorProbe) -> KeyframedClip:
    """``kclip`` with :data:`~mocapcompress.model.MEAN_ERROR_ESTIMATE`: the same number measured or not, so
    a file does not depend on whether its conversion printed stats."""
    return kclip.with_metadata(**{MEAN_ERROR_ESTIMATE: probe.mean_error(kclip)})


def _warn_if_sliding(work: Work, stats: CompressionStats, num_keys: int) -> None:
    """Fitted values are a global fit: a key added in a contact moves other keys too, so the slide
    bound can stay out of reach. Say so rather than pretend (the stats carry the slide)."""
    bound = work.settings.slide_tolerance.scene_units(work.reference)
    if stats.max_foot_slide > bound * (1 + 1e-9):
        warnings.warn(
            f"contacts: a planted foot still slides {stats.max_foot_slide:.4g} scene units, more than "
            f"slide_tolerance {bound:.4g}, after {num_keys} keys"
            + (" (fit=true moves the values at every key; try without it)" if work.settings.fit else ""),
            UserWarning, stacklevel=3)
