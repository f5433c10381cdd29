"""Pilot sticks (MAVLink MANUAL_CONTROL as PX4's virtual RC) -> setpoints of the manual modes.

Stick conventions (PX4 ``manual_control_setpoint``, MAVLink MANUAL_CONTROL / 1000):
``x`` pitch stick, +1 forward; ``y`` roll stick, +1 right; ``z`` throttle 0..1 (0.5
centre); ``r`` yaw stick, +1 clockwise (yaw right). Mapping, as PX4's flight tasks:

- every stick goes through ``expo_deadzone`` (PX4 src/lib/mathlib/math/Functions.hpp,
  ``math::expo_deadzone``) with MPC_HOLD_DZ and the axis' expo (MPC_XY_MAN_EXPO,
  MPC_Z_MAN_EXPO, MPC_YAW_EXPO); the throttle first as ``2 z - 1`` in [-1, 1];
- Position (FlightTaskManualPosition, MPC_POS_MODE 0 "direct velocity"): pitch/roll ->
  horizontal velocity up to MPC_VEL_MANUAL in the heading frame; throttle -> climb rate
  up to MPC_Z_VEL_MAX_UP / descent up to MPC_Z_VEL_MAX_DN; yaw -> yaw rate up to
  MPC_MAN_Y_MAX. A centred axis locks position (at the stopping point), altitude or
  heading. The velocity setpoint is slewed at MPC_ACC_HOR / MPC_ACC_UP_MAX /
  MPC_ACC_DOWN_MAX (PX4's default MPC_POS_MODE 4 shapes by jerk as well; not here).
- Altitude (FlightTaskManualAltitude + StickTiltXY): pitch/roll -> a tilt up to
  MPC_MAN_TILT_MAX, flown as the horizontal acceleration ``g tan(tilt)`` it makes (open
  loop: the vehicle drifts with the wind, as PX4's altitude mode); vertical and yaw as
  Position.
- Stabilized, and Manual (a multicopter's MANUAL is Stabilized in PX4: commander's
  control-mode table enables attitude control for rotary wings), PX4 mc_att_control
  ``generate_attitude_setpoint``: roll/pitch sticks -> the tilt vector
  ``(y, -x) MPC_MAN_TILT_MAX`` (norm limited to it, no deadzone or expo), an axis-angle
  rotation composed after the yaw setpoint; yaw stick -> yaw rate up to MPC_MAN_Y_MAX
  (expo_deadzone with MPC_YAW_EXPO, heading locked where it is released); throttle ->
  collective thrust directly by ``throttle_curve`` (MPC_THR_CURVE, MPC_MANTHR_MIN,
  MPC_THR_HOVER, MPC_THR_MAX).
- Acro, PX4 mc_rate_control: sticks -> body rates ``superexpo(y)`` MC_ACRO_R_MAX,
  ``superexpo(-x)`` MC_ACRO_P_MAX, ``superexpo(r)`` MC_ACRO_Y_MAX (MC_ACRO_EXPO /
  MC_ACRO_SUPEXPO, yaw MC_ACRO_EXPO_Y / MC_ACRO_SUPEXPOY; no deadzone); throttle -> thrust
  ``z`` of the maximum, linear.

Normalised thrust 0..1 is of the airframe's maximum thrust (the flight controller's
``thrust_from_normalized``, linear in thrust, as SET_ATTITUDE_TARGET's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.quat import from_axis_angle, multiply


def constrain(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


def expo(v: float, e: float) -> float:
    """PX4 math::expo: (1 - e) v + e v^3, v in [-1, 1], e in [0, 1]."""
    v = constrain(v, -1.0, 1.0)
    e = constrain(e, 0.0, 1.0)
    return (1.0 - e) * v + e * v * v * v


def deadzone(v: float, dz: float) -> float:
    """PX4 math::deadzone: 0 inside +-dz, rescaled to reach +-1 at full stick outside."""
    v = constrain(v, -1.0, 1.0)
    dz = constrain(dz, 0.0, 0.99)
    out = (v - math.copysign(dz, v)) / (1.0 - dz)
    return out if abs(v) > dz else 0.0


def expo_deadzone(v: float, e: float, dz: float) -> float:
    """PX4 math::expo_deadzone."""
    return expo(deadzone(v, dz), e)


def superexpo(v: float, e: float, g: float) -> float:
    """PX4 math::superexpo: expo(v, e) (1 - g) / (1 - |v| g), g clamped to [0, 0.99]."""
    v = constrain(v, -1.0, 1.0)
    g = constrain(g, 0.0, 0.99)
    return expo(v, e) * (1.0 - g) / (1.0 - abs(v) * g)


def _interpolate3(x: float, ys: tuple[float, float, float]) -> float:
    """PX4 math::interpolateNXY over the breakpoints -1, 0, 1 (clamped outside)."""
    x = constrain(x, -1.0, 1.0)
    if x < 0.0:
        return ys[0] + (x + 1.0) * (ys[1] - ys[0])
    return ys[1] + x * (ys[2] - ys[1])


#: PX4 clamps the hover thrust estimate it rescales to (mc_att_control Run: 0.05 .. 0.9)
HOVER_ESTIMATE_RANGE = (0.05, 0.9)


def throttle_curve(z: float, params, landed: bool, hover_estimate01: float) -> float:
    """Stabilized-mode collective thrust 0..1 from the throttle stick ``z`` (0..1), PX4
    mc_att_control ``throttle_curve`` on the stick ``2 z - 1``.

    The bottom is MPC_MANTHR_MIN in the air and 0 on the ground (PX4 slews between the two
    at 5 %/s; here it switches). MPC_THR_CURVE 0 rescales the centre to the hover thrust
    estimate (here ``hover_estimate01``: what PX4's hover thrust estimator converges to),
    2 to MPC_THR_HOVER, 1 is linear from the bottom to MPC_THR_MAX. PX4's spool-up ramp of
    the top (COM_SPOOLUP_TIME) is not modelled.
    """
    stick = 2.0 * constrain(z, 0.0, 1.0) - 1.0
    lo = 0.0 if landed else params["MPC_MANTHR_MIN"]
    hi = params["MPC_THR_MAX"]
    curve = int(params["MPC_THR_CURVE"])
    if curve == 1:
        return lo + (stick + 1.0) * 0.5 * (hi - lo)
    mid = params["MPC_THR_HOVER"] if curve == 2 else \
        constrain(hover_estimate01, *HOVER_ESTIMATE_RANGE)
    return _interpolate3(stick, (lo, mid, hi))


def stabilized_tilt(s: Sticks, params) -> tuple[float, float]:
    """The tilt vector [rad] (about body x, about body y) the roll/pitch sticks ask for:
    ``(y, -x) MPC_MAN_TILT_MAX``, its norm limited to MPC_MAN_TILT_MAX."""
    tilt_max = math.radians(params["MPC_MAN_TILT_MAX"])
    vx, vy = s.y * tilt_max, -s.x * tilt_max
    n = math.hypot(vx, vy)
    if n > tilt_max:
        vx, vy = vx * tilt_max / n, vy * tilt_max / n
    return vx, vy


def tilt_quaternion(vx: float, vy: float, yaw_rad: float) -> np.ndarray:
    """``q_yaw(yaw) ⊗ AxisAngle(vx, vy, 0)`` as [w, x, y, z] (PX4's q_sp)."""
    a = math.hypot(vx, vy)
    tilt = from_axis_angle(np.array([vx / a, vy / a, 0.0]), a) if a >= 1e-12 else \
        np.array([1.0, 0.0, 0.0, 0.0])
    return multiply(from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw_rad), tilt)


def acro_rates_rad_s(s: Sticks, params) -> tuple[float, float, float]:
    """Acro body rates FRD [rad/s]: PX4 mc_rate_control's superexpo sticks times the
    MC_ACRO_*_MAX rates (roll stick y -> roll, pitch stick forward -> pitch down)."""
    e, g = params["MC_ACRO_EXPO"], params["MC_ACRO_SUPEXPO"]
    ey, gy = params["MC_ACRO_EXPO_Y"], params["MC_ACRO_SUPEXPOY"]
    return (superexpo(s.y, e, g) * math.radians(params["MC_ACRO_R_MAX"]),
            superexpo(-s.x, e, g) * math.radians(params["MC_ACRO_P_MAX"]),
            superexpo(s.r, ey, gy) * math.radians(params["MC_ACRO_Y_MAX"]))


def acro_thrust01(s: Sticks) -> float:
    """Acro collective thrust 0..1: the throttle stick, linear (PX4 mc_rate_control)."""
    return constrain(s.z, 0.0, 1.0)


@dataclass(frozen=True)
class Sticks:
    """One MANUAL_CONTROL, normalised: x, y, r in [-1, 1], z in [0, 1]."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.5
    r: float = 0.0
    buttons: int = 0

    @classmethod
    def from_mavlink(cls, x: int, y: int, z: int, r: int, buttons: int = 0) -> Sticks:
        """MANUAL_CONTROL fields (x, y, r in -1000..1000, z 0..1000 as MAVSDK and QGC send
        it); INT16_MAX marks an axis invalid (MAVLink): it reads as centred."""
        def axis(v: int, centre: float) -> float:
            return centre if v == 32767 else v / 1000.0
        return cls(constrain(axis(x, 0.0), -1, 1), constrain(axis(y, 0.0), -1, 1),
                   constrain(axis(z, 0.5), 0, 1), constrain(axis(r, 0.0), -1, 1),
                   int(buttons) & 0xFFFF)


@dataclass(frozen=True)
class StickDemand:
    """Sticks shaped into demands: -1..1 each after deadzone and expo."""

    forward: float
    right: float
    climb: float  # +1 full climb
    yaw: float  # +1 full yaw rate clockwise


def shape(s: Sticks, params) -> StickDemand:
    dz = params["MPC_HOLD_DZ"]
    xy_e = params["MPC_XY_MAN_EXPO"]
    fwd, right = expo_deadzone(s.x, xy_e, dz), expo_deadzone(s.y, xy_e, dz)
    n = math.hypot(fwd, right)
    if n > 1.0:  # a diagonal full stick is full speed, not sqrt(2) of it (PX4 norm limit)
        fwd, right = fwd / n, right / n
    return StickDemand(fwd, right,
                       expo_deadzone(2.0 * s.z - 1.0, params["MPC_Z_MAN_EXPO"], dz),
                       expo_deadzone(s.r, params["MPC_YAW_EXPO"], dz))


def heading_to_ned(fwd: float, right: float, yaw_rad: float) -> tuple[float, float]:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * fwd - s * right, s * fwd + c * right


def climb_rate_down_m_s(d: StickDemand, params) -> float:
    """Vertical velocity demand, NED (negative up)."""
    if d.climb >= 0.0:
        return -d.climb * params["MPC_Z_VEL_MAX_UP"]
    return -d.climb * params["MPC_Z_VEL_MAX_DN"]


def yaw_rate_rad_s(d: StickDemand, params) -> float:
    return d.yaw * math.radians(params["MPC_MAN_Y_MAX"])


def tilt_acc_ned_m_s2(d: StickDemand, params, yaw_rad: float, g_m_s2: float
                      ) -> tuple[float, float]:
    """Altitude mode: the stick's tilt (up to MPC_MAN_TILT_MAX) as horizontal acceleration."""
    tilt_max = math.radians(params["MPC_MAN_TILT_MAX"])
    n = math.hypot(d.forward, d.right)
    if n == 0.0:
        return 0.0, 0.0
    acc = g_m_s2 * math.tan(n * tilt_max)
    return heading_to_ned(d.forward / n * acc, d.right / n * acc, yaw_rad)


def slew(current: float, target: float, rate_per_s: float, dt_s: float) -> float:
    step = rate_per_s * dt_s
    return current + constrain(target - current, -step, step)
