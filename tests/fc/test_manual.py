"""Manual control: PX4's stick shaping (closed forms) and Position / Altitude mode flown by
sticks through the full task table, in simulated time, with both controllers.

The FC's wall clock is tied to simulated time, so the stick timeout (COM_RC_LOSS_T) is in
simulated seconds; sticks are re-sent every simulated 0.1 s as a joystick would.
"""

import math

import numpy as np
import pytest

from fc import manual, modes
from fc.control.setpoint import Setpoint
from fc.manual import Sticks
from fc.modes import Result
from fc.runner import Simulation

CONTROLLERS = ["quat", "lqr"]


# -- PX4's closed forms (src/lib/mathlib/math/Functions.hpp) ----------------------------
def px4_expo(v, e):
    x = min(max(v, -1.0), 1.0)
    e = min(max(e, 0.0), 1.0)
    return (1 - e) * x + e * x * x * x


def px4_deadzone(v, dz):
    x = min(max(v, -1.0), 1.0)
    dz = min(max(dz, 0.0), 0.99)
    out = (x - math.copysign(1.0, x) * dz) / (1 - dz)
    return out * (abs(x) > dz)


@pytest.mark.parametrize("e", [0.0, 0.3, 0.6, 1.0])
@pytest.mark.parametrize("dz", [0.0, 0.1, 0.5])
def test_stick_shaping_is_pxfours_expo_of_the_deadzone(e, dz):
    for v in np.linspace(-1.2, 1.2, 241):
        assert manual.expo_deadzone(v, e, dz) == pytest.approx(px4_expo(px4_deadzone(v, dz), e),
                                                              abs=1e-12)
    # the properties the closed forms promise: 0 inside the deadzone, +-1 at full stick,
    # odd, monotonic
    assert manual.expo_deadzone(dz * 0.999, e, dz) == 0.0
    assert manual.expo_deadzone(1.0, e, dz) == pytest.approx(1.0)
    assert manual.expo_deadzone(-1.0, e, dz) == pytest.approx(-1.0)
    ys = [manual.expo_deadzone(v, e, dz) for v in np.linspace(-1, 1, 201)]
    assert all(b >= a - 1e-15 for a, b in zip(ys, ys[1:], strict=False))


def test_mavlink_fields_map_to_sticks_and_invalid_axes_read_centred():
    s = Sticks.from_mavlink(1000, -500, 250, 32767, 5)
    assert (s.x, s.y, s.z, s.r, s.buttons) == (1.0, -0.5, 0.25, 0.0, 5)
    s = Sticks.from_mavlink(-32768, 32767, 32767, 2000)
    assert (s.x, s.y, s.z, s.r) == (-1.0, 0.0, 0.5, 1.0)


# -- flights ------------------------------------------------------------------------------
def make_sim(controller):
    holder = {}
    sim = Simulation("x500", controller, wall_clock=lambda: holder["sim"].time_s)
    holder["sim"] = sim
    sim.run(0.1)
    return sim


