"""The bundled walk that the pictures in docs/plots.md are drawn from, and its generator.

``fixtures/walk.bvh`` is a synthetic humanoid (15 joints, 5 end sites,
centimetres, Y up) walking along +Z for 3 s at 60 fps, with two events a
steady gait does not have: a head turn around 0.8 s and a right-arm wave
around 2.1 s. It is written by the project's own BVH writer; regenerate it
with::

    python tests/test_plot_fixture.py

The test below checks that the committed file is exactly what the generator
writes, so the fixture and its recipe cannot drift apart.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from mocapcompress import conversion
from mocapcompress import rotations as rot
from mocapcompress.model import Clip, Skeleton

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "fixtures" / "walk.bvh"

# name, parent, offset (cm)
_BONES = [
    ("Hips", None, (0.0, 95.0, 0.0)),
    ("Spine", "Hips", (0.0, 10.0, 0.0)),
    ("Chest", "Spine", (0.0, 15.0, 0.0)),
    ("Neck", "Chest", (0.0, 20.0, 0.0)),
    ("Head", "Neck", (0.0, 8.0, 1.0)),
    ("Head_end", "Head", (0.0, 16.0, 0.0)),
    ("LeftArm", "Chest", (18.0, 17.0, 0.0)),
    ("LeftForeArm", "LeftArm", (0.0, -28.0, 0.0)),
    ("LeftForeArm_end", "LeftForeArm", (0.0, -26.0, 0.0)),
    ("RightArm", "Chest", (-18.0, 17.0, 0.0)),
    ("RightForeArm", "RightArm", (0.0, -28.0, 0.0)),
    ("RightForeArm_end", "RightForeArm", (0.0, -26.0, 0.0)),
    ("LeftUpLeg", "Hips", (9.0, -5.0, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -42.0, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -42.0, 0.0)),
    ("LeftFoot_end", "LeftFoot", (0.0, -6.0, 14.0)),
    ("RightUpLeg", "Hips", (-9.0, -5.0, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -42.0, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -42.0, 0.0)),
    ("RightFoot_end", "RightFoot", (0.0, -6.0, 14.0)),
]


def _bump(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A smooth 0..1..0 envelope around ``centre`` seconds."""
    return np.exp(-0.5 * ((t - centre) / width) ** 2)


def make_walk(frames: int = 180, fps: float = 60.0) -> Clip:
    """The synthetic walk: Euler angles (degrees, ZXY as the channels say) from a few sines."""
    names = [b[0] for b in _BONES]
    parents = np.array([-1 if p is None else names.index(p) for _, p, _ in _BONES])
    is_end = np.array([n.endswith("_end") for n in names])
    sk = Skeleton(names, parents, np.array([b[2] for b in _BONES]), is_end=is_end)
    t = np.arange(frames) / fps
    phase = 2 * np.pi * t / 1.1  # one stride (two steps) per 1.1 s
    s, c = np.sin(phase), np.cos(phase)
    J = len(names)
    angles = np.zeros((frames, J, 3))  # columns: Z, X, Y rotation
    X, Y, Z = 1, 2, 0

    def set_(name: str, axis: int, values: np.ndarray) -> None:
        angles[:, names.index(name), axis] = values

    set_("Hips", Y, 4 * s)
    set_("Hips", Z, 2 * c)
    set_("Spine", Y, -5 * s)
    set_("Chest", X, 4 + 1.5 * np.cos(2 * phase))
    wave = _bump(t, 2.1, 0.35)
    turn = _bump(t, 0.8, 0.18)
    set_("Head", Y, 55 * turn)
    set_("Neck", X, -3 * np.cos(2 * phase))
    for side, sign in (("Left", 1.0), ("Right", -1.0)):
        swing = sign * s
        set_(f"{side}UpLeg", X, -25 * swing)
        # The knee bends most while the leg swings forward.
        set_(f"{side}Leg", X, 8 + 28 * np.clip(np.sin(sign * phase + 0.9), 0, None) ** 2)
        set_(f"{side}Foot", X, -10 * np.sin(sign * phase + 1.6))
        set_(f"{side}Arm", X, 20 * swing)
        set_(f"{side}Arm", Z, sign * 8)
        set_(f"{side}ForeArm", X, -15 - 10 * np.clip(swing, 0, None))
    # The right arm leaves the gait to wave: raised sideways, forearm waving.
    set_("RightArm", Z, -8 - 150 * wave)
    set_("RightArm", X, 20 * (-s) * (1 - wave))
    set_("RightForeArm", Z, -40 * wave * np.sin(2 * np.pi * 2.5 * t))
    rotations = rot.from_euler(angles, "ZXY", degrees=True)
    translations = np.broadcast_to(sk.offsets, (frames, J, 3)).copy()
    translations[:, 0] = np.c_[1.5 * s, 95 + 1.8 * np.cos(2 * phase), 120.0 * t]
    layout = tuple(
        () if e else (("Xposition", "Yposition", "Zposition") if p < 0 else ()) + ("Zrotation", "Xrotation", "Yrotation")
        for p, e in zip(parents, is_end)
    )
    return Clip(sk, fps, rotations, translations, metadata={"bvh:channels": layout})


def write_walk(path: Path = WALK) -> Path:
    conversion.write(path, make_walk())
    return path


def test_bundled_walk_is_what_the_generator_writes(tmp_path: Path) -> None:
    fresh = write_walk(tmp_path / "walk.bvh")
    assert WALK.read_bytes() == fresh.read_bytes(), "fixtures/walk.bvh is stale: run tests/test_plot_fixture.py"


def test_bundled_walk_reads_as_the_generated_clip() -> None:
    from mocapcompress.testing import assert_poses_close

    back = conversion.read(WALK)
    assert back.num_frames == 180 and back.fps == 60.0
    assert_poses_close(make_walk(), back, rel=1e-5)


if __name__ == "__main__":
    print(write_walk(Path(sys.argv[1]) if len(sys.argv) > 1 else WALK))
