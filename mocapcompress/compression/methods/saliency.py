"""The seed method: key frames by curve saliency (Bulut & Capin, CASA 2007).

Steps, as ``DESIGN.md`` section 5 reads the paper (``docs/algorithm.md``
explains each choice):

1. motion curves (:mod:`.curves`): Euler angles per joint in its own order,
   unwrapped, plus the root translation; constant curves dropped;
2. saliency per curve ``S = |G(x, s) - G(x, 2s)|`` with ``G`` a Gaussian
   average centred on each frame, ``s = sigma * fps`` frames;
3. candidates: frames where ``S`` is above that curve's mean saliency;
4. each maximal run of consecutive candidates keeps one frame: a local
   extremum of the curve inside the run (the most salient one if there are
   several), else the run's most salient frame;
5. the union over curves, plus the first and last frame;
6. keys closer than ``min_gap``: the most important one (saliency relative to
   its curve's mean) wins, greedily, most important first;
7. key values are the original poses (the host does this).

Everything is vectorised over frames and curves: the curves come in blocks
of a few joints sized to stay in cache; per block, two Gaussian filters and
one pass of run detection on the flattened candidate mask; then a few
rounds of windowed maxima for step 6. No Python loop runs over frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypedDict

import numpy as np
from numpy.typing import NDArray

from mocapcompress.compression.curves import DEFAULT_ORDER, MotionCurves, curve_blocks
from mocapcompress.compression.filters import gaussian_filters1d, maximum_filter1d
from mocapcompress.host.hookspecs import Compressor, Option, hookimpl
from mocapcompress.model import Clip
from mocapcompress.threads import map_ahead

__all__ = [
    "SaliencyResult", "saliency_analysis", "saliency_keys", "saliency_rank", "curve_saliency", "DEFAULTS", "OPTIONS",
]

class SaliencyDefaults(TypedDict):
    """The method's parameters (typed, so defaults taken from here keep their types)."""

    sigma: float
    min_gap: float
    root_translation: bool
    euler_order: str
    smooth_extrema: bool


# Calibrated on the CMU clips of ../shared/data/bvh (docs/algorithm.md, "Calibration").
DEFAULTS: SaliencyDefaults = {"sigma": 0.05, "min_gap": 0.175, "root_translation": True, "euler_order": DEFAULT_ORDER,
            "smooth_extrema": True}


@dataclass(frozen=True)
class SaliencyResult:
    """What the method found, for :func:`saliency_keys` and :func:`saliency_rank`.

    Attributes
    ----------
    keys : ndarray of int, shape (K,)
        Final key frames, strictly increasing, first and last included.
    candidates : ndarray of int, shape (N,)
        One frame per run, over all curves (step 4), before the gap rule.
    importance : ndarray of float, shape (F,)
        Per frame, the largest ``S / mean(S)`` over the curves that nominated
        it in step 4; 0 for frames no curve nominated.
    """

    keys: NDArray[np.int64]
    candidates: NDArray[np.int64]
    importance: NDArray[np.float64]


#: Longest sigma or min_gap accepted, seconds: beyond it a clip is one blur, and kernels grow without bound.
MAX_SCALE_SECONDS = 3600.0


def check_scales(sigma: float, min_gap: float) -> None:
    """Raise ValueError unless ``0 < sigma`` and ``0 <= min_gap``, both finite and at most an hour."""
    if not (math.isfinite(sigma) and 0 < sigma <= MAX_SCALE_SECONDS):
        raise ValueError(f"sigma must be a positive number of seconds up to {MAX_SCALE_SECONDS:g}, got {sigma}")
    if not (math.isfinite(min_gap) and 0 <= min_gap <= MAX_SCALE_SECONDS):
        raise ValueError(f"min_gap must be a number of seconds from 0 to {MAX_SCALE_SECONDS:g}, got {min_gap}")


