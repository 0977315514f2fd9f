"""What every pipeline stage receives: the clip, its reference, the settings and the compressor.

A stage is a function ``stage(work, keys) -> keys`` (:data:`Stage`): it reads the
original from ``work.clip``, compares reconstructions with ``work.reference`` (the
original's world positions, computed once) and returns the keys it keeps. Adding a
stage is one module with one such function and one line in
:data:`mocapcompress.compression.pipeline.STAGES`.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from mocapcompress.compression.settings import CompressionSettings
from mocapcompress.errors import OptionError
from mocapcompress.host.hookspecs import Compressor
from mocapcompress.metrics import Reference
from mocapcompress.model import Clip, KeyframedClip

__all__ = ["Work", "Stage", "Builder", "builder", "original_poses"]

#: ``build(clip, keys) -> KeyframedClip``: how key values are made from the original.
Builder = Callable[[Clip, NDArray[np.int64]], KeyframedClip]


def original_poses(clip: Clip, keys: NDArray[np.int64]) -> KeyframedClip:
    """The default builder: the original poses at the keys."""
    return clip.keyframed(keys)


def builder(settings: CompressionSettings) -> Builder:
    """The key-value builder the settings ask for: original poses, fitted values or cubic tangents."""
    if settings.interpolation == "cubic":
        from mocapcompress.compression.cubic import fit_cubic

        fit_values = settings.fit
        return lambda clip, keys: fit_cubic(clip, keys, fit_values=fit_values)
    if settings.fit:
        from mocapcompress.compression.fit import fit_linear

        return fit_linear
    return original_poses


class Work:
    """One compression in progress: the inputs every stage shares.

    Parameters
    ----------
    clip : Clip
        The dense original; never modified.
    settings : CompressionSettings
    compressor : Compressor
        The descriptor of ``settings.method``.
    reference : Reference, optional
        ``Reference(clip)`` if the caller already has one.
    """

    def __init__(self, clip: Clip, settings: CompressionSettings, compressor: Compressor,
                 reference: Reference | None = None) -> None:
        self.clip = clip
        self.settings = settings
        self.compressor = compressor
        self.reference = Reference(clip) if reference is None else reference
        self.build: Builder = builder(settings)

    def method_keys(self, **overrides: object) -> NDArray[np.int64]:
        """The compressor's keys with its options (``overrides`` replacing some), as int64.

        A compressor that declares ``needs_positions`` gets the reference's world positions
        instead of running forward kinematics of its own.
        """
        options = {**self.settings.method_options, **overrides}
        if self.compressor.needs_positions:
            options["positions"] = self.reference.positions
        try:
            keys = self.compressor.select(self.clip, **options)
        except ValueError as exc:  # a compressor rejecting an option value
            raise OptionError(f"compressor {self.settings.method!r}: {exc}") from exc
        return np.asarray(keys, dtype=np.int64)

    @cached_property
    def own_keys(self) -> NDArray[np.int64]:
        """The compressor's keys under its own stopping rule (computed once, shared by the stages that grow them)."""
        return self.method_keys()

    @cached_property
    def bound(self) -> float | None:
        """The ``tolerance`` in scene units, or None without one."""
        tol = self.settings.tolerance
        return None if tol is None else tol.scene_units(self.reference)

    @cached_property
    def error_cap(self) -> float | None:
        """The ``error_cap`` in scene units, or None when it is off."""
        cap = self.settings.error_cap
        return None if cap is None else cap.scene_units(self.reference)

    @cached_property
    def bound_in_force(self) -> float | None:
        """The largest joint error the keys are grown to hold, scene units: the ``tolerance``, else the
        ``error_cap``; None under a key budget (``ratio`` / ``num_keys``), which no bound grows, or with neither."""
        if self.settings.key_count(self.clip.num_frames) is not None:
            return None
        return self.bound if self.settings.tolerance is not None else self.error_cap


#: A pipeline stage: ``stage(work, keys) -> keys``.
Stage = Callable[[Work, NDArray[np.int64]], NDArray[np.int64]]
