"""Closed loop through fc.lab.flight.fly_trajectory (plant + the flight controller on its task
table, reference sampled at FC_POS_RATE): take-off and hover, 1 m steps, flip, pitch through
90°, yaw through ±180°, the square mission, bumpless switching in flight, and the
pure-Python (QUADFC_NO_JIT=1) path."""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fc.control import LqrController, QuaternionController, Setpoint, switch_controller
from fc.control.lqr import torque_limits_nm
from fc.lab.analysis import (
    corner_overshoot_m,
    cross_track_m,
    metrics,
    write_report,
)
from fc.lab.flight import fly_trajectory as fly
from fc.lab.log import FlightLog
from fc.lab.trajectories import Circle, Hover, Step, make_trajectory, square_mission
from sim.quadrotor import Quadrotor

BOTH = ["quat", "lqr"]


def every_tick(t0_s: float, t1_s: float, fn, rate_hz: int = 1000) -> dict:
    """Events calling ``fn(sim)`` before each base tick in [t0, t1] (the flight log is
    100 Hz; this sees the state at the base rate)."""
    k0, k1 = round(t0_s * rate_hz), round(t1_s * rate_hz)
    return {k / rate_hz: fn for k in range(k0, k1 + 1)}


def tilt_deg(state) -> float:
    q = state[6:10]
    return math.degrees(math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)))))


@pytest.mark.parametrize("name", ["thesis", "x500"])
@pytest.mark.parametrize("ctrl", BOTH)
def test_take_off_and_hover_within_5_cm(request, name, ctrl):
    af = request.getfixturevalue(name)
    log = fly(af, ctrl, Hover(altitude_m=2.0, duration_s=10.0))
    assert log.state[0, 2] == 0.0  # started on the ground
    last = log.t_s >= 8.0
    err = np.linalg.norm(log.state[last, 0:3] - (0.0, 0.0, -2.0), axis=1)
    assert err.max() < 0.05
    assert not metrics(log)["crashed"]


# (airframe, controller, axis) -> (max overshoot [m], max settling time [s], 5 % band)
STEP_BOUNDS = {
    ("x500", "quat", 0): (0.05, 2.5),
    ("x500", "quat", 2): (0.05, 2.5),
    ("x500", "lqr", 0): (0.05, 2.5),
    ("x500", "lqr", 2): (0.05, 2.5),
    ("thesis", "lqr", 0): (0.05, 9.0),  # its weights respect ~1.4 N m of torque: slow
    ("thesis", "lqr", 2): (0.05, 3.0),
    ("thesis", "quat", 2): (0.40, 4.0),  # Table 1: zeta = 2/(2 sqrt(10)) = 0.32
}


@pytest.mark.parametrize("key", list(STEP_BOUNDS), ids=lambda k: "-".join(map(str, k)))
def test_holds_a_1_m_step(request, key):
    name, ctrl, axis = key
    af = request.getfixturevalue(name)
    log = fly(af, ctrl, Step(1.0, axis=axis, t_step_s=1.0, duration_s=11.0))
    m = metrics(log)
    over, settle = STEP_BOUNDS[key]
    assert not m["crashed"]
    assert m["overshoot_m"] <= over
    assert m["settling_s"] <= settle
    assert np.abs(log.state[-1, 0:3] - log.sp_pos_ned_m[-1]).max() < 0.02


def test_thesis_vertical_step_overshoot_is_table1_closed_form(thesis):
    """K_p = 10, K_d = 2, m = 1: overshoot exp(−πζ/√(1−ζ²)) with ζ = 0.316."""
    m = metrics(fly(thesis, "quat", Step(1.0, axis=2, duration_s=8.0)))
    zeta = 2.0 / (2.0 * math.sqrt(10.0))
    assert m["overshoot_m"] == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)),
                                             abs=0.03)  # fmt: skip


def test_thesis_table1_gains_exceed_the_rotors_on_a_horizontal_step(thesis):
    """Characterisation: Table 1's K_p,rot = 30 N m/rad on I = 0.2 kg m² asks for an order of
    magnitude more torque than the thesis rotors give at hover (the thesis simulated
    unlimited actuators); the mixer saturates and the 1 m step is not held."""
    log = fly(thesis, "quat", Step(1.0, axis=0, duration_s=8.0))
    authority = thesis.mass_kg * thesis.gravity_m_s2 * thesis.arm_length_m * math.sqrt(0.5)
    assert np.abs(log.torque_cmd_frd_nm[:, 1]).max() > 5 * authority
    m = metrics(log)
    assert m["saturated_s"] > 1.0
    assert m["crashed"] or m["overshoot_m"] > 1.0


