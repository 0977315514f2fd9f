"""Steps 3 and 4 of the saliency method for drawing: each curve's candidate clusters and their picks.

:func:`~mocapcompress.compression.methods.saliency.saliency_analysis` keeps only the
union of the picks; the pictures need them per curve, with the runs they
came from. Same rules, vectorised over all curves: the tests check that the
union of the picks here equals the method's candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Clusters", "clusters"]


def _extrema(x: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Interior local maxima and minima of each curve ``(C, F)`` (plateaus count at their first frame)."""
    d = np.diff(x, axis=-1)
    ext = np.zeros(x.shape, bool)
    ext[:, 1:-1] = ((d[:, :-1] > 0) & (d[:, 1:] <= 0)) | ((d[:, :-1] < 0) & (d[:, 1:] >= 0))
    return ext


@dataclass(frozen=True)
class Clusters:
    """Candidate clusters of several curves: run ``r`` is frames ``first[r]..last[r]`` of curve ``curve[r]``."""

    curve: NDArray[np.int64]
    first: NDArray[np.int64]
    last: NDArray[np.int64]
    pick: NDArray[np.int64]


def clusters(values: NDArray[np.float64], S: NDArray[np.float64], smooth: NDArray[np.float64],
              smooth_extrema: bool) -> Clusters:
    """Steps 3-4 for curves ``(C, F)``: runs above each curve's mean saliency and the frame each nominates.

    A run nominates its first frame of highest score, where an extremum of
    the (smoothed) curve outranks any saliency (``ext + rel / (1 + rel)``).
    Curves whose saliency is numerically zero get no runs, as in
    :func:`~mocapcompress.compression.methods.saliency.saliency_analysis`.
    """
    C, F = S.shape
    mean = S.mean(axis=1)
    live = mean > 1e-12 * (1.0 + np.abs(values).max(axis=1))
    rel = np.where(live[:, None], S / np.where(live, mean, 1.0)[:, None], 0.0)
    score = _extrema(smooth if smooth_extrema else values) + rel / (1.0 + rel)
    # A False column after each curve so no run crosses from one curve into the next.
    mask = np.zeros((C, F + 1), bool)
    mask[:, :F] = rel > 1.0
    flat = mask.ravel()
    edges = np.diff(flat.astype(np.int8), prepend=np.int8(0))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    none = np.zeros(0, np.int64)
    if starts.size == 0:
        return Clusters(none, none, none, none)
    padded = np.zeros((C, F + 1))
    padded[:, :F] = score
    sflat = padded.ravel()
    members = np.flatnonzero(flat)  # runs are contiguous, in order, in this list
    lengths = stops - starts
    run_of = np.repeat(np.arange(starts.size), lengths)
    best = np.maximum.reduceat(sflat[members], np.r_[0, np.cumsum(lengths)[:-1]])
    hit = np.flatnonzero(sflat[members] == best[run_of])
    first_hit = hit[np.r_[True, run_of[hit][1:] != run_of[hit][:-1]]]
    w = F + 1
    return Clusters((starts // w).astype(np.int64), (starts % w).astype(np.int64),
                     ((stops - 1) % w).astype(np.int64), (members[first_hit] % w).astype(np.int64))
