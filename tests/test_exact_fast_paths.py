"""The fast paths of rotations, kinematics and fit give the same bits as the plain formulations they replace.

Compressed outputs must not change with a speed-up (issue 18), so each fast path is compared here, with
``np.array_equal``, against the straightforward NumPy / scipy computation it stands for.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocapcompress import kinematics
from mocapcompress import rotations as rot
from mocapcompress.compression import fit
from mocapcompress.testing import make_clip, make_skeleton


def _quats(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _plain_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _plain_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    t = 2.0 * np.cross(q[..., :3], v)
    return v + q[..., 3:4] * t + np.cross(q[..., :3], t)


def _plain_slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    t = np.asarray(t, np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    near = dot > 1.0 - 1e-9
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.where(near, 1.0, np.sin(theta))
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / sin_theta)
    wb = np.where(near, t, np.sin(t * theta) / sin_theta)
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


@pytest.mark.parametrize("shapes", [((50, 7), (50, 7)), ((7,), (50, 7)), ((), (9,)), ((3, 1), (1, 5)), ((), ())])
def test_multiply_rotate_slerp_normalize_equal_the_plain_formulas(shapes: tuple[tuple[int, ...], ...]) -> None:
    rng = np.random.default_rng(11)
    a, b = _quats(rng, shapes[0]), _quats(rng, shapes[1])
    b_close = np.broadcast_to(a, np.broadcast_shapes(a.shape, b.shape)) * (1 - 1e-12)  # the lerp branch
    v = rng.normal(size=(*shapes[1], 3)) * 1e3
    t = rng.random(np.broadcast_shapes(shapes[0], shapes[1]))
    assert np.array_equal(rot.multiply(a, b), _plain_multiply(a, b))
    assert np.array_equal(rot.rotate(a, v), _plain_rotate(a, v))
    assert np.array_equal(rot.slerp(a, b, t), _plain_slerp(a, b, t))
    assert np.array_equal(rot.slerp(a, -b, 0.25), _plain_slerp(a, -b, 0.25))  # the short arc
    assert np.array_equal(rot.slerp(a, b_close, t), _plain_slerp(a, b_close, t))
    raw = rng.normal(size=(*shapes[0], 4)) * 1e5
    assert np.array_equal(rot.normalize(raw), raw / np.linalg.norm(raw, axis=-1, keepdims=True))


def test_fast_paths_leave_their_inputs_alone() -> None:
    rng = np.random.default_rng(12)
    for shape in [(), (1,), (4, 1), (3,)]:
        a, b = _quats(rng, shape), -_quats(rng, shape)
        a0, b0 = a.copy(), b.copy()
        rot.slerp(a, b, 0.5)
        rot.multiply(a, b)
        fit.quat_log(b)
        assert np.array_equal(a, a0) and np.array_equal(b, b0)


def test_to_matrix_equals_scipy_to_the_bit() -> None:
    rng = np.random.default_rng(13)
    q = rng.normal(size=(20_000, 4)) * rng.choice([1e-3, 1.0, 1e3], size=(20_000, 1))  # normalised inside
    q[:3] = [[0, 0, 0, 1], [-0.0, 0.0, -0.0, -1.0], [1, 0, 0, 0]]
    assert np.array_equal(rot.to_matrix(q), Rotation.from_quat(q).as_matrix())
    assert rot.to_matrix(q.reshape(100, 200, 4)).shape == (100, 200, 3, 3)
    with pytest.raises(ValueError, match="zero norm"):
        rot.to_matrix(np.zeros((2, 4)))


def test_forward_kinematics_equals_the_per_joint_products() -> None:
    clip = make_clip(frames=300, fps=60, skeleton=make_skeleton(chain=4, branches=3), seed=4)
    world_r, world_p = kinematics.world_transforms(clip)
    parents = clip.skeleton.parents
    for j in range(clip.num_joints):
        p = parents[j]
        if p < 0:
            assert np.array_equal(world_p[:, j], clip.translations[:, j])
            continue
        assert np.array_equal(world_r[:, j], _plain_multiply(world_r[:, p], clip.rotations[:, j]))
        assert np.array_equal(world_p[:, j], world_p[:, p] + _plain_rotate(world_r[:, p], clip.translations[:, j]))
    assert world_p.flags.c_contiguous and world_r.flags.c_contiguous


@pytest.mark.parametrize("keys", [[0, 299], [0, 1, 2, 50, 51, 299], list(range(0, 300, 7)) + [299], [0, 150, 298, 299]])
def test_the_hat_solve_equals_the_sparse_solve_to_the_bit(keys: list[int]) -> None:
    rng = np.random.default_rng(14)
    k = np.array(keys)
    Y = np.concatenate([rng.normal(size=(300, 6)) * 1e3, np.zeros((300, 1)), -np.zeros((300, 1))], axis=1)
    Y[:, 0] = np.repeat([-0.0, 2.5], 150)
    expected = fit.solve_normal(fit.linear_basis(k, 300), Y)
    assert np.array_equal(fit._solve_hats(fit._Hats(k, 300), Y), expected)
    assert np.array_equal(np.signbit(fit._solve_hats(fit._Hats(k, 300), Y)), np.signbit(expected))


def test_the_tridiagonal_loop_equals_lapack_ptsv_to_the_bit() -> None:
    from scipy.linalg import solveh_banded

    rng = np.random.default_rng(15)
    for n in (2, 3, 40, 500):
        off = rng.random(n - 1) * rng.choice([1e-6, 1.0], size=n - 1)
        d = np.abs(np.concatenate([off, [0.0]])) + np.abs(np.concatenate([[0.0], off])) + rng.random(n) + 1e-12
        b = rng.normal(size=(n, 9)) * 1e3
        ab = np.stack([np.concatenate([[0.0], off]), d])
        assert np.array_equal(fit._solve_tridiagonal(d, off, b), solveh_banded(ab, b, check_finite=False))
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        fit._solve_tridiagonal(np.array([1.0, -1.0]), np.array([0.5]), np.ones((2, 1)))


def test_the_numpy_filters_equal_scipy_ndimage_to_the_bit() -> None:
    from scipy import ndimage

    from mocapcompress.compression import filters

    rng = np.random.default_rng(16)
    for shape in [(1,), (5,), (30, 7), (12, 900)]:
        v = rng.normal(size=shape) * rng.choice([1e-3, 1.0, 1e3], size=(*shape[:-1], 1))
        for sigma in (0.5, 1.3, 6.0, 12.5, 40.0):  # 40: radius 160, the scipy branch
            assert np.array_equal(filters.gaussian_filter1d(v, sigma),
                                  ndimage.gaussian_filter1d(v, sigma, axis=-1, mode="nearest"))
        for sigmas in ((6.0, 12.0), (12.0, 0.1, 1.3), (1.3, 40.0)):  # several scales in one pass, scipy's too
            for got, sigma in zip(filters.gaussian_filters1d(v, sigmas), sigmas, strict=True):
                want = ndimage.gaussian_filter1d(v, sigma, axis=-1, mode="nearest")
                assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
    for F in (1, 4, 301):
        for size in (1, 2, 5, 21, 1000):
            for v in (rng.random(F), (rng.random(F) > 0.6).astype(np.uint8)):
                expected = ndimage.maximum_filter1d(v, size=size, mode="constant", cval=0)
                got = filters.maximum_filter1d(v, size)
                assert got.dtype == expected.dtype and np.array_equal(got, expected)


def test_long_segments_take_the_sparse_product() -> None:
    # Two keys 3,000 frames apart: 3,000 sequential steps in the hat product, so the sparse one is used.
    rng = np.random.default_rng(17)
    Y = rng.normal(size=(3000, 4))
    for keys in ([0, 2999], [0, 10, 2999]):
        hats = fit._Hats(np.array(keys), 3000)
        assert hats.sparse is not None
        assert np.array_equal(fit._solve_hats(hats, Y), fit.solve_normal(fit.linear_basis(np.array(keys), 3000), Y))
    assert fit._Hats(np.array([0, 500, 1000, 1500, 2000, 2500, 2999]), 3000).sparse is None


def _segments(seed: int, segments: int, joints: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment ends ``(S, J, 4)`` with every slerp branch (nearly parallel, opposite signs, equal), and
    sorted samples ``seg`` of them at parameters ``t`` that include both ends."""
    rng = np.random.default_rng(seed)
    a, b = _quats(rng, (segments, joints)), _quats(rng, (segments, joints))
    b[::5] = a[::5] * (1 - 1e-12)  # the lerp branch
    b[1::7] = -a[1::7]  # the short arc
    b[2::9] = a[2::9]
    seg = np.sort(rng.integers(0, segments, 5 * segments))
    t = rng.random(seg.size)
    t[::4], t[1::4] = 0.0, 1.0
    return a, b, seg, t


