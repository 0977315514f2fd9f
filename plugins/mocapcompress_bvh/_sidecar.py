"""The ``NAME.keys.json`` sidecar of a sparse BVH: where each stored pose sits on the source timeline.

A sparse BVH holds only the key poses (``Frames: K``) and stays a valid BVH
any tool can open. The sidecar (format described in ``docs/formats/bvh.md``)
restores the original timing::

    {
      "format": "mocapcompress-bvh-keys",
      "version": 1,
      "bvh": "walk.bvh",
      "source_frames": 343,
      "fps": 120.0,
      "frame_time": "0.008333",
      "interpolation": "linear",
      "method": "saliency",
      "params": {"sigma": 0.05, ...},
      "stats": {...},             (null unless the conversion measured: --stats, a tolerance, batch)
      "bvh_sha256": "9f2c...",
      "scene": {"unit": 0.0564, "unit_source": "guess", "unit_how": "...",
                "up_axis": "Z", "up_axis_source": "user"},
      "keys": [0, 12, 31, ..., 342]
    }

``scene`` (optional, added within version 1: older readers ignore it) keeps
the clip's unit and up axis with where they came from, so a sparse BVH read
back has the unit and the up axis of its source instead of a new guess.

``bvh_sha256`` is the SHA-256 of the BVH file written with it. The writer renames
the sidecar into place first and the BVH last, so a kill between the two renames
pairs a new sidecar with an old BVH (or an old sidecar with a new dense BVH);
the reader compares the digest and refuses such a pair instead of mixing them.
Sidecars without the field (written before it) are read as before.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import NDArray

from mocapcompress.atomic import timeline_too_large
from mocapcompress.errors import FormatError
from mocapcompress.jsonvalue import json_value
from mocapcompress.model import INTERPOLATIONS

from ._sniff import sidecar_path  # re-exported: its home before it moved

__all__ = ["FORMAT", "VERSION", "Sidecar", "SCENE_KEYS", "sidecar_path", "scene_of", "dumps", "load"]

FORMAT = "mocapcompress-bvh-keys"
#: Longest source timeline a sidecar may claim (a KeyframedClip this long samples to ~10^9 poses).
MAX_FRAMES = 10**9
VERSION = 1


@dataclass(frozen=True)
class Sidecar:
    """A validated sidecar: ``keys (K,)`` on a ``num_frames``-frame timeline at ``fps``.

    ``scene`` holds the clip metadata the sidecar restores (``unit``,
    ``unit:source``, ``unit:how``, ``up_axis``, ``up_axis:source``,
    ``up_axis:how``), empty for a sidecar written without it.
    """

    keys: NDArray[np.int64]
    num_frames: int
    fps: float
    interpolation: str
    method: str | None
    stats: dict[str, Any] | None
    params: dict[str, Any] | None = None
    scene: dict[str, Any] = field(default_factory=dict)


#: ``scene`` fields of the sidecar and the clip metadata keys they hold.
SCENE_KEYS = {"unit": "unit", "unit_source": "unit:source", "unit_how": "unit:how",
              "up_axis": "up_axis", "up_axis_source": "up_axis:source", "up_axis_how": "up_axis:how"}
_UNIT_SOURCES = ("file", "user", "guess")
_UP_SOURCES = ("file", "format", "user", "guess")


def scene_of(metadata: dict[str, Any]) -> dict[str, Any]:
    """The ``scene`` object for a clip's metadata: its unit and up axis with their sources (what it has of them)."""
    out: dict[str, Any] = {}
    for field_name, key in SCENE_KEYS.items():
        value = metadata.get(key)
        if value is None:
            continue
        if field_name == "unit":
            try:
                value = float(value)
            except (TypeError, ValueError):
                continue
            if not (math.isfinite(value) and value > 0):
                continue
        out[field_name] = value if field_name == "unit" else str(value)
    return out


