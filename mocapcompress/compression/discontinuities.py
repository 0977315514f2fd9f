"""Steps in the source: frames where the motion jumps, keyed on both sides so they play as steps.

Real captures have discontinuities: a T-pose first frame before the take, a joint
whose rotation flips by 170-180 degrees from one frame to the next, a root that
jumps. Between two distant keys such a step is interpolated into a slow spin or
slide across the whole segment, the worst error a compression makes (a metre or
more on CMU clips). Keying the two frames either side of the step makes playback
reproduce it exactly, for two keys.

A step is found where the original's world joint positions (the
:class:`~mocapcompress.metrics.Reference`, end sites included, so it sees what the
error metric sees) move, between frames ``f`` and ``f + 1``, by

- more than ``step_ratio`` times as far as in the neighbouring frame steps of the
  same joint (``f - 1 -> f`` and ``f + 1 -> f + 2``): a jump, not fast motion, and
- more than ``step_floor`` of body height (8%): a flip that moves a joint less
  (a thumb) costs less error than the two keys it would take;

or faster than ``speed_limit`` body heights per second, faster than any body part
moves (a hand at 10 m/s is about 6 heights per second): the lead-in of a take
that blends from a T-pose over a few frames (DAZ exports of CMU clips) is such a
run of impossible steps, with no still neighbour to compare with.

All tests are per joint and vectorised over all frames.

Not every step needs its keys: :func:`step_keys` leaves out the runs that move a joint,
start to end, less than a single step must (a spike out and back) or than a bound in force
(the error cap or a tolerance), which adds keys itself where interpolating such a run goes
past it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress.metrics import Reference

__all__ = ["step_frames", "step_keys", "smallest_step", "STEP_RATIO", "STEP_FLOOR", "SPEED_LIMIT"]

#: Frame steps per block of the scan (its temporaries stay small however long the clip).
_CHUNK = 4096

#: A frame step this many times larger than both neighbouring steps of the same joint is a jump.
STEP_RATIO = 4.0
#: ... and larger than this fraction of body height.
STEP_FLOOR = 0.08
#: Body heights per second no joint of a real body reaches between two frames.
SPEED_LIMIT = 10.0


def smallest_step(reference: Reference, floor: float = STEP_FLOOR, speed_limit: float = SPEED_LIMIT) -> float:
    """The smallest frame step, scene units, either test of :func:`step_frames` can call a jump:
    ``floor`` of body height, or the ``speed_limit`` move in one frame where that is less (above
    125 fps at the defaults)."""
    return min(floor * reference.body_height, speed_limit * reference.body_height / reference.clip.fps)


def step_frames(reference: Reference, ratio: float = STEP_RATIO, floor: float = STEP_FLOOR,
                speed_limit: float = SPEED_LIMIT) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Frames ``f`` where the motion jumps between ``f`` and ``f + 1``, and how far.

    Parameters
    ----------
    reference : Reference
        The original and its world positions.
    ratio : float
        How many times the neighbouring steps a jump is.
    floor : float
        Smallest jump, as a fraction of body height.
    speed_limit : float
        Body heights per second beyond which any frame step is a jump.

    Returns
    -------
    frames : ndarray of int, shape (S,)
        Increasing.
    size : ndarray, shape (S,)
        The largest joint move of each step, scene units.
    """
    P = reference.positions
    F = P.shape[0]
    if F < 3:
        return np.zeros(0, np.int64), np.zeros(0)
    height = reference.body_height
    tiny = 1e-6 * height  # a still neighbourhood: any clear move out of it is a jump
    fast = speed_limit * height / reference.clip.fps
    found: list[NDArray[np.int64]] = [np.zeros(0, np.int64)]
    sizes: list[NDArray[np.float64]] = [np.zeros(0)]
    # Both tests need a move above min(floor * height, fast): on squared distances, with a margin that
    # keeps every such move, that rules out nearly every frame step before a square root is taken, and
    # the full test runs on the few steps left (the same numbers: position_errors' sums, then sqrt).
    least = smallest_step(reference, floor, speed_limit)
    screen = (least * (1.0 - 1e-6)) ** 2 if least > 0 else -np.inf
    # Blocks of frame steps, each with one step of context either side: every test is per step and joint.
    for lo in range(0, F - 1, _CHUNK):
        hi = min(F - 1, lo + _CHUNK)  # steps lo .. hi-1 (step f: frame f -> f + 1)
        a, b = max(0, lo - 1), min(F - 1, hi + 1)
        m = b - a
        # Each joint's squared move per frame (m, J) over steps a .. b-1, summed as position_errors does.
        d = P[a + 1:b + 1] - P[a:b]
        sq = d[..., 0] * d[..., 0]
        sq += d[..., 1] * d[..., 1]
        sq += d[..., 2] * d[..., 2]
        r = np.flatnonzero((sq[lo - a:hi - a] > screen).any(axis=1)) + (lo - a)  # candidate steps, block rows
        if r.size == 0:
            continue
        # Neighbouring steps; at the clip's ends the one neighbour there is (inside, those are context steps).
        prev = np.where(r > 0, r - 1, 1)
        nxt = np.where(r < m - 1, r + 1, m - 2)
        step = np.sqrt(sq[r])
        around = np.maximum(np.sqrt(sq[prev]), np.sqrt(sq[nxt]))
        jump = (step > ratio * np.maximum(around, tiny)) & (step > floor * height)
        jump |= step > fast
        hit = jump.any(axis=1)
        found.append(r[hit].astype(np.int64) + a)
        sizes.append(step[hit].max(axis=1) if hit.any() else np.zeros(0))
    return np.concatenate(found), np.concatenate(sizes)


