"""The wind from the drag (fc/estimator/wind.py, EKF2_DRAG_CTRL) on the EKF, hovering in a
steady wind (SIM_WIND_SPD/DIR, no profile: SIM_WIND_T 1), measured against the plant's
wind. Flights: take-off to 10 m (``fly_up``, ~12 s), then hover; the wind states start at
lift-off (in the air).

Two sensor configurations, because the drag the accelerometer reads cannot be told from a
horizontal accelerometer bias at a fixed heading (both are a body-x/y specific force):

- CLEAN: an accelerometer with white noise only (SIM_ACC_B0 = SIM_ACC_RW = 0) and the EKF
  told so (EKF2_ABIAS_INIT 0.01): what is left is the drag model, the EKF's velocity and
  attitude and the accelerometer's noise. Bound 0.1 m/s per component (2 % of 5 m/s;
  measured <= 0.015 m/s), 15 s after the climb.
- the default sensors (ADIS turn-on bias 0.196 m/s^2 per axis): the estimate is off by the
  bias the EKF has not learnt over EKF2_MCOEF (0.196 / 0.125 = 1.6 m/s per axis, 1 sigma),
  and the filter says so: its covariance carries that bias (state beta), and the NEES of the
  wind over seeds is inside its chi-square bounds when the EKF's bias prior matches the
  sensor's (EKF2_ABIAS_INIT = SIM_ACC_B0).
"""

import math

import numpy as np
import pytest
from scipy.stats import chi2

from tests.fc.test_ekf_flight import ekf_sim, fly_up

CLEAN = {"SIM_ACC_B0": 0.0, "SIM_ACC_RW": 0.0, "EKF2_ABIAS_INIT": 0.01}
BOUND_M_S = 0.1
HOVER_S = 15.0


def hover_in_wind(speed_m_s, from_deg, seed=1, hover_s=HOVER_S, **params):
    sim = ekf_sim(seed=seed, SIM_WIND_SPD=speed_m_s, SIM_WIND_DIR=from_deg, SIM_WIND_T=1,
                  **params)
    fly_up(sim, 10.0)
    variances = []
    for _ in range(int(hover_s)):
        sim.run(1.0)
        variances.append(sim.fc.wind_estimate[1])
    return sim, np.array(variances)


def error_m_s(sim):
    wind, _, _ = sim.fc.wind_estimate
    return wind[0:2] - sim.disturbances.wind_ned_m_s[0:2]


@pytest.fixture(scope="module")
def from_west():
    return hover_in_wind(5.0, 270.0, **CLEAN)


def test_steady_wind_converges_within_the_bound(from_west):
    """5 m/s from the west (the air moves east): north 0, east +5 within 0.1 m/s."""
    sim, _ = from_west
    assert sim.disturbances.wind_ned_m_s[0:2] == pytest.approx((0.0, 5.0), abs=1e-9)
    assert np.abs(error_m_s(sim)).max() <= BOUND_M_S
    w = sim.fc.estimator.wind
    assert w.fused > 1000 and w.rejected == 0  # 20 Hz for ~27 s in the air, none gated


def test_wind_rotated_90_degrees_gives_the_rotated_estimate(from_west):
    """From the south (180 deg: the air moves north) is the west wind turned by +90 deg
    about down: (n, e) -> (e, -n); the two estimates agree after that turn."""
    sim_w, _ = from_west
    sim_s, _ = hover_in_wind(5.0, 180.0, seed=2, **CLEAN)
    assert sim_s.disturbances.wind_ned_m_s[0:2] == pytest.approx((5.0, 0.0), abs=1e-9)
    assert np.abs(error_m_s(sim_s)).max() <= BOUND_M_S
    n, e = sim_w.fc.wind_estimate[0][0:2]
    assert np.abs(sim_s.fc.wind_estimate[0][0:2] - (e, -n)).max() <= 2 * BOUND_M_S


def test_no_wind_estimate_within_the_bound_of_zero():
    sim, _ = hover_in_wind(0.0, 180.0, seed=3, **CLEAN)
    assert np.abs(sim.fc.wind_estimate[0]).max() <= BOUND_M_S


