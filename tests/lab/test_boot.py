"""The lab flight's estimator boot (fc.lab.flight.boot_estimator): with the EKF a flight
waits, on the ground or held at its in-air start, until the vehicle is armable, then starts
the reference clock; with the truth estimator nothing runs before the reference."""

from __future__ import annotations

import numpy as np
import pytest

from fc.lab.flight import (
    BOOT_MAX_S,
    boot_estimator,
    build_simulation,
    fly_mission,
    fly_trajectory,
)
from fc.lab.trajectories import make_trajectory
from sim.airframe import load_airframe
from sim.quadrotor import Quadrotor, make_state

EKF = {"FC_EST_TYPE": 1}


def test_ekf_flight_from_the_ground_boots_arms_and_flies_the_reference_from_t0():
    traj = make_trajectory("spiral", climb_s=10.0)
    log = fly_trajectory("x500", "quat", traj, 6.0, params=EKF)
    # the EKF is armable 1.4 s after power-on (docs/SENSORS.md); booted in whole seconds
    assert log.meta["boot_s"] == 2.0 and "crashed" not in log.meta
    assert log.meta["statustext"][0][2] == "Armed" and log.meta["statustext"][0][0] == 0.0
    # the log and the reference are on the reference clock: t = 0 when it starts
    assert log.t_s[0] == 0.0 and log.t_s[-1] == pytest.approx(6.0, abs=0.02)
    for i in (0, len(log.t_s) // 2, -1):
        want = traj.sample(log.t_s[i]).pos_ned_m
        np.testing.assert_allclose(log.sp_pos_ned_m[i], want, atol=0.05 * 0.02 + 1e-9)
    # it flew: climbing with the reference (the 10 s climb to 5.08 m is at 3.47 m at 6 s)
    height, want = -log.state[-1, 2], -traj.sample(6.0).pos_ned_m[2]
    assert want == pytest.approx(3.47, abs=0.02) and abs(height - want) < 0.5


def test_ekf_flight_in_the_air_is_held_at_its_start_while_booting():
    af = load_airframe("x500")
    sim, _ = build_simulation(af, "quat", Quadrotor(af).hover_state((0.0, 0.0, -10.0)),
                              params=EKF)
    held = sim.state.copy()
    assert boot_estimator(sim) == 2 * sim.base_rate_hz
    assert sim.fc.estimator.preflight() is None
    np.testing.assert_array_equal(sim.state, held)  # held where it started, not fallen
    # and a flight that starts in the air (the mission square, 10 m up) flies from there
    traj = make_trajectory("square")
    log = fly_trajectory("x500", "quat", traj, 2.0, params=EKF)
    assert log.meta["boot_s"] == 2.0 and "crashed" not in log.meta
    start = np.asarray(traj.sample(0.0).pos_ned_m)
    assert np.linalg.norm(log.state[0, :3] - start) < 1e-3
    err = np.linalg.norm(log.state[:, :3] - log.sp_pos_ned_m, axis=1)
    assert err.max() < 0.5  # EKF position noise: 0.12 / 0.21 m RMS / max on the square


def test_truth_flight_runs_nothing_before_the_reference():
    sim, _ = build_simulation(load_airframe("x500"), "quat", make_state())
    assert boot_estimator(sim) == 0 and sim.scheduler.tick == 0
    log = fly_trajectory("x500", "quat", "hover", 1.0)
    assert log.meta["boot_s"] == 0.0 and log.t_s[0] == 0.0


def test_an_estimator_that_never_becomes_armable_is_a_clear_error():
    with pytest.raises(RuntimeError, match=f"not armable after {BOOT_MAX_S:g} s.*satellites"):
        fly_trajectory("x500", "quat", "hover", 1.0, params={**EKF, "SIM_GPS_NSAT": 4})


def test_ekf_mission_boots_on_the_ground_then_arms_and_completes():
    log = fly_mission("x500", "quat", [(0.0, 0.0, -5.0), (5.0, 0.0, -5.0)], 20.0, params=EKF)
    assert log.meta["boot_s"] == 2.0 and log.t_s[0] == 0.0 and "crashed" not in log.meta
    assert log.meta["statustext"][0] == (0.0, 6, "Armed")
    # completes on the mission's clock: the truth flight's time within the EKF's scatter
    truth = fly_mission("x500", "quat", [(0.0, 0.0, -5.0), (5.0, 0.0, -5.0)], 20.0)
    assert abs(log.meta["mission_complete_s"] - truth.meta["mission_complete_s"]) < 1.0


@pytest.mark.parametrize(("hold_s", "stop_on_crash"), [(0.0, True), (0.5, False)])
def test_a_mission_flies_in_compiled_segments_as_tick_by_tick(hold_s, stop_on_crash):
    """fly_mission's end (the navigator's completion, then ``hold_s``) is watched after
    the Python rows of each tick, so the ticks between run as compiled segments: the same
    flight, row for row and to the bit, ending at the same tick, as a loop that tests the
    end after every tick (compiled segments off). With or without the crash check."""
    from fc.lab.log import COLUMNS  # noqa: PLC0415

    runs = []
    for compiled in (False, True):
        sims = []

        def keep(sim, compiled=compiled, sims=sims):
            sim.compiled_segments = compiled
            sims.append(sim)

        log = fly_mission("x500", "lqr", [(0.0, 0.0, -3.0), (3.0, 0.0, -3.0)], 15.0,
                          hold_s=hold_s, stop_on_crash=stop_on_crash, on_sim=keep)
        runs.append((log, sims[0]))
    (a, sim_a), (b, sim_b) = runs
    assert a.meta["mission_complete_s"] == b.meta["mission_complete_s"]
    assert sim_a.scheduler.tick == sim_b.scheduler.tick
    # the flight ends hold_s after the completion: at the first tick at or after it
    assert sim_b.scheduler.tick * sim_b.dt_s - a.meta["boot_s"] - \
        a.meta["mission_complete_s"] - hold_s == pytest.approx(0.0, abs=sim_b.dt_s)
    assert len(a) == len(b) > 500
    for c in COLUMNS:
        assert np.array_equal(getattr(a, c.name), getattr(b, c.name)), c.name
    assert sim_a.scheduler.segment_summary()["ticks"] == 0
    assert sim_b.scheduler.segment_summary()["ticks"] > 0.8 * sim_b.scheduler.tick
