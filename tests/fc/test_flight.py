"""The flight controller flies the plant: arming, takeoff, modes, missions, RTL, failsafes.

Everything in simulated time, through the full task table (Simulation), with either
controller. Link timeouts use the FC's wall clock, which these tests tie to simulated time.
"""

import math

import numpy as np
import pytest

from fc import modes
from fc.control.setpoint import Setpoint
from fc.mission import MissionItem
from fc.modes import Failsafe, Landed, MissionState, Result
from fc.runner import Simulation

CONTROLLERS = ["quat", "lqr"]


def make_sim(controller="quat", **kw):
    holder = {}
    sim = Simulation("x500", controller, wall_clock=lambda: holder["sim"].time_s, **kw)
    holder["sim"] = sim
    sim.run(0.1)
    return sim


def take_off(sim, alt_m=5.0):
    fc = sim.fc
    fc.params.set("MIS_TAKEOFF_ALT", alt_m)
    assert fc.cmd_takeoff(math.nan)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    sim.run(alt_m / fc.params["MPC_TKO_SPEED"] + 5.0)
    assert fc.px4_mode == modes.HOLD


def local_item(seq, cmd, x=0.0, y=0.0, z=0.0, frame=1, **params):
    return MissionItem(seq=seq, frame=frame, command=cmd, x=int(round(x * 1e4)),
                       y=int(round(y * 1e4)), z=z, **params)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_takeoff_hover_land_and_auto_disarm(controller):
    sim = make_sim(controller)
    fc = sim.fc
    take_off(sim, 5.0)
    assert fc.landed_state == Landed.IN_AIR
    assert np.linalg.norm(fc.pos_ned_m - [0, 0, -5.0]) < 0.05
    assert fc.cmd_land()[0] == Result.ACCEPTED
    sim.run(4.0)
    assert fc.landed_state == Landed.LANDING
    sim.run(6.0)
    assert fc.landed and fc.pos_ned_m[2] == 0.0
    sim.run(fc.params["COM_DISARM_LAND"] + 0.1)
    assert not fc.armed


def test_takeoff_altitude_from_command_param7_is_amsl():
    sim = make_sim()
    fc = sim.fc
    assert fc.cmd_takeoff(fc.home[2] + 7.0)[0] == Result.ACCEPTED
    fc.cmd_arm(True)
    sim.run(10.0)
    assert fc.pos_ned_m[2] == pytest.approx(-7.0, abs=0.05)


@pytest.mark.parametrize("alt", [math.inf, -math.inf, 0.0])
def test_takeoff_refuses_bad_altitudes(alt):
    sim = make_sim()
    result, reason = sim.fc.cmd_takeoff(sim.fc.home[2] + alt)
    assert result == Result.DENIED and reason
    assert sim.fc.px4_mode == modes.HOLD


def test_arming_refusals_and_preflight_auto_disarm():
    sim = make_sim()
    fc = sim.fc
    assert fc.cmd_set_mode(modes.Main.MANUAL, 0)[0] == Result.DENIED  # no RC on a SITL
    assert fc.cmd_set_mode(*modes.MISSION)[0] == Result.DENIED  # no mission
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED  # idempotent (MAVSDK retries)
    sim.run(fc.params["COM_DISARM_PRFLT"] + 0.1)
    assert not fc.armed  # armed on the ground without taking off: auto-disarm


def test_disarm_in_air_needs_force():
    sim = make_sim()
    take_off(sim, 3.0)
    assert sim.fc.cmd_arm(False)[0] == Result.DENIED
    assert sim.fc.armed
    assert sim.fc.cmd_arm(False, force=True)[0] == Result.ACCEPTED
    sim.run(1.0)
    assert sim.fc.pos_ned_m[2] > -3.0 + 1.0  # falling


def square_items(side=20.0, alt=10.0, radius=2.0):
    corners = [(side, 0), (side, side), (0, side), (0, 0)]
    return [local_item(i, 16, x, y, -alt, param2=radius) for i, (x, y) in enumerate(corners)]


