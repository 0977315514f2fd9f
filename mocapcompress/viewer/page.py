"""Build the viewer page: one self-contained HTML file comparing an original clip with its compression.

The page holds everything it needs, so it works from ``file://`` with no network:

- the pinned three.js modules (core, GLTFLoader, OrbitControls and the two
  utilities GLTFLoader imports), gzipped and base64-encoded; a small classic
  script decompresses them into ``blob:`` URLs and an import map names them;
- per clip: the exact ``.glb`` bytes the glTF writer produced (base64), played
  by three.js ``GLTFLoader`` + ``AnimationMixer``; the original motion as dense
  world joint positions in metres (Y-up, the writer's scale); the
  reconstruction's world positions at the key frames (``KeyframedClip.sample()``,
  for the page's self-check) and the per-joint, per-frame error.

A Content-Security-Policy in the page forbids every fetch but ``data:`` and
``blob:``, so a network access would show as an error in the self-check.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import struct
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress import kinematics
from mocapcompress.compression.pipeline import compress
from mocapcompress.conversion import read, to_keyframed, write
from mocapcompress.errors import MocapError
from mocapcompress.host.registry import get_registry
from mocapcompress.jsonvalue import json_value
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.orientation import reorient

__all__ = ["ViewerClip", "build_page", "prepare", "prepare_clip", "three_version", "write_page"]

#: The page's modules: import-map name -> (vendored file, {relative import in it: import-map name}).
#: The vendored files are byte copies (scripts/vendor_three.py); relative imports cannot resolve
#: from a blob: URL, so they are rewritten to the import-map names here, each one checked.
_MODULES: dict[str, tuple[str, dict[str, str]]] = {
    "three/core": ("three/three.core.js", {}),
    "three": ("three/three.module.js", {"'./three.core.js'": "'three/core'"}),
    "three/addons/utils/BufferGeometryUtils.js": ("three/BufferGeometryUtils.js", {}),
    "three/addons/utils/SkeletonUtils.js": ("three/SkeletonUtils.js", {}),
    "three/addons/loaders/GLTFLoader.js": ("three/GLTFLoader.js", {
        "'../utils/BufferGeometryUtils.js'": "'three/addons/utils/BufferGeometryUtils.js'",
        "'../utils/SkeletonUtils.js'": "'three/addons/utils/SkeletonUtils.js'",
    }),
    "three/addons/controls/OrbitControls.js": ("three/OrbitControls.js", {}),
    "mocapcompress/viewer": ("viewer.js", {}),
}


def _asset(name: str) -> bytes:
    return resources.files("mocapcompress.viewer").joinpath("assets", name).read_bytes()


def three_version() -> str:
    """The vendored three.js version (``assets/three/MANIFEST.json``)."""
    return str(json.loads(_asset("three/MANIFEST.json"))["version"])


def _module_source(name: str) -> str:
    path, rewrites = _MODULES[name]
    text = _asset(path).decode("utf-8")
    for old, new in rewrites.items():
        if old not in text:
            raise MocapError(f"viewer: {path} no longer imports {old}: re-check _MODULES against the vendored three")
        text = text.replace(old, new)
    return text


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _gz64(data: bytes) -> str:
    """gzip then base64: the page inflates it with the browser's own DecompressionStream."""
    return _b64(gzip.compress(data, compresslevel=9, mtime=0))