@pytest.mark.parametrize("segments,joints", [(1, 1), (40, 7), (300, 36)])
def test_segment_slerp_equals_slerp_per_frame(segments: int, joints: int) -> None:
    a, b, seg, t = _segments(18, segments, joints)
    got = rot.SegmentSlerp(a, b).at(seg, t)
    want = _plain_slerp(a[seg], b[seg], t[:, None])
    assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))


def test_the_error_measurement_does_not_depend_on_its_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    from mocapcompress import metrics
    from mocapcompress.compression.discontinuities import step_frames
    from mocapcompress.compression.fit import fit_linear

    clip = make_clip(frames=1500, fps=60, skeleton=make_skeleton(chain=4, branches=3), seed=6)
    kclip = fit_linear(clip, np.r_[0:1500:37, 1499])
    ref = metrics.Reference(clip)
    whole = metrics.error_report(clip, kclip, ref)
    steps = step_frames(ref)
    monkeypatch.setattr(metrics, "_CHUNK", 97)
    monkeypatch.setattr("mocapcompress.compression.discontinuities._CHUNK", 50)
    blocks = metrics.error_report(clip, kclip, ref)
    assert np.array_equal(whole.position, blocks.position) and np.array_equal(whole.angle, blocks.angle)
    assert np.array_equal(whole.position, np.linalg.norm(kinematics.world_positions(kclip.sample())
                                                         - ref.positions, axis=-1))
    for got, want in zip(step_frames(ref), steps, strict=True):
        assert np.array_equal(got, want)