def curve_saliency(values: NDArray[np.float64], sigma_frames: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``|G(x, s) - G(x, 2s)|`` for every curve at once.

    Parameters
    ----------
    values : ndarray, shape (C, F)
        One curve per row (rows are contiguous, so the filters run along memory).
    sigma_frames : float
        ``s`` in frames; ``mode="nearest"`` repeats the end values so a clip's
        ends are not mistaken for motion.

    Returns
    -------
    saliency : ndarray, shape (C, F)
    smooth : ndarray, shape (C, F)
        ``G(x, s)``, reused to find the curve's extrema.
    """
    g1, g2 = gaussian_filters1d(values, (sigma_frames, 2.0 * sigma_frames))  # one pass, the pair sums shared
    # |g1 - g2| in g2's memory: a long clip's block is megabytes, each new one fresh pages to fault in.
    saliency = np.subtract(g1, g2, out=g2)
    return np.abs(saliency, out=saliency), g1


def _extrema(x: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Frames where each curve ``(C, F)`` has a local maximum or minimum (ends excluded)."""
    d = np.diff(x, axis=-1)
    ext = np.zeros(x.shape, bool)
    before, after = d[:, :-1], d[:, 1:]
    ext[:, 1:-1] = ((before > 0) & (after <= 0)) | ((before < 0) & (after >= 0))
    return ext


def _run_representatives(
    candidate: NDArray[np.bool_], score: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The best-scoring frame of every run of consecutive candidates, per curve.

    Parameters
    ----------
    candidate : ndarray of bool, shape (C, F)
    score : ndarray, shape (C, F)

    Returns
    -------
    frames, curves : ndarray of int, shape (R,)
        One entry per run; ties go to the run's earliest frame.
    """
    C, F = candidate.shape
    # A False column after each curve, so no run crosses curves.
    mask = np.zeros((C, F + 1), bool)
    mask[:, :F] = candidate
    flat = mask.ravel()
    edges = np.diff(flat.astype(np.int8), prepend=np.int8(0))
    starts = np.flatnonzero(edges == 1)
    if starts.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    ends = np.flatnonzero(edges == -1)  # exclusive; always exists thanks to the padding
    inside = np.flatnonzero(flat)  # run members in order; runs are contiguous in it
    lengths = ends - starts
    run_of = np.repeat(np.arange(starts.size), lengths)
    # Member i of the padded (C, F + 1) grid is score's element i - row(i): no padded copy of the scores.
    member_score = np.ravel(score)[inside - inside // (F + 1)]
    run_max = np.maximum.reduceat(member_score, np.r_[0, np.cumsum(lengths)[:-1]])
    at_max = member_score == run_max[run_of]
    hits, hit_run = inside[at_max], run_of[at_max]
    best = hits[np.r_[True, hit_run[1:] != hit_run[:-1]]]  # the first maximum of each run
    return (best % (F + 1)).astype(np.int64), (best // (F + 1)).astype(np.int64)


def _suppress_close(
    keys: NDArray[np.int64], priority: NDArray[np.float64], gap: int, F: int, fixed: NDArray[np.int64] | None = None
) -> NDArray[np.int64]:
    """Greedy non-maximum suppression: keys within ``gap - 1`` frames of a more important kept key go.

    Equivalent to visiting keys from most to least important and keeping a
    key unless a kept one lies closer than ``gap`` frames, but done in rounds
    of windowed maxima: a key that outranks every still-undecided key within
    its window is kept, and the undecided keys in its window are dropped.
    ``fixed`` keys (the clip's ends) are kept whatever their neighbours.
    """
    fixed = np.zeros(0, np.int64) if fixed is None else np.asarray(fixed, np.int64)
    if gap <= 1 or keys.size <= 1:
        return np.union1d(keys, fixed)
    size = 2 * gap - 1
    kept = np.zeros(F, bool)
    kept[fixed] = True
    undecided = np.zeros(F, bool)
    undecided[keys] = True
    undecided &= ~(maximum_filter1d(kept.astype(np.uint8), size) > 0)
    # Unique ranks 1..K (stable: equal priority goes to the earlier frame).
    order = np.lexsort((-keys, priority[keys]))
    rank = np.zeros(F, np.float64)
    rank[keys[order]] = np.arange(1, keys.size + 1)
    while undecided.any():
        live = np.where(undecided, rank, 0.0)
        win = maximum_filter1d(live, size)
        winners = undecided & (live == win)
        kept |= winners
        blocked = maximum_filter1d(winners.astype(np.uint8), size) > 0
        undecided &= ~blocked
    return np.flatnonzero(kept).astype(np.int64)


def _block_candidates(
    curves: NDArray[np.float64], sigma_frames: float, smooth_extrema: bool
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Steps 2-4 on a block of curves ``(C, F)``: one frame per run, with its relative saliency."""
    S, smooth = curve_saliency(curves, sigma_frames)
    mean = S.mean(axis=1)
    # A curve with (numerically) zero saliency everywhere is a straight line: nothing stands out.
    # max |x| as max(max x, -min x): the same number, without an |x| copy of the block.
    live = mean > 1e-12 * (1.0 + np.maximum(curves.max(axis=1), -curves.min(axis=1)))
    if not live.all():
        S, curves, smooth, mean = S[live], curves[live], smooth[live], mean[live]
    if S.shape[0] == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    # The block's (C, F) steps below reuse their operands' memory (S is this function's own array):
    # every new array of a long clip's block is megabytes of fresh pages.
    rel = np.divide(S, mean[:, None], out=S)
    ext = _extrema(smooth if smooth_extrema else curves)
    # Extrema first, then saliency: rel/(1+rel) < 1 keeps the two tiers apart.
    score = np.add(1.0, rel, out=smooth)  # smooth is done with (_extrema above was its last use)
    np.divide(rel, score, out=score)
    np.add(ext, score, out=score)
    frames, cols = _run_representatives(rel > 1.0, score)
    return frames, rel[cols, frames]


def saliency_analysis(
    clip: Clip,
    sigma: float = DEFAULTS["sigma"],
    min_gap: float = DEFAULTS["min_gap"],
    root_translation: bool = DEFAULTS["root_translation"],
    euler_order: str = DEFAULTS["euler_order"],
    smooth_extrema: bool = DEFAULTS["smooth_extrema"],
) -> SaliencyResult:
    """Run steps 1-6 and return the keys with the per-frame importance.

    Parameters
    ----------
    clip : Clip
    sigma : float
        Gaussian scale in seconds (``2 * sigma`` for the coarse average).
    min_gap : float
        Minimum seconds between keys; closer keys compete by importance.
    root_translation : bool
        Whether the root translation curves count.
    euler_order : str
        Euler order for joints without rotation channels in the source.
    smooth_extrema : bool
        Look for each run's extremum on the curve smoothed at ``sigma`` (True)
        or on the raw curve, whose capture noise has an extremum almost
        everywhere (False).
    """
    check_scales(sigma, min_gap)
    F = clip.num_frames
    ends = np.unique(np.array([0, F - 1], np.int64))
    importance = np.zeros(F)
    if F <= 2:
        return SaliencyResult(ends, ends, importance)
    # The union of every curve's frames as a mask over the timeline: np.unique of their concatenation
    # sorted millions of entries on a long clip (0.1 s at 200,000 frames) for the same increasing frames.
    found = np.zeros(F, bool)
    found[ends] = True
    # Blocks are independent and their results are merged by maximum and union (the same in any
    # order): the next blocks' filters run on the second core while this one's are merged.
    def candidates_of(block: MotionCurves) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        return _block_candidates(block.values, sigma * clip.fps, smooth_extrema)

    for frames, strength in map_ahead(candidates_of, curve_blocks(clip, euler_order, root_translation)):
        np.maximum.at(importance, frames, strength)
        found[frames] = True
    candidates = np.flatnonzero(found).astype(np.int64)
    gap = int(round(min_gap * clip.fps))
    keys = _suppress_close(candidates, importance, gap, F, fixed=ends)
    return SaliencyResult(keys, candidates, importance)


def saliency_keys(clip: Clip, **options: object) -> NDArray[np.int64]:
    """The saliency method's own key frames, shape (K,); see :func:`saliency_analysis`."""
    return saliency_analysis(clip, **options).keys  # type: ignore[arg-type]


def saliency_rank(clip: Clip, **options: object) -> NDArray[np.float64]:
    """Priority per frame for exact budgets, shape (F,).

    The method's own keys rank by importance (the ends first); every other
    frame is ``-inf``, so a budget larger than the method's own key count is
    filled by the host's error-driven insertion rather than by frames the gap
    rule rejected next to existing keys.
    """
    res = saliency_analysis(clip, **options)  # type: ignore[arg-type]
    rank = np.full(clip.num_frames, -np.inf)
    rank[res.keys] = res.importance[res.keys]
    rank[[0, clip.num_frames - 1]] = np.inf
    return rank


#: The method's options, shared with ``saliency-local`` (:mod:`.saliency_local`).
OPTIONS = {
    "sigma": Option(float, DEFAULTS["sigma"], "Gaussian scale in seconds (the coarse one is 2 sigma)"),
    "min_gap": Option(float, DEFAULTS["min_gap"], "minimum seconds between keys; closer keys compete by importance"),
    "root_translation": Option(bool, DEFAULTS["root_translation"], "count the root translation curves"),
    "euler_order": Option(str, DEFAULTS["euler_order"], "Euler order for joints the source gives no channels for"),
    "smooth_extrema": Option(bool, DEFAULTS["smooth_extrema"],
                             "find run extrema on the curve smoothed at sigma (false: the raw curve)"),
}


@hookimpl
def mocap_compressors() -> list[Compressor]:
    return [Compressor(
        name="saliency",
        select=saliency_keys,
        rank=saliency_rank,
        options=OPTIONS,
        description="curve saliency key frames (Bulut & Capin 2007), the default",
    )]
