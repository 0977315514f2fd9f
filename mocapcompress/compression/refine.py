"""Error-driven key placement: move keys to where the reconstruction needs them, same budget.

Any compressor's keys can be refined. The objective is the one the project
reports: the mean world joint error over every frame and joint
(:mod:`mocapcompress.metrics`), of the reconstruction actually played back,
i.e. after whatever builds the key values (original poses, :func:`fit_linear`,
:func:`fit_cubic`) and playback with forward kinematics.

Each round swaps ``m`` keys at once: the ``m`` interior keys whose two
neighbouring segments carry the least error are dropped (never two
neighbours in one round), and the ``m`` segments carrying the most error are
split at their worst frame. The swap is kept if the objective went down
and the largest joint error rose no more than ``max_rise`` of the starting
keys' one, nor past ``bound``, and ``m`` doubles; otherwise it is undone and
``m`` halves; a failed single swap is followed by the next-ranked ones, a few
times. It stops there or after ``rounds`` rounds, so the result's mean error
is never worse than the start's, its max within that ceiling, and it has
exactly as many keys. One round is one build, one playback and one
forward-kinematics pass over the clip, all vectorised; there is no loop
over frames.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress.compression.stage import Builder, Work, original_poses
from mocapcompress.metrics import Reference, reconstruction_errors

__all__ = ["refine_keys", "hold_tolerance", "refine_stage", "hold_bound"]

_PATIENCE = 4  # after a failed single swap, the next-ranked swaps tried before stopping


def _segment_worst(e: NDArray[np.float64], keys: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Per segment: summed per-frame error, and its worst frame strictly inside (-1 if none)."""
    F = e.size
    sums = np.add.reduceat(e, keys[:-1])
    seg = np.searchsorted(keys, np.arange(F), side="right") - 1
    inside = np.ones(F, bool)
    inside[keys] = False
    f = np.flatnonzero(inside)
    worst = np.full(keys.size - 1, -1, np.int64)
    if f.size:
        s = np.minimum(seg[f], keys.size - 2)
        order = np.lexsort((-e[f], s))  # by segment, worst first
        first = np.r_[True, s[order][1:] != s[order][:-1]]
        worst[s[order][first]] = f[order][first]
    return sums, worst


def _pick_drops(cost: NDArray[np.float64], m: int) -> NDArray[np.int64]:
    """Up to ``m`` indices of ``cost`` (interior keys), cheapest first, no two adjacent."""
    order = np.argsort(cost, kind="stable")
    taken = np.zeros(cost.size + 2, bool)
    out = []
    for i in order[: 4 * m]:  # loop over at most 4m candidate keys, not frames
        if not (taken[i] or taken[i + 2]):
            out.append(i)
            taken[i + 1] = True
            if len(out) == m:
                break
    return np.asarray(out, np.int64)


#: How far, as a fraction of the start's largest joint error, a swap of the refine stage may raise it.
MAX_RISE = 0.05


