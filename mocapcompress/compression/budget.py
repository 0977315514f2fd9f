"""Host-level modes on top of any compressor: exact key budgets and error bounds.

- ``num_keys`` / ``ratio``: exactly ``max(2, round(ratio * F))`` keys. A
  compressor that declares a ``num_keys`` option hits the count itself; one
  with a ``rank`` gives its top-ranked frames (finite ranks only), topped up by
  error-driven insertion; any other has its own keys topped up the same way,
  or thinned by decimation when it returned too many.
- ``tolerance``: start from the compressor's own keys and insert, segment by
  segment, the frame of largest reconstruction error until no frame of the
  clip has a world joint error above the bound.

Errors here are the real ones: local rotations slerped and translations
lerped between keys (:meth:`KeyframedClip.sample`), then forward kinematics,
compared with the original world positions, end sites included.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.compression.discontinuities import step_keys
from mocapcompress.compression.methods.decimate import decimate_positions
from mocapcompress.compression.settings import budget_count
from mocapcompress.compression.stage import Work
from mocapcompress.errors import OptionError
from mocapcompress.metrics import Reference, position_errors
from mocapcompress.threads import map_ahead

__all__ = ["select_under_budget", "budget_count", "refine_to_tolerance", "fill_to_count"]

_CHUNK = 4096  # frames per interpolation + forward-kinematics block
_ROWS_CHUNK = 8192  # frames per block of the component-major path: a joint's rows are tens of kB


class _Segments:
    """Reconstruction error of the segments between keys, evaluated in batches.

    ``evaluate(a, b)`` takes arrays of key pairs and returns, per pair, the
    largest world joint error of the frames strictly between them and the
    frame where it occurs, in one vectorised pass over all their frames.
    """

    def __init__(self, reference: Reference) -> None:
        self.clip = reference.clip
        self.truth = reference.positions

    def evaluate(self, a: NDArray[np.int64], b: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        n = b - a - 1
        err = np.zeros(a.size)
        at = a.copy()
        has = n > 0
        if not has.any():
            return err, at
        a1, b1, n1 = a[has], b[has], n[has]
        seg = np.repeat(np.arange(a1.size), n1)
        offsets = np.cumsum(n1) - n1
        frames = a1[seg] + 1 + (np.arange(seg.size) - offsets[seg])
        lo, hi = a1[seg], b1[seg]
        t = (frames - lo) / (hi - lo)
        if self.clip.scales is None:
            e = self._worst_unscaled(a1, b1, seg, frames, t)
        else:
            slerp = rot.SegmentSlerp(self.clip.rotations[a1], self.clip.rotations[b1])
            e = self._worst_scaled(seg, frames, lo, hi, t, slerp)
        seg_max = np.maximum.reduceat(e, offsets)
        hits = np.flatnonzero(e == seg_max[seg])
        # Segments are contiguous and in frame order: the first hit of each is its earliest worst frame.
        hit_seg = seg[hits]
        first = np.r_[True, hit_seg[1:] != hit_seg[:-1]]
        err[has] = seg_max
        at_has = np.empty(a1.size, np.int64)
        at_has[hit_seg[first]] = frames[hits[first]]
        at[has] = at_has
        return err, at

    def _worst_scaled(self, seg: NDArray[np.int64], frames: NDArray[np.int64], lo: NDArray[np.int64],
                      hi: NDArray[np.int64], t: NDArray[np.float64], slerp: rot.SegmentSlerp) -> NDArray[np.float64]:
        """The largest joint error at each of ``frames`` ``(N,)`` (segment ``seg``, keys ``lo``/``hi``, parameter
        ``t``) of a clip with scales: interpolated, then forward kinematics with matrices."""
        c = self.clip
        assert c.scales is not None
        e = np.empty(frames.size)
        # Interpolate and run forward kinematics a few thousand frames at a time (cache-sized).
        for s0 in range(0, frames.size, _CHUNK):
            s1 = min(frames.size, s0 + _CHUNK)
            k0, k1, tt = lo[s0:s1], hi[s0:s1], t[s0:s1]
            rots = slerp.at(seg[s0:s1], tt)
            tr = c.translations[k0] + (c.translations[k1] - c.translations[k0]) * tt[:, None, None]
            sc = c.scales[k0] + (c.scales[k1] - c.scales[k0]) * tt[:, None, None]
            recon = kinematics.pose_positions(c.skeleton, rots, tr, sc, chunk=None)
            e[s0:s1] = position_errors(recon, self.truth[frames[s0:s1]]).max(axis=1)
        return e

    def _worst_unscaled(self, a1: NDArray[np.int64], b1: NDArray[np.int64], seg: NDArray[np.int64],
                        frames: NDArray[np.int64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The largest joint error at each of ``frames`` ``(N,)`` (segment ``seg`` of keys ``a1``/``b1``,
        parameter ``t``) of an unscaled clip.

        Component-major from end to end (:func:`~mocapcompress.kinematics.forward_rows`): each joint's
        slerp is made as the forward kinematics asks for it (:class:`~mocapcompress.rotations.JointSlerp`),
        joints without children need none, and translations that are one value at every key (a BVH's
        offsets) are not interpolated: ``v + (v - v) t`` is ``v + 0.0`` for finite ``v``. The errors are
        :func:`~mocapcompress.metrics.position_errors`' sums, element by element, and the largest over
        the joints is taken before the square root (monotonic, so the same number).
        """
        c = self.clip
        parents = c.skeleton.parents
        J = parents.size
        slerp = rot.JointSlerp(c.rotations[a1], c.rotations[b1])
        # Only the translations that change between keys are gathered per segment (no (J, 3, S) copies).
        first = c.translations[a1[0]]  # (J, 3)
        still = np.isfinite(first).all(axis=1)
        for keys in (a1, b1):
            for lo in range(0, keys.size, _CHUNK):  # blocks: no full-size temporary
                block = c.translations[keys[lo:lo + _CHUNK]].reshape(-1, J * 3)
                still &= (block == first.reshape(-1)).all(axis=0).reshape(J, 3).all(axis=1)
        fixed = (first + 0.0)[:, :, None]  # (J, 3, 1)
        moving = np.flatnonzero(~still)
        ta = np.zeros((J, 3, 0))
        tb = ta
        if moving.size:
            ta = np.ascontiguousarray(c.translations[np.ix_(a1, moving)].transpose(1, 2, 0))  # (moving, 3, S)
            tb = np.ascontiguousarray(c.translations[np.ix_(b1, moving)].transpose(1, 2, 0))
        row_of = np.full(J, -1)
        row_of[moving] = np.arange(moving.size)
        e = np.empty(frames.size)

        def frames_from(s0: int) -> None:
            """``e`` of the frames ``s0 .. s0 + _ROWS_CHUNK`` (blocks write apart: two may run at once)."""
            s1 = min(frames.size, s0 + _ROWS_CHUNK)
            sg, tt = seg[s0:s1], t[s0:s1]
            uu = 1.0 - tt

            def rotation_of(j: int) -> NDArray[np.float64]:
                return slerp.rows(j, sg, tt, uu)

            def translation_of(j: int) -> NDArray[np.float64]:
                if still[j]:
                    return fixed[j]
                v0 = np.take(ta[row_of[j]], sg, axis=1)
                v1 = np.take(tb[row_of[j]], sg, axis=1)
                v1 -= v0
                v1 *= tt
                v1 += v0
                return v1

            _, world = kinematics.forward_rows(parents, rotation_of, translation_of, s1 - s0, leaf_rotations=False)
            truth = self.truth[frames[s0:s1]]  # (n, J, 3)
            d = np.empty((J, s1 - s0))
            sq = np.empty((J, s1 - s0))
            for k in range(3):
                np.subtract(world[:, k], truth[:, :, k].T, out=d)
                if k == 0:
                    np.multiply(d, d, out=sq)
                else:
                    d *= d
                    sq += d
            np.sqrt(sq.max(axis=0), out=e[s0:s1])

        for _ in map_ahead(frames_from, range(0, frames.size, _ROWS_CHUNK)):
            pass
        return e


