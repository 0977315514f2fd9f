"""The data model: :class:`Skeleton`, dense :class:`Clip`, sparse :class:`KeyframedClip`.

Conventions (stated once, relied on everywhere):

- Arrays are structure-of-arrays, float64, indexed ``[frame, joint, component]``.
- Quaternions are scalar-last ``xyzw`` unit quaternions, continuous in time
  (no sign flip between neighbouring frames). Writers convert to float32.
  :class:`Clip` and :class:`KeyframedClip` hold them to one rule,
  :func:`check_rotations`: finite, norm within :data:`UNIT_TOLERANCE` of 1,
  kept as given.
- ``rotations`` and ``translations`` are *local*: joint ``j`` sits at
  ``translations[f, j]`` in its parent's frame, rotated by ``rotations[f, j]``.
  For a joint without position channels the translation is its rest offset.
- Time is integer frame indices plus ``fps``; writers map to seconds or time codes.
- Reconstruction between keys is slerp (shortest path) for rotations and lerp for
  translations and scales: what glTF ``LINEAR`` and UsdSkel playback do. A
  ``"cubic"`` :class:`KeyframedClip` carries in/out tangents and plays back
  as glTF ``CUBICSPLINE`` does: Hermite on components, then normalisation.
- Format details live in ``metadata`` under ``"<format>:<key>"`` keys; the core
  never imports a format. ``metadata["unit"]`` is metres per scene unit, when known;
  ``metadata["euler_orders"]`` (one intrinsic order such as ``"ZYX"`` per joint), when a
  reader knows the order its source animated each joint in.

All containers are frozen; their arrays are read-only views, so nothing
downstream can mutate a clip it was handed.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mocapcompress import rotations as rot

__all__ = ["Skeleton", "Clip", "KeyframedClip", "INTERPOLATIONS", "UNIT_TOLERANCE", "MEAN_ERROR_ESTIMATE",
           "check_rotations", "hermite_basis"]

INTERPOLATIONS = ("linear", "cubic")

#: ``KeyframedClip.metadata`` key :func:`~mocapcompress.compression.compress` sets: its playback's mean
#: world joint error at a few hundred evenly spaced frames (:class:`~mocapcompress.metrics.ErrorProbe`), as
#: a fraction of body height. A writer that drops or rounds key values may spend a share of it (the glTF
#: writer's per-channel keys and meshopt filters); no writer records it.
MEAN_ERROR_ESTIMATE = "compress:mean_error_estimate"


#: Frame rates outside this range are refused as absurd (a unit mix-up, not a capture rate).
FPS_RANGE = (1e-3, 1e5)


def _check_fps(fps: float) -> float:
    value = float(fps)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"fps must be finite and positive, got {fps}")
    if not FPS_RANGE[0] <= value <= FPS_RANGE[1]:
        raise ValueError(f"fps must lie within {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g}, got {fps}")
    return value


def _frozen(a: ArrayLike, dtype: Any, shape: tuple[int | None, ...], what: str) -> NDArray[Any]:
    """Return a read-only array of ``dtype``, checking it against ``shape`` (None = any)."""
    arr = np.asarray(a, dtype=dtype)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape, strict=True)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{what} must have shape {want}, got {arr.shape}")
    view = arr.view()
    view.flags.writeable = False
    return view


#: Largest ``| |q| - 1 |`` a stored rotation may have. Float32 storage of a unit quaternion
#: is off by ~1e-7; anything beyond this is not a rotation yet, and normalising it silently
#: would hide a reader's (or a caller's) mistake.
UNIT_TOLERANCE = 1e-6


#: Frames per block of :func:`_squared_norms`: its two temporaries stay in cache (2 x 1 MiB at 36 joints).
_NORM_ROWS = 4096


def _squared_norms(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x^2 + y^2 + z^2 + w^2`` of quaternions ``r (N, J, 4)``, shape ``(N, J)``, summed as
    ``(x^2 + z^2) + (y^2 + w^2)``.

    That is the order of ``np.einsum("fjc,fjc->fj", r, r)`` (its two-lane SIMD loop), so the same
    bits here, at twice its speed (0.8 ms against 1.6 ms at 10,000 frames of 36 joints): five
    element-wise passes over blocks of :data:`_NORM_ROWS` frames.
    """
    out = np.empty(r.shape[:-1])
    tmp = np.empty((2, min(_NORM_ROWS, r.shape[0]), *r.shape[1:-1]))
    for lo in range(0, r.shape[0], _NORM_ROWS):
        x, y, z, w = np.moveaxis(r[lo : lo + _NORM_ROWS], -1, 0)
        even, odd, t = out[lo : lo + _NORM_ROWS], tmp[0, : len(x)], tmp[1, : len(x)]
        np.multiply(x, x, out=even)
        np.multiply(z, z, out=t)
        even += t
        np.multiply(y, y, out=odd)
        np.multiply(w, w, out=t)
        odd += t
        even += odd
    return out


