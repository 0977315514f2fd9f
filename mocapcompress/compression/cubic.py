"""Cubic Hermite keys: tangents (and optionally values) fitted by least squares.

Playback of a ``"cubic"`` :class:`~mocapcompress.model.KeyframedClip` is glTF
``CUBICSPLINE``: on segment ``i`` (keys ``i, i+1``, ``d`` seconds apart, local
parameter ``t``)::

    x(t) = h00(t) v_i + h10(t) d b_i + h01(t) v_{i+1} + h11(t) d a_{i+1}

with ``b`` the out-tangents and ``a`` the in-tangents (units per second), and
rotations normalised afterwards. For fixed key times this is linear in the
unknowns ``v``, ``d b`` and ``d a`` (solved in value units, so every column of
the design matrix is of the same scale), four non-zeros per frame: one sparse
normal-equation solve fits every channel of the clip at once. In and out
tangents are separate unknowns, so the curve may kink at a key where the
motion does (a foot strike); glTF stores both anyway.

Rotations are fitted on their components, which is what the player
interpolates; its normalisation is handled by refitting to the original
quaternions scaled by the current fit's norm (so the fitted spline's
*direction* is what matches), twice.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from mocapcompress import rotations as rot
from mocapcompress.compression.fit import segment_positions, solve_normal
from mocapcompress.model import Clip, KeyframedClip, hermite_basis

__all__ = ["hermite_design", "fit_cubic"]

_NORM_STEPS = 2
_RIDGE = 1e-9  # on tangent unknowns (value units): keeps unobserved tangents at zero


def hermite_design(keys: NDArray[np.int64], num_frames: int) -> sp.csr_matrix:
    """Design matrix ``(F, 3K)`` of the Hermite curve at every frame.

    Columns ``[0, K)`` are key values, ``[K, 2K)`` out-tangents times the
    following interval, ``[2K, 3K)`` in-tangents times the preceding interval.
    """
    K = keys.size
    F = num_frames
    if K == 1:
        return sp.csr_matrix((np.ones(F), (np.arange(F), np.zeros(F, np.int64))), shape=(F, 3))
    i0, t = segment_positions(keys, np.arange(F, dtype=np.float64))
    h = hermite_basis(t)  # (4, F)
    rows = np.repeat(np.arange(F), 4)
    cols = np.stack([i0, K + i0, i0 + 1, 2 * K + i0 + 1], axis=1).ravel()
    return sp.csr_matrix((h.T.ravel(), (rows, cols)), shape=(F, 3 * K))


def _solve(A: sp.csr_matrix, Y: NDArray[np.float64], K: int, fixed: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """Unknowns ``(3K, C)``; with ``fixed`` ``(K, C)`` values, only the tangents are solved."""
    k = np.arange(K)
    if fixed is None:
        ridge = np.r_[np.zeros(K), np.full(2 * K, _RIDGE)]
        # Unknowns in time order (v_i, b_i, a_i per key) make the normal matrix banded.
        return solve_normal(A, Y, ridge, order=np.stack([k, K + k, 2 * K + k], axis=1).ravel())
    columns = sp.csc_matrix(A)  # column slices of CSC are cheap
    Av, At = columns[:, :K], columns[:, K:]
    tan = solve_normal(At, Y - Av @ fixed, _RIDGE, order=np.stack([k, K + k], axis=1).ravel())
    return np.concatenate([fixed, tan])


def _tangents(u: NDArray[np.float64], keys: NDArray[np.int64], fps: float,
              shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``[in, out]`` tangents per second ``(2, K, *shape)`` from the solved unknowns ``(3K, C)``."""
    K = keys.size
    out = np.zeros((2, K) + shape)
    if K == 1:
        return out
    d = np.diff(keys) / fps  # seconds per segment
    out[1, :-1] = (u[K : 2 * K - 1] / d[:, None]).reshape((K - 1,) + shape)  # out-tangent of key i: segment i
    out[0, 1:] = (u[2 * K + 1 :] / d[:, None]).reshape((K - 1,) + shape)  # in-tangent of key i: segment i-1
    return out


