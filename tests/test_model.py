"""The data model: validation messages, immutability, reconstruction."""

from __future__ import annotations

import numpy as np
import pytest

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip, Skeleton
from mocapcompress.testing import make_clip, make_skeleton


def test_skeleton_rejects_bad_topology() -> None:
    with pytest.raises(ValueError, match=r"parents\[1\] = 2 must be < 1"):
        Skeleton(["a", "b", "c"], [-1, 2, 0], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="'a' is used twice"):
        Skeleton(["a", "a"], [-1, 0], np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"offsets must have shape \(2, 3\), got \(3, 3\)"):
        Skeleton(["a", "b"], [-1, 0], np.zeros((3, 3)))


def test_clip_rejects_non_unit_and_non_finite_values() -> None:
    sk = make_skeleton()
    J = sk.num_joints
    r = np.tile(rot.IDENTITY, (4, J, 1))
    t = np.zeros((4, J, 3))
    bad = r.copy()
    bad[2, 1] *= 2
    with pytest.raises(ValueError, match=r"rotations\[2, 1\] is not a unit quaternion"):
        Clip(sk, 30, bad, t)
    nan = t.copy()
    nan[3, 2, 0] = np.nan
    with pytest.raises(ValueError, match="translations has a non-finite value at frame 3"):
        Clip(sk, 30, r, nan)
    with pytest.raises(ValueError, match="fps must be finite and positive"):
        Clip(sk, 0, r, t)


