"""Scene units: what a metre is in a clip whose format does not say.

``metadata["unit"]`` (metres per scene unit) is authoritative when a reader
sets it (ASF/AMC, USD, glTF, or a reader's ``unit=`` option). Otherwise
:func:`settle_unit` (called once after every read) guesses it with
:func:`guess_unit` from the figure's standing height (:func:`standing_height`)
and says so in ``metadata["unit:source"] = "guess"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TypeVar

import numpy as np

from mocapcompress.errors import OptionError
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import (
    SAMPLE_FRAMES,
    guess_clip_up_axis,
    parse_up_axis,
    reference_joints,
    rest_figure,
    sample_poses,
    up_axis_of,
)

__all__ = ["HUMAN_HEIGHT_M", "COMMON_UNITS", "UNIT_NAMES", "UNIT_SOURCES", "known_unit", "parse_unit",
           "declared_scene", "with_scene", "standing_height", "guess_unit", "settle_unit"]

#: Height assumed for a skeleton whose unit is unknown (an adult human).
HUMAN_HEIGHT_M = 1.7

#: Units capture files are commonly in, metres per unit, tried before an exact fit.
#: "CMU units" is the CMU database's (ASF ``length 0.45``: 1/0.45 inch), which its BVH conversions keep.
COMMON_UNITS = {"m": 1.0, "cm": 0.01, "in": 0.0254, "mm": 0.001, "CMU units (1/0.45 in)": 0.0254 / 0.45}

C = TypeVar("C", Clip, KeyframedClip)

# A candidate unit is accepted when it makes the figure this tall (metres).
_PLAUSIBLE = (1.0, 2.5)

#: The names a ``unit=`` reader option accepts, metres per unit (a positive number is metres per unit too).
UNIT_NAMES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "in": 0.0254}


def parse_unit(value: object, what: str) -> float:
    """Metres per unit from a ``unit=`` option: ``m``, ``cm``, ``mm``, ``inch`` (``in``) or a positive number.

    Raises
    ------
    OptionError
        One line naming ``what`` (``"reader 'bvh': option unit"``) and the accepted forms.
    """
    text = str(value).strip().lower()
    if text in UNIT_NAMES:
        return UNIT_NAMES[text]
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise OptionError(f"{what}={value!r} must be cm, mm, m, inch or a positive number of metres per unit")
    return number


def known_unit(clip: Clip | KeyframedClip) -> float | None:
    """``metadata["unit"]`` when it is a finite positive number, else None."""
    unit = clip.metadata.get("unit")
    try:
        value = float(unit)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) and value > 0 else None


def declared_scene(unit: str, up: str, owner: str) -> dict[str, object]:
    """The metadata that ``unit=`` and ``up=`` reader options declare (source ``"user"``); {} for neither.

    For readers of formats that store neither (BVH, ASF/AMC): ``owner`` names
    the reader in messages (``"reader 'bvh'"``).

    Raises
    ------
    OptionError
        One line naming the option and its accepted forms.
    """
    meta: dict[str, object] = {}
    if str(unit).strip():
        meta.update({"unit": parse_unit(unit, f"{owner}: option unit"), "unit:source": "user",
                     "unit:how": f"declared with -o unit={str(unit).strip()}"})
    if str(up).strip():
        try:
            axis = parse_up_axis(up, f"{owner}: option up")
        except ValueError as exc:
            raise OptionError(str(exc)) from None
        meta.update({"up_axis": axis, "up_axis:source": "user", "up_axis:how": f"declared with -o up={axis}"})
    return meta


def with_scene(clip: C, *declared: Mapping[str, object]) -> C:
    """``clip`` with the unit and up axis ``declared`` (later mappings win: a sidecar's record, then the
    reader's options, :func:`declared_scene`), the up axis guessed from the rest pose as the clip stands
    it when none declares one; the unit is left to :func:`settle_unit`.

    For readers of formats that store neither (BVH, ASF/AMC).
    """
    meta: dict[str, object] = {}
    for entries in declared:
        meta.update(entries)
    if "up_axis" not in meta and "up_axis" not in clip.metadata:
        axis, how = guess_clip_up_axis(clip)
        meta.update({"up_axis": axis, "up_axis:source": "guess", "up_axis:how": how})
    return clip.with_metadata(**meta)


def standing_height(clip: Clip | KeyframedClip) -> tuple[float, str]:
    """The figure's standing height in scene units (feet to head), and how it was measured.

    A skeleton whose rest pose reads as a standing figure
    (:func:`mocapcompress.orientation.rest_figure`: a mirror plane, taller
    than deep) gives its rest height along its own vertical: the capture's
    crouches, jumps and raised arms do not change it, nor does the up axis.
    Otherwise, or when that height is not within a factor 2 of the clip's
    median largest extent (the rest pose is no standing pose), the median over up to
    :data:`~mocapcompress.orientation.SAMPLE_FRAMES` poses spread over the
    clip of the extent along its up axis (:func:`~mocapcompress.orientation.up_axis_of`);
    a clip flat along it takes the median largest extent. Reference roots on
    the floor (:func:`~mocapcompress.orientation.reference_joints`) are left
    out; end sites (head top, toe tips) count. Forward kinematics runs on the
    sampled poses only, so any length of clip costs the same.

    Returns
    -------
    height : float
        Scene units, >= 0 (0 for a degenerate figure).
    how : str
    """
    body = ~reference_joints(clip.skeleton)
    poses = sample_poses(clip, SAMPLE_FRAMES)[:, body]  # (n, B, 3)
    up = "XYZ".index(up_axis_of(clip))
    along = poses[..., up]
    clip_h = float(np.median(along.max(axis=1) - along.min(axis=1)))
    n = poses.shape[0]
    poses_n = f"{n} pose{'s' if n != 1 else ''}"
    extent = float(np.median((poses.max(axis=1) - poses.min(axis=1)).max(axis=1)))
    fig = rest_figure(clip.skeleton)
    if not isinstance(fig, str):
        # Whatever the up axis, a clip of a standing rest pose spans about its height (arm span, a lying pose).
        if extent <= 0 or 0.5 <= fig.height / extent <= 2.0:
            return fig.height, f"rest pose, feet to head; {poses_n} along {'XYZ'[up]}: median {clip_h:.4g}"
        why = f"the rest pose's {fig.height:.4g} is far from the clip's extent {extent:.4g}"
    else:
        why = fig
    if clip_h > 0:
        return clip_h, f"median height along {'XYZ'[up]} over {poses_n}: {why}"
    return extent, f"median largest extent over {poses_n}, flat along {'XYZ'[up]}: {why}"


def guess_unit(clip: Clip | KeyframedClip) -> tuple[float, str]:
    """Metres per scene unit for a clip of unknown unit, and what was assumed.

    The figure's standing height ``h`` (:func:`standing_height`) is taken as a
    human figure's: the common unit (m, cm, in, mm, CMU units) that makes it 1
    to 2.5 m tall, closest to 1.7 m on a log scale; if none does, ``1.7 / h``
    (the figure is made 1.7 m tall); a degenerate figure keeps 1.

    Returns
    -------
    scale : float
        Metres per scene unit, finite and positive.
    how : str
        A sentence saying what was assumed, for ``info``, stats and file extras.
    """
    h, measured = standing_height(clip)
    if not h > 0:
        return 1.0, f"heuristic: degenerate figure ({measured}), unit assumed metres"
    fits = {n: s for n, s in COMMON_UNITS.items() if _PLAUSIBLE[0] <= h * s <= _PLAUSIBLE[1]}
    if fits:
        name = min(fits, key=lambda n: abs(math.log(h * fits[n] / HUMAN_HEIGHT_M)))
        s = fits[name]
        return s, f"heuristic: unit unknown, figure {h:.4g} units tall ({measured}) taken as {name} ({h * s:.3g} m)"
    s = HUMAN_HEIGHT_M / h
    return s, f"heuristic: unit unknown, figure {h:.4g} units tall ({measured}) scaled to {HUMAN_HEIGHT_M} m"


#: Where a clip's ``metadata["unit"]`` came from, in ``metadata["unit:source"]``.
UNIT_SOURCES = ("file", "user", "guess")


def settle_unit(clip: Clip | KeyframedClip) -> Clip | KeyframedClip:
    """``clip`` with its one unit decision made: the unit it has, or :func:`guess_unit`'s, reported as a guess.

    Sets ``metadata["unit"]`` (metres per scene unit), ``metadata["unit:source"]``
    (one of :data:`UNIT_SOURCES`) and ``metadata["unit:how"]`` (a sentence).
    A clip that has a unit keeps it; ``unit:source`` defaults to ``"file"``.
    """

    unit = known_unit(clip)
    if unit is not None:
        if clip.metadata.get("unit:source") in UNIT_SOURCES:
            return clip
        return clip.with_metadata(**{"unit:source": "file"})
    with np.errstate(invalid="ignore"):  # a clip with NaN values gets a guess here and its refusal from the writer
        scale, how = guess_unit(clip)
    return clip.with_metadata(**{"unit": scale, "unit:source": "guess", "unit:how": how})
