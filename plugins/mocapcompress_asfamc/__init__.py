"""Acclaim ASF/AMC readers (the CMU motion capture database's native format).

Hook implementations only: the parsers (``_read.py`` and the modules it uses) are imported when
an ASF or AMC file is read, so registering the format costs no parsing code.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from mocapcompress import Option, Reader, hookimpl

from ._sniff import CMU_FPS, default_skeleton, sniff_amc, sniff_asf

if TYPE_CHECKING:
    from mocapcompress.model import Clip

__all__ = ["mocap_readers", "read_amc", "read_asf"]


def read_amc(path: Any, **options: Any) -> Clip:
    """:func:`._read.read_amc`, imported on the first read."""
    from ._read import read_amc as read

    return read(path, **options)


def read_asf(path: Any, **options: Any) -> Clip:
    """:func:`._read.read_asf`, imported on the first read."""
    from ._read import read_asf as read

    return read(path, **options)


_FPS = Option(float, CMU_FPS, "frames per second (AMC stores none; 120 is the CMU capture rate)")
_UNIT = Option(str, "", "declare the unit: cm, mm, m, inch or metres per unit (default: the ASF's :units length)")
_UP = Option(str, "", "declare the up axis: Y or Z (default: guessed from the rest pose)")


@hookimpl
def mocap_readers() -> list[Reader]:
    return [
        Reader(
            name="amc",
            extensions=(".amc",),
            read=read_amc,
            sniff=sniff_amc,
            side_files=lambda path: [default_skeleton(path)],
            options={
                "skeleton": Option(str, "", "ASF skeleton file (default: SUBJECT.asf beside SUBJECT_TRIAL.amc)"),
                "fps": _FPS,
                "unit": _UNIT,
                "up": _UP,
            },
            description="Acclaim motion (AMC) with its ASF skeleton",
        ),
        Reader(
            name="asf",
            extensions=(".asf",),
            read=read_asf,
            sniff=sniff_asf,
            options={"fps": _FPS, "unit": _UNIT, "up": _UP},
            description="Acclaim skeleton (ASF) alone, as a one-frame rest pose",
        ),
    ]