def refine_to_tolerance(reference: Reference, keys: NDArray[np.int64], tolerance: float) -> NDArray[np.int64]:
    """Insert worst-error frames until every frame's max joint error is at most ``tolerance``.

    Each segment is refined on its own (inserting into one never changes
    another's error), so splitting every failing segment at its worst frame,
    round after round, gives exactly the keys of one-at-a-time greedy
    insertion, with one vectorised evaluation per round of only the new
    segments. ``tolerance`` is in scene units.
    """
    segs = _Segments(reference)
    keys = np.asarray(keys, np.int64)
    done: list[NDArray[np.int64]] = [keys]
    a, b = keys[:-1], keys[1:]
    # A hair under the bound, so float noise between this evaluation and
    # KeyframedClip.sample() can never leave a frame just above it.
    limit = tolerance * (1.0 - 1e-9)
    while a.size:
        err, at = segs.evaluate(a, b)
        bad = err > limit
        if not bad.any():
            break
        new = at[bad]
        done.append(new)
        a = np.concatenate([a[bad], new])
        b = np.concatenate([new, b[bad]])
    return np.unique(np.concatenate(done))


def fill_to_count(reference: Reference, keys: NDArray[np.int64], count: int) -> NDArray[np.int64]:
    """Insert worst-error frames until there are exactly ``count`` keys.

    Batched greedy: each round splits the segments of largest error, at most
    one insertion per segment and no more than still needed, so the worst
    segments are always split first. Segment errors are cached; only the two
    halves of a split are re-evaluated.
    """
    segs = _Segments(reference)
    keys = np.unique(np.asarray(keys, np.int64))
    count = min(count, reference.clip.num_frames)
    a, b = keys[:-1], keys[1:]
    err, at = segs.evaluate(a, b)
    while keys.size < count:
        need = count - keys.size
        splittable = np.flatnonzero(b - a > 1)
        # Worst first; ties go to the earlier segment (stable sort on -err).
        order = splittable[np.argsort(-err[splittable], kind="stable")][:need]
        new = at[order]
        keys = np.unique(np.concatenate([keys, new]))
        na = np.concatenate([a[order], new])
        nb = np.concatenate([new, b[order]])
        ne, nat = segs.evaluate(na, nb)
        rest = np.ones(a.size, bool)
        rest[order] = False
        a = np.concatenate([a[rest], na])
        b = np.concatenate([b[rest], nb])
        err = np.concatenate([err[rest], ne])
        at = np.concatenate([at[rest], nat])
        srt = np.argsort(a, kind="stable")
        a, b, err, at = a[srt], b[srt], err[srt], at[srt]
    return keys


