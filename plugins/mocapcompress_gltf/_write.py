"""glTF 2.0 writer: a skinned figure and one sparse LINEAR animation of the key poses.

Layout of what is written (see ``docs/formats/gltf.md``):

- nodes ``0..J-1``: one per joint, named after it, in the skeleton's order;
  node TRS is the first key pose (so a constant channel is exactly the node's
  value), in metres. A skeleton with several roots gets one extra untransformed
  node holding them, as glTF skins need a common root.
- a node with the figure mesh and the skin, at the scene root, untransformed
  (glTF ignores a skinned mesh node's own transform).
- the skin: every joint, inverse bind matrices of the skeleton's rest pose
  (``offsets`` and ``rest_rotations``), which is also the pose the mesh is built in.
- one animation: one shared key-time accessor (``keys / fps`` seconds, from 0),
  a rotation channel for every joint whose rotation changes between keys,
  translation and scale channels where those change; LINEAR samplers, or
  CUBICSPLINE for a ``"cubic"`` clip: per key in-tangent, value, out-tangent,
  tangents per second (glTF multiplies them by the key interval itself).
"""

from __future__ import annotations

import base64
import functools
import json
import os
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.errors import MissingDependencyError, MocapError, UnsupportedFeatureError
from mocapcompress.figure import BoneStyle, bone_figure, octahedron, skeleton_extent
from mocapcompress.jsonvalue import json_value
from mocapcompress.model import Clip, KeyframedClip

from ._units import resolve_unit_scale

__all__ = ["write", "encode", "GENERATOR"]

GENERATOR = "mocapcompress gltf writer"
_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_MAX_SIZE_ITERATIONS = 4


def _pygltflib() -> Any:
    try:
        import pygltflib
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingDependencyError("pygltflib", "gltf", "glTF output") from None
    return pygltflib


def _short(values: NDArray[np.float32]) -> list[float]:
    """float32 values as the shortest decimals that read back as the same float32 (smaller JSON)."""
    return [float(np.format_float_positional(v, unique=True, trim="-")) for v in values]


class _Blob:
    """The binary buffer, built view by view with 4-byte alignment (glTF accessor alignment)."""

    def __init__(self, gltf: Any, pygltflib: Any) -> None:
        self.data = bytearray()
        self.gltf = gltf
        self.lib = pygltflib

    def view(self, array: NDArray[Any], target: int | None = None) -> int:
        raw = np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
        self.data.extend(b"\0" * (-len(self.data) % 4))
        self.gltf.bufferViews.append(
            self.lib.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(raw), target=target)
        )
        self.data.extend(raw)
        return len(self.gltf.bufferViews) - 1

    def accessor(self, view: int, offset: int, ctype: int, count: int, kind: str, **extra: Any) -> int:
        # None leaves a default out of the JSON (pygltflib drops None): byteOffset 0, normalized false.
        extra.setdefault("normalized", None)
        self.gltf.accessors.append(
            self.lib.Accessor(bufferView=view, byteOffset=offset or None, componentType=ctype, count=count, type=kind,
                              **extra)
        )
        return len(self.gltf.accessors) - 1

    def padded(self) -> bytes:
        return bytes(self.data) + b"\0" * (-len(self.data) % 4)