def fly(sim, sticks: Sticks, duration_s: float) -> None:
    """Hold the sticks for ``duration_s``, re-sent every 0.1 s (simulated)."""
    for _ in range(int(round(duration_s / 0.1))):
        sim.fc.set_manual_control(sticks)
        sim.run(0.1)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_position_mode_takeoff_box_and_land_by_sticks(controller):
    sim = make_sim(controller)
    fc = sim.fc
    p = fc.params
    assert fc.cmd_set_mode(*modes.POSITION)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    fly(sim, Sticks(), 1.0)
    assert fc.landed and fc.pos_ned_m[2] == 0.0  # centred throttle: stays on the ground
    # full throttle: climb at MPC_Z_VEL_MAX_UP (reached after v / MPC_ACC_UP_MAX)
    fly(sim, Sticks(z=1.0), 3.0)
    assert not fc.landed
    assert -fc.vel_ned_m_s[2] == pytest.approx(p["MPC_Z_VEL_MAX_UP"], abs=0.3)
    fly(sim, Sticks(), 3.0)  # centred: the altitude is held
    alt = -fc.pos_ned_m[2]
    # 3 s of full stick, the setpoint slewed up at MPC_ACC_UP_MAX and down at
    # MPC_ACC_DOWN_MAX on release: v T - v^2 / (2 a_up) + v^2 / (2 a_dn)
    v = p["MPC_Z_VEL_MAX_UP"]
    climb = v * 3.0 - v * v / (2 * p["MPC_ACC_UP_MAX"]) + v * v / (2 * p["MPC_ACC_DOWN_MAX"])
    assert alt == pytest.approx(climb, abs=0.6)
    fly(sim, Sticks(), 2.0)
    assert -fc.pos_ned_m[2] == pytest.approx(alt, abs=0.3)
    # half forward stick: MPC_VEL_MANUAL * expo(deadzone(0.5)) north (heading 0)
    x = 0.5
    v_fwd = p["MPC_VEL_MANUAL"] * manual.expo_deadzone(x, p["MPC_XY_MAN_EXPO"], p["MPC_HOLD_DZ"])
    corners = []
    for sticks, direction in ((Sticks(x=x), (1, 0)), (Sticks(y=x), (0, 1)),
                              (Sticks(x=-x), (-1, 0)), (Sticks(y=-x), (0, -1))):
        fly(sim, sticks, 4.0)
        along = float(np.dot(fc.vel_ned_m_s[:2], direction))
        across = direction[0] * fc.vel_ned_m_s[1] - direction[1] * fc.vel_ned_m_s[0]
        assert along == pytest.approx(v_fwd, abs=0.25), sticks
        assert abs(across) < 0.25, sticks
        fly(sim, Sticks(), 4.0)  # released: brakes and holds
        assert np.linalg.norm(fc.vel_ned_m_s[:2]) < 0.1
        corners.append(fc.pos_ned_m[:2].copy())
    # each leg: 4 s of stick at v_fwd plus the slew in and out (v / MPC_ACC_HOR each way,
    # half of it travelled): v (4 + v/a) - v^2/(2a) ... within 15 %
    a = p["MPC_ACC_HOR"]
    leg = v_fwd * 4.0 + v_fwd * v_fwd / (2 * a)
    sides = [np.linalg.norm(b - c) for b, c in zip(corners, corners[1:] + corners[:1],
                                                    strict=True)]
    for d in sides[:3]:
        assert d == pytest.approx(leg, rel=0.15)
    assert np.linalg.norm(corners[-1]) < 0.15 * leg  # the box closes
    # yaw stick: full right turns at MPC_MAN_Y_MAX (once the yaw loop caught up) ...
    fly(sim, Sticks(r=1.0), 1.0)
    assert fc.rate_frd_rad_s[2] == pytest.approx(math.radians(p["MPC_MAN_Y_MAX"]), rel=0.1)
    # ... and the heading is held where the stick is released
    fly(sim, Sticks(), 2.0)
    yaw_held = float(fc.euler_rad[2])
    fly(sim, Sticks(), 2.0)
    assert abs(float(fc.euler_rad[2]) - yaw_held) < math.radians(1.0)
    assert abs(fc.rate_frd_rad_s[2]) < math.radians(1.0)
    # throttle down: descend and land; auto-disarm after COM_DISARM_LAND
    fly(sim, Sticks(z=0.0), alt / p["MPC_Z_VEL_MAX_DN"] + 4.0)
    assert fc.landed
    fly(sim, Sticks(z=0.0), p["COM_DISARM_LAND"] + 0.5)
    assert not fc.armed


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_altitude_mode_tilts_by_stick_and_holds_altitude(controller):
    sim = make_sim(controller)
    fc = sim.fc
    p = fc.params
    assert fc.cmd_set_mode(*modes.ALTITUDE)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    fly(sim, Sticks(z=1.0), 2.0)
    fly(sim, Sticks(), 3.0)
    alt = -fc.pos_ned_m[2]
    # full right stick: the tilt MPC_MAN_TILT_MAX, flown as g tan(tilt) east
    v0 = fc.vel_ned_m_s[1]
    fly(sim, Sticks(y=1.0), 1.0)
    acc = (fc.vel_ned_m_s[1] - v0) / 1.0
    g = fc.airframe.gravity_m_s2
    assert acc == pytest.approx(g * math.tan(math.radians(p["MPC_MAN_TILT_MAX"])), rel=0.35)
    roll = float(fc.euler_rad[0])
    assert roll == pytest.approx(math.radians(p["MPC_MAN_TILT_MAX"]), abs=math.radians(8))
    assert -fc.pos_ned_m[2] == pytest.approx(alt, abs=1.0)  # climb rate 0: altitude held


def test_sticks_time_out_to_centred_and_com_rc_in_mode_4_ignores_them():
    sim = make_sim("quat")
    fc = sim.fc
    fc.set_manual_control(Sticks(x=1.0))
    assert fc.current_sticks().x == 1.0
    sim.run(fc.params["COM_RC_LOSS_T"] + 0.05)
    assert fc.current_sticks() == Sticks()
    fc.params.set("COM_RC_IN_MODE", 4)
    fc.set_manual_control(Sticks(x=1.0))
    assert fc.current_sticks() == Sticks()


