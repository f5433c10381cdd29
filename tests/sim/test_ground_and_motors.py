"""Ground contact (rest, landing, take-off) and the first-order motor model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim import quat
from sim.quadrotor import POS, QUAT, RATE, ROTOR, VEL, Quadrotor, make_state

DT = 1e-3


# ------------------------------------------------------------------------- resting


@pytest.mark.parametrize("fraction", [0.0, 0.9, 0.999])
def test_rests_exactly_on_ground_for_10_s(x500, fraction):
    """Landed, rotors spun up to below hover (through the motor lag): no sink, no jitter."""
    quad = Quadrotor(x500)
    x0 = make_state(quat=quat.from_euler(0.0, 0.0, 1.3))  # landed, heading 1.3 rad
    cmd = np.full(4, fraction * x500.hover_rotor_speed_rad_s)
    cmd[0] *= 1.001  # slightly unbalanced: a small roll/pitch/yaw torque the ground resists
    x = x0
    for _ in range(10_000):
        x = quad.step(x, cmd, DT)
        assert x[2] == 0.0
        assert quad.on_ground(x)
    np.testing.assert_array_equal(x[POS], 0.0)
    np.testing.assert_array_equal(x[VEL], 0.0)
    np.testing.assert_array_equal(x[RATE], 0.0)
    np.testing.assert_array_equal(x[QUAT], x0[QUAT])  # bit for bit
    np.testing.assert_allclose(x[ROTOR], np.minimum(cmd, x500.rotor_speed_max_rad_s), rtol=1e-9)
    # the accelerometer feels the ground holding it up
    np.testing.assert_allclose(quad.specific_force_frd(x), [0, 0, -x500.gravity_m_s2], atol=1e-12)


def test_starts_landed_at_home(x500):
    quad = Quadrotor(x500)
    x = make_state()
    assert quad.on_ground(x)
    np.testing.assert_array_equal(quad.step_n(x, np.zeros(4), DT, 1000), x)


# ------------------------------------------------------------------------- landing


def test_drop_lands_at_zero_without_bounce(thesis):
    """Dropped from 2 m: touches down at t = √(2h/g), stops at z = 0 and stays there."""
    quad = Quadrotor(thesis)
    h, g = 2.0, thesis.gravity_m_s2
    x = make_state((1.0, 2.0, -h), quat=quat.from_euler(0.0, 0.0, -0.5))
    touchdown = None
    for k in range(1, 1500):
        x = quad.step(x, np.zeros(4), DT)
        assert x[2] <= 0.0  # never below the ground
        if touchdown is None and x[2] == 0.0:
            touchdown = k * DT
            assert quad.on_ground(x)
        if touchdown is not None:
            assert x[2] == 0.0  # never bounces back up
            np.testing.assert_array_equal(x[VEL], 0.0)
    assert touchdown == pytest.approx(math.sqrt(2 * h / g), abs=DT)
    np.testing.assert_array_equal(x[0:2], [1.0, 2.0])
    np.testing.assert_allclose(quat.to_euler(x[QUAT]), [0.0, 0.0, -0.5], atol=1e-15)


def test_tilted_landing_levels_and_keeps_heading(x500):
    quad = Quadrotor(x500)
    x = make_state((0.0, 0.0, -1.0), (1.0, -0.5, 2.0), quat.from_euler(0.3, -0.2, 2.0))
    x = quad.step_n(x, np.zeros(4), DT, 1000)
    assert x[2] == 0.0
    np.testing.assert_array_equal(x[VEL], 0.0)
    np.testing.assert_array_equal(x[RATE], 0.0)
    euler = quat.to_euler(x[QUAT])
    np.testing.assert_array_equal(euler[:2], 0.0)
    # the heading is the twist of the last airborne attitude about the vertical
    assert abs(euler[2] - 2.0) < 0.05


def test_hard_landing_is_inelastic(x500):
    """At 5 m/s down the step that reaches the ground stops the vehicle there."""
    quad = Quadrotor(x500)
    x = make_state((0.0, 0.0, -0.0049), (0.0, 0.0, 5.0))
    x = quad.step(x, np.zeros(4), DT)
    assert x[2] == 0.0
    np.testing.assert_array_equal(x[VEL], 0.0)


# ------------------------------------------------------------------------- take-off


def test_takeoff_when_thrust_exceeds_weight(thesis):
    """Ideal motors at 1.3 x weight: z(t) = −½ (T/m − g) t² from the ground, no clamp."""
    quad = Quadrotor(thesis)
    w = math.sqrt(1.3) * thesis.hover_rotor_speed_rad_s  # thrust ∝ Ω²
    x = make_state()
    x = quad.step(x, np.full(4, w), DT)
    assert x[2] < 0.0
    assert not quad.on_ground(x)
    x = quad.step_n(x, np.full(4, w), DT, 999)
    a = 0.3 * thesis.gravity_m_s2
    assert x[2] == pytest.approx(-0.5 * a * 1.0**2, rel=1e-9)
    assert x[5] == pytest.approx(-a * 1.0, rel=1e-9)
    f = quad.specific_force_frd(x)  # in the air: thrust only
    np.testing.assert_allclose(f, [0, 0, -1.3 * thesis.gravity_m_s2], rtol=1e-12)


def test_liftoff_time_follows_motor_lag(x500):
    """Rotors from 0 to Ω_c: lift-off when Ω(t) passes hover, t* = −τ ln(1 − Ω_h / Ω_c)."""
    quad = Quadrotor(x500)
    tau, w_h = x500.motor_time_constant_s, x500.hover_rotor_speed_rad_s
    w_c = 1.2 * w_h
    expected = -tau * math.log(1 - w_h / w_c)
    x, steps = make_state(), 0
    while quad.on_ground(x) and steps < 500:
        x = quad.step(x, np.full(4, w_c), DT)
        steps += 1
    assert steps * DT == pytest.approx(expected, abs=1.5 * DT)


# ---------------------------------------------------------------------------- motors


def test_motor_lag_step_response_63_percent_at_tau(x500):
    quad = Quadrotor(x500)
    tau = x500.motor_time_constant_s
    assert tau == pytest.approx(0.03)
    cmd = np.array([400.0, 600.0, 800.0, 1000.0])
    x = make_state((0, 0, -100.0))
    x = quad.step_n(x, cmd, DT, round(tau / DT))
    np.testing.assert_allclose(x[ROTOR], cmd * (1 - math.exp(-1)), rtol=1e-12)
    # exact at any step size (the lag is solved in closed form), and 95 % at 3 τ
    y = quad.step_n(make_state((0, 0, -100.0)), cmd, tau / 2, 6)
    np.testing.assert_allclose(y[ROTOR], cmd * (1 - math.exp(-3)), rtol=1e-12)
    # spinning down from there follows the same time constant
    z = quad.step_n(y, np.zeros(4), DT, round(tau / DT))
    np.testing.assert_allclose(z[ROTOR], y[ROTOR] * math.exp(-1), rtol=1e-12)


def test_rotor_command_saturates(x500, thesis):
    quad = Quadrotor(x500)
    wmax = x500.rotor_speed_max_rad_s
    x = quad.step_n(make_state((0, 0, -100.0)), [5 * wmax, -500.0, wmax, 0.5 * wmax], DT, 1000)
    np.testing.assert_allclose(x[ROTOR], [wmax, 0.0, wmax, 0.5 * wmax], rtol=1e-12, atol=1e-9)
    ideal = Quadrotor(thesis)  # τ = 0: speed = saturated command at once
    assert thesis.motor_time_constant_s == 0.0
    x = ideal.step(make_state((0, 0, -100.0)), [1e6, -5.0, 7000.0, 0.0], DT)
    np.testing.assert_array_equal(x[ROTOR], [thesis.rotor_speed_max_rad_s, 0.0, 7000.0, 0.0])


def test_thrust_builds_up_with_the_lag(x500):
    """With lag the first step's thrust is much less than the command's, without it equal."""
    lagged = Quadrotor(x500)
    ideal = Quadrotor(dataclasses.replace(x500, motor_time_constant_s=0.0))
    cmd = np.full(4, x500.rotor_speed_max_rad_s)
    x0 = make_state((0, 0, -100.0))
    a_lag = lagged.step(x0, cmd, DT)[5] / DT - x500.gravity_m_s2
    a_ideal = ideal.step(x0, cmd, DT)[5] / DT - x500.gravity_m_s2
    assert a_ideal == pytest.approx(-x500.max_thrust_n / x500.mass_kg, rel=1e-3)
    assert abs(a_lag) < 0.05 * abs(a_ideal)