def _rest_world(kclip: KeyframedClip, scale: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bind-pose world rotation matrices (J, 3, 3) and positions (J, 3) in metres."""
    sk = kclip.skeleton
    rest = Clip(sk, kclip.fps, sk.rest_rotations[None], sk.offsets[None] * scale)
    world_rot, world_pos = kinematics.world_transforms(rest)
    return rot.to_matrix(world_rot[0]), world_pos[0]


def _inverse_bind_matrices(rmat: NDArray[np.float64], pos: NDArray[np.float64]) -> NDArray[np.float32]:
    """Column-major 4x4 inverses of rigid transforms ``[R | p]``, shape (J, 16), exact last row."""
    J = rmat.shape[0]
    inv = np.zeros((J, 4, 4))
    rt = np.swapaxes(rmat, 1, 2)
    inv[:, :3, :3] = rt
    inv[:, :3, 3] = -np.einsum("jab,jb->ja", rt, pos)
    inv[:, 3, 3] = 1.0
    return np.swapaxes(inv, 1, 2).reshape(J, 16).astype(np.float32)


def _varies(values: NDArray[np.float32]) -> NDArray[np.bool_]:
    """Per joint: does the float32 channel ``(K, J, C)`` change between keys?"""
    return np.any(values != values[:1], axis=(0, 2))


def _add_channels(blob: _Blob, anim: Any, times: int, path: str, values: NDArray[np.float32], joints: list[int],
                  tangents: NDArray[np.float32] | None = None) -> None:
    """One sampler per joint in ``joints``, all outputs in one buffer view (joint-major).

    With ``tangents`` ``(2, K, J, C)`` (in, out) the samplers are CUBICSPLINE
    and each key's output is in-tangent, value, out-tangent (3K elements).
    """
    if not joints:
        return
    K, _, C = values.shape
    if tangents is None:
        per_key = values[:, joints]  # (K, n, C)
        interp, count = "LINEAR", K
    else:
        per_key = np.stack([tangents[0][:, joints], values[:, joints], tangents[1][:, joints]], axis=1)
        per_key = per_key.reshape(3 * K, len(joints), C)  # (3K, n, C): a0 v0 b0 a1 v1 b1 ...
        interp, count = "CUBICSPLINE", 3 * K
    data = np.ascontiguousarray(np.swapaxes(per_key, 0, 1))  # (n, count, C)
    view = blob.view(data)
    kind = {3: "VEC3", 4: "VEC4"}[C]
    lib = blob.lib
    for i, j in enumerate(joints):
        out = blob.accessor(view, i * count * C * 4, _FLOAT, count, kind)
        anim.samplers.append(lib.AnimationSampler(input=times, output=out, interpolation=interp))
        anim.channels.append(
            lib.AnimationChannel(sampler=len(anim.samplers) - 1, target=lib.AnimationChannelTarget(node=j, path=path))
        )


def _add_mesh(blob: _Blob, gltf: Any, kclip: KeyframedClip, rmat: NDArray[np.float64], pos: NDArray[np.float64]) -> int:
    """The figure mesh in the bind pose; returns the mesh index."""
    lib = blob.lib
    parents = kclip.skeleton.parents
    min_length = max(skeleton_extent(pos) * 5e-3, 1e-6)
    figure = bone_figure(parents, pos, BoneStyle.SLIM, min_length)
    if not len(figure):
        # glTF accessors cannot be empty: a skeleton with no bone long enough gets a marker at its first root.
        root = int(np.nonzero(parents < 0)[0][0])
        figure = octahedron(pos[root], max(min_length, 0.05), root, BoneStyle.SLIM)
    verts, owners, tris = figure.points.astype(np.float32), figure.joints, figure.triangles
    V = len(verts)
    jtype, jdt = (_UBYTE, np.uint8) if kclip.num_joints <= 256 else (_USHORT, np.uint16)
    joints = np.zeros((V, 4), jdt)
    joints[:, 0] = owners
    weights = np.zeros((V, 4), np.uint8)
    weights[:, 0] = 255  # normalized: exactly 1.0
    itype, idt = (_UBYTE, np.uint8) if V <= 255 else ((_USHORT, np.uint16) if V <= 65535 else (_UINT, np.uint32))
    pv = blob.view(verts, _ARRAY_BUFFER)
    p_acc = blob.accessor(
        pv, 0, _FLOAT, V, "VEC3", min=[float(x) for x in verts.min(axis=0)], max=[float(x) for x in verts.max(axis=0)]
    )
    j_acc = blob.accessor(blob.view(joints, _ARRAY_BUFFER), 0, jtype, V, "VEC4")
    w_acc = blob.accessor(blob.view(weights, _ARRAY_BUFFER), 0, _UBYTE, V, "VEC4", normalized=True)
    i_acc = blob.accessor(blob.view(tris.astype(idt).ravel(), _ELEMENT_ARRAY_BUFFER), 0, itype, tris.size, "SCALAR")
    attrs = lib.Attributes(POSITION=p_acc, JOINTS_0=j_acc, WEIGHTS_0=w_acc)
    gltf.meshes.append(lib.Mesh(name="figure", primitives=[lib.Primitive(attributes=attrs, indices=i_acc, mode=4)]))
    return len(gltf.meshes) - 1


def _extras(kclip: KeyframedClip, scale: float, how: str, fmt_extra: dict[str, Any]) -> dict[str, Any]:
    meta = kclip.metadata
    out: dict[str, Any] = {}
    for key in ("source", "compress:method", "compress:stats"):
        if key in meta:
            out[key] = meta[key]
    out["mocapcompress:clip"] = {
        "fps": kclip.fps,
        "num_frames": kclip.num_frames,
        "keys": kclip.num_keys,
        "metres_per_unit": scale,
        "unit_from": how,
        "source_unit": meta.get("unit"),
    }
    out.update(fmt_extra)
    return json_value(out)


#: Largest magnitude written (metres or scale factors): float32 holds 3.4e38, JSON min/max must stay finite.
_MAX_FLOAT = 1e30


def _check_finite(kclip: KeyframedClip, scale: float = 1.0) -> None:
    for what, arr, factor in (("rotations", kclip.rotations, 1.0), ("translations", kclip.translations, scale),
                              ("scales", kclip.scales, 1.0), ("offsets", kclip.skeleton.offsets[None], scale)):
        if arr is None:
            continue
        bad = ~(np.abs(arr * factor) <= _MAX_FLOAT)  # NaN, inf, or beyond float32's range
        if bad.any():
            k, j = np.argwhere(bad)[0][:2]
            name = kclip.skeleton.names[j]
            kind = "a non-finite value" if not np.isfinite(arr[k, j]).all() else f"a value beyond {_MAX_FLOAT:g}"
            at = "" if what == "offsets" else f"key {k}, "
            raise MocapError(f"cannot write glTF: {what} has {kind} at {at}joint {name!r}")


def build(kclip: KeyframedClip, *, unit_scale: float | None = None, mesh: bool = True,
          extra: dict[str, Any] | None = None) -> tuple[Any, bytes, dict[str, Any]]:
    """The glTF document and its binary buffer for ``kclip``.

    Returns
    -------
    gltf : pygltflib.GLTF2
        With one buffer whose ``uri`` is unset (the caller sets it or writes a GLB).
    blob : bytes
        The buffer, padded to 4 bytes.
    info : dict
        ``metres_per_unit``, ``unit_from`` and the channel counts.
    """
    if kclip.interpolation not in ("linear", "cubic"):
        raise UnsupportedFeatureError(
            f"the glTF writer writes LINEAR or CUBICSPLINE keys; got {kclip.interpolation!r} interpolation")
    cubic = kclip.interpolation == "cubic"
    if cubic and kclip.num_keys < 2:
        kclip = kclip.sample().keyframed([0])  # CUBICSPLINE needs two keys: one pose is LINEAR
    lib = _pygltflib()
    sk = kclip.skeleton
    J = sk.num_joints
    scale, how = resolve_unit_scale(kclip, unit_scale)
    _check_finite(kclip, scale)
    gltf = lib.GLTF2(asset=lib.Asset(version="2.0", generator=GENERATOR))
    blob = _Blob(gltf, lib)

    rq = kclip.rotations / np.linalg.norm(kclip.rotations, axis=-1, keepdims=True)
    rq32 = rq.astype(np.float32)
    tr32 = (kclip.translations * scale).astype(np.float32)
    sc32 = None if kclip.scales is None else kclip.scales.astype(np.float32)

    roots = [int(j) for j in np.nonzero(sk.parents < 0)[0]]
    for j in range(J):
        node = lib.Node(name=sk.names[j], children=sk.children(j) or [])
        # Defaults (zero translation, identity rotation, unit scale) are left out of the JSON.
        if np.any(tr32[0, j] != 0):
            node.translation = _short(tr32[0, j])
        if np.any(rq32[0, j] != np.float32(rot.IDENTITY)):
            node.rotation = _short(rq32[0, j])
        if sc32 is not None and np.any(sc32[0, j] != 1.0):
            node.scale = _short(sc32[0, j])
        gltf.nodes.append(node)
    scene_nodes = roots
    if len(roots) > 1:
        gltf.nodes.append(lib.Node(name="skeleton", children=roots))
        scene_nodes = [len(gltf.nodes) - 1]
    common_root = scene_nodes[0]

    rmat, pos = _rest_world(kclip, scale)
    ibm_view = blob.view(_inverse_bind_matrices(rmat, pos))
    ibm = blob.accessor(ibm_view, 0, _FLOAT, J, "MAT4")
    gltf.skins.append(lib.Skin(name="skeleton", joints=list(range(J)), inverseBindMatrices=ibm, skeleton=common_root))
    if mesh:
        m = _add_mesh(blob, gltf, kclip, rmat, pos)
        gltf.nodes.append(lib.Node(name="figure", mesh=m, skin=0))
        scene_nodes = scene_nodes + [len(gltf.nodes) - 1]
    gltf.scenes.append(lib.Scene(nodes=scene_nodes))
    gltf.scene = 0

    times = (kclip.keys / kclip.fps).astype(np.float32)
    if np.any(np.diff(times) <= 0):
        raise UnsupportedFeatureError(
            f"the clip is too long for float32 key times at {kclip.fps:g} fps: two keys get the same time"
        )
    t_view = blob.view(times)
    t_acc = blob.accessor(t_view, 0, _FLOAT, len(times), "SCALAR", min=[float(times[0])], max=[float(times[-1])])
    name = Path(str(kclip.metadata.get("source", "clip"))).stem or "clip"
    anim = lib.Animation(name=name)
    cubic = kclip.interpolation == "cubic"
    rt32 = tt32 = st32 = None
    if cubic:
        # KeyframedClip gives a cubic clip every tangent (the scale ones exactly when it has scales).
        r_tan, t_tan, s_tan = kclip.rotation_tangents, kclip.translation_tangents, kclip.scale_tangents
        assert r_tan is not None and t_tan is not None and (s_tan is not None or sc32 is None)
        # Same scaling as the values: unit for rotations (keys are unit), metres for translations.
        rt32 = (r_tan / np.linalg.norm(kclip.rotations, axis=-1, keepdims=True)).astype(np.float32)
        tt32 = (t_tan * scale).astype(np.float32)
        st32 = None if s_tan is None else s_tan.astype(np.float32)

    def animated(values: NDArray[np.float32], tangents: NDArray[np.float32] | None) -> list[int]:
        moving = _varies(values)
        if tangents is not None:
            moving |= np.any(tangents != 0, axis=(0, 1, 3))
        return [int(j) for j in np.nonzero(moving)[0]]

    rot_joints = animated(rq32, rt32)
    tr_joints = animated(tr32, tt32)
    sc_joints = [] if sc32 is None else animated(sc32, st32)
    if not (rot_joints or tr_joints or sc_joints):
        rot_joints = [roots[0]]  # an animation needs a channel: the (constant) root rotation keeps the duration
    _add_channels(blob, anim, t_acc, "rotation", rq32, rot_joints, rt32)
    _add_channels(blob, anim, t_acc, "translation", tr32, tr_joints, tt32)
    if sc32 is not None:
        _add_channels(blob, anim, t_acc, "scale", sc32, sc_joints, st32)
    gltf.animations.append(anim)

    info = {
        "metres_per_unit": scale,
        "unit_from": how,
        "rotation_channels": len(rot_joints),
        "translation_channels": len(tr_joints),
        "scale_channels": len(sc_joints),
    }
    gltf.asset.extras = _extras(kclip, scale, how, extra or {})
    data = blob.padded()
    gltf.buffers.append(lib.Buffer(byteLength=len(data)))
    return gltf, data, info


def _serialise(gltf: Any, data: bytes, suffix: str, embed: bool, bin_name: str) -> tuple[bytes, bytes | None]:
    """Bytes of the main file and of the side ``.bin`` (None when there is none)."""
    if suffix == ".glb":
        gltf.buffers[0].uri = None
        gltf.set_binary_blob(data)
        return b"".join(gltf.save_to_bytes()), None
    if embed:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        side = None
    else:
        gltf.buffers[0].uri = quote(bin_name)  # a URI: spaces and the like percent-encoded
        side = data
    text = gltf.gltf_to_json(separators=(",", ":"), indent=None)
    return text.encode("utf-8"), side


def encode(
    kclip: KeyframedClip,
    suffix: str = ".glb",
    *,
    unit_scale: float | None = None,
    mesh: bool = True,
    embed: bool = False,
    size_ratio: bool = True,
    bin_name: str = "clip.bin",
) -> tuple[bytes, bytes | None, dict[str, Any]]:
    """Encode ``kclip`` in memory.

    With ``size_ratio``, ``asset.extras["mocapcompress:size"]`` records the
    total bytes written (main file plus side buffer), the bytes the same writer
    writes for the reconstruction with every frame a key, and their ratio.

    Returns
    -------
    main : bytes
    side : bytes or None
        The ``.bin`` buffer of a non-embedded ``.gltf``.
    info : dict
        See :func:`build`; with ``bytes``, ``dense_bytes`` and ``size_ratio`` when measured.
    """
    _check_finite(kclip)
    build_clip = functools.partial(build, kclip, unit_scale=unit_scale, mesh=mesh)
    extra: dict[str, Any] = {}
    if size_ratio:
        g, d, info = build_clip()
        main, side = _serialise(g, d, suffix, embed, bin_name)
        dense_bytes = _dense_estimate(kclip, info, len(main) + (len(side) if side is not None else 0), embed)
        # The record changes the file's own size: iterate to the fixed point (a few bytes move).
        size = 0
        for _ in range(_MAX_SIZE_ITERATIONS):
            extra = {"mocapcompress:size": {"bytes": size, "dense_bytes": dense_bytes,
                                            "ratio": dense_bytes / size if size else None}}
            g, d, info = build_clip(extra=extra)
            main, side = _serialise(g, d, suffix, embed, bin_name)
            new = len(main) + (len(side) if side is not None else 0)
            if new == size:
                break
            size = new
        info.update(bytes=size, dense_bytes=dense_bytes, size_ratio=dense_bytes / size)
        return main, side, info
    g, d, info = build_clip()
    main, side = _serialise(g, d, suffix, embed, bin_name)
    info["bytes"] = len(main) + (len(side) if side is not None else 0)
    return main, side, info


def _dense_estimate(kclip: KeyframedClip, info: dict[str, Any], size: int, embed: bool) -> int:
    """Bytes this writer would write for ``kclip.sample()`` with every frame a key.

    Computed from the buffer layout instead of writing that file (which cost
    3.8x the clip's arrays in memory on a million frames): the dense file
    animates the same channels (a channel constant over the keys is constant
    in their reconstruction; tangents count as change), each with ``F`` LINEAR
    samples where this file has ``K`` (``3 K`` for CUBICSPLINE), and its time
    accessor has ``F`` entries. The JSON differs only in the digits of counts
    and offsets (tens of bytes), which the estimate leaves out.
    """
    F, K = kclip.num_frames, kclip.num_keys
    per_sample = 16 * info["rotation_channels"] + 12 * (info["translation_channels"] + info["scale_channels"])
    per_key = 3 * per_sample if kclip.interpolation == "cubic" and K >= 2 else per_sample
    extra = 4 * (F - K) + F * per_sample - K * per_key
    if embed:
        extra = extra * 4 // 3  # base64 in the JSON
    return size + extra


def write(path: str | os.PathLike[str], kclip: KeyframedClip, *, stage: Any, unit_scale: float | None = None,
          mesh: bool = True, embed: bool = False, size_ratio: bool = True) -> None:
    """Write ``kclip`` as ``.glb`` (binary, one file) or ``.gltf`` (JSON, with ``NAME.bin`` or embedded)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".glb", ".gltf"):
        suffix = ".glb"  # an explicit --to gltf with another extension: binary, the single-file form
    bin_path = path.with_suffix(".bin")
    main, side, _ = encode(kclip, suffix, unit_scale=unit_scale, mesh=mesh, embed=embed,
                           size_ratio=size_ratio, bin_name=bin_path.name)
    if side is not None:
        stage(bin_path).write_bytes(side)
    stage(path).write_bytes(main)


def summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``asset.extras`` of a file this writer wrote (for tools and tests), read without pygltflib."""
    raw = Path(path).read_bytes()
    if raw[:4] == b"glTF":
        n = int.from_bytes(raw[12:16], "little")
        doc = json.loads(raw[20 : 20 + n])
    else:
        doc = json.loads(raw)
    return doc.get("asset", {}).get("extras", {})