def cross_track_m(p, side=20.0):
    x, y = p[0], p[1]
    d = []
    if -1 <= x <= side + 1:
        d += [abs(y), abs(y - side)]
    if -1 <= y <= side + 1:
        d += [abs(x), abs(x - side)]
    return min(d)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_square_mission_quality(controller):
    """20 m square at 10 m, 5 m/s, 2 m acceptance (ArduCopter SITL here: 0.35 m cross-track
    RMS, 0.30 m corner overshoot, 23.6 s)."""
    sim = make_sim(controller)
    fc = sim.fc
    take_off(sim, 10.0)
    fc.mission.replace(square_items())
    assert fc.cmd_mission_start()[0] == Result.ACCEPTED
    t0 = sim.time_s
    track, reached_at = [], None
    while sim.time_s - t0 < 40.0 and reached_at is None:
        sim.run(0.01)
        track.append(fc.pos_ned_m.copy())
        if fc.mission_seq_reached == 3:
            reached_at = sim.time_s - t0
    sim.run(2.0)
    assert fc.mission_state == MissionState.COMPLETE
    track = np.array(track)
    xte = np.array([cross_track_m(p) for p in track])
    overshoot = max(track[:, 0].max() - 20.0, track[:, 1].max() - 20.0,
                    -track[:, 0].min(), -track[:, 1].min())
    assert reached_at <= 23.6
    assert np.sqrt(np.mean(xte**2)) <= 0.2
    assert overshoot <= 0.1
    assert np.abs(track[:, 2] + 10.0).max() < 0.2
    events = [e for e in fc.events if e[0] == "mission_item_reached"]
    assert [e[1] for e in events] == [0, 1, 2, 3]


def test_mission_from_the_ground_with_takeoff_loiter_jump_and_land():
    sim = make_sim()
    fc = sim.fc
    items = [local_item(0, 22, z=-6.0),                                  # takeoff to 6 m
             local_item(1, 178, frame=2, param1=1, param2=3.0, param3=-1),  # 3 m/s
             local_item(2, 16, 10, 0, -6.0),
             local_item(3, 19, 10, 10, -6.0, param1=2.0),                # loiter 2 s
             local_item(4, 177, frame=2, param1=2, param2=1),            # jump to 2, once
             local_item(5, 21, 0, 0, 0.0)]                               # land at home
    fc.mission.replace(items)
    assert fc.cmd_set_mode(*modes.MISSION)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    sim.run(5.0)
    assert fc.mission_state == MissionState.ACTIVE and not fc.landed
    sim.run(80.0, until=lambda: fc.landed and fc.mission_state == MissionState.COMPLETE)
    assert fc.mission_state == MissionState.COMPLETE and fc.landed
    assert np.hypot(*fc.pos_ned_m[:2]) < 0.5
    reached = [e[1] for e in fc.events if e[0] == "mission_item_reached"]
    assert reached == [0, 1, 2, 3, 4, 2, 3, 4, 5]
    assert fc.mission.items == tuple(items)  # execution never edits the items


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_rtl_climbs_returns_and_lands_at_home(controller):
    sim = make_sim(controller)
    fc = sim.fc
    fc.params.set("RTL_RETURN_ALT", 12.0)
    take_off(sim, 5.0)
    fc.cmd_reposition(*fc.geo.to_geodetic([30.0, -20.0, -5.0])[:2], fc.home[2] + 5.0)
    sim.run(15.0)
    assert np.linalg.norm(fc.pos_ned_m - [30, -20, -5]) < 0.2
    assert fc.cmd_rtl()[0] == Result.ACCEPTED
    max_alt = 0.0
    while not fc.landed and sim.time_s < 120:
        sim.run(0.1)
        max_alt = max(max_alt, -fc.pos_ned_m[2])
    assert fc.landed
    assert max_alt == pytest.approx(12.0, abs=0.3)
    assert np.hypot(*fc.pos_ned_m[:2]) < 0.3


def offboard_position(fc, pos):
    return fc.set_position_target(Setpoint(pos_ned_m=np.array(pos, float), yaw_rad=0.0))


