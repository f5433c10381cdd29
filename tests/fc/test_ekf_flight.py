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


def hover_rms_m(seed, **params):
    """Horizontal RMS of the true position about the held point over 10 s at 10 m."""
    sim = ekf_sim(seed=seed, **params)
    fly_up(sim, 10.0)
    track = []
    for _ in range(1000):  # 10 s
        sim.run(0.01)
        track.append(sim.state[0:3] - sim.fc.setpoint.pos_ned_m)
    track = np.array(track)
    return np.sqrt(np.mean(np.sum(track[:, 0:2] ** 2, axis=1))), track


@pytest.mark.parametrize("seed", [1, 2, 4])
def test_hover_at_10_m_horizontal_rms_within_10_cm_on_the_ekf(seed):
    """With the accelerometer's turn-on bias off (SIM_ACC_B0 = 0; PX4's SIH and
    sensor_*_sim IMUs have none): in hover a horizontal accel bias cannot be told from
    tilt, and neither law has integral action, so such a bias (ADIS default 0.196 m/s^2
    per axis) becomes a held position offset: 0.02-0.10 m over seeds 1-6 (docs/SENSORS.md).
    Seeds 2 and 4 are this configuration's worst of 1-6 (0.067, 0.062 m)."""
    rms, track = hover_rms_m(seed, SIM_ACC_B0=0.0)
    assert rms <= 0.1
    assert np.abs(track[:, 2]).max() < 0.5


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
