"""Streaming key selection with bounded latency: :func:`compress_stream`.

Why not the paper method as it stands
-------------------------------------
The seed implementation (:mod:`.saliency`) cannot be streamed exactly with a
latency bound, for three reasons that all come from whole-clip quantities:

1. a frame is a candidate when its saliency exceeds the **mean saliency of
   its curve over the whole clip**: a frame's status can change with any
   later frame, up to the last one;
2. curves whose range over the **whole clip** is tiny are dropped;
3. keys closer than ``min_gap`` are resolved **greedily, most important
   first**: whether a key survives can depend on a chain of ever more
   important candidates, each within ``min_gap`` of the next, of any length.
   A run of consecutive candidates, too, can be arbitrarily long.

So no function of ``sigma`` and ``min_gap`` bounds how long one must wait.

The local variant
-----------------
:func:`local_saliency_keys` (compressor ``saliency-local``) is the same
method with those three quantities made local, and :func:`compress_stream`
produces exactly its keys, frame for frame (bit-identical arithmetic: every
quantity at a frame is computed from the same inputs in the same order
whether the frames came all at once or one at a time):

1. the threshold is the saliency averaged by a Gaussian of ``4 s`` (``s =
   sigma * fps`` frames) instead of the whole-clip mean;
2. no curve is dropped; a candidate needs saliency above ``1e-9`` as well;
3. runs of candidates are cut at a fixed grid of ``gap`` frames (``gap =
   round(min_gap * fps)``) and each piece keeps its best frame (extremum of
   the smoothed curve first, as the paper method); a kept candidate must
   outrank every other candidate within ``gap - 1`` frames (ties go to the
   earlier frame), and the clip's ends outrank everything.

Latency bound
-------------
A frame's fate is final once the frames up to ``L`` frames after it have
arrived, with::

    L = 2 (gap - 1) + 1 + r(4 s) + r(2 s),    r(x) = int(4 x + 0.5)

(``r`` is the radius of scipy's Gaussian at ``truncate=4``): the gap window,
the piece of the grid a neighbouring candidate lies in, the threshold
filter, the coarse saliency filter, and one frame for the extremum test. In
seconds that is about ``2 min_gap + 24 sigma`` (1.55 s at the defaults).
The last ``L`` frames of a stream are decided when it ends.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress.compression.curves import euler_curves, joint_orders
from mocapcompress.compression.filters import gaussian_filter1d
from mocapcompress.compression.methods.saliency import DEFAULTS, check_scales
from mocapcompress.model import Clip, Skeleton

__all__ = ["StreamSelector", "compress_stream", "local_saliency_keys", "latency_frames"]

_FLOOR = 1e-9  # saliency (degrees or scene units) below which nothing is salient


def _radius(sigma_frames: float) -> int:
    return int(4.0 * sigma_frames + 0.5)


def _params(fps: float, sigma: float, min_gap: float) -> tuple[float, int]:
    check_scales(sigma, min_gap)
    return sigma * fps, max(1, int(round(min_gap * fps)))


def latency_frames(fps: float, sigma: float = DEFAULTS["sigma"], min_gap: float = DEFAULTS["min_gap"]) -> int:
    """``L``: frames that must follow a frame before its key decision is final (module notes)."""
    s, gap = _params(fps, sigma, min_gap)
    return 2 * (gap - 1) + 1 + _radius(4.0 * s) + _radius(2.0 * s)


class _Curves:
    """Per-frame motion curves with the Euler unwrap state carried across chunks."""

    def __init__(self, skeleton: Skeleton, metadata: dict[str, Any], euler_order: str, root_translation: bool):
        probe = Clip(skeleton, 1.0, np.tile([0.0, 0.0, 0.0, 1.0], (1, skeleton.num_joints, 1)),
                     skeleton.offsets[None], metadata=metadata)
        orders = joint_orders(probe, euler_order)
        animated = [j for j in range(skeleton.num_joints) if not skeleton.is_end[j]]
        self.groups = [(o, np.array([j for j in animated if orders[j] == o], np.int64))
                       for o in sorted({orders[j] for j in animated})]
        self.roots = np.nonzero(skeleton.parents < 0)[0] if root_translation else np.zeros(0, np.int64)
        self.last: NDArray[np.float64] | None = None  # raw angles of the previous frame
        self.turns: NDArray[np.float64] | None = None  # whole turns removed so far, per angle curve

    def __call__(self, rotations: NDArray[np.float64], translations: NDArray[np.float64]) -> NDArray[np.float64]:
        n = rotations.shape[0]
        parts = []
        for order, js in self.groups:
            # Every frame as its own one-frame "clip": raw angles, no unwrap inside the call.
            q = rotations[:, js].reshape(1, n * js.size, 4)
            parts.append(euler_curves(q, order).reshape(n, js.size * 3).T)
        raw = np.concatenate(parts) if parts else np.zeros((0, n))
        prev = raw[:, :1] if self.last is None else self.last
        d = np.diff(np.concatenate([prev, raw], axis=1), axis=1)
        turns = np.cumsum(np.round(d / 360.0), axis=1) + (0.0 if self.turns is None else self.turns)
        self.last, self.turns = raw[:, -1:], turns[:, -1:]
        angles = raw - 360.0 * turns
        trans = translations[:, self.roots].reshape(n, -1).T
        return np.ascontiguousarray(np.concatenate([angles, trans]))


def _decide(X: NDArray[np.float64], origin: int, at_end: bool, s: float, gap: int) -> NDArray[np.bool_]:
    """Key mask of the buffered curves ``X`` ``(C, m)`` whose first column is frame ``origin``.

    Only columns at least ``L`` frames from a buffer edge that is not a clip
    end are meaningful; the caller keeps those.
    """
    C, m = X.shape
    g1 = gaussian_filter1d(X, s)
    g2 = gaussian_filter1d(X, 2.0 * s)
    S = np.abs(g1 - g2)
    T = gaussian_filter1d(S, 4.0 * s)
    cand = (S > T) & (S > _FLOOR)
    rel = S / np.where(T > 0, T, 1.0)
    d = np.diff(g1, axis=-1)
    ext = np.zeros((C, m), bool)
    ext[:, 1:-1] = ((d[:, :-1] > 0) & (d[:, 1:] <= 0)) | ((d[:, :-1] < 0) & (d[:, 1:] >= 0))
    if origin > 0:
        ext[:, 0] = False  # undecidable here; outside the trusted zone anyway
    score = ext + rel / (1.0 + rel)
    frames = origin + np.arange(m)
    # Pieces: runs of candidates, cut where the absolute gap grid starts a new cell.
    start = cand & ~np.concatenate([np.zeros((C, 1), bool), cand[:, :-1]], axis=1)
    start |= cand & (frames % gap == 0)[None, :]
    piece = np.cumsum(start.ravel()).reshape(C, m)
    c_idx, f_idx = np.nonzero(cand)
    importance = np.zeros(m)
    if c_idx.size:
        pid = piece[c_idx, f_idx]
        order = np.lexsort((f_idx, -score[c_idx, f_idx], pid))  # per piece: best score, then earliest
        first = np.r_[True, pid[order][1:] != pid[order][:-1]]
        rc, rf = c_idx[order][first], f_idx[order][first]
        np.maximum.at(importance, rf, rel[rc, rf])
    keep = importance > 0
    if gap > 1:
        w = gap - 1
        # Strictly more important than every candidate up to w frames before, at least as important after.
        left = _left_max(importance, w)
        right = _left_max(importance[::-1], w)[::-1]
        keep &= (importance > left) & (importance >= right)
        keep &= frames >= gap  # the first frame outranks everything within w frames
        if at_end:
            keep &= frames <= origin + m - 1 - gap
    if origin == 0:
        keep[0] = True
    if at_end:
        keep[-1] = True
    return keep


def _left_max(x: NDArray[np.float64], w: int) -> NDArray[np.float64]:
    """``max(x[f - w : f])`` per ``f`` (0 before the start), over a sliding view."""
    pad = np.concatenate([np.zeros(w), x])
    view = np.lib.stride_tricks.sliding_window_view(pad, w)[: x.size]
    return view.max(axis=1)


class StreamSelector:
    """Incremental key selection; see the module notes for the method and the latency bound.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
    sigma, min_gap : float
        Seconds, as for ``saliency``.
    root_translation : bool
    euler_order : str
    metadata : dict, optional
        Source metadata (``"<format>:channels"`` sets each joint's Euler order).
    """

    def __init__(self, skeleton: Skeleton, fps: float, sigma: float = DEFAULTS["sigma"],
                 min_gap: float = DEFAULTS["min_gap"], root_translation: bool = DEFAULTS["root_translation"],
                 euler_order: str = DEFAULTS["euler_order"], metadata: dict[str, Any] | None = None) -> None:
        self.s, self.gap = _params(fps, sigma, min_gap)
        self.latency = latency_frames(fps, sigma, min_gap)
        self.curves = _Curves(skeleton, dict(metadata or {}), euler_order, root_translation)
        self.buffer = np.zeros((0, 0))
        self.origin = 0  # frame index of the buffer's first column
        self.received = 0
        self.decided = 0  # frames [0, decided) are final
        self.finished = False

    def push(self, rotations: NDArray[np.float64], translations: NDArray[np.float64]) -> NDArray[np.int64]:
        """Add frames ``(n, J, 4)``/``(n, J, 3)``; return the keys that became final (frame indices)."""
        if self.finished:
            raise ValueError("the stream has ended")
        rotations = np.asarray(rotations, np.float64)
        translations = np.asarray(translations, np.float64)
        if rotations.shape[0] == 0:
            return np.zeros(0, np.int64)
        new = self.curves(rotations, translations)
        self.buffer = new if self.buffer.size == 0 else np.concatenate([self.buffer, new], axis=1)
        self.received += rotations.shape[0]
        upto = self.received - self.latency
        if upto <= self.decided:
            return np.zeros(0, np.int64)
        return self._emit(upto, at_end=False)

    def finish(self) -> NDArray[np.int64]:
        """End the stream: the remaining keys, the last frame included."""
        if self.finished:
            return np.zeros(0, np.int64)
        self.finished = True
        if self.received == 0:
            return np.zeros(0, np.int64)
        return self._emit(self.received, at_end=True)

    def _emit(self, upto: int, at_end: bool) -> NDArray[np.int64]:
        keep = _decide(self.buffer, self.origin, at_end, self.s, self.gap)
        lo, hi = self.decided - self.origin, upto - self.origin
        keys = self.origin + np.flatnonzero(keep[lo:hi]) + lo
        self.decided = upto
        # Keep what later decisions still look back at: L frames before the first undecided one.
        cut = max(0, self.decided - self.latency - self.origin)
        if cut:
            self.buffer = self.buffer[:, cut:]
            self.origin += cut
        return keys.astype(np.int64)


def compress_stream(frames: Iterable[tuple[NDArray[np.float64], NDArray[np.float64]]], skeleton: Skeleton,
                    fps: float, **options: Any) -> Iterator[NDArray[np.int64]]:
    """Consume ``(rotations, translations)`` chunks as they arrive and yield final keys as soon as they are.

    Parameters
    ----------
    frames : iterable of (ndarray (n, J, 4), ndarray (n, J, 3))
        Chunks of any size (one frame at a time is fine), local pose as in :class:`Clip`.
    skeleton : Skeleton
    fps : float
    **options
        ``sigma``, ``min_gap``, ``root_translation``, ``euler_order``, ``metadata``:
        see :class:`StreamSelector`.

    Yields
    ------
    ndarray of int
        After each chunk, the keys decided by it (possibly none); after the
        last, the remaining ones. Their union equals
        :func:`local_saliency_keys` on the whole clip; a key at frame ``k`` is
        yielded once frame ``k + L`` has arrived at the latest
        (:func:`latency_frames`).
    """
    sel = StreamSelector(skeleton, fps, **options)
    for rotations, translations in frames:
        yield sel.push(rotations, translations)
    yield sel.finish()


def local_saliency_keys(clip: Clip, sigma: float = DEFAULTS["sigma"], min_gap: float = DEFAULTS["min_gap"],
                        root_translation: bool = DEFAULTS["root_translation"],
                        euler_order: str = DEFAULTS["euler_order"]) -> NDArray[np.int64]:
    """Offline keys of the local saliency variant, shape (K,): what :func:`compress_stream` yields in total."""
    if clip.num_frames <= 2:
        return np.unique(np.array([0, clip.num_frames - 1], np.int64))
    s, gap = _params(clip.fps, sigma, min_gap)
    X = _Curves(clip.skeleton, clip.metadata, euler_order, root_translation)(clip.rotations, clip.translations)
    return np.flatnonzero(_decide(X, 0, True, s, gap)).astype(np.int64)