def fit_cubic(clip: Clip, keys: NDArray[np.int64], fit_values: bool = True, **metadata: object) -> KeyframedClip:
    """The cubic :class:`KeyframedClip` on ``keys`` whose glTF ``CUBICSPLINE`` playback best matches ``clip``.

    Parameters
    ----------
    clip : Clip
        Dense original, F frames.
    keys : ndarray of int, shape (K,)
    fit_values : bool
        Solve for the key values too (True), or keep the original poses at
        the keys and fit only the tangents (False).
    **metadata
        Added to the result's metadata.

    Returns
    -------
    KeyframedClip
        ``interpolation="cubic"`` with ``rotation_tangents``,
        ``translation_tangents`` (and ``scale_tangents``), ``(2, K, J, C)``.
    """
    keys = np.asarray(keys, np.int64)
    F, J, K = clip.num_frames, clip.num_joints, keys.size
    A = hermite_design(keys, F)

    def fixed(a: NDArray[np.float64]) -> NDArray[np.float64] | None:
        return None if fit_values else a[keys].reshape(K, -1)

    def fit(values: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        C = values.shape[-1]
        u = _solve(A, values.reshape(F, J * C), K, fixed(values))
        return _pin_constant(values, u[:K].reshape(K, J, C), _tangents(u, keys, clip.fps, (J, C)))

    tr, tr_tan = fit(clip.translations)
    sc, sc_tan = (None, None) if clip.scales is None else fit(clip.scales)
    # Rotations: key values unit (validators and writers expect it), tangents free.
    q = clip.rotations[keys]
    if fit_values:
        q0, _ = fit(clip.rotations)
        q = _unit(q0, q)
    target = clip.rotations
    for step in range(_NORM_STEPS + 1):
        u = _solve(A, target.reshape(F, J * 4), K, q.reshape(K, J * 4))
        if step == _NORM_STEPS:
            break
        # The player normalises: refit to the original directions at the length the spline has there.
        norm = np.linalg.norm((A @ u).reshape(F, J, 4), axis=-1, keepdims=True)
        target = clip.rotations * np.where(norm > 1e-9, norm, 1.0)
    u = _chord_fallback(A, u, q, clip.rotations, keys)
    q, q_tan = _pin_constant(clip.rotations, q, _tangents(u, keys, clip.fps, (J, 4)))
    return KeyframedClip(clip.skeleton, clip.fps, F, keys, q, tr, sc, "cubic", {**clip.metadata, **metadata},
                         rotation_tangents=q_tan, translation_tangents=tr_tan, scale_tangents=sc_tan)


def _pin_constant(
    values: NDArray[np.float64], keyed: NDArray[np.float64], tangents: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact constants, zero tangents, for every joint whose values ``(F, J, C)`` never change.

    Least squares leaves round-off (1e-13) in the tangents of a constant channel
    (a bone's fixed offset); a writer then sees it as animated and stores a
    whole cubic channel for nothing (about 3x the bytes of the clip's motion).
    """
    still = np.all(values == values[:1], axis=(0, 2))  # (J,)
    if still.any():
        keyed = keyed.copy()
        tangents = tangents.copy()
        keyed[:, still] = values[0, still]
        tangents[:, :, still] = 0.0
    return keyed, tangents


def _chord_fallback(A: sp.csr_matrix, u: NDArray[np.float64], q: NDArray[np.float64], truth: NDArray[np.float64],
                    keys: NDArray[np.int64]) -> NDArray[np.float64]:
    """Per segment and joint, chord tangents where they beat the fitted ones.

    A rotation that turns by most of a half turn within a few frames (a
    capture glitch, a fast twist) can pull the fitted component spline
    through the origin, where normalisation turns it anywhere. With both
    tangents equal to the chord the Hermite segment is the straight line
    between its key values (playback is then nlerp, which stays away from the
    origin because neighbouring keys are continuous). Chosen by the squared
    rotation angle over the segment's frames.
    """
    K, J = q.shape[:2]
    if K < 2:
        return u
    F = truth.shape[0]
    U = u.reshape(3 * K, J, 4).copy()
    chord = q[1:] - q[:-1]  # (K-1, J, 4): value-unit tangents of the straight segment
    lin = U.copy()
    lin[K : 2 * K - 1] = chord
    lin[2 * K + 1 :] = chord

    def seg_cost(W: NDArray[np.float64]) -> NDArray[np.float64]:
        c = (A @ W.reshape(3 * K, -1)).reshape(F, J, 4)
        c /= np.maximum(np.linalg.norm(c, axis=-1, keepdims=True), 1e-12)
        ang = rot.angle_between(c, truth)
        return np.add.reduceat(ang * ang, keys[:-1], axis=0)  # (K-1, J)

    better = seg_cost(lin) < seg_cost(U)
    if better.any():
        seg, j = np.nonzero(better)
        U[K + seg, j] = chord[seg, j]
        U[2 * K + seg + 1, j] = chord[seg, j]
    return U.reshape(3 * K, J * 4)


def _unit(q: NDArray[np.float64], fallback: NDArray[np.float64]) -> NDArray[np.float64]:
    """``q`` normalised (``(..., 4)``), ``fallback`` where it is (numerically) zero; continuous over keys."""
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(n > 1e-9, q / np.where(n > 1e-9, n, 1.0), fallback)
    return rot.make_continuous(out, axis=0)
