"""Forward kinematics against an independent computation: a tiny BVH parser and scipy ``Rotation``.

The reference below shares no code with the project: it walks the BVH tokens
itself, builds each joint's local rotation with ``Rotation.from_euler`` on the
raw channel values and composes world transforms joint by joint with scipy's
own ``Rotation`` product and ``apply``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocapcompress import conversion, kinematics

SHARED_BVH = sorted((Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bvh").glob("*.bvh"))
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def reference_world_positions(path: Path) -> np.ndarray:
    """World positions (F, J, 3) of every joint and end site, in file order."""
    data = path.read_bytes().decode("utf-8-sig", "replace")
    head, motion = data.split("MOTION", 1)
    tokens = head.split()
    joints: list[dict] = []  # parent, offset, channels
    stack: list[int] = []
    i = 1
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("ROOT", "JOINT", "End"):
            while tokens[i] != "{":
                i += 1
            joints.append({"parent": stack[-1] if stack else -1, "offset": None, "channels": []})
            stack.append(len(joints) - 1)
        elif tok == "}":
            stack.pop()
        elif tok == "OFFSET":
            joints[stack[-1]]["offset"] = np.array([float(v) for v in tokens[i + 1 : i + 4]])
            i += 3
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            joints[stack[-1]]["channels"] = tokens[i + 2 : i + 2 + n]
            i += 1 + n
        i += 1
    frames = int(re.search(r"Frames:\s*(\d+)", motion).group(1))
    rest = motion[motion.index("Frame Time:") :].split(None, 3)[3]
    values = np.array(rest.split(), dtype=float)
    C = sum(len(j["channels"]) for j in joints)
    values = values.reshape(frames, C)
    F, col = values.shape[0], 0
    world_rot: list[Rotation] = []
    world_pos = np.zeros((F, len(joints), 3))
    for j, joint in enumerate(joints):
        local_t = np.tile(joint["offset"], (F, 1))
        axes, angles = "", []
        for name in joint["channels"]:
            if name.endswith("position"):
                local_t[:, "XYZ".index(name[0])] = values[:, col]
            else:
                axes += name[0]
                angles.append(values[:, col])
            col += 1
        if axes:
            local_r = Rotation.from_euler(axes, np.stack(angles, axis=1), degrees=True)  # upper case: intrinsic
        else:
            local_r = Rotation.identity(F)
        p = joint["parent"]
        if p < 0:
            world_rot.append(local_r)
            world_pos[:, j] = local_t
        else:
            world_rot.append(world_rot[p] * local_r)
            world_pos[:, j] = world_pos[:, p] + world_rot[p].apply(local_t)
    return world_pos


def _check(path: Path) -> None:
    clip = conversion.read(path)
    ours = kinematics.world_positions(clip)
    ref = reference_world_positions(path)
    assert ours.shape == ref.shape
    height = kinematics.body_height(clip)
    assert np.abs(ours - ref).max() <= 1e-9 * height


def test_fixture_with_mixed_orders_matches_scipy() -> None:
    _check(FIXTURES / "bvh_mixed_orders.bvh")


def test_hand_computed_chain() -> None:
    # Root at (0.5, 90, -1.5) rotated; the reference and the project must agree, and the
    # spine must sit 10 units from the root along the root's rotated +Y axis.
    clip = conversion.read(FIXTURES / "bvh_mixed_orders.bvh")
    pos = kinematics.world_positions(clip)
    root_r = Rotation.from_euler("ZXY", [10, 20, 30], degrees=True)
    np.testing.assert_allclose(pos[0, 1], [0.5, 90, -1.5] + root_r.apply([0, 10, 0]), atol=1e-12)


@pytest.mark.realdata
@pytest.mark.parametrize("path", SHARED_BVH, ids=lambda p: p.name)
def test_world_positions_match_scipy_on_real_files(path: Path) -> None:
    _check(path)


@pytest.mark.realdata
def test_body_height_is_the_first_pose_extent(shared_data: Path) -> None:
    path = shared_data / "bvh" / "02_01.bvh"
    ref = reference_world_positions(path)[0]
    assert kinematics.body_height(conversion.read(path)) == pytest.approx(float(np.max(ref.max(0) - ref.min(0))), rel=1e-12)
