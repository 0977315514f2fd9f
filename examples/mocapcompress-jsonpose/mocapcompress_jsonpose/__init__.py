"""Example plugin: write key poses as JSON world joint positions."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from mocapcompress import KeyframedClip, Option, Writer, hookimpl
from mocapcompress.kinematics import world_positions


def write_poses(path: Path, kclip: KeyframedClip, *, stage: Callable[[Path], Path], indent: int) -> None:
    # Positions of the key poses themselves: sample() at the key frames.
    positions = world_positions(kclip.sample(kclip.keys.astype(float)))
    doc = {
        "format": "mocapcompress-jsonpose",
        "version": 1,
        "fps": kclip.fps,
        "num_frames": kclip.num_frames,
        "joints": list(kclip.skeleton.names),
        "parents": kclip.skeleton.parents.tolist(),
        "keys": [
            {"frame": int(f), "time": float(f / kclip.fps), "positions": p.round(6).tolist()}
            for f, p in zip(kclip.keys, positions)
        ],
    }
    stage(path).write_text(json.dumps(doc, indent=indent or None) + "\n", encoding="utf-8")


@hookimpl
def mocap_writers() -> list[Writer]:
    return [
        Writer(
            name="jsonpose",
            extensions=(".poses.json",),
            write=write_poses,
            options={"indent": Option(int, 0, "JSON indentation; 0 writes one line")},
            description="key poses as JSON world joint positions (example plugin)",
        )
    ]