def test_offboard_needs_a_fresh_stream_and_flies_position_setpoints():
    sim = make_sim()
    fc = sim.fc
    take_off(sim, 4.0)
    assert fc.cmd_set_mode(*modes.OFFBOARD)[0] == Result.DENIED  # no setpoint yet
    ok, _ = offboard_position(fc, [2.0, 1.0, -4.0])
    assert ok
    assert fc.cmd_set_mode(*modes.OFFBOARD)[0] == Result.ACCEPTED
    for _ in range(100):  # 20 Hz stream for 5 s
        offboard_position(fc, [2.0, 1.0, -4.0])
        sim.run(0.05)
    assert np.linalg.norm(fc.pos_ned_m - [2, 1, -4]) < 0.1
    assert fc.px4_mode == modes.OFFBOARD


@pytest.mark.parametrize(("action", "mode"), [(0, modes.HOLD), (4, modes.LAND),
                                            (3, modes.RTL)])
def test_offboard_loss_does_com_obl_rc_act(action, mode):
    """PX4's COM_OBL_RC_ACT: 0 (Position) needs sticks, so it falls back to Hold and stays."""
    sim = make_sim()
    fc = sim.fc
    fc.params.set("COM_OBL_RC_ACT", action)
    take_off(sim, 4.0)
    offboard_position(fc, [0.0, 0.0, -4.0])
    fc.cmd_set_mode(*modes.OFFBOARD)
    sim.run(fc.params["COM_OF_LOSS_T"] + 0.1)  # stream stops
    assert fc.px4_mode == mode and fc.failsafe is Failsafe.OFFBOARD_LOSS
    if mode == modes.HOLD:
        sim.run(10.0)
        assert fc.px4_mode == modes.HOLD and not fc.landed
        assert abs(fc.pos_ned_m[2] + 4.0) < 0.2


def test_offboard_setpoint_with_nan_used_field_or_bad_combination_is_refused():
    sim = make_sim()
    ok, reason = sim.fc.set_position_target(Setpoint(pos_ned_m=np.array([1.0, math.inf, 0])))
    assert not ok and reason
    assert sim.fc.offboard_sp is None


def test_battery_low_warns_critical_returns_emergency_lands():
    """COM_LOW_BAT_ACT 3 (PX4): a warning at low, Return at critical, Land at emergency."""
    sim = make_sim()
    fc = sim.fc
    fc.params.set("SIM_BAT_MIN_PCT", 0.0)  # the default 50 % floor keeps it above BAT_LOW_THR
    fc.params.set("RTL_RETURN_ALT", 6.0)
    fc.params.set("COM_LOW_BAT_ACT", 3)
    take_off(sim, 5.0)
    fc.cmd_reposition(*fc.geo.to_geodetic([40.0, 0.0, -5.0])[:2], fc.home[2] + 5.0)
    sim.run(12.0)
    sim.battery.remaining = fc.params["BAT_LOW_THR"] - 0.01
    sim.run(0.1)
    assert fc.px4_mode == modes.HOLD and fc.failsafe is Failsafe.BATTERY_LOW  # a warning only
    sim.battery.remaining = fc.params["BAT_CRIT_THR"] - 0.005
    sim.run(0.1)
    assert fc.px4_mode == modes.RTL and fc.failsafe is Failsafe.BATTERY_CRITICAL
    sim.run(5.0)
    sim.battery.remaining = fc.params["BAT_EMERGEN_THR"] - 0.01
    sim.run(0.1)
    assert fc.px4_mode == modes.LAND and fc.failsafe is Failsafe.BATTERY_EMERGENCY
    assert fc.cmd_set_mode(*modes.HOLD)[0] == Result.DENIED
    sim.run(30.0)
    assert fc.landed


def test_battery_default_action_only_warns():
    sim = make_sim()
    fc = sim.fc
    fc.params.set("SIM_BAT_MIN_PCT", 0.0)
    take_off(sim, 5.0)
    sim.battery.remaining = fc.params["BAT_EMERGEN_THR"] - 0.01
    sim.run(0.1)
    assert fc.px4_mode == modes.HOLD and fc.failsafe is Failsafe.BATTERY_EMERGENCY


