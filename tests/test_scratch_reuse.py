"""Steps that now reuse their buffers give the bits of the plain formulas they replace (issue 18)."""

from __future__ import annotations

import numpy as np
import pytest

from mocapcompress.compression import curves
from mocapcompress.compression.filters import gaussian_filters1d
from mocapcompress.compression.methods import saliency
from mocapcompress.scratch import Scratch
from mocapcompress_bvh import _read

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


def _plain_half_tangents(t: np.ndarray, order: str) -> np.ndarray:
    """The quaternion step as it was written before its scratch buffers."""
    t2 = t * t
    inv = 1.0 / (1.0 + t2)
    s = 2.0 * t * inv
    c = (1.0 - t2) * inv
    sa, sb, sc = s
    ca, cb, cc = c
    i, j, k = ("XYZ".index(x) for x in order)
    esc, ecc = (sc, cc) if (j - i) % 3 == 1 else (-sc, -cc)
    sa_cb, ca_sb, ca_cb, sa_sb = sa * cb, ca * sb, ca * cb, sa * sb
    q = np.empty((4,) + t.shape[1:])
    np.multiply(cc, sa_cb, out=q[i])
    q[i] += esc * ca_sb
    np.multiply(cc, ca_sb, out=q[j])
    q[j] -= esc * sa_cb
    np.multiply(sc, ca_cb, out=q[k])
    q[k] += ecc * sa_sb
    np.multiply(cc, ca_cb, out=q[3])
    q[3] -= esc * sa_sb
    return q


@pytest.mark.parametrize("order", ORDERS)
def test_half_tangents_with_scratch_are_the_plain_bits(order: str) -> None:
    rng = np.random.default_rng(7)
    scratch = Scratch()
    for shape in [(3, 64, 5), (3, 17, 5), (3, 64, 5), (3, 1, 1)]:  # reuse, a new shape, back again
        t = rng.uniform(-1.0, 1.0, shape)
        t[:, ::3] = 0.0
        t[:, 1::5] = -0.0
        t[:, 2::7] = 1.0
        want = _plain_half_tangents(t, order).tobytes()
        assert _read._from_half_tangents(t, order).tobytes() == want
        out = np.empty((4,) + shape[1:])
        assert _read._from_half_tangents(t, order, out, scratch) is out
        assert out.tobytes() == want


def test_tangent_buffers_are_not_shared_by_pending_chunks() -> None:
    """Two chunks pending at once (a completed carry and a chunk's whole blocks) get two buffers."""
    frames = _read._Frames.__new__(_read._Frames)
    frames.groups = [("ZYX", slice(0, 2), slice(0, 6), 2)]
    frames.pending, frames.buffers = [], []
    a = frames._tangents(10)
    frames.pending.append((None, a, 0))
    b = frames._tangents(12)
    assert a.shape == (3, 10, 2) and b.shape == (3, 12, 2)
    assert not np.shares_memory(a, b)
    frames.pending.clear()
    assert np.shares_memory(frames._tangents(9), a)  # settled: its buffer is handed out again


def _plain_block_candidates(values: np.ndarray, sigma_frames: float, smooth_extrema: bool):
    g1, g2 = gaussian_filters1d(values, (sigma_frames, 2.0 * sigma_frames))
    S, smooth = np.abs(g1 - g2), g1
    mean = S.mean(axis=1)
    live = mean > 1e-12 * (1.0 + np.abs(values).max(axis=1))
    if not live.all():
        S, values, smooth, mean = S[live], values[live], smooth[live], mean[live]
    if S.shape[0] == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    rel = S / mean[:, None]
    ext = saliency._extrema(smooth if smooth_extrema else values)
    score = ext + rel / (1.0 + rel)
    frames, cols = saliency._run_representatives(rel > 1.0, score)
    return frames, rel[cols, frames]


@pytest.mark.parametrize("smooth_extrema", [True, False])
@pytest.mark.parametrize("constant", [False, True])
def test_block_candidates_are_the_plain_bits(smooth_extrema: bool, constant: bool) -> None:
    rng = np.random.default_rng(3)
    values = np.cumsum(rng.standard_normal((3, 2000)), axis=1)
    values[1] *= -1.0
    if constant:
        values[2] = -0.0  # a straight line: dropped by the live test
    for got, want in zip(saliency._block_candidates(values.copy(), 6.0, smooth_extrema),
                         _plain_block_candidates(values.copy(), 6.0, smooth_extrema), strict=True):
        assert got.dtype == want.dtype and got.tobytes() == want.tobytes()


def test_curve_saliency_is_the_plain_bits() -> None:
    values = np.cumsum(np.random.default_rng(5).standard_normal((4, 3000)), axis=1)
    g1, g2 = gaussian_filters1d(values, (6.0, 12.0))
    S, smooth = saliency.curve_saliency(values, 6.0)
    assert S.tobytes() == np.abs(g1 - g2).tobytes() and smooth.tobytes() == g1.tobytes()


def _plain_euler_radians(q: np.ndarray, order: str) -> np.ndarray:
    """The Euler step as it was written before it took ``out``: three angles, then stacked."""
    i, j, k = ("XYZ".index(a) for a in order)
    s = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    x, y, z, w = (np.ascontiguousarray(q[..., c].T) for c in range(4))

    def m(r: int, c: int) -> np.ndarray:
        v = (x, y, z)
        if r == c:
            a, b = v[(r + 1) % 3], v[(r + 2) % 3]
            return 1.0 - 2.0 * (a * a + b * b)
        sign = 1.0 if (c - r) % 3 == 1 else -1.0
        return 2.0 * (v[r] * v[c] - sign * v[3 - r - c] * w)

    b = np.arcsin(np.clip(s * m(i, k), -1.0, 1.0))
    a = np.arctan2(-s * m(j, k), m(k, k))
    c = np.arctan2(-s * m(i, j), m(i, i))
    return np.stack([a, b, c], axis=1)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_radians_into_out_are_the_stacked_bits(order: str) -> None:
    rng = np.random.default_rng(11)
    q = rng.standard_normal((500, 3, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[::50] = [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]  # gimbal lock in some orders
    want = _plain_euler_radians(q, order).tobytes()
    assert curves._euler_radians(q, order).tobytes() == want
    out = np.empty((3, 3, 800))[:, :, 100:600]  # a window of a longer array, as _grouped_radians passes
    curves._euler_radians(q, order, out=out)
    assert np.ascontiguousarray(out).tobytes() == want
