"""Baseline ``curve-simplify`` (after Lim & Thalmann 2001): Lowe / Douglas-Peucker on the pose curve.

Top-down: a segment between two kept frames is split at the frame furthest
from its chord (:mod:`.posecurve`) while that distance exceeds a threshold.
With an exact key budget the splits are made globally worst-first from a
heap, so the first ``K`` keys are the ``K`` the threshold version would reach
first; each split scans only the segment it cuts, O(F log F) overall for
balanced splits.
"""

from __future__ import annotations

import heapq

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress.compression.methods.common import COUNT_OPTION, EPSILON_OPTION
from mocapcompress.compression.posecurve import chord_error, pose_curve
from mocapcompress.host.hookspecs import Compressor, hookimpl
from mocapcompress.model import Clip

__all__ = ["simplify_keys", "simplify_positions"]


def simplify_positions(
    P: NDArray[np.float64], num_keys: int = 0, max_error: float = 0.0
) -> NDArray[np.int64]:
    """Douglas-Peucker split of a pose curve ``(F, J, 3)``.

    Splits worst-first until ``num_keys`` keys exist (when > 0) or every
    segment's chord error is at most ``max_error`` (0: until the curve is
    exact or the count is reached).
    """
    F = P.shape[0]
    if F <= 2:
        return np.arange(F, dtype=np.int64)
    keys = [0, F - 1]
    limit = F if num_keys <= 0 else min(F, int(num_keys))
    err, at = chord_error(P, 0, F - 1)
    heap = [(-err, 0, F - 1, at)]  # max-heap on error; (a, b) breaks ties deterministically
    while heap and len(keys) < limit:
        neg, a, b, at = heapq.heappop(heap)
        if -neg <= max_error or b - a < 2:
            break
        keys.append(at)
        for lo, hi in ((a, at), (at, b)):
            if hi - lo >= 2:
                e, m = chord_error(P, lo, hi)
                heapq.heappush(heap, (-e, lo, hi, m))
    return np.array(sorted(keys), dtype=np.int64)


def simplify_keys(clip: Clip, epsilon: float = 1.0, num_keys: int = 0,
                  positions: NDArray[np.float64] | None = None) -> NDArray[np.int64]:
    """Key frames of ``clip`` by pose-curve simplification.

    Parameters
    ----------
    clip : Clip
    epsilon : float
        Without ``num_keys``: split until no frame is further than this
        percentage of body height from its segment's chord.
    num_keys : int
        Exact number of keys (0: use ``epsilon``).
    positions : ndarray, shape (F, J, 3), optional
        World joint positions of ``clip``, if already computed.
    """
    P = pose_curve(clip) if positions is None else positions
    if num_keys > 0:
        return simplify_positions(P, num_keys=num_keys)
    if epsilon < 0:
        raise ValueError(f"epsilon must be >= 0 (% of body height), got {epsilon}")
    return simplify_positions(P, max_error=epsilon / 100.0 * kinematics.body_height(clip, P))


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [Compressor(
        name="curve-simplify",
        select=simplify_keys,
        options={"epsilon": EPSILON_OPTION, "num_keys": COUNT_OPTION},
        description="Douglas-Peucker split of the pose curve (baseline, Lim & Thalmann 2001)",
        needs_positions=True,
    )]
