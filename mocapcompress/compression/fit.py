"""Optimised key values: with the key times fixed, the values that reconstruct the clip best.

The seed method copies the original pose at each key. Between keys playback
interpolates, so the best value at a key is not the pose there but the one
that makes the interpolated curve closest to the original over the whole
segment on either side. With the key times fixed, every interpolated curve is
linear in the key values: ``x(f) = sum_k B[f, k] v_k`` with ``B`` the hat
functions of the keys (two non-zeros per row), so the best values are one
sparse least-squares solve per clip, ``(B^T B) V = B^T X``, shared by every
channel at once (``X`` is ``(F, C)``: all joints' components side by side).

- Translations and scales: exactly that solve; lerp is what playback does.
- Rotations: playback slerps, which is not linear in the quaternion
  components. The components are fitted first (the solve above, then
  normalised), then refined by Gauss-Newton steps in the tangent space of
  each key: the residual at each frame is the rotation vector
  ``log(recon^-1 original)``, spread over the two keys of its segment by
  the same hat weights, and each key moves by ``exp`` of its solved
  correction. Keys stay unit by construction and, being small corrections of
  a continuous fit, continuous.

Everything is one banded factorisation and a few dense products over all
frames: no Python loop over frames or channels. The rotation residual runs in
blocks of a few hundred frames (the slerp angle once per segment, the residual
of a group of joints at a time), so a long clip needs no full-size temporary;
joints that do not move, and joints a step did not improve (their next step
would be the same), are not evaluated again. Every joint's fit is independent
of the others', so none of this changes a bit. Clips longer than
:data:`LONG_CLIP_FRAMES` take one Gauss-Newton step by default instead of three.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.model import Clip, KeyframedClip

if TYPE_CHECKING:
    import scipy.sparse as sp

# scipy is imported inside the functions: scipy.sparse alone costs ~0.1 s, and the default fit
# (fit_linear) needs only scipy.linalg's banded solver.

__all__ = ["segment_positions", "linear_basis", "solve_normal", "fit_linear", "quat_log", "quat_exp"]

#: Frame-joint columns per block of the rotation residual.
_BLOCK = 8192

_GN_STEPS = 3  # Gauss-Newton steps on the rotations; the third changes errors by < 1e-4 of the first

#: Beyond this many frames (no shared test clip comes near: the longest has 4,511), ``fit_linear`` takes
#: :data:`_GN_STEPS_LONG` steps by default. Each step is a residual pass over every frame and joint;
#: on the 200,000-frame benchmark clip the later steps lowered neither error (one step: mean world error
#: 0.112389 vs 0.112394 scene units with three, max 2.30326 vs 2.32816) and cost a third of the fit.
LONG_CLIP_FRAMES = 20_000
_GN_STEPS_LONG = 1


def segment_positions(keys: NDArray[np.int64],
                      frames: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Segment index ``i`` (keys ``i, i+1``) and local parameter ``t`` in [0, 1] of every frame, as ``sample()``."""
    K = keys.size
    if K == 1:
        return np.zeros(frames.size, np.int64), np.zeros(frames.size)
    i0 = np.clip(np.searchsorted(keys, frames, side="right") - 1, 0, K - 2)
    t = (frames - keys[i0]) / (keys[i0 + 1] - keys[i0])
    return i0.astype(np.int64), t


def linear_basis(keys: NDArray[np.int64], num_frames: int) -> sp.csr_matrix:
    """Hat functions of ``keys`` at every frame: ``(F, K)`` sparse, two non-zeros per row."""
    f = np.arange(num_frames, dtype=np.float64)
    i0, t = segment_positions(keys, f)
    import scipy.sparse as sp

    K = keys.size
    if K == 1:
        return sp.csr_matrix(np.ones((num_frames, 1)))
    rows = np.repeat(np.arange(num_frames), 2)
    cols = np.stack([i0, i0 + 1], axis=1).ravel()
    vals = np.stack([1.0 - t, t], axis=1).ravel()
    return sp.csr_matrix((vals, (rows, cols)), shape=(num_frames, K))


