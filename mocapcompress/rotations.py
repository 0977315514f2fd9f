"""Quaternion and Euler-angle helpers, vectorised over any leading shape.

Quaternions are ``(..., 4)`` arrays in scalar-last ``xyzw`` order, the
convention of :class:`scipy.spatial.transform.Rotation` and of glTF. Euler
orders are strings of three axis letters; upper case (``"ZYX"``) is intrinsic,
as in BVH and Acclaim files, lower case is extrinsic, as in scipy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

# scipy (its spatial package costs ~0.05 s to import on top of numpy's 0.1 s) is imported by the three
# functions that use Rotation, so that importing this module, which every reader and writer does, stays cheap.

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
    "to_rows",
    "from_rows",
    "multiply_rows",
    "rotate_rows",
    "slerp_rows",
    "slerp_weights",
    "short_arc",
    "blend_rows",
    "SegmentSlerp",
    "JointSlerp",
]

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])

# Quaternions back to Euler angles, continuous in time, live in mocapcompress.euler.


def normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Scale quaternions ``(..., 4)`` to unit length."""
    q = np.asarray(q, dtype=np.float64)
    return q / _length(q)[..., None]


def _length(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean length over the last axis, shape ``q.shape[:-1]``: ``np.linalg.norm``'s value to the bit
    (it sums the squares in index order), without its generic passes."""
    sq = q * q
    total = np.add(sq[..., 0], sq[..., 1], out=np.empty(q.shape[:-1]))  # an array also for one quaternion
    for i in range(2, q.shape[-1]):
        total += sq[..., i]
    return np.sqrt(total, out=total)


def multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), broadcasting."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape, b.shape)
    out = multiply_rows(to_rows(a, shape), to_rows(b, shape))
    return from_rows(out, shape)


def to_rows(q: NDArray[np.float64], shape: tuple[int, ...] | None = None) -> NDArray[np.float64]:
    """Component-major copy ``(C, N)`` of ``q`` ``(..., C)`` (broadcast to ``shape`` first when given), writable.

    The ``*_rows`` helpers compute on these: each component is one contiguous
    row, so every step is a plain 1-D ufunc call, several times faster than on
    interleaved components. They apply the same operations in the same order
    as the public functions, so results agree to the bit.
    """
    q = np.asarray(q, dtype=np.float64)
    if shape is not None:
        q = np.broadcast_to(q, shape)
    # Always a copy (never a view of the caller's array): the *_rows helpers may work in place.
    return np.moveaxis(q, -1, 0).copy(order="C").reshape(q.shape[-1], -1)


def from_rows(rows: NDArray[np.float64], shape: tuple[int, ...]) -> NDArray[np.float64]:
    """The C-ordered ``(..., C)`` array of component rows ``(C, N)``; inverse of :func:`to_rows`."""
    return np.ascontiguousarray(rows.T).reshape(shape)


# Hamilton product, one output component per row: (a index, b index, sign) after the first product.
_PRODUCT_TERMS = (
    ((3, 0), (0, 3, 1), (1, 2, 1), (2, 1, -1)),
    ((3, 1), (0, 2, -1), (1, 3, 1), (2, 0, 1)),
    ((3, 2), (0, 1, 1), (1, 0, -1), (2, 3, 1)),
    ((3, 3), (0, 0, -1), (1, 1, -1), (2, 2, -1)),
)


def multiply_rows(a: NDArray[np.float64], b: NDArray[np.float64],
                  out: NDArray[np.float64] | None = None, conjugate_a: bool = False) -> NDArray[np.float64]:
    """:func:`multiply` on component rows ``(4, N)`` (see :func:`to_rows`); ``out`` may not alias ``a`` or ``b``.

    ``conjugate_a``: the product ``conjugate(a) * b``, without negating ``a`` first. Each term of
    ``a``'s vector part is subtracted where it was added and added where it was subtracted:
    ``o + (-x) * y`` and ``o - x * y`` are the same IEEE operation, so the same bits.
    """
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    tmp = np.empty(out.shape[1:])
    for row, ((i, k), *rest) in enumerate(_PRODUCT_TERMS):
        o = out[row]
        np.multiply(a[i], b[k], out=o)  # i == 3 here: the scalar part, which conjugation keeps
        for i, k, sign in rest:
            np.multiply(a[i], b[k], out=tmp)
            if conjugate_a:
                sign = -sign  # i < 3 in every later term
            if sign > 0:
                o += tmp
            else:
                o -= tmp
    return out


def rotate_rows(q: NDArray[np.float64], v: NDArray[np.float64],
                out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """:func:`rotate` on component rows, ``q (4, N)`` and ``v (3, N)``; ``out`` may not alias them."""
    if out is None:
        out = np.empty(np.broadcast_shapes(q[:3].shape, v.shape))
    tmp = np.empty((2, *out.shape[1:]))
    t = _cross_rows(np.empty(out.shape), q, v, tmp)
    t *= 2.0
    np.multiply(q[3], t, out=out)
    out += v  # v + w t: IEEE addition commutes exactly
    return _cross_rows(out, q, t, tmp, add=True)


def _cross_rows(out: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64],
                tmp: NDArray[np.float64], add: bool = False) -> NDArray[np.float64]:
    """``u[:3] x v`` per column as :func:`numpy.cross` forms it (``u1 v2 - u2 v1``, ...); ``add`` adds it to ``out``."""
    for row, (i, k) in enumerate(((1, 2), (2, 0), (0, 1))):
        target = tmp[1] if add else out[row]
        np.multiply(u[i], v[k], out=target)
        np.multiply(u[k], v[i], out=tmp[0])
        target -= tmp[0]
        if add:
            out[row] += target
    return out


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """Conjugate, the inverse of a unit quaternion."""
    q = np.array(q, dtype=np.float64)
    q[..., :3] *= -1.0
    return q


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``, broadcasting."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    # v' = v + 2w (u x v) + 2 u x (u x v): two cross products, no matrices.
    shape = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    return from_rows(rotate_rows(to_rows(q, (*shape, 4)), to_rows(v, (*shape, 3))), (*shape, 3))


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
    t = np.asarray(t, dtype=np.float64)
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1], t.shape)
    # Flat (N, 4) views (copies only where broadcast); each block is turned into rows and back while in
    # cache, rather than whole-array component-major copies in and out (slerp_rows' arithmetic, per block).
    qa = np.broadcast_to(a, (*shape, 4)).reshape(-1, 4)
    qb = np.broadcast_to(b, (*shape, 4)).reshape(-1, 4)
    tt = np.broadcast_to(t, shape).reshape(-1)
    N = tt.size
    out = np.empty((N, 4))
    rows_a = np.empty((4, min(N, _SLERP_BLOCK)))
    rows_b = np.empty_like(rows_a)
    for lo in range(0, N, _SLERP_BLOCK):
        hi = min(N, lo + _SLERP_BLOCK)
        ra, rb = rows_a[:, :hi - lo], rows_b[:, :hi - lo]
        np.copyto(ra, qa[lo:hi].T)
        np.copyto(rb, qb[lo:hi].T)
        out[lo:hi] = _slerp_block(ra, rb, np.ascontiguousarray(tt[lo:hi])).T
    return out.reshape(*shape, 4)


#: Quaternions per block in slerp_rows: its dozen temporaries stay in cache (the arithmetic is per column).
_SLERP_BLOCK = 8192


def slerp_rows(a: NDArray[np.float64], b: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`slerp` on component rows ``(4, N)`` with ``t (N,)``; ``b`` is flipped in place (pass a copy)."""
    N = a.shape[1]
    out = np.empty((4, N))
    for lo in range(0, N, _SLERP_BLOCK):
        hi = min(N, lo + _SLERP_BLOCK)
        out[:, lo:hi] = _slerp_block(a[:, lo:hi], b[:, lo:hi], t[lo:hi])
    return out


def _slerp_block(a: NDArray[np.float64], b: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    dot = a[0] * b[0]
    for i in (1, 2, 3):
        dot += a[i] * b[i]
    b *= np.where(dot < 0.0, -1.0, 1.0)  # the short arc (times -1 is negation, exactly)
    dot = np.abs(dot)
    # Nearly parallel: lerp is exact to float precision and avoids 0/0.
    near = dot > 1.0 - 1e-9
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.where(near, 1.0, np.sin(theta))
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / sin_theta)
    wb = np.where(near, t, np.sin(t * theta) / sin_theta)
    out = wa * a
    out += wb * b
    out /= _length(out.T)  # normalize(), on the rows
    return out


class SegmentSlerp:
    """:func:`slerp` between the two ends of segments, at many parameters per segment.

    ``SegmentSlerp(a, b).at(seg, t)`` is ``slerp(a[seg], b[seg], t[:, None])`` to the bit, but the
    angle between the ends (``arccos`` and ``sin``, the short-arc flip) is computed once per segment and
    joint, not once per frame: the same operations on the same values, with two of the five
    transcendental functions per sample gone.

    Parameters
    ----------
    a, b : array_like, shape (S, J, 4)
        Unit quaternions at the start and end of each segment.
    """

    def __init__(self, a: ArrayLike, b: ArrayLike) -> None:
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        S, J = a.shape[:2]
        self.joints = J
        self.a = to_rows(a).reshape(4, S, J)
        self.b = to_rows(b).reshape(4, S, J)
        self.near, self.theta, self.sin_theta = short_arc(self.a, self.b)
        self.any_near = bool(self.near.any())

    def at(self, seg: NDArray[np.int64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The slerp of segment ``seg[i]`` at parameter ``t[i]``, shape ``(N, J, 4)`` (C order)."""
        J = self.joints
        N = seg.size
        out = np.empty((N, J, 4))
        step = max(1, _SLERP_BLOCK // J)
        for lo in range(0, N, step):  # blocks: the temporaries stay in cache
            hi = min(N, lo + step)
            sg = seg[lo:hi]
            rows = self.rows(sg, t[lo:hi])
            out[lo:hi] = rows.T.reshape(hi - lo, J, 4)
        return out

    def rows(self, seg: NDArray[np.int64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`at` as component rows ``(4, N J)`` (frame-major columns), for a block of samples."""
        J = self.joints
        a = np.take(self.a, seg, axis=1).reshape(4, -1)
        b = np.take(self.b, seg, axis=1).reshape(4, -1)
        theta = np.take(self.theta, seg, axis=0).reshape(-1)
        sin_theta = np.take(self.sin_theta, seg, axis=0).reshape(-1)
        tt = np.repeat(np.asarray(t, np.float64), J)
        close = np.take(self.near, seg, axis=0).reshape(-1) if self.any_near else None
        wa, wb = slerp_weights(tt, theta, sin_theta, close)
        return blend_rows(a, b, wa, wb)


class JointSlerp:
    """:class:`SegmentSlerp` one joint at a time: ``JointSlerp(a, b).rows(j, seg, t)`` is
    ``SegmentSlerp(a, b).at(seg, t)[:, j]`` as component rows ``(4, N)``, to the bit.

    For forward kinematics, which consumes a joint's local rotations as rows (see
    :func:`mocapcompress.kinematics.forward_rows`): the slerp of each joint is made where it is used,
    while its parent's rows are still in cache, and with no ``(N, J, 4)`` array transposed on the way.
    The ends are stored joint-major, ``(J, 4, S)``, so a joint's samples are one gather per component.
    The same operations on the same values as :class:`SegmentSlerp`, element by element.

    Parameters
    ----------
    a, b : array_like, shape (S, J, 4)
        Unit quaternions at the start and end of each segment.
    """

    def __init__(self, a: ArrayLike, b: ArrayLike) -> None:
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        self.a = np.ascontiguousarray(a.transpose(1, 2, 0))  # (J, 4, S)
        self.b = np.ascontiguousarray(b.transpose(1, 2, 0))
        self.near, self.theta, self.sin_theta = short_arc(self.a, self.b, axis=1)  # each (J, S)
        # (J,): a joint with no nearly parallel segment skips the test
        self.any_near: NDArray[np.bool_] = np.asarray(self.near.any(axis=1))

    def rows(self, j: int, seg: NDArray[np.int64], t: NDArray[np.float64],
             u: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Joint ``j``'s slerp of segment ``seg[i]`` at ``t[i]``, component rows ``(4, N)``; ``u`` is ``1 - t``."""
        a = np.take(self.a[j], seg, axis=1)
        b = np.take(self.b[j], seg, axis=1)
        close = np.take(self.near[j], seg) if self.any_near[j] else None
        wa, wb = slerp_weights(t, np.take(self.theta[j], seg), np.take(self.sin_theta[j], seg), close, u)
        return blend_rows(a, b, wa, wb)


def short_arc(a: NDArray[np.float64], b: NDArray[np.float64],
              axis: int = 0) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
    """Pairs of segment ends with their components along ``axis`` of ``a`` and ``b`` (4 there): ``b``
    is flipped in place onto ``a``'s hemisphere (the short arc, what :func:`slerp_rows`' times -1
    does), and for each pair come back whether it is nearly parallel (lerp there), the angle between
    its ends and that angle's sine (1 where nearly parallel), each of the pairs' shape.
    """
    av, bv = np.moveaxis(a, axis, 0), np.moveaxis(b, axis, 0)
    dot = av[0] * bv[0]
    for i in (1, 2, 3):
        dot += av[i] * bv[i]
    np.negative(bv, out=bv, where=dot < 0.0)
    dot = np.abs(dot)
    near = dot > 1.0 - 1e-9
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    return near, theta, np.where(near, 1.0, np.sin(theta))


def blend_rows(a: NDArray[np.float64], b: NDArray[np.float64], wa: NDArray[np.float64],
               wb: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a wa + b wb`` normalized, on component rows ``(4, N)`` with weights ``(N,)``: slerp's last
    step, in place in ``a`` (returned; ``b`` is scaled too). The squares are summed in index order,
    as :func:`_length` does."""
    a *= wa
    b *= wb
    a += b
    length = a[0] * a[0]
    for i in (1, 2, 3):
        length += a[i] * a[i]
    np.sqrt(length, out=length)
    a /= length
    return a


def slerp_weights(t: NDArray[np.float64], theta: NDArray[np.float64], sin_theta: NDArray[np.float64],
                  close: NDArray[np.bool_] | None = None,
                  u: NDArray[np.float64] | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Slerp's weights ``sin((1 - t) theta) / sin theta`` and ``sin(t theta) / sin theta``, all shape (N,).

    ``theta`` is each pair's angle and ``sin_theta`` its sine (1 where ``close``); where ``close``
    (nearly parallel) the weights are lerp's, ``1 - t`` and ``t``: exact to float precision and no 0/0.
    ``u`` is ``1 - t`` when the caller has it already (one subtraction for many joints).
    """
    if u is None:
        u = 1.0 - t
    wa = u * theta
    np.sin(wa, out=wa)
    wa /= sin_theta
    wb = t * theta
    np.sin(wb, out=wb)
    wb /= sin_theta
    if close is not None:
        np.copyto(wa, u, where=close)
        np.copyto(wb, t, where=close)
    return wa, wb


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
    from scipy.spatial.transform import Rotation

    angles = np.asarray(angles, dtype=np.float64)
    shape = angles.shape[:-1]
    rot = Rotation.from_euler(order, angles.reshape(-1, 3), degrees=degrees)
    return rot.as_quat().reshape(*shape, 4)


def from_matrix(m: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternions from rotation matrices ``(..., 3, 3)``."""
    from scipy.spatial.transform import Rotation

    m = np.asarray(m, dtype=np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_quat().reshape(*m.shape[:-2], 4)


def to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(..., 4)``, normalised first.

    In NumPy, without scipy (whose spatial package costs ~0.3 s to import, for
    one frame of a glTF export): the usual products of the unit quaternion's
    components, in the order that gives ``Rotation.from_quat(q).as_matrix()``
    to the bit (checked on a million random quaternions, in the tests too).

    Raises
    ------
    ValueError
        For a zero-length quaternion, as scipy does.
    """
    q = np.asarray(q, dtype=np.float64)
    rows = to_rows(q)
    length = _length(rows.T)
    if np.any(length == 0.0):
        raise ValueError("Found zero norm quaternions in `quat`.")
    x, y, z, w = rows / length
    xx, yy, zz, ww = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    m = np.stack([
        xx - yy - zz + ww, 2 * (xy - zw), 2 * (xz + yw),
        2 * (xy + zw), -xx + yy - zz + ww, 2 * (yz - xw),
        2 * (xz - yw), 2 * (yz + xw), -xx - yy + zz + ww,
    ], axis=-1)
    return m.reshape(*q.shape[:-1], 3, 3)