def test_quaternion_flies_the_flip(x500):
    traj = make_trajectory("flip", mass_kg=x500.mass_kg, gravity_m_s2=x500.gravity_m_s2)
    tilts = []
    probe = every_tick(traj.t0, traj.t0 + traj.T, lambda sim: tilts.append(tilt_deg(sim.state)))
    log = fly(x500, "quat", traj, events=probe)
    m = metrics(log)
    # went over: upside down at the base rate (the 100 Hz log can miss the top by ~6°)
    assert not m["crashed"] and max(tilts) > 179.0
    during = (log.t_s >= traj.t0) & (log.t_s <= traj.t0 + traj.T)
    q, qt = log.state[during, 6:10], log.q_target[during]
    err = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q * qt, axis=1)), 0, 1)))
    assert err.max() < 30.0
    roll_rate = log.state[during, 10]
    assert np.trapezoid(roll_rate, log.t_s[during]) == pytest.approx(2 * math.pi, abs=0.5)
    assert np.linalg.norm(log.state[-1, 0:3] - traj.start) < 0.1  # recovered
    assert not log.singular.any()


def test_pitch_through_90(x500):
    traj = make_trajectory("pitch90", mass_kg=x500.mass_kg, gravity_m_s2=x500.gravity_m_s2)
    lq = fly(x500, "quat", traj)
    mq = metrics(lq)
    assert not mq["crashed"] and mq["max_att_err_deg"] < 60.0
    assert np.linalg.norm(lq.state[-1, 0:3] - traj.start) < 0.1
    ll = fly(x500, "lqr", traj, stop_on_crash=True)
    ml = metrics(ll)
    assert ll.singular.any() and ml["singular_s"] > 0.0  # detected and reported ...
    assert np.all(np.isfinite(ll.torque_cmd_frd_nm))  # ... with finite, bounded torque
    assert np.all(np.abs(ll.torque_cmd_frd_nm) <= torque_limits_nm(x500) + 1e-9)
    # with the singular band clamped, wrapped errors and the tilt limit, the Euler law gets
    # through too, but loses more height and saturates longer than the quaternion law
    assert not ml["crashed"]
    assert ml["max_pos_err_m"] > mq["max_pos_err_m"] and ml["saturated_s"] > mq["saturated_s"]


@pytest.mark.parametrize("ctrl", BOTH)
def test_yaw_through_180_takes_the_short_way(x500, ctrl):
    traj = make_trajectory("yaw180")
    log = fly(x500, ctrl, traj)
    rate = log.state[:, 12]
    peak = np.nanmax(np.abs(log.sp_yaw_rad[1:] - log.sp_yaw_rad[:-1]))  # wraps once (2π)
    assert peak > 6.0
    sweep_peak = math.radians(120.0) * 1.875 / traj.T
    assert np.abs(rate).max() < 1.3 * sweep_peak  # no 360° unwinding at the wrap
    q = log.state[-1, 6:10]
    yaw = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    assert abs((yaw - math.radians(240.0) + math.pi) % (2 * math.pi) - math.pi) < math.radians(2)


@pytest.mark.parametrize("ctrl", BOTH)
def test_square_mission_on_x500(x500, ctrl):
    """20 m square at 10 m, 5 m/s, 2 m acceptance: cross-track RMS <= 0.2 m (to the legs'
    polyline, corner cuts included), corner overshoot <= 0.1 m, last waypoint <= 23.6 s."""
    path = square_mission(side_m=20.0, altitude_m=10.0, cruise_m_s=5.0, acceptance_m=2.0)
    log = fly(x500, ctrl, path, path.duration_s + 3.0)  # sampled at FC_POS_RATE, 100 Hz
    p = log.state[:, 0:3]
    ct = cross_track_m(p, path.waypoints)
    assert math.sqrt(np.mean(ct**2)) <= 0.2
    assert np.nanmax(corner_overshoot_m(p, path.waypoints, 2.0)) <= 0.1
    d = np.linalg.norm(p - path.waypoints[-1], axis=1)
    late = log.t_s > 0.5 * path.duration_s
    t_reach = log.t_s[np.nonzero(late & (d <= 2.0))[0][0]]  # inside the acceptance radius
    t_stop = log.t_s[np.nonzero(late & (d <= 0.1))[0][0]]  # and actually there
    assert t_reach <= 23.6 and t_stop <= 23.6


