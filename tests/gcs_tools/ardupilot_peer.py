"""A small MAVLink peer that behaves like ArduCopter where the ground tools can tell.

It runs in a thread and talks MAVLink 2 over UDP on 127.0.0.1 (pymavlink, ``udpout`` to the
tool's ``udpin`` port), and models what ArduCopter 4.x does, from its source:

* HEARTBEAT autopilot ARDUPILOTMEGA, type QUADROTOR, ``custom_mode`` = the mode number
  (ArduCopter/mode.h), system_status STANDBY while landed (GCS_MAVLink_Copter.cpp
  ``vehicle_system_status``);
* parameters C cast to float both ways (libraries/GCS_MAVLink/GCS_Param.cpp sends
  ``cast_to_float``; PARAM_SET goes through ``AP_Param::set_float``: + 0.01 toward the sign,
  clamp to the type, truncate); an unknown name gets no answer; the echo of a set is
  broadcast with param_index -1;
* AUTOPILOT_VERSION with MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST (GCS_Common.cpp
  ``capabilities``), on REQUEST_MESSAGE and on REQUEST_AUTOPILOT_CAPABILITIES;
* nothing but HEARTBEAT until streams are asked for, by SET_MESSAGE_INTERVAL or by
  REQUEST_DATA_STREAM (GCS_Param.cpp ``handle_request_data_stream``), in ArduCopter's stream
  groups (GCS_MAVLink_Copter.cpp ``STREAM_*_msgs``: EXTENDED_SYS_STATE is in none, so only
  SET_MESSAGE_INTERVAL brings it); GET_MESSAGE_INTERVAL answered with MESSAGE_INTERVAL
  *before* its COMMAND_ACK (GCS_Common.cpp ``handle_command_get_message_interval``: -1
  for a message not streamed), or, with ``interval_reply=False``, only ACKed (a vehicle
  whose answer is lost or that does not send one);
* missions with home as item 0; uploads are requested with the legacy MISSION_REQUEST
  (MissionItemProtocol.cpp ``queued_request_send``) and accept MISSION_ITEM_INT or
  MISSION_ITEM as the answer; item 0 reads back as home, whatever was uploaded there;
* NAV_TAKEOFF only armed, landed and in GUIDED, param7 metres above home; LAND disarms
  on touchdown; MISSION_START switches to AUTO.

The flight is kinematic (straight lines at WPNAV_SPEED / 2.5 m/s up, 1 m/s down), enough
for the tools' takeoff, goto, mission and landing logic; it is no flight model.
"""

from __future__ import annotations

import math
import os
import struct
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MODES = mavutil.mode_mapping_byname(mavlink.MAV_TYPE_QUADROTOR)
HOME = (47.397742, 8.545594, 488.0)  # lat, lon [deg], alt AMSL [m]
EARTH_R_M = 6378137.0

T = mavlink  # MAV_PARAM_TYPE names
#: a few ArduCopter parameters with their types and defaults (ArduCopter/Parameters.cpp)
DEFAULT_PARAMS = {
    "RTL_ALT": (T.MAV_PARAM_TYPE_INT32, 1500), "WPNAV_SPEED": (T.MAV_PARAM_TYPE_REAL32, 1000.0),
    "SYSID_THISMAV": (T.MAV_PARAM_TYPE_INT16, 1), "FENCE_ENABLE": (T.MAV_PARAM_TYPE_INT8, 0),
    "BATT_CAPACITY": (T.MAV_PARAM_TYPE_INT32, 3300), "ANGLE_MAX": (T.MAV_PARAM_TYPE_INT16, 3000),
    "LOG_BITMASK": (T.MAV_PARAM_TYPE_INT32, 176126), "FRAME_CLASS": (T.MAV_PARAM_TYPE_INT8, 1),
    "DISARM_DELAY": (T.MAV_PARAM_TYPE_INT8, 10), "PSC_POSXY_P": (T.MAV_PARAM_TYPE_REAL32, 1.0),
    "BATT_LOW_VOLT": (T.MAV_PARAM_TYPE_REAL32, 10.5), "SR0_POSITION": (T.MAV_PARAM_TYPE_INT16, 0),
    "WP_YAW_BEHAVIOR": (T.MAV_PARAM_TYPE_INT8, 2), "PILOT_SPEED_UP": (T.MAV_PARAM_TYPE_INT16, 250),
    "INS_GYRO_FILTER": (T.MAV_PARAM_TYPE_INT16, 20), "ATC_RAT_RLL_P": (T.MAV_PARAM_TYPE_REAL32,
                                                                      0.135),
}
LIMITS = {T.MAV_PARAM_TYPE_INT8: (-128, 127), T.MAV_PARAM_TYPE_INT16: (-32768, 32767),
          T.MAV_PARAM_TYPE_INT32: (-2147483648.0, 2147483647.0)}