#: |norm - 1| <= tol  <=>  |norm^2 - 1| <= tol * (2 + tol), without a square root per element.
_SQUARED_BOUND = UNIT_TOLERANCE * (2.0 + UNIT_TOLERANCE)


def _squares_pass(squared: NDArray[np.float64]) -> bool:
    """Whether squared norms (any shape) are all finite (their sum is finite only if every term is) and
    within :data:`_SQUARED_BOUND` of 1. Rounding ``x - 1`` is monotonic in ``x``, so the extremes decide
    for every element: three reductions, no temporaries of the array's size."""
    return bool(squared.size == 0 or (np.isfinite(squared.sum()) and squared.max() - 1.0 <= _SQUARED_BOUND
                                      and 1.0 - squared.min() <= _SQUARED_BOUND))


def _all_unit(r: NDArray[np.float64]) -> bool:
    """Whether every quaternion of ``r (N, J, 4)`` passes :func:`check_rotations`, decided block by block
    of :data:`_NORM_ROWS` frames: a long clip's check then needs no ``(N, J)`` array of squared norms
    (57.6 MB at 200,000 frames of 36 joints, fresh pages on every read)."""
    return all(_squares_pass(_squared_norms(r[lo : lo + _NORM_ROWS])) for lo in range(0, r.shape[0], _NORM_ROWS))


def _turns_over(r: NDArray[np.float64]) -> bool:
    """Whether some quaternion of ``r (N, J, 4)`` is in the other hemisphere from the one a frame before
    (``einsum`` dot products < 0), block by block: no ``(N - 1, J)`` array of them."""
    for lo in range(0, r.shape[0] - 1, _NORM_ROWS):
        block = r[lo : lo + _NORM_ROWS + 1]
        if np.any(np.einsum("fjc,fjc->fj", block[1:], block[:-1]) < 0.0):
            return True
    return False


