"""Acclaim ASF/AMC readers (the CMU motion capture database's native format)."""

from __future__ import annotations

from mocapcompress import Option, Reader, hookimpl

from ._read import CMU_FPS, default_skeleton, read_amc, read_asf, sniff_amc, sniff_asf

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