def test_arrays_are_read_only_and_input_is_not_copied_into_mutation() -> None:
    clip = make_clip(frames=5)
    with pytest.raises(ValueError):
        clip.rotations[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        clip.skeleton.offsets[0, 0] = 1.0


def test_clip_makes_rotations_continuous() -> None:
    clip = make_clip(frames=20)
    r = np.array(clip.rotations)
    r[5:] *= -1
    fixed = Clip(clip.skeleton, clip.fps, r, clip.translations)
    assert np.all(np.sum(fixed.rotations[1:] * fixed.rotations[:-1], axis=-1) >= 0)


def test_keyframed_clip_validates_keys() -> None:
    clip = make_clip(frames=10)
    with pytest.raises(ValueError, match="keys must start at frame 0 and end at frame 9"):
        clip.keyframed([0, 5])
    with pytest.raises(ValueError, match="strictly increasing"):
        clip.keyframed([0, 5, 5, 9])


def test_sample_reproduces_keys_and_interpolates_between() -> None:
    clip = make_clip(frames=31)
    kclip = clip.keyframed([0, 10, 30])
    dense = kclip.sample()
    assert dense.num_frames == 31
    for k in kclip.keys:
        assert np.allclose(np.abs(np.sum(dense.rotations[k] * clip.rotations[k], axis=-1)), 1.0)
        assert np.allclose(dense.translations[k], clip.translations[k])
    # frame 4 lies 40% of the way from key 0 to key 10
    expected_t = clip.translations[0] + 0.4 * (clip.translations[10] - clip.translations[0])
    assert np.allclose(dense.translations[4], expected_t)
    expected_r = rot.slerp(clip.rotations[0], clip.rotations[10], np.full(clip.num_joints, 0.4))
    assert np.allclose(np.abs(np.sum(dense.rotations[4] * expected_r, axis=-1)), 1.0)


def test_sample_at_fractional_frames_and_single_frame_clip() -> None:
    clip = make_clip(frames=11)
    kclip = clip.keyframed(np.arange(11))
    mid = kclip.sample([2.5])
    assert np.allclose(mid.translations[0], 0.5 * (clip.translations[2] + clip.translations[3]))
    one = make_clip(frames=1).keyframed([0])
    assert one.sample().num_frames == 1
    with pytest.raises(ValueError, match="within"):
        kclip.sample([11.5])


def test_keyframed_clip_with_scales_lerps_them() -> None:
    clip = make_clip(frames=3)
    scales = np.ones((2, clip.num_joints, 3))
    scales[1] *= 3.0
    k = KeyframedClip(clip.skeleton, clip.fps, 3, [0, 2], clip.rotations[[0, 2]], clip.translations[[0, 2]], scales)
    assert np.allclose(k.sample().scales[1], 2.0)


# One rule for quaternions. Before it, a KeyframedClip took any rotation (a key of norm 1.00001,
# even NaN) while a Clip refused anything farther than 1e-6 from unit norm: the same poses were
# a valid sparse clip and an invalid dense one.


def _clip_and_keys(scale: float, frames: int = 4) -> tuple[Clip | Exception, KeyframedClip | Exception]:
    """A Clip and a KeyframedClip of the same poses, rotation [1, 1] scaled by ``scale``; or the error each raised."""
    sk = make_skeleton()
    r = np.tile(rot.normalize([0.1, 0.2, 0.3, 0.9]), (frames, sk.num_joints, 1))
    r[1, 1] *= scale
    t = np.zeros((frames, sk.num_joints, 3))
    out: list[Clip | KeyframedClip | Exception] = []
    for build in (lambda: Clip(sk, 30, r, t), lambda: KeyframedClip(sk, 30, frames, np.arange(frames), r, t)):
        try:
            out.append(build())
        except ValueError as exc:
            out.append(exc)
    return out[0], out[1]  # type: ignore[return-value]


@pytest.mark.parametrize("interpolation", ["linear", "cubic"])
def test_a_key_slightly_off_unit_norm_is_refused_like_a_frame(interpolation: str) -> None:
    dense, sparse = _clip_and_keys(1 + 1e-5)
    assert isinstance(dense, ValueError) and isinstance(sparse, ValueError)
    assert "rotations[1, 1] is not a unit quaternion (norm 1.00001" in str(dense)
    assert "rotations[1, 1] is not a unit quaternion (norm 1.00001" in str(sparse)
    assert "frame 1" in str(dense) and "key 1" in str(sparse)
    sk = make_skeleton()
    r = np.tile(rot.IDENTITY, (2, sk.num_joints, 1))
    r[1, 0] *= 1 + 1e-5
    with pytest.raises(ValueError, match="not a unit quaternion"):
        KeyframedClip(sk, 30, 5, [0, 4], r, np.zeros((2, sk.num_joints, 3)), interpolation=interpolation)


def test_within_the_tolerance_both_accept_and_keep_the_values_exactly() -> None:
    dense, sparse = _clip_and_keys(1 + 5e-7)  # float32 storage is off by ~1e-7: accepted, not renormalised
    assert isinstance(dense, Clip) and isinstance(sparse, KeyframedClip)
    assert np.linalg.norm(dense.rotations[1, 1]) == np.linalg.norm(sparse.rotations[1, 1]) != 1.0
    assert np.array_equal(dense.rotations, sparse.rotations)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_non_finite_rotation_is_refused_by_both(value: float) -> None:
    sk = make_skeleton()
    r = np.tile(rot.IDENTITY, (3, sk.num_joints, 1))
    r[2, 1, 0] = value
    t = np.zeros((3, sk.num_joints, 3))
    name = sk.names[1]
    with pytest.raises(ValueError, match=f"rotations has a non-finite value at frame 2, joint {name!r}"):
        Clip(sk, 30, r, t)
    with pytest.raises(ValueError, match=f"rotations has a non-finite value at key 2, joint {name!r}"):
        KeyframedClip(sk, 30, 3, [0, 1, 2], r, t)


def test_a_sparse_clip_and_its_dense_playback_agree_on_validity() -> None:
    """Whatever KeyframedClip accepts, sample() turns into a Clip that is accepted too."""
    clip = make_clip(frames=12)
    r = np.array(clip.rotations[[0, 5, 11]])
    r[1] *= 1 + 9e-7  # just inside the tolerance
    k = KeyframedClip(clip.skeleton, clip.fps, 12, [0, 5, 11], r, clip.translations[[0, 5, 11]])
    dense = k.sample()
    assert np.allclose(np.linalg.norm(dense.rotations, axis=-1), 1.0, atol=1e-12)


def test_with_metadata_shares_the_checked_arrays_and_leaves_the_original_alone():
    from mocapcompress.testing import make_clip

    clip = make_clip(frames=20)
    for c in (clip, clip.keyframed([0, 7, 19])):
        tagged = c.with_metadata(unit=0.01, **{"unit:source": "user"})
        assert type(tagged) is type(c) and tagged is not c
        assert tagged.metadata == {**c.metadata, "unit": 0.01, "unit:source": "user"}
        assert "unit:source" not in c.metadata
        assert tagged.rotations is c.rotations and not tagged.rotations.flags.writeable
        tagged.metadata["x"] = 1  # its own dict: the original's metadata is not shared
        assert "x" not in c.metadata


def test_long_clip_checks_find_the_first_culprit_in_any_block() -> None:
    """The unit and hemisphere checks run block by block: a fault in a later block is still found and
    named exactly as the whole-array check names it (the first one, in frame order)."""
    from mocapcompress.model import _NORM_ROWS

    F = 3 * _NORM_ROWS + 7
    clip = make_clip(frames=F)
    names = clip.skeleton.names
    bad = np.array(clip.rotations)
    bad[2 * _NORM_ROWS + 5, 1] *= 1.01  # off unit, in the third block
    bad[_NORM_ROWS + 3, 2] = np.nan  # non-finite, earlier: named first
    with pytest.raises(ValueError, match=rf"non-finite value at frame {_NORM_ROWS + 3}, joint {names[2]!r}"):
        Clip(clip.skeleton, clip.fps, bad, clip.translations)
    bad[_NORM_ROWS + 3, 2] = clip.rotations[_NORM_ROWS + 3, 2]
    with pytest.raises(ValueError, match=rf"rotations\[{2 * _NORM_ROWS + 5}, 1\] is not a unit quaternion"):
        Clip(clip.skeleton, clip.fps, bad, clip.translations)
    # a sign flip just across a block's edge is a turn-over the continuity pass mends
    flipped = np.array(clip.rotations)
    flipped[_NORM_ROWS:] *= -1.0
    back = Clip(clip.skeleton, clip.fps, flipped, clip.translations)
    np.testing.assert_array_equal(back.rotations, clip.rotations)
