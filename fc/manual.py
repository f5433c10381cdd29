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
"""

from __future__ import annotations

import math
from dataclasses import dataclass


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
