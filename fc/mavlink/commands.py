"""The command protocol: COMMAND_LONG / COMMAND_INT -> one COMMAND_ACK each (and SET_MODE).

Rules (docs/MAVLINK.md section 4):

* Exactly one COMMAND_ACK per command, from our compid, ``command`` echoed, addressed to
  the *sender's* ids (MAVSDK drops ACKs addressed to someone else) and unicast to it.
* Accepted targets: ``target_system`` ours or 0, ``target_component`` ours or 0; anything
  else is for another vehicle or component and is ignored without an ACK.
* Retries: MAVSDK and QGC resend a command whose ACK they missed (COMMAND_LONG with
  ``confirmation`` + 1; COMMAND_INT has no such field). A command is a retry when it is
  the same as the *last* command from that sender (command and parameters, confirmation
  aside), that one was ACCEPTED less than ``RETRY_WINDOW_S`` ago, and — for COMMAND_LONG —
  its confirmation is above 0. A retry is answered with the same ACK (and the same reply
  message, for message requests) without executing it again. Anything else is executed:
  a user who sends OFFBOARD, HOLD, OFFBOARD means all three, and a refused command is
  simply executed again, which gives a fresh verdict and cannot have side effects twice.
* Every parameter is checked for finiteness and range *before* use: MAVSDK puts NaN in
  every unused slot, and ``int(nan)`` raises in Python (ArduCopter SITL crashes on it).
  A bad parameter gives MAV_RESULT_DENIED and a STATUSTEXT naming it; nothing raises out.
* Unknown commands are MAV_RESULT_UNSUPPORTED at once (no STATUSTEXT: QGC probes many).

Every refusal reason the flight controller gives is also sent as STATUSTEXT (WARNING).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.streams import ON_REQUEST, STREAMS_BY_ID, StreamScheduler, Telemetry
from fc.mavlink.transport import Source
from fc.modes import FORCE_ARM_MAGIC

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED

#: an identical command this soon after an accepted one is a retry [s wall] (MAVSDK
#: retries 3 x 0.5 s, QGC more slowly)
RETRY_WINDOW_S = 3.0

#: COMMAND_INT frames that carry a global position, and whether z is above home
GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL: False, mavlink.MAV_FRAME_GLOBAL_INT: False,
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: True,
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: True}
INT32_MAX = 2**31 - 1

Reply = tuple[int, str, Callable[[], None] | None]  # result, reason, send after the ACK


@dataclass(slots=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, decoded once.

    For COMMAND_INT, ``p5``/``p6`` are ``x``/``y`` as floats and ``x``/``y`` keep the exact
    integers (lat/lon 1e7); ``frame`` is None for COMMAND_LONG.
    """

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    p5: float
    p6: float
    p7: float
    frame: int | None
    x: int
    y: int
    src: Source


def _int_in(v: float, lo: int, hi: int) -> int | None:
    """``v`` as an int if it is a finite integer in [lo, hi], else None."""
    if not math.isfinite(v) or v != int(v):
        return None
    i = int(v)
    return i if lo <= i <= hi else None


