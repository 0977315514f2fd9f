"""Baseline ``decimate`` (after Togawa & Okuda 2005): drop the cheapest frame, repeatedly.

Start from every frame; the cost of dropping a kept frame is the largest
pose-curve distance (:mod:`.posecurve`) of the frames its two neighbours
would then span. A heap keyed on that cost, with lazy invalidation, keeps
each step at O(log F); dropping a frame changes only its two neighbours'
costs, so the whole run is O(F log F) heap work plus the segment scans.
"""

from __future__ import annotations

import heapq

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress.compression.methods.common import COUNT_OPTION, EPSILON_OPTION
from mocapcompress.compression.posecurve import chord_error, pose_curve, single_frame_errors
from mocapcompress.host.hookspecs import Compressor, hookimpl
from mocapcompress.model import Clip

__all__ = ["decimate_keys", "decimate_positions"]


def decimate_positions(
    P: NDArray[np.float64],
    start: NDArray[np.int64] | None = None,
    num_keys: int = 0,
    max_error: float = np.inf,
    keep: NDArray[np.int64] | None = None,
) -> NDArray[np.int64]:
    """Decimate a pose curve.

    Parameters
    ----------
    P : ndarray, shape (F, J, 3)
        World joint positions.
    start : ndarray of int, shape (K0,), optional
        Kept frames to start from (sorted, ends included); all frames by default.
    num_keys : int
        Stop when this many keys are left (0: no count limit).
    max_error : float
        Stop before a drop would cost more than this (scene units).
    keep : ndarray of int, optional
        Frames never dropped (among ``start``).

    Returns
    -------
    ndarray of int, shape (K,)
    """
    F = P.shape[0]
    if start is not None and len(start) == F:
        start = None  # every frame: the vectorised first costs apply
    keys = np.arange(F) if start is None else np.asarray(start, np.int64)
    target = max(min(2, F), int(num_keys))
    if keys.size <= target or F <= 2:
        return keys
    # Doubly linked list over the kept frames (Python lists: scalar access is hot).
    prev = [-1] * F
    nxt = [-1] * F
    klist = keys.tolist()
    for a, b in zip(klist[:-1], klist[1:], strict=True):
        nxt[a] = b
        prev[b] = a
    if start is None:
        cost0 = single_frame_errors(P)
    else:
        cost0 = np.full(F, np.inf)
        for k in klist[1:-1]:
            cost0[k] = chord_error(P, prev[k], nxt[k])[0]
    version = [0] * F
    kept = np.zeros(F, bool)
    if keep is not None:
        kept[np.asarray(keep, np.int64)] = True
    heap = [(float(cost0[k]), k, 0) for k in klist[1:-1] if not kept[k]]
    heapq.heapify(heap)
    alive = len(klist)
    removed = np.zeros(F, bool)
    first, last = klist[0], klist[-1]
    while alive > target and heap:
        cost, k, ver = heapq.heappop(heap)
        if ver != version[k]:
            continue  # stale entry: k's cost changed after it was pushed
        if cost > max_error:
            break
        p, n = prev[k], nxt[k]
        nxt[p], prev[n] = n, p
        removed[k] = True
        alive -= 1
        if p != first and not kept[p]:
            version[p] += 1
            heapq.heappush(heap, (chord_error(P, prev[p], n)[0], p, version[p]))
        if n != last and not kept[n]:
            version[n] += 1
            heapq.heappush(heap, (chord_error(P, p, nxt[n])[0], n, version[n]))
    return keys[~removed[keys]]


def decimate_keys(clip: Clip, epsilon: float = 1.0, num_keys: int = 0,
                  positions: NDArray[np.float64] | None = None) -> NDArray[np.int64]:
    """Key frames of ``clip`` by greedy decimation.

    Parameters
    ----------
    clip : Clip
    epsilon : float
        Without ``num_keys``: stop when the cheapest drop would move some
        joint further than this percentage of body height from the chord.
    num_keys : int
        Exact number of keys to keep (0: use ``epsilon``).
    positions : ndarray, shape (F, J, 3), optional
        World joint positions of ``clip``, if already computed.
    """
    P = pose_curve(clip) if positions is None else positions
    if num_keys > 0:
        return decimate_positions(P, num_keys=num_keys)
    if epsilon < 0:
        raise ValueError(f"epsilon must be >= 0 (% of body height), got {epsilon}")
    height = kinematics.body_height(clip, P)
    return decimate_positions(P, max_error=epsilon / 100.0 * height)


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [Compressor(
        name="decimate",
        select=decimate_keys,
        options={"epsilon": EPSILON_OPTION, "num_keys": COUNT_OPTION},
        description="drop the cheapest frame repeatedly (baseline, Togawa & Okuda 2005)",
        needs_positions=True,
    )]
