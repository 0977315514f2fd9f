"""Foot contacts (compress/contacts.py): detection, the slide metric, and keys that stop sliding."""

from __future__ import annotations

import numpy as np

from mocapcompress import api
from mocapcompress.compress.contacts import detect_contacts, enforce_contacts, foot_joints, foot_slide
from mocapcompress.kinematics import world_positions
from mocapcompress.model import Clip, Skeleton
from mocapcompress.rotations import IDENTITY


def _stepping(frames: int = 240, fps: float = 60.0) -> Clip:
    """A root with two feet hanging 1 unit below; each foot is planted (still, on the floor) half the time."""
    sk = Skeleton(["hips", "LeftFoot", "RightFoot", "head"], [-1, 0, 0, 0],
                  [[0, 0, 0], [-0.2, -1, 0], [0.2, -1, 0], [0, 0.8, 0]])
    t = np.arange(frames) / fps
    phase = (t * 1.0) % 1.0  # one step per second per foot
    tr = np.broadcast_to(sk.offsets, (frames, 4, 3)).copy()
    tr[:, 0] = [0, 1.0, 0]
    # Foot motion relative to the hips: swing forward (raised) for half a cycle, planted otherwise.
    swing = phase < 0.5
    for j, shift in ((1, 0.0), (2, 0.5)):
        ph = (phase + shift) % 1.0
        sw = ph < 0.5
        lift = np.where(sw, 0.15 * np.sin(np.pi * ph / 0.5), 0.0)
        # Planted: the foot stays put in the world while the hips move forward at 0.5 units/s.
        tr[:, j, 2] = np.where(sw, -0.125 + 0.5 * (ph / 0.5), 0.375 - 0.5 * (ph - 0.5) / 0.5 * 1.0) - 0.25
        tr[:, j, 1] = -1.0 + lift
    del swing
    tr[:, 0, 2] = 0.5 * t
    # Planted feet: world z = hips z + local z must be constant over each stance.
    for j, shift in ((1, 0.0), (2, 0.5)):
        ph = (phase + shift) % 1.0
        stance = ph >= 0.5
        cycle = np.floor(t + shift)
        world = np.where(stance, 0.5 * cycle + 0.5 * 0.75, 0.0)
        tr[stance, j, 2] = world[stance] - tr[stance, 0, 2]
    rots = np.tile(IDENTITY, (frames, 4, 1))
    return Clip(sk, fps, rots, tr, metadata={"unit": 1.0})


def test_feet_by_name_and_contacts_found() -> None:
    clip = _stepping()
    np.testing.assert_array_equal(foot_joints(clip), [1, 2])
    c = detect_contacts(clip)
    assert c.up == 1
    assert c.count >= 6 and set(c.joint.tolist()) == {1, 2}
    truth = world_positions(clip)
    # Inside every interval the foot is on its floor and (almost) still.
    for j, s, e in zip(c.joint, c.start, c.end):
        seg = truth[s : e + 1, j]
        assert np.ptp(seg[:, 2]) < 0.02 and seg[:, 1].max() - truth[:, j, 1].min() < 0.06


def test_slide_is_zero_for_the_original_and_positive_when_keys_are_sparse() -> None:
    clip = _stepping()
    c = detect_contacts(clip)
    np.testing.assert_allclose(foot_slide(clip, clip.keyframed(np.arange(clip.num_frames)), c), 0.0, atol=1e-12)
    sparse = clip.keyframed([0, 80, 160, 239])
    assert foot_slide(clip, sparse, c).max() > 0.1


def test_enforce_contacts_bounds_the_slide() -> None:
    clip = _stepping()
    c = detect_contacts(clip)
    keys = np.array([0, 80, 160, 239])
    build = lambda cl, k: cl.keyframed(k)  # noqa: E731
    fixed = enforce_contacts(clip, keys, build, 0.01, c)
    assert set(keys) <= set(fixed) and fixed.size > keys.size
    assert foot_slide(clip, clip.keyframed(fixed), c).max() <= 0.01


def test_stats_report_foot_slide_and_option_reaches_compress() -> None:
    clip = _stepping()
    _, plain = api.compress(clip, "uniform", num_keys=5)
    assert plain.foot_contacts > 0 and plain.max_foot_slide > 0.01
    kc, held = api.compress(clip, "uniform", num_keys=5, contacts="true", slide_tolerance="1cm")
    assert held.max_foot_slide <= 0.01 + 1e-12 and kc.num_keys > 5
    assert held.max_foot_slide_cm == held.max_foot_slide * 100
