"""glTF 2.0 reader: the joints of one skin, animated by one animation, sampled to a clip.

- Joints: those of the chosen skin, put in topological order; a joint's parent
  is its nearest ancestor node that is also a joint of the skin. Transforms of
  nodes in between (not joints) are folded into the child joint's local
  transform; for a root joint, the transforms of all its ancestors are folded
  in, so world positions are the scene's. See ``docs/formats/gltf.md``.
- Time: samples at ``frame / fps`` from 0 up to the last key of the animation;
  before a channel's first key its first value holds (what players do).
- Output is in metres (``metadata["unit"] = 1.0``).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError, UnsupportedFeatureError
from mocapcompress.model import Clip, KeyframedClip, Skeleton

from ._container import Asset, load
from ._sampler import INTERPOLATIONS, evaluate

__all__ = ["read", "infer_fps", "animations", "animation_label", "skin_layout", "MAX_FRAMES", "MAX_DENSE"]

_PATHS = {"translation": 3, "rotation": 4, "scale": 3}
_COMMON_FPS = (24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 72.0, 90.0, 100.0, 120.0, 240.0)
_MIN_FPS, _FALLBACK_FPS, _GRID_TOL = 24.0, 30.0, 1e-3
_SCALE_TOL = 1e-5
_MIN_QUAT_NORM = 1e-6
MAX_FRAMES = 10**9  # longest timeline (a sparse clip of a few keys may span it)
MAX_DENSE = 1 << 27  # frames x joints evaluated when the keys are off the frame grid (~10 GB of arrays)
_F32_STEP = 2.0**-22  # twice float32's relative spacing: how far a stored key time may sit from its frame


def _off_grid(frames: NDArray[np.float64] | float) -> NDArray[np.bool_]:
    """Key positions (in frames) farther from a whole frame than float32 times and 1e-3 frame allow."""
    f = np.asarray(frames, np.float64)
    return np.abs(f - np.round(f)) > _GRID_TOL + _F32_STEP * np.abs(f)

Channel = tuple[NDArray[np.float64], NDArray[np.float64], str]  # inputs (K,), outputs, interpolation


def _pick(items: list[Any] | None, wanted: str, kind: str, asset: Asset) -> int:
    items = items or []
    if not items:
        plural = "skins" if kind == "skin" else "animations"
        raise UnsupportedFeatureError(f"no {kind}: this file has no {plural}; the glTF reader reads skinned animations",
                                      asset.path)
    if wanted == "":
        return 0
    if wanted.isascii() and wanted.isdigit() and int(wanted) < len(items):
        return int(wanted)
    names = [getattr(it, "name", None) for it in items]
    if wanted in names:
        return names.index(wanted)
    labels = [f"{kind} {i}" for i, n in enumerate(names) if not n]  # the label the animations hook gives
    if wanted in labels:
        return int(wanted.rsplit(" ", 1)[1])
    listed = ", ".join(f"{i}:{n!r}" for i, n in enumerate(names))
    raise FormatError(f"no {kind} {wanted!r}; the file has {listed}", asset.path)


def _parents(asset: Asset) -> list[int]:
    nodes = asset.gltf.nodes or []
    parent = [-1] * len(nodes)
    for i, node in enumerate(nodes):
        for c in node.children or []:
            if not isinstance(c, int) or not 0 <= c < len(nodes):
                raise asset.error(f"nodes[{i}].children refers to node {c}, but there are {len(nodes)}")
            if parent[c] != -1:
                raise asset.error(f"node {c} is a child of both nodes {parent[c]} and {i}")
            parent[c] = i
    return parent


def _chain_to_root(node: int, parent: list[int], asset: Asset) -> list[int]:
    chain = [node]
    while parent[chain[-1]] >= 0:
        chain.append(parent[chain[-1]])
        if len(chain) > len(parent):
            raise asset.error(f"the node hierarchy has a cycle through node {node}")
    return chain[::-1]


def _channels(asset: Asset, anim_index: int) -> dict[int, dict[str, Channel]]:
    anim = asset.gltf.animations[anim_index]
    nodes = asset.gltf.nodes or []
    out: dict[int, dict[str, Channel]] = {}
    for c, ch in enumerate(anim.channels or []):
        where = f"animations[{anim_index}].channels[{c}]"
        path, node = ch.target.path, ch.target.node
        if path not in _PATHS or node is None:
            continue  # morph weights, KHR_animation_pointer: nothing a skeleton has
        if not 0 <= node < len(nodes):
            raise asset.error(f"{where} targets node {node}, but there are {len(nodes)}")
        if nodes[node].matrix is not None:
            raise asset.error(f"{where} animates the {path} of nodes[{node}] ({nodes[node].name!r}), which has a "
                              "'matrix'; glTF only animates nodes given by translation/rotation/scale")
        samplers = anim.samplers or []
        if not 0 <= ch.sampler < len(samplers):
            raise asset.error(f"{where} refers to sampler {ch.sampler}, but there are {len(samplers)}")
        s = samplers[ch.sampler]
        interp = s.interpolation or "LINEAR"
        if interp not in INTERPOLATIONS:
            raise UnsupportedFeatureError(f"{where}: interpolation {interp!r} is not one of {INTERPOLATIONS}",
                                          asset.path)
        inputs = asset.accessor(s.input, f"{where} input")[:, 0]
        outputs = asset.accessor(s.output, f"{where} output")
        if inputs.size == 0 or np.any(np.diff(inputs) <= 0) or not np.all(np.isfinite(inputs)):
            raise asset.error(f"{where}: key times must be finite and strictly increasing")
        want = inputs.size * (3 if interp == "CUBICSPLINE" else 1)
        if outputs.shape != (want, _PATHS[path]):
            raise asset.error(f"{where}: {path} output has shape {outputs.shape}, expected ({want}, {_PATHS[path]})")
        if not np.all(np.isfinite(outputs)):
            k = int(np.argwhere(~np.isfinite(outputs))[0][0])
            raise asset.error(f"{where}: {path} output has a non-finite value at element {k}")
        if path == "rotation":  # non-unit quaternions are normalised when sampled; zero ones have no direction
            values = outputs[1::3] if interp == "CUBICSPLINE" else outputs
            short = np.linalg.norm(values, axis=-1) < _MIN_QUAT_NORM
            if np.any(short):
                raise asset.error(
                    f"{where}: rotation output has a zero-length quaternion at key {int(np.argmax(short))}"
                )
        if path == "rotation" and interp != "CUBICSPLINE":
            outputs = _tame(outputs)  # players normalise; huge components would overflow the norm
        out.setdefault(node, {})[path] = (inputs, outputs, interp)
    if not out:
        raise UnsupportedFeatureError(f"animations[{anim_index}] animates no node translation, rotation or scale",
                                      asset.path)
    return out


def _static_trs(node: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    if node.matrix is not None:
        m = np.asarray(node.matrix, np.float64).reshape(4, 4).T  # column-major in the file
        t, r, s = _decompose(m[None])
        return t[0], r[0], s[0]
    t = np.asarray(node.translation if node.translation is not None else [0.0, 0.0, 0.0], np.float64)
    r = np.asarray(node.rotation if node.rotation is not None else rot.IDENTITY, np.float64)
    s = np.asarray(node.scale if node.scale is not None else [1.0, 1.0, 1.0], np.float64)
    if t.shape != (3,) or r.shape != (4,) or s.shape != (3,) or not np.any(r != 0) or not (
        np.all(np.isfinite(t)) and np.all(np.isfinite(r)) and np.all(np.isfinite(s))
    ):
        raise FormatError(
            f"node {node.name!r}: translation/rotation/scale must be 3/4/3 finite numbers, rotation non-zero"
        )
    return t, _unit(r), s


def _tame(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Non-zero finite quaternions ``(..., 4)`` whose squares would overflow or underflow, scaled to a largest
    component of 1 (the same rotation); ordinary ones untouched, so they normalise to the same bits."""
    m = np.max(np.abs(q), axis=-1, keepdims=True)
    extreme = (m > 1e150) | (m < 1e-150)
    return np.where(extreme, q / np.where(extreme, m, 1.0), q) if np.any(extreme) else q


