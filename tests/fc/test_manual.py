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


# -- Stabilized, Manual, Acro: the throttle is the thrust -------------------------------
def px4_superexpo(v, e, g):
    x = min(max(v, -1.0), 1.0)
    gc = min(max(g, 0.0), 0.99)
    return px4_expo(x, e) * (1 - gc) / (1 - abs(x) * gc)


@pytest.mark.parametrize("e", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("g", [0.0, 0.7, 0.95, 1.0])
def test_superexpo_is_pxfours(e, g):
    for v in np.linspace(-1.2, 1.2, 121):
        assert manual.superexpo(v, e, g) == pytest.approx(px4_superexpo(v, e, g), abs=1e-12)
    assert manual.superexpo(1.0, e, g) == pytest.approx(1.0)  # full stick: the maximum rate


def test_throttle_curve_is_pxfours_three_point_map():
    """PX4 mc_att_control throttle_curve on the stick 2 z - 1: curve 0 through (-1, min),
    (0, hover estimate), (1, MPC_THR_MAX), linear between; 2 the same with MPC_THR_HOVER;
    1 a straight line; the bottom MPC_MANTHR_MIN in the air, 0 on the ground."""
    from fc.params import ParamStore, build_specs
    from sim.airframe import load_airframe

    p = ParamStore(build_specs(load_airframe("x500")))
    p.set("MPC_THR_MAX", 0.9)
    p.set("MPC_THR_HOVER", 0.3)
    lo, hi = p["MPC_MANTHR_MIN"], 0.9
    for z in np.linspace(0.0, 1.0, 41):
        u = 2 * z - 1
        p.set("MPC_THR_CURVE", 0)
        want = lo + (u + 1) * (0.45 - lo) if u < 0 else 0.45 + u * (hi - 0.45)
        assert manual.throttle_curve(z, p, False, 0.45) == pytest.approx(want)
        p.set("MPC_THR_CURVE", 2)
        want = lo + (u + 1) * (0.3 - lo) if u < 0 else 0.3 + u * (hi - 0.3)
        assert manual.throttle_curve(z, p, False, 0.45) == pytest.approx(want)
        assert manual.throttle_curve(z, p, True, 0.45) == pytest.approx(
            (u + 1) * 0.3 if u < 0 else 0.3 + u * (hi - 0.3))  # landed: bottom 0
        p.set("MPC_THR_CURVE", 1)
        assert manual.throttle_curve(z, p, False, 0.45) == pytest.approx(lo + z * (hi - lo))
    p.set("MPC_THR_CURVE", 0)
    assert manual.throttle_curve(0.5, p, False, 0.99) == pytest.approx(0.9)  # PX4's clamp


def stick_sim(controller, mode, z):
    sim = make_sim(controller)
    fc = sim.fc
    assert fc.cmd_set_mode(*mode)[0] == Result.DENIED  # no sticks yet: PX4 refuses
    fc.set_manual_control(Sticks(z=0.0))
    assert fc.cmd_set_mode(*mode)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    return sim, fc


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("mode", [modes.STABILIZED, modes.MANUAL])
def test_stabilized_takes_off_on_the_throttle_and_holds_the_tilt_the_stick_asks(controller,
                                                                                mode):
    sim, fc = stick_sim(controller, mode, 0.0)
    p = fc.params
    weight_n = fc.airframe.mass_kg * fc.airframe.gravity_m_s2
    fly(sim, Sticks(z=0.0), 0.5)
    assert fc.landed and not fc.controller_active  # throttle low: idle on the ground
    fly(sim, Sticks(z=0.75), 1.5)  # above the hover thrust: climbs
    assert not fc.landed and -fc.pos_ned_m[2] > 0.5
    # MPC_THR_CURVE 0: stick 0.5 (z 0.75) halfway from the hover thrust to MPC_THR_MAX
    hover01 = weight_n / fc.max_thrust_n
    assert fc.setpoint.thrust_n == pytest.approx((hover01 + 0.5 * (1 - hover01)) *
                                                 fc.max_thrust_n, rel=1e-9)
    fly(sim, Sticks(z=0.5), 1.0)
    # centred throttle is the hover thrust (the true one, where PX4's estimate converges)
    assert fc.setpoint.thrust_n == pytest.approx(weight_n, rel=1e-9)
    # thrust = weight: only the body's vertical drag c decelerates the climb,
    # v(t) = v0 exp(-c t / m)
    vz0 = fc.vel_ned_m_s[2]
    fly(sim, Sticks(z=0.5), 1.0)
    c_z = fc.airframe.drag_n_s_m[2]
    assert fc.vel_ned_m_s[2] == pytest.approx(vz0 * math.exp(-c_z / fc.airframe.mass_kg),
                                              abs=0.1)
    # half right stick: roll to half of MPC_MAN_TILT_MAX, held (open loop in position)
    fly(sim, Sticks(y=0.5, z=0.5), 1.0)
    want = 0.5 * math.radians(p["MPC_MAN_TILT_MAX"])
    rolls = []
    for _ in range(5):
        fly(sim, Sticks(y=0.5, z=0.5), 0.1)
        rolls.append(float(fc.euler_rad[0]))
    assert np.mean(rolls) == pytest.approx(want, abs=math.radians(1.5))
    assert abs(float(fc.euler_rad[1])) < math.radians(1.5)
    assert fc.vel_ned_m_s[1] > 0.5  # drifting right, as a tilted vehicle does
    # full forward pitch stick: nose down by MPC_MAN_TILT_MAX
    fly(sim, Sticks(x=1.0, z=0.5), 1.0)
    assert float(fc.euler_rad[1]) == pytest.approx(-math.radians(p["MPC_MAN_TILT_MAX"]),
                                                   abs=math.radians(2.0))
    # level again; full yaw stick turns at MPC_MAN_Y_MAX, the heading held where released
    fly(sim, Sticks(z=0.5), 1.0)
    fly(sim, Sticks(r=1.0, z=0.5), 1.0)
    assert fc.rate_frd_rad_s[2] == pytest.approx(math.radians(p["MPC_MAN_Y_MAX"]), rel=0.1)
    fly(sim, Sticks(z=0.5), 1.5)
    yaw_held = float(fc.euler_rad[2])
    fly(sim, Sticks(z=0.5), 1.0)
    assert abs(float(fc.euler_rad[2]) - yaw_held) < math.radians(1.0)


def rate_step_model(k, inertia, motor_tau_s, t_end_s, dt_s=1e-4):
    """Unit rate step through the law's rate loop behind first-order motors:
    I τ_m ω'' + I ω' + K ω = K ω_d (docs/CONTROL.md's I ω' = −K (ω − ω_d), the torque
    lagging by τ_m), integrated finely; returns ω(t) / ω_d on a dt_s grid."""
    w = wd = 0.0
    out = []
    for _ in range(int(round(t_end_s / dt_s))):
        wdd = (k * (1.0 - w) - inertia * wd) / (inertia * motor_tau_s)
        wd += wdd * dt_s
        w += wd * dt_s
        out.append(w)
    return np.array(out)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_acro_roll_stick_gives_mc_acro_r_max_with_the_laws_rate_dynamics(controller):
    """Acro: full right stick asks MC_ACRO_R_MAX; the body rate follows the law's rate loop,
    I ω' = −K (ω − ω_d) with K its own rate gain, behind the 30 ms motors (the closed form
    above), one position period late (the loop that takes the setpoint): within 8 % of the
    maximum all along, and the maximum within 3 % once settled."""
    sim, fc = stick_sim(controller, modes.ACRO, 0.0)
    p = fc.params
    p.set("MC_ACRO_R_MAX", 60.0)
    weight_n = fc.airframe.mass_kg * fc.airframe.gravity_m_s2
    hover_z = weight_n / fc.max_thrust_n
    fly(sim, Sticks(z=hover_z + 0.15), 1.2)
    assert not fc.landed
    fly(sim, Sticks(z=hover_z), 0.3)
    if controller == "quat":
        k = fc.controller.gains["kd_rot"]
    else:
        k = float(fc.controller.K[1, 9])
    inertia = fc.airframe.inertia_kg_m2[0][0]
    model = rate_step_model(k, inertia, fc.airframe.motor_time_constant_s, 0.6)
    delay_s = 1.0 / p["FC_POS_RATE"]
    w_max = math.radians(60.0)
    t0 = sim.time_s
    errs = []
    while sim.time_s - t0 < 0.6 - 1e-9:
        fc.set_manual_control(Sticks(y=1.0, z=hover_z))
        sim.run(0.01)
        t = sim.time_s - t0 - delay_s
        want = model[int(round(t / 1e-4)) - 1] if t > 1e-4 else 0.0
        errs.append(abs(float(fc.rate_frd_rad_s[0]) / w_max - want))
        assert abs(float(fc.rate_frd_rad_s[1])) < 0.08 * w_max  # no cross-coupling
    assert fc.setpoint.rate_frd_rad_s[0] == pytest.approx(w_max)
    assert max(errs) < 0.08
    assert max(errs[-10:]) < 0.03  # the last 0.1 s: at MC_ACRO_R_MAX
    assert fc.setpoint.thrust_n == pytest.approx(hover_z * fc.max_thrust_n)  # z, linear


def test_stick_thrust_modes_arm_only_with_the_throttle_low_and_need_sticks():
    sim = make_sim("quat")
    fc = sim.fc
    fc.set_manual_control(Sticks(z=0.2))
    for mode in (modes.STABILIZED, modes.ACRO, modes.MANUAL):
        assert fc.cmd_set_mode(*mode)[0] == Result.ACCEPTED
        # PX4: the throttle must be low, stick 2 z - 1 < -0.8 (z < 0.1)
        fc.set_manual_control(Sticks(z=0.11))
        result, why = fc.cmd_arm(True)
        assert result == Result.DENIED and "high throttle" in why
        fc.set_manual_control(Sticks(z=0.09))
        assert fc.cmd_arm(True)[0] == Result.ACCEPTED
        assert fc.cmd_arm(False)[0] == Result.ACCEPTED
    sim.run(fc.params["COM_RC_LOSS_T"] + 0.1)  # sticks gone
    result, why = fc.cmd_arm(True)
    assert result == Result.DENIED and "manual control" in why


def test_com_rcl_except_ignores_manual_control_loss_in_the_modes_it_names():
    sim, fc = _airborne_in_position()
    fc.params.set("COM_RCL_EXCEPT", 2)  # bit 1: auto modes (Hold ...)
    assert fc.cmd_set_mode(*modes.HOLD)[0] == Result.ACCEPTED
    sim.run(fc.params["COM_RC_LOSS_T"] + 0.5)
    assert fc.px4_mode == modes.HOLD and fc.failsafe is None
    fc.params.set("COM_RCL_EXCEPT", 1)  # Mission only: Hold is no longer exempt
    sim.run(0.1)
    assert fc.px4_mode == modes.RTL and fc.failsafe is modes.Failsafe.MANUAL_LOSS


def test_offboard_loss_with_live_sticks_and_com_obl_rc_act_2_flies_stabilized():
    sim, fc = _airborne_in_position()
    fc.params.set("COM_OBL_RC_ACT", 2)
    assert fc.set_position_target(Setpoint(pos_ned_m=fc.pos_ned_m.copy(), yaw_rad=0.0))[0]
    assert fc.cmd_set_mode(*modes.OFFBOARD)[0] == Result.ACCEPTED
    fly(sim, Sticks(), fc.params["COM_OF_LOSS_T"] + 0.2)
    assert fc.px4_mode == modes.STABILIZED and fc.failsafe is modes.Failsafe.OFFBOARD_LOSS
    assert fc.setpoint.is_attitude
