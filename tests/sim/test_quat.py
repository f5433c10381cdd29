"""sim.quat against scipy.spatial.transform.Rotation (scipy stores [x, y, z, w])."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim import quat

RNG = np.random.default_rng(20240601)
QUATS = [q / np.linalg.norm(q) for q in RNG.normal(size=(25, 4))]
VECS = list(RNG.normal(size=(25, 3)))


def to_scipy(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def from_scipy(r):
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def same_rotation(p, q, atol=1e-12):
    """q and −q are the same rotation."""
    return np.allclose(p, q, atol=atol) or np.allclose(p, -q, atol=atol)


@pytest.mark.parametrize("i", range(0, 24, 3))
def test_multiply_is_scipy_composition(i):
    p, q = QUATS[i], QUATS[i + 1]
    # p ⊗ q applies q first: scipy's p * q
    assert same_rotation(quat.multiply(p, q), from_scipy(to_scipy(p) * to_scipy(q)))


def test_multiply_is_not_commutative():
    p, q = QUATS[0], QUATS[1]
    assert not same_rotation(quat.multiply(p, q), quat.multiply(q, p), atol=1e-3)


def test_hamilton_units():
    i, j, k = np.array([0.0, 1, 0, 0]), np.array([0.0, 0, 1, 0]), np.array([0.0, 0, 0, 1])
    np.testing.assert_array_equal(quat.multiply(i, j), k)  # i j = k (Hamilton, not JPL)
    np.testing.assert_array_equal(quat.multiply(j, i), -k)
    np.testing.assert_array_equal(quat.multiply(quat.multiply(i, j), k), [-1.0, 0, 0, 0])


@pytest.mark.parametrize("i", range(0, 25, 4))
def test_dcm_rotate_and_inverse(i):
    q, v = QUATS[i], VECS[i]
    r = to_scipy(q)
    np.testing.assert_allclose(quat.to_dcm(q), r.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(quat.rotate(q, v), r.apply(v), atol=1e-13)
    np.testing.assert_allclose(quat.rotate_inverse(q, v), r.inv().apply(v), atol=1e-13)
    assert same_rotation(quat.conjugate(q), from_scipy(r.inv()))


def test_body_to_ned_convention():
    """Yaw +90° (nose east): body forward is NED east; roll +90°: body right is NED down."""
    yaw90 = quat.from_euler(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(quat.rotate(yaw90, np.array([1.0, 0, 0])), [0, 1, 0], atol=1e-15)
    roll90 = quat.from_euler(math.pi / 2, 0.0, 0.0)
    np.testing.assert_allclose(quat.rotate(roll90, np.array([0, 1.0, 0])), [0, 0, 1], atol=1e-15)


EULERS = [(0.3, -0.2, 1.0), (-1.2, 0.7, -2.9), (2.5, -1.4, 3.1), (0.0, 0.0, -0.5)]


@pytest.mark.parametrize("roll, pitch, yaw", EULERS)
def test_euler_zyx(roll, pitch, yaw):
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll])  # intrinsic z-y'-x''
    q = quat.from_euler(roll, pitch, yaw)
    assert same_rotation(q, from_scipy(ref))
    np.testing.assert_allclose(quat.to_euler(q), [roll, pitch, yaw], atol=1e-12)
    np.testing.assert_allclose(quat.to_euler(q), ref.as_euler("ZYX")[::-1], atol=1e-12)


def test_euler_pole_is_clipped_not_nan():
    q = quat.normalize(quat.from_euler(0.1, math.pi / 2, 0.2) * (1 + 1e-15))
    e = quat.to_euler(q)
    assert np.all(np.isfinite(e))
    assert e[1] == pytest.approx(math.pi / 2, abs=1e-7)


@pytest.mark.parametrize("i", range(0, 25, 5))
def test_axis_angle_log_exp(i):
    axis = VECS[i] / np.linalg.norm(VECS[i])
    angle = 0.2 + 0.3 * i  # 0.2 .. 6.2 rad, both sides of π, below 2π
    rotvec = axis * angle
    q = quat.from_axis_angle(axis, angle)
    assert same_rotation(q, from_scipy(Rotation.from_rotvec(rotvec)))
    np.testing.assert_allclose(quat.exp_vector(rotvec), q, atol=1e-15)
    np.testing.assert_allclose(quat.log_vector(q), rotvec, atol=1e-12)
    if q[0] >= 0.0:  # scipy returns the short way round
        np.testing.assert_allclose(quat.log_vector(q), Rotation.from_quat(
            [q[1], q[2], q[3], q[0]]).as_rotvec(), atol=1e-12)  # fmt: skip


def test_log_is_accurate_near_identity():
    # acos(w) would give ~1e-8 here (half the digits); atan2 keeps the full 1e-12.
    rotvec = np.array([1e-12, -2e-12, 0.5e-12])
    np.testing.assert_allclose(quat.log_vector(quat.exp_vector(rotvec)), rotvec, rtol=1e-12)
    rotvec = np.array([3e-9, 0.0, -4e-9])
    np.testing.assert_allclose(quat.log_vector(quat.exp_vector(rotvec)), rotvec, rtol=1e-12)


def test_log_near_full_turn_is_near_two_pi():
    """w < 0 with a tiny vector part is an angle near 2π (the long way), not near 0."""
    eps = 1e-13
    q = np.array([-math.cos(eps), math.sin(eps), 0.0, 0.0])
    np.testing.assert_allclose(quat.log_vector(q), [2 * math.pi - 2 * eps, 0, 0], rtol=1e-15)
    np.testing.assert_array_equal(quat.log_vector(np.array([-1.0, 0, 0, 0])), [0.0, 0, 0])


def test_normalize_and_identity():
    q = np.array([1.0, 2.0, -2.0, 4.0])
    np.testing.assert_allclose(quat.normalize(q), q / 5.0, rtol=1e-15)
    np.testing.assert_array_equal(quat.identity(), [1.0, 0, 0, 0])
    np.testing.assert_allclose(quat.rotate(quat.identity(), VECS[0]), VECS[0], rtol=0, atol=0)
