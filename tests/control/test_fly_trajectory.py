"""fc.lab.flight.fly_trajectory's options (gains and rates through the parameter table, initial
state, events, crash detection, log meta) and the `python -m fc compare` command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fc.__main__ import main
from fc.lab.analysis import COMPARISON_CASES, comparison_case, metrics
from fc.lab.flight import fly_trajectory, initial_state
from fc.lab.trajectories import Hover, Step, make_trajectory
from fc.params import ParamError
from sim.quadrotor import Quadrotor


def test_initial_state_from_the_trajectory(x500):
    quad = Quadrotor(x500)
    ground = initial_state(quad, Hover(altitude_m=2.0, pos_xy_m=(1.0, -2.0), yaw_rad=0.5))
    assert ground[2] == 0.0 and tuple(ground[0:2]) == (1.0, -2.0)
    assert np.all(ground[13:17] == 0.0)  # motors stopped
    assert math.atan2(2 * ground[6] * ground[9], 1 - 2 * ground[9] ** 2) == pytest.approx(0.5)
    air = initial_state(quad, Step(start_ned_m=(0.0, 0.0, -3.0)))
    np.testing.assert_array_equal(air, quad.hover_state((0.0, 0.0, -3.0)))


def test_state0_overrides_the_start(x500):
    x0 = Quadrotor(x500).hover_state((5.0, 0.0, -3.0))
    log = fly_trajectory(x500, "quat", Step(start_ned_m=(5.0, 0.0, -3.0)), 0.5, state0=x0)
    np.testing.assert_array_equal(log.state[0], x0)


def test_gains_and_rates_go_through_the_parameter_table(x500):
    step = Step(1.0, axis=2, t_step_s=0.5, duration_s=3.0)
    base = fly_trajectory(x500, "quat", step)
    soft = fly_trajectory(x500, "quat", step, gains={"kp_trs_z": 2.0}, rates={"FC_POS_RATE": 50})
    assert soft.meta["params"]["QC_KP_TRS_Z"] == 2.0
    assert soft.meta["rates_hz"]["FC_POS_RATE"] == 50
    assert base.meta["rates_hz"]["FC_POS_RATE"] == 100
    # a softer vertical gain is slower: 1 s after the step it is further from the target
    at = np.searchsorted(base.t_s, 1.5)
    assert abs(soft.state[at, 2] + 1.0) > abs(base.state[at, 2] + 1.0) + 0.05
    # the reference is sampled at FC_POS_RATE: every 10 ms row at 100 Hz, every 2nd at 50 Hz
    circ = make_trajectory("circle")
    for pos_rate, changes in ((100, [True, True]), (50, [False, True])):
        log = fly_trajectory(x500, "quat", circ, 3.0, rates={"FC_POS_RATE": pos_rate})
        moved = np.linalg.norm(np.diff(log.sp_pos_ned_m[50:], axis=0), axis=1) > 0
        assert [bool(moved[0::2].all()), bool(moved[1::2].all())] == changes
        assert moved[0::2].any() == changes[0]
    # validated like any parameter set: out of range, not dividing the base rate, unknown
    with pytest.raises(ParamError):
        fly_trajectory(x500, "quat", step, 0.1, gains={"kp_trs": 1e9})
    with pytest.raises(ParamError):
        fly_trajectory(x500, "quat", step, 0.1, rates={"FC_POS_RATE": 300})
    with pytest.raises(ParamError):
        fly_trajectory(x500, "lqr", step, 0.1, gains={"kp_trs": 5.0})  # a quat gain
    both = fly_trajectory(x500, "lqr", step, 0.1, gains={"q_z": 2.0, "QC_KP_TRS": 5.0})
    assert both.meta["params"]["LQR_Q_Z"] == 2.0 and both.meta["params"]["QC_KP_TRS"] == 5.0


def test_events_run_before_the_first_tick_at_or_after_their_time(x500):
    ticks = []
    log = fly_trajectory(x500, "quat", Step(duration_s=1.0),
                         events={0.0: lambda sim: ticks.append(sim.scheduler.tick),
                                 0.2504: lambda sim: ticks.append(sim.scheduler.tick),
                                 0.5: lambda sim: sim.fc.params.set("CTRL_TYPE", 1),
                                 2.0: lambda sim: ticks.append("never")})
    assert ticks == [0, 251]
    assert log.meta["controller"] == "quat"
    assert (0.5, 6, "Controller: lqr") in log.meta["statustext"]


def test_meta_and_no_failsafe_on_a_long_reference_flight(thesis):
    """The offboard-loss and battery failsafes do not take over a reference flight (the
    thesis airframe's battery would reach BAT_LOW_THR before the spiral's end)."""
    log = fly_trajectory(thesis, "quat", "hover", 5.0)
    assert log.meta["airframe"] == "thesis" and log.meta["trajectory"] == "Hover"
    assert log.meta["rates_hz"] == {"base": 1000, "FC_ATT_RATE": 500, "FC_POS_RATE": 100,
                                    "FC_NAV_RATE": 50, "flight_log": 100.0}
    assert "failsafe" not in log.meta and "crashed" not in log.meta
    assert not any("Failsafe" in text for _, _, text in log.meta["statustext"])
    ref = np.array([make_trajectory("hover").sample(t).pos_ned_m for t in log.t_s])
    np.testing.assert_array_equal(log.sp_pos_ned_m, ref)  # every row: the reference's


def test_crash_detection(thesis):
    step = Step(1.0, axis=0, duration_s=6.0)  # Table 1 gains: not held, hits the ground
    log = fly_trajectory(thesis, "quat", step)
    assert log.meta["crashed"].startswith("hit the ground at t = ")
    assert metrics(log)["crashed"] and log.t_s[-1] < 4.0
    on = fly_trajectory(thesis, "quat", step, stop_on_crash=False)
    assert on.t_s[-1] == pytest.approx(5.99) or "plant diverged" in on.meta.get("crashed", "")


def test_comparison_cases_build():
    for case, (af_name, traj_name, _, _) in COMPARISON_CASES.items():
        af, traj = comparison_case(case)
        assert af.name == af_name and traj.duration_s > 0, case
        assert type(getattr(traj, "inner", traj)) is type(make_trajectory(traj_name)), case
    assert comparison_case("spiral_thesis")[1].duration_s == 440.0  # 40 s climb + 400 s
    with pytest.raises(ValueError, match="known: spiral_thesis"):
        comparison_case("nope")


def test_compare_command_writes_the_report(tmp_path, capsys):
    assert main(["compare", "--trajectory", "step", "--duration", "3", "--out",
                 str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "| rms_pos_err_m |" in text and "| quat | lqr |" in text
    assert "fc.lab.flight.fly_trajectory" in text and "position (reference sampled) 100 Hz" in text
    for png in ("force.png", "torque_error.png", "track3d.png", "views.png", "quaternion.png",
                "position_error.png"):
        assert (tmp_path / png).stat().st_size > 1000
    assert "report:" in capsys.readouterr().out
    assert main(["compare", "--case", "spiral_thesis", "--airframe", "x500"]) == 2
