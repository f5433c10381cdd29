"""The flight-controller loop in lockstep: task counts, instants, rate changes, determinism."""


import numpy as np
import pytest

from fc.clock import LockstepClock
from fc.lab.flight import fly_trajectory
from fc.lab.trajectories import make_trajectory
from fc.params import ParamError
from fc.runner import Simulation
from fc.tasks import FREE_RUNNING_RECEIVE_EVERY, TASKS


def counting_sim(**kw):
    """A Simulation whose task functions also record the simulated instant they ran at."""
    sim = Simulation("x500", **kw)
    seen = {spec.name: [] for spec in TASKS}
    for task in sim.scheduler.tasks:
        inner = task.fn

        def wrapped(inner=inner, name=task.spec.name):
            seen[name].append(sim.scheduler.time_us)
            inner()

        task.fn = wrapped
    return sim, seen


@pytest.mark.parametrize("free_running", [False, True])
def test_every_task_runs_rate_times_duration_at_the_right_instants(free_running):
    """Paced (the table's rates) and free-running lockstep (the receive task at the lower
    rate its row declares, fc/tasks.py)."""
    sim, seen = counting_sim()
    if free_running:
        sim.run(2.0)
    else:
        sim.run(2.0, clock=LockstepClock(1000, speedup=1e6))  # paced, never waits long
    receive_hz = 1000 // FREE_RUNNING_RECEIVE_EVERY if free_running else 1000
    expected_hz = {"sensors": 1000, "attitude": 500, "motors": 500, "position": 100,
                   "navigation": 50, "setpoint_source": 100, "receive": receive_hz,
                   "telemetry": 1000, "heartbeat": 1, "flight_log": 100}
    for name, hz in expected_hz.items():
        assert len(seen[name]) == 2 * hz, name
        assert seen[name] == [k * 1_000_000 // hz for k in range(2 * hz)], name


def test_rate_parameter_takes_effect_at_the_next_tick():
    sim, seen = counting_sim()
    sim.run(0.1)                    # position at 0, 10, ..., 90 ms
    sim.fc.params.set("FC_POS_RATE", 250)
    sim.run(0.02)                   # 4 ms interval from the last run at 90 ms
    assert seen["position"][-6:] == [90_000, 100_000, 104_000, 108_000, 112_000, 116_000]
    assert sim.scheduler.rate_hz("position") == 250


@pytest.mark.parametrize("name", ["FC_ATT_RATE", "FC_POS_RATE", "FC_NAV_RATE"])
def test_rate_that_does_not_divide_the_base_rate_is_refused_with_a_message(name):
    sim = Simulation("x500")
    before = sim.fc.params[name]
    with pytest.raises(ParamError, match="does not divide the base rate 1000 Hz"):
        sim.fc.params.set(name, 400)
    assert sim.fc.params[name] == before


def test_the_same_run_twice_gives_bit_identical_logs():
    logs = [fly_trajectory("x500", "quat", make_trajectory("circle"), duration_s=8.0)
            for _ in range(2)]
    a, b = logs
    assert a.state.shape[0] == 800
    assert np.array_equal(a.state, b.state)
    assert np.array_equal(a.rotor_cmd_rad_s, b.rotor_cmd_rad_s)
    assert np.array_equal(a.torque_cmd_frd_nm, b.torque_cmd_frd_nm)