def test_battery_floor_keeps_a_hovering_vehicle_from_returning():
    """SIM_BAT_MIN_PCT (default 50, as PX4 SITL): with PX4's SIM_BAT_DRAIN of 60 s the
    linear drain reaches the floor at 30 s and stays there for the rest of a 90 s hover;
    no battery failsafe. Then the physical model: 30 simulated minutes at hover power
    (to 15 % after ~17 min without a floor) end exactly at the floor."""
    sim = make_sim()
    fc = sim.fc
    assert fc.params["SIM_BAT_MIN_PCT"] == 50.0
    fc.params.set("SIM_BAT_DRAIN", 60.0)
    t_armed = sim.time_s  # take_off arms at once
    take_off(sim, 3.0)
    sim.run(28.0 - (sim.time_s - t_armed))
    assert fc.battery[2] == pytest.approx(1.0 - 28.0 / 60.0, abs=0.002)  # 2 s before the floor
    sim.run(62.0)
    assert fc.battery[2] == 0.5
    assert fc.px4_mode == modes.HOLD and fc.failsafe is None and fc.armed
    from sim.battery import Battery  # noqa: PLC0415

    battery = Battery.from_airframe(sim.airframe)
    hover_w = 4 * sim.airframe.k_drag * sim.airframe.hover_rotor_speed_rad_s ** 3
    free = Battery.from_airframe(sim.airframe)
    battery.min_remaining = 0.5
    for _ in range(30 * 60 * 10):  # 100 ms steps
        battery.update(hover_w, True, 0.1)
        free.update(hover_w, True, 0.1)
    assert free.remaining < fc.params["BAT_LOW_THR"]  # the failsafe the floor prevents
    assert battery.remaining == 0.5


@pytest.mark.parametrize(("action", "mode"), [(2, modes.HOLD), (3, modes.RTL), (5, modes.LAND)])
def test_geofence_breach_does_gf_action(action, mode):
    """GF_ACTION as PX4: 2 Hold (the default), 3 Return, 5 Land."""
    sim = make_sim()
    fc = sim.fc
    fc.params.set("GF_MAX_HOR_DIST", 15.0)
    if action != 2:
        fc.params.set("GF_ACTION", action)
    take_off(sim, 5.0)
    fc.cmd_reposition(*fc.geo.to_geodetic([30.0, 0.0, -5.0])[:2], fc.home[2] + 5.0)
    sim.run(20.0, until=lambda: fc.failsafe is Failsafe.GEOFENCE)
    assert fc.px4_mode == mode and fc.failsafe is Failsafe.GEOFENCE
    assert 15.0 < fc.pos_ned_m[0] < 19.0


def test_geofence_terminate_stops_the_motors_in_the_air():
    sim = make_sim()
    fc = sim.fc
    fc.params.set("GF_MAX_VER_DIST", 3.0)
    fc.params.set("GF_ACTION", 4)
    fc.params.set("MIS_TAKEOFF_ALT", 5.0)
    fc.cmd_takeoff(math.nan)
    fc.cmd_arm(True)
    sim.run(10.0, until=lambda: not fc.armed)
    assert not fc.armed and fc.failsafe is Failsafe.GEOFENCE and 3.0 < -fc.pos_ned_m[2] < 3.5
    assert any("termination" in e[2] for e in fc.events if e[0] == "statustext")


def test_ground_station_link_loss_is_off_by_default():
    sim = make_sim()
    fc = sim.fc
    take_off(sim, 5.0)
    fc.on_gcs_heartbeat(255, 190)
    sim.run(fc.params["COM_DL_LOSS_T"] + 0.1)
    assert fc.px4_mode == modes.HOLD and fc.failsafe is None


