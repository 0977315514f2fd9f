"""Helpers for tests, public so plugin authors can test their formats the same way.

>>> from mocapcompress.testing import make_clip, assert_round_trip
>>> clip = make_clip(frames=30)
>>> assert_round_trip(clip, tmp_path / "walk.myformat")   # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mocapcompress import conversion, kinematics
from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip, Skeleton

__all__ = ["make_skeleton", "make_clip", "world_error", "assert_poses_close", "assert_round_trip"]


def make_skeleton(chain: int = 3, branches: int = 2) -> Skeleton:
    """A small branching skeleton: a root, ``branches`` chains of ``chain`` joints, an end site on each.

    Offsets are distinct and non-axis-aligned so orientation bugs show up in
    positions.
    """
    names, parents, offsets, is_end = ["root"], [-1], [[0.0, 0.0, 0.0]], [False]
    for b in range(branches):
        parent = 0
        for c in range(chain + 1):
            end = c == chain
            names.append(f"b{b}_end" if end else f"b{b}_j{c}")
            parents.append(parent)
            offsets.append([0.3 + 0.1 * b, 1.0 + 0.2 * c, -0.2 * (b + 1) + 0.05 * c])
            is_end.append(end)
            parent = len(names) - 1
    return Skeleton(tuple(names), np.array(parents), np.array(offsets), is_end=np.array(is_end))


def make_clip(frames: int = 60, fps: float = 30.0, seed: int = 0, skeleton: Skeleton | None = None) -> Clip:
    """A smooth synthetic clip with known values: sines of several frequencies on every joint.

    The root translates; end sites keep their rest pose. ``metadata["unit"]`` is 0.01 (cm).
    """
    sk = skeleton or make_skeleton()
    rng = np.random.default_rng(seed)
    J = sk.num_joints
    t = np.arange(frames)[:, None, None] / fps
    freq = rng.uniform(0.3, 1.5, size=(1, J, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(1, J, 3))
    amp = rng.uniform(10, 60, size=(1, J, 3)) * ~sk.is_end[None, :, None]
    angles = amp * np.sin(2 * np.pi * freq * t + phase)
    rotations = rot.from_euler(angles, "ZYX")
    translations = np.broadcast_to(sk.offsets, (frames, J, 3)).copy()
    translations[:, 0] = np.c_[
        np.linspace(0, 2, frames), 1.0 + 0.1 * np.sin(2 * np.pi * t[:, 0, 0]), np.zeros(frames)
    ]
    return Clip(sk, fps, rotations, translations, metadata={"unit": 0.01})


def world_error(a: Clip, b: Clip) -> NDArray[np.float64]:
    """World joint position distance per frame and joint, shape (F, J)."""
    return np.linalg.norm(kinematics.world_positions(a) - kinematics.world_positions(b), axis=-1)


def assert_poses_close(a: Clip | KeyframedClip, b: Clip | KeyframedClip, rel: float = 1e-6) -> None:
    """Assert the world joint positions of two clips agree within ``rel`` of body height."""
    a = a.sample() if isinstance(a, KeyframedClip) else a
    b = b.sample() if isinstance(b, KeyframedClip) else b
    assert a.num_frames == b.num_frames, f"{a.num_frames} frames vs {b.num_frames}"
    assert a.skeleton.names == b.skeleton.names, "joint names differ"
    err = world_error(a, b)
    height = kinematics.body_height(a)
    f, j = np.unravel_index(int(np.argmax(err)), err.shape)
    assert err.max() <= rel * height, (
        f"max world error {err.max():.3g} ({err.max() / height:.3g} of height) at frame {f}, "
        f"joint {a.skeleton.names[j]!r} exceeds {rel:g} of height"
    )


def assert_round_trip(
    clip: Clip | KeyframedClip,
    path: str | os.PathLike[str],
    rel: float = 1e-6,
    write_options: dict | None = None,
    read_options: dict | None = None,
) -> Clip | KeyframedClip:
    """Write ``clip`` to ``path`` with the writer its extension selects, read it back, compare poses.

    Returns what was read, for further checks.
    """
    conversion.write(path, clip, **(write_options or {}))
    back = conversion.read(Path(path), **(read_options or {}))
    assert_poses_close(clip, back, rel=rel)
    return back
