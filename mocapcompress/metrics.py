"""Error metrics of a sparse clip against the dense clip it came from.

The error of a compression is measured at every original frame, on every
joint including end sites: the world-space distance between the joint's
position in the original clip and in the reconstruction that playback shows
(:meth:`~mocapcompress.model.KeyframedClip.sample`: slerp of local rotations,
lerp of translations). Distances are reported in scene units, in centimetres
when ``metadata["unit"]`` (metres per scene unit) is known, and in percent of
body height (the largest extent of the first pose), so clips of different
scale compare. The joint angle error is the angle of the local rotation that
takes the original to the reconstruction, in degrees, over joints that rotate
(end sites excluded).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.contacts import Contacts, detect_contacts, foot_slide
from mocapcompress.model import Clip, KeyframedClip

#: Frames per chunk of the error measurement: its temporaries stay a few MB (and in cache) however
#: long the clip; the values do not depend on it (every step is per frame).
_CHUNK = 4096

__all__ = [
    "CompressionStats", "ErrorProbe", "ErrorReport", "Reference", "error_report", "joint_errors", "measure",
    "position_errors", "reconstruction_errors", "reconstruction_positions", "stats_fields", "stats_rows",
    "with_file_errors",
]


@dataclass(frozen=True)
class CompressionStats:
    """How much a compression kept and how far its reconstruction strays.

    Distances are world-space joint position errors at every original frame,
    in scene units; ``*_cm`` are None when the unit is unknown; ``*_pct`` are
    percent of ``body_height``. Angles are degrees. ``foot_contacts`` counts
    the foot contact intervals detected on the original; ``*_foot_slide`` is
    the extra horizontal slide of a planted foot in the reconstruction (scene
    units, :mod:`mocapcompress.contacts`).

    From the original's metadata (:func:`measure` fills them): ``fps``,
    ``unit_source`` (``"file"``, ``"user"`` or ``"guess"``, see
    :func:`mocapcompress.units.settle_unit`), and what
    :func:`mocapcompress.trim.trim` did: ``first_frame`` (the source frame of
    frame 0), ``source_frames``, ``rest_pose_dropped`` and ``rest_pose`` (None
    when no rest pose test was asked). Filled in by whoever knows them:
    ``seconds`` (time spent selecting keys), ``bytes`` (every file of the
    output) and ``every_frame_bytes`` (the same clip with every frame a key,
    same writer and options).

    ``file_*`` (:func:`with_file_errors`) are the written file's own playback, read back with its
    format's reader, against the same original: what a writer's rounding and thinning added to the
    compression's error shows there. Scene units; None when the file was not read back.
    """

    method: str
    num_frames: int
    num_keys: int
    key_percent: float
    body_height: float
    unit: float | None
    mean_error: float
    rms_error: float
    max_error: float
    worst_frame: int
    worst_joint: str
    mean_error_cm: float | None = None
    rms_error_cm: float | None = None
    max_error_cm: float | None = None
    mean_error_pct: float = 0.0
    rms_error_pct: float = 0.0
    max_error_pct: float = 0.0
    mean_angle_error_deg: float = 0.0
    max_angle_error_deg: float = 0.0
    worst_angle_joint: str = ""
    seconds: float | None = None
    foot_contacts: int = 0
    max_foot_slide: float = 0.0
    mean_foot_slide: float = 0.0
    max_foot_slide_cm: float | None = None
    fps: float | None = None
    unit_source: str | None = None
    first_frame: int = 0
    source_frames: int | None = None
    rest_pose_dropped: bool | None = None
    rest_pose: str | None = None
    bytes: int | None = None
    every_frame_bytes: int | None = None
    file_mean_error: float | None = None
    file_max_error: float | None = None
    file_worst_frame: int | None = None
    file_worst_joint: str | None = None
    file_mean_error_cm: float | None = None
    file_max_error_cm: float | None = None
    file_mean_error_pct: float | None = None
    file_max_error_pct: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class Reference:
    """The original clip as the compression stages and the metrics see it, each part computed once.

    Every stage of :func:`mocapcompress.compression.compress` and :func:`measure`
    compare a reconstruction with these world positions, so the original's
    forward kinematics runs at most once per compression (and not at all when
    nothing asks for it, as in a plain key selection).

    Parameters
    ----------
    clip : Clip
        The original.
    """

    def __init__(self, clip: Clip) -> None:
        self.clip = clip

    @cached_property
    def positions(self) -> NDArray[np.float64]:
        """World joint positions of every frame, shape (F, J, 3), scene units."""
        return kinematics.world_positions(self.clip)

    @cached_property
    def body_height(self) -> float:
        """Largest extent of the first pose, scene units (the scale of ``%`` errors)."""
        return kinematics.body_height(self.clip, self.positions)

    @property
    def unit(self) -> float | None:
        """Metres per scene unit, when known."""
        unit = self.clip.metadata.get("unit")
        return None if unit is None else float(unit)

    @cached_property
    def contacts(self) -> Contacts:
        """Foot contacts of the original (:func:`~mocapcompress.contacts.detect_contacts`)."""
        return detect_contacts(self.clip, self.positions)


#: Frames an :class:`ErrorProbe` keeps at most: its estimate costs a few milliseconds on any clip.
PROBE_FRAMES = 256


@dataclass(frozen=True)
class ErrorProbe:
    """The original at a few evenly spaced frames, to estimate a playback's mean error cheaply.

    A default conversion does not measure its result (a full measurement is a second playback and
    forward kinematics of every frame); a writer that rounds key values still wants to know how far
    the playback already is from the original, so its rounding stays a small share of that. The
    probe keeps the original's world positions at :data:`PROBE_FRAMES` frames at most, so it
    outlives the :class:`Reference` (whose (F, J, 3) positions a long clip frees before the key
    values are built) at a few hundred kB.

    Attributes
    ----------
    frames : ndarray of int, shape (N,)
        Increasing; every frame of a clip of at most :data:`PROBE_FRAMES` frames.
    truth : ndarray, shape (N, J, 3)
        The original's world positions there, scene units.
    body_height : float
        Scene units (:attr:`Reference.body_height`).
    """

    frames: NDArray[np.int64]
    truth: NDArray[np.float64]
    body_height: float

    @classmethod
    def of(cls, reference: Reference, most: int = PROBE_FRAMES, every_frame: bool = False) -> ErrorProbe:
        """The probe of ``reference``'s clip.

        Forward kinematics runs only at the probe's frames, unless the reference has the positions of
        every frame already or ``every_frame`` asks it to compute them (for a caller that will read them
        anyway, such as a measurement): then they are sliced.
        """
        clip = reference.clip
        F = clip.num_frames
        frames = np.unique(np.linspace(0, F - 1, min(F, most)).round().astype(np.int64))
        if every_frame or "positions" in reference.__dict__:  # a slice, no kinematics of its own
            return cls(frames, reference.positions[frames], reference.body_height)
        truth = kinematics.pose_positions(clip.skeleton, clip.rotations[frames], clip.translations[frames],
                                          None if clip.scales is None else clip.scales[frames])
        return cls(frames, truth, kinematics.body_height(clip, truth))  # frames[0] is 0: the first pose

    def mean_error(self, kclip: KeyframedClip) -> float:
        """Mean world joint error of ``kclip``'s playback at the probe's frames, as a fraction of body height."""
        recon = kclip.sample(self.frames)
        positions = kinematics.pose_positions(kclip.skeleton, recon.rotations, recon.translations, recon.scales)
        return float(position_errors(positions, self.truth).mean()) / self.body_height


def position_errors(positions: NDArray[np.float64], truth: NDArray[np.float64]) -> NDArray[np.float64]:
    """World joint position error, shape (N, J): the one distance every stage and metric uses.

    Parameters
    ----------
    positions, truth : ndarray, shape (N, J, 3)
        World positions of a reconstruction and of the original at the same frames.
    """
    d = positions - truth
    # np.linalg.norm's value to the bit (the squares summed in index order), without its generic passes.
    out = d[..., 0] * d[..., 0]
    out += d[..., 1] * d[..., 1]
    out += d[..., 2] * d[..., 2]
    return np.sqrt(out, out=out)


def reconstruction_positions(kclip: KeyframedClip) -> NDArray[np.float64]:
    """World joint positions of ``kclip``'s playback at every original frame, shape (F, J, 3).

    Sampled and run through forward kinematics :data:`_CHUNK` frames at a time, so
    the dense reconstruction never exists at full length.
    """
    out = np.empty((kclip.num_frames, kclip.num_joints, 3))
    for block in _sampled(kclip):
        out[block[0]:block[1]] = _positions(kclip.skeleton, block)
    return out


def reconstruction_errors(kclip: KeyframedClip, reference: Reference) -> NDArray[np.float64]:
    """World joint error of ``kclip``'s playback at every frame and joint, shape (F, J).

    Chunk by chunk: no full-length positions of the reconstruction.
    """
    truth = reference.positions
    out = np.empty((kclip.num_frames, kclip.num_joints))
    for block in _sampled(kclip):
        lo, hi = block[:2]
        out[lo:hi] = position_errors(_positions(kclip.skeleton, block), truth[lo:hi])
    return out


#: A block of a playback: first and end frame, rotations, translations and scales (or None) of its frames.
_Block = tuple[int, int, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]


def _sampled(kclip: KeyframedClip) -> Iterator[_Block]:
    """``kclip.sample()``'s values over the whole timeline, :data:`_CHUNK` frames at a time.

    Linear keys are interpolated here, with each segment's slerp angle computed once
    (:class:`~mocapcompress.rotations.SegmentSlerp`) and no :class:`Clip` built per block (its
    checks cost as much as the interpolation): the same values to the bit, up to the sign of a
    quaternion that ``sample()`` makes continuous, which no position or angle below depends on.
    """
    F, K = kclip.num_frames, kclip.num_keys
    if kclip.interpolation != "linear" or K < 2:
        for lo in range(0, F, _CHUNK):
            hi = min(F, lo + _CHUNK)
            recon = kclip.sample() if (lo, hi) == (0, F) else kclip.sample(np.arange(lo, hi))
            yield lo, hi, recon.rotations, recon.translations, recon.scales
        return
    slerp = rot.SegmentSlerp(kclip.rotations[:-1], kclip.rotations[1:])
    for lo in range(0, F, _CHUNK):
        hi = min(F, lo + _CHUNK)
        i0, i1, t = kclip.segments(np.arange(lo, hi, dtype=np.float64))
        tj = t[:, None, None]
        tr = kclip.translations[i0] + (kclip.translations[i1] - kclip.translations[i0]) * tj
        sc = None if kclip.scales is None else kclip.scales[i0] + (kclip.scales[i1] - kclip.scales[i0]) * tj
        yield lo, hi, slerp.at(i0, t), tr, sc


def _positions(skeleton: Any, block: _Block) -> NDArray[np.float64]:
    """World joint positions of a block of :func:`_sampled`, shape (n, J, 3)."""
    _, _, rotations, translations, scales = block
    return kinematics.pose_positions(skeleton, rotations, translations, scales)


def joint_errors(clip: Clip, recon: Clip, truth: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """World joint position distance per frame and joint between two dense clips, shape (F, J), scene units."""
    truth = kinematics.world_positions(clip) if truth is None else truth
    return position_errors(kinematics.world_positions(recon), truth)


@dataclass(frozen=True)
class ErrorReport:
    """Per-frame detail behind :class:`CompressionStats`.

    Attributes
    ----------
    position : ndarray, shape (F, J)
        World joint position error, scene units.
    angle : ndarray, shape (F, J)
        Local rotation error, degrees (0 for end sites).
    body_height : float
        Largest extent of the first original pose, scene units.
    foot_slide : ndarray, shape (N,)
        Extra horizontal slide of each detected foot contact in the
        reconstruction, scene units (:mod:`mocapcompress.contacts`).
    """

    position: NDArray[np.float64]
    angle: NDArray[np.float64]
    body_height: float
    foot_slide: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


def error_report(clip: Clip, kclip: KeyframedClip, reference: Reference | None = None) -> ErrorReport:
    """Position and angle errors of ``kclip`` against ``clip`` at every original frame.

    ``reference`` is ``Reference(clip)`` when the caller already has it.
    """
    if kclip.num_frames != clip.num_frames:
        raise ValueError(f"the sparse clip spans {kclip.num_frames} frames, the original {clip.num_frames}")
    ref = Reference(clip) if reference is None else reference
    F, J = clip.num_frames, clip.num_joints
    truth = ref.positions
    contacts = ref.contacts
    # Foot slide needs the playback of the contact joints only: those are kept, the rest is measured and dropped.
    feet = np.unique(contacts.joint)
    recon_feet = np.empty((F, feet.size, 3))
    position = np.empty((F, J))
    angle = np.empty((F, J))
    for block in _sampled(kclip):
        lo, hi, rotations = block[:3]
        pos = _positions(kclip.skeleton, block)
        position[lo:hi] = position_errors(pos, truth[lo:hi])
        recon_feet[lo:hi] = pos[:, feet]
        angle[lo:hi] = np.degrees(rot.angle_between(clip.rotations[lo:hi], rotations))
    angle[:, clip.skeleton.is_end] = 0.0
    on_feet = Contacts(np.searchsorted(feet, contacts.joint), contacts.start, contacts.end, contacts.up)
    slide = foot_slide(on_feet, truth[:, feet], recon_feet)
    return ErrorReport(position, angle, ref.body_height, slide)


def measure(clip: Clip, kclip: KeyframedClip, method: str, seconds: float | None = None,
            reference: Reference | None = None) -> CompressionStats:
    """Compare ``kclip.sample()`` with ``clip`` at every original frame.

    Parameters
    ----------
    clip : Clip
        The original.
    kclip : KeyframedClip
        Its sparse version, on the same timeline.
    method : str
        Name recorded in the stats.
    seconds : float, optional
        Time the key selection took.
    reference : Reference, optional
        ``Reference(clip)``, when the caller already has it.
    """
    report = error_report(clip, kclip, reference)
    err = report.position
    f, j = _worst(err)
    unit = clip.metadata.get("unit")
    unit = None if unit is None else float(unit)
    height = report.body_height
    mean, rms, mx = float(err.mean()), float(np.sqrt(np.mean(err**2))), float(err.max())
    cm = (lambda x: 100.0 * x * unit) if unit else (lambda x: None)
    pct = lambda x: 100.0 * x / height  # noqa: E731
    rotating = ~clip.skeleton.is_end
    angle = report.angle[:, rotating] if rotating.any() else np.zeros((clip.num_frames, 1))
    names = [n for n, r in zip(clip.skeleton.names, rotating, strict=True) if r] or [""]
    aj = int(np.argmax(angle.max(axis=0)))
    return CompressionStats(
        method=method,
        num_frames=clip.num_frames,
        num_keys=kclip.num_keys,
        key_percent=100.0 * kclip.num_keys / clip.num_frames,
        body_height=height,
        unit=unit,
        mean_error=mean,
        rms_error=rms,
        max_error=mx,
        worst_frame=int(f),
        worst_joint=clip.skeleton.names[j],
        mean_error_cm=cm(mean),
        rms_error_cm=cm(rms),
        max_error_cm=cm(mx),
        mean_error_pct=pct(mean),
        rms_error_pct=pct(rms),
        max_error_pct=pct(mx),
        mean_angle_error_deg=float(angle.mean()),
        max_angle_error_deg=float(angle.max()),
        worst_angle_joint=names[aj],
        seconds=seconds,
        foot_contacts=int(report.foot_slide.size),
        max_foot_slide=float(report.foot_slide.max(initial=0.0)),
        mean_foot_slide=float(report.foot_slide.mean()) if report.foot_slide.size else 0.0,
        max_foot_slide_cm=cm(float(report.foot_slide.max(initial=0.0))),
        fps=float(clip.fps),
        unit_source=None if unit is None else str(clip.metadata.get("unit:source", "file")),
        first_frame=int(clip.metadata.get("trim:first_frame", 0)),
        source_frames=int(clip.metadata.get("trim:source_frames", clip.num_frames)),
        rest_pose_dropped=None if "trim:dropped" not in clip.metadata else bool(clip.metadata["trim:dropped"]),
        rest_pose=None if "trim:rest_pose" not in clip.metadata else str(clip.metadata["trim:rest_pose"]),
    )


def _worst(err: NDArray[np.float64]) -> tuple[int, int]:
    """Frame and joint of the largest of ``err`` (F, J), the first on ties."""
    f, j = np.unravel_index(int(np.argmax(err)), err.shape)
    return int(f), int(j)


def with_file_errors(stats: CompressionStats, played: KeyframedClip, reference: Reference) -> CompressionStats:
    """``stats`` with its ``file_*`` fields: the written file's own playback against the original.

    Parameters
    ----------
    stats : CompressionStats
        The compression's, measured against ``reference`` (its unit and body height are used).
    played : KeyframedClip
        The written file read back, on the original's skeleton, up axis and unit
        (:func:`mocapcompress.alignment.align_to`).
    reference : Reference
        The original's; its world positions are not computed again.

    Returns
    -------
    CompressionStats
        ``stats`` with the mean and max world joint error of ``played`` at every frame, where and on
        which joint the max is, and their cm and percent-of-height forms.
    """
    err = reconstruction_errors(played, reference)
    f, j = _worst(err)
    mean, mx = float(err.mean()), float(err.max())
    cm = 100.0 * stats.unit if stats.unit else None
    return replace(stats, file_mean_error=mean, file_max_error=mx, file_worst_frame=f,
                   file_worst_joint=played.skeleton.names[j],
                   file_mean_error_cm=None if cm is None else mean * cm,
                   file_max_error_cm=None if cm is None else mx * cm,
                   file_mean_error_pct=100.0 * mean / stats.body_height,
                   file_max_error_pct=100.0 * mx / stats.body_height)


#: Where a unit came from, in words (``unit_source``).
_UNIT_SOURCES = {
    "file": "stored in the file",
    "user": "declared by the user",
    "guess": "guessed from the figure's height (declare it with -o unit=)",
}


def stats_fields(stats: CompressionStats, name: str = "") -> dict[str, Any]:
    """One animation's stats as plain JSON, for ``convert --stats json`` (the keys are a stable interface).

    Distances are in ``error_unit``: ``"cm"`` when the unit is known (from the
    file, the user or a guess: ``unit_source`` says which), else ``"units"``
    (scene units). ``unit`` is metres per scene unit. Frames count the output's
    frames; ``first_frame`` is the source frame of its frame 0.

    Keys: ``name method keys frames key_percent fps first_frame source_frames
    rest_pose_dropped unit unit_source error_unit mean_error rms_error max_error
    max_error_frame max_error_joint mean_error_pct max_error_pct
    mean_angle_error_deg max_angle_error_deg max_angle_error_joint foot_contacts
    max_foot_slide file_mean_error file_max_error file_max_error_frame
    file_max_error_joint file_mean_error_pct file_max_error_pct`` (``*_pct``: percent
    of the body height; ``rest_pose_dropped`` is null when no rest pose test was
    asked; ``file_*``, the written file's own playback read back, null when it was not).
    """
    to_cm = 100.0 * stats.unit if stats.unit else None
    scale = 1.0 if to_cm is None else to_cm

    def file(x: float | None) -> float | None:
        return None if x is None else x * scale

    return {
        "name": name,
        "method": stats.method,
        "keys": stats.num_keys,
        "frames": stats.num_frames,
        "key_percent": stats.key_percent,
        "fps": stats.fps,
        "first_frame": stats.first_frame,
        "source_frames": stats.source_frames,
        "rest_pose_dropped": stats.rest_pose_dropped,
        "unit": stats.unit,
        "unit_source": stats.unit_source,
        "error_unit": "units" if to_cm is None else "cm",
        "mean_error": stats.mean_error * scale,
        "rms_error": stats.rms_error * scale,
        "max_error": stats.max_error * scale,
        "max_error_frame": stats.worst_frame,
        "max_error_joint": stats.worst_joint,
        "mean_error_pct": stats.mean_error_pct,
        "max_error_pct": stats.max_error_pct,
        "mean_angle_error_deg": stats.mean_angle_error_deg,
        "max_angle_error_deg": stats.max_angle_error_deg,
        "max_angle_error_joint": stats.worst_angle_joint,
        "foot_contacts": stats.foot_contacts,
        "max_foot_slide": stats.max_foot_slide * scale,
        "file_mean_error": file(stats.file_mean_error),
        "file_max_error": file(stats.file_max_error),
        "file_max_error_frame": stats.file_worst_frame,
        "file_max_error_joint": stats.file_worst_joint,
        "file_mean_error_pct": stats.file_mean_error_pct,
        "file_max_error_pct": stats.file_max_error_pct,
    }


def _num(x: float, digits: int = 3) -> str:
    """``digits`` significant digits, without an exponent up to a million (1106 cm, not 1.11e+03 cm)."""
    return f"{x:.{digits}g}" if abs(x) < 10 ** digits or abs(x) >= 1e6 else f"{x:.0f}"


def _size(n: int) -> str:
    return f"{n:,} bytes" if n < 10_000 else f"{n / 1024:,.1f} KiB" if n < 10_000_000 else f"{n / 2**20:,.1f} MiB"


def stats_rows(stats: CompressionStats) -> list[tuple[str, str]]:
    """The stats as (label, text) rows, for the CLI table and the HTML report.

    Distances in cm when the unit is known ("(unit guessed)" when it was
    guessed), with the percent of body height and the scene units.
    """
    guessed = " (unit guessed)" if stats.unit_source == "guess" else ""

    def dist(x: float, cm: float | None, pct: float) -> str:
        units = f"{_num(x, 4)} scene units"
        return (f"{_num(cm)} cm{guessed}, {pct:.3g}% of height, {units}" if cm is not None
                else f"{units}, {pct:.3g}% of height (unit unknown: no cm)")

    frames = f"{stats.num_frames}" + (f" at {stats.fps:g} fps" if stats.fps else "")
    if stats.source_frames is not None and stats.source_frames != stats.num_frames:
        last = stats.first_frame + stats.num_frames - 1
        frames += f" (source frames {stats.first_frame}..{last} of {stats.source_frames})"
    if stats.unit:
        how = _UNIT_SOURCES.get(stats.unit_source or "file", stats.unit_source or "")
        unit = f"{stats.unit:g} m per scene unit, {how}"
    else:
        unit = "unknown: no cm figures"
    rows = [
        ("method", stats.method),
        ("keys", f"{stats.num_keys} of {stats.num_frames} frames ({stats.key_percent:.2f}%)"),
        ("frames", frames),
    ]
    if stats.rest_pose is not None:
        rows.append(("rest pose", stats.rest_pose))
    rows += [
        ("unit", unit),
        ("mean error", dist(stats.mean_error, stats.mean_error_cm, stats.mean_error_pct)),
        ("rms error", dist(stats.rms_error, stats.rms_error_cm, stats.rms_error_pct)),
        ("max error", dist(stats.max_error, stats.max_error_cm, stats.max_error_pct)
         + f" at frame {stats.worst_frame}" + (f" (source frame {stats.first_frame + stats.worst_frame})"
                                               if stats.first_frame else "") + f", joint {stats.worst_joint}"),
        ("angle error", f"mean {stats.mean_angle_error_deg:.3g} deg, max {stats.max_angle_error_deg:.3g} deg"
         + (f" (joint {stats.worst_angle_joint})" if stats.worst_angle_joint else "")),
    ]
    if (stats.file_mean_error is not None and stats.file_max_error is not None
            and stats.file_mean_error_pct is not None and stats.file_max_error_pct is not None):
        at = stats.file_worst_frame or 0
        rows.append(("file error", "mean " + dist(stats.file_mean_error, stats.file_mean_error_cm,
                                                  stats.file_mean_error_pct)
                     + "; max " + dist(stats.file_max_error, stats.file_max_error_cm, stats.file_max_error_pct)
                     + f" at frame {at}" + (f" (source frame {stats.first_frame + at})" if stats.first_frame else "")
                     + f", joint {stats.file_worst_joint} (the written file, read back)"))
    if stats.foot_contacts:
        slide = (f"{_num(stats.max_foot_slide_cm)} cm{guessed}" if stats.max_foot_slide_cm is not None
                 else f"{_num(stats.max_foot_slide, 4)} scene units")
        rows.append(("foot slide", f"max {slide} over {stats.foot_contacts} contacts"))
    if stats.seconds is not None:
        rows.append(("time", f"{1000 * stats.seconds:.1f} ms"))
    if stats.bytes is not None:
        size = f"{_size(stats.bytes)} written"
        if stats.every_frame_bytes:
            size += (f", {100 * stats.bytes / stats.every_frame_bytes:.1f}% of the "
                     f"{_size(stats.every_frame_bytes)} the same output takes with every frame a key")
        rows.append(("size", size))
    return rows
