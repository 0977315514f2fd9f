"""The pose curve of the baselines: every joint's world position per frame.

Lim & Thalmann (2001) and Togawa & Okuda (2005) treat a motion as one curve in
a high-dimensional pose space and measure how far a frame lies from the chord
between two kept frames. Here the pose space is world joint positions (end
sites included), and the distance is the largest joint distance, the same
norm as the project's error metric (:mod:`mocapcompress.metrics`), so only
the interpolation differs: the chord is a straight line in world space, where
playback slerps local rotations.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress.model import Clip

__all__ = ["pose_curve", "world_positions_chunked", "chord_error", "single_frame_errors"]

_CHUNK = 4096  # frames per block when scanning a long segment
_FK_CHUNK = 4096  # frames per forward-kinematics block


def world_positions_chunked(
    clip: Clip,
    rotations: NDArray[np.float64] | None = None,
    translations: NDArray[np.float64] | None = None,
    scales: NDArray[np.float64] | None = None,
    chunk: int = _FK_CHUNK,
) -> NDArray[np.float64]:
    """World joint positions ``(N, J, 3)`` of poses on ``clip``'s skeleton, a few thousand frames at a time.

    Forward kinematics makes a handful of temporaries per joint; in chunks
    they stay in cache, so the cost per frame does not grow with the clip.
    ``rotations``/``translations``/``scales`` (N, J, *) default to the clip's own.
    """
    r = clip.rotations if rotations is None else rotations
    t = clip.translations if translations is None else translations
    s = (clip.scales if rotations is None else scales)
    N = r.shape[0]
    if N <= chunk and rotations is None:
        return kinematics.world_positions(clip)
    out = np.empty((N, clip.num_joints, 3))
    for lo in range(0, N, chunk):
        hi = min(N, lo + chunk)
        part = Clip(clip.skeleton, clip.fps, r[lo:hi], t[lo:hi], None if s is None else s[lo:hi])
        out[lo:hi] = kinematics.world_positions(part)
    return out


def pose_curve(clip: Clip) -> NDArray[np.float64]:
    """World joint positions, shape (F, J, 3)."""
    return world_positions_chunked(clip)


def chord_error(P: NDArray[np.float64], a: int, b: int) -> tuple[float, int]:
    """Largest distance of frames strictly between ``a`` and ``b`` from their chord.

    Parameters
    ----------
    P : ndarray, shape (F, J, 3)
    a, b : int
        Kept frames, ``a < b``.

    Returns
    -------
    error : float
        Max over frames and joints of the distance to the lerp of ``P[a]``
        and ``P[b]``; 0 when there is no frame in between.
    frame : int
        The frame where it happens (``a`` when there is none).
    """
    if b - a < 2:
        return 0.0, a
    best, at = -1.0, a
    span = P[b] - P[a]
    # Long segments in cache-sized chunks (the first splits of a long clip);
    # short ones in one go with few numpy calls (the heap steps).
    for lo in range(a + 1, b, _CHUNK):
        hi = min(b, lo + _CHUNK)
        t = np.arange(lo - a, hi - a, dtype=np.float64)[:, None, None] * (1.0 / (b - a))
        r = P[lo:hi] - P[a] - t * span
        d2 = np.einsum("fjc,fjc->fj", r, r).max(axis=1)
        i = int(np.argmax(d2))
        if d2[i] > best:
            best, at = float(d2[i]), lo + i
    return float(np.sqrt(best)), at


def single_frame_errors(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cost of dropping each interior frame alone (its distance from the neighbours' midpoint), shape (F,).

    The ends get ``inf``: they are never dropped.
    """
    F = P.shape[0]
    cost = np.full(F, np.inf)
    if F > 2:
        mid = 0.5 * (P[:-2] + P[2:])
        cost[1:-1] = np.sqrt(((P[1:-1] - mid) ** 2).sum(axis=-1)).max(axis=1)
    return cost