def check_rotations(r: NDArray[np.float64], names: tuple[str, ...], index: str = "frame") -> NDArray[np.float64]:
    """The one rule for the quaternions of a :class:`Clip` and a :class:`KeyframedClip`.

    Every ``r[i, j]`` must be finite and of unit norm within
    :data:`UNIT_TOLERANCE`; values are kept exactly as given (no
    renormalisation, so what a file stores round-trips bit for bit).

    Parameters
    ----------
    r : ndarray, shape (N, J, 4)
        Frames (or keys) by joints.
    names : tuple of str, shape (J,)
        Joint names, for messages.
    index : str
        What the first axis counts, for messages: ``"frame"`` or ``"key"``.

    Returns
    -------
    ndarray, shape (N, J)
        The squared norms (one pass, no full-size temporaries: readers of long
        clips pay for this check).

    Raises
    ------
    ValueError
        Naming the first offending frame (or key) and joint.
    """
    squared = _squared_norms(r)
    if _squares_pass(squared):  # the usual case: no (N, J) temporaries
        return squared
    # the element-wise tests find the culprit: a non-finite value first, then a norm off 1
    bad = ~np.isfinite(r)
    if bad.any():
        i, j = np.argwhere(bad)[0][:2]
        raise ValueError(f"rotations has a non-finite value at {index} {i}, joint {names[j]!r}")
    off = ~(np.abs(squared - 1.0) <= _SQUARED_BOUND)
    if off.any():
        i, j = np.argwhere(off)[0]
        raise ValueError(
            f"rotations[{i}, {j}] is not a unit quaternion (norm {np.sqrt(squared[i, j]):.9g}, {index} {i}, "
            f"joint {names[j]!r}); normalize it first"
        )
    return squared


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy in topological order.

    Parameters
    ----------
    names : array_like of str, shape (J,)
        Unique joint names.
    parents : array_like of int, shape (J,)
        Parent index per joint, ``-1`` for roots; ``parents[j] < j``.
    offsets : array_like of float, shape (J, 3)
        Rest translation of each joint in its parent's frame.
    rest_rotations : array_like of float, shape (J, 4), optional
        Rest (bind) local rotations, ``xyzw``; identity by default.
    is_end : array_like of bool, shape (J,), optional
        True for end sites (leaf markers with no channels of their own).
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    offsets: NDArray[np.float64]
    rest_rotations: NDArray[np.float64] = None  # type: ignore[assignment]
    is_end: NDArray[np.bool_] = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        J = len(names)
        if J == 0:
            raise ValueError("a skeleton needs at least one joint")
        seen: dict[str, int] = {}
        for i, n in enumerate(names):
            if n in seen:
                raise ValueError(f"joint name {n!r} is used twice (joints {seen[n]} and {i})")
            seen[n] = i
        parents = _frozen(self.parents, np.int64, (J,), "parents")
        bad = np.nonzero(parents >= np.arange(J))[0]
        if bad.size:
            j = int(bad[0])
            raise ValueError(f"parents[{j}] = {parents[j]} must be < {j} (topological order)")
        if np.any(parents < -1):
            raise ValueError("parents must be -1 (root) or a joint index")
        rest = np.tile(rot.IDENTITY, (J, 1)) if self.rest_rotations is None else self.rest_rotations
        is_end = np.zeros(J, bool) if self.is_end is None else self.is_end
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "offsets", _frozen(self.offsets, np.float64, (J, 3), "offsets"))
        object.__setattr__(self, "rest_rotations", _frozen(rest, np.float64, (J, 4), "rest_rotations"))
        object.__setattr__(self, "is_end", _frozen(is_end, np.bool_, (J,), "is_end"))

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (KeyError naming the joints if absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint {name!r}; joints are {', '.join(self.names)}") from None

    def children(self, j: int) -> list[int]:
        """Indices of the direct children of joint ``j``."""
        return [int(c) for c in np.nonzero(self.parents == j)[0]]

    def depths(self) -> NDArray[np.int64]:
        """Depth of every joint, 0 for roots, shape (J,)."""
        depth = np.zeros(self.num_joints, np.int64)
        for j, p in enumerate(self.parents):
            if p >= 0:
                depth[j] = depth[p] + 1
        return depth


@dataclass(frozen=True, eq=False)
class Clip:
    """A dense, uniformly sampled animation of a skeleton.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
        Frames per second, finite and positive.
    rotations : array_like, shape (F, J, 4)
        Local unit quaternions, ``xyzw``; made continuous in time on construction.
    translations : array_like, shape (F, J, 3)
        Local translations.
    scales : array_like, shape (F, J, 3), optional
        Local scales; ``None`` means all ones.
    metadata : dict
        ``"<format>:<key>"`` entries, ``"unit"`` (metres per scene unit), ``"source"``.
    """

    skeleton: Skeleton
    fps: float
    rotations: NDArray[np.float64]
    translations: NDArray[np.float64]
    scales: NDArray[np.float64] | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        J = self.skeleton.num_joints
        fps = _check_fps(self.fps)
        r = _frozen(self.rotations, np.float64, (None, J, 4), "rotations")
        F = r.shape[0]
        if F == 0:
            raise ValueError("a clip needs at least one frame")
        t = _frozen(self.translations, np.float64, (F, J, 3), "translations")
        s = None if self.scales is None else _frozen(self.scales, np.float64, (F, J, 3), "scales")
        if not _all_unit(r):
            check_rotations(r, self.skeleton.names, "frame")  # raises, naming the first culprit
        # One pass each and no full-size temporaries: a sum is finite only if every term is.
        for what, arr in (("translations", t), ("scales", s)):
            if arr is not None and not np.isfinite(arr.sum()):
                bad = ~np.isfinite(arr)
                if bad.any():
                    f, j = np.argwhere(bad)[0][:2]
                    raise ValueError(f"{what} has a non-finite value at frame {f}, joint {self.skeleton.names[j]!r}")
        if _turns_over(r):
            r = _frozen(rot.make_continuous(r, axis=0), np.float64, (F, J, 4), "rotations")
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "rotations", r)
        object.__setattr__(self, "translations", t)
        object.__setattr__(self, "scales", s)
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def num_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def num_joints(self) -> int:
        return self.skeleton.num_joints

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def with_metadata(self, **entries: Any) -> Clip:
        """A copy with ``metadata`` updated by ``entries`` (the arrays are shared, not checked again)."""
        return with_metadata(self, entries)

    def keyframed(self, keys: ArrayLike, **metadata: Any) -> KeyframedClip:
        """The sparse clip holding this clip's own poses at frame indices ``keys``."""
        keys = np.asarray(keys, dtype=np.int64)
        return KeyframedClip(
            skeleton=self.skeleton,
            fps=self.fps,
            num_frames=self.num_frames,
            keys=keys,
            rotations=self.rotations[keys],
            translations=self.translations[keys],
            scales=None if self.scales is None else self.scales[keys],
            metadata={**self.metadata, **metadata},
        )


