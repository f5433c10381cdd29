"""Flying on the EKF (FC_EST_TYPE = 1) with the simulated sensors: preflight, boot to
armable, accuracy of hover and the mission square, determinism with SIM_SEED.

Errors are measured on the plant's true state (sim.state), not on the estimate.
"""

import math

import numpy as np
import pytest

from fc import modes
from fc.lab.flight import FlightRecorder
from fc.modes import Result
from fc.params import ParamStore, build_specs
from fc.runner import Simulation
from sim.airframe import load_airframe
from tests.fc.test_flight import cross_track_m, square_items

AF = load_airframe("x500")


def ekf_sim(controller="quat", seed=1, **params):
    p = ParamStore(build_specs(AF))
    p.set("FC_EST_TYPE", 1)
    p.set("SIM_SEED", seed)
    for name, value in params.items():
        p.set(name, value)
    holder = {}
    sim = Simulation(AF, controller, params=p, wall_clock=lambda: holder["sim"].time_s)
    holder["sim"] = sim
    sim.recorder = FlightRecorder(sim)
    sim.attach(sim.recorder)
    return sim


def boot(sim, limit_s=5.0):
    """Run until armable; returns the simulated time it took."""
    while sim.time_s < limit_s:
        sim.run(0.05)
        if sim.fc.prearm_ok()[0]:
            return sim.time_s
    raise AssertionError(f"not armable after {limit_s} s: {sim.fc.prearm_ok()[1]}")


def test_not_armable_before_the_estimator_converged_then_armable_within_5_s():
    sim = ekf_sim()
    fc = sim.fc
    sim.run(0.01)
    result, why = fc.cmd_arm(True)
    assert result == Result.DENIED and why.startswith("Preflight Fail: ")
    assert not fc.armed
    t = boot(sim)
    assert t <= 5.0
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED


def test_no_gps_fix_is_refused_with_the_reason():
    sim = ekf_sim(SIM_GPS_NSAT=3)
    sim.run(3.0)
    ok, why = sim.fc.prearm_ok()
    assert not ok and why == "Preflight Fail: GPS fix too low"


def fly_up(sim, alt_m):
    fc = sim.fc
    boot(sim)
    fc.params.set("MIS_TAKEOFF_ALT", alt_m)
    assert fc.cmd_takeoff(math.nan)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    sim.run(alt_m / fc.params["MPC_TKO_SPEED"] + 5.0)
    assert fc.px4_mode == modes.HOLD


def hover_rms_m(seed, controller="quat", **params):
    """Horizontal RMS of the true position about the held point over 10 s at 10 m."""
    sim = ekf_sim(controller, seed=seed, **params)
    fly_up(sim, 10.0)
    track = []
    for _ in range(1000):  # 10 s
        sim.run(0.01)
        track.append(sim.state[0:3] - sim.fc.setpoint.pos_ned_m)
    track = np.array(track)
    return np.sqrt(np.mean(np.sum(track[:, 0:2] ** 2, axis=1))), track


HOVER_SEEDS = (1, 2, 3, 4, 5)


@pytest.mark.parametrize("controller", ["quat", "lqr"])
def test_hover_at_10_m_horizontal_rms_within_10_cm_on_the_ekf(controller):
    """The issue's figure with the default sensors (the ADIS accelerometer turn-on bias
    included): <= 0.1 m horizontal RMS about the held point, every seed of 1-5. The
    position-error integral (FC_XY_POS_I, fc/hold_integral.py) removes the offset a
    horizontal accel bias leaves (it cannot be told from tilt in hover); measured 0.030-
    0.057 m (quat), 0.032-0.055 m (LQR), means 0.040 / 0.039 m (docs/SENSORS.md)."""
    for seed in HOVER_SEEDS:
        rms, track = hover_rms_m(seed, controller)
        assert rms <= 0.1, (seed, rms)
        assert np.abs(track[:, 2]).max() < 0.5


def test_without_the_integral_the_accel_bias_is_a_held_offset_beyond_the_bound():
    """FC_XY_POS_I = 0 (the laws alone): seed 4's turn-on bias (-0.32, 0.33 m/s^2 body x/y)
    holds the quaternion law ~0.1 m off the point (measured 0.115 m RMS, mean offset
    0.108 m), so the figure above is the integral's doing; with it the mean offset over
    the same 10 s is less than half that (0.039 m: the integral, with its ~4.5 s pole,
    is still converging) and the RMS 0.057 m."""
    rms, track = hover_rms_m(4, FC_XY_POS_I=0.0)
    offset = np.hypot(*track[:, 0:2].mean(axis=0))
    assert rms > 0.1 and offset > 0.09
    rms_i, track_i = hover_rms_m(4)
    assert np.hypot(*track_i[:, 0:2].mean(axis=0)) < offset / 2 and rms_i < 0.07


def test_the_integral_is_not_applied_on_truth():
    """With the truth estimator the laws fly exactly as written (the thesis comparison,
    docs/CONTROL.md): FC_XY_POS_I changes nothing, bit for bit, even in a steady wind that
    holds the laws off the point."""
    def fly(gain):
        p = ParamStore(build_specs(AF))
        p.set("FC_XY_POS_I", gain)
        sim = Simulation(AF, "quat", params=p, disturbances={
            "params": {"SIM_WIND_SPD": 5.0, "SIM_WIND_DIR": 270.0, "SIM_WIND_T": 1}})
        sim.fc.params.set("MIS_TAKEOFF_ALT", 3.0)
        assert sim.fc.cmd_takeoff(math.nan)[0] == Result.ACCEPTED
        assert sim.fc.cmd_arm(True)[0] == Result.ACCEPTED
        sim.run(8.0)
        return sim.state.copy()

    a, b = fly(0.0), fly(20.0)
    assert np.array_equal(a, b)
    assert abs(a[1]) > 0.03  # the wind's drag holds it off the point: there was an error


@pytest.mark.parametrize("controller", ["quat", "lqr"])
def test_square_mission_cross_track_rms_within_0_3_m_on_the_ekf(controller):
    """20 m square at 10 m, 5 m/s (ArduPilot SITL with its EKF: 0.346 m cross-track RMS)."""
    sim = ekf_sim(controller)
    fc = sim.fc
    fly_up(sim, 10.0)
    fc.mission.replace(square_items())
    assert fc.cmd_mission_start()[0] == Result.ACCEPTED
    t0 = sim.time_s
    track = []
    while sim.time_s - t0 < 40.0 and fc.mission_seq_reached != 3:
        sim.run(0.01)
        track.append(sim.state[0:3].copy())
    assert fc.mission_seq_reached == 3
    xte = np.array([cross_track_m(p) for p in track])
    assert np.sqrt(np.mean(xte**2)) <= 0.3


def test_same_seed_gives_a_bit_identical_flight_log_other_seed_does_not():
    def fly(seed):
        sim = ekf_sim(seed=seed)
        fc = sim.fc
        sim.run(2.0)
        fc.params.set("MIS_TAKEOFF_ALT", 3.0)
        fc.cmd_takeoff(math.nan)
        fc.cmd_arm(True)
        sim.run(3.0)
        return sim.recorder.array()

    a, b, c = fly(5), fly(5), fly(6)
    assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)  # NaN: unset fields
    assert not np.array_equal(a, c, equal_nan=True)
