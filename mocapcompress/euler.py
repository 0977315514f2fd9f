"""Quaternions back to Euler angles without flips between frames (BVH output, Euler curves).

scipy returns each sample on its principal branch (middle angle within
+-90 degrees). Every Tait-Bryan rotation has a second solution
``(a + 180, 180 - b, c + 180)``; when a motion carries the middle angle past
+-90 the principal branch jumps by 180 degrees in the outer angles. We pick, per
frame, the branch nearest the previous frame's (vectorised: see
:func:`continuous_euler`), hold the third angle through gimbal-lock frames, and
finally unwrap 360-degree wraps.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

# scipy's Rotation is imported where it is used: only Euler output (BVH writing, Euler curves) needs it.

__all__ = ["continuous_euler"]

#: |cos(middle angle)| below this counts as gimbal lock (scipy's own test is tighter).
GIMBAL_EPS = 1e-6


def _as_euler(q: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():
        # At gimbal lock scipy warns and sets the third angle to zero; handled below.
        warnings.simplefilter("ignore", UserWarning)
        # scipy-stubs types the order as a Literal of scipy's 24; ours is parsed from BVH channels, scipy checks it.
        return Rotation.from_quat(q).as_euler(order)  # type: ignore[call-overload]


def _wrap(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _alternative(e: NDArray[np.float64]) -> NDArray[np.float64]:
    alt = e + np.pi
    alt[..., 1] = np.pi - e[..., 1]
    return alt


def continuous_euler(q: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Euler angles in degrees, continuous along the first axis.

    Parameters
    ----------
    q : ndarray, shape (F, N, 4)
        Unit quaternions ``xyzw`` of N joints over F frames.
    order : str
        Intrinsic order of three distinct axes (``"ZYX"``), as in BVH.

    Returns
    -------
    ndarray, shape (F, N, 3)
        Angles listed in ``order``: ``R = R_order[0](a0) R_order[1](a1) R_order[2](a2)``.
    """
    F, N = q.shape[:2]
    e = _as_euler(q.reshape(-1, 4), order).reshape(F, N, 3)
    lock = np.abs(np.cos(e[..., 1])) < GIMBAL_EPS  # (F, N)
    if F > 1:
        e = _choose_branches(e, lock)
    if lock.any():
        e = _hold_through_lock(q, e, lock, order)
    if F > 1:
        e = np.unwrap(e, axis=0)
    return np.degrees(e)


def _choose_branches(e: NDArray[np.float64], lock: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per frame, the branch nearest the previous frame's choice.

    The two branches of neighbouring frames are symmetric (the distance
    principal-principal equals alternative-alternative, and principal-alternative
    equals alternative-principal), so "switch branch at frame f" depends only on
    the principal solutions of frames f-1 and f: the greedy sequential choice is
    a cumulative parity. Gimbal-lock frames are skipped (their split between the
    outer angles is arbitrary) and fixed afterwards.
    """
    out = e.copy()
    for n in range(e.shape[1]):  # loop over joints, vectorised over frames
        idx = np.nonzero(~lock[:, n])[0]
        if idx.size < 2:
            continue
        p = e[idx, n]
        same = np.sum(_wrap(p[1:] - p[:-1]) ** 2, axis=-1)
        switch = np.sum(_wrap(_alternative(p[1:]) - p[:-1]) ** 2, axis=-1)
        parity = np.concatenate([[False], np.cumsum(switch < same) % 2 == 1])
        chosen = np.where(parity[:, None], _alternative(p), p)
        out[idx, n] = chosen
    return out


def _hold_through_lock(
    q: NDArray[np.float64], e: NDArray[np.float64], lock: NDArray[np.bool_], order: str
) -> NDArray[np.float64]:
    """At gimbal lock only the sum or difference of the outer angles is defined:
    keep the third angle of the nearest earlier non-locked frame (else the next
    one, else zero) and solve the first angle for it, so nothing jumps."""
    F = e.shape[0]
    frames = np.arange(F)
    out = e.copy()
    for n in np.nonzero(lock.any(axis=0))[0]:
        ok = ~lock[:, n]
        if not ok.any():
            third = np.zeros(F)
        else:
            prev = np.maximum.accumulate(np.where(ok, frames, -1))
            nxt = np.minimum.accumulate(np.where(ok, frames, F)[::-1])[::-1]
            src = np.where(prev >= 0, prev, nxt)
            third = e[src, n, 2]
        rows = np.nonzero(lock[:, n])[0]
        c = third[rows]
        from scipy.spatial.transform import Rotation

        # q = R0(a) R1(b) R2(c)  =>  q R2(c)^-1 = R0(a) R1(b): solve a, b with the third angle zero.
        r2 = Rotation.from_euler(order[2], c[:, None])
        rest = _as_euler((Rotation.from_quat(q[rows, n]) * r2.inv()).as_quat(), order)
        out[rows, n, 0] = rest[:, 0]
        out[rows, n, 1] = rest[:, 1]
        out[rows, n, 2] = c + rest[:, 2]  # rest[:, 2] is ~0; adding it keeps the rotation exact
    return out
