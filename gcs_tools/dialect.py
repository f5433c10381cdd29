"""What differs between autopilots, as the ground tools see it.

The ground tools find out what they talk to from the vehicle's HEARTBEAT (``autopilot``:
MAV_AUTOPILOT_PX4 or MAV_AUTOPILOT_ARDUPILOTMEGA) and AUTOPILOT_VERSION (``capabilities``),
as QGroundControl and MAVSDK do, and speak that autopilot's dialect:

============================  ===============================  ==================================
                              PX4                              ArduCopter
============================  ===============================  ==================================
custom_mode                   main << 16 | sub << 24           the mode number (ArduCopter/mode.h)
mode names                    :mod:`gcs_tools.px4` (QGC's)     pymavlink's ``mode_mapping_acm``
integer parameters            bytewise in the float            C cast to float
mission item 0                the first item                   home (written by the vehicle)
NAV_TAKEOFF param7            altitude AMSL                    altitude above home
takeoff                       arm, NAV_TAKEOFF (any mode)      GUIDED, arm, NAV_TAKEOFF
telemetry streams             on from boot                     only HEARTBEAT until requested
landed                        EXTENDED_SYS_STATE               EXTENDED_SYS_STATE if streamed,
                                                               else system_status STANDBY /
                                                               disarmed
============================  ===============================  ==================================

Parameter encoding follows the capability bits (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
or ..._C_CAST in AUTOPILOT_VERSION); a vehicle that sets neither (or does not answer) is
taken by its autopilot type, as MAVSDK's parameter client does (ArduPilot: C cast,
everything else: bytewise).
"""

from __future__ import annotations

import os

from gcs_tools import px4

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

BYTEWISE, C_CAST = "bytewise", "c_cast"

#: the roles the tools need a mode for -> PX4 (main, sub) / ArduCopter mode name
ROLES = ("takeoff", "hold", "mission", "offboard", "rtl", "land")


class Dialect:
    """The PX4 dialect (and the base for others): modes, takeoff, missions, streams."""

    name = "PX4"
    autopilot = mavlink.MAV_AUTOPILOT_PX4
    param_encoding = BYTEWISE
    #: the vehicle keeps home as mission item 0 (uploads start with a home item)
    mission_home_item = False
    #: NAV_TAKEOFF's param7 is above home (else AMSL)
    takeoff_relative = False
    #: telemetry beyond HEARTBEAT flows without being asked for
    streams_by_default = True
    #: the takeoff ends in another mode (PX4: TAKEOFF -> HOLD)
    takeoff_mode_ends = True
    #: the vehicle's default takeoff altitude: parameter name, scale to metres
    takeoff_alt_param = ("MIS_TAKEOFF_ALT", 1.0)
    #: message -> the REQUEST_DATA_STREAM group that carries it (none on PX4)
    stream_groups: dict[str, int] = {}

    # -- modes -------------------------------------------------------------------------
    _ROLE_MODES = {"takeoff": (px4.AUTO, px4.AUTO_TAKEOFF), "hold": (px4.AUTO, px4.AUTO_LOITER),
                   "mission": (px4.AUTO, px4.AUTO_MISSION), "offboard": (px4.OFFBOARD, 0),
                   "rtl": (px4.AUTO, px4.AUTO_RTL), "land": (px4.AUTO, px4.AUTO_LAND)}

    def mode_key(self, custom_mode: int):
        """HEARTBEAT.custom_mode -> this dialect's mode key ((main, sub) for PX4)."""
        main, sub = px4.decode_custom_mode(custom_mode)
        return main, sub if main == px4.AUTO else 0

    def mode_name(self, key) -> str:
        return px4.mode_name(*key)

    def parse_mode(self, text: str):
        """A mode name (or number(s)) -> mode key; ValueError names the known modes."""
        return px4.parse_mode(text)

    def mode_for(self, role: str):
        return self._ROLE_MODES[role]

    def set_mode_params(self, key) -> tuple[float, float]:
        """DO_SET_MODE's param2, param3 for a mode key."""
        main, sub = key
        return float(main), float(sub)

    def shows_mode(self, shown, wanted) -> bool:
        """Does a HEARTBEAT mode ``shown`` satisfy a request for ``wanted``?"""
        # AUTO without a sub mode (or READY) is any AUTO sub mode: the vehicle picks it
        return shown == wanted or (wanted[0] == px4.AUTO and wanted[1] in (0, px4.AUTO_READY)
                                   and shown[0] == px4.AUTO)

    def known_modes(self) -> list[str]:
        return sorted(px4.BY_NAME)


