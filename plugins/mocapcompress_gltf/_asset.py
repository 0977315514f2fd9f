"""Rewriting a source glTF asset with only its animation data replaced (glTF in, glTF out).

A clip the glTF reader read carries its provenance (``metadata["gltf:source"]``, ``"gltf:digest"``,
``"gltf:skin_index"``, ``"gltf:animation_index"``). When that file is still there with the same
bytes (buffer files included) and the clip still has that skin's joints, the writer keeps the
whole document (meshes, materials, textures, images, samplers, skins, nodes, scenes, cameras,
extras, extensions) and replaces, per take, the skin joints' channels of its source animation by
the compressed ones; every other channel of that animation (morph weights, nodes outside the
skin) is kept with its data. Accessors and buffer views only the old channels used are dropped
and the kept views are packed into one buffer with the new animation data (no dead bytes). See
``docs/formats/gltf.md`` ("glTF in, glTF out").
"""

from __future__ import annotations

import copy
import functools
import json
import os
import warnings
from pathlib import Path
from typing import Any
from urllib.parse import quote, unquote

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import KeyframedClip

from . import _document
from ._container import _SCHEME, Asset, load
from ._read import _decompose, _matrix, _static_trs, _unique_names, skin_layout
from ._write import (
    _MESHOPT,
    GENERATOR,
    Prefix,
    _Blob,
    _check_finite,
    _extras,
    add_animation,
    check_takes,
)

__all__ = ["Source", "find_source", "build_asset"]

_TRS = ("translation", "rotation", "scale")
#: Extensions whose objects refer to no accessor or buffer view by index: renumbering those is safe.
_INDEX_FREE = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_punctual", "KHR_mesh_quantization",
               "KHR_animation_pointer", "KHR_xmp", "EXT_lights_image_based", "KHR_node_visibility",
               "EXT_mesh_manifold")
#: Extensions whose accessor / buffer view references this module renumbers.
_RENUMBERED = ("EXT_mesh_gpu_instancing", "KHR_draco_mesh_compression", _MESHOPT)
_UNIFORM_TOL = 1e-5


class Source:
    """A source asset the takes can be written into: the loaded asset and its skin's layout."""

    def __init__(self, asset: Asset, skin: int, nodes: list[int], prefix: Prefix | None,
                 static: dict[str, NDArray[np.float64]]) -> None:
        self.asset = asset
        self.skin = skin
        self.nodes = nodes  # the node of each clip joint
        self.prefix = prefix
        self.static = static  # each joint node's own TRS, (J, C) per path