def test_ground_station_link_loss_returns_and_recovery_is_reported():
    sim = make_sim()
    fc = sim.fc
    fc.params.set("NAV_DLL_ACT", 2)
    take_off(sim, 5.0)
    fc.on_gcs_heartbeat(255, 190)
    sim.run(fc.params["COM_DL_LOSS_T"] + 0.1)
    assert fc.px4_mode == modes.RTL and fc.failsafe is Failsafe.LINK_LOSS
    fc.on_gcs_heartbeat(255, 190)
    assert fc.failsafe is None
    assert any("regained" in e[2] for e in fc.events if e[0] == "statustext")


def test_switching_controller_in_flight_keeps_hovering():
    sim = make_sim("quat")
    fc = sim.fc
    take_off(sim, 5.0)
    fc.params.set("CTRL_TYPE", 1)
    assert fc.controller.name == "lqr"
    worst = 0.0
    for _ in range(300):
        sim.run(0.01)
        worst = max(worst, float(np.linalg.norm(fc.pos_ned_m - [0, 0, -5.0])))
    assert worst < 0.05


def texts(fc):
    return [e[2] for e in fc.events if e[0] == "statustext"]


def test_motor_saturation_is_reported_at_onset_and_when_it_clears():
    sim = make_sim()
    fc = sim.fc
    take_off(sim, 4.0)
    climb = Setpoint(vel_ned_m_s=np.array([0.0, 0.0, -15.0]), yaw_rad=0.0)  # beyond T/W
    fc.set_position_target(climb)
    fc.cmd_set_mode(*modes.OFFBOARD)
    for _ in range(20):
        fc.set_position_target(climb)
        sim.run(0.05)
    assert "Motors saturated: thrust/torque limited" in texts(fc)
    hold = Setpoint(vel_ned_m_s=np.zeros(3), yaw_rad=0.0)
    for _ in range(60):
        fc.set_position_target(hold)
        sim.run(0.05)
    assert "Motor saturation cleared" in texts(fc)


def test_euler_lqr_singularity_is_reported_with_finite_torque():
    from sim import quat

    sim = make_sim("lqr")
    fc = sim.fc
    take_off(sim, 20.0)
    weight = fc.airframe.mass_kg * fc.airframe.gravity_m_s2
    nose_up = Setpoint(q_att=quat.from_euler(0.0, math.radians(89.9), 0.0), thrust_n=weight)
    fc.set_position_target(nose_up)
    fc.cmd_set_mode(*modes.OFFBOARD)
    torques = []
    for _ in range(40):
        fc.set_position_target(nose_up)
        sim.run(0.01)
        torques.append(fc.output.torque_frd_nm.copy())
    assert np.isfinite(torques).all()
    assert any("singular" in t.lower() for t in texts(fc)), texts(fc)


def test_mission_status_inputs_change_whenever_mission_current_would():
    """FlightController.mission_status_inputs() (what the link's 10 ms MISSION_CURRENT
    check compares before computing the fields) changes whenever the fields do: seq,
    total, mission state, mission mode, over a square mission flown to its end, a mode
    change, a new mission and a jump of the current item, sampled every 10 ms."""
    sim = make_sim("quat")
    fc = sim.fc

    def fields():
        return (fc.mission.current_seq, len(fc.mission.items), int(fc.mission_state),
                tuple(fc.px4_mode) == modes.MISSION)

    samples = [(fields(), fc.mission_status_inputs())]

    def fly(seconds):
        for _ in range(int(round(seconds / 0.01))):
            sim.run(0.01)
            samples.append((fields(), fc.mission_status_inputs()))

    take_off(sim, 10.0)
    fc.mission.replace(square_items(side=8.0))
    fly(0.1)
    assert fc.cmd_mission_start()[0] == Result.ACCEPTED
    fly(25.0)
    assert fc.mission_state == MissionState.COMPLETE
    fc.cmd_set_mode(*modes.HOLD)
    fly(0.5)
    fc.mission.replace(square_items(side=4.0)[:2])
    fly(0.1)
    fc.mission.set_current(1)
    fly(0.1)
    changes = 0
    for (f0, i0), (f1, i1) in zip(samples, samples[1:], strict=False):
        if f1 != f0:
            changes += 1
            assert i1 != i0, (f0, f1)
    assert changes >= 6  # takeoff's mode, the start, the items reached, complete, ...