@pytest.mark.parametrize("segments,joints", [(1, 1), (40, 7), (300, 36)])
def test_joint_slerp_equals_segment_slerp_joint_by_joint(segments: int, joints: int) -> None:
    a, b, seg, t = _segments(19, segments, joints)
    want = rot.SegmentSlerp(a, b).at(seg, t)
    js = rot.JointSlerp(a, b)
    for j in range(joints):
        got = js.rows(j, seg, t, 1.0 - t if j % 2 else None)
        assert np.array_equal(got, want[:, j].T) and np.array_equal(np.signbit(got), np.signbit(want[:, j].T))


def _moving_offsets_clip(frames: int = 900, seed: int = 8):
    """A clip whose translations move on several joints (not only the root), with a few still rotations."""
    import mocapcompress as mc

    clip = make_clip(frames=frames, fps=60, skeleton=make_skeleton(chain=4, branches=3), seed=seed)
    tr = clip.translations.copy()
    rng = np.random.default_rng(seed)
    tr[:, 3] += np.sin(np.arange(frames) / 17.0)[:, None] * rng.normal(size=3)
    tr[:, 5, 1] = -0.0  # a signed zero that an interpolation of one value turns into +0.0
    r = clip.rotations.copy()
    r[:, 2] = r[0, 2]  # a joint that does not turn: every segment on the lerp branch
    return mc.Clip(clip.skeleton, clip.fps, r, tr, metadata=clip.metadata)


def test_positions_without_leaf_rotations_equal_world_transforms() -> None:
    clip = _moving_offsets_clip()
    _, want = kinematics.world_transforms(clip)
    world_r, got = kinematics._unscaled(clip.skeleton.parents, clip.rotations, clip.translations)
    assert world_r is None and got.flags.c_contiguous
    assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want))
    assert np.array_equal(kinematics.world_positions(clip, chunk=128), want)


