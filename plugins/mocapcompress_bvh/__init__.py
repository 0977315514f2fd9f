"""BVH (Biovision Hierarchy) reader and writer, registered like any third-party plugin.

Hook implementations only; the work is in ``_read.py``, ``_write.py`` and the modules they use,
imported when a BVH file is read or written: registering the format (every command does) costs
no NumPy parsing code, and a BVH -> glTF conversion never loads the BVH writer.
See ``docs/formats/bvh.md`` for conventions, options and the sparse-BVH sidecar.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from mocapcompress.host.hookspecs import Option, Reader, Writer, hookimpl

from ._sniff import sidecar_path, sniff

if TYPE_CHECKING:
    from mocapcompress.model import Clip, KeyframedClip

__all__ = ["mocap_readers", "mocap_writers", "read_bvh", "write_bvh", "sniff"]


def read_bvh(path: Path, **options: Any) -> Clip | KeyframedClip:
    """:func:`._read.read_bvh`, imported on the first read."""
    from ._read import read_bvh as read

    return read(path, **options)


def write_bvh(path: Path, kclip: Any, *, stage: Any, **options: Any) -> None:
    """:func:`._write.write_bvh`, imported on the first write."""
    from ._write import write_bvh as write

    write(path, kclip, stage=stage, **options)


def _side_files(path: Path) -> list[Path]:
    return [sidecar_path(path)]


@hookimpl
def mocap_readers() -> list[Reader]:
    return [
        Reader(
            name="bvh",
            extensions=(".bvh",),
            read=read_bvh,
            sniff=sniff,
            side_files=_side_files,
            options={
                "lenient": Option(bool, False, "accept a 'Frames:' count that disagrees with the data (warns)"),
                "keys": Option(str, "", "sidecar path (default: NAME.keys.json beside the file, if present)"),
                "sparse": Option(
                    bool, True, "use the sidecar to rebuild the sparse clip; false reads the poses as stored"
                ),
                "unit": Option(str, "", "declare the unit: cm, mm, m, inch or metres per unit (default: guessed)"),
                "up": Option(str, "", "declare the up axis: Y or Z (default: guessed from the rest pose)"),
            },
            description="Biovision Hierarchy; sparse with a NAME.keys.json sidecar",
        )
    ]


@hookimpl
def mocap_writers() -> list[Writer]:
    return [
        Writer(
            name="bvh",
            extensions=(".bvh",),
            write=write_bvh,
            options={
                "dense": Option(bool, False, "write every source frame reconstructed from the keys, no sidecar"),
            },
            description="Biovision Hierarchy: key poses + NAME.keys.json sidecar, or dense=true",
        )
    ]
