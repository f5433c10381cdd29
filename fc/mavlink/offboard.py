"""Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET -> Setpoint.

The message's ``type_mask`` says which fields to *ignore*; every field not ignored must be
finite, else the whole setpoint is refused here and never reaches the controllers (NaN in
a used field is a client bug, not "not set"). Ignored fields become NaN, the
:class:`fc.control.setpoint.Setpoint` convention for "not set"; which combinations of set
fields make sense (xy both or neither, q with thrust ...) is the flight controller's
decision (``fc.set_position_target`` validates and gives the reason).

Supported: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED only (MAVSDK offboard uses
it with masks 0x9F8 position+yaw, 0x9C7 velocity+yaw ...); the FORCE bit (acceleration as
force) is refused. SET_ATTITUDE_TARGET with ``q`` and ``thrust`` 0..1 (mask 7: body rates
ignored), body rates optional as a feed-forward; with the attitude ignored (mask bit 7, 128:
MAVSDK's ``set_attitude_rate``) the body rates and thrust are a body-rate setpoint, flown
by the law's rate loop (PX4 mavlink_receiver publishes vehicle_rates_setpoint then; PX4
holds the current rate on an ignored axis, here all three rates are required and a
partial set is refused); ``thrust_body`` is refused.

Refusals are reported by STATUSTEXT at most once per ``REFUSAL_TEXT_PERIOD_S`` (wall): a
client streams setpoints at 20-50 Hz and would otherwise flood the ground station.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.transport import Source

M = mavlink
NAN = math.nan
REFUSAL_TEXT_PERIOD_S = 1.0

# POSITION_TARGET_TYPEMASK bits (1 = ignore the field)
_POS_BITS = (M.POSITION_TARGET_TYPEMASK_X_IGNORE, M.POSITION_TARGET_TYPEMASK_Y_IGNORE,
             M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_VEL_BITS = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE, M.POSITION_TARGET_TYPEMASK_VY_IGNORE,
             M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_ACC_BITS = (M.POSITION_TARGET_TYPEMASK_AX_IGNORE, M.POSITION_TARGET_TYPEMASK_AY_IGNORE,
             M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
_FORCE_BIT = M.POSITION_TARGET_TYPEMASK_FORCE_SET
_YAW_BIT = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
_YAW_RATE_BIT = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

# ATTITUDE_TARGET_TYPEMASK bits
_RATE_BITS = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
              M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
              M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
_THRUST_BODY_BIT = 32  # ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET (newer dialects)
_THROTTLE_BIT = M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
_ATTITUDE_BIT = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


class SetpointRefused(ValueError):
    """A message field that cannot be turned into a setpoint (the text says which)."""


def _pick(values, bits, mask: int, names: str) -> list[float]:
    """Fields whose ignore bit is clear, checked finite; NaN for ignored ones."""
    out = []
    for value, bit, name in zip(values, bits, names.split(), strict=True):
        if mask & bit:
            out.append(NAN)
        elif not math.isfinite(value):
            raise SetpointRefused(f"{name}={value} in a used field")
        else:
            out.append(float(value))
    return out


def position_target_fields(msg) -> dict:
    """SET_POSITION_TARGET_LOCAL_NED -> Setpoint keyword arguments (raises SetpointRefused)."""
    if msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
        raise SetpointRefused(f"frame {msg.coordinate_frame} unsupported (LOCAL_NED)")
    mask = int(msg.type_mask)
    if mask & _FORCE_BIT:
        raise SetpointRefused("type_mask FORCE_SET unsupported")
    return dict(
        pos_ned_m=_pick((msg.x, msg.y, msg.z), _POS_BITS, mask, "x y z"),
        vel_ned_m_s=_pick((msg.vx, msg.vy, msg.vz), _VEL_BITS, mask, "vx vy vz"),
        acc_ned_m_s2=_pick((msg.afx, msg.afy, msg.afz), _ACC_BITS, mask, "afx afy afz"),
        yaw_rad=_pick((msg.yaw,), (_YAW_BIT,), mask, "yaw")[0],
        yaw_rate_rad_s=_pick((msg.yaw_rate,), (_YAW_RATE_BIT,), mask, "yaw_rate")[0],
    )


def attitude_target_fields(msg, thrust_from_normalized) -> dict:
    """SET_ATTITUDE_TARGET -> Setpoint keyword arguments (raises SetpointRefused)."""
    mask = int(msg.type_mask)
    if mask & _THRUST_BODY_BIT:
        raise SetpointRefused("thrust_body unsupported")
    fields: dict = {}
    if mask & _ATTITUDE_BIT:
        fields["q_att"] = [NAN] * 4
    else:
        q = [float(v) for v in msg.q]
        if not all(math.isfinite(v) for v in q):
            raise SetpointRefused("q not finite")
        norm = math.sqrt(sum(v * v for v in q))
        if not 0.5 < norm < 1.5:
            raise SetpointRefused("q not a unit quaternion")
        fields["q_att"] = [v / norm for v in q]  # float32 on the wire: renormalise
    fields["rate_frd_rad_s"] = _pick(
        (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), _RATE_BITS, mask,
        "body_roll_rate body_pitch_rate body_yaw_rate")
    if mask & _THROTTLE_BIT:
        fields["thrust_n"] = NAN
    else:
        thrust = msg.thrust
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            raise SetpointRefused(f"thrust {thrust:.3g} outside 0..1")
        fields["thrust_n"] = float(thrust_from_normalized(float(thrust)))
    return fields


class OffboardHandler:
    """Turns offboard messages into ``fc.set_position_target(Setpoint)`` calls."""

    def __init__(self, ep):
        self.ep = ep
        self.fc = ep.fc
        self.accepted = 0
        self.refused = 0
        self._last_text_s = -math.inf
        try:
            from fc.control.setpoint import Setpoint  # noqa: PLC0415 - numba import cost
        except ImportError:  # pragma: no cover - before fc/control lands: plain dicts
            Setpoint = dict  # noqa: N806
        self._setpoint_cls = Setpoint

    def _for_us(self, msg) -> bool:
        ok = msg.target_system in (0, self.ep.sysid) and \
            msg.target_component in (0, self.ep.compid)
        if not ok:
            self.ep.stats.rx_ignored += 1
        return ok

    def handle_position_target(self, msg, src: Source) -> None:
        if self._for_us(msg):
            self._apply(lambda: position_target_fields(msg))

    def handle_attitude_target(self, msg, src: Source) -> None:
        if self._for_us(msg):
            self._apply(lambda: attitude_target_fields(msg, self.fc.thrust_from_normalized))

    def _apply(self, fields_fn) -> None:
        try:
            sp = self._setpoint_cls(**fields_fn())
        except ValueError as exc:  # SetpointRefused, or the Setpoint's own shape checks
            self._refuse(f"Offboard refused: {exc}")
            return
        ok, reason = self.fc.set_position_target(sp)
        if ok:
            self.accepted += 1
            self.ep.dialect.on_setpoint(sp)
        else:
            self._refuse(reason or "Offboard setpoint refused")

    def _refuse(self, text: str) -> None:
        self.refused += 1
        now = self.ep.wall_clock()
        if now - self._last_text_s >= REFUSAL_TEXT_PERIOD_S:
            self._last_text_s = now
            self.ep.statustext(M.MAV_SEVERITY_WARNING, text)
