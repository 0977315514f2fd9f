"""The numbers behind every picture, as plain arrays (no matplotlib here).

Each ``*_data`` function computes what one plot draws by calling the
compression stage's public functions, so a test can compare the plotted
values with the compression itself:

- :func:`saliency_data`: one motion curve of one joint, its saliency
  ``|G(x, s) - G(x, 2s)|``, the mean threshold, the candidate clusters (runs
  of frames above the mean), the frame each cluster nominates and the final
  keys (Bulut & Capin 2007, Figures 3, 4 and 7);
- :func:`error_data`: world joint error over time for several methods at one
  key budget;
- :func:`poses_data`: world joint positions at the key frames, for the
  contact sheet.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress.compression.curves import motion_curves
from mocapcompress.compression.methods.saliency import DEFAULTS, curve_saliency, saliency_analysis
from mocapcompress.compression.pipeline import compress
from mocapcompress.errors import OptionError
from mocapcompress.metrics import CompressionStats, joint_errors
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.plot._clusters import clusters as _clusters

__all__ = [
    "SaliencyData", "saliency_data", "curve_channels", "most_informative_joint",
    "MethodError", "ErrorData", "error_data", "error_unit", "method_error",
    "PosesData", "poses_data", "pick_poses",
]

_SALIENCY_KEYS = tuple(DEFAULTS)


def _dense(clip: Clip | KeyframedClip) -> Clip:
    return clip.sample() if isinstance(clip, KeyframedClip) else clip


# --------------------------------------------------------------------------- saliency


@dataclass(frozen=True)
class SaliencyData:
    """One motion curve through the saliency method.

    Attributes
    ----------
    label : str
        The curve's label in :func:`~mocapcompress.compression.curves.motion_curves`
        (``"hip.Xrot"``).
    channel : str
        BVH-style channel name (``"Xrotation"``, ``"Yposition"``).
    unit : str
        ``"deg"`` for rotations, ``"cm"`` or ``"units"`` for the root translation.
    fps : float
    curve : ndarray, shape (F,)
        The curve in ``unit`` (angles unwrapped, as the method sees them).
    smooth : ndarray, shape (F,)
        ``G(x, s)``, the fine Gaussian average, in ``unit``.
    saliency : ndarray, shape (F,)
        ``|G(x, s) - G(x, 2s)|``, in ``unit``.
    threshold : float
        Mean saliency of the curve; frames above it are candidates.
    runs : ndarray of int, shape (R, 2)
        Candidate clusters: first and last frame (inclusive) of each maximal
        run of frames above the threshold.
    picks : ndarray of int, shape (R,)
        The frame each run nominates (an extremum of the curve inside the run,
        the most salient one; else the run's most salient frame).
    keys : ndarray of int, shape (K,)
        Final keys of the whole clip (all curves, gap rule, budget).
    live : bool
        False for a curve the method ignores (numerically zero saliency).
    sigma_frames : float
    """

    label: str
    channel: str
    unit: str
    fps: float
    curve: NDArray[np.float64]
    smooth: NDArray[np.float64]
    saliency: NDArray[np.float64]
    threshold: float
    runs: NDArray[np.int64]
    picks: NDArray[np.int64]
    keys: NDArray[np.int64]
    live: bool
    sigma_frames: float

    @property
    def frames(self) -> NDArray[np.int64]:
        return np.arange(self.curve.size)

    @property
    def kept_picks(self) -> NDArray[np.int64]:
        """The picks of this curve that are final keys."""
        return np.intersect1d(self.picks, self.keys)


def _label_channel(label: str) -> str:
    """``"hip.Xrot"`` -> ``"Xrotation"``, ``"hip.Ypos"`` -> ``"Yposition"``."""
    tail = label.rsplit(".", 1)[1]
    return tail[0] + ("rotation" if tail.endswith("rot") else "position")


def _saliency_options(options: Mapping[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(_SALIENCY_KEYS))
    if unknown:
        raise OptionError(f"unknown saliency option(s) {', '.join(unknown)}; known: {', '.join(_SALIENCY_KEYS)}")
    return {**DEFAULTS, **options}


def curve_channels(clip: Clip | KeyframedClip, joint: str, **options: Any) -> list[str]:
    """The channels of ``joint`` that carry a (non-constant) motion curve, e.g. ``["Zrotation", ...]``."""
    clip = _dense(clip)
    opts = _saliency_options(options)
    j = _joint_index(clip, joint)
    mc = motion_curves(clip, opts["euler_order"], opts["root_translation"])
    return [_label_channel(lab) for lab, owner in zip(mc.labels, mc.joints, strict=True) if owner == j]


def _joint_index(clip: Clip, joint: str) -> int:
    try:
        return clip.skeleton.index(joint)
    except (KeyError, ValueError):
        names = ", ".join(n for n, e in zip(clip.skeleton.names, clip.skeleton.is_end, strict=True) if not e)
        raise OptionError(f"no joint {joint!r}; joints: {names}") from None


def saliency_data(
    clip: Clip | KeyframedClip,
    joint: str,
    channel: str | None = None,
    *,
    keys: NDArray[np.int64] | None = None,
    **options: Any,
) -> SaliencyData:
    """The saliency of one curve of ``joint``, with what the method made of it.

    Parameters
    ----------
    clip : Clip or KeyframedClip
        A sparse clip is sampled first.
    joint : str
        Joint name.
    channel : str, optional
        ``"Xrotation"``, ``"Yposition"``, ...; by default the joint's curve with
        the largest mean saliency.
    keys : ndarray of int, optional
        Final keys to show (e.g. of a budgeted compression); by default the
        saliency method's own keys with ``options``.
    **options
        Saliency options (``sigma``, ``min_gap``, ``root_translation``,
        ``euler_order``, ``smooth_extrema``).

    Raises
    ------
    OptionError
        Unknown joint or option, or a channel without a motion curve.
    """
    clip = _dense(clip)
    opts = _saliency_options(options)
    j = _joint_index(clip, joint)
    mc = motion_curves(clip, opts["euler_order"], opts["root_translation"])
    cols = np.flatnonzero(mc.joints == j)
    if cols.size == 0:
        raise OptionError(f"joint {joint!r} has no motion curve (it does not move in this clip)")
    s = opts["sigma"] * clip.fps
    values = np.ascontiguousarray(mc.values[cols])  # (n, F)
    S, smooth = curve_saliency(values, s)
    channels = [_label_channel(mc.labels[c]) for c in cols]
    if channel is None:
        i = int(np.argmax(S.mean(axis=1)))
    else:
        want = channel.strip().lower()
        matches = [i for i, ch in enumerate(channels) if ch.lower() == want]
        if not matches:
            raise OptionError(f"joint {joint!r} has no moving {channel!r} curve; it has: {', '.join(channels)}")
        i = matches[0]
    x, S, g = values[i : i + 1], S[i : i + 1], smooth[i : i + 1]
    found = _clusters(x, S, g, opts["smooth_extrema"])
    x, S, g = x[0], S[0], g[0]
    mean = float(S.mean())
    # The method ignores a curve whose saliency is numerically zero (saliency_analysis's rule).
    live = bool(mean > 1e-12 * (1.0 + np.abs(x).max()))
    runs, picks = np.c_[found.first, found.last].astype(np.int64), found.pick
    if keys is None:
        keys = saliency_analysis(clip, **opts).keys
    unit, factor = "deg", 1.0
    if channels[i].endswith("position"):
        metres = clip.metadata.get("unit")
        unit, factor = ("cm", 100.0 * float(metres)) if metres else ("units", 1.0)
    return SaliencyData(
        label=mc.labels[cols[i]], channel=channels[i], unit=unit, fps=float(clip.fps),
        curve=x * factor, smooth=g * factor, saliency=S * factor, threshold=mean * factor,
        runs=runs, picks=picks, keys=np.asarray(keys, np.int64), live=live, sigma_frames=float(s),
    )


def most_informative_joint(clip: Clip | KeyframedClip, keys: NDArray[np.int64] | None = None, **options: Any) -> str:
    """The joint whose curves nominate the most of ``keys`` (ties: larger mean saliency), for reports."""
    clip = _dense(clip)
    opts = _saliency_options(options)
    mc = motion_curves(clip, opts["euler_order"], opts["root_translation"])
    if mc.num_curves == 0:
        raise OptionError("the clip does not move: there is no saliency to show")
    if keys is None:
        keys = saliency_analysis(clip, **opts).keys
    values = np.ascontiguousarray(mc.values)
    S, smooth = curve_saliency(values, opts["sigma"] * clip.fps)
    found = _clusters(values, S, smooth, opts["smooth_extrema"])
    kept = np.isin(found.pick, np.asarray(keys, np.int64))
    hits = np.bincount(mc.joints[found.curve[kept]], minlength=clip.num_joints)
    strength = np.zeros(clip.num_joints)
    np.maximum.at(strength, mc.joints, S.mean(axis=1))
    # Most nominated keys, then strongest saliency, then the earliest joint.
    best = np.lexsort((-np.arange(clip.num_joints), strength, hits))[-1]
    return clip.skeleton.names[int(best)]


# --------------------------------------------------------------------------- error


def error_unit(clip: Clip, unit: str | None = None) -> tuple[str, float]:
    """The unit errors are drawn in and the factor from scene units.

    ``unit`` is ``"cm"``, ``"%"`` (of body height) or ``"units"``; by default
    cm when the file (or the user) declared the clip's unit, else % of body
    height: a picture's axis does not carry the "(unit guessed)" a table can.
    """
    metres = clip.metadata.get("unit")
    if unit is None:
        unit = "cm" if metres and clip.metadata.get("unit:source") != "guess" else "%"
    if unit == "cm":
        if not metres:
            raise OptionError("the clip's unit is unknown: draw errors in % of body height or in scene units")
        return "cm", 100.0 * float(metres)
    if unit == "%":
        return "%", 100.0 / kinematics.body_height(clip)
    if unit == "units":
        return "units", 1.0
    raise OptionError(f"error unit {unit!r} must be cm, % or units")


@dataclass(frozen=True)
class MethodError:
    """One method's reconstruction error over time.

    Attributes
    ----------
    method : str
    keys : ndarray of int, shape (K,)
    max_error : ndarray, shape (F,)
        Per frame, the largest world joint error (end sites included), in the
        data's unit.
    mean_error : ndarray, shape (F,)
        Per frame, the mean over joints.
    stats : CompressionStats
    """

    method: str
    keys: NDArray[np.int64]
    max_error: NDArray[np.float64]
    mean_error: NDArray[np.float64]
    stats: CompressionStats


@dataclass(frozen=True)
class ErrorData:
    """Error curves of several methods at one budget."""

    methods: tuple[MethodError, ...]
    num_keys: int
    num_frames: int
    fps: float
    unit: str


def method_error(clip: Clip, kclip: KeyframedClip, stats: CompressionStats, factor: float) -> MethodError:
    """The error curve of one compression result, scaled by ``factor``."""
    err = joint_errors(clip, kclip.sample()) * factor  # (F, J)
    return MethodError(stats.method, np.asarray(kclip.keys, np.int64), err.max(axis=1), err.mean(axis=1), stats)


def error_data(
    clip: Clip | KeyframedClip,
    methods: Sequence[str],
    *,
    ratio: float | None = None,
    num_keys: int | None = None,
    unit: str | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> ErrorData:
    """Compress ``clip`` with every method at the same key budget and measure each.

    Parameters
    ----------
    clip : Clip or KeyframedClip
    methods : sequence of str
        Compressor names.
    ratio, num_keys : optional
        The budget; by default the number of keys the first method keeps on its own.
    unit : {"cm", "%", "units"}, optional
        See :func:`error_unit`.
    options : mapping, optional
        Per method, its own compressor options.
    """
    clip = _dense(clip)
    if not methods:
        raise OptionError("give at least one method")
    if ratio is not None and num_keys is not None:
        raise OptionError("give only one of ratio and num_keys")
    options = options or {}
    name, factor = error_unit(clip, unit)
    budget: dict[str, Any]
    if ratio is not None:
        budget = {"ratio": ratio}
    elif num_keys is not None:
        budget = {"num_keys": num_keys}
    else:
        own, _ = compress(clip, methods[0], **dict(options.get(methods[0], {})))
        budget = {"num_keys": own.num_keys}
    results = []
    for m in methods:
        kclip, stats = compress(clip, m, **dict(options.get(m, {})), **budget)
        results.append(method_error(clip, kclip, stats, factor))
    return ErrorData(tuple(results), results[0].keys.size, clip.num_frames, float(clip.fps), name)


# --------------------------------------------------------------------------- poses


def pick_poses(keys: NDArray[np.int64], limit: int) -> NDArray[np.int64]:
    """At most ``limit`` of ``keys``, evenly spread, the first and last always included."""
    keys = np.asarray(keys, np.int64)
    if limit < 1:
        raise OptionError(f"the pose limit must be at least 1, got {limit}")
    if keys.size <= limit:
        return keys
    if limit == 1:
        return keys[:1]
    idx = np.unique(np.round(np.linspace(0, keys.size - 1, limit)).astype(np.int64))
    return keys[idx]


@dataclass(frozen=True)
class PosesData:
    """World joint positions at the shown key frames.

    Attributes
    ----------
    frames : ndarray of int, shape (P,)
        The key frames shown (at most the pose limit of the keys).
    keys : ndarray of int, shape (K,)
        Every key frame.
    positions : ndarray, shape (P, J, 3)
        World joint positions, scene units.
    parents : ndarray of int, shape (J,)
    up : int
        Index of the up axis (1 for Y-up, 2 for Z-up).
    front : tuple of int
        The (horizontal, up) axes of the front view; ``side`` likewise.
    side : tuple of int
    fps : float
    """

    frames: NDArray[np.int64]
    keys: NDArray[np.int64]
    positions: NDArray[np.float64]
    parents: NDArray[np.int64]
    up: int
    front: tuple[int, int]
    side: tuple[int, int]
    fps: float


def poses_data(kclip: KeyframedClip, limit: int = 12, up_axis: str | None = None) -> PosesData:
    """The key poses of ``kclip`` for a contact sheet.

    Parameters
    ----------
    kclip : KeyframedClip
    limit : int
        Most poses shown, see :func:`pick_poses`.
    up_axis : {"Y", "Z"}, optional
        Default: the clip's own (``metadata["up_axis"]``, see
        :func:`mocapcompress.orientation.up_axis_of`; the older ``usd:upAxis``
        is still honoured), else Y.

    Notes
    -----
    Y-up: the front view looks along -Z (X right, Y up), the side view along
    X (Z right). Z-up: front along Y (X right, Z up), side along X (Y right).
    """
    axis = (up_axis or str(kclip.metadata.get("up_axis", kclip.metadata.get("usd:upAxis", "Y")))).upper()
    if axis not in ("Y", "Z"):
        raise OptionError(f"up axis {axis!r} must be Y or Z")
    frames = pick_poses(kclip.keys, limit)
    posed = kclip.sample(frames)
    positions = kinematics.world_positions(posed)
    up = 1 if axis == "Y" else 2
    front, side = ((0, 1), (2, 1)) if up == 1 else ((0, 2), (1, 2))
    return PosesData(frames, np.asarray(kclip.keys, np.int64), positions,
                     np.asarray(kclip.skeleton.parents, np.int64), up, front, side, float(kclip.fps))
