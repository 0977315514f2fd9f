"""Quaternion helpers against scipy's Rotation, the reference implementation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from mocapcompress import rotations as rot
from mocapcompress.euler import continuous_euler

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]


@pytest.fixture
def quats() -> np.ndarray:
    return Rotation.random(200, random_state=1).as_quat()


def test_multiply_matches_scipy_composition(quats: np.ndarray) -> None:
    a, b = quats[:100], quats[100:]
    expected = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    got = rot.multiply(a, b)
    assert np.allclose(np.abs(np.sum(got * expected, axis=-1)), 1.0)


def test_rotate_matches_scipy(quats: np.ndarray) -> None:
    v = np.random.default_rng(2).normal(size=(200, 3))
    assert np.allclose(rot.rotate(quats, v), Rotation.from_quat(quats).apply(v))


def test_slerp_matches_scipy_and_takes_short_path(quats: np.ndarray) -> None:
    a, b = quats[:100], quats[100:]
    t = np.linspace(0, 1, 100)
    got = rot.slerp(a, -b, t)  # the sign of b must not matter
    for i in (0, 17, 50, 99):
        ref = Slerp([0, 1], Rotation.from_quat([a[i], b[i]]))([t[i]]).as_quat()[0]
        assert abs(np.dot(got[i], ref)) == pytest.approx(1.0, abs=1e-12)
    # short path: the angle to each end point adds up to the angle between them
    total = rot.angle_between(a, b)
    assert np.allclose(rot.angle_between(a, got) + rot.angle_between(got, b), total, atol=1e-9)


def test_slerp_of_identical_quaternions_is_exact() -> None:
    q = Rotation.from_euler("z", 30, degrees=True).as_quat()
    assert np.allclose(rot.slerp(q, q, 0.3), q)


def test_make_continuous_removes_sign_flips(quats: np.ndarray) -> None:
    smooth = Rotation.from_euler("z", np.linspace(0, 720, 100)[:, None], degrees=True).as_quat()
    flipped = smooth * np.where(np.arange(100) % 3 == 0, -1.0, 1.0)[:, None]
    fixed = rot.make_continuous(flipped)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=-1) > 0)
    assert np.allclose(np.abs(np.sum(fixed * smooth, axis=-1)), 1.0)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_round_trip_is_continuous(order: str) -> None:
    # a slow tumble through large angles: the principal branch wraps, to_euler must not
    t = np.linspace(0, 1, 400)
    angles = np.c_[400 * t, 80 * np.sin(3 * t), -300 * t]
    q = rot.from_euler(angles, order)
    back = continuous_euler(q[:, None], order)[:, 0]
    assert np.allclose(np.abs(np.sum(rot.from_euler(back, order) * q, axis=-1)), 1.0)
    assert np.max(np.abs(np.diff(back, axis=0))) < 10.0  # no 360-degree jumps


def test_from_euler_is_intrinsic_in_listed_order() -> None:
    # BVH "Zrotation Yrotation Xrotation" means R = Rz Ry Rx
    a = np.array([30.0, -20.0, 45.0])
    expected = (
        Rotation.from_euler("z", 30, degrees=True)
        * Rotation.from_euler("y", -20, degrees=True)
        * Rotation.from_euler("x", 45, degrees=True)
    )
    assert abs(np.dot(rot.from_euler(a, "ZYX"), expected.as_quat())) == pytest.approx(1.0)


def test_matrix_round_trip(quats: np.ndarray) -> None:
    back = rot.from_matrix(rot.to_matrix(quats))
    assert np.allclose(np.abs(np.sum(back * quats, axis=-1)), 1.0)