def test_segment_errors_equal_the_plain_playback() -> None:
    from mocapcompress import metrics
    from mocapcompress.compression import budget

    clip = _moving_offsets_clip()
    ref = metrics.Reference(clip)
    rng = np.random.default_rng(3)
    keys = np.unique(np.r_[0, rng.choice(clip.num_frames, 60, replace=False), clip.num_frames - 1])
    a, b = keys[:-1], keys[1:]
    err, at = budget._Segments(ref).evaluate(a, b)
    # The plain way: slerp and lerp every frame, forward kinematics of the whole playback, worst joint per segment.
    f = np.arange(clip.num_frames)
    i = np.clip(np.searchsorted(keys, f, side="right") - 1, 0, keys.size - 2)
    t = (f - keys[i]) / (keys[i + 1] - keys[i])
    rots = _plain_slerp(clip.rotations[keys[i]], clip.rotations[keys[i + 1]], t[:, None])
    tr = clip.translations[keys[i]] + (clip.translations[keys[i + 1]] - clip.translations[keys[i]]) * t[:, None, None]
    import mocapcompress as mc

    playback = kinematics.world_positions(mc.Clip(clip.skeleton, clip.fps, rots, tr))
    e = metrics.position_errors(playback, ref.positions).max(axis=1)
    for s, (lo, hi) in enumerate(zip(a, b, strict=True)):
        if hi - lo > 1:
            inside = e[lo + 1:hi]
            assert err[s] == inside.max() and at[s] == lo + 1 + int(np.argmax(inside))
        else:
            assert err[s] == 0.0 and at[s] == lo


