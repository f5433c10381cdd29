"""fc/hold_integral.py: the position-error integral's step (a kernel) against the module
docstring's equations written out here in plain Python, over random setpoints, positions,
gains and saturation, the anti-windup clamp and the cases where it holds."""

from __future__ import annotations

import math

import numpy as np

from fc.control.setpoint import Setpoint
from fc.hold_integral import A_MAX_M_S2, XYIntegral

NAN = math.nan


def _reference(i_ne, sp_pos, sp_vel, sp_acc, thrust, pos, gain, dt, saturated):
    """(applied, new integral, correction, flown acceleration) by the docstring:
    i += (p_sp - p) dt (frozen while saturated), a = gain i clamped to A_MAX (the state
    with it); not applied (state held) without a horizontal position or velocity, or with
    a thrust."""
    have_pos = not (math.isnan(sp_pos[0]) or math.isnan(sp_pos[1]))
    have_vel = not (math.isnan(sp_vel[0]) or math.isnan(sp_vel[1]))
    if not (have_pos or have_vel) or not math.isnan(thrust):
        return False, list(i_ne), None, None
    i = list(i_ne)
    if have_pos and not saturated:
        i = [i[k] + (sp_pos[k] - pos[k]) * dt for k in range(2)]
    a = [gain * i[0], gain * i[1]]
    norm = math.sqrt(a[0] ** 2 + a[1] ** 2)
    if norm > A_MAX_M_S2:
        a = [a[k] * A_MAX_M_S2 / norm for k in range(2)]
        i = [a[k] / gain for k in range(2)]
    base = [0.0, 0.0] if math.isnan(sp_acc[0]) or math.isnan(sp_acc[1]) else sp_acc[:2]
    return True, i, a, [base[0] + a[0], base[1] + a[1], sp_acc[2]]


def test_the_step_follows_the_equations_and_holds_where_it_should():
    rng = np.random.default_rng(7)
    xy = XYIntegral()
    held = applied = clamped = 0
    for n in range(400):
        pos_sp = rng.normal(0.0, 3.0, 3) if n % 7 else np.array([NAN, NAN, -5.0])
        vel_sp = rng.normal(0.0, 1.0, 3) if n % 5 else np.full(3, NAN)
        acc_sp = rng.normal(0.0, 0.5, 3) if n % 3 else np.array([NAN, NAN, 0.2])
        thrust = NAN if n % 11 else 12.0
        sp = Setpoint.of_floats(tuple(pos_sp), tuple(vel_sp), tuple(acc_sp), 0.3, 0.0)
        sp.thrust_n = thrust
        pos = rng.normal(0.0, 3.0, 3)
        gain, dt, sat = float(rng.uniform(0.5, 20.0)), 0.01, bool(n % 4 == 0)
        before = xy.i_ne_m_s.tolist()
        ok, i, a, acc = _reference(before, sp.pos_ned_m.tolist(), sp.vel_ned_m_s.tolist(),
                                   sp.acc_ned_m_s2.tolist(), thrust, pos.tolist(), gain,
                                   dt, sat)
        flown = xy.apply(sp, pos, gain, dt, sat)
        assert np.allclose(xy.i_ne_m_s, i, rtol=1e-12, atol=1e-15)
        if not ok:
            held += 1
            assert flown is sp
            continue
        applied += 1
        clamped += math.isclose(math.hypot(*a), A_MAX_M_S2, rel_tol=1e-12)
        assert flown is not sp
        assert np.allclose(xy.correction_ne_m_s2, a, rtol=1e-12, atol=1e-15)
        assert np.allclose(flown.acc_ned_m_s2, acc, rtol=1e-12, atol=1e-15)
        assert np.array_equal(flown.pos_ned_m, sp.pos_ned_m, equal_nan=True)
        assert np.array_equal(flown.vel_ned_m_s, sp.vel_ned_m_s, equal_nan=True)
        assert (flown.yaw_rad, flown.yaw_rate_rad_s) == (0.3, 0.0)
    assert held > 30 and applied > 300 and clamped > 10  # every branch was taken


def test_off_resets_once_and_passes_the_setpoint_through():
    xy = XYIntegral()
    sp = Setpoint.of_floats((5.0, 0.0, -2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    xy.apply(sp, np.zeros(3), 2.0, 0.01, False)
    assert xy.i_ne_m_s.tolist() == [0.05, 0.0]
    assert xy.apply(sp, np.zeros(3), 0.0, 0.01, False) is sp
    assert xy.i_ne_m_s.tolist() == [0.0, 0.0] and xy.correction_ne_m_s2.tolist() == [0.0, 0.0]