def test_reported_variance_is_finite_and_shrinks(from_west):
    """PX4's WIND_COV fields: var_horiz = var_north + var_east, var_vert 0, wind_z 0; the
    horizontal variance falls every second of the hover, from below the initial 2 x 10^2."""
    sim, variances = from_west
    wind, var_h, var_v = sim.fc.wind_estimate
    assert np.isfinite(variances).all()
    assert variances[0] < 2 * 10.0**2 and (np.diff(variances) < 0).all()
    P = sim.fc.estimator.wind.P
    assert var_h == pytest.approx(P[0, 0] + P[1, 1]) and var_v == 0.0 and wind[2] == 0.0
    # the error is inside the filter's own uncertainty, by far (its noise is EKF2's
    # EKF2_DRAG_NOISE 2.5 (m/s^2)^2, sized for real vibration)
    assert np.abs(error_m_s(sim)).max() <= 3.0 * math.sqrt(min(P[0, 0], P[1, 1]))


def test_nees_of_the_wind_over_seeds_within_chi_square_bounds():
    """The default sensors (turn-on bias on), the EKF's bias prior matched to it: the wind
    error is mostly that bias over EKF2_MCOEF (~1.6 m/s per axis), and the filter's 2x2
    wind covariance says as much: the mean NEES of 8 seeds (16 degrees of freedom) inside
    the two-sided 95 % chi-square interval [0.86, 3.61] (measured 2.94)."""
    nees = []
    for seed in range(1, 9):
        sim, _ = hover_in_wind(5.0, 30.0 * seed, seed=seed, hover_s=10.0,
                               EKF2_ABIAS_INIT=0.196)
        w = sim.fc.estimator.wind
        e = error_m_s(sim)
        nees.append(float(e @ np.linalg.solve(w.P[0:2, 0:2], e)))
    dof = 2 * len(nees)
    lo, hi = chi2.ppf(0.025, dof) / len(nees), chi2.ppf(0.975, dof) / len(nees)
    assert lo <= np.mean(nees) <= hi, nees


def test_yawing_separates_the_accel_bias_from_the_wind():
    """The default sensors, seed 4 (turn-on bias -0.32, +0.33 m/s^2 body x/y): hovering at
    one heading the estimate is ~3.5 m/s off, inside its own 3 sigma; two yaws (90 deg,
    then 180 deg, 4 s each: Reposition in place) let the EKF learn its x/y bias from
    gravity, the wind filter's residual-bias state follows, and the estimate comes within
    0.5 m/s (measured 0.22 m/s), its sigma a third or less of before."""
    sim, _ = hover_in_wind(5.0, 270.0, seed=4, hover_s=5.0)
    w = sim.fc.estimator.wind
    before, sd_before = error_m_s(sim), np.sqrt(np.diag(w.P)[0:2])
    assert np.hypot(*before) > 1.5 and (np.abs(before) <= 3.0 * sd_before).all()
    for yaw in (math.pi / 2, math.pi):
        assert sim.fc.cmd_reposition(math.nan, math.nan, math.nan, yaw_rad=yaw)[0] == 0
        sim.run(4.0)
    after, sd_after = error_m_s(sim), np.sqrt(np.diag(w.P)[0:2])
    assert np.hypot(*after) <= 0.5 and (np.abs(after) <= 3.0 * sd_after).all()
    assert (sd_after <= sd_before / 3.0).all()


def test_on_the_ground_and_with_drag_fusion_off_no_estimate():
    """Before lift-off, and with EKF2_DRAG_CTRL 0 in the air, zero wind of unknown (NaN)
    variance (PX4 sends no WIND_COV without wind states)."""
    sim = ekf_sim(SIM_WIND_SPD=5.0, SIM_WIND_DIR=270.0, SIM_WIND_T=1)
    sim.run(2.0)
    wind, var_h, var_v = sim.fc.wind_estimate
    assert (wind == 0.0).all() and math.isnan(var_h) and math.isnan(var_v)
    sim = ekf_sim(SIM_WIND_SPD=5.0, SIM_WIND_DIR=270.0, SIM_WIND_T=1, EKF2_DRAG_CTRL=0)
    fly_up(sim, 3.0)
    wind, var_h, _ = sim.fc.wind_estimate
    assert (wind == 0.0).all() and math.isnan(var_h) and sim.fc.estimator.wind.fused == 0