@pytest.mark.parametrize("floor,speed", [(0.08, 10.0), (0.0, 10.0), (0.02, 0.5), (-1.0, 10.0)])
def test_the_step_scan_equals_the_test_at_every_frame(floor: float, speed: float,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import mocapcompress as mc
    from mocapcompress import metrics
    from mocapcompress.compression import discontinuities

    clip = make_clip(frames=700, fps=60, skeleton=make_skeleton(chain=3, branches=2), seed=9)
    r = clip.rotations.copy()
    r[300:, 4] = rot.multiply(rot.from_euler([[0.0, 0.0, 170.0]], "ZYX"), r[300:, 4])  # a flip
    tr = clip.translations.copy()
    tr[500:, 0] += 40.0  # a root jump
    clip = mc.Clip(clip.skeleton, clip.fps, r, tr, metadata=clip.metadata)
    ref = metrics.Reference(clip)
    # The plain test: every frame step and joint, its two neighbours (the one there is at the clip's ends).
    P = ref.positions
    step = metrics.position_errors(P[1:], P[:-1])
    before = np.r_[step[1:2], step[:-1]]
    after = np.r_[step[1:], step[-2:-1]]
    around = np.maximum(before, after)
    h = ref.body_height
    jump = (step > 4.0 * np.maximum(around, 1e-6 * h)) & (step > floor * h)
    jump |= step > speed * h / clip.fps
    want = np.flatnonzero(jump.any(axis=1))
    assert want.size >= 2  # the flip and the jump at least
    for chunk in (4096, 50):
        monkeypatch.setattr(discontinuities, "_CHUNK", chunk)
        frames, size = discontinuities.step_frames(ref, floor=floor, speed_limit=speed)
        assert np.array_equal(frames, want) and np.array_equal(size, step[want].max(axis=1))


def test_slerp_over_many_blocks_equals_the_plain_formula() -> None:
    # More quaternions than one block of rows, a partial last block, broadcast and strided inputs.
    rng = np.random.default_rng(21)
    n = 2 * rot._SLERP_BLOCK + 123
    a, b = _quats(rng, (n, 3)), _quats(rng, (n, 3))
    b[::5] = -a[::5]  # the short arc
    b[1::7] = a[1::7] * (1 - 1e-12)  # the lerp branch
    t = rng.random((n, 3))
    t[::9] = 0.0
    t[1::9] = 1.0
    assert np.array_equal(rot.slerp(a, b, t), _plain_slerp(a, b, t))
    strided = _quats(rng, (n, 6))[:, ::2]
    assert np.array_equal(rot.slerp(strided, b, t[:, :1]), _plain_slerp(strided, b, t[:, :1]))
    assert np.array_equal(rot.slerp(a[0], b, 0.3), _plain_slerp(a[0], b, 0.3))
    assert rot.slerp(a[:0], b[:0], t[:0]).shape == (0, 3, 4)


@pytest.mark.parametrize("frames", [1, 4096, 9000])
def test_forward_kinematics_in_blocks_equals_one_block(frames: int) -> None:
    # The blocks share their scratch rows; the last block is shorter than the others.
    clip = make_clip(frames=frames, fps=60, skeleton=make_skeleton(chain=4, branches=3), seed=5)
    whole = kinematics.world_positions(clip, chunk=None)
    assert np.array_equal(kinematics.world_positions(clip, chunk=4096), whole)
    assert np.array_equal(kinematics.world_positions(clip, chunk=1000), whole)
    assert np.array_equal(kinematics.world_transforms(clip)[1], whole)


def test_curve_blocks_in_frame_blocks_equal_euler_curves_per_block(monkeypatch: pytest.MonkeyPatch) -> None:
    # Groups of joints and blocks of frames (a partial last one) for the angles, then each block's own curves.
    from mocapcompress.compression import curves

    clip = make_clip(frames=1000, fps=60, skeleton=make_skeleton(chain=4, branches=3), seed=6)
    whole = list(curves.curve_blocks(clip, "XZY", block_values=3 * 1000 * 2))  # defaults: one frame block
    monkeypatch.setattr(curves, "_EULER_FRAMES", 300)
    monkeypatch.setattr(curves, "_GROUP_VALUES", 3 * 1000 * 5)
    blocked = list(curves.curve_blocks(clip, "XZY", block_values=3 * 1000 * 2))
    assert len(blocked) == len(whole) > 2
    orders = curves.joint_orders(clip, "XZY")
    for a, b in zip(blocked, whole, strict=True):
        assert np.array_equal(a.values, b.values) and np.array_equal(a.joints, b.joints) and a.labels == b.labels
        js = np.unique(a.joints)
        if a.labels[0].endswith("rot"):
            plain = curves.euler_curves(clip.rotations[:, js], orders[js[0]])
            assert np.array_equal(a.values, plain[curves._animated(plain, curves._ANGLE_EPS)])


def _plain_run_representatives(candidate: np.ndarray, score: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    frames, curves = [], []
    for c in range(candidate.shape[0]):
        f = 0
        while f < candidate.shape[1]:
            if not candidate[c, f]:
                f += 1
                continue
            end = f
            while end < candidate.shape[1] and candidate[c, end]:
                end += 1
            frames.append(f + int(np.argmax(score[c, f:end])))  # the first maximum
            curves.append(c)
            f = end
    return np.array(frames, np.int64), np.array(curves, np.int64)


def test_run_representatives_equal_a_loop_over_runs() -> None:
    from mocapcompress.compression.methods import saliency

    rng = np.random.default_rng(22)
    candidate = rng.random((5, 300)) < 0.6
    candidate[2] = True  # one run over the whole curve
    candidate[3] = False
    score = np.round(rng.random((5, 300)), 1)  # ties
    got = saliency._run_representatives(candidate, score)
    want = _plain_run_representatives(candidate, score)
    assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


def test_saliency_in_blocks_equals_one_block_of_every_curve() -> None:
    # Blocks of joints, the candidates' union as a mask: the same keys, candidates and importance as
    # the steps run once on the matrix of all curves with np.unique.
    from mocapcompress.compression import curves
    from mocapcompress.compression.methods import saliency

    clip = make_clip(frames=3000, fps=120, skeleton=make_skeleton(chain=4, branches=3), seed=7)
    res = saliency.saliency_analysis(clip)
    mc = curves.motion_curves(clip)
    F = clip.num_frames
    frames, strength = saliency._block_candidates(mc.values, saliency.DEFAULTS["sigma"] * clip.fps, True)
    importance = np.zeros(F)
    np.maximum.at(importance, frames, strength)
    ends = np.array([0, F - 1])
    candidates = np.unique(np.concatenate([ends, frames]))
    keys = saliency._suppress_close(candidates, importance, int(round(saliency.DEFAULTS["min_gap"] * clip.fps)), F,
                                    fixed=ends)
    assert np.array_equal(res.candidates, candidates) and res.candidates.dtype == np.int64
    assert np.array_equal(res.importance, importance)
    assert np.array_equal(res.keys, keys)
