"""The ``amc`` and ``asf`` readers: pairing, units and metadata around the parsers."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError
from mocapcompress.model import Clip
from mocapcompress.units import declared_scene, with_scene

from ._amc import parse_amc
from ._asf import Asf, parse_asf
from ._convert import INCH, to_clip
from ._sniff import CMU_FPS, default_skeleton, sniff_amc, sniff_asf

__all__ = ["read_amc", "read_asf", "find_skeleton", "sniff_amc", "sniff_asf", "CMU_FPS"]

def find_skeleton(amc: Path, skeleton: str = "") -> Path:
    """The ASF for ``amc``: ``skeleton`` if given, else ``SUBJECT.asf`` beside ``SUBJECT_TRIAL.amc``.

    The subject is the file name up to the first underscore (CMU naming:
    ``02_01.amc`` uses ``02.asf``). A relative ``skeleton`` is taken as given
    (relative to the working directory), as the CLI passes it.
    """
    if skeleton:
        path = Path(skeleton)
        if not path.is_file():
            raise FormatError(f"skeleton file {path} does not exist", amc)
        return path
    path = default_skeleton(amc)
    subject = path.stem
    if not path.is_file():
        # Case-insensitive file systems aside, accept SUBJECT.ASF too.
        upper = amc.with_name(subject + ".ASF")
        if upper.is_file():
            return upper
        raise FormatError(
            f"no skeleton for this motion: {path.name} is not beside it; pass --skeleton FILE.asf", amc
        )
    return path


def _metadata(asf: Asf) -> dict[str, object]:
    length = asf.length_unit
    return {
        # CMU ASF lengths are inches times the :units length multiplier (0.45).
        "unit": INCH / length,
        "unit:source": "file",
        "unit:how": f"ASF length {length:g}: 1 unit = 1/{length:g} inch",
        "asf:name": asf.name,
        "asf:version": asf.version,
        "asf:units": dict(asf.units),
        "asf:documentation": asf.documentation,
        "asf:skeleton": os.path.basename(asf.path),
    }


def read_amc(path: str | os.PathLike[str], skeleton: str = "", fps: float = CMU_FPS, unit: str = "",
             up: str = "") -> Clip:
    """Read an AMC motion with its ASF skeleton into a dense :class:`Clip`.

    Parameters
    ----------
    path : str or PathLike
        The ``.amc`` file.
    skeleton : str, optional
        The ``.asf`` file; by default ``SUBJECT.asf`` beside ``SUBJECT_TRIAL.amc``.
    fps : float
        Frames per second (AMC does not store one); 120, the CMU rate, by default.
    unit : str
        ``cm``, ``mm``, ``m``, ``inch`` or metres per unit, overriding the ASF's ``:units length``.
    up : str
        ``Y`` or ``Z``; by default guessed from the rest pose (CMU files are Y-up).
    """
    declared = declared_scene(unit, up, "reader 'amc'")
    path = Path(path)
    if not (np.isfinite(fps) and fps > 0):
        raise FormatError(f"fps must be a positive number, got {fps!r}", path)
    asf = parse_asf(find_skeleton(path, skeleton))
    channels = {"root": asf.root.order, **{name: b.dof for name, b in asf.bones.items()}}
    amc = parse_amc(path, channels, skeleton=Path(asf.path).name)
    # Frames come from lines, so the file's size bounds them; the clip built from them is ~50x larger.
    too_large = timeline_too_large(amc.num_frames, len(asf.bones) + 1)
    if too_large is not None:
        raise FormatError(too_large, path)
    degrees = asf.degrees if amc.degrees is None else amc.degrees
    meta = _metadata(asf)
    meta.update({
        "source": path.name,
        "amc:first_frame": int(amc.frame_numbers[0]),
        "amc:fully_specified": amc.fully_specified,
        "amc:angle": "deg" if degrees else "rad",
    })
    return with_scene(_to_clip(path, asf, amc.values, fps, degrees, meta), declared)


def read_asf(path: str | os.PathLike[str], fps: float = CMU_FPS, unit: str = "", up: str = "") -> Clip:
    """Read an ASF skeleton alone as a one-frame clip in its rest pose (for ``info``); ``unit`` and ``up`` as
    :func:`read_amc`'s."""
    declared = declared_scene(unit, up, "reader 'asf'")
    path = Path(path)
    asf = parse_asf(path)
    values = {"root": np.zeros((1, len(asf.root.order)))}
    values.update({name: np.zeros((1, len(b.dof))) for name, b in asf.bones.items()})
    meta = {**_metadata(asf), "source": path.name}
    return with_scene(_to_clip(path, asf, values, fps, asf.degrees, meta), declared)


def _to_clip(path: Path, asf: Asf, *args: object) -> Clip:
    """:func:`to_clip`, with the model's own checks (non-finite results of finite input) as a FormatError."""
    try:
        return to_clip(asf, *args)  # type: ignore[arg-type]
    except ValueError as exc:
        raise FormatError(f"the motion does not make a valid clip: {exc}", path) from None
