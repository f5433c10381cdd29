"""Quadrotor plant dynamics: closed-form checks, conservation laws, RK4 order, solve_ivp."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim import quat
from sim.quadrotor import (
    POS,
    QUAT,
    RATE,
    ROTOR,
    STATE_SIZE,
    VEL,
    Quadrotor,
    make_state,
)

DT = 1e-3
HIGH = (0.0, 0.0, -1000.0)  # far above the ground (NED: z up is negative)


def test_state_layout():
    x = make_state((1, 2, 3), (4, 5, 6), (2, 0, 0, 0), (7, 8, 9), (10, 11, 12, 13))
    assert x.shape == (STATE_SIZE,) == (17,)
    assert x.dtype == np.float64
    np.testing.assert_array_equal(x[POS], [1, 2, 3])
    np.testing.assert_array_equal(x[VEL], [4, 5, 6])
    np.testing.assert_array_equal(x[QUAT], [1, 0, 0, 0])  # normalised
    np.testing.assert_array_equal(x[RATE], [7, 8, 9])
    np.testing.assert_array_equal(x[ROTOR], [10, 11, 12, 13])
    np.testing.assert_array_equal(make_state(), [0] * 6 + [1] + [0] * 10)  # landed at home


def test_step_is_pure(x500):
    quad = Quadrotor(x500)
    x = make_state(HIGH, (1, 0, 0), quat.from_euler(0.1, 0.2, 0.3), (0.1, 0, 0), [500] * 4)
    before = x.copy()
    y = quad.step(x, [600.0] * 4, DT)
    np.testing.assert_array_equal(x, before)
    assert y is not x
    assert not np.array_equal(y, x)


# ------------------------------------------------------------------------- closed forms


def test_free_fall_is_half_g_t_squared(thesis):
    """No drag, rotors off: z(t) = z0 + ½ g t² (RK4 is exact on a quadratic)."""
    quad = Quadrotor(thesis)
    x = make_state(HIGH)
    for k in range(1, 3001):
        x = quad.step(x, np.zeros(4), DT)
        if k % 500 == 0:
            t = k * DT
            assert x[2] == pytest.approx(HIGH[2] + 0.5 * thesis.gravity_m_s2 * t * t, abs=1e-9)
            assert x[5] == pytest.approx(thesis.gravity_m_s2 * t, abs=1e-10)
    np.testing.assert_array_equal(x[0:2], 0.0)
    np.testing.assert_array_equal(x[QUAT], [1, 0, 0, 0])


def test_free_fall_with_linear_drag(x500):
    """m v' = m g − d v, so with v_t = m g / d:

    v = v_t (1 − e^{−d t / m}),  z = z0 + v_t (t − (m / d)(1 − e^{−d t / m})).
    """
    quad = Quadrotor(x500)
    m, g, d = x500.mass_kg, x500.gravity_m_s2, x500.drag_n_s_m[2]
    assert d > 0
    t = 4.0
    x = quad.step_n(make_state(HIGH), np.zeros(4), DT, round(t / DT))
    v_term = m * g / d
    assert x[5] == pytest.approx(v_term * (1 - math.exp(-d * t / m)), rel=1e-11)
    z = HIGH[2] + v_term * (t - m / d * (1 - math.exp(-d * t / m)))
    assert x[2] == pytest.approx(z, abs=1e-9)


@pytest.mark.parametrize("yaw_rad", [0.0, 2.0])
def test_hover_holds_to_1e_9_for_10_s(quad, yaw_rad):
    x0 = quad.hover_state((3.0, -4.0, -20.0), yaw_rad=yaw_rad)
    w = quad.airframe.hover_rotor_speed_rad_s
    assert w == pytest.approx(
        math.sqrt(quad.airframe.mass_kg * quad.airframe.gravity_m_s2 / 4 / quad.airframe.k_thrust)
    )
    np.testing.assert_array_equal(x0[ROTOR], w)
    x = x0
    cmd = np.full(4, w)
    worst = 0.0
    for _ in range(100):  # 10 s, checked every 0.1 s
        x = quad.step_n(x, cmd, DT, 100)
        worst = max(worst, np.max(np.abs(x[:13] - x0[:13])))
    assert worst < 1e-9
    assert not quad.on_ground(x)


def test_hover_speed_off_by_a_little_climbs_or_sinks(thesis):
    """The hover test can fail: 0.1 % off the analytic speed is visible in 1 s."""
    quad = Quadrotor(thesis)
    x0 = quad.hover_state((0, 0, -20.0))
    w = thesis.hover_rotor_speed_rad_s
    up = quad.step_n(x0, np.full(4, 1.001 * w), DT, 1000)
    down = quad.step_n(x0, np.full(4, 0.999 * w), DT, 1000)
    a_up = thesis.gravity_m_s2 * (1.001**2 - 1)  # upward acceleration
    assert up[2] - x0[2] == pytest.approx(-0.5 * a_up, rel=1e-9)
    assert down[2] - x0[2] > 1e-3


# ------------------------------------------------------------------- single-motor torques

# (frame, motor index) -> expected sign of (roll, pitch, yaw) torque, derived by hand from
# τ = Σ (−y_i T_i, x_i T_i, s_i Q_i): a motor on the right (y > 0) rolls left (negative),
# one in front (x > 0) pitches the nose up (positive), a CCW one yaws right (positive).
SIGNS = {
    ("quad-x", 0): (-1, +1, +1),  # 1 front-right CCW
    ("quad-x", 1): (+1, -1, +1),  # 2 rear-left   CCW
    ("quad-x", 2): (+1, +1, -1),  # 3 front-left  CW
    ("quad-x", 3): (-1, -1, -1),  # 4 rear-right  CW
    ("quad-plus", 0): (0, -1, +1),  # 1 rear  CCW
    ("quad-plus", 1): (-1, 0, -1),  # 2 right CW
    ("quad-plus", 2): (0, +1, +1),  # 3 front CCW
    ("quad-plus", 3): (+1, 0, -1),  # 4 left  CW
}


def assert_signs(v, expected, rel):
    """v has the expected signs; its expected-zero parts are below rel x its smallest other.

    (Second-order couplings, e.g. the gyroscopic (I_zz − I_yy) ω_y ω_z roll of a pitching,
    yawing body, are real but much smaller than the direct response.)
    """
    v, expected = np.asarray(v), np.asarray(expected)
    live = expected != 0
    np.testing.assert_array_equal(np.sign(v[live]), expected[live])
    assert np.all(np.abs(v[~live]) < rel * np.abs(v[live]).min())


@pytest.mark.parametrize("frame, motor", sorted(SIGNS))
def test_single_motor_torque_signs(x500, frame, motor):
    quad = Quadrotor(dataclasses.replace(x500, frame=frame))
    cmd = np.zeros(4)
    cmd[motor] = 800.0
    x0 = make_state(HIGH, rotor_rad_s=cmd)  # rotors already at speed: no lag transient
    thrust, torque = quad.forces_torques(x0)
    assert thrust == pytest.approx(x500.k_thrust * 800.0**2)
    assert_signs(torque, SIGNS[frame, motor], rel=1e-12)
    # and the dynamics turn that torque into body angular acceleration of the same sign
    x = quad.step(x0, cmd, DT)
    assert_signs(x[RATE], SIGNS[frame, motor], rel=1e-3)
    # 20 ms later the rates still have those signs and roll and pitch angles follow them
    # (not the Euler yaw: roll x pitch coupling outgrows the small drag-torque yaw)
    x = quad.step_n(x0, cmd, DT, 20)
    assert_signs(x[RATE], SIGNS[frame, motor], rel=0.05)
    euler = quat.to_euler(x[QUAT])
    assert_signs(euler[:2], SIGNS[frame, motor][:2], rel=0.05)


def test_thrust_is_along_minus_body_z(x500):
    """Rolled right by 30°, thrust accelerates the vehicle east (NED +y) and up."""
    quad = Quadrotor(x500)
    roll = math.radians(30)
    w = np.full(4, 900.0)
    x = make_state(HIGH, quat=quat.from_euler(roll, 0.0, 0.0), rotor_rad_s=w)
    thrust, _ = quad.forces_torques(x)
    y = quad.step(x, w, DT)
    a = (y[VEL] - x[VEL]) / DT
    m, g = x500.mass_kg, x500.gravity_m_s2
    # velocity is ~0 so drag is negligible (O(dt))
    np.testing.assert_allclose(
        a, [0.0, thrust / m * math.sin(roll), g - thrust / m * math.cos(roll)], atol=1e-3
    )
    f = quad.specific_force_frd(x)
    np.testing.assert_allclose(f, [0, 0, -thrust / m], atol=1e-12)


# -------------------------------------------------------------- torque-free rigid body


def tumbler(airframe):
    """Rotors off, a full (non-diagonal) inertia, no drag, high up."""
    inertia = np.array([[0.02, 0.001, -0.002], [0.001, 0.03, 0.0015], [-0.002, 0.0015, 0.05]])
    af = dataclasses.replace(airframe, inertia_kg_m2=inertia, drag_n_s_m=np.zeros(3))
    x0 = make_state(HIGH, quat=quat.from_euler(0.3, -0.4, 1.0), rate_frd_rad_s=(3.0, -2.0, 5.0))
    return Quadrotor(af), x0


def momentum_energy(quad, x):
    inertia = quad.airframe.inertia_kg_m2
    w = x[RATE]
    return quat.to_dcm(x[QUAT]) @ inertia @ w, 0.5 * w @ inertia @ w


def test_torque_free_tumble_conserves_momentum_and_energy(x500):
    quad, x0 = tumbler(x500)
    l0, e0 = momentum_energy(quad, x0)
    x = x0
    for _ in range(50):  # 5 s
        x = quad.step_n(x, np.zeros(4), DT, 100)
        h, e = momentum_energy(quad, x)
        np.testing.assert_allclose(h, l0, rtol=0, atol=1e-10 * np.linalg.norm(l0))
        assert e == pytest.approx(e0, rel=1e-10)
    assert np.linalg.norm(x[RATE] - x0[RATE]) > 0.5  # it really tumbled (body rates moved)
    # gravity acts on the centre of mass only
    assert x[5] == pytest.approx(x500.gravity_m_s2 * 5.0, rel=1e-12)


def test_rk4_error_is_fourth_order(x500):
    """Halving dt divides the global error by ~2⁴ = 16."""
    quad, x0 = tumbler(x500)
    t_end = 2.0

    def run(dt):
        return quad.step_n(x0, np.zeros(4), dt, round(t_end / dt))

    ref = run(0.01 / 32)
    errors = [np.linalg.norm(run(dt)[6:13] - ref[6:13]) for dt in (0.02, 0.01)]
    assert errors[1] > 1e-9  # well above round-off, so the ratio means something
    assert 12.0 < errors[0] / errors[1] < 20.0


def test_quaternion_norm_stays_one_over_long_tumble(x500):
    quad = Quadrotor(x500)
    # 30 s of fast tumbling (3e4 steps), from high enough not to reach the ground
    x = make_state((0.0, 0.0, -1e5), rate_frd_rad_s=(20.0, -15.0, 30.0))
    for _ in range(30):
        x = quad.step_n(x, np.zeros(4), DT, 1000)
        assert abs(np.linalg.norm(x[QUAT]) - 1.0) < 4e-16
    assert not quad.on_ground(x)
    assert np.all(np.isfinite(x))


# ------------------------------------------------------------------ against solve_ivp


def reference_derivative(airframe):
    """The plant's ODE written independently with numpy (rotor lag as an ODE too)."""
    m, g = airframe.mass_kg, airframe.gravity_m_s2
    inertia = np.array(airframe.inertia_kg_m2)
    drag = np.diag(airframe.drag_n_s_m)
    tau = airframe.motor_time_constant_s
    pos, spin = airframe.rotor_pos_frd_m, airframe.rotor_spin

    def f(_t, x, cmd):
        v, q, w, omega = x[3:6], x[6:10], x[10:13], x[13:17]
        q = q / np.linalg.norm(q)
        qw, qv = q[0], q[1:]
        skew = np.array([[0, -qv[2], qv[1]], [qv[2], 0, -qv[0]], [-qv[1], qv[0], 0]])
        r = (qw * qw - qv @ qv) * np.eye(3) + 2 * np.outer(qv, qv) + 2 * qw * skew
        thrusts = airframe.k_thrust * omega**2
        torque = sum(np.cross(pos[i], [0, 0, -thrusts[i]]) for i in range(4))
        torque = torque + np.array([0, 0, airframe.k_drag * (spin * omega**2).sum()])
        f_body = np.array([0, 0, -thrusts.sum()]) - drag @ (r.T @ v)
        dq = 0.5 * np.concatenate([[-qv @ w], qw * w + np.cross(qv, w)])
        dw = np.linalg.solve(inertia, torque - np.cross(w, inertia @ w))
        sat = np.clip(cmd, airframe.rotor_speed_min_rad_s, airframe.rotor_speed_max_rad_s)
        return np.concatenate(
            [v, np.array([0, 0, g]) + r @ f_body / m, dq, dw, (sat - omega) / tau]
        )

    return f


