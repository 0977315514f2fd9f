"""USD skeletal animation (UsdSkel): reader and sparse writer for .usda, .usdc and .usdz.

Hook implementations only; ``pxr`` (usd-core) is imported inside the read and
write functions, so listing formats or converting BVH to glTF never loads it.
See docs/formats/usd.md.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from mocapcompress import Option, Reader, Writer, hookimpl

_EXTENSIONS = (".usda", ".usdc", ".usdz", ".usd")
_WRITE_EXTENSIONS = (".usda", ".usdc", ".usdz")


def _read_file(path: str | os.PathLike[str], **options: Any) -> Any:
    from ._read import read_usd

    return read_usd(path, **options)


def _write_file(path: str | os.PathLike[str], kclip: Any, *, stage: Any, **options: Any) -> None:
    from ._write import write_usd

    write_usd(Path(path), kclip, stage=stage, **options)


def _sniff(head: bytes) -> bool:
    """usda text, usdc crate, or a zip whose first entry is a USD layer (usdz)."""
    if head.startswith((b"#usda ", b"PXR-USDC")):
        return True
    if head.startswith(b"PK\x03\x04") and len(head) >= 30:
        name_len = int.from_bytes(head[26:28], "little")
        name = head[30 : 30 + name_len].lower()
        return name.endswith((b".usda", b".usdc", b".usd"))
    return False


@hookimpl
def mocap_readers() -> list[Reader]:
    return [
        Reader(
            name="usd",
            extensions=_EXTENSIONS,
            read=_read_file,
            sniff=_sniff,
            options={
                "skeleton": Option(
                    str, "", "prim path of the Skeleton to read (default: the first readable one in traversal order)"
                ),
                "allow_external": Option(
                    bool, False, "follow sublayers, references and payloads outside the model's folder (regular "
                    "files only)"
                ),
                "root_only": Option(bool, False, "compose the root layer alone: no sublayer, reference or payload"),
            },
            description="USD skeletal animation (UsdSkel), via usd-core",
        )
    ]


@hookimpl
def mocap_writers() -> list[Writer]:
    return [
        Writer(
            name="usd",
            extensions=_WRITE_EXTENSIONS,
            write=_write_file,
            options={
                "up_axis": Option(str, "", "stage upAxis, Y or Z (default: the clip's up axis, else Y); another "
                                  "axis than the clip's turns the figure to stand along it"),
                "meters_per_unit": Option(float, 0.0, "stage metersPerUnit (default: the clip's unit, else 0.01)"),
                "mesh": Option(bool, True, "add a simple skinned figure mesh so viewers show the motion"),
            },
            many_animations=True,  # one SkelAnimation per take, the skeleton bound to the first
            records_stats=False,  # the stage records the method only: a second write would be the same file
            description="UsdSkel SkelRoot/Skeleton/SkelAnimation with key-frame time samples, via usd-core",
        )
    ]
