"""glTF 2.0 (.glb/.gltf) writer and reader for mocapcompress (hook implementations only).

The work is in :mod:`._write` (writer; the figure's geometry is :mod:`mocapcompress.figure`),
:mod:`._read` (reader), :mod:`._units` (metres per scene unit). pygltflib is imported
only when a glTF file is actually read; the writer prints its JSON with :mod:`._document`.
"""

from __future__ import annotations

from typing import Any

from mocapcompress import Option, Reader, Writer, hookimpl

__all__ = ["mocap_writers", "mocap_readers", "encoded_size", "resolve_unit_scale", "asset_extras"]

WRITER_OPTIONS = {
    "unit_scale": Option(float, None, "metres per scene unit; overrides metadata['unit'] and the height heuristic"),
    "mesh": Option(bool, True, "include the skinned figure mesh (a bone shape per joint) so viewers show the motion"),
    "embed": Option(bool, False, ".gltf only: embed the buffer as a base64 data URI instead of a side NAME.bin"),
    "size_ratio": Option(
        bool, True, "record in asset.extras the file size against the same clip with every frame a key"
    ),
    "quantize": Option(bool, True, "LINEAR rotations as normalized shorts (8 bytes a key); false: float32"),
    "channel_tolerance": Option(
        float, 1e-3, "per-channel key removal: largest joint displacement a dropped key may cause, as a fraction "
        "of body height (0 keeps every key in every animated channel)"
    ),
    "meshopt": Option(
        bool, False, "compress the buffers with EXT_meshopt_compression (a required extension: players need its "
        "decoder); the figure mesh is then quantized too"
    ),
    "mesh_quantization": Option(
        bool, False, "figure mesh positions as 14-bit values in 16-bit integers (KHR_mesh_quantization, a "
        "required extension): 4 bytes less a vertex"
    ),
}

READER_OPTIONS = {
    "skin": Option(str, "", "skin to read, by name or index (default: the first skin)"),
    "animation": Option(str, "", "animation to read, by name or index (default: the first animation)"),
    "fps": Option(float, 0.0, "sampling rate; 0 = the writer's recorded rate, else inferred from the key times"),
    "sparse": Option(
        bool, True, "return the keys themselves (a KeyframedClip) when every sampler is LINEAR on the frame grid"
    ),
    "allow_external": Option(
        bool, False, "read buffer files outside the model's folder too (still only regular files: never a FIFO "
        "or device)"
    ),
}


def _write_file(path: Any, kclip: Any, *, stage: Any, **options: Any) -> None:
    from ._write import write

    write(path, kclip, stage=stage, **options)


def _read_file(path: Any, **options: Any) -> Any:
    from ._read import read

    return read(path, **options)


def _animations(path: Any, **options: Any) -> list[str]:
    from ._read import animations

    return animations(path, **options)


def _side_files(path: Any) -> list[Any]:
    from pathlib import Path

    from ._container import buffer_files

    return buffer_files(Path(path))


def _sniff(head: bytes) -> bool:
    if head[:4] == b"glTF":
        return True
    text = head.lstrip()
    if not text.startswith(b"{"):
        return False
    # pygltflib (like other writers) may put "asset" after kilobytes of accessors: any two glTF-only keys do.
    keys = (b'"asset"', b'"accessors"', b'"bufferViews"', b'"componentType"', b'"scenes"', b'"skins"')
    return sum(k in text for k in keys) >= 2


def encoded_size(kclip: Any, suffix: str = ".glb", **options: Any) -> int:
    """Bytes the glTF writer writes for ``kclip`` (main file plus side ``.bin``), without writing."""
    from ._write import encode

    main, side, _ = encode(kclip, suffix, **{"size_ratio": False, **options})
    return len(main) + (len(side) if side is not None else 0)


def asset_extras(path: Any) -> dict[str, Any]:
    """``asset.extras`` of a .glb/.gltf (this writer's ``mocapcompress:size`` record among them), without pygltflib."""
    from ._write import summary

    return summary(path)


def resolve_unit_scale(kclip: Any, unit_scale: float | None = None) -> tuple[float, str]:
    """Metres per scene unit the writer uses for ``kclip``, and how it was found (see :mod:`._units`)."""
    from ._units import resolve_unit_scale as resolve

    return resolve(kclip, unit_scale)


@hookimpl
def mocap_writers() -> list[Writer]:
    return [
        Writer(
            name="gltf",
            extensions=(".glb", ".gltf"),
            write=_write_file,
            options=WRITER_OPTIONS,
            up_axis="Y",  # glTF is +Y up by definition: the host turns a Z-up clip's roots before writing
            many_animations=True,  # one glTF animation per take, sharing one skin
            description="glTF 2.0 skinned figure with sparse LINEAR animations (.glb, or .gltf with .bin); a clip "
            "read from glTF rewrites its source asset's animation data only",
        )
    ]


@hookimpl
def mocap_readers() -> list[Reader]:
    return [
        Reader(
            name="gltf",
            extensions=(".glb", ".gltf"),
            read=_read_file,
            sniff=_sniff,
            side_files=_side_files,
            animations=_animations,
            options=READER_OPTIONS,
            description="glTF 2.0 skinned animation (LINEAR, STEP, CUBICSPLINE), sampled to a clip",
        )
    ]
