"""The weakly damped mode of Table 1's gains (fc/lab/modes.py): the continuous cascade
against its characteristic polynomial, and the sampled-data mode against a flight."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_the_flown_mode_is_the_sampled_cascades(thesis):
    """Hover on the thesis airframe, 3 mm off north: x rings at the sampled mode's
    frequency (zero crossings, 2 %) and decays with its time constant (peaks, 10 %)."""
    mode = sampled_modes(thesis, thesis.controller["quat"])[0]
    assert mode.freq_hz == pytest.approx(0.531, abs=2e-3)
    assert mode.zeta == pytest.approx(0.0151, abs=5e-4)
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