@dataclass(frozen=True, eq=False)
class KeyframedClip:
    """A sparse animation: poses at key frames, interpolated in between.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
        Frame rate of the original timeline.
    num_frames : int
        Length F of the original timeline.
    keys : array_like of int, shape (K,)
        Strictly increasing frame indices, ``keys[0] == 0`` and ``keys[-1] == F - 1``.
    rotations : array_like, shape (K, J, 4)
    translations : array_like, shape (K, J, 3)
    scales : array_like, shape (K, J, 3), optional
    interpolation : {"linear", "cubic"}
        ``"cubic"``: cubic Hermite between keys, exactly as glTF ``CUBICSPLINE``
        (components, tangents times the key interval in seconds, then
        quaternions normalised).
    metadata : dict
    rotation_tangents : array_like, shape (2, K, J, 4), optional
        Cubic only: ``[in, out]`` tangents per key, units per **second** (glTF's
        convention). Zero when omitted. The in-tangent of the first key and
        the out-tangent of the last are never used.
    translation_tangents, scale_tangents : array_like, shape (2, K, J, 3), optional
        Likewise for translations and scales.
    """

    skeleton: Skeleton
    fps: float
    num_frames: int
    keys: NDArray[np.int64]
    rotations: NDArray[np.float64]
    translations: NDArray[np.float64]
    scales: NDArray[np.float64] | None = None
    interpolation: str = "linear"
    metadata: dict[str, Any] = field(default_factory=dict)
    rotation_tangents: NDArray[np.float64] | None = None
    translation_tangents: NDArray[np.float64] | None = None
    scale_tangents: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        J = self.skeleton.num_joints
        F = int(self.num_frames)
        keys = _frozen(self.keys, np.int64, (None,), "keys")
        K = keys.shape[0]
        if F < 1:
            raise ValueError(f"num_frames must be >= 1, got {self.num_frames}")
        if K == 0 or keys[0] != 0 or keys[-1] != F - 1:
            raise ValueError(f"keys must start at frame 0 and end at frame {F - 1}, got {keys[:1]}..{keys[-1:]}")
        if np.any(np.diff(keys) <= 0):
            i = int(np.nonzero(np.diff(keys) <= 0)[0][0])
            raise ValueError(f"keys must be strictly increasing: keys[{i}]={keys[i]}, keys[{i + 1}]={keys[i + 1]}")
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}")
        fps = _check_fps(self.fps)
        given = _frozen(self.rotations, np.float64, (K, J, 4), "rotations")
        # The same rule as Clip's: a sparse file is refused (or accepted) exactly as its dense
        # reconstruction would be, so `info` and `convert` agree on every file. Translations and
        # scales may still hold NaN here: writers refuse those with their own message.
        check_rotations(given, self.skeleton.names, "key")
        cubic = self.interpolation == "cubic"
        # Linear keys are made continuous in sign (slerp takes the short arc either way). Cubic
        # keys are kept exactly as given: glTF CUBICSPLINE interpolates the stored components, so
        # flipping one key (even with its tangents) would make a different curve, not the same.
        r = given if cubic else rot.make_continuous(given, axis=0)
        if not cubic and any(x is not None for x in (self.rotation_tangents, self.translation_tangents,
                                                     self.scale_tangents)):
            raise ValueError("tangents are only meaningful with interpolation='cubic'")
        if cubic:
            tangents = {
                "rotation_tangents": (self.rotation_tangents, 4),
                "translation_tangents": (self.translation_tangents, 3),
                "scale_tangents": (self.scale_tangents, 3),
            }
            for name, (tan, C) in tangents.items():
                if name == "scale_tangents" and self.scales is None:
                    if tan is not None:
                        raise ValueError("scale_tangents given without scales")
                    continue
                arr = np.zeros((2, K, J, C)) if tan is None else _frozen(tan, np.float64, (2, K, J, C), name)
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"{name} has a non-finite value")
                object.__setattr__(self, name, _frozen(arr, np.float64, (2, K, J, C), name))
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "num_frames", F)
        object.__setattr__(self, "keys", keys)
        object.__setattr__(self, "rotations", _frozen(r, np.float64, (K, J, 4), "rotations"))
        object.__setattr__(self, "translations", _frozen(self.translations, np.float64, (K, J, 3), "translations"))
        if self.scales is not None:
            object.__setattr__(self, "scales", _frozen(self.scales, np.float64, (K, J, 3), "scales"))
        object.__setattr__(self, "metadata", dict(self.metadata))

    @property
    def num_keys(self) -> int:
        return self.keys.shape[0]

    def with_metadata(self, **entries: Any) -> KeyframedClip:
        """A copy with ``metadata`` updated by ``entries`` (the arrays are shared, not checked again)."""
        return with_metadata(self, entries)

    @property
    def num_joints(self) -> int:
        return self.skeleton.num_joints

    @property
    def key_times(self) -> NDArray[np.float64]:
        """Key times in seconds from the first frame, shape (K,)."""
        return self.keys / self.fps

    def sample(self, frames: ArrayLike | None = None) -> Clip:
        """Reconstruct a dense clip at ``frames`` (all original frames by default).

        Parameters
        ----------
        frames : array_like of float, shape (N,), optional
            Frame positions on the original timeline, within ``[0, F - 1]``;
            fractional positions are allowed.

        Returns
        -------
        Clip
            ``N`` frames at the original ``fps``.
        """
        f = np.arange(self.num_frames, dtype=np.float64) if frames is None else np.asarray(frames, np.float64)
        if f.ndim != 1 or f.size == 0:
            raise ValueError("frames must be a non-empty 1-D array")
        if f.min() < 0 or f.max() > self.num_frames - 1:
            raise ValueError(f"frames must lie within [0, {self.num_frames - 1}]")
        i0, i1, t = self.segments(f)
        if self.interpolation == "cubic":
            return self._sample_cubic(i0, i1, t)
        tj = t[:, None]
        rotations = rot.slerp(self.rotations[i0], self.rotations[i1], tj)
        translations = _lerp(self.translations[i0], self.translations[i1], tj)
        scales = None if self.scales is None else _lerp(self.scales[i0], self.scales[i1], tj)
        return Clip(self.skeleton, self.fps, rotations, translations, scales, dict(self.metadata))

    def segments(self, frames: NDArray[np.float64]
                 ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """For frame positions ``frames`` (N,) within the timeline: the keys ``i0``, ``i1`` (N,) around each
        and the fraction ``t`` (N,) of the way from one to the other (one key: ``i0 = i1``, ``t = 0``)."""
        if self.num_keys == 1:
            i0 = np.zeros(frames.size, np.int64)
            return i0, i0, np.zeros(frames.size)
        # Segment i spans keys[i]..keys[i+1]; the last frame falls in the last segment.
        i0 = np.clip(np.searchsorted(self.keys, frames, side="right") - 1, 0, self.num_keys - 2)
        i1 = i0 + 1
        k0 = self.keys[i0]
        return i0, i1, (frames - k0) / (self.keys[i1] - k0)

    def _sample_cubic(self, i0: NDArray[np.int64], i1: NDArray[np.int64], t: NDArray[np.float64]) -> Clip:
        """glTF ``CUBICSPLINE``: ``p = h00 v0 + h10 d b0 + h01 v1 + h11 d a1``, ``d`` the interval in seconds."""
        d = (self.keys[i1] - self.keys[i0]) / self.fps
        basis = hermite_basis(t)  # (4, N)
        w = basis[:, :, None, None]
        dw = d[:, None, None]

        def curve(v: NDArray[np.float64], tan: NDArray[np.float64]) -> NDArray[np.float64]:
            # tan[1] is the out-tangent of the segment's first key, tan[0] the in-tangent of its last.
            return w[0] * v[i0] + w[1] * dw * tan[1][i0] + w[2] * v[i1] + w[3] * dw * tan[0][i1]

        # __post_init__ requires rotation and translation tangents (and scale ones with scales) for cubic keys.
        assert self.rotation_tangents is not None and self.translation_tangents is not None
        q = curve(self.rotations, self.rotation_tangents)
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
        # A spline through zero has no direction: fall back to the segment's first key there.
        q = np.where(norm > 1e-12, q / np.where(norm > 1e-12, norm, 1.0), self.rotations[i0])
        translations = curve(self.translations, self.translation_tangents)
        scales = None
        if self.scales is not None:
            assert self.scale_tangents is not None
            scales = curve(self.scales, self.scale_tangents)
        return Clip(self.skeleton, self.fps, q, translations, scales, dict(self.metadata))


C = TypeVar("C", Clip, KeyframedClip)


def with_metadata(clip: C, entries: Mapping[str, Any]) -> C:
    """``clip`` with ``metadata`` updated by ``entries``, without checking its arrays again.

    ``dataclasses.replace`` would run ``__post_init__``: the unit-norm, finiteness and continuity
    checks over every frame (about 1 s at 200,000 frames), for arrays that are read-only views
    already checked and shared unchanged. A shallow copy keeps them as they are.
    """
    new = copy.copy(clip)
    object.__setattr__(new, "metadata", {**clip.metadata, **entries})
    return new


def hermite_basis(t: ArrayLike) -> NDArray[np.float64]:
    """Cubic Hermite basis ``h00, h10, h01, h11`` at ``t`` in [0, 1], shape (4, N)."""
    t = np.asarray(t, np.float64)
    t2, t3 = t * t, t * t * t
    return np.stack([2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2])


def _lerp(a: NDArray[np.float64], b: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    return a + (b - a) * t[..., None]
