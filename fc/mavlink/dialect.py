"""The autopilot the vehicle says it is: PX4 (the default) or ArduCopter (``--autopilot
ardupilot``). Everything a ground station sees differently between the two is decided here,
and the endpoint asks: HEARTBEAT (autopilot, custom_mode, base_mode, system status), mode
numbers, names and refusals, AUTOPILOT_VERSION, parameter names, units and encoding,
mission item 0, NAV_TAKEOFF, arming rules, which telemetry runs at boot and how it is
asked for, and the MESSAGE_INTERVAL replies. The flight controller underneath is one: its
behaviours (PX4-numbered internal modes, fc/modes.py) are what ArduCopter's modes map onto.

ArduCopter's behaviour is taken from its source (ArduPilot master, 4.7.0-dev):
ArduCopter/mode.h (Mode::Number, has_user_takeoff, allows_arming), mode.cpp (set_mode,
mode_change_failed: "Mode change to %s failed: %s"), GCS_Mavlink.cpp (NAV_TAKEOFF param7
in m above home, MISSION_START, the SRn_* stream groups), libraries/GCS_MAVLink/
GCS_Common.cpp (REQUEST_DATA_STREAM, SET/GET_MESSAGE_INTERVAL), GCS_Param.cpp and AP_Param
(PARAM_VALUE with integers cast to float), AP_Mission (item 0 is home).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import common as mavlink

from fc import modes
from fc.mavlink.codec import bytewise_decode
from fc.mavlink.commands import GLOBAL_FRAMES, _int_in
from fc.mavlink.streams import P
from fc.mission import MissionItem
from fc.params import ARDUPILOT_NAMES, ParamError

M = mavlink
AUTOPILOTS = ("px4", "ardupilot")
REAL32 = M.MAV_PARAM_TYPE_REAL32
INT_TYPES = {M.MAV_PARAM_TYPE_UINT8, M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_UINT16,
             M.MAV_PARAM_TYPE_INT16, M.MAV_PARAM_TYPE_UINT32, M.MAV_PARAM_TYPE_INT32}

_COMMON_CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                        | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # MAVSDK refuses missions without
                        | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE  # mission_type 1 (QGC plans)
                        | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY  # mission_type 2
                        | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                        | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                        | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                        | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2)


def _version(major: int, minor: int, patch: int, kind: int) -> int:
    """AUTOPILOT_VERSION.flight_sw_version: maj<<24 | min<<16 | patch<<8 | FIRMWARE_VERSION_TYPE."""
    return (major << 24) | (minor << 16) | (patch << 8) | kind


@dataclass(frozen=True)
class WireParam:
    """A parameter as the ground sees it: its name, type and unit there.

    ``table`` is the table parameter behind it (fc/params.py), whose value times ``scale``
    (or through ``values``, enum here -> there) is the value on the wire; None for a
    parameter of the identity itself (ArduPilot's SR0_* stream rates).
    """

    name: str
    table: str | None
    type: int
    scale: float = 1.0
    values: dict[int, int] | None = None

    def to_wire(self, value: float) -> float | int:
        if self.values is not None:
            return self.values.get(int(value), int(value))
        v = value * self.scale
        return int(round(v)) if self.type in INT_TYPES else float(v)

    def from_wire(self, value: float) -> float:
        if self.values is not None:
            inverse: dict[int, int] = {}
            for here, there in self.values.items():
                inverse.setdefault(there, here)
            if value != int(value) or int(value) not in inverse:
                raise ParamError(f"{self.name}: {value:g} is not one of "
                                 f"{sorted(inverse)}")
            return float(inverse[int(value)])
        return value / self.scale


class Px4:
    """PX4 v1.15 as MAVSDK, QGroundControl and MAVProxy know it (the default identity)."""

    name = "px4"
    autopilot = M.MAV_AUTOPILOT_PX4
    #: PX4 v1.15.0 official; QGC nags below 1.4.1
    flight_sw_version = _version(1, 15, 0, M.FIRMWARE_VERSION_TYPE_OFFICIAL)
    capabilities = _COMMON_CAPABILITIES | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    #: integers in PARAM_VALUE/PARAM_SET: their bytes in the float field (PX4), or cast
    #: to float (ArduPilot, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    c_cast_params = False
    #: missions: ArduPilot's item 0 is home, so the ground's seq n is the vehicle's n - 1
    mission_offset = 0
    #: telemetry at the table's rates from boot (PX4) or nothing until asked (ArduPilot)
    streams_at_boot = True
    #: SET_ and GET_MESSAGE_INTERVAL answered with MESSAGE_INTERVAL after the ACK (PX4);
    #: ArduPilot sends none for SET and the one for GET before the ACK
    interval_replies_after_ack = True

    def __init__(self, fc):
        self.fc = fc
        self.params: list[WireParam] = [WireParam(s.name, s.name, int(s.type))
                                        for s in fc.params.specs]

    # -- HEARTBEAT -----------------------------------------------------------------------
    def custom_mode(self) -> int:
        main, sub = self.fc.px4_mode
        return ((int(main) & 0xFF) << 16) | ((int(sub) & 0xFF) << 24)

    def base_mode(self) -> int:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return base | M.MAV_MODE_FLAG_SAFETY_ARMED if self.fc.armed else base

    def system_status(self) -> int:
        return int(self.fc.system_status)

    # -- modes ---------------------------------------------------------------------------
    def set_mode(self, p2: float, p3: float) -> tuple[int, str]:
        """MAV_CMD_DO_SET_MODE param2/param3: PX4 main and sub mode."""
        main, sub = _int_in(p2, 0, 255), 0 if math.isnan(p3) else _int_in(p3, 0, 255)
        if main is None or sub is None:
            return M.MAV_RESULT_DENIED, f"DO_SET_MODE: bad PX4 mode main={p2} sub={p3}"
        return self.fc.cmd_set_mode(main, sub)

    def set_mode_custom(self, custom: int) -> tuple[int, str]:
        """SET_MODE.custom_mode (QGC): PX4's packed main << 16 | sub << 24."""
        return self.fc.cmd_set_mode((custom >> 16) & 0xFF, (custom >> 24) & 0xFF)

    def mission_mode(self) -> bool:
        return tuple(self.fc.px4_mode) == modes.MISSION

    # -- commands ------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool) -> tuple[int, str]:
        return self.fc.cmd_arm(arm, force)

    def takeoff(self, c) -> tuple[int, str]:
        """NAV_TAKEOFF: COMMAND_LONG param7 AMSL (QGC) or NaN = MIS_TAKEOFF_ALT (MAVSDK);
        accepted before arming too (QGC sends it first)."""
        alt = c.p7
        if c.frame is not None and math.isfinite(alt):
            if c.frame not in GLOBAL_FRAMES:
                return M.MAV_RESULT_DENIED, f"NAV_TAKEOFF: frame {c.frame} not supported"
            if GLOBAL_FRAMES[c.frame]:
                alt += self.fc.home[2]
        if math.isinf(alt) or (math.isfinite(alt) and not -1000.0 <= alt <= 100_000.0):
            return M.MAV_RESULT_DENIED, f"NAV_TAKEOFF: altitude {alt} m AMSL out of range"
        return self.fc.cmd_takeoff(alt)

    def land(self) -> tuple[int, str]:
        return self.fc.cmd_land()

    def rtl(self) -> tuple[int, str]:
        return self.fc.cmd_rtl()

    def mission_start(self, first: int | None) -> tuple[int, str]:
        """MISSION_START from stored item ``first`` (None: where it was)."""
        return self.fc.cmd_mission_start(first)

    def on_setpoint(self, sp) -> None:
        """An accepted offboard setpoint: PX4 flies it only in OFFBOARD, entered by the
        ground (the flight controller holds it until then)."""

    # -- parameters ----------------------------------------------------------------------
    def decode_param(self, raw4: bytes, param_type: int) -> float | int | None:
        """PARAM_SET's value field by its declared type (None: a type we cannot take)."""
        if not self.c_cast_params:
            return bytewise_decode(raw4, param_type)
        if param_type not in INT_TYPES and param_type != REAL32:
            return None
        return struct.unpack("<f", bytes(raw4[:4]).ljust(4, b"\x00"))[0]

    def own_param(self, name: str) -> float:
        raise KeyError(name)

    def set_own_param(self, name: str, value: float) -> None:
        raise ParamError(f"unknown parameter {name!r}")

    # -- streams -------------------------------------------------------------------------
    def attach(self, ep) -> None:
        """The endpoint that consults this identity (ArduPilot's SR0_* set its streams)."""

    def request_data_stream(self, ep, stream_id: int, rate_hz: int, start_stop: int) -> None:
        """PX4 ignores REQUEST_DATA_STREAM (MAVProxy sends it at 4 Hz)."""

    # -- missions ------------------------------------------------------------------------
    def items_from_ground(self, items: list[MissionItem]) -> list[MissionItem]:
        return items

    def item_to_ground(self, seq: int) -> MissionItem:
        return self.fc.mission.items[seq]


# -- ArduCopter -------------------------------------------------------------------------

RC = "requires RC input (MANUAL_CONTROL)"
# fmt: off
#: ArduCopter/mode.h Mode::Number -> (name, the behaviour flown, or why it cannot be)
COPTER_MODES: dict[int, tuple[str, modes.Mode | None, str]] = {
    # with sticks (MANUAL_CONTROL, ArduCopter's RC override) PX4's Stabilized and Acro fly
    # them; without, STABILIZE is idle on the ground only (throttle at zero): set_mode_custom
    0: ("STABILIZE", modes.STABILIZED, ""),
    1: ("ACRO", modes.ACRO, ""),
    2: ("ALT_HOLD", modes.ALTITUDE, ""),
    3: ("AUTO", modes.MISSION, ""),
    4: ("GUIDED", modes.HOLD, ""),
    5: ("LOITER", modes.POSITION, ""),
    6: ("RTL", modes.RTL, ""),
    7: ("CIRCLE", None, "not implemented"),
    9: ("LAND", modes.LAND, ""),
    11: ("DRIFT", None, RC),
    13: ("SPORT", None, RC),
    14: ("FLIP", None, RC),
    15: ("AUTOTUNE", None, "not implemented"),
    16: ("POSHOLD", modes.POSITION, ""),
    17: ("BRAKE", modes.HOLD, ""),       # stops at the stopping point and holds
    18: ("THROW", None, "not implemented"),
    19: ("AVOID_ADSB", None, "not implemented"),
    20: ("GUIDED_NOGPS", None, "not implemented"),
    21: ("SMART_RTL", None, "not implemented (use RTL)"),
    22: ("FLOWHOLD", None, "no optical flow sensor"),
    23: ("FOLLOW", None, "not implemented"),
    24: ("ZIGZAG", None, RC),
    25: ("SYSTEMID", None, "not implemented"),
    26: ("AUTOROTATE", None, "not a helicopter"),
    27: ("AUTO_RTL", None, "not implemented"),
    28: ("TURTLE", None, RC),
}
STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, CIRCLE, LAND = 0, 1, 2, 3, 4, 5, 6, 7, 9
POSHOLD, BRAKE, AVOID_ADSB, SMART_RTL, FOLLOW = 16, 17, 19, 21, 23
#: the mode shown when the flight controller entered one by itself (failsafe, takeoff end)
COPTER_DEFAULT_NAME: dict[modes.Mode, int] = {
    modes.HOLD: GUIDED, modes.TAKEOFF: GUIDED, modes.OFFBOARD: GUIDED, modes.MISSION: AUTO,
    modes.RTL: RTL, modes.LAND: LAND, modes.POSITION: LOITER, modes.ALTITUDE: ALT_HOLD,
    modes.STABILIZED: STABILIZE, modes.MANUAL: STABILIZE, modes.ACRO: ACRO}
#: Mode::allows_arming (AUTO only with AUTO_OPTIONS bit 0, off by default)
COPTER_ARMABLE = {STABILIZE, ACRO, ALT_HOLD, GUIDED, LOITER, POSHOLD}
#: Mode::has_user_takeoff(must_navigate): GUIDED, LOITER, POSHOLD always; ALT_HOLD only
#: when param3 (horizontal navigation by the pilot acceptable) is set
COPTER_TAKEOFF = {GUIDED, LOITER, POSHOLD}
#: GCS_MAVLINK_Copter::base_mode: MAV_MODE_FLAG_GUIDED_ENABLED in these
COPTER_GUIDED_FLAG = {AUTO, RTL, LOITER, GUIDED, POSHOLD, BRAKE, AVOID_ADSB, SMART_RTL, FOLLOW,
                      CIRCLE}

#: MAV_DATA_STREAM id -> SR0_* parameter, and the messages of the group that the emulator
#: has (ArduCopter/GCS_Mavlink.cpp STREAM_*_msgs)
STREAM_GROUPS: dict[int, tuple[str, tuple[str, ...]]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: ("SR0_RAW_SENS", ()),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: ("SR0_EXT_STAT", ("SYS_STATUS", "MISSION_CURRENT",
                                                         "GPS_RAW_INT")),
    M.MAV_DATA_STREAM_RC_CHANNELS: ("SR0_RC_CHAN", ("SERVO_OUTPUT_RAW",)),
    M.MAV_DATA_STREAM_RAW_CONTROLLER: ("SR0_RAW_CTRL", ()),
    M.MAV_DATA_STREAM_POSITION: ("SR0_POSITION", ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")),
    M.MAV_DATA_STREAM_EXTRA1: ("SR0_EXTRA1", ("ATTITUDE", "SIMSTATE")),
    M.MAV_DATA_STREAM_EXTRA2: ("SR0_EXTRA2", ("VFR_HUD",)),
    M.MAV_DATA_STREAM_EXTRA3: ("SR0_EXTRA3", ("BATTERY_STATUS",)),
}
#: the SR0_* parameters: the groups above, then PARAMS and ADSB (stored, no effect here)
STREAM_RATE_PARAMS = tuple(name for name, _ in STREAM_GROUPS.values()) + \
    ("SR0_PARAMS", "SR0_ADSB")
#: SRn_* range [Hz] (GCS_Mavlink.cpp @Range 0 50)
STREAM_RATE_MAX_HZ = 50
# fmt: on


class ArduCopter(Px4):
    """ArduCopter (4.7.0-dev) as MAVProxy, Mission Planner and pymavlink know it."""

    name = "ardupilot"
    autopilot = M.MAV_AUTOPILOT_ARDUPILOTMEGA
    flight_sw_version = _version(4, 7, 0, M.FIRMWARE_VERSION_TYPE_DEV)
    capabilities = _COMMON_CAPABILITIES | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    c_cast_params = True
    mission_offset = 1
    streams_at_boot = False
    interval_replies_after_ack = False  # ArduPilot only ACKs SET_MESSAGE_INTERVAL

    def __init__(self, fc):
        super().__init__(fc)
        quantities = {"capacity_mah": float(fc.battery_capacity_mah)}
        names = {n.table_name: n for n in ARDUPILOT_NAMES}
        wire = []
        for spec in fc.params.specs:
            n = names.get(spec.name)
            if n is None:
                wire.append(WireParam(spec.name, spec.name, int(spec.type)))
            else:
                scale = quantities[n.scale] if isinstance(n.scale, str) else float(n.scale)
                wire.append(WireParam(n.name, spec.name, n.type, scale, n.values))
        wire += [WireParam(name, None, M.MAV_PARAM_TYPE_INT16) for name in STREAM_RATE_PARAMS]
        if len({w.name for w in wire}) != len(wire):
            raise ValueError("an ArduPilot name collides with a table parameter's name")
        self.params = wire
        self.stream_rates_hz = dict.fromkeys(STREAM_RATE_PARAMS, 0)
        self._ep = None
        self._guided_target: list[float] | None = None  # the Guided_WP being flown
        fc.mode_label = STABILIZE  # ArduCopter boots in STABILIZE (on the ground: idle)
        fc.announce_modes = False  # Copter::set_mode sends no text

    # -- HEARTBEAT -----------------------------------------------------------------------
    def custom_mode(self) -> int:
        label = self.fc.mode_label
        if label is not None:
            return int(label)
        return COPTER_DEFAULT_NAME.get(tuple(self.fc.px4_mode), GUIDED)

    def base_mode(self) -> int:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | \
            M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.custom_mode() in COPTER_GUIDED_FLAG:
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        return base | M.MAV_MODE_FLAG_SAFETY_ARMED if self.fc.armed else base

    def system_status(self) -> int:
        """GCS_MAVLINK_Copter::vehicle_system_status: CRITICAL in a failsafe, STANDBY when
        landed, else ACTIVE."""
        fc = self.fc
        if fc.failsafe is not None and fc.armed:
            return M.MAV_STATE_CRITICAL
        landed = fc.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        return M.MAV_STATE_STANDBY if landed else M.MAV_STATE_ACTIVE

    # -- modes ---------------------------------------------------------------------------
    def set_mode(self, p2: float, p3: float) -> tuple[int, str]:
        """MAV_CMD_DO_SET_MODE: param2 is ArduCopter's mode number."""
        number = _int_in(p2, 0, 255)
        return self.set_mode_custom(-1 if number is None else number)

    def set_mode_custom(self, custom: int) -> tuple[int, str]:
        """Copter::set_mode: FAILED with "No such mode" or "Mode change to X failed: why"."""
        fc = self.fc
        if custom not in COPTER_MODES:
            return M.MAV_RESULT_FAILED, f"No such mode {custom}"
        name, behaviour, why = COPTER_MODES[custom]
        if behaviour is None:
            return M.MAV_RESULT_FAILED, f"Mode change to {name} failed: {why}"
        landed = fc.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        if custom in (STABILIZE, ACRO) and not fc.sticks_live():
            if custom == ACRO or not landed:
                return M.MAV_RESULT_FAILED, f"Mode change to {name} failed: {RC}"
            behaviour = modes.HOLD  # no sticks, on the ground: idle, as at boot
        if custom == AUTO and fc.armed and landed:
            items = fc.mission.items
            if items and items[0].command != M.MAV_CMD_NAV_TAKEOFF:
                # ModeAuto::init: no flips from a mission that does not start with a takeoff
                return M.MAV_RESULT_FAILED, "Auto: Missing Takeoff Cmd"
        result, reason = fc.cmd_set_mode(behaviour[0], behaviour[1], label=custom)
        if int(result) != M.MAV_RESULT_ACCEPTED:
            return M.MAV_RESULT_FAILED, f"Mode change to {name} failed: {reason}"
        return M.MAV_RESULT_ACCEPTED, ""

    def mission_mode(self) -> bool:
        return self.custom_mode() == AUTO

    # -- commands ------------------------------------------------------------------------
    def arm(self, arm: bool, force: bool) -> tuple[int, str]:
        """AP_Arming_Copter: the mode must allow arming (unless forced); refusals FAILED."""
        if arm and not self.fc.armed and not force and self.custom_mode() not in COPTER_ARMABLE:
            return M.MAV_RESULT_FAILED, "Arm: Mode not armable"
        result, reason = self.fc.cmd_arm(arm, force)
        return (M.MAV_RESULT_FAILED if int(result) == M.MAV_RESULT_DENIED else result), reason

    def takeoff(self, c) -> tuple[int, str]:
        """GCS_MAVLINK_Copter NAV_TAKEOFF -> Mode::do_user_takeoff: param7 is the altitude
        above home [m]; armed, landed, in a mode with a user takeoff, above the vehicle;
        else FAILED (ArduCopter says nothing)."""
        fc = self.fc
        alt_rel = c.p7
        if c.frame is not None and c.frame in GLOBAL_FRAMES and not GLOBAL_FRAMES[c.frame]:
            alt_rel -= fc.home[2]  # COMMAND_INT in an absolute frame
        mode = self.custom_mode()
        must_navigate = c.p3 == 0.0 or math.isnan(c.p3)
        allowed = mode in COPTER_TAKEOFF or (mode == ALT_HOLD and not must_navigate)
        landed = fc.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        if not (fc.armed and landed and allowed and math.isfinite(alt_rel)
                and alt_rel > -float(fc.pos_ned_m[2])):
            return M.MAV_RESULT_FAILED, ""
        result, reason = fc.cmd_takeoff(fc.home[2] + alt_rel, then=(fc.px4_mode, mode))
        return (M.MAV_RESULT_FAILED if int(result) != M.MAV_RESULT_ACCEPTED else result), \
            reason

    def land(self) -> tuple[int, str]:
        """GCS_MAVLINK_Copter NAV_LAND: set_mode(LAND), FAILED if refused."""
        return self.set_mode_custom(LAND)

    def rtl(self) -> tuple[int, str]:
        """NAV_RETURN_TO_LAUNCH: set_mode(RTL) (allowed disarmed, as any mode)."""
        return self.set_mode_custom(RTL)

    def mission_start(self, first: int | None) -> tuple[int, str]:
        """MAV_CMD_MISSION_START: armed, and AUTO accepted (it starts the mission), else
        FAILED."""
        if not self.fc.armed:
            return M.MAV_RESULT_FAILED, ""
        result, reason = self.set_mode_custom(AUTO)
        if int(result) != M.MAV_RESULT_ACCEPTED or first is None:
            return result, reason
        result, reason = self.fc.cmd_mission_start(first)
        return (M.MAV_RESULT_FAILED if int(result) != M.MAV_RESULT_ACCEPTED else result), \
            reason

    def on_setpoint(self, sp) -> None:
        """ModeGuided: SET_POSITION_TARGET_LOCAL_NED flies in GUIDED, armed and flying. A
        position alone is a waypoint (Guided_WP: fly there and hold; the same target sent
        again changes nothing); velocities or accelerations fly as PX4 offboard, shown as
        GUIDED (then PX4's stream-loss failsafe applies, not ArduCopter's GUID_TIMEOUT)."""
        fc = self.fc
        if self.custom_mode() != GUIDED or not fc.armed or \
                fc.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
            return
        pos = [float(v) for v in sp.pos_ned_m]
        position_only = all(math.isfinite(v) for v in pos) and \
            all(math.isnan(float(v)) for v in (*sp.vel_ned_m_s, *sp.acc_ned_m_s2))
        if position_only:
            if tuple(fc.px4_mode) != modes.HOLD or pos != self._guided_target:
                self._guided_target = pos
                lat, lon, alt = fc.geodetic_of(pos)
                fc.cmd_reposition(lat, lon, alt, float(sp.yaw_rad), math.nan)
        elif tuple(fc.px4_mode) != modes.OFFBOARD:
            self._guided_target = None
            fc.cmd_set_mode(modes.OFFBOARD[0], modes.OFFBOARD[1], label=GUIDED)

    # -- parameters ----------------------------------------------------------------------
    def own_param(self, name: str) -> float:
        return float(self.stream_rates_hz[name])

    def set_own_param(self, name: str, value: float) -> None:
        if name not in self.stream_rates_hz:
            raise ParamError(f"unknown parameter {name!r}")
        if value != int(value) or not 0 <= value <= STREAM_RATE_MAX_HZ:
            raise ParamError(f"{name}: {value:g} outside 0..{STREAM_RATE_MAX_HZ} Hz")
        self.stream_rates_hz[name] = int(value)
        group = next((msgs for n, msgs in STREAM_GROUPS.values() if n == name), ())
        if self._ep is not None:
            for msg_name in group:
                self._apply_rate(self._ep, msg_name, int(value))

    # -- streams -------------------------------------------------------------------------
    def attach(self, ep) -> None:
        self._ep = ep

    @staticmethod
    def _apply_rate(ep, msg_name: str, rate_hz: int) -> None:
        # the SR0_* rates are one parameter set here: every link's streams follow them,
        # also a link that set intervals of its own
        interval = int(round(1e6 / rate_hz)) if rate_hz > 0 else -1
        for streams in (ep.streams, *ep.link_streams.values()):
            streams.set_interval(P[msg_name].msg_id, interval, int(ep.fc.time_us),
                                 ep.min_stream_interval_us())

    def request_data_stream(self, ep, stream_id: int, rate_hz: int, start_stop: int) -> None:
        """GCS_MAVLINK::handle_request_data_stream: start_stop 0 stops, 1 starts at the
        rate (0 = stop), anything else is ignored; ALL sets every group but PARAMS."""
        if start_stop not in (0, 1):
            return
        rate = min(int(rate_hz), STREAM_RATE_MAX_HZ) if start_stop == 1 else 0
        if stream_id == M.MAV_DATA_STREAM_ALL:
            targets = [name for name in STREAM_RATE_PARAMS if name != "SR0_PARAMS"]
        elif stream_id in STREAM_GROUPS:
            targets = [STREAM_GROUPS[stream_id][0]]
        else:
            return
        for name in targets:  # set without a PARAM_VALUE, as ArduPilot does
            self.set_own_param(name, rate)

    # -- missions ------------------------------------------------------------------------
    def home_item(self) -> MissionItem:
        """AP_Mission: item 0 is home, a waypoint at its absolute altitude."""
        lat, lon, alt = self.fc.home
        return MissionItem(seq=0, frame=M.MAV_FRAME_GLOBAL, command=M.MAV_CMD_NAV_WAYPOINT,
                           x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=float(alt))

    def items_from_ground(self, items: list[MissionItem]) -> list[MissionItem]:
        """An upload without its item 0 (ArduPilot overwrites it with home); DO_JUMP
        targets renumbered to the stored items."""
        return [_shift_jump(it, -1) for it in items[1:]]

    def item_to_ground(self, seq: int) -> MissionItem:
        if seq == 0:
            return self.home_item()
        return _shift_jump(self.fc.mission.items[seq - 1], +1)


def _shift_jump(item: MissionItem, delta: int) -> MissionItem:
    if item.command == M.MAV_CMD_DO_JUMP and math.isfinite(item.param1):
        return replace(item, param1=max(0.0, item.param1 + delta))
    return item


def make_dialect(name: str, fc) -> Px4:
    """The identity ``name`` ("px4" or "ardupilot") for flight controller ``fc``."""
    if name == "px4":
        return Px4(fc)
    if name == "ardupilot":
        return ArduCopter(fc)
    raise ValueError(f"unknown autopilot {name!r} (one of {', '.join(AUTOPILOTS)})")