def test_arming_in_position_or_altitude_needs_the_throttle_not_above_centre():
    sim = make_sim("quat")
    fc = sim.fc
    for mode in (modes.POSITION, modes.ALTITUDE):
        assert fc.cmd_set_mode(*mode)[0] == Result.ACCEPTED
        # PX4 commander: throttle 2 z - 1 > 0.2 refuses; z = 0.6 is the edge
        fc.set_manual_control(Sticks(z=0.61))
        result, why = fc.cmd_arm(True)
        assert result == Result.DENIED and "throttle above center" in why
        assert not fc.armed
        fc.set_manual_control(Sticks(z=0.59))
        assert fc.cmd_arm(True)[0] == Result.ACCEPTED
        assert fc.cmd_arm(False)[0] == Result.ACCEPTED
    # a throttle stuck high does not matter in an auto mode
    assert fc.cmd_set_mode(*modes.HOLD)[0] == Result.ACCEPTED
    fc.set_manual_control(Sticks(z=1.0))
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED


def _airborne_in_position(controller="quat"):
    sim = make_sim(controller)
    fc = sim.fc
    assert fc.cmd_set_mode(*modes.POSITION)[0] == Result.ACCEPTED
    fly(sim, Sticks(), 0.2)
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    fly(sim, Sticks(z=1.0), 2.0)
    fly(sim, Sticks(), 1.0)
    assert not fc.landed
    return sim, fc


def test_manual_control_loss_in_air_returns_after_com_rc_loss_t_and_clears_when_back():
    sim, fc = _airborne_in_position()
    fc.set_manual_control(Sticks())  # the last sticks
    t_last = sim.time_s
    loss_t = fc.params["COM_RC_LOSS_T"]
    # no sticks: the failsafe within a navigation tick after the timeout
    sim.run(until=lambda: fc.px4_mode != modes.POSITION or sim.time_s - t_last > 2.0)
    assert fc.px4_mode == modes.RTL  # NAV_RCL_ACT 2 (PX4's default): Return
    assert fc.failsafe is modes.Failsafe.MANUAL_LOSS
    nav_period_s = 1.0 / fc.params["FC_NAV_RATE"]
    assert loss_t < sim.time_s - t_last <= loss_t + nav_period_s + 2.0 / sim.base_rate_hz
    fc.set_manual_control(Sticks())
    assert fc.failsafe is None
    assert fc.px4_mode == modes.RTL  # regaining the sticks does not change the mode


@pytest.mark.parametrize(("act", "mode"), [(1, modes.HOLD), (3, modes.LAND), (7, modes.HOLD)])
def test_nav_rcl_act_selects_the_loss_action(act, mode):
    sim, fc = _airborne_in_position()
    fc.params.set("NAV_RCL_ACT", act)
    sim.run(fc.params["COM_RC_LOSS_T"] + 0.1)
    assert fc.px4_mode == mode
    # 7 "Hold mode (no failsafe)": a plain mode change, no failsafe state
    assert fc.failsafe is (None if act == 7 else modes.Failsafe.MANUAL_LOSS)


def test_no_sticks_ever_means_no_manual_control_loss():
    sim = make_sim("quat")
    fc = sim.fc
    assert fc.cmd_takeoff()[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    sim.run(5.0)
    assert fc.px4_mode == modes.HOLD and fc.failsafe is None


@pytest.mark.parametrize(("action", "mode"), [(0, modes.POSITION), (1, modes.ALTITUDE)])
def test_offboard_loss_with_live_sticks_falls_back_to_the_stick_mode(action, mode):
    """COM_OBL_RC_ACT 0/1 (Position/Altitude) run when sticks are live (PX4: with RC)."""
    sim, fc = _airborne_in_position()
    fc.params.set("COM_OBL_RC_ACT", action)
    fc.params.set("NAV_RCL_ACT", 1)
    pos = fc.pos_ned_m.copy()
    assert fc.set_position_target(Setpoint(pos_ned_m=pos, yaw_rad=0.0))[0]
    assert fc.cmd_set_mode(*modes.OFFBOARD)[0] == Result.ACCEPTED
    fly(sim, Sticks(), fc.params["COM_OF_LOSS_T"] + 0.2)  # setpoints stop, sticks go on
    assert fc.px4_mode == mode and fc.failsafe is modes.Failsafe.OFFBOARD_LOSS
    fly(sim, Sticks(), 2.0)  # the stick mode holds the altitude
    assert abs(fc.pos_ned_m[2] - pos[2]) < 0.5