def _fresh_first_output(cls, airframe, old_yaw_hold, x_switch, sp, x_first):
    """What a new instance of ``cls`` emits first when started at ``x_switch`` with the held
    heading carried over and one position update on ``sp``, then run at ``x_first``."""
    ref = cls(airframe)
    ref.reset(x_switch)
    if not math.isnan(old_yaw_hold):
        ref.yaw_hold_rad = old_yaw_hold
    ref.update_position(x_switch, sp)
    out = ref.update_attitude(x_first)
    return out.thrust_n, out.torque_frd_nm.copy()


def test_switch_controller_discards_a_stale_target(x500):
    """Unit level: a law used before somewhere else (target 40 m away, heading 1 rad off)
    gives, after switch_controller, exactly a fresh instance's first output; used as it
    is (no hand-over) it would kick the torque."""
    quad = Quadrotor(x500)
    circle = Circle(radius_m=3.0, speed_m_s=3.0, center_ned_m=(0, 0, -5), duration_s=12.0)
    sp = circle.sample(5.0)
    x = quad.hover_state(sp.pos_ned_m)
    x[3:6] = sp.vel_ned_m_s
    old = QuaternionController(x500)
    old.reset(x)
    old.update_position(x, sp)
    stale = LqrController(x500)
    far = quad.hover_state((30.0, -20.0, -40.0))
    stale.update_position(far, Setpoint.position((30.0, -20.0, -40.0), yaw_rad=1.0))
    naive = copy.deepcopy(stale).update_attitude(x)
    old_out = old.update_attitude(x)
    old_thrust = old_out.thrust_n
    new = switch_controller(old, stale, x, sp).update_attitude(x)
    thrust, torque = _fresh_first_output(LqrController, x500, old.yaw_hold_rad, x, sp, x)
    np.testing.assert_array_equal(new.torque_frd_nm, torque)
    assert new.thrust_n == thrust
    assert np.abs(naive.torque_frd_nm - torque).max() > 0.5
    assert abs(new.thrust_n - old_thrust) < 0.05 * x500.mass_kg * 9.81


def test_switching_in_flight_is_bumpless(x500):
    """In flight, through the flight controller: CTRL_TYPE set at 1 s (quat -> lqr, first
    use), 3 s (-> quat, kept since 1 s), 5 s (-> lqr again: the instance the FC kept holds
    its target from 3 s, elsewhere on the circle) and 9 s (-> quat). Each new law's first
    output in the loop is exactly a fresh instance's at that state; a kept instance's
    stale target, used as it was, would have kicked the torque; the thrust does not jump."""
    circle = Circle(radius_m=3.0, speed_m_s=3.0, center_ned_m=(0, 0, -5), duration_s=12.0)
    classes = {0: QuaternionController, 1: LqrController}
    seen: dict[float, dict] = {}
    kept = {}  # the flight controller's instances, as the loop used them

    def switch_at(t, index):
        def event(sim):
            fc = sim.fc
            kept[fc.controller.name] = fc.controller
            new_name = "lqr" if index == 1 else "quat"
            naive = copy.deepcopy(kept[new_name]) if new_name in kept else None
            seen[t] = dict(index=index, x=fc.est.copy(), sp=copy.deepcopy(fc.setpoint),
                           yaw_hold=fc.controller.yaw_hold_rad, naive=naive,
                           old=(fc.output.thrust_n, fc.output.torque_frd_nm.copy()))
            fc.params.set("CTRL_TYPE", index)

        def first(sim):  # after the tick at t: its attitude task ran the new law
            fc = sim.fc
            rec = seen[t]
            rec.update(name=fc.controller.name, x1=fc.est.copy(),
                       new=(fc.output.thrust_n, fc.output.torque_frd_nm.copy()))
            if rec["naive"] is not None:
                rec["naive"] = rec["naive"].update_attitude(fc.est).torque_frd_nm.copy()

        return {t: event, t + 0.0005: first}

    events = {}
    for t, index in ((1.0, 1), (3.0, 0), (5.0, 1), (9.0, 0)):
        events.update(switch_at(t, index))
    log = fly(x500, "quat", circle, events=events)
    assert [seen[t]["name"] for t in (1.0, 3.0, 5.0, 9.0)] == ["lqr", "quat", "lqr", "quat"]
    assert [m[2] for m in log.meta["statustext"] if m[2].startswith("Controller")] == [
        "Controller: lqr", "Controller: quat", "Controller: lqr", "Controller: quat"]
    for t, rec in seen.items():
        # the new law's first output is exactly its own law's, fresh at that state
        thrust, torque = _fresh_first_output(classes[rec["index"]], x500, rec["yaw_hold"],
                                             rec["x"], rec["sp"], rec["x1"])
        np.testing.assert_array_equal(rec["new"][1], torque, err_msg=f"switch at {t} s")
        assert rec["new"][0] == thrust
        # both laws ask about the same on the circle: no jump beyond their difference
        assert abs(rec["new"][0] - rec["old"][0]) < 0.05 * x500.mass_kg * 9.81
        if rec["naive"] is not None:  # an instance the FC kept from before (3, 5, 9 s):
            # used without the hand-over, the target it held would kick the torque
            assert np.abs(rec["naive"] - rec["new"][1]).max() > 0.5, f"switch at {t} s"
    assert all(seen[t]["naive"] is not None for t in (3.0, 5.0, 9.0))
    around = (log.t_s > 0.8) & (log.t_s < 9.5)
    assert np.abs(np.diff(log.thrust_cmd_n[around])).max() < 1.0
    err = np.linalg.norm(log.state[:, 0:3] - log.sp_pos_ned_m, axis=1)
    assert err[log.t_s > 3.0].max() < 0.1


