"""PX4 flight-mode numbering and the MAVLink enums the flight controller speaks in.

The emulator identifies as PX4 (MAV_AUTOPILOT_PX4) so MAVSDK, MAVProxy and QGroundControl
map modes, takeoff and missions natively. PX4 packs its mode into HEARTBEAT.custom_mode as
``main << 16 | sub << 24``.

The MAVLink enums here are the members of MAVLink's common.xml the core uses, by their
MAVLink names (``MavCmd.NAV_WAYPOINT`` is ``MAV_CMD_NAV_WAYPOINT``); the core does not
import pymavlink (~70 ms of every start, for a simulation that never opens a socket), so
``tests/fc/test_modes.py`` checks every member against pymavlink's dialect, and the PX4
modes against pymavlink's PX4 mode table.
"""

from __future__ import annotations

import enum


class Main(enum.IntEnum):
    """PX4 main modes (px4_custom_mode.h)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class Auto(enum.IntEnum):
    """PX4 AUTO sub-modes."""

    NONE = 0
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW = 8


Mode = tuple[int, int]  # (main, sub); sub is 0 outside AUTO

TAKEOFF: Mode = (Main.AUTO, Auto.TAKEOFF)
HOLD: Mode = (Main.AUTO, Auto.LOITER)
MISSION: Mode = (Main.AUTO, Auto.MISSION)
RTL: Mode = (Main.AUTO, Auto.RTL)
LAND: Mode = (Main.AUTO, Auto.LAND)
POSITION: Mode = (Main.POSCTL, 0)
ALTITUDE: Mode = (Main.ALTCTL, 0)
OFFBOARD: Mode = (Main.OFFBOARD, 0)
STABILIZED: Mode = (Main.STABILIZED, 0)
ACRO: Mode = (Main.ACRO, 0)
#: PX4's MANUAL main mode; a multicopter flies it as Stabilized (commander enables attitude
#: control in MANUAL for rotary wings), QGroundControl's "Manual" sends main mode 1
MANUAL: Mode = (Main.MANUAL, 0)

NAMES: dict[Mode, str] = {
    TAKEOFF: "TAKEOFF", HOLD: "HOLD", MISSION: "MISSION", RTL: "RTL", LAND: "LAND",
    POSITION: "POSCTL", ALTITUDE: "ALTCTL", OFFBOARD: "OFFBOARD",
    (Main.AUTO, Auto.READY): "READY", MANUAL: "MANUAL", ACRO: "ACRO", STABILIZED: "STABILIZED",
}

#: stick modes with the throttle as thrust (fc/manual.py): entered and armed only with live
#: MANUAL_CONTROL sticks (PX4's mode requirement "manual control"), armed with the throttle
#: low (PX4 commander: "Arming denied: high throttle")
NEEDS_MANUAL_CONTROL = {Main.MANUAL, Main.ACRO, Main.STABILIZED}
#: every mode flown by the sticks (fc/manual.py)
STICK_MODES = {POSITION, ALTITUDE, STABILIZED, ACRO, MANUAL}


def encode_custom_mode(mode: Mode) -> int:
    return (int(mode[0]) << 16) | (int(mode[1]) << 24)


def decode_custom_mode(custom_mode: int) -> Mode:
    return ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


def mode_name(mode: Mode) -> str:
    return NAMES.get((int(mode[0]), int(mode[1])), f"MODE({mode[0]},{mode[1]})")


#: MAV_CMD_COMPONENT_ARM_DISARM param2 values that force an arm/disarm past the checks:
#: 21196 is PX4's (commander; what MAVSDK's kill/force-arm send), 2989 ArduPilot's
#: (AP_Arming, what MAVProxy's "arm throttle force" sends)
FORCE_ARM_MAGIC = (21196.0, 2989.0)


class Failsafe(enum.StrEnum):
    """The failsafe in force (``FlightController.failsafe``, None when none is).

    A ``StrEnum``: the value is what run metadata and logs record.
    """

    OFFBOARD_LOSS = "offboard_loss"  # offboard setpoints stopped (COM_OF_LOSS_T, COM_OBL_RC_ACT)
    MANUAL_LOSS = "manual_control_loss"  # sticks seen, then none (COM_RC_LOSS_T, NAV_RCL_ACT)
    LINK_LOSS = "link_loss"  # ground-station heartbeats stopped (COM_DL_LOSS_T, NAV_DLL_ACT)
    BATTERY_LOW = "battery_low"  # BAT_LOW_THR: a warning
    BATTERY_CRITICAL = "battery_critical"  # BAT_CRIT_THR: COM_LOW_BAT_ACT (Land or Return)
    BATTERY_EMERGENCY = "battery_emergency"  # BAT_EMERGEN_THR: COM_LOW_BAT_ACT (Land)
    GEOFENCE = "geofence"  # GF_MAX_* or the uploaded fence areas (GF_ACTION)
    GPS_LOSS = "gps_loss"  # the EKF has not fused GPS for GPS_TIMEOUT_S: land
    ESTIMATOR = "estimator"  # the EKF diverged: land (disarm when not finite)


class MavCmd(enum.IntEnum):
    """MAV_CMD: the mission items the navigator executes, and the fence and rally items."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001  # param1: the polygon's vertex count
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003  # param1: radius [m]
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MavFrame(enum.IntEnum):
    """MAV_FRAME of a mission item."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


class MissionState(enum.IntEnum):
    """MAV_MISSION_STATE (MISSION_CURRENT.mission_state)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


# MAV_RESULT
class Result(enum.IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


# MAV_STATE
class State(enum.IntEnum):
    UNINIT = 0
    BOOT = 1
    CALIBRATING = 2
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5
    EMERGENCY = 6


# MAV_LANDED_STATE
class Landed(enum.IntEnum):
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


# MAV_SEVERITY
class Severity(enum.IntEnum):
    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7