@dataclass(frozen=True)
class ViewerClip:
    """One clip of the page: what the browser needs, already in metres.

    Attributes
    ----------
    name : str
        Shown in the animation selector.
    glb : bytes
        The glTF writer's output for the compressed clip.
    fps : float
    parents : ndarray of int, shape (J,)
    names : tuple of str, length J
    keys : ndarray of int, shape (K,)
        Key frame numbers.
    original : ndarray of float32, shape (F, J, 3)
        World joint positions of the original, metres, Y-up.
    key_positions : ndarray of float32, shape (K, J, 3)
        ``KeyframedClip.sample(keys)`` world positions, metres (the self-check's reference).
    error : ndarray of float64, shape (F, J)
        Distance between original and reconstruction per joint and frame, metres.
    body_height : float
        Metres (the first pose's largest extent).
    metres_per_unit : float
        The writer's scale (``asset.extras["mocapcompress:clip"]``).
    info : dict
        Method and stats, shown in the page.
    """

    name: str
    glb: bytes
    fps: float
    parents: NDArray[np.int64]
    names: tuple[str, ...]
    keys: NDArray[np.int64]
    original: NDArray[np.float32]
    key_positions: NDArray[np.float32]
    error: NDArray[np.float64]
    body_height: float
    metres_per_unit: float
    info: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The clip as the page's JSON: arrays gzipped and base64-encoded, little-endian."""
        F, J = self.error.shape
        top = float(self.error.max()) if self.error.size else 0.0
        step = top / 65535 if top > 0 else 1.0
        # 16 bits per error value: the colours and the strip need far less, the size stays small.
        err16 = np.round(self.error / step).astype("<u2")
        return {
            "name": self.name,
            "fps": self.fps,
            "frames": F,
            "joints": J,
            "names": list(self.names),
            "parents": [int(p) for p in self.parents],
            "keys": [int(k) for k in self.keys],
            "bodyHeight": self.body_height,
            "metresPerUnit": self.metres_per_unit,
            "errorStep": step,
            "maxError": top,
            "info": json_value(self.info),
            "glb": _b64(self.glb),
            "original": _gz64(self.original.astype("<f4").tobytes()),
            "keyPositions": _gz64(self.key_positions.astype("<f4").tobytes()),
            "error": _gz64(err16.tobytes()),
        }


def _glb_json(glb: bytes) -> dict[str, Any]:
    """The JSON chunk of a binary glTF (header: magic, version, length; chunk: length, type)."""
    magic, _, _ = struct.unpack_from("<4sII", glb, 0)
    length, kind = struct.unpack_from("<I4s", glb, 12)
    if magic != b"glTF" or kind != b"JSON":
        raise MocapError("viewer: the glTF writer did not produce a binary glTF")
    doc: dict[str, Any] = json.loads(glb[20:20 + length])
    return doc


#: Writer options, where the glTF writer declares them, that keep its output exactly ``kclip``: the
#: page's self-check holds three.js to ``KeyframedClip.sample()`` within 1e-4 of body height, which
#: 16-bit rotations or per-channel key dropping (each up to 1e-3 of body height) would not meet.
_EXACT_GLB_OPTIONS: dict[str, Any] = {"quantize": False, "channel_tolerance": 0.0, "meshopt": False}


def _encode_glb(kclip: KeyframedClip) -> tuple[bytes, float]:
    """The glTF writer's ``.glb`` bytes for ``kclip`` and the metres per scene unit it used."""
    with tempfile.TemporaryDirectory(prefix="mocapcompress-view-") as tmp:
        path = Path(tmp) / "clip.glb"
        declared = get_registry().writer_for(path, "gltf").item.options
        write(path, kclip, "gltf", **{k: v for k, v in _EXACT_GLB_OPTIONS.items() if k in declared})
        glb = path.read_bytes()
    extras = _glb_json(glb).get("asset", {}).get("extras", {})
    scale = extras.get("mocapcompress:clip", {}).get("metres_per_unit")
    if not isinstance(scale, int | float) or not scale > 0:
        raise MocapError("viewer: the glb names no metres_per_unit in asset.extras['mocapcompress:clip']")
    return glb, float(scale)


def _dense(clip: Clip | KeyframedClip) -> Clip:
    return clip.sample() if isinstance(clip, KeyframedClip) else clip


