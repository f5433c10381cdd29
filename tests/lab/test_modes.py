"""The weakly damped mode of Table 1's gains (fc/lab/modes.py): the continuous cascade
against its characteristic polynomial, and the sampled-data mode against a flight."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import cont2discrete

from fc.lab.flight import fly_trajectory
from fc.lab.modes import continuous_modes, sampled_modes
from fc.lab.trajectories import Hover
from sim.airframe import load_airframe
from sim.quadrotor import Quadrotor


@pytest.fixture(scope="module")
def thesis():
    return load_airframe("thesis")


def test_continuous_cascade_is_its_characteristic_polynomial(thesis):
    """x'''' terms: s⁴ + (K_d,rot/I) s³ + (K_p,rot/I) s² + (K_p,rot K_d,trs/(m I)) s
    + K_p,rot K_p,trs/(m I) = s⁴ + 25 s³ + 150 s² + 300 s + 1500 for Table 1."""
    gains = thesis.controller["quat"]
    roots = np.roots([1.0, 25.0, 150.0, 300.0, 1500.0])
    got = np.array([m.s for m in continuous_modes(thesis, gains)])
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(roots), rtol=1e-9)
    slow = continuous_modes(thesis, gains)[0]
    assert slow.freq_hz == pytest.approx(0.531, abs=1e-3)
    assert slow.zeta == pytest.approx(0.0259, abs=2e-4)


def _sampled_slowest_mode(airframe, gains, att_rate_hz=500, pos_rate_hz=100, axis=1):
    """The same loop model built another way: the rigid body [x, v, θ, ω] discretised with
    scipy's zero-order hold at the attitude period (the torque held between attitude runs),
    the attitude law closed at each attitude step, the position law sampling the state on
    the first step of its period after the attitude law has used the previous θ_d
    (fc/tasks.py's order); the slowest-damped eigenvalue of that period map, in 1/s."""
    m, g, inertia = airframe.mass_kg, airframe.gravity_m_s2, airframe.inertia_kg_m2[axis, axis]
    kp, kd, kpr, kdr = (float(gains[k]) for k in ("kp_trs", "kd_trs", "kp_rot", "kd_rot"))
    a = np.array([[0, 1, 0, 0], [0, 0, -g, 0], [0, 0, 0, 1], [0, 0, 0, 0]])
    b = np.array([[0], [0], [0], [1 / inertia]])
    ad, bd, *_ = cont2discrete((a, b, np.eye(4), np.zeros((4, 1))), 1 / att_rate_hz, "zoh")
    step = np.eye(5)  # z = [x, v, θ, ω, θ_d]; τ = −K_p,rot (θ − θ_d) − K_d,rot ω
    step[:4, :4] = ad + bd @ np.array([[0, 0, -kpr, -kdr]])
    step[:4, 4] = bd[:, 0] * kpr
    first = step.copy()
    first[4] = [kp / (m * g), kd / (m * g), 0, 0, 0]
    period = np.linalg.matrix_power(step, att_rate_hz // pos_rate_hz - 1) @ first
    s = np.log(np.linalg.eigvals(period).astype(complex)) * pos_rate_hz
    return min(s, key=lambda si: -si.real / abs(si))


def test_the_flown_mode_is_the_sampled_cascades(thesis):
    """Hover on the thesis airframe, 3 mm off north: x rings at the sampled mode's
    frequency (zero crossings, 2 %) and decays with its time constant (peaks, 10 %)."""
    mode = sampled_modes(thesis, thesis.controller["quat"])[0]
    assert mode.freq_hz == pytest.approx(0.531, abs=2e-3)
    expected = _sampled_slowest_mode(thesis, thesis.controller["quat"])
    assert mode.zeta == pytest.approx(-expected.real / abs(expected), rel=1e-9)
    assert abs(mode.s.imag) == pytest.approx(abs(expected.imag), rel=1e-9)
    assert mode.zeta < continuous_modes(thesis, thesis.controller["quat"])[0].zeta  # sampling
    state0 = Quadrotor(thesis).hover_state((0.003, 0.0, -5.0))
    log = fly_trajectory(thesis, "quat", Hover(altitude_m=5.0, start_on_ground=False,
                                               duration_s=30.0), state0=state0)
    t, x = log.t_s, log.state[:, 0]
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    t_up = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    freq = (len(t_up) - 1) / (t_up[-1] - t_up[0])
    assert freq == pytest.approx(mode.freq_hz, rel=0.02)
    peaks = [np.abs(x[(t >= a) & (t < b)]).max() for a, b in zip(t_up[:-1], t_up[1:],
                                                                  strict=True)]
    rate = -np.polyfit(t_up[:-1], np.log(peaks), 1)[0]
    assert 1.0 / rate == pytest.approx(mode.time_constant_s, rel=0.10)
