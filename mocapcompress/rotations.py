"""Quaternion and Euler-angle helpers, vectorised over any leading shape.

Quaternions are ``(..., 4)`` arrays in scalar-last ``xyzw`` order, the
convention of :class:`scipy.spatial.transform.Rotation` and of glTF. Euler
orders are strings of three axis letters; upper case (``"ZYX"``) is intrinsic,
as in BVH and Acclaim files, lower case is extrinsic, as in scipy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "IDENTITY",
    "normalize",
    "multiply",
    "conjugate",
    "rotate",
    "slerp",
    "make_continuous",
    "angle_between",
    "from_euler",
    "from_matrix",
    "to_matrix",
]

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])

# Quaternions back to Euler angles, continuous in time, live in mocapcompress.euler.


def normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Scale quaternions ``(..., 4)`` to unit length."""
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), broadcasting."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """Conjugate, the inverse of a unit quaternion."""
    q = np.array(q, dtype=np.float64)
    q[..., :3] *= -1.0
    return q


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``, broadcasting."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., :3]
    w = q[..., 3:4]
    # v' = v + 2w (u x v) + 2 u x (u x v): two cross products, no matrices.
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def slerp(a: ArrayLike, b: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """Shortest-path spherical interpolation between unit quaternions.

    Parameters
    ----------
    a, b : array_like, shape (..., 4)
        End points; ``b`` is negated where ``a . b < 0`` so the short arc is taken,
        which is what glTF LINEAR and UsdSkel playback do.
    t : array_like, shape (...,) broadcastable to ``a[..., 0]``
        Interpolation parameter in ``[0, 1]``.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    # Nearly parallel: lerp is exact to float precision and avoids 0/0.
    near = dot > 1.0 - 1e-9
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.where(near, 1.0, np.sin(theta))
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / sin_theta)
    wb = np.where(near, t, np.sin(t * theta) / sin_theta)
    return normalize(wa * a + wb * b)


def make_continuous(q: ArrayLike, axis: int = 0) -> NDArray[np.float64]:
    """Flip signs so neighbouring quaternions along ``axis`` lie in one hemisphere.

    ``q`` and ``-q`` are the same rotation; players that lerp components (and
    our own slerp's shortest-path test) behave best when consecutive samples
    have a non-negative dot product.
    """
    q = np.moveaxis(np.array(q, dtype=np.float64), axis, 0)
    if q.shape[0] > 1:
        dots = np.einsum("...c,...c->...", q[1:], q[:-1])
        # A flip at step i flips every later sample too: cumulative parity, applied as a sign.
        flipped = np.logical_xor.accumulate(dots < 0.0, axis=0)
        q[1:] *= np.where(flipped, -1.0, 1.0)[..., None]
    return np.moveaxis(q, 0, axis)


def angle_between(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Rotation angle in radians taking unit quaternion ``a`` to ``b``, shape ``(...)``."""
    dot = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def from_euler(angles: ArrayLike, order: str, degrees: bool = True) -> NDArray[np.float64]:
    """Quaternions from Euler angles ``(..., 3)`` listed in ``order``.

    ``order="ZYX"`` (intrinsic) means ``R = Rz(angles[..., 0]) Ry(angles[..., 1])
    Rx(angles[..., 2])``, the BVH reading of ``Zrotation Yrotation Xrotation``.
    """
    angles = np.asarray(angles, dtype=np.float64)
    shape = angles.shape[:-1]
    rot = Rotation.from_euler(order, angles.reshape(-1, 3), degrees=degrees)
    return rot.as_quat().reshape(*shape, 4)


def from_matrix(m: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternions from rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(m, dtype=np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat().reshape(*m.shape[:-2], 4)


def to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices ``(..., 3, 3)`` from unit quaternions ``(..., 4)``."""
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(*q.shape[:-1], 3, 3)