def _check_pair(original: Clip, kclip: KeyframedClip) -> None:
    """The compressed clip must be a compression of the original: same joints, frames and rate."""
    if kclip.skeleton.names != original.skeleton.names:
        raise MocapError("view: the compressed clip's joints are not the original's "
                         f"({kclip.num_joints} vs {original.num_joints} joints, or other names)")
    if kclip.num_frames != original.num_frames or not np.isclose(kclip.fps, original.fps):
        raise MocapError(f"view: the compressed clip has {kclip.num_frames} frames at {kclip.fps:g} fps, "
                         f"the original {original.num_frames} at {original.fps:g} fps")


def prepare_clip(original: Clip | KeyframedClip, kclip: KeyframedClip, name: str,
                 info: dict[str, Any] | None = None) -> ViewerClip:
    """Everything the page shows of ``original`` and its compression ``kclip``.

    Parameters
    ----------
    original : Clip or KeyframedClip
        The reference motion (a sparse one is sampled to its frames).
    kclip : KeyframedClip
        Its compression, on the same skeleton and timeline.
    name : str
        The clip's name in the page.
    info : dict, optional
        Shown beside the player (method, stats).
    """
    # The page is Y-up, as the glb is (its writer turns a Z-up clip): turn the positions shown beside it alike.
    dense = reorient(_dense(original), "Y")
    kclip = reorient(kclip, "Y")
    _check_pair(dense, kclip)
    glb, scale = _encode_glb(kclip)
    orig = kinematics.world_positions(dense)
    recon = kinematics.world_positions(kclip.sample())
    error = np.linalg.norm(orig - recon, axis=-1) * scale  # (F, J) metres
    key_pos = kinematics.world_positions(kclip.sample(kclip.keys)) * scale  # (K, J, 3)
    return ViewerClip(
        name=name,
        glb=glb,
        fps=float(dense.fps),
        parents=np.asarray(dense.skeleton.parents, dtype=np.int64),
        names=tuple(dense.skeleton.names),
        keys=np.asarray(kclip.keys, dtype=np.int64),
        original=(orig * scale).astype(np.float32),
        key_positions=key_pos.astype(np.float32),
        error=error,
        body_height=kinematics.body_height(dense, orig) * scale,
        metres_per_unit=scale,
        info=dict(info or {}),
    )


def _clips_of(result: Clip | KeyframedClip | Sequence[Clip | KeyframedClip]) -> list[Clip | KeyframedClip]:
    """A reader's result as a list: today one clip; a reader returning several animations gives each."""
    if isinstance(result, Clip | KeyframedClip):
        return [result]
    return list(result)


#: At most this many animations of one file go into a page (each carries its own glb and positions).
MAX_ANIMATIONS = 16


def _read_animations(path: Path, from_format: str | None,
                     options: dict[str, Any]) -> list[Clip | KeyframedClip]:
    """Every animation of ``path``: what the reader returns, and the others where it can be asked for them.

    A reader that lists its animations (``Reader.animations``) is asked for
    each by index; one that only declares an ``animation`` option is asked for
    index 0, 1, ... until it says there is no such animation; unless the
    caller chose one.
    """
    reader = get_registry().reader_for(path, from_format).item
    if "animation" not in reader.options or "animation" in options:
        return _clips_of(read(path, from_format, **options))
    if reader.animations is not None:  # the reader lists them: no probing
        count = min(len(reader.animations(path, **options)), MAX_ANIMATIONS)
        return [read(path, from_format, **options, animation=str(i)) for i in range(max(count, 1))]
    clips = _clips_of(read(path, from_format, **options, animation="0"))
    if len(clips) != 1:  # a reader returning several itself: take them as they are
        return clips
    for i in range(1, MAX_ANIMATIONS):
        try:
            clips.append(read(path, from_format, **options, animation=str(i)))
        except MocapError as exc:
            if "no animation" not in str(exc):  # a broken one: say so, show the others
                warnings.warn(f"{path}: animation {i} left out of the page: {exc}", stacklevel=2)
            break
    return clips