def _why_not(takes: list[KeyframedClip], unit_scale: float | None) -> tuple[str, Source | None]:
    """Why the takes cannot be written into their source asset ('' and the Source when they can)."""
    metas = [k.metadata for k in takes]
    src = metas[0].get("gltf:source")
    keys = ("gltf:source", "gltf:digest", "gltf:skin_index")
    if any(tuple(m.get(k) for k in keys) != tuple(metas[0].get(k) for k in keys) for m in metas):
        return "the animations come from different glTF files or skins", None
    if any(not isinstance(m.get("gltf:animation_index"), int) for m in metas):
        return "an animation does not say which of the file's animations it is", None
    if unit_scale is not None and float(unit_scale) != float(metas[0].get("unit", 1.0)):
        return f"unit_scale={unit_scale!r} rescales the motion but not the asset's meshes", None
    path = Path(str(src))
    if not path.is_file():
        return f"the source {path} is no longer there", None
    try:
        asset = load(path, bool(metas[0].get("gltf:allow_external", False)))
    except Exception as exc:  # noqa: BLE001 - any failure to reload means: no asset to keep
        return f"the source {path} cannot be read again ({exc})", None
    if asset.digest != metas[0].get("gltf:digest"):
        return f"the source {path} changed since it was read", None
    broken = _broken_refs(asset, [m["gltf:animation_index"] for m in metas])
    if broken:
        return f"the source {path} cannot be rewritten: {broken}", None
    skin = metas[0].get("gltf:skin_index")
    if not isinstance(skin, int) or not 0 <= skin < len(asset.gltf.skins or []):
        return f"the source {path} has no skin {skin!r}", None
    joints, parents, chains = skin_layout(asset, skin)
    sk = takes[0].skeleton
    if list(_unique_names(asset, joints)) != list(sk.names) or list(parents) != [int(p) for p in sk.parents]:
        return f"the skeleton is no longer skins[{skin}] of {path.name} (joints renamed, added or removed)", None
    folded = {n for chain in chains for n in chain[:-1]}
    anims = asset.gltf.animations or []
    for m in metas:
        for ch in anims[m["gltf:animation_index"]].channels or []:
            if ch.target.node in folded and ch.target.path in _TRS:
                return (f"animation {m['gltf:animation_index']} animates node {ch.target.node}, which is not a "
                        "joint but between joints: its motion is folded into the joints"), None
    prefix = _prefix(asset, chains)
    if isinstance(prefix, str):
        return prefix, None
    static: dict[str, list[NDArray[np.float64]]] = {p: [] for p in _TRS}
    for n in joints:
        t, r, s = _static_trs(asset.gltf.nodes[n])
        static["translation"].append(t)
        static["rotation"].append(r)
        static["scale"].append(s)
    return "", Source(asset, skin, joints, prefix, {p: np.array(v) for p, v in static.items()})


