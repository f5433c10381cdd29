"""MAV_CMD_INJECT_FAILURE (fc/failures.py) in simulated time: refusals with their reasons,
and each failure's effect and the vehicle's reaction (truth measured on sim.state)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from fc import modes
from fc.modes import Failsafe, Result
from tests.fc.test_ekf_flight import ekf_sim, fly_up
from tests.fc.test_flight import make_sim

U, T = M, M  # FAILURE_UNIT_*, FAILURE_TYPE_*


def texts(fc):
    return [e[2] for e in fc.events if e[0] == "statustext"]


def hovering(alt_m=5.0, **params):
    sim = ekf_sim(SYS_FAILURE_EN=1, **params)
    fly_up(sim, alt_m)
    return sim


def test_refused_when_disabled_and_bad_input_with_reasons():
    sim = make_sim()  # truth estimator, SYS_FAILURE_EN = 0 (PX4's default)
    fc = sim.fc
    r, why = fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_MOTOR, T.FAILURE_TYPE_OFF, 1)
    assert r == Result.DENIED and "SYS_FAILURE_EN" in why
    fc.params.set("SYS_FAILURE_EN", 1)
    cases = [
        ((77, 1, 0), Result.UNSUPPORTED, "unit 77 not supported"),
        ((U.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, 1, 0), Result.UNSUPPORTED, "not supported"),
        ((U.FAILURE_UNIT_SENSOR_MAG, T.FAILURE_TYPE_WRONG, 0), Result.UNSUPPORTED,
         "mag wrong not supported"),
        ((U.FAILURE_UNIT_SYSTEM_MOTOR, T.FAILURE_TYPE_OFF, 5), Result.DENIED,
         "no motor instance 5"),
        ((U.FAILURE_UNIT_SENSOR_GPS, T.FAILURE_TYPE_OFF, 2), Result.DENIED, "no gps instance 2"),
        ((math.nan, 1, 0), Result.DENIED, "unit nan"),
        ((U.FAILURE_UNIT_SENSOR_GPS, 1.5, 0), Result.DENIED, "type 1.5"),
        ((U.FAILURE_UNIT_SENSOR_GPS, T.FAILURE_TYPE_OFF, 0), Result.DENIED, "FC_EST_TYPE 1"),
    ]
    for args, result, reason in cases:
        r, why = fc.cmd_inject_failure(*args)
        assert r == result and reason in why, (args, r, why)
    assert fc.failure_sink is not None and not fc.link_blocked


def test_gps_off_in_hold_lands_on_dead_reckoning_without_flying_away():
    sim = hovering()
    fc = sim.fc
    start = sim.state[0:3].copy()
    assert fc.cmd_inject_failure(U.FAILURE_UNIT_SENSOR_GPS, T.FAILURE_TYPE_OFF, 0)[0] == \
        Result.ACCEPTED
    sim.run(0.7)
    assert fc.failsafe is None  # GPS_TIMEOUT_S = 1 s after the last fused fix
    sim.run(0.5)
    assert fc.failsafe is Failsafe.GPS_LOSS and fc.px4_mode == modes.LAND
    assert "Failsafe: GPS lost, LAND" in texts(fc)
    sim.run(12.0)
    assert fc.landed and sim.state[2] == 0.0
    assert np.hypot(*(sim.state[0:2] - start[0:2])) < 2.0  # drifted, did not fly away


def test_gps_wrong_fix_is_rejected_by_the_innovation_gate():
    sim = hovering()
    fc = sim.fc
    ekf = fc.estimator.ekf
    before = ekf.rejected["pos"]
    fc.cmd_inject_failure(U.FAILURE_UNIT_SENSOR_GPS, T.FAILURE_TYPE_WRONG, 0)
    track = []
    for _ in range(80):  # 0.8 s: every fix since is 50 m off
        sim.run(0.01)
        track.append(sim.state[0:3].copy())
    assert ekf.rejected["pos"] - before >= 5
    assert np.abs(np.array(track)[:, 0] - track[0][0]).max() < 0.3  # no jump toward it
    sim.run(1.0)  # position not fused for 1 s: GPS counts as lost -> Land
    assert fc.failsafe is Failsafe.GPS_LOSS


def test_baro_garbage_is_rejected_and_height_holds():
    sim = hovering()
    fc = sim.fc
    fc.cmd_inject_failure(U.FAILURE_UNIT_SENSOR_BARO, T.FAILURE_TYPE_GARBAGE, 0)
    z = []
    for _ in range(300):
        sim.run(0.01)
        z.append(sim.state[2])
    assert fc.estimator.ekf.rejected["hgt"] > 30
    assert np.abs(np.array(z) + 5.0).max() < 0.3
    assert fc.failsafe is None


def test_accel_off_loses_the_estimate_and_terminates_instead_of_flying_away():
    """The accelerometer reads 0: the EKF integrates a free fall, GPS and baro both end
    up far from it, and the vehicle terminates (disarms) rather than fly on it."""
    sim = hovering()
    fc = sim.fc
    fc.cmd_inject_failure(U.FAILURE_UNIT_SENSOR_ACCEL, T.FAILURE_TYPE_OFF, 0)
    peak = 0.0
    for _ in range(400):
        sim.run(0.01)
        peak = max(peak, -sim.state[2])
    assert not fc.armed
    assert "Failsafe: estimate lost, terminating" in texts(fc)
    assert peak < 20.0  # from 5 m: it was stopped, not left to climb on a free-fall estimate


def test_gyro_off_is_an_honest_crash_and_the_loop_goes_on():
    """No rate feedback: no law holds attitude; the vehicle comes down, the program runs."""
    sim = hovering()
    fc = sim.fc
    fc.cmd_inject_failure(U.FAILURE_UNIT_SENSOR_GYRO, T.FAILURE_TYPE_OFF, 0)
    sim.run(4.0)
    assert sim.state[2] > -4.0 and np.isfinite(sim.state).all()


def test_mag_garbage_and_accel_garbage_are_absorbed():
    for unit in (U.FAILURE_UNIT_SENSOR_MAG, U.FAILURE_UNIT_SENSOR_ACCEL):
        sim = hovering()
        fc = sim.fc
        fc.cmd_inject_failure(unit, T.FAILURE_TYPE_GARBAGE, 0)
        sim.run(3.0)
        assert np.linalg.norm(sim.state[0:3] - [0, 0, -5.0]) < 1.0 and fc.failsafe is None


def test_motor_off_is_reported_and_physics_decides():
    sim = hovering(10.0)
    fc = sim.fc
    assert fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_MOTOR, T.FAILURE_TYPE_OFF, 1)[0] == \
        Result.ACCEPTED
    assert "Failure injected: motor 1 off" in texts(fc)
    assert sim.plant.motor_efficiency[0] == 0.0 and sim.plant.motor_efficiency[1] == 1.0
    sim.run(3.0)
    # three rotors cannot hold attitude and height: it comes down; the program does not
    assert sim.state[2] > -9.0
    assert np.isfinite(sim.state).all()


def test_motor_slow_and_ok_restores_it():
    sim = hovering()
    fc = sim.fc
    fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_MOTOR, T.FAILURE_TYPE_SLOW, 2)
    assert sim.plant.motor_efficiency[1] == pytest.approx(0.5)
    fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_MOTOR, T.FAILURE_TYPE_OK, 0)
    assert list(sim.plant.motor_efficiency) == [1.0] * 4


def test_battery_off_reads_empty_and_lands():
    sim = hovering()
    fc = sim.fc
    fc.params.set("COM_LOW_BAT_ACT", 2)  # PX4's default (0) only warns
    fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_BATTERY, T.FAILURE_TYPE_OFF, 0)
    sim.run(0.1)
    assert fc.battery[2] == 0.0
    assert fc.failsafe is Failsafe.BATTERY_EMERGENCY and fc.px4_mode == modes.LAND


def test_mavlink_signal_off_blocks_the_link_flag_and_ok_clears_it():
    sim = make_sim()
    fc = sim.fc
    fc.params.set("SYS_FAILURE_EN", 1)
    assert fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, T.FAILURE_TYPE_OFF,
                                 0)[0] == Result.ACCEPTED
    assert fc.link_blocked
    fc.cmd_inject_failure(U.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, T.FAILURE_TYPE_OK, 0)
    assert not fc.link_blocked