def solve_normal(A: sp.spmatrix, Y: NDArray[np.float64], ridge: NDArray[np.float64] | float = 0.0,
                 order: NDArray[np.int64] | None = None) -> NDArray[np.float64]:
    """Least squares ``min |A x - y|^2 + ridge |x|^2`` for every column of ``Y`` ``(F, C)``; returns ``(n, C)``.

    ``A^T A`` is small (a few times the key count) and, with the unknowns in
    time order, banded: one banded Cholesky (LAPACK ``pbsv``) serves every
    channel. ``order`` lists the columns of ``A`` in time order when they are
    stored otherwise (the cubic design groups values and tangents); a normal
    matrix that is not narrowly banded falls back to a sparse LU.
    """
    import scipy.sparse as sp
    from scipy.linalg import solveh_banded
    from scipy.sparse.linalg import splu

    A = sp.csc_matrix(A)
    n = A.shape[1]
    if order is not None:
        A = A[:, order]
    r = np.broadcast_to(np.asarray(ridge, np.float64), (n,))
    if order is not None:
        r = r[order]
    N = (A.T @ A).tocoo()
    # A hair of ridge everywhere keeps unobserved unknowns (keys with no frame between them) at zero.
    diag = N.diagonal()
    rhs = np.asarray(A.T @ Y)
    reg = r + 1e-12 * (1.0 + diag.max(initial=0.0))
    band = int(np.max(np.abs(N.row - N.col), initial=0))
    if band <= 8:
        ab = np.zeros((band + 1, n))
        upper = N.col >= N.row
        # Upper banded storage: ab[band + i - j, j] = N[i, j].
        np.add.at(ab, (band + N.row[upper] - N.col[upper], N.col[upper]), N.data[upper])
        ab[band] += reg
        x = solveh_banded(ab, rhs, check_finite=False)
    else:
        x = splu((N + sp.diags(reg)).tocsc()).solve(rhs)
    if order is not None:
        out = np.empty_like(x)
        out[order] = x
        return out
    return x


