"""PX4 flight modes as a ground station sees them (HEARTBEAT.custom_mode = main<<16 | sub<<24).

The ground side keeps its own copy of this small table (it talks to the vehicle over
MAVLink only, as QGroundControl does with px4_custom_mode.h); names are QGC's.
"""

from __future__ import annotations

# (main, sub) -> name; sub is 0 outside AUTO (main 4)
MODES: dict[tuple[int, int], str] = {
    (1, 0): "MANUAL", (2, 0): "ALTCTL", (3, 0): "POSCTL", (4, 1): "READY",
    (4, 2): "TAKEOFF", (4, 3): "HOLD", (4, 4): "MISSION", (4, 5): "RTL", (4, 6): "LAND",
    (4, 8): "FOLLOW", (5, 0): "ACRO", (6, 0): "OFFBOARD", (7, 0): "STABILIZED",
}
BY_NAME: dict[str, tuple[int, int]] = {name: mode for mode, name in MODES.items()}
BY_NAME.update({"LOITER": (4, 3), "POSITION": (3, 0), "ALTITUDE": (2, 0),
                "RETURN": (4, 5), "AUTO": (4, 4)})

MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

LANDED_STATES = {0: "UNDEFINED", 1: "ON_GROUND", 2: "IN_AIR", 3: "TAKEOFF", 4: "LANDING"}
SYSTEM_STATES = {0: "UNINIT", 1: "BOOT", 2: "CALIBRATING", 3: "STANDBY", 4: "ACTIVE",
                 5: "CRITICAL", 6: "EMERGENCY", 7: "POWEROFF", 8: "FLIGHT_TERMINATION"}
MISSION_STATES = {0: "UNKNOWN", 1: "NO_MISSION", 2: "NOT_STARTED", 3: "ACTIVE", 4: "PAUSED",
                  5: "COMPLETE"}


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """HEARTBEAT.custom_mode -> (main, sub)."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


def encode_custom_mode(main: int, sub: int = 0) -> int:
    return (int(main) << 16) | (int(sub) << 24)


def mode_name(main: int, sub: int = 0) -> str:
    """``(4, 3)`` -> ``"HOLD"``; unknown pairs as ``MODE(main,sub)``."""
    return MODES.get((int(main), int(sub) if int(main) == 4 else 0), f"MODE({main},{sub})")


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
