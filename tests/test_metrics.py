"""Error metrics with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from mocapcompress import rotations as rot
from mocapcompress.metrics import error_report, measure
from mocapcompress.model import Clip
from mocapcompress.testing import make_skeleton


def _still_clip(frames: int = 11, unit: float | None = 0.01) -> Clip:
    sk = make_skeleton(chain=2, branches=2)
    J = sk.num_joints
    rotations = np.tile(rot.IDENTITY, (frames, J, 1))
    translations = np.broadcast_to(sk.offsets, (frames, J, 3)).copy()
    return Clip(sk, 30.0, rotations, translations, metadata={} if unit is None else {"unit": unit})


def _with(clip: Clip, rotations=None, translations=None) -> Clip:
    return Clip(clip.skeleton, clip.fps,
                clip.rotations if rotations is None else rotations,
                clip.translations if translations is None else translations, metadata=clip.metadata)


def test_a_root_bump_between_two_keys():
    base = _still_clip(frames=11)
    t = base.translations.copy()
    t[4, 0, 1] += 3.0  # the root (and so every joint) jumps 3 units up at frame 4
    clip = _with(base, translations=t)
    kclip = clip.keyframed([0, 10])  # the reconstruction misses the bump entirely
    stats = measure(clip, kclip, "test")
    J, F = clip.num_joints, clip.num_frames
    assert stats.max_error == pytest.approx(3.0)
    assert stats.worst_frame == 4
    assert stats.mean_error == pytest.approx(3.0 / F)  # one frame of F, all joints equally
    assert stats.rms_error == pytest.approx(3.0 / np.sqrt(F))
    assert stats.max_error_cm == pytest.approx(3.0)  # 1 unit = 1 cm
    assert stats.mean_error_cm == pytest.approx(3.0 / F)
    assert stats.max_error_pct == pytest.approx(100 * 3.0 / stats.body_height)
    assert stats.num_keys == 2 and stats.key_percent == pytest.approx(100 * 2 / 11)
    assert stats.max_angle_error_deg == pytest.approx(0.0, abs=1e-9)
    assert error_report(clip, kclip).position.shape == (F, J)


def test_metres_scale_and_unknown_unit():
    base = _still_clip(frames=5, unit=1.0)
    t = base.translations.copy()
    t[2, 0, 0] += 0.02
    clip = _with(base, translations=t)
    stats = measure(clip, clip.keyframed([0, 4]), "test")
    assert stats.max_error_cm == pytest.approx(2.0)
    unknown = Clip(clip.skeleton, clip.fps, clip.rotations, clip.translations)
    stats = measure(unknown, unknown.keyframed([0, 4]), "test")
    assert stats.unit is None and stats.max_error_cm is None and stats.mean_error_cm is None
    assert stats.max_error == pytest.approx(0.02)


def test_a_joint_turn_gives_the_angle_and_the_chain_error():
    base = _still_clip(frames=9)
    sk = base.skeleton
    j = sk.index("b0_j0")
    r = base.rotations.copy()
    r[3, j] = rot.from_euler([0.0, 0.0, 30.0], "ZYX")  # 30 degrees about x at frame 3
    clip = _with(base, rotations=r)
    stats = measure(clip, clip.keyframed([0, 8]), "test")
    assert stats.max_angle_error_deg == pytest.approx(30.0)
    assert stats.worst_angle_joint == "b0_j0"
    assert stats.worst_frame == 3
    # Joints above the turned one do not move; the error is at the far end of its chain.
    err = error_report(clip, clip.keyframed([0, 8])).position
    assert err[3, sk.index("root")] == 0.0 and err[3, j] == pytest.approx(0.0, abs=1e-12)
    # The child moves by |R o - o| for its offset o; the end site by the same turn of o + o_end.
    q = rot.from_euler([0.0, 0.0, 30.0], "ZYX")
    child, end = sk.index("b0_j1"), sk.index("b0_end")
    o1, o2 = sk.offsets[child], sk.offsets[child] + sk.offsets[end]
    assert err[3, child] == pytest.approx(np.linalg.norm(rot.rotate(q, o1) - o1))
    assert err[3, end] == pytest.approx(np.linalg.norm(rot.rotate(q, o2) - o2))
    assert stats.max_error == pytest.approx(err.max())
    assert np.count_nonzero(err) == 2  # b0_j1 and b0_end at frame 3, nothing else


def test_keys_reproduce_exactly():
    base = _still_clip(frames=6)
    t = base.translations.copy()
    t[:, 0, 2] = np.arange(6) ** 2
    clip = _with(base, translations=t)
    stats = measure(clip, clip.keyframed(np.arange(6)), "none")
    assert stats.max_error == 0.0 and stats.key_percent == 100.0


def test_as_dict_has_every_field():
    clip = _still_clip(frames=3)
    d = measure(clip, clip.keyframed([0, 2]), "m").as_dict()
    for key in ("method", "num_keys", "key_percent", "mean_error_cm", "rms_error_pct", "max_angle_error_deg",
                "worst_frame", "worst_joint", "bytes", "every_frame_bytes", "seconds", "fps", "unit_source"):
        assert key in d


def test_timelines_must_match():
    clip = _still_clip(frames=5)
    other = _still_clip(frames=6)
    with pytest.raises(ValueError, match="frames"):
        error_report(clip, other.keyframed([0, 5]))