class CommandHandler:
    """Executes commands on the flight controller and acknowledges them.

    Parameters
    ----------
    ep : MavlinkEndpoint
        For ``fc``, ``send``, ``statustext``, ``streams``, ``telemetry``, ``wall_clock``.
    """

    def __init__(self, ep):
        self.ep = ep
        self.fc = ep.fc
        # per sender: its last accepted command (key, time, result, reason, reply)
        self._recent: OrderedDict[tuple, tuple[tuple, float, int, str, Callable | None]] = \
            OrderedDict()
        C = mavlink
        self._table: dict[int, Callable[[Command], Reply]] = {
            C.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            C.MAV_CMD_NAV_TAKEOFF: lambda c: self._fc(self.ep.dialect.takeoff(c)),
            C.MAV_CMD_NAV_LAND: lambda c: self._fc(self.ep.dialect.land()),
            C.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c: self._fc(self.ep.dialect.rtl()),
            C.MAV_CMD_DO_SET_MODE: self._set_mode,
            C.MAV_CMD_MISSION_START: self._mission_start,
            C.MAV_CMD_DO_REPOSITION: self._reposition,
            C.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            C.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            C.MAV_CMD_INJECT_FAILURE: self._inject_failure,
            C.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            C.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            C.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            C.MAV_CMD_GET_HOME_POSITION: lambda c: self._send_after(c, Telemetry.home_position,
                                                                    "HOME_POSITION"),
            C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                lambda c: self._send_after(c, Telemetry.autopilot_version, "AUTOPILOT_VERSION"),
        }

    # -- entry points ------------------------------------------------------------------
    def handle_command_long(self, msg, src: Source) -> None:
        cmd = Command(int(msg.command), msg.param1, msg.param2, msg.param3, msg.param4,
                      msg.param5, msg.param6, msg.param7, None, 0, 0, src)
        # the confirmation byte (offset 32) is left out of the retry key
        self._handle(cmd, msg, ("L", src.raw[:32] + src.raw[33:]),
                     may_be_retry=int(msg.confirmation) > 0)

    def handle_command_int(self, msg, src: Source) -> None:
        cmd = Command(int(msg.command), msg.param1, msg.param2, msg.param3, msg.param4,
                      float(msg.x), float(msg.y), msg.z, int(msg.frame), int(msg.x),
                      int(msg.y), src)
        self._handle(cmd, msg, ("I", src.raw), may_be_retry=True)

    def handle_set_mode(self, msg, src: Source) -> None:
        """SET_MODE (QGC, pymavlink's set_mode): the identity's 32-bit custom_mode; no ACK
        expected (clients watch the HEARTBEAT), so a refusal is reported by STATUSTEXT only."""
        if msg.target_system not in (0, self.ep.sysid):
            self.ep.stats.rx_ignored += 1
            return
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.ep.statustext(mavlink.MAV_SEVERITY_WARNING,
                               "SET_MODE refused: base_mode lacks CUSTOM_MODE_ENABLED")
            return
        result, reason = self.ep.dialect.set_mode_custom(int(msg.custom_mode))
        if int(result) != ACCEPTED:
            self.ep.statustext(mavlink.MAV_SEVERITY_WARNING,
                               reason or f"mode change refused ({int(result)})")

    # -- dispatch ------------------------------------------------------------------------
    def _handle(self, cmd: Command, msg, key_tail: tuple, may_be_retry: bool) -> None:
        ep = self.ep
        if msg.target_system not in (0, ep.sysid) or msg.target_component not in (0, ep.compid):
            ep.stats.rx_ignored += 1
            return
        now = ep.wall_clock()
        sender = (cmd.src.sysid, cmd.src.compid)
        key = (cmd.command,) + key_tail
        cached = self._recent.get(sender)
        if may_be_retry and cached is not None and cached[0] == key and \
                now - cached[1] < RETRY_WINDOW_S:
            _, _, result, reason, after = cached  # a retry: same answer, no second execution
        else:
            try:
                handler = self._table.get(cmd.command)
                if handler is None:
                    result, reason, after = UNSUPPORTED, "", None
                else:
                    result, reason, after = handler(cmd)
            except Exception:  # noqa: BLE001 - a bug must cost one command, not the loop
                ep.note_error(f"command {cmd.command}")
                result, reason, after = FAILED, f"command {cmd.command}: internal error", None
            if result == ACCEPTED:
                self._recent[sender] = (key, now, result, reason, after)
                self._recent.move_to_end(sender)
                while len(self._recent) > 32:
                    self._recent.popitem(last=False)
            else:
                self._recent.pop(sender, None)
        ep.send("COMMAND_ACK", cmd.command, result, 0, 0, cmd.src.sysid, cmd.src.compid,
                dest=cmd.src.dest)
        if reason and result in (DENIED, FAILED, TEMPORARILY_REJECTED, UNSUPPORTED):
            ep.statustext(mavlink.MAV_SEVERITY_WARNING, reason)  # after the ACK: it explains
        if after is not None and result == ACCEPTED:
            after()

    @staticmethod
    def _fc(reply: tuple[int, str]) -> Reply:
        """A flight-controller (mav_result, reason) as a Reply."""
        result, reason = reply
        return int(result), str(reason or ""), None

    # -- vehicle commands ----------------------------------------------------------------
    def _inject_failure(self, c: Command) -> Reply:
        return self._fc(self.fc.cmd_inject_failure(c.p1, c.p2, c.p3))

    def _arm_disarm(self, c: Command) -> Reply:
        if c.p1 not in (0.0, 1.0):  # NaN is in neither
            return DENIED, f"ARM_DISARM: param1 must be 0 or 1, got {c.p1}", None
        return self._fc(self.ep.dialect.arm(c.p1 == 1.0, c.p2 in FORCE_ARM_MAGIC))

    def _set_mode(self, c: Command) -> Reply:
        base = _int_in(c.p1, 0, 255)
        if base is None or not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return DENIED, f"DO_SET_MODE: param1 {c.p1} lacks MAV_MODE_FLAG_CUSTOM_MODE_ENABLED", \
                None
        return self._fc(self.ep.dialect.set_mode(c.p2, c.p3))

    def _mission_start(self, c: Command) -> Reply:
        first = None
        if math.isfinite(c.p1) and c.p1 >= 0:  # negative or NaN: continue where it was
            first = _int_in(c.p1, 0, 65535)
            if first is None:
                return DENIED, f"MISSION_START: first item {c.p1} is not an item index", None
            first = max(0, first - self.ep.dialect.mission_offset)  # ArduPilot: 0 is home
        elif math.isinf(c.p1):
            return DENIED, "MISSION_START: first item is infinite", None
        return self._fc(self.ep.dialect.mission_start(first))

    def _reposition(self, c: Command) -> Reply:
        speed = c.p1 if math.isfinite(c.p1) and c.p1 > 0 else math.nan  # -1: default
        yaw = math.radians(c.p4) if math.isfinite(c.p4) else math.nan
        if math.isinf(c.p4) or math.isinf(c.p1):
            return DENIED, "DO_REPOSITION: infinite speed or yaw", None
        if c.frame is None:  # COMMAND_LONG: lat/lon as float degrees, alt AMSL
            lat, lon, alt = c.p5, c.p6, c.p7
        else:
            if c.frame not in GLOBAL_FRAMES:
                return DENIED, f"DO_REPOSITION: frame {c.frame} not supported (global only)", \
                    None
            if c.x == INT32_MAX and c.y == INT32_MAX:  # "not set" in COMMAND_INT
                lat = lon = math.nan
            else:
                lat, lon = c.x * 1e-7, c.y * 1e-7
            alt = c.p7
            if GLOBAL_FRAMES[c.frame] and math.isfinite(alt):
                alt += self.fc.home[2]
        for name, v, lo, hi in (("latitude", lat, -90.0, 90.0), ("longitude", lon, -180.0, 180.0),
                                ("altitude", alt, -1000.0, 100_000.0)):
            if math.isinf(v) or (math.isfinite(v) and not lo <= v <= hi):
                return DENIED, f"DO_REPOSITION: {name} {v} out of range", None
        if math.isnan(lat) != math.isnan(lon):
            return DENIED, "DO_REPOSITION: latitude and longitude must be both set or both NaN", \
                None
        return self._fc(self.fc.cmd_reposition(lat, lon, alt, yaw, speed))

    def _change_speed(self, c: Command) -> Reply:
        kind = 1 if math.isnan(c.p1) else _int_in(c.p1, 0, 3)
        if kind is None:
            return DENIED, f"DO_CHANGE_SPEED: speed type {c.p1} unknown", None
        if kind > 1:
            return DENIED, "DO_CHANGE_SPEED: climb/descent speed is not supported", None
        if c.p2 == -1.0:  # "no change"
            return ACCEPTED, "", None
        if c.p2 == -2.0:  # "back to default"
            return self._fc(self.fc.cmd_change_speed(float(self.fc.params.get("MPC_XY_CRUISE"))))
        if not math.isfinite(c.p2) or c.p2 < 0:
            return DENIED, f"DO_CHANGE_SPEED: speed {c.p2} m/s invalid", None
        return self._fc(self.fc.cmd_change_speed(float(c.p2)))

    def _set_mission_current(self, c: Command) -> Reply:
        if c.p1 == -1.0:  # -1: keep the current item (restart it)
            seq = int(self.fc.mission.current_seq)
        else:
            seq = _int_in(c.p1, 0, 65535)
            if seq is None:
                return DENIED, f"DO_SET_MISSION_CURRENT: item {c.p1} is not an index", None
            seq = max(0, seq - self.ep.dialect.mission_offset)
        return self._fc(self.fc.cmd_set_mission_current(seq))

    # -- message requests ----------------------------------------------------------------
    def _send_after(self, c: Command, build: Callable[[Telemetry], bytes], name: str) -> Reply:
        ep = self.ep
        dest = c.src.dest
        return ACCEPTED, "", lambda: ep.send_payload(name, build(ep.telemetry), dest=dest)

    def _request_message(self, c: Command) -> Reply:
        msg_id = _int_in(c.p1, 0, 2**24 - 1)
        if msg_id is None:
            return DENIED, f"REQUEST_MESSAGE: message id {c.p1} invalid", None
        spec = STREAMS_BY_ID.get(msg_id)
        if spec is not None:
            return self._send_after(c, spec.build, spec.name)
        if msg_id in ON_REQUEST:
            name = mavlink.mavlink_map[msg_id].msgname
            return self._send_after(c, ON_REQUEST[msg_id], name)
        # COMPONENT_METADATA/INFORMATION, AVAILABLE_MODES ...: not implemented
        return UNSUPPORTED, "", None

    def _set_message_interval(self, c: Command) -> Reply:
        ep = self.ep
        msg_id = _int_in(c.p1, 0, 2**24 - 1)
        if msg_id is None:
            return DENIED, f"SET_MESSAGE_INTERVAL: message id {c.p1} invalid", None
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return DENIED, "SET_MESSAGE_INTERVAL: HEARTBEAT is fixed at 1 Hz", None
        if msg_id not in STREAMS_BY_ID:
            return UNSUPPORTED, "", None
        interval = c.p2
        if not math.isfinite(interval) or (interval < 0 and interval != -1.0) or \
                interval > StreamScheduler.MAX_INTERVAL_US:
            return DENIED, f"SET_MESSAGE_INTERVAL: interval {interval} us invalid", None
        dest = c.src.dest
        # the link it came from only (PX4: per MAVLink instance)
        value = ep.streams_for(dest).set_interval(msg_id, int(round(interval)),
                                                  int(self.fc.time_us), ep.min_stream_interval_us())
        if not ep.dialect.interval_replies_after_ack:
            return ACCEPTED, "", None  # ArduPilot: the ACK only
        return ACCEPTED, "", lambda: ep.send("MESSAGE_INTERVAL", msg_id, value or -1, dest=dest)

    def _get_message_interval(self, c: Command) -> Reply:
        ep = self.ep
        msg_id = _int_in(c.p1, 0, 2**24 - 1)
        if msg_id is None:
            return DENIED, f"GET_MESSAGE_INTERVAL: message id {c.p1} invalid", None
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            value = 1_000_000
        else:
            interval = ep.link_streams.get(c.src.dest, ep.streams).interval_of(msg_id)
            # MESSAGE_INTERVAL.interval_us: -1 = off, 0 = not available
            value = 0 if interval is None else interval if interval > 0 else -1
        dest = c.src.dest
        if not ep.dialect.interval_replies_after_ack:
            # GCS_MAVLINK::handle_command_get_message_interval sends MESSAGE_INTERVAL before
            # its ACK, FAILED for a message it does not know
            ep.send("MESSAGE_INTERVAL", msg_id, value, dest=dest)
            return (ACCEPTED if value else FAILED), "", None
        return ACCEPTED, "", lambda: ep.send("MESSAGE_INTERVAL", msg_id, value, dest=dest)