def step_keys(reference: Reference, *, most: int | None = None, bound: float = 0.0, ratio: float = STEP_RATIO,
              floor: float = STEP_FLOOR, speed_limit: float = SPEED_LIMIT) -> NDArray[np.int64]:
    """Both sides of every step that moves the figure, shape (K,), increasing and unique.

    A single step ``f`` gives keys ``f`` and ``f + 1``; a run of consecutive steps
    ``f0 .. f1`` (a blend out of a T-pose over a few frames) gives its two ends,
    ``f0`` and ``f1 + 1``, between which playback interpolates as the source blends.

    A run's size is how far it moves a joint, start to end (the largest over the joints of
    ``|P[f1 + 1] - P[f0]|``): left to interpolation between distant keys, that is about the
    error it leaves. Runs smaller than the smallest single step :func:`step_frames` finds
    (:func:`smallest_step`) are left out: a one-frame spike out and back moves nothing, and its
    two ends as keys would not reproduce the spike frame between them either.

    Parameters
    ----------
    reference : Reference
    most : int, optional
        Keep only the largest runs whose keys fit in this many.
    bound : float
        Leave out runs smaller than this too, scene units: a tolerance or error cap in force
        holds what they leave (it adds keys where interpolating the original poses across one
        goes past it), so two keys each would buy error the bound allows.
    ratio, floor, speed_limit : float
        As for :func:`step_frames`.
    """
    f, _ = step_frames(reference, ratio, floor, speed_limit)
    if f.size == 0:
        return f
    new_run = np.r_[True, np.diff(f) > 1]
    starts = f[new_run]
    ends = f[np.r_[new_run[1:], True]] + 1
    moved = reference.positions[ends] - reference.positions[starts]  # (R, J, 3)
    size = np.sqrt(np.einsum("rjk,rjk->rj", moved, moved).max(axis=1))
    keep = size >= max(bound, smallest_step(reference, floor, speed_limit))
    starts, ends, size = starts[keep], ends[keep], size[keep]
    if most is not None and 2 * starts.size > most:
        keep = np.sort(np.argsort(-size, kind="stable")[: max(0, most) // 2])
        starts, ends = starts[keep], ends[keep]
    return np.union1d(starts, ends)