#: ArduPilot's stream groups (GCS_MAVLink_Copter.cpp STREAM_* lists, the messages used here)
STREAM_GROUPS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "MISSION_CURRENT"),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
}
#: sent only when asked for by SET_MESSAGE_INTERVAL (in no stream group of ArduCopter's)
INTERVAL_ONLY = ("EXTENDED_SYS_STATE",)


def float32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def set_float(value: float, ptype: int):
    """AP_Param::set_float: what a PARAM_SET's float becomes in a parameter of ``ptype``."""
    if math.isnan(value) or math.isinf(value):
        return None
    if ptype == T.MAV_PARAM_TYPE_REAL32:
        return float32(value)
    add = -0.01 if value < 0 else 0.01
    lo, hi = LIMITS[ptype]
    return int(min(max(float32(value + add), lo), hi))  # C's float -> int truncates


class ArduCopterPeer:
    """The peer; ``start()`` it, point the tool at ``url``, ``stop()`` it."""

    def __init__(self, port: int, *, speedup: float = 5.0, message_interval: bool = True,
                 mission_int: bool = True, interval_reply: bool = True):
        self.port = port
        self.url = f"udpin:127.0.0.1:{port}"
        self.speedup = speedup
        #: SET_MESSAGE_INTERVAL supported (else UNSUPPORTED, as firmware before it)
        self.message_interval = message_interval
        #: GET_MESSAGE_INTERVAL answered with MESSAGE_INTERVAL before the ACK (ArduPilot)
        self.interval_reply = interval_reply
        self.capabilities = (
            mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT if mission_int else 0))
        self.params = {name: [t, v] for name, (t, v) in DEFAULT_PARAMS.items()}
        self.order = list(self.params)
        self.mode = MODES["STABILIZE"]
        self.armed = False
        self.land_complete = True
        self.pos = [0.0, 0.0, 0.0]  # NED [m] from home
        self.vel = [0.0, 0.0, 0.0]
        self.target: list[float] | None = None  # NED the vehicle flies to
        self.takeoff_alt_m: float | None = None
        self.mission: list = []  # MISSION_ITEM_INT-like tuples, item 0 = home
        self.mission_seq = 0
        self.mission_state = mavlink.MISSION_STATE_NO_MISSION
        self.intervals_s: dict[str, float] = {}  # message -> interval [s vehicle time]
        self._next: dict[str, float] = {}
        self.received: list = []  # every message from the ground, in order
        self.boot_s = 0.0  # vehicle time
        self._upload: dict | None = None
        self._stop = threading.Event()
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                               source_component=1)
        # The v2 common dialect whatever pymavlink's process-wide default became: a test
        # that imported mavutil before MAVLINK20 was set leaves it at MAVLink 1.
        self.conn.mav = mavlink.MAVLink(self.conn, srcSystem=1, srcComponent=1)
        self.conn.mav.robust_parsing = True
        self.mav = self.conn.mav
        self._thread = threading.Thread(target=self._run, daemon=True)

    # -- lifetime ------------------------------------------------------------------------
    def start(self) -> ArduCopterPeer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.conn.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def commands(self, command: int) -> list:
        return [m for m in list(self.received) if m.get_type() == "COMMAND_LONG"
                and m.command == command]

    # -- the loop ------------------------------------------------------------------------
    def _run(self) -> None:
        dt_wall = 0.01
        next_hb = 0.0
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            dt = (now - last) * self.speedup
            last = now
            self.boot_s += dt
            while (msg := self.conn.recv_msg()) is not None:
                if msg.get_type() != "BAD_DATA":
                    self.received.append(msg)
                    self._handle(msg)
            self._fly(dt)
            if self.boot_s >= next_hb:
                next_hb = self.boot_s + 1.0
                self._heartbeat()
            self._streams()
            time.sleep(dt_wall)

    def _ms(self) -> int:
        return int(self.boot_s * 1000) & 0xFFFFFFFF

    def _heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | \
            mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED | \
            (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        status = mavlink.MAV_STATE_STANDBY if self.land_complete else mavlink.MAV_STATE_ACTIVE
        self.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                base, self.mode, status)

    def _streams(self) -> None:
        for name, interval in list(self.intervals_s.items()):
            if self.boot_s >= self._next.get(name, 0.0):
                self._next[name] = self.boot_s + interval
                self._send(name)

    def _send(self, name: str) -> None:
        m, ms = self.mav, self._ms()
        n, e, d = self.pos
        lat, lon = self._geo(n, e)
        if name == "SYS_STATUS":
            m.sys_status_send(0, 0, 0, 200, 12400, 1000, 93, 0, 0, 0, 0, 0, 0)
        elif name == "MISSION_CURRENT":
            m.mission_current_send(self.mission_seq, max(0, len(self.mission) - 1),
                                   self.mission_state, 0)
        elif name == "GLOBAL_POSITION_INT":
            m.global_position_int_send(ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                       int((HOME[2] - d) * 1000), int(-d * 1000),
                                       int(self.vel[0] * 100), int(self.vel[1] * 100),
                                       int(self.vel[2] * 100), 0)
        elif name == "LOCAL_POSITION_NED":
            m.local_position_ned_send(ms, n, e, d, *self.vel)
        elif name == "ATTITUDE":
            m.attitude_send(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        elif name == "EXTENDED_SYS_STATE":
            landed = mavlink.MAV_LANDED_STATE_ON_GROUND if self.land_complete else \
                mavlink.MAV_LANDED_STATE_IN_AIR
            m.extended_sys_state_send(0, landed)
        elif name == "HOME_POSITION":
            m.home_position_send(int(HOME[0] * 1e7), int(HOME[1] * 1e7), int(HOME[2] * 1000),
                                 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
        elif name == "AUTOPILOT_VERSION":
            version = (4 << 24) | (7 << 16) | (0 << 8)
            m.autopilot_version_send(self.capabilities, version, 0, 0, 0, [0] * 8, [0] * 8,
                                     [0] * 8, 0, 0, 0)

    @staticmethod
    def _geo(north_m: float, east_m: float) -> tuple[float, float]:
        lat = HOME[0] + math.degrees(north_m / EARTH_R_M)
        lon = HOME[1] + math.degrees(east_m / (EARTH_R_M * math.cos(math.radians(HOME[0]))))
        return lat, lon

    @staticmethod
    def _ned(lat: float, lon: float) -> tuple[float, float]:
        return (math.radians(lat - HOME[0]) * EARTH_R_M,
                math.radians(lon - HOME[1]) * EARTH_R_M * math.cos(math.radians(HOME[0])))

    # -- messages ------------------------------------------------------------------------
    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for i, name in enumerate(self.order):
                self._param_value(name, i)
        elif kind == "PARAM_REQUEST_READ":
            if msg.param_index >= 0:
                if msg.param_index < len(self.order):
                    self._param_value(self.order[msg.param_index], msg.param_index)
                return
            name = msg.param_id.split("\x00", 1)[0] if isinstance(msg.param_id, str) else \
                msg.param_id.decode().split("\x00", 1)[0]
            if name in self.params:  # unknown: no answer (GCS_Param.cpp param_io_timer)
                self._param_value(name, self.order.index(name))
        elif kind == "PARAM_SET":
            name = msg.param_id.split("\x00", 1)[0]
            if name not in self.params:
                return
            value = set_float(float(msg.param_value), self.params[name][0])
            if value is not None:
                self.params[name][1] = value
            self._param_value(name, -1)
        elif kind == "COMMAND_LONG":
            result = self._command(msg)
            if result is not None:
                self.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(),
                                          msg.get_srcComponent())
        elif kind == "COMMAND_INT":
            result = self._command_int(msg)
            self.mav.command_ack_send(msg.command, result, 0, 0, msg.get_srcSystem(),
                                      msg.get_srcComponent())
        elif kind == "REQUEST_DATA_STREAM":
            groups = STREAM_GROUPS if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL else \
                {msg.req_stream_id: STREAM_GROUPS.get(msg.req_stream_id, ())}
            for names in groups.values():
                for name in names:
                    if msg.start_stop and msg.req_message_rate > 0:
                        self.intervals_s[name] = 1.0 / msg.req_message_rate
                    else:
                        self.intervals_s.pop(name, None)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if self.mode == MODES["GUIDED"] and self.armed and not self.land_complete:
                if not msg.type_mask & 0x7:  # position used
                    self.target = [msg.x, msg.y, msg.z]
        elif kind.startswith("MISSION_"):
            self._mission(msg)

    def _param_value(self, name: str, index: int) -> None:
        ptype, value = self.params[name]
        self.mav.param_value_send(name.encode(), float(value), ptype, len(self.order),
                                  index if index >= 0 else 65535)

    def _command(self, msg):
        c = msg.command
        if c == mavlink.MAV_CMD_REQUEST_MESSAGE:
            names = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION",
                     mavlink.MAVLINK_MSG_ID_HOME_POSITION: "HOME_POSITION"}
            name = names.get(int(msg.param1))
            if name is None:
                return mavlink.MAV_RESULT_FAILED
            self.mav.command_ack_send(c, mavlink.MAV_RESULT_ACCEPTED, 0, 0,
                                      msg.get_srcSystem(), msg.get_srcComponent())
            self._send(name)
            return None
        if c == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send("AUTOPILOT_VERSION")
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not self.message_interval:
                return mavlink.MAV_RESULT_UNSUPPORTED
            entry = mavlink.mavlink_map.get(int(msg.param1))
            name = entry.msgname if entry is not None else None
            known = {n for names in STREAM_GROUPS.values() for n in names} | set(INTERVAL_ONLY)
            if name not in known:
                return mavlink.MAV_RESULT_FAILED
            if msg.param2 < 0 or msg.param2 == 0:  # 0: the default, and SRx_ are 0 here
                self.intervals_s.pop(name, None)
            else:
                self.intervals_s[name] = msg.param2 / 1e6
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            if self.interval_reply:
                entry = mavlink.mavlink_map.get(int(msg.param1))
                interval_s = self.intervals_s.get(entry.msgname) if entry else None
                self.mav.message_interval_send(
                    int(msg.param1), -1 if interval_s is None else round(interval_s * 1e6))
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            return self._set_mode(int(msg.param2))
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 == 1:
                if self.mode in (MODES["AUTO"], MODES["RTL"], MODES["LAND"]):
                    return mavlink.MAV_RESULT_FAILED  # "Mode not armable"
                self.armed = True
            else:
                if not self.land_complete and msg.param2 != 21196:
                    return mavlink.MAV_RESULT_FAILED
                self.armed = False
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_NAV_TAKEOFF:
            if self.mode != MODES["GUIDED"] or not self.armed or not self.land_complete:
                return mavlink.MAV_RESULT_FAILED
            self.land_complete = False
            self.target = [self.pos[0], self.pos[1], -float(msg.param7)]
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_NAV_LAND:
            return self._set_mode(MODES["LAND"])
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._set_mode(MODES["RTL"])
        if c == mavlink.MAV_CMD_MISSION_START:
            if len(self.mission) < 2:
                return mavlink.MAV_RESULT_FAILED
            result = self._set_mode(MODES["AUTO"])
            return result
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _command_int(self, msg):
        if msg.command == mavlink.MAV_CMD_DO_REPOSITION:
            if self.mode != MODES["GUIDED"]:
                if not int(msg.param2) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
                    return mavlink.MAV_RESULT_DENIED
                self.mode = MODES["GUIDED"]
            n, e = self._ned(msg.x / 1e7, msg.y / 1e7)
            self.target = [n, e, -msg.z]
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED

    def _set_mode(self, number: int):
        if number not in MODES.values():
            return mavlink.MAV_RESULT_FAILED
        if number == MODES["AUTO"]:
            if len(self.mission) < 2:
                return mavlink.MAV_RESULT_FAILED
            self.mission_seq = 1
            self.mission_state = mavlink.MISSION_STATE_ACTIVE
            self.target = None
        self.mode = number
        if number == MODES["RTL"]:
            rtl_m = self.params["RTL_ALT"][1] / 100.0
            self.target = [0.0, 0.0, min(self.pos[2], -rtl_m)]
        return mavlink.MAV_RESULT_ACCEPTED

    # -- missions ------------------------------------------------------------------------
    def _home_item(self):
        return (0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0,
                int(round(HOME[0] * 1e7)), int(round(HOME[1] * 1e7)), HOME[2])

    def _mission(self, msg) -> None:
        kind, src = msg.get_type(), (msg.get_srcSystem(), msg.get_srcComponent())
        if getattr(msg, "mission_type", 0) != 0:
            self.mav.mission_ack_send(*src, mavlink.MAV_MISSION_UNSUPPORTED,
                                      msg.mission_type)
            return
        if kind == "MISSION_COUNT":
            self._upload = {"n": msg.count, "items": {}}
            self.mav.mission_request_send(*src, 0, 0)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._upload is not None:
            up = self._upload
            if msg.frame not in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT,
                                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 mavlink.MAV_FRAME_MISSION):
                self._upload = None  # AP_Mission::mavlink_int_to_mission_cmd
                self.mav.mission_ack_send(*src, mavlink.MAV_MISSION_UNSUPPORTED_FRAME, 0)
                return
            if kind == "MISSION_ITEM":
                x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
            else:
                x, y = msg.x, msg.y
            up["items"][msg.seq] = (msg.seq, msg.frame, msg.command, msg.param1, msg.param2,
                                    msg.param3, msg.param4, x, y, msg.z)
            nxt = msg.seq + 1
            if nxt < up["n"]:
                self.mav.mission_request_send(*src, nxt, 0)
            else:
                # item 0 is home: AP_Mission keeps its own there (write_home_to_storage)
                self.mission = [self._home_item()] + [up["items"][i] for i in range(1, up["n"])]
                self._upload = None
                self.mission_state = mavlink.MISSION_STATE_NOT_STARTED
                self.mav.mission_ack_send(*src, mavlink.MAV_MISSION_ACCEPTED, 0)
        elif kind == "MISSION_REQUEST_LIST":
            self.mav.mission_count_send(*src, len(self.mission) or 1, 0)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = msg.seq
            items = self.mission or [self._home_item()]
            if seq >= len(items):
                self.mav.mission_ack_send(*src, mavlink.MAV_MISSION_INVALID_SEQUENCE, 0)
                return
            it = self._home_item() if seq == 0 else items[seq]
            s, frame, cmd, p1, p2, p3, p4, x, y, z = it
            if kind == "MISSION_REQUEST_INT":
                self.mav.mission_item_int_send(*src, seq, frame, cmd, 0, 1, p1, p2, p3, p4,
                                               x, y, z, 0)
            else:
                self.mav.mission_item_send(*src, seq, frame, cmd, 0, 1, p1, p2, p3, p4,
                                           x / 1e7, y / 1e7, z, 0)
        elif kind == "MISSION_CLEAR_ALL":
            self.mission = []
            self.mission_state = mavlink.MISSION_STATE_NO_MISSION
            self.mav.mission_ack_send(*src, mavlink.MAV_MISSION_ACCEPTED, 0)

    # -- kinematics ----------------------------------------------------------------------
    def _fly(self, dt: float) -> None:
        if self.mode == MODES["AUTO"] and self.armed and \
                self.mission_state == mavlink.MISSION_STATE_ACTIVE:
            self._auto()
        if self.mode == MODES["LAND"] and not self.land_complete:
            self.target = [self.pos[0], self.pos[1], 0.5]
        if self.mode == MODES["RTL"] and self.target is not None and \
                math.dist(self.pos[:2], [0, 0]) < 0.3:
            self.mode = MODES["LAND"]
        if self.target is None or self.land_complete:
            self.vel = [0.0, 0.0, 0.0]
            return
        speed = self.params["WPNAV_SPEED"][1] / 100.0
        err = [t - p for t, p in zip(self.target, self.pos, strict=True)]
        horiz = math.hypot(err[0], err[1])
        step = min(horiz, speed * dt)
        vn = err[0] / horiz * step / dt if horiz > 1e-9 else 0.0
        ve = err[1] / horiz * step / dt if horiz > 1e-9 else 0.0
        vmax = 2.5 if err[2] < 0 else 1.0  # up 2.5 m/s (PILOT_SPEED_UP), down 1 m/s
        vd = max(-vmax, min(vmax, err[2] / dt)) if dt > 0 else 0.0
        self.vel = [vn, ve, vd]
        for i in range(3):
            self.pos[i] += self.vel[i] * dt
        if self.pos[2] >= 0.0:
            self.pos[2] = 0.0
            if self.mode in (MODES["LAND"], MODES["AUTO"]) or err[2] > 0:
                self.land_complete = True
                self.target = None
                if self.mode in (MODES["LAND"], MODES["AUTO"]):
                    self.armed = False  # ArduCopter disarms after an automatic landing
                if self.mode == MODES["AUTO"] and \
                        self.mission_state == mavlink.MISSION_STATE_ACTIVE:
                    self._reached()

    def _auto(self) -> None:
        if self.mission_seq >= len(self.mission):
            self.mission_state = mavlink.MISSION_STATE_COMPLETE
            return
        _s, frame, cmd, _p1, _p2, _p3, _p4, x, y, z = self.mission[self.mission_seq]
        relative = frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            goal = [self.pos[0], self.pos[1], -z if relative else HOME[2] - z]
        elif cmd == mavlink.MAV_CMD_NAV_LAND:  # lands in AUTO, done on touchdown
            goal = [self.pos[0], self.pos[1], 0.5]
            self.target = goal
            return
        elif cmd == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._reached()
            self._set_mode(MODES["RTL"])
            return
        elif cmd == mavlink.MAV_CMD_NAV_WAYPOINT:
            n, e = self._ned(x / 1e7, y / 1e7) if (x or y) else self.pos[:2]
            goal = [n, e, -z if relative else HOME[2] - z]
        else:  # DO_ commands: done at once
            self._reached(report=False)
            return
        self.target = goal
        if math.dist(self.pos, goal) < 0.3:
            self._reached()

    def _reached(self, report: bool = True) -> None:
        if report:
            self.mav.mission_item_reached_send(self.mission_seq)
        self.mission_seq += 1
        if self.mission_seq >= len(self.mission):
            self.mission_state = mavlink.MISSION_STATE_COMPLETE
