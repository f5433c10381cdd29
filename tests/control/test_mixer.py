"""Mixer: round trip against the forward allocation, limits, saturation priorities."""

from __future__ import annotations

import numpy as np
import pytest

from fc.mixer import Mixer


@pytest.fixture(params=["thesis", "x500"])
def airframe(request):
    return request.getfixturevalue(request.param)


def test_round_trip_through_the_forward_allocation(airframe):
    mixer = Mixer(airframe)
    a = np.asarray(airframe.allocation_matrix)
    rng = np.random.default_rng(0)
    lo, hi = airframe.rotor_speed_min_rad_s, airframe.rotor_speed_max_rad_s
    for _ in range(200):
        # a feasible command whose roll/pitch part alone is feasible too (sequential
        # desaturation fits roll/pitch before yaw, as PX4's does) ...
        w = rng.uniform(0.55 * hi, 0.75 * hi, 4)
        wrench = a @ (w * w)  # ... and the wrench it makes
        out = mixer.mix(wrench[0], wrench[1:])
        np.testing.assert_allclose(out.rotor_cmd_rad_s, w, rtol=1e-9)
        np.testing.assert_allclose(a @ out.rotor_cmd_rad_s**2, wrench, rtol=1e-9, atol=1e-12)
        assert not out.saturated
        assert np.all((lo <= out.rotor_cmd_rad_s) & (out.rotor_cmd_rad_s <= hi))


def test_hover(airframe):
    out = Mixer(airframe).mix(airframe.mass_kg * airframe.gravity_m_s2, np.zeros(3))
    np.testing.assert_allclose(out.rotor_cmd_rad_s, airframe.hover_rotor_speed_rad_s, rtol=1e-12)


def test_yaw_is_given_up_first(x500):
    mixer = Mixer(x500)
    t = x500.mass_kg * x500.gravity_m_s2
    tau = np.array([0.5, -0.3, 5.0])  # far more yaw than the rotors can give
    out = mixer.mix(t, tau)
    assert out.saturated and out.yaw_scale < 1.0 and out.rp_scale == 1.0
    assert out.thrust_n == pytest.approx(t, rel=1e-9)  # collective kept
    np.testing.assert_allclose(out.torque_frd_nm[:2], tau[:2], rtol=1e-9)  # roll/pitch kept
    assert 0.0 < out.torque_frd_nm[2] < tau[2]  # some yaw, same sign
    hi = x500.rotor_speed_max_rad_s
    assert np.max(out.rotor_cmd_rad_s) == pytest.approx(hi) or np.min(out.rotor_cmd_rad_s) == 0.0


def test_roll_pitch_scaled_together_keeping_collective(x500):
    mixer = Mixer(x500)
    t = x500.mass_kg * x500.gravity_m_s2
    tau = np.array([6.0, -8.0, 0.2])  # beyond what hover thrust allows
    out = mixer.mix(t, tau)
    assert out.saturated and out.rp_scale < 1.0
    assert out.thrust_n == pytest.approx(t, rel=1e-9)  # mid-range: collective kept
    ratio = out.torque_frd_nm[0] / out.torque_frd_nm[1]
    assert ratio == pytest.approx(tau[0] / tau[1], rel=1e-9)  # direction kept
    assert 0.0 <= out.torque_frd_nm[2] < 0.2  # yaw only in what room is left


def test_top_end_lowers_collective_rather_than_lose_roll(x500):
    """At full thrust the literal thrust-first priority would leave no roll authority."""
    mixer = Mixer(x500)
    tau = np.array([1.0, 0.0, 0.0])
    out = mixer.mix(x500.max_thrust_n, tau)
    assert out.saturated
    assert out.torque_frd_nm[0] == pytest.approx(1.0, rel=1e-9)
    assert out.thrust_n < x500.max_thrust_n
    assert np.max(out.rotor_cmd_rad_s) == pytest.approx(x500.rotor_speed_max_rad_s)


def test_limits_always_hold(airframe):
    mixer = Mixer(airframe)
    rng = np.random.default_rng(1)
    lo, hi = airframe.rotor_speed_min_rad_s, airframe.rotor_speed_max_rad_s
    for _ in range(300):
        out = mixer.mix(rng.uniform(-5, 3 * airframe.max_thrust_n), rng.normal(size=3) * 10)
        assert np.all(np.isfinite(out.rotor_cmd_rad_s))
        assert np.all((lo - 1e-9 <= out.rotor_cmd_rad_s) & (out.rotor_cmd_rad_s <= hi + 1e-9))