def select_under_budget(work: Work, keys: NDArray[np.int64]) -> NDArray[np.int64]:
    """First stage: the compressor's keys under the budget the settings give (``keys`` is ignored).

    With ``steps=true`` (the default) both sides of every step in the source that moves the
    figure (:func:`~mocapcompress.compression.discontinuities.step_keys`) are keys too, and a key
    budget counts them (a quarter of the budget at most, the largest steps first).
    Without a budget, the ``error_cap`` (default 15% of body height) is a loose tolerance
    that adds keys only where the method's own keys leave a joint that far off. For linear
    values the cap, or a ``tolerance``, also holds the steps that move a joint less than itself,
    which are not keyed (two keys each for error the bound allows); cubic values keep them,
    as a cubic curve across an unkeyed step overshoots the bound. A key-count
    budget is spread: no gap between keys is longer than twice the average gap or the longest
    gap of the compressor's own keys, whichever is longer.

    Returns
    -------
    ndarray of int, shape (K,)
        Strictly increasing, first and last frame included.

    Raises
    ------
    OptionError
        For a compressor whose keys are not strictly increasing from 0 to F - 1, or
        whose ``rank`` has the wrong shape.
    """
    clip, settings = work.clip, work.settings
    F = clip.num_frames
    count = settings.key_count(F)
    bound = work.bound_in_force
    steps = np.zeros(0, np.int64)
    if settings.steps and F > 4:  # a jump needs neighbouring frame steps to stand out from
        # A budget spends at most a quarter of its keys on steps, on the largest ones. A bound
        # already holds the steps smaller than itself for linear playback (refine_to_tolerance
        # below); a cubic curve across an unkeyed step overshoots past it (05_06: 13.4 -> 15.3% of
        # height with the 15% cap), so cubic values keep every step.
        held = bound if bound is not None and settings.interpolation == "linear" else 0.0
        steps = step_keys(work.reference, most=None if count is None else (count - 2) // 4, bound=held)
    if count is not None:
        return _checked(work, _keys_for_count(work, count, steps))
    base = np.union1d(_checked(work, work.own_keys), steps)
    return _checked(work, base if bound is None else refine_to_tolerance(work.reference, base, bound))


def _checked(work: Work, keys: NDArray[np.int64]) -> NDArray[np.int64]:
    F = work.clip.num_frames
    if keys.ndim != 1 or keys.size == 0 or keys[0] != 0 or keys[-1] != F - 1 or np.any(np.diff(keys) <= 0):
        raise OptionError(
            f"compressor {work.settings.method!r} returned keys that are not strictly increasing from 0 to {F - 1}")
    return keys


def _keys_for_count(work: Work, count: int, steps: NDArray[np.int64]) -> NDArray[np.int64]:
    """Exactly ``count`` keys: ``steps``, then the compressor's own count, its top ranks, or its keys topped
    up or thinned; no gap left wider than the spread rule allows."""
    clip, comp = work.clip, work.compressor
    F = clip.num_frames
    rest = count - steps.size
    rank: NDArray[np.float64] | None = None
    own_gap = 0
    if "num_keys" in comp.options:
        keys = np.union1d(work.method_keys(num_keys=rest), steps)
    elif comp.rank is not None:
        rank = np.asarray(comp.rank(clip, **work.settings.method_options), dtype=np.float64)
        if rank.shape != (F,):
            raise OptionError(f"compressor {comp.name!r}: rank must have shape ({F},), got {rank.shape}")
        rank = rank.copy()
        rank[[0, F - 1]] = np.inf
        own_gap = int(np.diff(np.flatnonzero(rank > -np.inf)).max(initial=0))  # gaps of the method's own keys
        rank[steps] = np.inf  # chosen already
        finite = np.flatnonzero(rank > -np.inf)
        # Highest rank first; ties go to the earlier frame.
        keys = np.sort(finite[np.lexsort((finite, -rank[finite]))][:count])
    else:
        keys = np.union1d(_checked(work, work.own_keys), steps)
        own_gap = int(np.diff(keys).max(initial=0))
    keep = np.union1d(steps, [0, F - 1])
    limit = max(own_gap, 2.0 * (F - 1) / max(1, count - 1))
    for _ in range(16):  # each round protects a key in every gap that is too wide; a few rounds suffice
        keys = _to_count(work, keys, count, keep, rank)
        wide = np.flatnonzero(np.diff(keys) > limit)
        if wide.size == 0 or keep.size + wide.size > count:
            break
        _, worst = _Segments(work.reference).evaluate(keys[wide], keys[wide + 1])
        keep = np.union1d(keep, worst)
        keys = np.union1d(keys, worst)
    return keys


def _to_count(work: Work, keys: NDArray[np.int64], count: int, keep: NDArray[np.int64],
              rank: NDArray[np.float64] | None) -> NDArray[np.int64]:
    """``keys`` thinned (lowest rank first, else by decimation) or topped up (worst error first) to ``count``,
    never dropping ``keep``."""
    if keys.size > count:
        if rank is None:
            keys = decimate_positions(work.reference.positions, start=keys, num_keys=count, keep=keep)
        else:
            priority = rank[keys].copy()
            priority[np.isin(keys, keep)] = np.inf
            order = np.lexsort((keys, -priority))  # highest first, earlier frame on ties
            keys = np.sort(keys[order[:count]])
    if keys.size < count:
        keys = fill_to_count(work.reference, keys, count)
    return keys