def refine_stage(work: Work, keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """Stage: with ``refine=true``, :func:`refine_keys` with the settings' key values.

    A swap may raise the largest joint error by :data:`MAX_RISE` of the start's, never past the
    bound in force (the error cap or the tolerance). With no rise at all, tiny ones blocked
    everything: on 05_06 every swap tried lowered the mean by 2-22% and raised the max, the least
    by 0.08%, so none was kept (``docs/beyond.md``, "Error-driven placement").
    """
    if not work.settings.refine:
        return keys
    return refine_keys(work.reference, keys, work.build, max_rise=MAX_RISE, bound=work.bound_in_force)


def hold_bound(work: Work, keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """Stage: with a ``tolerance`` and fitted or cubic values, add keys until that playback is within it too.

    The budget stage met the bound with the original poses at the keys. Cubic playback
    usually needs far fewer keys, so the compressor's own keys are also grown until they
    are within the bound, and the smaller set wins.
    """
    bound = work.bound
    if bound is None or not work.settings.reshapes_values:
        return keys
    held = hold_tolerance(work.reference, keys, work.build, bound)
    if work.settings.interpolation == "cubic":
        grown = hold_tolerance(work.reference, work.own_keys, work.build, bound)
        held = grown if grown.size < held.size else held
    return held


def refine_keys(
    reference: Reference,
    keys: NDArray[np.int64],
    build: Builder | None = None,
    rounds: int = 40,
    *,
    max_rise: float = 0.0,
    bound: float | None = None,
) -> NDArray[np.int64]:
    """Keys with the same count as ``keys``, a mean world error no higher, and a max at most
    ``1 + max_rise`` times the start's and within ``bound`` (or the start's, if that is past it).

    Parameters
    ----------
    reference : Reference
        The dense original and its world positions.
    keys : ndarray of int, shape (K,)
        Starting keys from any compressor (first and last frame included;
        they are never moved).
    build : callable, optional
        ``build(clip, keys) -> KeyframedClip``: how key values are made
        (default: the original poses).
    rounds : int
        Most swap rounds to try.
    max_rise : float
        How far a swap may raise the largest joint error, as a fraction of the start's.
    bound : float, optional
        Scene units no swap may raise the largest joint error past (unless the start's already
        is: then it may not rise at all).

    Returns
    -------
    ndarray of int, shape (K,)
    """
    clip = reference.clip
    build = build or original_poses
    keys = np.asarray(keys, np.int64)
    if keys.size < 3 or clip.num_frames <= keys.size:
        return keys
    E = reconstruction_errors(build(clip, keys), reference)
    e = E.mean(axis=1)
    best = float(e.mean())
    # Mean error is the objective, but a swap may not push the worst joint error much past the start's
    # (a mean objective happily drops the key a T-pose lead-in needs), nor past the bound.
    start_max = float(E.max())
    ceiling = start_max * (1.0 + max_rise)
    if bound is not None:
        # A hair under the bound, as refine_to_tolerance holds it, against float noise at the check.
        ceiling = max(start_max, min(ceiling, bound * (1.0 - 1e-9)))
    m = max(1, keys.size // 8)
    skip = 0  # single swaps that failed: try the next-ranked pair, a few times
    for _ in range(rounds):
        sums, worst = _segment_worst(e, keys)
        # Cost of dropping interior key i: the error of its two segments (a proxy for the merged one).
        drop_cost = sums[:-1] + sums[1:]
        splittable = np.flatnonzero(worst >= 0)
        m = min(m, splittable.size, keys.size - 2)
        if m <= 0:
            break
        add = worst[splittable[np.argsort(-sums[splittable], kind="stable")[skip : skip + m]]]
        drop = keys[1 + _pick_drops(drop_cost, m + skip)[skip:]]
        if add.size == 0 or drop.size == 0:
            break
        trial = np.union1d(np.setdiff1d(keys, drop), add)
        if trial.size != keys.size:  # an added frame beside a dropped key: keep the count exact
            trial = _match_count(trial, keys.size, drop_cost, keys)
        TE = reconstruction_errors(build(clip, trial), reference)
        te = TE.mean(axis=1)
        score = float(te.mean())
        if score < best and float(TE.max()) <= ceiling:
            keys, e, best = trial, te, score
            m, skip = min(2 * m, max(1, keys.size // 4)), 0
        elif m > 1:
            m //= 2
        elif skip < _PATIENCE:
            skip += 1
        else:
            break
    return keys


def _match_count(trial: NDArray[np.int64], count: int, cost: NDArray[np.float64],
                 old: NDArray[np.int64]) -> NDArray[np.int64]:
    """Trim or pad ``trial`` to ``count`` keys (rare: only when sets overlap)."""
    if trial.size > count:
        interior = trial[1:-1]
        # Drop the ones the old keys ranked cheapest; new keys rank last.
        rank = np.full(interior.size, np.inf)
        pos = np.searchsorted(old[1:-1], interior)
        known = (pos < old.size - 2) & (old[1:-1][np.minimum(pos, old.size - 3)] == interior)
        rank[known] = cost[pos[known]]
        keep = np.sort(np.argsort(rank, kind="stable")[trial.size - count :])
        return np.r_[trial[0], interior[keep], trial[-1]]
    missing = np.setdiff1d(old, trial)[: count - trial.size]
    return np.union1d(trial, missing)


def hold_tolerance(
    reference: Reference,
    keys: NDArray[np.int64],
    build: Builder,
    bound: float,
    max_rounds: int = 64,
) -> NDArray[np.int64]:
    """``keys`` plus the frames needed so that ``build``'s playback stays within ``bound`` everywhere.

    The host's ``tolerance`` mode bounds the error of the *original* poses
    at the keys; fitted values or cubic tangents minimise the squared error
    instead, which can leave a frame above the bound. Each round adds, in
    every segment holding a frame above the bound, its worst frame, and
    rebuilds. With every frame a key any builder here reproduces the clip,
    so this ends; ``max_rounds`` is a safety stop.
    """
    clip = reference.clip
    keys = np.asarray(keys, np.int64)
    limit = bound * (1.0 - 1e-9)  # a hair under, against float noise at the check
    for _ in range(max_rounds):
        e = reconstruction_errors(build(clip, keys), reference).max(axis=1)
        if e.max() <= limit or keys.size >= clip.num_frames:
            break
        _, worst = _segment_worst(np.where(e > limit, e, 0.0), keys)
        seg_max = np.maximum.reduceat(e, keys[:-1])
        new = worst[(seg_max > limit) & (worst >= 0)]
        new = new[e[new] > limit] if new.size else new
        if new.size == 0:
            # The only frames above the bound are keys themselves: add their neighbours.
            bad = np.intersect1d(np.flatnonzero(e > limit), keys)
            new = np.setdiff1d(np.clip(np.r_[bad - 1, bad + 1], 0, clip.num_frames - 1), keys)
            if new.size == 0:
                break
        keys = np.union1d(keys, new)
    return keys