class _Hats:
    """The hat basis of ``keys`` over ``F`` frames as its two weights per frame (what :func:`linear_basis`
    stores): frame ``f`` is ``(1 - t[f])`` of key ``i0[f]`` plus ``t[f]`` of key ``i0[f] + 1``."""

    def __init__(self, keys: NDArray[np.int64], num_frames: int) -> None:
        self.num_keys = int(keys.size)
        #: The tridiagonal normal matrix's L D L^T factors, once a solve has made them (see _solve_rhs).
        self.factors: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self.i0, self.t = segment_positions(keys, np.arange(num_frames, dtype=np.float64))
        self.w0 = 1.0 - self.t
        # Two long neighbouring segments mean as many steps in transpose_times: beyond _STEPS_MAX frames
        # the sparse product (same bits) is faster, and scipy's import is paid back.
        gaps = np.diff(keys)
        self.sparse = linear_basis(keys, num_frames) if (
            gaps.size > 0 and int((gaps[:-1] + gaps[1:]).max(initial=gaps.max())) + 1 > _STEPS_MAX) else None
        if self.sparse is not None:
            return
        self._order: NDArray[np.int64] | None = None
        self._by_count = self._counts = self._starts = np.zeros(0, np.int64)
        # Per step s: how many keys (in _by_count order) have an s-th term, where it is, and its frame.
        self._steps: list[tuple[int, NDArray[np.int64], NDArray[np.int64]]] = []
        # The normal matrix B^T B (tridiagonal), summed frame by frame like the sparse product does.
        self.diag = self.transpose_times(np.ones((num_frames, 1)), squared=True)[:, 0]
        self.upper = np.zeros(max(self.num_keys - 1, 0))
        if self.num_keys > 1:
            np.add.at(self.upper, self.i0, self.w0 * self.t)

    def transpose_times(self, Y: NDArray[np.float64], squared: bool = False) -> NDArray[np.float64]:
        """``B^T Y`` ``(K, C)`` for ``Y`` ``(F, C)`` (``squared``: ``(B * B)^T Y``), equal to scipy's CSR product.

        That product sums each key's terms one after the other in frame order, starting from 0:
        first the frames weighting key ``k`` by ``t`` (segment ``k - 1``), then those weighting it by
        ``1 - t`` (segment ``k``). The terms are gathered in that order and added the same way,
        the ``s``-th term of every key at once (NumPy's own reductions sum pairwise, not in order).
        """
        if self._order is None:
            F, K = self.t.size, self.num_keys
            target = np.concatenate([self.i0 + 1, self.i0]) if K > 1 else self.i0
            # Stable: for one key, the t-weighted (earlier) frames first, each pass in frame order.
            self._order = np.argsort(target, kind="stable")
            counts = np.bincount(target, minlength=K)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            self._by_count = np.argsort(-counts, kind="stable")  # keys with most terms first
            self._counts = counts[self._by_count]
            self._starts = starts[self._by_count]
            frames = self._order % F  # key after key
            active = counts.size
            for step in range(int(self._counts[0]) if counts.size else 0):
                while active and self._counts[active - 1] <= step:  # counts descend: the active keys, a prefix
                    active -= 1
                at = self._starts[:active] + step
                self._steps.append((active, at, frames[at]))
        w0, w1 = (self.w0 * self.w0, self.t * self.t) if squared else (self.w0, self.t)
        weights = (np.concatenate([w1, w0]) if self.num_keys > 1 else w0)[self._order]
        K = self.num_keys
        out = np.zeros((K, Y.shape[1]))
        # Blocks of keys, all the steps of one block before the next: the block's sums stay in cache
        # (a step over every key at once streams (K, C) through memory, ~50 times). Each key's terms are
        # still added in the same order.
        block = max(1, _SUM_BLOCK // max(1, Y.shape[1]))
        for k0 in range(0, K, block):
            k1 = min(K, k0 + block)
            for active, at, frames_at in self._steps:
                if active <= k0:  # the active keys are a prefix that shrinks step by step
                    break
                k = min(active, k1)
                out[k0:k] += weights[at[k0:k], None] * Y[frames_at[k0:k]]
        result = np.empty_like(out)
        result[self._by_count] = out
        return result


def _solve_hats(B: _Hats, Y: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`solve_normal` of :func:`linear_basis` (no ridge), to the bit, without building sparse matrices
    (scipy.sparse costs ~0.1 s to import, more than the solve)."""
    if B.sparse is not None:
        return solve_normal(B.sparse, Y)
    return _solve_rhs(B, B.transpose_times(Y))


def _solve_rhs(B: _Hats, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
    """The hat solve of :func:`_solve_hats` from its right-hand side ``B^T Y`` ``(K, C)`` (non-sparse ``B``)."""
    n = B.num_keys
    reg = np.zeros(n) + 1e-12 * (1.0 + B.diag.max(initial=0.0))
    band = 1 if np.any(B.upper != 0.0) else 0  # the sparse product stores no exact zeros
    ab = np.zeros((band + 1, n))
    if band:
        ab[0, 1:] = B.upper
    ab[band] = B.diag
    ab[band] += reg
    if band == 1 and n <= _TRIDIAGONAL_LOOP_MAX:
        if B.factors is None:  # the same matrix for every solve on these keys: factorised once
            B.factors = _factor_tridiagonal(ab[1], ab[0, 1:])
        return _substitute(*B.factors, rhs)
    from scipy.linalg import solveh_banded

    return np.asarray(solveh_banded(ab, rhs, check_finite=False))


#: Sums (keys times channels) per block of _Hats.transpose_times: half a megabyte.
_SUM_BLOCK = 65536

#: Most terms one key may sum in _Hats.transpose_times (its two segments' frames) before the sparse product.
_STEPS_MAX = 1024

#: Up to this many keys the tridiagonal solve runs as a NumPy loop over the keys (vectorised over the
#: channels); beyond, scipy's LAPACK call is faster than its import. Both give the same bits.
_TRIDIAGONAL_LOOP_MAX = 4096


def _solve_tridiagonal(d: NDArray[np.float64], e: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x`` ``(n, C)`` with ``T x = b`` for the symmetric positive definite tridiagonal ``T`` (diagonal
    ``d`` ``(n,)``, off-diagonal ``e`` ``(n - 1,)``).

    The ``L D L^T`` factorisation and the two substitutions of LAPACK ``ptsv`` (what
    :func:`scipy.linalg.solveh_banded` calls for one off-diagonal), step for step in the same
    order, so the result is the same to the bit (checked on every system the fit builds for the
    shared CMU clips) while scipy.linalg is not imported (~0.15 s).

    Raises
    ------
    numpy.linalg.LinAlgError
        When ``T`` is not positive definite.
    """
    return _substitute(*_factor_tridiagonal(d, e), b)


def _factor_tridiagonal(d: NDArray[np.float64], e: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                                 NDArray[np.float64]]:
    """The ``L D L^T`` factors of :func:`_solve_tridiagonal`'s ``T``: ``D``'s diagonal and ``L``'s sub-diagonal."""
    d = np.array(d, dtype=np.float64)
    e = np.array(e, dtype=np.float64)
    n = d.size
    for i in range(n - 1):  # factorisation: sequential by nature, n scalar steps
        if not d[i] > 0.0:
            raise np.linalg.LinAlgError(f"the fit's normal matrix is not positive definite (pivot {i})")
        ei = e[i]
        e[i] = ei / d[i]
        d[i + 1] = d[i + 1] - e[i] * ei
    if n and not d[n - 1] > 0.0:
        raise np.linalg.LinAlgError(f"the fit's normal matrix is not positive definite (pivot {n - 1})")
    return d, e


def _substitute(d: NDArray[np.float64], e: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x`` ``(n, C)`` from the factors of :func:`_factor_tridiagonal` and ``b``: the two substitutions."""
    x = np.array(b, dtype=np.float64)
    n = d.size
    for i in range(1, n):  # L y = b, each step over all channels at once
        x[i] -= x[i - 1] * e[i - 1]
    if n:
        x[n - 1] /= d[n - 1]
    for i in range(n - 2, -1, -1):  # D L^T x = y
        x[i] = x[i] / d[i] - x[i + 1] * e[i]
    return x


def quat_log(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors (radians, axis times angle) of unit quaternions ``(..., 4)`` -> ``(..., 3)``."""
    q = np.asarray(q, np.float64)
    return rot.from_rows(_log_rows(rot.to_rows(q)), (*q.shape[:-1], 3))


def _log_rows(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`quat_log` on component rows ``(4, N)`` -> ``(3, N)`` (see :func:`mocapcompress.rotations.to_rows`);
    ``q`` is overwritten."""
    np.negative(q, out=q, where=q[3] < 0)  # the w >= 0 half
    v = q[:3]
    s = v[0] * v[0]
    s += v[1] * v[1]
    s += v[2] * v[2]
    np.sqrt(s, out=s)  # np.linalg.norm's value: the squares summed in index order
    angle = np.arctan2(s, q[3])
    angle *= 2.0
    # angle / s -> 2 as s -> 0 (first order of 2 atan2(s, w) / s with w -> 1).
    scale = np.divide(angle, s, out=np.full_like(s, 2.0), where=s > 1e-12)
    v *= scale
    return v


def quat_exp(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions ``(..., 4)`` of rotation vectors ``(..., 3)``, inverse of :func:`quat_log`."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([r * k, np.cos(half)], axis=-1)


class _Residual:
    """``log(recon^-1 original)`` of slerped key quaternions, frame block after frame block (see module notes).

    The slerp's angle between two keys is a property of the segment, not of the frame: it is computed
    once per segment and joint, and only the weights ``sin(t theta) / sin(theta)`` per frame. Every
    operation is the one :func:`mocapcompress.rotations.slerp_rows` and :func:`_log_rows` apply, on the
    same values, so the residual is the same to the bit; no full-length temporary but the output.

    Parameters
    ----------
    rotations : ndarray, shape (F, J, 4)
        The original's local rotations.
    B : _Hats
        The keys' hat basis (segment and parameter of every frame).
    """

    def __init__(self, rotations: NDArray[np.float64], B: _Hats) -> None:
        self.rotations = rotations
        self.i0, self.t = B.i0, B.t

    def __call__(self, q: NDArray[np.float64], joints: NDArray[np.int64], out: NDArray[np.float64]) -> None:
        """Write the residual of key quaternions ``q`` ``(K, n, 4)`` of ``joints`` ``(n,)`` into ``out``
        ``(F, n, 3)``."""
        n = joints.size
        keyed = rot.to_rows(q).reshape(4, q.shape[0], n)  # (4, K, n): components of one key and joint together
        F = self.t.size
        J = self.rotations.shape[1]
        # Each segment's slerp angle, once for the whole clip (a segment's frames may span two blocks).
        a_seg = keyed[:, :-1].copy()  # contiguous: np.take along an axis of a strided view is several times slower
        b_seg = keyed[:, 1:].copy()
        near, theta, sin_theta = rot.short_arc(a_seg, b_seg)  # nearly parallel: lerp (see rotations.slerp_rows)
        any_near = bool(near.any())
        # The original's components of these joints, gathered by column from each block of frames.
        columns = [joints * 4 + c for c in range(4)]
        step = max(1, _BLOCK // n)
        original = np.empty((4, min(step, F), n))
        for lo in range(0, F, step):  # blocks of frames: every temporary stays in cache
            hi = min(F, lo + step)
            seg = self.i0[lo:hi]
            a = np.take(a_seg, seg, axis=1).reshape(4, -1)
            b = np.take(b_seg, seg, axis=1).reshape(4, -1)
            th = np.take(theta, seg, axis=0).reshape(-1)
            st = np.take(sin_theta, seg, axis=0).reshape(-1)
            t = np.repeat(self.t[lo:hi], n)
            close = np.take(near, seg, axis=0).reshape(-1) if any_near else None
            wa, wb = rot.slerp_weights(t, th, st, close)
            recon = rot.blend_rows(a, b, wa, wb)
            block = self.rotations[lo:hi].reshape(hi - lo, J * 4)
            rows = original[:, :hi - lo]
            for c in range(4):
                np.take(block, columns[c], axis=1, out=rows[c])
            # log(conjugate(recon) * original), the conjugate folded into the product's signs.
            res = _log_rows(rot.multiply_rows(recon, rows.reshape(4, -1), conjugate_a=True))
            target = out[lo:hi].reshape(-1, 3)
            for c in range(3):  # a row per component: a third of the time of one transposed copy
                target[:, c] = res[c]


def _fit_rotations(clip: Clip, keys: NDArray[np.int64], B: _Hats, steps: int,
                   moving: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
    """Key quaternions ``(K, J, 4)`` whose slerp best matches the clip's rotations (see module notes).

    ``moving`` (J,) marks the joints to fit; the others get the component fit only (the caller
    overwrites them). Each joint's fit is independent of the others', so leaving joints out, or
    stopping a joint whose step made it worse (its next step would be the same one), changes no bit
    of the others.
    """
    F, J = clip.num_frames, clip.num_joints
    K = keys.size
    q = _solve_hats(B, clip.rotations.reshape(F, J * 4)).reshape(K, J, 4)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(norm > 1e-9, q / np.where(norm > 1e-9, norm, 1.0), clip.rotations[keys])
    q = rot.make_continuous(q, axis=0)
    if K == 1 or steps <= 0:
        return q
    active = np.arange(J) if moving is None else np.flatnonzero(moving)
    if active.size == 0:
        return q
    residual = _Residual(clip.rotations, B)
    # Joints in groups: one group's residual at a time, so the only full-length temporary is
    # (F, _GROUP, 3) (a few MB per thousand frames), whatever the joint count.
    group = max(_GROUP, _GROUP_VALUES // (3 * F))
    buffer = np.empty(F * (min(group, active.size) + 1) * 3)

    def evaluate(qa: NDArray[np.float64], joints: NDArray[np.int64],
                 solve: bool) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
        """Squared residual per joint (``np.einsum``'s value) and, with ``solve``, the Gauss-Newton step
        ``(K, n, 3)``."""
        n = joints.size
        cost = np.empty(n)
        delta = np.empty((K, n, 3)) if solve else None
        for lo, hi in _groups(n, group):
            g_joints, g_q = joints[lo:hi], qa[:, lo:hi]
            pad = hi - lo == 1 and J > 1  # einsum sums one joint in another order than two or more
            if pad:
                other = 1 if g_joints[0] == 0 else 0
                g_joints = np.array([g_joints[0], other])
                g_q = np.concatenate([g_q, q[:, [other]]], axis=1)
            resid = buffer[:F * g_joints.size * 3].reshape(F, g_joints.size, 3)
            residual(g_q, g_joints, resid)
            cost[lo:hi] = np.einsum("fjc,fjc->j", resid, resid)[:hi - lo]
            if delta is not None:
                if pad:
                    resid = np.ascontiguousarray(resid[:, :1])
                delta[:, lo:hi] = _solve_hats(B, resid.reshape(F, -1)).reshape(K, -1, 3)
        return cost, delta

    cost, delta = evaluate(q[:, active], active, solve=True)
    for step in range(steps):
        assert delta is not None
        # The step's keys a group of joints at a time (each joint's are its own): a long clip's (K, J, 4)
        # temporaries of the product were the compression's peak memory.
        stepped = np.empty((K, active.size, 4))
        for lo, hi in _groups(active.size, group):
            stepped[:, lo:hi] = rot.normalize(rot.multiply(q[:, active[lo:hi]], quat_exp(delta[:, lo:hi])))
        trial = rot.make_continuous(stepped, axis=0)
        c2, next_delta = evaluate(trial, active, solve=step + 1 < steps)
        # The step ignores how slerp carries a key's correction across the segment: keep it
        # only for the joints it helps (large turns between keys), so no step makes a joint worse.
        # A joint it does not help is done: its next step would be this one again.
        better = c2 < cost
        q[:, active[better]] = trial[:, better]
        if not better.any():
            break
        active, cost = active[better], c2[better]
        delta = None if next_delta is None else next_delta[:, better]
    return q


def _solve_moving(B: _Hats, values: NDArray[np.float64], still: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Fitted key values ``(K, J, C)`` of ``values`` ``(F, J, C)``: the hat solve for the joints that move, the
    first frame's value for the ones ``still`` ``(J,)``."""
    F, J, C = values.shape
    K = B.num_keys
    out = np.empty((K, J, C))
    out[:, still] = values[0, still]
    moving = ~still
    if moving.all():
        out[:] = _solve_hats(B, values.reshape(F, J * C)).reshape(K, J, C)
    elif 2 * int(moving.sum()) <= J:  # a few moving joints (the root, mostly): their columns copied
        out[:, moving] = _solve_hats(B, values[:, moving].reshape(F, -1)).reshape(K, -1, C)
    elif moving.any():
        out[:, moving] = _solve_hats(B, values.reshape(F, J * C)).reshape(K, J, C)[:, moving]
    return out


#: Joints per group in the Gauss-Newton residual (see _fit_rotations): at least this many, more while
#: a group's residual holds at most _GROUP_VALUES numbers (short clips: every joint in one group).
_GROUP = 8
_GROUP_VALUES = 1 << 22


def _groups(n: int, size: int) -> list[tuple[int, int]]:
    """``(lo, hi)`` ranges of at most ``size`` of ``n`` joints; none of one joint when ``n > 1``."""
    bounds = list(range(0, n, size)) + [n]
    if n > 1 and bounds[-1] - bounds[-2] == 1:
        del bounds[-2]  # a last single joint joins the group before
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _still(values: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Joints whose channels ``values`` ``(F, J, C)`` hold one value in every frame, shape (J,).

    ``np.all(values == values[:1], axis=(0, 2))``, a block of frames at a time (no full-size mask).
    """
    F, J = values.shape[:2]
    flat = values.reshape(F, -1)
    same = np.ones(flat.shape[1], bool)
    step = max(1, _BLOCK * 8 // max(1, flat.shape[1]))
    for lo in range(0, F, step):
        same &= (flat[lo:lo + step] == flat[0]).all(axis=0)
        if not same.any():
            break
    return np.asarray(same.reshape(J, -1).all(axis=1))


def fit_linear(clip: Clip, keys: NDArray[np.int64], steps: int | None = None, **metadata: object) -> KeyframedClip:
    """The linear :class:`KeyframedClip` on ``keys`` whose playback best matches ``clip``.

    Parameters
    ----------
    clip : Clip
        Dense original, F frames.
    keys : ndarray of int, shape (K,)
        Key frames (strictly increasing, first and last frame included).
    steps : int, optional
        Gauss-Newton steps on the rotations (0: component fit, normalised); by default 3, and 1 for
        clips longer than :data:`LONG_CLIP_FRAMES` frames.
    **metadata
        Added to the result's metadata.

    Returns
    -------
    KeyframedClip
        Same keys, values that minimise the squared local reconstruction
        error over all F frames (translations/scales exactly; rotations to
        Gauss-Newton convergence in the rotation-vector residual).
    """
    keys = np.asarray(keys, np.int64)
    F = clip.num_frames
    K = keys.size
    if steps is None:
        steps = _GN_STEPS_LONG if F > LONG_CLIP_FRAMES else _GN_STEPS
    if K == F:  # every frame a key: the original poses are the exact fit (a solve would add round-off)
        return clip.keyframed(keys, **metadata)
    B = _Hats(keys, F)  # linear_basis's weights; the solves equal solve_normal's to the bit
    # Channels that do not move stay exactly at their value (writers then skip them, as before), so
    # only the moving ones are solved: every column's solve is independent of the others'.
    tr = _solve_moving(B, clip.translations, _still(clip.translations))
    sc = None if clip.scales is None else _solve_moving(B, clip.scales, _still(clip.scales))
    still_r = _still(clip.rotations)
    q = _fit_rotations(clip, keys, B, steps, moving=~still_r)
    q[:, still_r] = clip.rotations[0, still_r]
    return KeyframedClip(clip.skeleton, clip.fps, F, keys, q, tr, sc, "linear", {**clip.metadata, **metadata})