class ArduCopter(Dialect):
    """ArduCopter: numbered custom modes, C-cast parameters, home at mission item 0."""

    name = "ArduPilot"
    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    param_encoding = C_CAST
    mission_home_item = True
    takeoff_relative = True
    streams_by_default = False
    takeoff_mode_ends = False
    takeoff_alt_param = ("PILOT_TKOFF_ALT", 0.01)  # [cm]
    # ArduCopter's stream groups (GCS_MAVLink_Copter.cpp STREAM_*_msgs); EXTENDED_SYS_STATE
    # is in none: only SET_MESSAGE_INTERVAL brings it
    stream_groups = {"SYS_STATUS": mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
                     "MISSION_CURRENT": mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
                     "GLOBAL_POSITION_INT": mavlink.MAV_DATA_STREAM_POSITION,
                     "LOCAL_POSITION_NED": mavlink.MAV_DATA_STREAM_POSITION,
                     "ATTITUDE": mavlink.MAV_DATA_STREAM_EXTRA1}

    # ArduCopter takes off in GUIDED and stays there; after offboard setpoints GUIDED holds
    # the last target (ArduCopter/mode_guided.cpp), so "hold" needs no switch.
    _ROLE_NAMES = {"takeoff": "GUIDED", "hold": "GUIDED", "mission": "AUTO",
                   "offboard": "GUIDED", "rtl": "RTL", "land": "LAND"}

    def __init__(self, mav_type: int = mavlink.MAV_TYPE_QUADROTOR):
        # pymavlink's tables of ArduPilot's mode numbers, by vehicle type
        self.by_number = mavutil.mode_mapping_bynumber(mav_type) or mavutil.mode_mapping_acm
        self.by_name = {name: num for num, name in self.by_number.items()}

    def mode_key(self, custom_mode: int):
        return int(custom_mode)

    def mode_name(self, key) -> str:
        return self.by_number.get(int(key), f"MODE({int(key)})")

    def parse_mode(self, text: str):
        key = text.strip().upper().replace(" ", "_")
        if key in self.by_name:
            return self.by_name[key]
        if key.isdigit() and int(key) in self.by_number:
            return int(key)
        raise ValueError(f"unknown ArduPilot mode {text!r} (known: "
                         f"{', '.join(sorted(self.by_name))})")

    def mode_for(self, role: str):
        return self.by_name[self._ROLE_NAMES[role]]

    def set_mode_params(self, key) -> tuple[float, float]:
        return float(key), 0.0

    def shows_mode(self, shown, wanted) -> bool:
        return shown == wanted

    def known_modes(self) -> list[str]:
        return sorted(self.by_name)


def for_heartbeat(autopilot: int | None, mav_type: int | None) -> Dialect:
    """The dialect of a vehicle from its HEARTBEAT (PX4 for anything not ArduPilot)."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ArduCopter(mav_type if mav_type is not None else mavlink.MAV_TYPE_QUADROTOR)
    return Dialect()


def encoding_from_capabilities(capabilities: int | None, dialect: Dialect) -> str:
    """Integer parameter encoding: the capability bit if exactly one is set, else the
    autopilot's (MAVSDK's rule: ArduPilot C cast, others bytewise)."""
    if capabilities is not None:
        bytewise = bool(capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        c_cast = bool(capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        if bytewise != c_cast:
            return BYTEWISE if bytewise else C_CAST
    return dialect.param_encoding


def parse_any_mode(text: str) -> None:
    """Refuse a mode no dialect knows (for scripts checked before the autopilot is known)."""
    errors = []
    for d in (Dialect(), ArduCopter()):
        try:
            d.parse_mode(text)
            return
        except ValueError as exc:
            errors.append(str(exc))
    raise ValueError("; ".join(errors))