def _unit(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Non-zero finite quaternions ``(..., 4)`` normalised without overflow (a component of 1e308 squares to inf)."""
    return rot.normalize(_tame(q))


def _node_trs(asset: Asset, n: int, chans: dict[int, dict[str, Channel]], times: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Local translation (N, 3), rotation (N, 4), scale (N, 3) of node ``n`` at ``times``."""
    static = _static_trs(asset.gltf.nodes[n])
    out = []
    for path, value in zip(("translation", "rotation", "scale"), static, strict=True):
        ch = chans.get(n, {}).get(path)
        if ch is None:
            out.append(np.broadcast_to(value, (times.size, value.size)).copy())
        else:
            out.append(evaluate(ch[0], ch[1], ch[2], times, rotation=path == "rotation"))
    return out[0], out[1], out[2]


def _matrix(t: NDArray[np.float64], r: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    m = np.zeros((t.shape[0], 4, 4))
    m[:, :3, :3] = rot.to_matrix(r) * s[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


def _decompose(m: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """TRS of affine matrices (N, 4, 4); a shear (non-uniform scale under a rotation) is approximated."""
    a = m[:, :3, :3]
    s = np.linalg.norm(a, axis=1)
    s[np.linalg.det(a) < 0, 0] *= -1.0  # a reflection: carried by the first scale axis
    r = rot.from_matrix(a / np.where(s == 0, 1.0, s)[:, None, :])
    return m[:, :3, 3].copy(), r, s


def infer_fps(inputs: list[NDArray[np.float64]]) -> float:
    """A frame rate whose grid holds every key time.

    The smallest of the common rates (24, 25, 30, ... 240) and ``1 / shortest
    key spacing`` that is at least 24 and puts every key within 1e-3 frame of
    the grid; otherwise ``1 / shortest spacing`` clamped to [24, 240]; 30 for a
    single key.
    """
    t = np.unique(np.concatenate(inputs))
    gaps = np.diff(t)
    if gaps.size == 0 or gaps.min() <= 0:
        return _FALLBACK_FPS
    natural = 1.0 / float(gaps.min())
    candidates = sorted({*_COMMON_FPS, round(natural, 6)})
    for rate in candidates:
        if rate >= _MIN_FPS and not np.any(_off_grid(t * rate)):
            return float(rate)
    return float(min(max(natural, _MIN_FPS), 240.0))


def _clip_fps(asset: Asset, chans: dict[int, dict[str, Channel]], fps: float, anim_i: int = 0) -> float:
    if fps and fps > 0:
        return float(fps)
    extras = asset.doc.get("asset", {}).get("extras", {})
    # This writer's record per animation (several animations may have different rates), else for the file.
    clips = extras.get("mocapcompress:clips") if isinstance(extras, dict) else None
    if isinstance(clips, list) and len(clips) == len(asset.gltf.animations or []):
        entry = clips[anim_i]
        if isinstance(entry, dict) and isinstance(entry.get("fps"), (int, float)) and entry["fps"] > 0:
            return float(entry["fps"])
    recorded = extras
    recorded = recorded.get("mocapcompress:clip", {}) if isinstance(recorded, dict) else {}
    if isinstance(recorded, dict) and isinstance(recorded.get("fps"), (int, float)) and recorded["fps"] > 0:
        return float(recorded["fps"])
    return infer_fps([ch[0] for node in chans.values() for ch in node.values()])


def _topological(joints: list[int], chains: dict[int, list[int]]) -> list[int]:
    """The skin's joint order when parents come first in it (kept, as writers mean it); else depth-first order."""
    pos = {n: i for i, n in enumerate(joints)}
    ok = all(pos[a] < pos[n] for n in joints for a in chains[n][:-1] if a in pos)
    if ok:
        return joints
    # Sort by the path from the root: a parent's path is a prefix of its children's, so it sorts first.
    return sorted(joints, key=lambda n: chains[n])


def _unique_names(asset: Asset, joints: list[int]) -> tuple[str, ...]:
    raw = [asset.gltf.nodes[n].name or f"node{n}" for n in joints]
    seen: dict[str, int] = {}
    for name in raw:
        seen[name] = seen.get(name, 0) + 1
    return tuple(name if seen[name] == 1 else f"{name}_{n}" for name, n in zip(raw, joints, strict=True))


def read(path: str | Path, *, skin: str = "", animation: str = "", fps: float = 0.0,
         sparse: bool = True, allow_external: bool = False) -> Clip | KeyframedClip:
    """Read one skinned animation; see the module docstring and ``docs/formats/gltf.md``.

    Buffer files are read only from the model's folder unless ``allow_external`` (never a FIFO,
    device or other non-regular file); see ``docs/hardening.md``.
    """
    path = Path(path)
    try:
        return _read(path, skin, animation, fps, sparse, allow_external)
    except FormatError as exc:
        if exc.path is None:
            raise FormatError(exc.message, path) from None
        raise
    except ValueError as exc:  # the model's own checks: non-finite or non-unit values that got through
        raise FormatError(f"the animation does not make a valid clip: {exc}", path) from None


def animation_label(asset: Asset, index: int) -> str:
    """The name of ``animations[index]``, or ``"animation INDEX"`` for an unnamed one (a stable label)."""
    name = getattr(asset.gltf.animations[index], "name", None)
    return name if isinstance(name, str) and name else f"animation {index}"


def animations(path: str | Path, *, allow_external: bool = False, **_options: Any) -> list[str]:
    """Names of the file's animations in file order (unnamed ones labelled, see :func:`animation_label`).

    The reader's other options (``skin``, ``fps``, ...) are accepted and do not change the list.
    """
    path = Path(path)
    asset = load(path, allow_external)
    return [animation_label(asset, i) for i in range(len(asset.gltf.animations or []))]


def skin_layout(asset: Asset, skin_i: int) -> tuple[list[int], list[int], list[list[int]]]:
    """How the reader makes joints of ``skins[skin_i]``.

    Returns
    -------
    joints : list of int
        The node of each clip joint, in the clip's (topological) order.
    joint_parent : list of int
        Each joint's parent joint (index into ``joints``), -1 for a root.
    local_chain : list of list of int
        Per joint, the nodes whose transforms make up its local transform: after its parent
        joint's node down to its own (the last).
    """
    nodes = asset.gltf.nodes or []
    skin_joints = list(asset.gltf.skins[skin_i].joints or [])
    if not skin_joints:
        raise asset.error(f"skins[{skin_i}] has no joints")
    if any(not isinstance(n, int) or not 0 <= n < len(nodes) for n in skin_joints):
        raise asset.error(f"skins[{skin_i}].joints refers to a node that does not exist ({len(nodes)} nodes)")
    parent = _parents(asset)
    chains = {n: _chain_to_root(n, parent, asset) for n in skin_joints}
    joints = _topological(list(dict.fromkeys(skin_joints)), chains)
    jset = set(joints)
    local_chain: list[list[int]] = []
    joint_parent: list[int] = []
    for n in joints:
        up = chains[n][:-1]
        above = [i for i, a in enumerate(up) if a in jset]
        cut = above[-1] + 1 if above else 0
        joint_parent.append(joints.index(up[above[-1]]) if above else -1)
        local_chain.append(chains[n][cut:])
    return joints, joint_parent, local_chain


def _read(path: Path, skin: str, animation: str, fps: float, sparse: bool,
          allow_external: bool) -> Clip | KeyframedClip:
    asset = load(path, allow_external)
    g = asset.gltf
    skin_i = _pick(g.skins, skin, "skin", asset)
    anim_i = _pick(g.animations, animation, "animation", asset)
    joints, joint_parent, local_chain = skin_layout(asset, skin_i)
    chans = _channels(asset, anim_i)

    rate = _clip_fps(asset, chans, fps, anim_i)
    t_end = max(float(ch[0][-1]) for node in chans.values() for ch in node.values())
    last = t_end * rate
    if not last < MAX_FRAMES:
        raise asset.error(
            f"animations[{anim_i}] lasts {t_end:g} s: at {rate:g} fps that is more than {MAX_FRAMES} frames"
        )
    F = (int(math.floor(last)) if _off_grid(last) else int(round(last))) + 1
    # A few-KB file may claim a huge timeline (a last key at 1e6 s): refuse before anything that size exists.
    too_large = timeline_too_large(F, len(joints))
    if too_large is not None:
        raise asset.error(f"animations[{anim_i}] lasts {t_end:g} s at {rate:g} fps: {too_large}")
    # Sparse-exact files are evaluated at their keys only; others at every frame.
    keys = _grid_keys(asset, chans, local_chain, rate, F) if sparse else None
    if keys is None and F * len(joints) > MAX_DENSE:
        raise asset.error(f"animations[{anim_i}] would sample to {F} frames x {len(joints)} joints "
                          f"(at most {MAX_DENSE} joint-frames are evaluated densely)")
    frames = np.arange(F) if keys is None else keys
    times = frames / rate
    if keys is not None:
        # On the grid, interpolate in frame units: float32 key times would otherwise put a key a few
        # 1e-7 s off its frame, and the key values themselves would come back slightly interpolated.
        chans = {n: {p: (np.round(c[0] * rate), c[1], c[2]) for p, c in by.items()} for n, by in chans.items()}
        times = frames.astype(np.float64)

    J = len(joints)
    N = frames.size
    rotations, translations, scales = np.empty((N, J, 4)), np.empty((N, J, 3)), np.empty((N, J, 3))
    rest_r, rest_t = np.empty((J, 4)), np.empty((J, 3))
    cache: dict[tuple[int, bool], tuple[Any, ...]] = {}
    for j, chain in enumerate(local_chain):
        for animated, tt in ((True, times), (False, times[:1])):
            use = chans if animated else {}
            if len(chain) == 1:
                t, r, s = _node_trs(asset, chain[0], use, tt)
            else:
                for n in chain:
                    if (n, animated) not in cache:
                        cache[n, animated] = (_matrix(*_node_trs(asset, n, use, tt)),)
                t, r, s = _decompose(functools.reduce(np.matmul, [cache[n, animated][0] for n in chain]))
            if animated:
                translations[:, j], rotations[:, j], scales[:, j] = t, r, s
            else:
                rest_t[j], rest_r[j] = t[0], r[0]

    has_children = {p for p in joint_parent if p >= 0}
    animated_nodes = set(chans)
    is_end = [j not in has_children and not (set(local_chain[j]) & animated_nodes) for j in range(J)]
    if not (np.all(np.isfinite(rest_t)) and np.all(np.isfinite(rest_r))):  # the Skeleton does not check
        j = int(np.argwhere(~np.isfinite(np.hstack([rest_t, rest_r])))[0][0])
        raise asset.error(f"the rest pose of joint node {joints[j]} is not finite once its nodes are composed")
    skeleton = Skeleton(_unique_names(asset, joints), np.array(joint_parent), rest_t, rot.normalize(rest_r),
                        is_end=np.array(is_end))
    extras = asset.doc.get("asset", {}).get("extras")
    metadata: dict[str, Any] = {
        "unit": 1.0,
        "up_axis": "Y",  # glTF is +Y up by definition
        "up_axis:source": "format",
        "source": path.name,
        "animation": animation_label(asset, anim_i),
        "gltf:skin": g.skins[skin_i].name or skin_i,
        "gltf:animation": g.animations[anim_i].name or anim_i,
        # Provenance: the glTF writer rewrites this very asset (its animation data only) when the file
        # is still there, unchanged, and the clip still has this skin's joints (see _asset.py).
        "gltf:source": str(path.resolve()),
        "gltf:digest": asset.digest,
        "gltf:skin_index": skin_i,
        "gltf:animation_index": anim_i,
        "gltf:allow_external": allow_external,
    }
    if isinstance(extras, dict) and extras:
        metadata["gltf:asset_extras"] = extras
        # A file this tool wrote says it holds a compression: convert keeps its keys (see conversion.py).
        for key in ("compress:method", "compress:stats"):
            if key in extras:
                metadata[key] = extras[key]
    scale_out = None if np.all(np.abs(scales - 1.0) <= _SCALE_TOL) else scales
    rotations = rot.make_continuous(rotations, axis=0)
    if keys is None:
        return Clip(skeleton, rate, rotations, translations, scale_out, metadata)
    return KeyframedClip(skeleton, rate, F, keys, rotations, translations, scale_out, metadata=metadata)


def _grid_keys(asset: Asset, chans: dict[int, dict[str, Channel]], local_chain: list[list[int]], rate: float,
               F: int) -> NDArray[np.int64] | None:
    """Key frames that reproduce the clip exactly, when every channel is LINEAR on the frame grid.

    Folded-in ancestor nodes must be static with a uniform scale, so the joint's
    own slerp/lerp survives the composition. None when the clip is not sparse-exact.
    """
    keys = {0, F - 1}
    for chain in local_chain:
        for n in chain[:-1]:
            s = _static_trs(asset.gltf.nodes[n])[2]
            if n in chans or np.ptp(np.abs(s)) > _SCALE_TOL:
                return None
        for inputs, _, interp in chans.get(chain[-1], {}).values():
            frames = inputs * rate
            snapped = np.round(frames)
            if interp != "LINEAR" or np.any(_off_grid(frames)) or np.any(np.diff(snapped) < 1):
                return None
            keys.update(int(k) for k in np.round(frames) if 0 <= k < F)
    return np.array(sorted(keys), np.int64)