def _clip_name(clip: Clip | KeyframedClip, fallback: str, i: int, n: int) -> str:
    """The selector's label: the animation's name where the reader kept one (``gltf:animation``)."""
    for key in ("animation", "gltf:animation", "usd:animation", "name"):
        name = clip.metadata.get(key)
        if isinstance(name, str) and name:
            return name
    return fallback if n == 1 else f"{fallback} #{i + 1}"


def prepare(
    original: str | Path,
    compressed: str | Path | None = None,
    *,
    from_format: str | None = None,
    read_options: dict[str, Any] | None = None,
    method: str | None = None,
    **compress_options: Any,
) -> list[ViewerClip]:
    """Read ``original`` (and ``compressed``, or compress it) into the page's clips.

    Parameters
    ----------
    original : path
        Any format a reader handles.
    compressed : path, optional
        Its compression, in any readable format; without it ``original`` is
        compressed with ``method`` and ``compress_options`` (as ``convert`` would).
    from_format, read_options
        How ``original`` is read (``compressed`` is read by its extension).
    method, **compress_options
        As :func:`mocapcompress.compress` takes them.

    Returns
    -------
    list of ViewerClip
        One per animation of ``original`` (see :func:`_read_animations`; at
        most :data:`MAX_ANIMATIONS`), each compressed on its own.
    """
    original = Path(original)
    originals = _read_animations(original, from_format, dict(read_options or {}))
    compressions: list[Clip | KeyframedClip] | None = None
    if compressed is not None:
        compressions = _clips_of(read(Path(compressed)))
        if len(compressions) != len(originals):
            raise MocapError(f"view: {compressed} holds {len(compressions)} animations, {original} {len(originals)}")
    out = []
    for i, clip in enumerate(originals):
        name = _clip_name(clip, original.stem, i, len(originals))
        if compressions is None:
            # the page computes its own per-frame errors: the compression's report is not needed
            kclip, _ = compress(clip, method, measure=False, **compress_options)
            info: dict[str, Any] = {"source": str(original), "method": kclip.metadata["compress:method"],
                                    "keys": kclip.num_keys, "frames": kclip.num_frames}
        else:
            kclip = to_keyframed(compressions[i])
            info = {"source": str(original), "compressed": str(compressed), "method": kclip.metadata.get(
                "compress:method", "as read"), "keys": kclip.num_keys, "frames": kclip.num_frames}
        out.append(prepare_clip(clip, kclip, name, info))
    return out


def build_page(clips: Sequence[ViewerClip], title: str = "mocapcompress viewer") -> str:
    """The HTML of the page showing ``clips`` (the first one on load; a selector when several)."""
    if not clips:
        raise MocapError("view: no clip to show")
    modules = {name: _gz64(_module_source(name).encode("utf-8")) for name in _MODULES}
    data = {"title": title, "three": three_version(), "clips": [c.to_json() for c in clips]}
    template = _asset("page.html").decode("utf-8")

    def script_json(value: Any) -> str:
        # Inside <script>, "</" could end the element: JSON lets it be written "<\/".
        return json.dumps(value, separators=(",", ":")).replace("</", "<\\/")

    return (template
            .replace("{{TITLE}}", html.escape(title))
            .replace("{{STYLE}}", _asset("viewer.css").decode("utf-8"))
            .replace("{{BOOT}}", _asset("boot.js").decode("utf-8"))
            .replace("{{MODULES}}", script_json(modules))
            .replace("{{DATA}}", script_json(data)))


def write_page(path: str | Path, clips: Sequence[ViewerClip], title: str = "mocapcompress viewer") -> Path:
    """Write the page of ``clips`` to ``path`` (UTF-8) and return the path."""
    path = Path(path)
    if not path.parent.is_dir():
        raise MocapError(f"{path}: the folder {path.parent} does not exist")
    path.write_text(build_page(clips, title), encoding="utf-8")
    return path