def test_flight_log_round_trip_and_report(tmp_path, x500):
    logs = {c: fly(x500, c, Step(1.0, axis=0, duration_s=4.0)) for c in BOTH}
    path = logs["quat"].save_npz(tmp_path / "q.npz")
    back = FlightLog.load_npz(path)
    for k in FlightLog._ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(logs["quat"], k))
    assert back.meta["controller"] == "quat"
    report = write_report(logs, tmp_path / "rep", "step")
    text = report.read_text()
    assert "| rms_pos_err_m |" in text and "quat" in text and "lqr" in text
    for png in ("force.png", "torque_error.png", "track3d.png", "views.png", "quaternion.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 1000


_NO_JIT_SCRIPT = r"""
import json, numpy as np
from sim._jit import JIT_ENABLED
from sim.airframe import load_airframe
from sim.quadrotor import Quadrotor
from fc.control import make_controller, Setpoint
from fc.mixer import Mixer
from fc.lab.flight import fly_trajectory
af = load_airframe("x500")
x = Quadrotor(af).hover_state((0.2, -0.1, -5.0))
x[10:13] = (0.3, -0.2, 0.1)
out = {"jit": JIT_ENABLED}
for name in ("quat", "lqr"):
    c = make_controller(name, af)
    o = c.update(x, Setpoint.position((1.0, 0.5, -4.0), (0.5, 0, 0), (0.1, 0, 0), yaw_rad=0.4))
    m = Mixer(af).mix(o.thrust_n, o.torque_frd_nm)
    out[name] = [o.thrust_n, *o.torque_frd_nm.tolist(), *m.rotor_cmd_rad_s.tolist()]
log = fly_trajectory(af, "quat", "step", 0.2)
out["fly"] = [*log.state[-1].tolist(), log.thrust_cmd_n[-1], *log.torque_cmd_frd_nm[-1].tolist(),
              *log.rotor_cmd_rad_s[-1].tolist()]
print(json.dumps(out))
"""


def test_pure_python_path_gives_the_same_numbers():
    root = Path(__file__).resolve().parents[2]
    runs = {}
    for flag in ("0", "1"):
        env = dict(os.environ, QUADFC_NO_JIT=flag, PYTHONPATH=str(root))
        res = subprocess.run([sys.executable, "-c", _NO_JIT_SCRIPT], env=env, cwd=root,
                             capture_output=True, text=True, timeout=240)  # fmt: skip
        assert res.returncode == 0, res.stderr[-2000:]
        runs[flag] = json.loads(res.stdout.strip().splitlines()[-1])
    assert runs["0"]["jit"] is True and runs["1"]["jit"] is False
    for key in ("quat", "lqr", "fly"):
        np.testing.assert_allclose(runs["1"][key], runs["0"][key], rtol=1e-9, atol=1e-9)
