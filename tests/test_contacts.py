"""Foot contacts (compress/contacts.py): detection, the slide metric, and keys that stop sliding."""

from __future__ import annotations

import numpy as np
import pytest

import mocapcompress as mc
from mocapcompress.compression.contacts import enforce_contacts
from mocapcompress.contacts import detect_contacts, foot_joints, foot_slide
from mocapcompress.kinematics import world_positions
from mocapcompress.metrics import Reference, reconstruction_positions
from mocapcompress.model import Clip, Skeleton
from mocapcompress.rotations import IDENTITY


def _stepping(frames: int = 240, fps: float = 60.0) -> Clip:
    """Hips moving forward at 0.5 units/s with two feet 1 unit below.

    Each foot alternates, once a second: half a second planted (its world position held), half a
    second swinging forward, raised by up to 0.15.
    """
    sk = Skeleton(["hips", "LeftFoot", "RightFoot", "head"], [-1, 0, 0, 0],
                  [[0, 0, 0], [-0.2, -1, 0], [0.2, -1, 0], [0, 0.8, 0]])
    t = np.arange(frames) / fps
    tr = np.broadcast_to(sk.offsets, (frames, 4, 3)).copy()
    tr[:, 0] = np.c_[np.zeros(frames), np.ones(frames), 0.5 * t]
    for j, shift in ((1, 0.0), (2, 0.5)):
        cycle, ph = np.divmod(t + shift, 1.0)
        stance = ph >= 0.5
        # World z of the foot: held during stance, swept forward by 0.5 during the swing.
        planted = 0.5 * cycle + 0.25
        swing_z = planted - 0.5 + ph / 0.5 * 0.5
        world_z = np.where(stance, planted, swing_z)
        tr[:, j, 2] = world_z - tr[:, 0, 2]
        tr[:, j, 1] = -1.0 + np.where(stance, 0.0, 0.15 * np.sin(np.pi * ph / 0.5))
    return Clip(sk, fps, np.tile(IDENTITY, (frames, 4, 1)), tr, metadata={"unit": 1.0})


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
    truth = world_positions(clip)
    every = reconstruction_positions(clip.keyframed(np.arange(clip.num_frames)))
    np.testing.assert_allclose(foot_slide(c, truth, every), 0.0, atol=1e-12)
    sparse = reconstruction_positions(clip.keyframed([0, 80, 160, 239]))
    assert foot_slide(c, truth, sparse).max() > 0.1


def test_enforce_contacts_bounds_the_slide() -> None:
    clip = _stepping()
    ref = Reference(clip)
    keys = np.array([0, 80, 160, 239])
    build = lambda cl, k: cl.keyframed(k)  # noqa: E731
    fixed = enforce_contacts(ref, keys, build, 0.01)
    assert set(keys) <= set(fixed) and fixed.size > keys.size
    recon = reconstruction_positions(clip.keyframed(fixed))
    assert foot_slide(detect_contacts(clip), ref.positions, recon).max() <= 0.01


def test_stats_report_foot_slide_and_option_reaches_compress() -> None:
    clip = _stepping()
    _, plain = mc.compress(clip, "uniform", num_keys=5)
    assert plain.foot_contacts > 0 and plain.max_foot_slide > 0.01
    kc, held = mc.compress(clip, "uniform", num_keys=5, contacts="true", slide_tolerance="1cm")
    assert held.max_foot_slide <= 0.01 + 1e-12 and kc.num_keys > 5
    assert held.max_foot_slide_cm == held.max_foot_slide * 100


@pytest.mark.realdata
def test_contacts_after_the_tolerance_stage_keep_both_bounds_or_warn(shared_data) -> None:
    import warnings

    import mocapcompress as mc
    from mocapcompress.model import Clip

    full = mc.read(shared_data / "bvh" / "05_06.bvh")
    clip = Clip(full.skeleton, full.fps, full.rotations[:500], full.translations[:500], metadata=full.metadata)
    for opts in ({"interpolation": "cubic"}, {"fit": True}, {}):
        kclip, stats = mc.compress(clip, tolerance="2%", contacts=True, slide_tolerance="0.5%", **opts)
        assert stats.max_error_pct <= 2.0 + 1e-9, opts
        assert stats.max_foot_slide <= 0.005 * stats.body_height * (1 + 1e-9), opts
    # where fitted values keep the slide out of reach, the caller is told, not misled
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, stats = mc.compress(clip, ratio=0.04, contacts=True, slide_tolerance="0.5%", fit=True)
    missed = stats.max_foot_slide > 0.005 * stats.body_height * (1 + 1e-9)
    assert missed == any("planted foot still slides" in str(w.message) for w in caught)