def _index_ok(value: Any, n: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < n


def _broken_refs(asset: Asset, anims: list[int]) -> str:
    """What the rewrite would follow that the reader never checked (indices out of range, wrong types), or ''.

    The reader checks only what the chosen skin and animation use; the rewrite also renumbers the
    meshes', images' and skins' references and copies every kept buffer view, so a hostile source
    must not reach it with an index out of range (an IndexError, or a negative index silently
    naming the last accessor) or a view outside its buffer.
    """
    doc = asset.doc
    used = doc.get("extensionsUsed", [])
    if not isinstance(used, list) or not all(isinstance(e, str) for e in used):
        return "extensionsUsed must be a list of names"
    refs, _ = _walk_refs(doc, True)
    n_acc, n_view = len(doc.get("accessors", [])), len(doc.get("bufferViews", []))
    for holder, key, kind in refs:
        idx, n = holder.get(key), n_acc if kind == "accessor" else n_view
        if isinstance(idx, (int, float)) and not _index_ok(idx, n):
            return f"{'an' if kind == 'accessor' else 'a'} {kind} index {idx!r} is out of range (the file has {n})"
    for i, acc in enumerate(doc.get("accessors", [])):
        sparse = acc.get("sparse", {})
        for holder in (acc, sparse.get("indices", {}), sparse.get("values", {})):
            if "bufferView" in holder and not _index_ok(holder["bufferView"], n_view):
                return f"accessors[{i}] refers to bufferView {holder['bufferView']!r}, but there are {n_view}"
    for v, view in enumerate(doc.get("bufferViews", [])):
        if v in asset.decoded:
            continue
        b = view.get("buffer")
        if not _index_ok(b, len(asset.buffers)):
            return f"bufferViews[{v}] refers to buffer {b!r}, but there are {len(asset.buffers)}"
        end = int(view.get("byteOffset", 0)) + int(view["byteLength"])
        if end > len(asset.buffers[b]):
            return f"bufferViews[{v}] ends at byte {end} of buffer {b}, which holds {len(asset.buffers[b])}"
    for a in anims:
        src = doc.get("animations", [])[a]
        samplers = src.get("samplers", [])
        for c, ch in enumerate(src.get("channels", [])):
            if not _index_ok(ch.get("sampler"), len(samplers)):
                return f"animations[{a}].channels[{c}] refers to sampler {ch.get('sampler')!r}, but there are " \
                       f"{len(samplers)}"
        for k, smp in enumerate(samplers):
            if not (_index_ok(smp.get("input"), n_acc) and _index_ok(smp.get("output"), n_acc)):
                return f"animations[{a}].samplers[{k}] refers to an accessor out of range (the file has {n_acc})"
    return ""


def _prefix(asset: Asset, chains: list[list[int]]) -> Prefix | None | str:
    """The static transform folded into each joint (None when none is), or why it cannot be undone."""
    J = len(chains)
    rp, tp, sp = np.tile(rot.IDENTITY, (J, 1)), np.zeros((J, 3)), np.ones(J)
    for j, chain in enumerate(chains):
        if len(chain) < 2:
            continue
        m = functools.reduce(np.matmul, [_matrix(*(v[None] for v in _static_trs(asset.gltf.nodes[n])))
                                         for n in chain[:-1]])
        t, r, s = _decompose(m)
        if np.ptp(s[0]) > _UNIFORM_TOL * max(abs(float(s[0, 0])), 1e-30) or s[0, 0] <= 0:
            return (f"the nodes above joint node {chain[-1]} scale it non-uniformly or mirror it "
                    f"({s[0].tolist()}), which a node's own transform cannot undo")
        rp[j], tp[j], sp[j] = r[0], t[0], float(np.mean(s[0]))
    if not np.any(sp != 1.0) and np.all(tp == 0.0) and np.all(rp == rot.IDENTITY):
        return None
    return rp, tp, sp


def find_source(takes: list[KeyframedClip], unit_scale: float | None) -> Source | None:
    """The asset to rewrite, or None (with a warning saying why, when the takes came from a glTF file)."""
    if "gltf:source" not in takes[0].metadata:
        return None
    why, source = _why_not(takes, unit_scale)
    if source is None:
        why = " ".join(why.splitlines())  # a reason quoting another message stays one line
        warnings.warn(f"glTF writer: {why}; writing a new skinned figure with the animation instead of the "
                      "source asset", UserWarning, stacklevel=4)
    return source


def _walk_refs(doc: dict[str, Any], renumber: bool) -> tuple[list[tuple[Any, Any, str]], bool]:
    """Every place in ``doc`` (outside animations) holding an accessor or buffer view index.

    Returns ``(holder, key, kind)`` triples (``kind`` ``"accessor"`` or ``"bufferView"``) and
    whether every extension in use is one whose references are known.
    """
    refs: list[tuple[Any, Any, str]] = []
    # The reader checks none of these: objects of the wrong type are skipped (they hold no index to renumber).
    for mesh in _objects(doc.get("meshes")):
        for prim in _objects(mesh.get("primitives")):
            attrs = prim.get("attributes", {})
            refs += [(attrs, k, "accessor") for k in (attrs if isinstance(attrs, dict) else ())]
            if "indices" in prim:
                refs.append((prim, "indices", "accessor"))
            for target in _objects(prim.get("targets")):
                refs += [(target, k, "accessor") for k in target]
            draco = _extension(prim, "KHR_draco_mesh_compression")
            if draco is not None and "bufferView" in draco:
                refs.append((draco, "bufferView", "bufferView"))
    for skin in _objects(doc.get("skins")):
        if "inverseBindMatrices" in skin:
            refs.append((skin, "inverseBindMatrices", "accessor"))
    for node in _objects(doc.get("nodes")):
        inst = _extension(node, "EXT_mesh_gpu_instancing")
        if inst is not None:
            attrs = inst.get("attributes", {})
            refs += [(attrs, k, "accessor") for k in (attrs if isinstance(attrs, dict) else ())]
    for image in _objects(doc.get("images")):
        if "bufferView" in image:
            refs.append((image, "bufferView", "bufferView"))
    used = set(doc.get("extensionsUsed", [])) | set(doc.get("extensionsRequired", []))
    known = all(e in _RENUMBERED or e.startswith(_INDEX_FREE) for e in used)
    return refs, known and renumber


def _objects(value: Any) -> list[dict[str, Any]]:
    """The JSON objects of an array (a missing or mistyped array has none)."""
    return [v for v in value if isinstance(v, dict)] if isinstance(value, list) else []


def _extension(obj: dict[str, Any], name: str) -> dict[str, Any] | None:
    exts = obj.get("extensions")
    ext = exts.get(name) if isinstance(exts, dict) else None
    return ext if isinstance(ext, dict) else None


def _image_uris(doc: dict[str, Any], src_dir: Path, out_dir: Path) -> None:
    """Relative image URIs rewritten to name the same files from the output's folder.

    Only the names change: no image is opened (the link is resolved to place it, never followed to
    read). A uri that is not a file name (a NUL byte, too long to resolve) is kept as it is.
    """
    if os.path.realpath(src_dir) == os.path.realpath(out_dir):
        return
    for image in _objects(doc.get("images")):
        uri = image.get("uri")
        if not isinstance(uri, str) or uri[:5].lower() == "data:" or _SCHEME.match(uri) or uri.startswith("/"):
            continue
        try:
            target = (src_dir / unquote(uri)).resolve()
            rel = os.path.relpath(target, out_dir.resolve())
        except (OSError, ValueError):
            continue
        image["uri"] = quote(Path(rel).as_posix())


def build_asset(source: Source, takes: list[KeyframedClip], out_path: Path, *, quantize: bool,
                channel_tolerance: float, meshopt: bool, dry: bool = False,
                extra: dict[str, Any] | None = None) -> tuple[dict[str, Any], bytes, int, dict[str, Any]]:
    """The source document with the takes as its animations, and its one packed buffer.

    Returns
    -------
    doc : dict
        The glTF JSON; ``buffers[0]`` has no ``uri`` yet (the caller sets it or writes a GLB).
    data : bytes
        Buffer 0, padded to 4 bytes (with ``dry``, only the kept source views: the new
        animation data is counted in ``length`` but not laid out).
    length : int
        Buffer 0's byteLength.
    info : dict
        As :func:`mocapcompress_gltf._write.build`'s (``metres_per_unit`` 1).
    """
    check_takes(takes)
    for k in takes:
        _check_finite(k)
    asset = source.asset
    doc = copy.deepcopy(asset.doc)
    scratch = _document.GLTF2()
    blob = _Blob(scratch, meshopt=meshopt and not dry, dry=dry)
    src_anims = doc.get("animations", [])
    joint_nodes = set(source.nodes)
    joint_of = {n: j for j, n in enumerate(source.nodes)}
    new_anims: list[tuple[dict[str, Any], list[dict[str, Any]], Any]] = []
    infos = []
    for take in takes:
        a_i = int(take.metadata["gltf:animation_index"])
        src = src_anims[a_i]
        force: dict[str, set[int]] = {p: set() for p in _TRS}
        kept_channels = []
        for ch in src.get("channels", []):
            node, path = ch["target"].get("node"), ch["target"]["path"]
            if node in joint_nodes and path in _TRS:
                force[path].add(joint_of[node])  # the source animated it: the output does too
            else:
                kept_channels.append(ch)
        firsts = [float(asset.accessor(src["samplers"][ch["sampler"]]["input"], "input")[0, 0])
                  for ch in src.get("channels", []) if ch not in kept_channels]
        lead = int(round(min(firsts) * take.fps)) - int(take.metadata.get("trim:first_frame", 0) or 0) if firsts else 0
        anim, a_info = add_animation(blob, take, 1.0, name=None, quantize=quantize,
                                     channel_tolerance=channel_tolerance, dry=dry, static=source.static,
                                     nodes=source.nodes, prefix=source.prefix, force=force, lead=max(lead, 0),
                                     need_channel=not kept_channels)
        scratch.animations.append(anim)
        new_anims.append((src, kept_channels, anim))
        name = src.get("name")
        infos.append({"name": name if isinstance(name, str) else f"animation {a_i}", **a_info})
    matrix_nodes = {i for i, n in enumerate(doc.get("nodes", [])) if "matrix" in n}
    for _, _, anim in new_anims:
        for ch in anim.channels:
            if ch.target.node in matrix_nodes:
                raise _Refused(f"joint node {ch.target.node} has a 'matrix', so glTF cannot animate it, but the "
                               "compressed animation moves it")
    blob_data = blob.finish()
    new = json.loads(scratch.gltf_to_json(separators=(",", ":"), indent=None))

    # Which accessors and views stay: every one the kept document refers to.
    refs, renumber = _walk_refs(doc, True)
    n_acc, n_view = len(doc.get("accessors", [])), len(doc.get("bufferViews", []))
    keep_acc = np.zeros(n_acc, bool)
    for holder, key, kind in refs:
        if kind == "accessor" and isinstance(holder.get(key), int) and 0 <= holder[key] < n_acc:
            keep_acc[holder[key]] = True
    kept_samplers: list[list[dict[str, Any]]] = []
    for src, kept_channels, _ in new_anims:
        samplers = [copy.deepcopy(src["samplers"][ch["sampler"]]) for ch in kept_channels]
        for s in samplers:
            keep_acc[[s["input"], s["output"]]] = True
        kept_samplers.append(samplers)
    if not renumber:
        keep_acc[:] = True  # an extension may name accessors or views by index: keep all, in place
    if not renumber and not dry:  # (the dry every-frame estimate builds the same document: one warning)
        unknown = sorted(set(doc.get("extensionsUsed", [])) - set(_RENUMBERED))
        warnings.warn(f"glTF writer: {out_path.name}: the source uses {', '.join(unknown)}, which may refer to "
                      "accessors or buffer views by index; the old animation data is kept in the file",
                      UserWarning, stacklevel=4)
    accessors = doc.get("accessors", [])
    keep_view = np.zeros(n_view, bool)
    for i in np.nonzero(keep_acc)[0]:
        acc = accessors[i]
        for holder in (acc, acc.get("sparse", {}).get("indices", {}), acc.get("sparse", {}).get("values", {})):
            if isinstance(holder.get("bufferView"), int):
                keep_view[holder["bufferView"]] = True
    for holder, key, kind in refs:
        if kind == "bufferView" and isinstance(holder.get(key), int) and 0 <= holder[key] < n_view:
            keep_view[holder[key]] = True
    if not renumber:
        keep_view[:] = True
    acc_map = np.cumsum(keep_acc) - 1
    view_map = np.cumsum(keep_view) - 1

    # Pack the kept views (decoded where they were meshopt-compressed) into buffer 0, each at its old
    # offset's residue mod 4 (an accessor's alignment is relative to the buffer).
    data = bytearray()
    views = []
    for v in np.nonzero(keep_view)[0]:
        view = copy.deepcopy(doc["bufferViews"][v])
        if int(v) in asset.decoded:
            raw = asset.decoded[int(v)]
            (view.get("extensions") or {}).pop(_MESHOPT, None)
            if not view.get("extensions"):
                view.pop("extensions", None)
            residue = 0
        else:
            off, n = int(view.get("byteOffset", 0)), int(view["byteLength"])
            raw = asset.buffers[int(view["buffer"])][off:off + n]
            residue = off % 4
        data.extend(b"\0" * ((residue - len(data)) % 4))
        view["buffer"], view["byteLength"] = 0, len(raw)
        view["byteOffset"] = len(data)
        if not view["byteOffset"]:
            del view["byteOffset"]
        data.extend(raw)
        views.append(view)
    data.extend(b"\0" * (-len(data) % 4))
    base, base_views, base_accs = len(data), len(views), int(keep_acc.sum())
    for view in new.get("bufferViews", []):
        ext = (view.get("extensions") or {}).get(_MESHOPT)
        if ext is not None:  # compressed data in the scratch buffer 0, the view itself in its fallback buffer
            ext["byteOffset"] = base + int(ext.get("byteOffset", 0))
            view["buffer"] = 1
        else:
            view["byteOffset"] = base + int(view.get("byteOffset", 0))
        views.append(view)
    length = base + (len(blob_data) if not dry else blob.length)
    if not dry:
        data.extend(blob_data)
    new_accs = new.get("accessors", [])
    for acc in new_accs:
        acc["bufferView"] += base_views

    # Renumber the kept document's references.
    for holder, key, kind in refs:
        idx = holder.get(key)
        if isinstance(idx, int):
            holder[key] = int((acc_map if kind == "accessor" else view_map)[idx])
    out_accs = []
    for i in np.nonzero(keep_acc)[0]:
        acc = copy.deepcopy(accessors[i])
        for holder in (acc, acc.get("sparse", {}).get("indices", {}), acc.get("sparse", {}).get("values", {})):
            if isinstance(holder.get("bufferView"), int):
                holder["bufferView"] = int(view_map[holder["bufferView"]])
        out_accs.append(acc)
    doc["accessors"] = out_accs + new_accs
    doc["bufferViews"] = views

    animations = []
    for (src, kept_channels, _), samplers, new_anim in zip(new_anims, kept_samplers, new.get("animations", []),
                                                           strict=True):
        out = {k: copy.deepcopy(v) for k, v in src.items() if k not in ("channels", "samplers")}
        out_samplers, out_channels = [], []
        for ch, s in zip(kept_channels, samplers, strict=True):
            s["input"], s["output"] = int(acc_map[s["input"]]), int(acc_map[s["output"]])
            out_samplers.append(s)
            out_channels.append({**copy.deepcopy(ch), "sampler": len(out_samplers) - 1})
        for ch in new_anim.get("channels", []):
            s = new_anim["samplers"][ch["sampler"]]
            out_samplers.append({**s, "input": s["input"] + base_accs, "output": s["output"] + base_accs})
            out_channels.append({**ch, "sampler": len(out_samplers) - 1})
        out["channels"], out["samplers"] = out_channels, out_samplers
        animations.append(out)
    doc["animations"] = animations

    buffer0 = {k: v for k, v in (doc.get("buffers") or [{}])[0].items() if k in ("name", "extras")}
    doc["buffers"] = [{**buffer0, "byteLength": length}]
    used = [e for e in doc.get("extensionsUsed", []) if e != _MESHOPT]
    required = [e for e in doc.get("extensionsRequired", []) if e != _MESHOPT]
    if blob.meshopt:
        doc["buffers"].append({"byteLength": blob.fallback_length, "extensions": {_MESHOPT: {"fallback": True}}})
        used, required = used + [_MESHOPT], required + [_MESHOPT]
    for key, names in (("extensionsUsed", used), ("extensionsRequired", required)):
        if names:
            doc[key] = names
        else:
            doc.pop(key, None)
    _image_uris(doc, asset.path.parent, out_path.parent)

    kclip = takes[0]
    info: dict[str, Any] = {"metres_per_unit": 1.0, "unit_from": "metadata",
                            **{k: v for k, v in infos[0].items() if k != "name"}, "animations": infos}
    head = doc.setdefault("asset", {"version": "2.0"})
    extras = head.get("extras") if isinstance(head.get("extras"), dict) else {}
    record = _extras(kclip, 1.0, "metadata", extra or {}, takes)
    for clip_rec, a in zip(record["mocapcompress:clips"], infos, strict=True):
        clip_rec["animation"] = a["name"]
    record["mocapcompress:rewritten_by"] = GENERATOR
    head["extras"] = {**extras, **record}
    return doc, bytes(data), length, info


class _Refused(Exception):
    """The takes cannot go into the source asset after all (said in the message)."""