def dumps(
    *,
    bvh_name: str,
    keys: NDArray[np.int64],
    num_frames: int,
    fps: float,
    frame_time: str,
    interpolation: str,
    method: str | None,
    stats: dict[str, Any] | None,
    params: dict[str, Any] | None = None,
    bvh_sha256: str | None = None,
    scene: dict[str, Any] | None = None,
) -> str:
    """The sidecar text: fields one per line, the key list on one line at the end."""
    head = {
        "format": FORMAT,
        "version": VERSION,
        "bvh": bvh_name,
        "source_frames": int(num_frames),
        "fps": float(fps),
        "frame_time": frame_time,
        "interpolation": interpolation,
        "method": method,
        "params": json_value(params),
        "stats": json_value(stats),
    }
    if bvh_sha256 is not None:
        head["bvh_sha256"] = bvh_sha256
    if scene:
        head["scene"] = scene
    body = json.dumps(head, indent=2, allow_nan=False)
    return body[:-2] + ',\n  "keys": ' + json.dumps([int(k) for k in keys]) + "\n}\n"


def _line_of(text: str, key: str) -> int | None:
    at = text.find(f'"{key}"')
    return None if at < 0 else text.count("\n", 0, at) + 1


def load(path: Path, bvh_frames: int, frame_time: float, bvh_sha256: str | None = None,
         joints: int = 1, bvh_fps: float | None = None) -> Sidecar:
    """Read and check the sidecar ``path`` against its BVH.

    Parameters
    ----------
    path : Path
    bvh_frames : int
        K, the number of frames in the BVH (one per key).
    frame_time : float
        The BVH's Frame Time in seconds.
    bvh_sha256 : str, optional
        Digest of the BVH's bytes, compared with the sidecar's ``bvh_sha256`` when it has one.
    joints : int
        Joints of the skeleton, to bound the timeline by the memory a conversion can use.
    bvh_fps : float, optional
        The BVH's rate as the reader snapped it (``snap_fps``); the sidecar's
        ``fps`` may be it or ``1 / frame_time`` (sidecars written before snapping).

    Raises
    ------
    FormatError
        Naming the sidecar (and the line: of a JSON syntax error, or of the
        offending field) when it is not valid JSON or disagrees with the BVH.
    """
    try:
        raw = path.read_bytes()
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise FormatError(f"sidecar is not UTF-8 text ({exc.reason})", path, line, column) from None
    except OSError as exc:
        raise FormatError(f"cannot read the sidecar: {exc.strerror or exc}", path) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"invalid JSON in the sidecar: {exc.msg}", path, exc.lineno, exc.colno) from None
    except (ValueError, RecursionError) as exc:  # an integer of 4,300+ digits; arrays nested beyond the stack
        line, column = _long_number(text)
        what = "a number too long to read" if isinstance(exc, ValueError) else "JSON nested too deeply"
        raise FormatError(f"invalid JSON in the sidecar: {what}", path, line, column) from None

    def fail(message: str, key: str) -> FormatError:
        # A missing field is reported at line 1, where the object starts.
        return FormatError(message, path, _line_of(text, key) or 1)

    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise fail(f"not a sparse-BVH sidecar (expected \"format\": \"{FORMAT}\")", "format")
    version = doc.get("version")
    if version != VERSION:
        raise fail(f"unsupported sidecar version {version!r} (this reader knows version {VERSION})", "version")
    # Before any field is compared with the BVH: a mismatch there would hide the real cause.
    digest = doc.get("bvh_sha256")
    if digest is not None and not isinstance(digest, str):
        raise fail(f"\"bvh_sha256\" must be a hex string, found {digest!r}", "bvh_sha256")
    if digest is not None and bvh_sha256 is not None and digest.lower() != bvh_sha256:
        raise fail("the sidecar was written with another BVH (its bvh_sha256 does not match the file): an "
                   "interrupted write or an edited file; delete the sidecar or read with sparse=false", "bvh_sha256")
    F = doc.get("source_frames")
    if not _is_int(F) or not 1 <= F <= MAX_FRAMES:
        shown = F if not _is_int(F) or abs(F) < 10**30 else f"a {len(str(abs(F)))}-digit number"
        raise fail(f"\"source_frames\" must be a whole number from 1 to {MAX_FRAMES}, found {shown!r}",
                   "source_frames")
    too_large = timeline_too_large(F, joints)
    if too_large is not None:
        raise fail(f"\"source_frames\": {too_large}", "source_frames")
    fps = doc.get("fps")
    if not _is_number(fps) or not math.isfinite(fps) or fps <= 0:
        raise fail(f"\"fps\" must be a positive number, found {fps!r}", "fps")
    interpolation = doc.get("interpolation", "linear")
    if interpolation not in INTERPOLATIONS:
        raise fail(f"\"interpolation\" must be one of {', '.join(INTERPOLATIONS)}, found {interpolation!r}",
                   "interpolation")
    keys = doc.get("keys")
    if not isinstance(keys, list) or not all(_is_int(k) and abs(k) <= MAX_FRAMES for k in keys):
        raise fail("\"keys\" must be a list of whole frame indices", "keys")
    if len(keys) != bvh_frames:
        raise fail(f"the sidecar lists {len(keys)} keys but the BVH holds {bvh_frames} frames "
                   "(one frame per key)", "keys")
    arr = np.array(keys, dtype=np.int64)
    bad = np.nonzero(np.diff(arr) <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise fail(f"keys are not strictly increasing: keys[{i}] = {keys[i]}, keys[{i + 1}] = {keys[i + 1]}", "keys")
    out = np.nonzero((arr < 0) | (arr > F - 1))[0]
    if out.size:
        i = int(out[0])
        raise fail(f"key frame index {keys[i]} (keys[{i}]) is outside the source frames 0..{F - 1}", "keys")
    if arr[0] != 0 or arr[-1] != F - 1:
        raise fail(f"keys must start at frame 0 and end at the last source frame {F - 1}, "
                   f"found {keys[0]}..{keys[-1]}", "keys")
    snapped = bvh_fps is not None and abs(fps - bvh_fps) <= 1e-9 * bvh_fps
    if abs(fps * frame_time - 1.0) > 1e-6 and not snapped:
        raise fail(f"sidecar fps {fps:g} disagrees with the BVH Frame Time {frame_time:g} s "
                   f"({(bvh_fps or 1.0 / frame_time):.6g} fps)", "fps")
    scene = _scene(doc.get("scene"), fail)
    method = doc.get("method")
    stats = doc.get("stats")
    params = doc.get("params")
    return Sidecar(
        keys=arr,
        num_frames=int(F),
        fps=float(fps),
        interpolation=str(interpolation),
        method=method if isinstance(method, str) else None,
        stats=stats if isinstance(stats, dict) else None,
        params=params if isinstance(params, dict) else None,
        scene=scene,
    )


def _scene(value: object, fail: Any) -> dict[str, Any]:
    """Clip metadata from a ``scene`` object, checked; {} when absent."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise fail(f"\"scene\" must be an object, found {value!r}", "scene")
    out: dict[str, Any] = {}
    unit = value.get("unit")
    if unit is not None:
        if not _is_number(unit) or not math.isfinite(unit) or unit <= 0:
            raise fail(f"\"scene\": \"unit\" must be a positive number of metres, found {unit!r}", "scene")
        out["unit"] = float(unit)
    axis = value.get("up_axis")
    if axis is not None:
        if axis not in ("Y", "Z"):
            raise fail(f"\"scene\": \"up_axis\" must be \"Y\" or \"Z\", found {axis!r}", "scene")
        out["up_axis"] = axis
    for name, allowed, needs in (("unit_source", _UNIT_SOURCES, "unit"), ("up_axis_source", _UP_SOURCES, "up_axis")):
        source = value.get(name)
        if source is not None and needs in out:
            if source not in allowed:
                raise fail(f"\"scene\": \"{name}\" must be one of {', '.join(allowed)}, found {source!r}", "scene")
            out[SCENE_KEYS[name]] = source
    for name in ("unit_how", "up_axis_how"):
        how = value.get(name)
        if isinstance(how, str) and SCENE_KEYS[name].split(":")[0] in out:
            out[SCENE_KEYS[name]] = how
    return out


def _long_number(text: str) -> tuple[int, int]:
    """Line and column of the first run of 4,000+ digits (where json gave up), else 1, 1."""
    import re

    m = re.search(r"\d{4000,}", text)
    if m is None:
        return 1, 1
    return text.count("\n", 0, m.start()) + 1, m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
