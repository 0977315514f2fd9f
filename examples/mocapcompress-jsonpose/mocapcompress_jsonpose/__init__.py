"""Example plugin: key poses as JSON, with world joint positions for viewers and notebooks.

A ``.poses.json`` file holds the skeleton, and per key frame the local rotations
and translations (what the reader needs to rebuild the clip exactly) plus the
world joint positions (what a web viewer or a notebook wants, without forward
kinematics of its own)::

    {"format": "mocapcompress-jsonpose", "version": 1, "fps": 120.0, "num_frames": 180,
     "joints": ["Hips", ...], "parents": [-1, 0, ...], "offsets": [[0, 0, 0], ...],
     "is_end": [false, ...], "rest_rotations": [[0, 0, 0, 1], ...], "unit": 0.01,
     "keys": [{"frame": 0, "time": 0.0, "rotations": [[x, y, z, w], ...],
               "translations": [[x, y, z], ...], "positions": [[x, y, z], ...]}, ...]}

Everything here is imported from the public surface (``mocapcompress.__all__``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mocapcompress import (
    Clip,
    FormatError,
    KeyframedClip,
    MocapError,
    Option,
    Reader,
    Skeleton,
    UnsupportedFeatureError,
    Writer,
    hookimpl,
)
from mocapcompress.kinematics import world_positions

FORMAT = "mocapcompress-jsonpose"


def write_poses(path: Path, kclip: KeyframedClip, *, stage: Callable[[Path], Path], indent: int) -> None:
    """Write ``kclip``'s key poses to ``path`` (through ``stage``: the host makes it all-or-nothing)."""
    if kclip.interpolation != "linear":
        # Refusing is better than writing keys a reader would play back differently.
        raise UnsupportedFeatureError(f"jsonpose stores linear keys only, not {kclip.interpolation!r} ones", path)
    if kclip.scales is not None:
        raise UnsupportedFeatureError("jsonpose stores no scales", path)
    if not np.all(np.isfinite(kclip.translations)):
        raise MocapError(f"{path}: translations hold a non-finite value, which JSON cannot store")
    # World positions of the key poses themselves: sample() at the key frames.
    positions = world_positions(kclip.sample(kclip.keys.astype(float)))
    sk = kclip.skeleton
    unit = kclip.metadata.get("unit")
    doc = {
        "format": FORMAT,
        "version": 1,
        "fps": kclip.fps,
        "num_frames": kclip.num_frames,
        "joints": list(sk.names),
        "parents": sk.parents.tolist(),
        "offsets": sk.offsets.tolist(),
        "is_end": sk.is_end.tolist(),
        "rest_rotations": sk.rest_rotations.tolist(),
        "unit": float(unit) if isinstance(unit, int | float) else None,  # metres per scene unit, when known
        "keys": [
            {
                "frame": int(f),
                "time": float(f / kclip.fps),
                # Full precision: rounding a unit quaternion to 6 decimals can take it off unit
                # norm by more than the 1e-6 the host accepts.
                "rotations": r.tolist(),
                "translations": t.tolist(),
                "positions": p.round(6).tolist(),
            }
            for f, r, t, p in zip(kclip.keys, kclip.rotations, kclip.translations, positions, strict=True)
        ],
    }
    stage(path).write_text(json.dumps(doc, indent=indent or None) + "\n", encoding="utf-8")


def read_poses(path: Path) -> Clip | KeyframedClip:
    """Read a ``.poses.json`` file: a dense :class:`Clip` when every frame is a key, else a :class:`KeyframedClip`."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(f"not JSON: {exc.msg}", path, exc.lineno, exc.colno) from None
    except UnicodeDecodeError:
        raise FormatError("not UTF-8 text", path) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise FormatError(f"not a {FORMAT} file (no \"format\": \"{FORMAT}\")", path)
    if doc.get("version") != 1:
        raise UnsupportedFeatureError(f"version {doc.get('version')!r}; this reader knows version 1", path)
    try:
        return _clip_from(doc)
    except (KeyError, TypeError, ValueError) as exc:
        # A missing field or an array of the wrong shape is bad input, not a bug of this plugin.
        what = f"missing field {exc}" if isinstance(exc, KeyError) else str(exc)
        raise FormatError(what, path) from None


def _clip_from(doc: dict[str, Any]) -> Clip | KeyframedClip:
    """The clip a parsed document describes; KeyError, TypeError or ValueError for a bad one."""
    # The skeleton: J joints in topological order (parents[j] < j, -1 for a root).
    skeleton = Skeleton(
        names=doc["joints"],                    # (J,) unique names
        parents=doc["parents"],                 # (J,) int
        offsets=doc["offsets"],                 # (J, 3) rest translation in the parent's frame
        rest_rotations=doc["rest_rotations"],   # (J, 4) xyzw bind pose; may be left out: identity
        is_end=doc["is_end"],                   # (J,) bool, True for end sites; may be left out: none
    )
    keys = doc["keys"]
    frames = np.array([k["frame"] for k in keys], dtype=np.int64)          # (K,)
    rotations = np.array([k["rotations"] for k in keys], dtype=np.float64)  # (K, J, 4) local xyzw
    translations = np.array([k["translations"] for k in keys], dtype=np.float64)  # (K, J, 3) local
    fps, num_frames = float(doc["fps"]), int(doc["num_frames"])
    metadata = {"unit": float(doc["unit"])} if doc.get("unit") is not None else {}
    # The constructors check shapes, unit quaternions and finite values, and raise ValueError.
    if frames.size == num_frames and np.array_equal(frames, np.arange(num_frames)):
        # Every frame stored: a dense clip, arrays (F, J, 4) and (F, J, 3).
        return Clip(skeleton, fps, rotations, translations, metadata=metadata)
    return KeyframedClip(skeleton, fps, num_frames, frames, rotations, translations, metadata=metadata)


def sniff(head: bytes) -> bool:
    """A ``.poses.json`` written by this plugin names its format in its first field."""
    return f'"format": "{FORMAT}"'.encode() in head[:256]


@hookimpl
def mocap_readers() -> list[Reader]:
    return [
        Reader(
            name="jsonpose",
            extensions=(".poses.json",),
            read=read_poses,
            sniff=sniff,
            description="key poses as JSON (example plugin)",
        )
    ]


@hookimpl
def mocap_writers() -> list[Writer]:
    return [
        Writer(
            name="jsonpose",
            extensions=(".poses.json",),
            write=write_poses,
            options={"indent": Option(int, 0, "JSON indentation; 0 writes one line")},
            description="key poses as JSON with world joint positions (example plugin)",
        )
    ]
