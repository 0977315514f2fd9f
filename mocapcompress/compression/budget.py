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

import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import OptionError
from mocapcompress.host.hookspecs import Compressor
from mocapcompress.model import Clip
from mocapcompress.compression.methods.decimate import decimate_positions
from mocapcompress.compression.posecurve import world_positions_chunked

__all__ = ["budget_count", "parse_tolerance", "select_keys", "refine_to_tolerance", "fill_to_count"]

_TOL = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(mm|cm|m|%|units?)?\s*$")
_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
_CHUNK = 4096  # frames per interpolation + forward-kinematics block


def budget_count(ratio: float, num_frames: int) -> int:
    """Keys for a ratio: ``max(2, round(ratio * F))``, never more than F."""
    if not 0.0 < ratio <= 1.0:
        raise OptionError(f"ratio must be in (0, 1], got {ratio}")
    return min(num_frames, max(2, round(ratio * num_frames)))


def parse_tolerance(value: Any, clip: Clip, truth: NDArray[np.float64] | None = None, what: str = "tolerance") -> float:
    """A tolerance in scene units from ``1cm``, ``5mm``, ``0.02m``, ``0.5%`` (of body height) or a number.

    Raises
    ------
    OptionError
        For text that is not a tolerance, or a metric unit on a clip whose
        unit is unknown.
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number, unit = float(value), None
    else:
        m = _TOL.match(str(value))
        if not m:
            raise OptionError(f"{what} {value!r} must look like 1cm, 5mm, 0.5% or a number of scene units")
        number, unit = float(m.group(1)), m.group(2)
    if not np.isfinite(number) or number < 0:
        raise OptionError(f"{what} must be a non-negative number, got {value!r}")
    if unit == "%":
        return number / 100.0 * kinematics.body_height(clip, truth)
    if unit in _METRES:
        metres_per_unit = clip.metadata.get("unit")
        if not metres_per_unit:
            raise OptionError(
                f"{what} {value!r} is in {unit} but the clip's unit is unknown; "
                f"give it in % of body height or in scene units"
            )
        return number * _METRES[unit] / float(metres_per_unit)
    return number


class _Segments:
    """Reconstruction error of the segments between keys, evaluated in batches.

    ``evaluate(a, b)`` takes arrays of key pairs and returns, per pair, the
    largest world joint error of the frames strictly between them and the
    frame where it occurs, in one vectorised pass over all their frames.
    """

    def __init__(self, clip: Clip, truth: NDArray[np.float64]) -> None:
        self.clip = clip
        self.truth = truth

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
        c = self.clip
        e = np.empty(frames.size)
        # Interpolate and run forward kinematics a few thousand frames at a time (cache-sized).
        for s0 in range(0, frames.size, _CHUNK):
            s1 = min(frames.size, s0 + _CHUNK)
            l, h, tt = lo[s0:s1], hi[s0:s1], t[s0:s1]
            rots = rot.slerp(c.rotations[l], c.rotations[h], tt[:, None])
            tr = c.translations[l] + (c.translations[h] - c.translations[l]) * tt[:, None, None]
            sc = None
            if c.scales is not None:
                sc = c.scales[l] + (c.scales[h] - c.scales[l]) * tt[:, None, None]
            recon = Clip(c.skeleton, c.fps, rots, tr, sc)
            diff = kinematics.world_positions(recon) - self.truth[frames[s0:s1]]
            e[s0:s1] = np.sqrt(np.einsum("fjc,fjc->fj", diff, diff).max(axis=1))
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


def refine_to_tolerance(
    clip: Clip, keys: NDArray[np.int64], tolerance: float, truth: NDArray[np.float64] | None = None
) -> NDArray[np.int64]:
    """Insert worst-error frames until every frame's max joint error is at most ``tolerance``.

    Each segment is refined on its own (inserting into one never changes
    another's error), so splitting every failing segment at its worst frame,
    round after round, gives exactly the keys of one-at-a-time greedy
    insertion, with one vectorised evaluation per round of only the new
    segments.
    """
    truth = world_positions_chunked(clip) if truth is None else truth
    segs = _Segments(clip, truth)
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


def fill_to_count(
    clip: Clip, keys: NDArray[np.int64], count: int, truth: NDArray[np.float64] | None = None
) -> NDArray[np.int64]:
    """Insert worst-error frames until there are exactly ``count`` keys.

    Batched greedy: each round splits the segments of largest error, at most
    one insertion per segment and no more than still needed, so the worst
    segments are always split first. Segment errors are cached; only the two
    halves of a split are re-evaluated.
    """
    truth = world_positions_chunked(clip) if truth is None else truth
    segs = _Segments(clip, truth)
    keys = np.unique(np.asarray(keys, np.int64))
    count = min(count, clip.num_frames)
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


def _own_keys(clip: Clip, comp: Compressor, opts: dict[str, Any]) -> NDArray[np.int64]:
    return np.asarray(comp.select(clip, **opts), dtype=np.int64)


def select_keys(
    clip: Clip,
    comp: Compressor,
    opts: dict[str, Any],
    *,
    num_keys: int | None = None,
    tolerance: Any = None,
) -> NDArray[np.int64]:
    """The keys of ``comp`` on ``clip``, under an optional budget or error bound.

    Parameters
    ----------
    clip : Clip
    comp : Compressor
    opts : dict
        The compressor's resolved options (a ``num_keys`` entry, if it declares
        one, is overwritten by the budget).
    num_keys : int, optional
        Exact key count.
    tolerance : str or float, optional
        Error bound, see :func:`parse_tolerance`.

    Returns
    -------
    ndarray of int, shape (K,)
    """
    F = clip.num_frames
    if num_keys is None and tolerance is None:
        return _own_keys(clip, comp, opts)
    if tolerance is not None:
        truth = world_positions_chunked(clip)
        bound = parse_tolerance(tolerance, clip, truth)
        base = _own_keys(clip, comp, opts)
        return refine_to_tolerance(clip, base, bound, truth)
    count = min(F, max(min(2, F), int(num_keys)))  # type: ignore[arg-type]
    if "num_keys" in comp.options:
        keys = np.asarray(comp.select(clip, **{**opts, "num_keys": count}), np.int64)
        if keys.size == count:
            return keys
    elif comp.rank is not None:
        rank = np.asarray(comp.rank(clip, **opts), dtype=np.float64)
        if rank.shape != (F,):
            raise OptionError(f"compressor {comp.name!r}: rank must have shape ({F},), got {rank.shape}")
        rank = rank.copy()
        rank[[0, F - 1]] = np.inf
        finite = np.flatnonzero(rank > -np.inf)
        # Highest rank first; ties go to the earlier frame.
        best = finite[np.lexsort((finite, -rank[finite]))][:count]
        keys = np.sort(best)
    else:
        keys = _own_keys(clip, comp, opts)
    if keys.size > count:
        keys = decimate_positions(world_positions_chunked(clip), start=keys, num_keys=count)
    if keys.size < count:
        keys = fill_to_count(clip, keys, count)
    return keys
