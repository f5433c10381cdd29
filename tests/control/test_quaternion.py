"""Quaternion law (thesis 3.3): convergence over many attitude pairs, the short way round.

PX4 AttitudeControlTest style: integrate the rigid-body attitude dynamics
(q' = ½ q ⊗ ω, I ω' = τ − ω × I ω, RK4 written here, independent of the plant) under the
law from many (q, q_d) pairs, including 179° errors and q_d ↔ −q_d, and check that the
error decreases (nearly) monotonically, ends small, and that the vehicle turns through
about the initial error angle, not 360° minus it (no unwinding).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fc.control import QuaternionController, Setpoint
from sim.quadrotor import make_state
from sim.quat import from_axis_angle, multiply, rotate


def _qmul(p, q):
    return np.asarray(multiply(np.asarray(p, float), np.asarray(q, float)))


def _angle(q, qd):
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q, qd)))))


def _rigid_rk4(q, w, tau, inertia, dt):
    inv = np.linalg.inv(inertia)

    def f(q, w):
        dq = 0.5 * _qmul(q, np.concatenate(([0.0], w)))
        dw = inv @ (tau - np.cross(w, inertia @ w))
        return dq, dw

    k1 = f(q, w)
    k2 = f(q + 0.5 * dt * k1[0], w + 0.5 * dt * k1[1])
    k3 = f(q + 0.5 * dt * k2[0], w + 0.5 * dt * k2[1])
    k4 = f(q + dt * k3[0], w + dt * k3[1])
    q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    w = w + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return q / np.linalg.norm(q), w


def _pairs(n=24, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        angle = math.radians(179.0) if i % 4 == 0 else rng.uniform(0.05, math.pi * 0.98)
        qd = _qmul(q, from_axis_angle(axis, angle))  # error of exactly `angle`
        if i % 3 == 0:
            qd = -qd  # the same attitude, the other sign
        if i % 5 == 0:
            q = -q
        out.append((q, qd))
    return out


@pytest.mark.parametrize("q0, qd", _pairs())
def test_converges_the_short_way_from_many_pairs(x500, q0, qd):
    c = QuaternionController(x500)
    thrust = x500.mass_kg * x500.gravity_m_s2
    sp = Setpoint.attitude(qd, thrust)
    inertia = np.asarray(x500.inertia_kg_m2)
    q, w = q0.copy(), np.zeros(3)
    e0 = _angle(q, qd)
    dt, travelled = 0.002, 0.0
    errors = []
    for _ in range(1500):  # 3 s
        x = make_state(quat=q, rate_frd_rad_s=w)
        c.update_position(x, sp)
        tau = c.update_attitude(x).torque_frd_nm
        q, w = _rigid_rk4(q, w, tau, inertia, dt)
        travelled += np.linalg.norm(w) * dt
        errors.append(_angle(q, qd))
    errors = np.array(errors)
    assert errors[-1] < math.radians(0.5)
    # (nearly) monotone: never above the start, and no rise of more than 2° anywhere
    assert errors.max() <= e0 + 1e-6
    assert np.max(np.maximum.accumulate(errors[::-1])[::-1] - errors) < 1e-9 or np.all(
        np.diff(errors) < math.radians(2.0)
    )
    # the short way: the rotation travelled is of the order of the initial error
    assert travelled < 1.5 * e0 + 0.05


def test_sign_of_target_does_not_matter(x500):
    c = QuaternionController(x500)
    x = make_state(
        quat=from_axis_angle(np.array([0.0, 0.6, 0.8]), 2.0), rate_frd_rad_s=(0.3, -1, 2)
    )
    qd = from_axis_angle(np.array([1.0, 0.0, 0.0]), -0.7)
    c.update_position(x, Setpoint.attitude(qd, 10.0))
    a = c.update_attitude(x)
    c.update_position(x, Setpoint.attitude(-qd, 10.0))
    b = c.update_attitude(x)
    np.testing.assert_allclose(a.torque_frd_nm, b.torque_frd_nm, atol=1e-12)


def test_zero_error_gives_only_the_gyroscopic_term(x500):
    """All-zero case (PX4 style): on target, only ω × I ω remains."""
    c = QuaternionController(x500)
    w = np.array([0.4, -0.2, 1.1])
    q = from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.5)
    x = make_state(quat=q, rate_frd_rad_s=w)
    c.update_position(x, Setpoint.attitude(q, 5.0, rate_frd_rad_s=w))
    out = c.update_attitude(x)
    inertia = np.asarray(x500.inertia_kg_m2)
    np.testing.assert_allclose(out.torque_frd_nm, np.cross(w, inertia @ w), atol=1e-12)
    assert out.thrust_n == 5.0
    assert not out.singular


def test_force_law_and_thrust_axis(x500):
    """F_d = m(a − g e3) − Kp e_p − Kd e_v; q_d tilts body z onto −F_d/|F_d| (eq. 3.17)."""
    c = QuaternionController(x500)
    g = c.gains
    m, grav = x500.mass_kg, x500.gravity_m_s2
    x = make_state(pos_ned_m=(0.3, -0.2, -5.1), vel_ned_m_s=(0.1, 0.2, -0.1))
    sp = Setpoint.position((0.0, 0.0, -5.0), (0.5, 0.0, 0.0), (0.2, -0.1, 0.3), yaw_rad=0.4)
    c.update_position(x, sp)
    f = m * (np.array([0.2, -0.1, 0.3]) - grav * np.array([0, 0, 1.0]))
    f -= np.array([g["kp_trs"], g["kp_trs"], g["kp_trs_z"]]) * (x[0:3] - sp.pos_ned_m)
    f -= np.array([g["kd_trs"], g["kd_trs"], g["kd_trs_z"]]) * (x[3:6] - sp.vel_ned_m_s)
    np.testing.assert_allclose(c.force_target_ned_n, f, rtol=1e-12)
    out = c.update_attitude(x)
    b3 = rotate(out.q_target, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(b3, -f / np.linalg.norm(f), atol=1e-12)
    # level vehicle: thrust is F_d on the current (vertical) axis
    assert out.thrust_n == pytest.approx(-f[2])
    # tilt ⊗ yaw: the tilt has no z component, so the heading is close to ψ_d
    b1 = rotate(out.q_target, np.array([1.0, 0.0, 0.0]))
    assert math.atan2(b1[1], b1[0]) == pytest.approx(0.4, abs=0.01)


def test_flip_setpoints_are_valid_all_the_way_round(x500):
    c = QuaternionController(x500)
    x = make_state(quat=(1.0, 0.0, 0.0, 0.0))
    for ang in np.linspace(0.0, 2.0 * math.pi, 73):
        qd = from_axis_angle(np.array([1.0, 0.0, 0.0]), ang)
        c.update_position(x, Setpoint.attitude(qd, 10.0))
        out = c.update_attitude(x)
        assert np.all(np.isfinite(out.torque_frd_nm))
        # short way: the roll torque sign follows the shorter direction to qd
        short = (ang + math.pi) % (2 * math.pi) - math.pi
        if abs(short) > 0.1 and abs(abs(short) - math.pi) > 0.1:
            assert np.sign(out.torque_frd_nm[0]) == np.sign(short)


def _attitude_law_from_arrays(state, g, tgt):
    """The attitude loop as it was written on sim.quat's array forms (before the kernel
    took components): the same operations in the same order, in Python."""
    from fc.control.quaternion import GAINS, TARGET  # noqa: PLC0415
    from sim.quat import conjugate, log_vector, rotate_inverse  # noqa: PLC0415

    q = state[6:10]
    rate_mode = tgt[TARGET.mode] > 1.5
    if rate_mode:
        lam, wd = np.zeros(3), tgt[TARGET.rate_d_rad_s:TARGET.rate_d_rad_s + 3].copy()
    else:
        qe = multiply(conjugate(tgt[TARGET.q_d:TARGET.q_d + 4]), q)
        if qe[0] < 0.0:
            qe = -qe
        lam = log_vector(qe)
        wd = rotate_inverse(qe, tgt[TARGET.rate_d_rad_s:TARGET.rate_d_rad_s + 3])
    wx, wy, wz = (float(v) for v in state[10:13])
    i = GAINS.inertia_kg_m2
    hx = g[i] * wx + g[i + 1] * wy + g[i + 2] * wz
    hy = g[i + 3] * wx + g[i + 4] * wy + g[i + 5] * wz
    hz = g[i + 6] * wx + g[i + 7] * wy + g[i + 8] * wz
    out = np.empty(8)
    out[1] = -g[GAINS.kpr_xy] * lam[0] - g[GAINS.kdr_xy] * (wx - wd[0]) + (wy * hz - wz * hy)
    out[2] = -g[GAINS.kpr_xy] * lam[1] - g[GAINS.kdr_xy] * (wy - wd[1]) + (wz * hx - wx * hz)
    out[3] = -g[GAINS.kpr_z] * lam[2] - g[GAINS.kdr_z] * (wz - wd[2]) + (wx * hy - wy * hx)
    if tgt[TARGET.mode] > 0.5:
        t = tgt[TARGET.thrust_n]
    else:
        b3 = rotate(q, np.array([0.0, 0.0, 1.0]))
        f = TARGET.force_ned_n
        t = -(tgt[f] * b3[0] + tgt[f + 1] * b3[1] + tgt[f + 2] * b3[2])
    out[0] = min(max(t, 0.0), g[GAINS.thrust_max_n])
    out[4:8] = q if rate_mode else tgt[TARGET.q_d:TARGET.q_d + 4]
    return out


@pytest.mark.parametrize("mode", [0.0, 1.0, 2.0])  # translation, attitude, body rates
def test_attitude_kernel_is_the_array_formulation_bit_for_bit(x500, mode):
    """The compiled attitude loop works on components (no arrays allocated per run); its
    output must be the array formulation's to the last bit, in every mode, for errors
    on either side of the short-way flip and at zero error."""
    from fc.control.quaternion import TARGET, _attitude_kernel  # noqa: PLC0415

    ctrl = QuaternionController(x500)
    rng = np.random.default_rng(7)
    for k, (q, qd) in enumerate(_pairs(n=40, seed=3)):
        state = make_state(pos_ned_m=rng.normal(size=3), vel_ned_m_s=rng.normal(size=3),
                           quat=q, rate_frd_rad_s=rng.normal(size=3) * 2.0)
        tgt = ctrl._tgt
        tgt[:] = 0.0
        tgt[TARGET.force_ned_n:TARGET.force_ned_n + 3] = rng.normal(size=3) * 10.0
        tgt[TARGET.q_d:TARGET.q_d + 4] = state[6:10] if k == 0 else qd
        tgt[TARGET.rate_d_rad_s:TARGET.rate_d_rad_s + 3] = rng.normal(size=3)
        tgt[TARGET.thrust_n] = abs(rng.normal()) * 20.0
        tgt[TARGET.mode] = mode
        out = np.empty(8)
        _attitude_kernel(state, ctrl._g, tgt, out)
        want = _attitude_law_from_arrays(state, ctrl._g, tgt)
        assert np.array_equal(out, want), (k, out - want)