def test_trajectory_matches_solve_ivp(x500):
    """1 s of piecewise-constant commands (lag, drag, saturation): RK4 vs DOP853.

    Bound: at dt = 1 ms the plant's RK4 global error is ~3e-9 (m, m/s, rad/s) here; we allow
    1e-8. That it is the plant's error and not the reference's shows at dt = 0.5 ms, where
    the difference must drop by more than 10x (fourth order: 16x).
    """
    rng = np.random.default_rng(7)
    w_h = x500.hover_rotor_speed_rad_s
    x0 = make_state(
        (1.0, -2.0, -50.0),
        (2.0, 1.0, -0.5),
        quat.from_euler(0.2, -0.1, 0.7),
        (0.3, -0.2, 0.1),
        [w_h] * 4,
    )
    commands = w_h * (1 + 0.15 * rng.uniform(-1, 1, size=(10, 4)))
    commands[5, 0] = 2 * x500.rotor_speed_max_rad_s  # saturates
    f = reference_derivative(x500)
    refs, ref = [], x0
    for cmd in commands:
        sol = solve_ivp(f, (0, 0.1), ref, args=(cmd,), method="DOP853", rtol=1e-10, atol=1e-12)
        ref = sol.y[:, -1]
        refs.append(ref)

    quad = Quadrotor(x500)

    def worst_difference(dt):
        x, worst = x0, np.zeros(4)
        for cmd, ref in zip(commands, refs, strict=True):
            x = quad.step_n(x, cmd, dt, round(0.1 / dt))
            d = np.abs(x - ref)
            ref_q = ref[6:10] / np.linalg.norm(ref[6:10])
            parts = [d[0:6].max(), np.abs(x[6:10] - ref_q).max(), d[10:13].max(),
                     (d[13:17] / ref[13:17]).max()]  # fmt: skip
            worst = np.maximum(worst, parts)
        return worst, x

    worst, x = worst_difference(1e-3)
    pos_vel, q, rate, rotor_rel = worst
    assert pos_vel < 1e-8
    assert q < 2e-9
    assert rate < 1e-8
    assert rotor_rel < 1e-10  # the lag is solved exactly
    assert np.linalg.norm(x[RATE] - x0[RATE]) > 1.0  # the inputs did move it
    finer, _ = worst_difference(5e-4)
    assert np.all(finer[:3] < worst[:3] / 10)


