"""PX4 flight modes as a ground station sees them (HEARTBEAT.custom_mode = main<<16 | sub<<24).

The numbers are pymavlink's copy of PX4's px4_custom_mode.h (``PX4_CUSTOM_MAIN_MODE_*``,
``PX4_CUSTOM_SUB_MODE_AUTO_*``); the names are QGroundControl's. The state tables
(landed, system, mission state) are the MAVLink enums' names without their prefix.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MANUAL = mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL
ALTCTL = mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL
POSCTL = mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL
AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
ACRO = mavutil.PX4_CUSTOM_MAIN_MODE_ACRO
OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD
STABILIZED = mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED
AUTO_READY = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY
AUTO_TAKEOFF = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF
AUTO_LOITER = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
AUTO_MISSION = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION
AUTO_RTL = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL
AUTO_LAND = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND
AUTO_FOLLOW_TARGET = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_FOLLOW_TARGET

# (main, sub) -> name; sub is 0 outside AUTO
MODES: dict[tuple[int, int], str] = {
    (MANUAL, 0): "MANUAL", (ALTCTL, 0): "ALTCTL", (POSCTL, 0): "POSCTL",
    (AUTO, AUTO_READY): "READY", (AUTO, AUTO_TAKEOFF): "TAKEOFF", (AUTO, AUTO_LOITER): "HOLD",
    (AUTO, AUTO_MISSION): "MISSION", (AUTO, AUTO_RTL): "RTL", (AUTO, AUTO_LAND): "LAND",
    (AUTO, AUTO_FOLLOW_TARGET): "FOLLOW", (ACRO, 0): "ACRO", (OFFBOARD, 0): "OFFBOARD",
    (STABILIZED, 0): "STABILIZED",
}
BY_NAME: dict[str, tuple[int, int]] = {name: mode for mode, name in MODES.items()}
BY_NAME.update({"LOITER": (AUTO, AUTO_LOITER), "POSITION": (POSCTL, 0),
                "ALTITUDE": (ALTCTL, 0), "RETURN": (AUTO, AUTO_RTL),
                "AUTO": (AUTO, AUTO_MISSION)})

MAV_AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def _names(enum: str, prefix: str) -> dict[int, str]:
    return {k: v.name.removeprefix(prefix) for k, v in mavlink.enums[enum].items()
            if not v.name.endswith("_ENUM_END")}


LANDED_STATES = _names("MAV_LANDED_STATE", "MAV_LANDED_STATE_")
SYSTEM_STATES = _names("MAV_STATE", "MAV_STATE_")
MISSION_STATES = _names("MISSION_STATE", "MISSION_STATE_")


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """HEARTBEAT.custom_mode -> (main, sub)."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


def encode_custom_mode(main: int, sub: int = 0) -> int:
    return (int(main) << 16) | (int(sub) << 24)


def mode_name(main: int, sub: int = 0) -> str:
    """``(4, 3)`` -> ``"HOLD"``; unknown pairs as ``MODE(main,sub)``."""
    return MODES.get((int(main), int(sub) if int(main) == AUTO else 0), f"MODE({main},{sub})")


def parse_mode(text: str) -> tuple[int, int]:
    """A mode name (``HOLD``, ``mission`` ...) or ``main`` / ``main,sub`` numbers."""
    key = text.strip().upper()
    if key in BY_NAME:
        return BY_NAME[key]
    try:
        parts = [int(p) for p in key.replace("/", ",").split(",")]
    except ValueError:
        names = ", ".join(sorted(BY_NAME))
        raise ValueError(f"unknown PX4 mode {text!r} (known: {names})") from None
    if len(parts) == 1:
        parts.append(0)
    if len(parts) != 2 or not all(0 <= p <= 255 for p in parts):
        raise ValueError(f"PX4 mode {text!r}: expected main or main,sub (0..255)")
    return parts[0], parts[1]