# --------------------------------------------------------------------- invalid inputs


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", ["cmd", "dt", "pos", "vel", "quat", "rate", "rotor"])
def test_non_finite_input_raises(x500, bad, where):
    quad = Quadrotor(x500)
    x = quad.hover_state((0, 0, -10))
    cmd = x[ROTOR].copy()
    dt = DT
    if where == "cmd":
        cmd[2] = bad
    elif where == "dt":
        dt = bad
    else:
        index = {"pos": 1, "vel": 4, "quat": 7, "rate": 12, "rotor": 16}[where]
        x[index] = bad
    before = x.copy()
    with pytest.raises(ValueError, match="NaN or inf|finite"):
        quad.step(x, cmd, dt)
    with pytest.raises(ValueError, match="NaN or inf|finite"):
        quad.step_n(x, cmd, dt, 10)
    np.testing.assert_array_equal(x, before)  # never modified, never NaN-filled


@pytest.mark.parametrize("dt", [0.0, -1e-3])
def test_non_positive_dt_raises(x500, dt):
    quad = Quadrotor(x500)
    with pytest.raises(ValueError, match="dt_s"):
        quad.step(make_state(), np.zeros(4), dt)


def test_bad_shapes_and_zero_quaternion_raise(x500):
    quad = Quadrotor(x500)
    with pytest.raises(ValueError, match="shape"):
        quad.step(np.zeros(13), np.zeros(4), DT)
    with pytest.raises(ValueError, match="shape"):
        quad.step(make_state(), np.zeros(3), DT)
    x = make_state()
    x[QUAT] = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        quad.step(x, np.zeros(4), DT)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")  # numpy scalars, QUADFC_NO_JIT=1
@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_divergence_raises_instead_of_returning_nan(x500):
    quad = Quadrotor(x500)
    x = make_state(HIGH, rate_frd_rad_s=(1e155, -1e155, 1e155))  # ω × Iω overflows
    with pytest.raises(ValueError, match="NaN or inf"):
        quad.step(x, np.zeros(4), DT)


def test_lists_and_tuples_are_accepted(x500):
    quad = Quadrotor(x500)
    x = quad.hover_state((0, 0, -10))
    w = float(x[13])
    np.testing.assert_array_equal(quad.step(list(x), (w, w, w, w), DT), quad.step(x, x[ROTOR], DT))
