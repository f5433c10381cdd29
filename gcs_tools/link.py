"""A small MAVLink client for one vehicle, on top of pymavlink: the ground side of quadfc.

One URL picks the transport, as pymavlink's ``mavlink_connection`` (``udpin:127.0.0.1:14550``
listens where the vehicle sends, the default; ``udpout:HOST:PORT``, ``tcp:HOST:PORT``,
serial devices work too). Every call that waits has a timeout (``time.monotonic``), and
failures raise typed exceptions (:mod:`gcs_tools.errors`)::

    from gcs_tools.link import Vehicle

    with Vehicle.connect("udpin:127.0.0.1:14550", timeout_s=10) as v:
        v.arm()
        v.takeoff(5.0)                      # [m above home]
        v.wait_altitude(5.0, tol_m=0.3, timeout_s=30)
        v.param_set("MPC_XY_CRUISE", 3.0)
        v.land()

While any call waits, the link keeps sending the ground station's HEARTBEAT (1 Hz): the
vehicle's link-loss failsafe watches it, as PX4's does.

MAVLink 2 signing: ``Vehicle(url, signing_key=KEY)`` (32 bytes) signs everything sent and
accepts from the vehicle only correctly signed frames (and unsigned RADIO_STATUS). Without
the argument the key file of :func:`set_default_signing_key_file` or
``$QUADFC_SIGNING_KEY_FILE`` is used, if any (the CLI's ``--signing-key-file``).

Only MAVLink goes between this module and the vehicle; it never imports the vehicle's code.
"""

from __future__ import annotations

import dataclasses
import errno
import math
import os
import socket
import struct
import sys
import time
from collections import defaultdict, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from gcs_tools import dialect as dialects
from gcs_tools import missionfile as mf
from gcs_tools.errors import (
    CommandRejected,
    LinkError,
    MissionRejected,
    NotReached,
    NoVehicle,
    ParamError,
    Timeout,
)
from gcs_tools.geo import ned_to_geodetic
from gcs_tools.missionfile import MissionItem

os.environ.setdefault("MAVLINK20", "1")  # speak MAVLink 2 from the first message
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

DEFAULT_URL = "udpin:127.0.0.1:14550"
#: COMPONENT_ARM_DISARM param2 that skips the checks (MAVLink's MAV_CMD description; PX4
#: commander and ArduPilot AP_Arming both test for it); pymavlink has no name for it
FORCE_ARM = 21196.0
DEFAULT_TAKEOFF_ALT_M = 2.5  # PX4's MIS_TAKEOFF_ALT default, when the vehicle has none

#: telemetry the tools read, and the rate [Hz, vehicle time] they ask for from a vehicle
#: that streams nothing until asked (ArduPilot); QGroundControl's ArduPilot rates are alike
TELEMETRY_HZ = {"SYS_STATUS": 2.0, "EXTENDED_SYS_STATE": 2.0, "MISSION_CURRENT": 2.0,
                "GLOBAL_POSITION_INT": 10.0, "LOCAL_POSITION_NED": 10.0, "ATTITUDE": 10.0}
GCS_SYSID, GCS_COMPID = 255, 190  # QGroundControl's identity

# MAV_PARAM_TYPE -> struct code of the bytewise encoding (PX4: the value's bytes in the float)
PARAM_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8: "B", mavlink.MAV_PARAM_TYPE_INT8: "b",
               mavlink.MAV_PARAM_TYPE_UINT16: "H", mavlink.MAV_PARAM_TYPE_INT16: "h",
               mavlink.MAV_PARAM_TYPE_UINT32: "I", mavlink.MAV_PARAM_TYPE_INT32: "i",
               mavlink.MAV_PARAM_TYPE_REAL32: "f"}
PARAM_TYPE_NAMES = {t: mavlink.enums["MAV_PARAM_TYPE"][t].name.removeprefix("MAV_PARAM_TYPE_")
                    for t in PARAM_TYPES}
REAL32, INT32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
BYTEWISE, C_CAST = dialects.BYTEWISE, dialects.C_CAST

MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS = mavlink.MAV_RESULT_ACCEPTED, \
    mavlink.MAV_RESULT_IN_PROGRESS


def raw_payload(msg) -> bytes:
    """The message's payload bytes as received, zero-extended to its full length
    (MAVLink 2 trims trailing zeros).

    Read from the frame itself: pymavlink 2.4.50's ``get_payload()`` of a received
    MAVLink 2 message starts 4 bytes early (it slices at the v1 header length, 6, not 10).
    """
    buf = bytes(msg.get_msgbuf())
    header = 10 if buf[:1] == b"\xfd" else 6
    payload = buf[header:header + buf[1]]
    size = msg.unpacker.size
    return payload + bytes(max(0, size - len(payload)))


def decode_param_value(msg, encoding: str = BYTEWISE) -> float | int:
    """PARAM_VALUE's value: REAL32 as float; integer types decoded bytewise (PX4: the
    integer's bytes in the float field) or, with ``encoding`` C_CAST (ArduPilot), as the
    float's value (the integer cast to float, exact up to 2**24)."""
    ptype = int(msg.param_type)
    code = PARAM_TYPES.get(ptype)
    if code is None or code == "f":
        return float(msg.param_value)
    if encoding == C_CAST:
        value = float(msg.param_value)
        return int(round(value)) if math.isfinite(value) else value
    raw = raw_payload(msg)[:4]
    return struct.unpack("<" + code, raw[:struct.calcsize(code)])[0]


def encode_param_value(name: str, value: float | int, ptype: int, encoding: str) -> bytes:
    """The 4 bytes of PARAM_SET.param_value that carry ``value`` exactly, or ParamError.

    Bytewise: the integer's bytes (exact for every value of the type). C cast: the value
    as a float32, which carries every integer up to 2**24 exactly; a larger one that would
    arrive as another number is refused rather than written.
    """
    code = PARAM_TYPES.get(ptype)
    if code is None:
        raise ParamError(f"{name}: parameter type {ptype} not supported")
    if code == "f":
        return struct.pack("<f", float(value))
    if float(value) != int(value):
        raise ParamError(f"{name}: {value} is not an integer ({PARAM_TYPE_NAMES[ptype]})")
    value = int(value)
    size = struct.calcsize(code)
    lo, hi = (0, 2 ** (8 * size) - 1) if code.isupper() else \
        (-(2 ** (8 * size - 1)), 2 ** (8 * size - 1) - 1)
    if not lo <= value <= hi:
        raise ParamError(f"{name}: {value} outside the range of {PARAM_TYPE_NAMES[ptype]} "
                         f"[{lo}, {hi}]")
    if encoding == C_CAST:
        if float32(value) != value:
            raise ParamError(f"{name}: {value} cannot be sent exactly: the vehicle takes "
                             "integers cast to float (C cast), exact only up to 2**24 = "
                             f"16777216; the nearest it would get is {int(float32(value))}")
        return struct.pack("<f", float(value))
    return struct.pack("<" + code, value).ljust(4, b"\x00")


def param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def float32(x: float) -> float:
    """``x`` as the nearest float32 (what survives a MAVLink float field)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


@dataclass
class Param:
    """A parameter as the vehicle reported it."""

    name: str
    value: float | int
    type: int
    index: int = -1

    @property
    def type_name(self) -> str:
        return PARAM_TYPE_NAMES.get(self.type, str(self.type))


@dataclass
class VehicleState:
    """What the latest telemetry says (None: not heard yet). Units in the names."""

    sysid: int = 0
    compid: int = 0
    autopilot: int | None = None
    mav_type: int | None = None
    armed: bool = False
    #: the mode in the vehicle's dialect: (main, sub) on PX4, the mode number on ArduPilot
    mode: tuple[int, int] | int = (0, 0)
    custom_mode: int = 0  # HEARTBEAT.custom_mode as sent
    system_status: int | None = None
    landed_state: int | None = None
    landed_state_s: float | None = None  # monotonic time of the last EXTENDED_SYS_STATE
    battery_v: float | None = None
    battery_pct: int | None = None
    load_pct: float | None = None
    pos_ned_m: tuple[float, float, float] | None = None
    vel_ned_m_s: tuple[float, float, float] | None = None
    attitude_rad: tuple[float, float, float] | None = None  # roll, pitch, yaw
    global_pos: tuple[float, float, float, float] | None = None  # lat, lon, AMSL, rel [deg,m]
    home: tuple[float, float, float] | None = None  # lat, lon [deg], alt AMSL [m]
    mission_seq: int | None = None
    mission_total: int | None = None
    mission_state: int | None = None
    reached: set[int] = field(default_factory=set)
    named: dict[str, float] = field(default_factory=dict)  # NAMED_VALUE_FLOAT
    time_boot_ms: int | None = None
    last_heartbeat_s: float | None = None  # monotonic
    #: how this autopilot speaks (from HEARTBEAT.autopilot)
    dialect: dialects.Dialect = field(default_factory=dialects.Dialect, repr=False)

    @property
    def mode_name(self) -> str:
        return self.dialect.mode_name(self.mode)

    @property
    def altitude_m(self) -> float | None:
        """Height above home [m] (LOCAL_POSITION_NED, else GLOBAL_POSITION_INT's relative)."""
        if self.pos_ned_m is not None:
            return -self.pos_ned_m[2]
        return None if self.global_pos is None else self.global_pos[3]

    @property
    def landed(self) -> bool | None:
        """On the ground? (None: nothing heard that says.)

        EXTENDED_SYS_STATE's landed state while it streams (heard within 3 s). Without it
        (ArduCopter sends it only when asked for by SET_MESSAGE_INTERVAL), the HEARTBEAT:
        ArduCopter reports system_status STANDBY once landed (``land_complete``) and
        disarms after an automatic landing; either counts when the height above home, if
        known, is below 1 m (a vehicle disarmed in the air has not landed).
        """
        fresh = self.landed_state_s is not None and \
            time.monotonic() - self.landed_state_s < 3.0
        if fresh and self.landed_state != mavlink.MAV_LANDED_STATE_UNDEFINED:
            return self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.system_status is None:
            return None
        grounded = not self.armed or self.system_status == mavlink.MAV_STATE_STANDBY
        alt = self.altitude_m
        return grounded and (alt is None or alt < 1.0)


class RateMeter:
    """Message rates per type over a sliding window [Hz] (arrival, monotonic time)."""

    def __init__(self, window_s: float = 3.0):
        self.window_s = window_s
        self._times: dict[str, deque] = defaultdict(deque)
        self.counts: dict[str, int] = defaultdict(int)

    def add(self, name: str, t: float) -> None:
        q = self._times[name]
        q.append(t)
        self.counts[name] += 1
        while q and t - q[0] > self.window_s:
            q.popleft()

    def rates(self, now: float | None = None) -> dict[str, float]:
        now = time.monotonic() if now is None else now
        out = {}
        for name, q in self._times.items():
            while q and now - q[0] > self.window_s:
                q.popleft()
            if len(q) >= 2:
                span = max(now - q[0], q[-1] - q[0])
                out[name] = (len(q) - 1) / span if span > 0 else 0.0
            elif q:
                out[name] = 1.0 / self.window_s
        return dict(sorted(out.items()))


def check_udp_port_free(host: str, port: int) -> None:
    """Refuse a UDP port another program already listens on (its traffic would be split).

    pymavlink binds ``udpin`` ports with SO_REUSEADDR; two listeners (MAVProxy and this
    tool, say) would then each get part of the vehicle's messages. A probe bind without
    SO_REUSEADDR fails when anyone holds the port.
    """
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(f"UDP port {host}:{port} is already in use by another program "
                            "(a ground station or MAVProxy?); it would split the vehicle's "
                            "traffic. Stop it, or have the vehicle send to another port "
                            "(python -m fc --out udp:127.0.0.1:PORT) and use udpin:...:PORT"
                            ) from None
        raise LinkError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    finally:
        probe.close()


#: the key every Vehicle signs with unless told otherwise (see set_default_signing_key_file)
_default_signing_key: bytes | None = None
#: message ids accepted unsigned while signing (radio modems inject them): RADIO_STATUS,
#: RADIO (ArduPilot); as the vehicle and MAVProxy
UNSIGNED_ALLOWED = frozenset({109, 166})


def set_default_signing_key_file(path) -> None:
    """Sign every later :class:`Vehicle` with the key in ``path`` (None: stop)."""
    global _default_signing_key
    from gcs_tools.signing import load_key_file  # noqa: PLC0415

    _default_signing_key = None if path is None else load_key_file(path)


def _resolve_signing_key(key):
    if key is not None:
        return key or None  # b"" / False: explicitly unsigned
    if _default_signing_key is not None:
        return _default_signing_key
    env = os.environ.get("QUADFC_SIGNING_KEY_FILE")
    if env:
        from gcs_tools.signing import load_key_file  # noqa: PLC0415

        return load_key_file(env)
    return None


def _open(url: str, source_system: int, source_component: int):
    """pymavlink connection for ``url``, with usable error messages."""
    if url.startswith("udpin:") or url.startswith("udp:"):
        body = url.split(":", 1)[1]
        host, _, port = body.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise LinkError(f"bad URL {url!r}: expected udpin:HOST:PORT")
        check_udp_port_free(host, int(port))
    try:
        return mavutil.mavlink_connection(url, source_system=source_system,
                                          source_component=source_component, autoreconnect=True)
    except (OSError, ValueError) as exc:
        raise LinkError(f"cannot open {url!r}: {exc}") from None


class Vehicle:
    """A MAVLink connection to one vehicle (the first autopilot that heartbeats, or ``sysid``).

    Parameters
    ----------
    url : str
        pymavlink connection string; default ``udpin:127.0.0.1:14550``.
    sysid : int, optional
        Talk to this system id only (several vehicles on one port).
    source_system, source_component : int
        Our MAVLink identity (default 255/190, as QGroundControl).
    heartbeat_hz : float
        Ground-station HEARTBEAT rate while waiting (0 = none).
    signing_key : bytes, optional
        MAVLink 2 signing key (32 bytes); default: the process default or
        ``$QUADFC_SIGNING_KEY_FILE``; ``b""`` forces an unsigned link.
    """

    def __init__(self, url: str = DEFAULT_URL, *, sysid: int | None = None,
                 source_system: int = GCS_SYSID, source_component: int = GCS_COMPID,
                 heartbeat_hz: float = 1.0, signing_key: bytes | None = None):
        self.url = url
        key = _resolve_signing_key(signing_key)
        self.conn = _open(url, source_system, source_component)
        wire = getattr(sys.modules.get(type(self.conn.mav).__module__), "WIRE_PROTOCOL_VERSION",
                       "2.0")
        if wire != "2.0":
            # pymavlink picks its dialect when first imported: imported before
            # MAVLINK20 was set (a script's own `from pymavlink import mavutil`), it speaks
            # MAVLink 1 without the extension fields the tools send. Use MAVLink 2.
            self.conn.mav = ardupilotmega.MAVLink(self.conn, srcSystem=source_system,
                                                  srcComponent=source_component)
            self.conn.mav.robust_parsing = True
        self.mav = self.conn.mav
        self.signing_key = key
        if key is not None:
            if len(key) != 32:
                self.conn.close()
                raise ValueError(f"a MAVLink signing key has 32 bytes, got {len(key)}")
            self.conn.setup_signing(bytes(key), sign_outgoing=True, link_id=0,
                                    allow_unsigned_callback=lambda _mav, msg_id:
                                    msg_id in UNSIGNED_ALLOWED)
        self.source_system, self.source_component = source_system, source_component
        self.want_sysid = sysid
        self.state = VehicleState()
        self.rates = RateMeter()
        self.last: dict[str, object] = {}  # latest message of each type from the vehicle
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.listeners: list[Callable[[object], None]] = []  # every message received
        #: called with time.monotonic() whenever the link waits (>= 20 Hz): setpoint streams
        self.periodic: list[Callable[[float], None]] = []
        self.on_statustext: Callable[[int, str], None] | None = None
        self.heartbeat_period_s = 1.0 / heartbeat_hz if heartbeat_hz > 0 else math.inf
        self._next_heartbeat_s = 0.0
        self._params: dict[str, Param] = {}
        self._param_encoding: str | None = None
        self.capabilities: int | None = None  # AUTOPILOT_VERSION.capabilities, once asked
        self._chunks: dict[int, dict[int, str]] = {}  # STATUSTEXT id -> chunk_seq -> text
        self._clock: deque[tuple[float, int]] = deque()  # (wall s, time_boot_ms), last 3 s
        #: oddities of the vehicle seen on this link (e.g. an ACK without the effect)
        self.warnings: list[str] = []
        #: how each message of :meth:`request_streams` was obtained
        self.streams: dict[str, str] = {}
        #: home as ArduPilot's mission item 0 said it in the last download
        self.mission_home: tuple[float, float, float] | None = None
        self.uploaded_items: list[MissionItem] = []

    # -- lifetime ----------------------------------------------------------------------
    @classmethod
    def connect(cls, url: str = DEFAULT_URL, timeout_s: float = 10.0, *,
                request_streams: bool = True, **kwargs) -> Vehicle:
        """Open ``url`` and wait for the vehicle's heartbeat; raises NoVehicle.

        A vehicle that streams nothing until asked (ArduPilot) is asked for the telemetry
        the tools read (:meth:`request_streams`) unless ``request_streams`` is False.
        """
        vehicle = cls(url, **kwargs)
        try:
            vehicle.wait_heartbeat(timeout_s)
            if vehicle.signing_key is None and vehicle.mav.signing.sig_count:
                note = ("the vehicle signs its frames (MAVLink 2 signing): without its key "
                        "(--signing-key-file) nothing we send will be obeyed")
                vehicle.warnings.append(note)
                print(f"warning: {note}", file=sys.stderr)
            if request_streams and not vehicle.dialect.streams_by_default:
                vehicle.request_streams()
            # the basics most calls look at (vehicle clock, landed state), softly
            basics = [n for n in ("LOCAL_POSITION_NED", "EXTENDED_SYS_STATE")
                      if vehicle.expects(n)]
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and not all(n in vehicle.last for n in basics):
                vehicle.recv(None, 0.1)
        except BaseException:
            vehicle.close()
            raise
        return vehicle

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> Vehicle:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def vehicle_clock_speed(self) -> float | None:
        """Vehicle seconds per wall second over the last 3 s (an emulator's --speedup)."""
        if len(self._clock) < 2:
            return None
        (w0, b0), (w1, b1) = self._clock[0], self._clock[-1]
        if w1 - w0 < 0.5:  # shorter spans are dominated by socket-buffer bursts
            return None
        return ((b1 - b0) & 0xFFFFFFFF) / 1000.0 / (w1 - w0)

    @property
    def target_system(self) -> int:
        return self.state.sysid

    @property
    def target_component(self) -> int:
        return self.state.compid or 1

    # -- receiving -----------------------------------------------------------------------
    def _service(self) -> None:
        now = time.monotonic()
        for fn in self.periodic:
            fn(now)
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + self.heartbeat_period_s
            self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                    0, 0, mavlink.MAV_STATE_ACTIVE)

    def _is_vehicle_heartbeat(self, msg) -> bool:
        if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            return False
        if self.want_sysid is not None:
            return msg.get_srcSystem() == self.want_sysid
        return msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1

    def _on_message(self, msg) -> bool:
        """Update the state from one message; True if it came from our vehicle."""
        for fn in self.listeners:
            fn(msg)
        name = msg.get_type()
        st = self.state
        if not st.sysid:
            if name == "HEARTBEAT" and self._is_vehicle_heartbeat(msg):
                st.sysid, st.compid = msg.get_srcSystem(), msg.get_srcComponent()
            else:
                return False
        if msg.get_srcSystem() != st.sysid:
            return False
        now = time.monotonic()
        self.rates.add(name, now)
        self.last[name] = msg
        if name == "HEARTBEAT":
            if msg.get_srcComponent() != st.compid:
                return True
            if (msg.autopilot, msg.type) != (st.autopilot, st.mav_type):
                st.dialect = dialects.for_heartbeat(msg.autopilot, msg.type)
            st.autopilot, st.mav_type = msg.autopilot, msg.type
            st.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            st.custom_mode = int(msg.custom_mode)
            st.mode = st.dialect.mode_key(msg.custom_mode)
            st.system_status = msg.system_status
            st.last_heartbeat_s = now
        elif name == "SYS_STATUS":
            st.battery_v = msg.voltage_battery / 1000.0 if msg.voltage_battery != 0xFFFF else None
            st.battery_pct = msg.battery_remaining if msg.battery_remaining >= 0 else None
            st.load_pct = msg.load / 10.0
        elif name == "EXTENDED_SYS_STATE":
            st.landed_state = msg.landed_state
            st.landed_state_s = now
        elif name == "LOCAL_POSITION_NED":
            st.pos_ned_m = (msg.x, msg.y, msg.z)
            st.vel_ned_m_s = (msg.vx, msg.vy, msg.vz)
            st.time_boot_ms = msg.time_boot_ms
            clock = self._clock
            clock.append((now, msg.time_boot_ms))
            while len(clock) > 2 and now - clock[0][0] > 3.0:
                clock.popleft()
        elif name == "ATTITUDE":
            st.attitude_rad = (msg.roll, msg.pitch, msg.yaw)
        elif name == "GLOBAL_POSITION_INT":
            st.global_pos = (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0,
                             msg.relative_alt / 1000.0)
        elif name == "HOME_POSITION":
            st.home = (msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
        elif name == "MISSION_CURRENT":
            st.mission_seq, st.mission_total = msg.seq, msg.total
            st.mission_state = getattr(msg, "mission_state", None)
        elif name == "MISSION_ITEM_REACHED":
            st.reached.add(int(msg.seq))
        elif name == "AUTOPILOT_VERSION":
            self.capabilities = int(msg.capabilities)
            self._param_encoding = dialects.encoding_from_capabilities(self.capabilities,
                                                                       st.dialect)
        elif name == "NAMED_VALUE_FLOAT":
            st.named[param_name(msg.name)] = float(msg.value)
        elif name == "STATUSTEXT":
            text = self._statustext(msg)
            if text is not None:
                self.statustexts.append((now, int(msg.severity), text))
                if self.on_statustext is not None:
                    self.on_statustext(int(msg.severity), text)
        return True

    def _statustext(self, msg) -> str | None:
        """The text of a STATUSTEXT, or None while a chunked one (id != 0) is incomplete.

        A text longer than 50 characters comes in chunks sharing ``id``; the last one is
        shorter than 50 (NUL-terminated).
        """
        raw = msg.text if isinstance(msg.text, bytes) else msg.text.encode("utf-8", "replace")
        part = raw.split(b"\x00", 1)[0].decode("utf-8", "replace")
        ident = int(getattr(msg, "id", 0) or 0)
        if ident == 0:
            return part
        chunks = self._chunks.setdefault(ident, {})
        chunks[int(msg.chunk_seq)] = part
        if len(part) == 50:
            return None
        del self._chunks[ident]
        return "".join(chunks[k] for k in sorted(chunks))

    def recv(self, types: str | Iterable[str] | None = None, timeout_s: float = 1.0,
             condition: Callable[[object], bool] | None = None):
        """Next message from the vehicle of ``types`` satisfying ``condition``, or None.

        Every message received meanwhile updates :attr:`state` (and the listeners).
        """
        if isinstance(types, str):
            types = {types}
        elif types is not None:
            types = set(types)
        deadline = time.monotonic() + timeout_s
        while True:
            self._service()
            msg = self.conn.recv_msg()
            if msg is not None:
                if msg.get_type() == "BAD_DATA":
                    continue
                if not self._on_message(msg):
                    continue
                if (types is None or msg.get_type() in types) and \
                        (condition is None or condition(msg)):
                    return msg
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self.conn.select(min(remaining, 0.05))

    def wait(self, types: str | Iterable[str], timeout_s: float,
             condition: Callable[[object], bool] | None = None, what: str | None = None):
        """Like :meth:`recv`, but raises Timeout (``what`` names what was awaited)."""
        msg = self.recv(types, timeout_s, condition)
        if msg is None:
            raise Timeout(f"no {what or types} from the vehicle within {timeout_s:g} s")
        return msg

    def pump(self, duration_s: float) -> None:
        """Process incoming messages for ``duration_s`` (keeps state and heartbeats fresh)."""
        deadline = time.monotonic() + duration_s
        while (remaining := deadline - time.monotonic()) > 0:
            self.recv(None, remaining, condition=lambda _m: False)

    def wait_until(self, predicate: Callable[[VehicleState], bool], timeout_s: float,
                   what: str, limit_s: float | None = None) -> VehicleState:
        """Process messages until ``predicate(state)`` holds; raises NotReached (NoVehicle
        if the vehicle's heartbeat stops meanwhile)."""
        deadline = time.monotonic() + timeout_s
        while not predicate(self.state):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                limit = timeout_s if limit_s is None else limit_s
                raise NotReached(f"{what}: not within {limit:g} s")
            self.recv(None, min(remaining, 0.2), condition=lambda _m: predicate(self.state))
            self.check_link()
        return self.state

    def check_link(self, lost_after_s: float = 3.0) -> None:
        """Raise NoVehicle when the vehicle's HEARTBEAT stopped (MAVSDK's 3 s rule)."""
        last = self.state.last_heartbeat_s
        if last is not None and time.monotonic() - last > lost_after_s:
            raise NoVehicle(f"vehicle {self.state.sysid} lost: no HEARTBEAT for "
                            f"{time.monotonic() - last:.1f} s")

    def wait_heartbeat(self, timeout_s: float = 10.0):
        """Wait for the vehicle's HEARTBEAT; raises NoVehicle."""
        msg = self.recv("HEARTBEAT", timeout_s,
                        condition=lambda m: self.state.sysid and
                        m.get_srcComponent() == self.state.compid)
        if msg is None:
            where = self.url
            signing = self.mav.signing
            if self.signing_key is not None and signing.reject_count:
                hint = (f"{signing.reject_count} frames refused: the vehicle sends unsigned "
                        "or with another key (started with the same --signing-key-file?)")
            elif self.signing_key is None and signing.sig_count:
                hint = ("the vehicle signs its frames: it uses a signing key "
                        "(give --signing-key-file)")
            else:
                hint = ("is the emulator running and sending here? python -m fc --out "
                        "udp:HOST:PORT")
            raise NoVehicle(f"no vehicle heartbeat on {where} within {timeout_s:g} s ({hint})")
        return msg

    # -- sending -------------------------------------------------------------------------
    def _reason_since(self, t0: float) -> str:
        texts = [text for t, sev, text in self.statustexts
                 if t >= t0 and sev <= mavlink.MAV_SEVERITY_WARNING]
        return texts[-1] if texts else ""

    def _await_ack(self, command: int, timeout_s: float):
        return self.recv("COMMAND_ACK", timeout_s, condition=lambda m: m.command == command and
                         m.target_system in (0, self.source_system))

    def command(self, command: int, *, param1: float = 0.0, param2: float = 0.0,
                param3: float = 0.0, param4: float = 0.0, param5: float = 0.0,
                param6: float = 0.0, param7: float = 0.0, timeout_s: float = 1.0,
                retries: int = 3, check: bool = True, name: str | None = None) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; return the MAV_RESULT.

        Resends up to ``retries`` times (``confirmation`` counting up) when no ACK arrives
        within ``timeout_s``; an IN_PROGRESS ACK extends the wait. With ``check`` (default)
        a result other than ACCEPTED raises :class:`CommandRejected` (with the vehicle's
        STATUSTEXT reason); no ACK at all raises :class:`Timeout`.
        """
        name = name or _command_name(command)
        params = (param1, param2, param3, param4, param5, param6, param7)
        t0 = time.monotonic()
        for confirmation in range(retries + 1):
            self.mav.command_long_send(self.target_system, self.target_component, command,
                                       confirmation, *params)
            ack = self._await_ack(command, timeout_s)
            while ack is not None and ack.result == MAV_RESULT_IN_PROGRESS:
                ack = self._await_ack(command, max(timeout_s, 3.0))
            if ack is not None:
                return self._result(command, int(ack.result), name, t0, check)
        raise Timeout(f"{name}: no COMMAND_ACK after {retries + 1} attempts of "
                      f"{timeout_s:g} s")

    def command_int(self, command: int, frame: int, *, param1: float = 0.0,
                    param2: float = 0.0, param3: float = 0.0, param4: float = 0.0, x: int = 0,
                    y: int = 0, z: float = 0.0, timeout_s: float = 1.0, retries: int = 3,
                    check: bool = True, name: str | None = None) -> int:
        """Send COMMAND_INT (positions as int lat/lon 1e7) and wait for its ACK."""
        name = name or _command_name(command)
        t0 = time.monotonic()
        for _ in range(retries + 1):
            self.mav.command_int_send(self.target_system, self.target_component, frame,
                                      command, 0, 0, param1, param2, param3, param4, int(x),
                                      int(y), z)
            ack = self._await_ack(command, timeout_s)
            if ack is not None:
                return self._result(command, int(ack.result), name, t0, check)
        raise Timeout(f"{name}: no COMMAND_ACK after {retries + 1} attempts of "
                      f"{timeout_s:g} s")

    def _result(self, command: int, result: int, name: str, t0: float, check: bool) -> int:
        if result != MAV_RESULT_ACCEPTED and check:
            self.pump(0.05)  # the STATUSTEXT with the reason may trail the ACK
            raise CommandRejected(command, result, name, self._reason_since(t0))
        return result

    # -- vehicle actions -----------------------------------------------------------------
    def set_mode(self, mode, *, timeout_s: float = 1.0, wait_heartbeat_s: float = 3.0) -> None:
        """Switch mode with DO_SET_MODE and wait for the HEARTBEAT to show it.

        ``mode``: a name in the vehicle's dialect (PX4 ``HOLD``, ArduCopter ``GUIDED``), a
        number (PX4 ``main`` / ``main,sub``, ArduCopter's mode number), or a mode key
        (:attr:`VehicleState.mode`).
        """
        d = self.dialect
        key = d.parse_mode(mode) if isinstance(mode, str) else mode
        p2, p3 = d.set_mode_params(key)
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | \
            (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.state.armed else 0)
        self.command(mavlink.MAV_CMD_DO_SET_MODE, param1=base, param2=p2, param3=p3,
                     timeout_s=timeout_s, name=f"set mode {d.mode_name(key)}")
        if wait_heartbeat_s <= 0:
            return
        self.wait_until(lambda s: d.shows_mode(s.mode, key), wait_heartbeat_s,
                        f"HEARTBEAT showing {d.mode_name(key)}")

    def mode_for(self, role: str):
        """The mode key this vehicle uses for ``role`` (dialect.ROLES: takeoff, hold,
        mission, offboard, rtl, land)."""
        return self.dialect.mode_for(role)

    def in_mode(self, role: str) -> bool:
        return self.state.mode == self.dialect.mode_for(role)

    def arm(self, force: bool = False, *, timeout_s: float = 1.0) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, param1=1.0,
                     param2=FORCE_ARM if force else 0.0, timeout_s=timeout_s, name="arm")
        self.wait_until(lambda s: s.armed, 3.0, "HEARTBEAT showing armed")

    def disarm(self, force: bool = False, *, timeout_s: float = 1.0) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, param1=0.0,
                     param2=FORCE_ARM if force else 0.0, timeout_s=timeout_s, name="disarm")
        self.wait_until(lambda s: not s.armed, 3.0, "HEARTBEAT showing disarmed")

    def default_takeoff_alt_m(self) -> float:
        """The vehicle's own takeoff altitude [m above home]: PX4 MIS_TAKEOFF_ALT [m],
        ArduCopter PILOT_TKOFF_ALT [cm]; 2.5 m (PX4's default) if it has none or 0."""
        name, scale = self.dialect.takeoff_alt_param
        try:
            alt = float(self.param_get(name).value) * scale
        except (ParamError, Timeout):
            alt = 0.0
        return alt if alt > 0 else DEFAULT_TAKEOFF_ALT_M

    def takeoff(self, alt_m: float | None = None, *, timeout_s: float = 1.0) -> None:
        """NAV_TAKEOFF to ``alt_m`` above home (None: the vehicle's default).

        A disarmed vehicle is armed first (as QGroundControl's takeoff does), so a takeoff
        step means the same on both autopilots. PX4: param7 AMSL (home's altitude +
        ``alt_m``, as QGC), in the current mode. ArduCopter: NAV_TAKEOFF is obeyed only
        armed and in GUIDED (or LOITER, POSHOLD), and param7 is above home, so the vehicle
        is switched to GUIDED before arming (MAVProxy's ``mode guided; arm throttle;
        takeoff``).
        """
        d = self.dialect
        if d.takeoff_relative:
            p7 = float(alt_m) if alt_m is not None else self.default_takeoff_alt_m()
            if not self.in_mode("takeoff"):
                self.set_mode(self.mode_for("takeoff"), timeout_s=timeout_s)
        elif alt_m is None:
            p7 = math.nan
        else:
            p7 = self.home(timeout_s=max(timeout_s, 3.0))[2] + float(alt_m)  # AMSL, as QGC
        if not self.state.armed:
            self.arm(timeout_s=timeout_s)
        self.command(mavlink.MAV_CMD_NAV_TAKEOFF, param1=-1.0, param4=math.nan,
                     param5=math.nan, param6=math.nan, param7=p7, timeout_s=timeout_s,
                     name="takeoff")

    def wait_takeoff_done(self, alt_m: float, *, tol_m: float, timeout_s: float,
                          limit_s: float | None = None) -> None:
        """Wait until at ``alt_m`` ± ``tol_m`` above home and (PX4) out of TAKEOFF mode."""
        t0 = time.monotonic()
        self.wait_altitude(alt_m, tol_m=tol_m, timeout_s=timeout_s, limit_s=limit_s)
        if self.dialect.takeoff_mode_ends:
            left = max(0.1, timeout_s - (time.monotonic() - t0))
            self.wait_until(lambda s: s.mode != self.mode_for("takeoff"), left,
                            "takeoff finished (HOLD)", limit_s)

    def land(self, *, timeout_s: float = 1.0) -> None:
        self.command(mavlink.MAV_CMD_NAV_LAND, param4=math.nan, param5=math.nan,
                     param6=math.nan, param7=math.nan, timeout_s=timeout_s, name="land")

    def rtl(self, *, timeout_s: float = 1.0) -> None:
        self.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, timeout_s=timeout_s, name="RTL")

    def goto(self, north_m: float, east_m: float, up_m: float, *, yaw_deg: float = math.nan,
             speed_m_s: float = -1.0, timeout_s: float = 1.0) -> None:
        """Fly to a point in metres from home and hold there (DO_REPOSITION, COMMAND_INT)."""
        home = self.home(timeout_s=max(timeout_s, 3.0))
        lat, lon, _ = ned_to_geodetic(home, north_m, east_m, -up_m)
        self.command_int(mavlink.MAV_CMD_DO_REPOSITION,
                         mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param1=speed_m_s,
                         param2=1.0, param3=0.0, param4=yaw_deg, x=int(round(lat * 1e7)),
                         y=int(round(lon * 1e7)), z=float(up_m), timeout_s=timeout_s,
                         name="goto")

    def wait_altitude(self, alt_m: float, *, tol_m: float = 0.3, timeout_s: float = 30.0,
                      limit_s: float | None = None) -> None:
        self.wait_until(lambda s: s.altitude_m is not None and abs(s.altitude_m - alt_m) <= tol_m,
                        timeout_s, f"altitude {alt_m:g} m ± {tol_m:g}", limit_s)

    def wait_position(self, north_m: float, east_m: float, up_m: float, *, radius_m: float = 0.5,
                      timeout_s: float = 30.0, limit_s: float | None = None) -> None:
        target = (north_m, east_m, -up_m)

        def near(s: VehicleState) -> bool:
            return s.pos_ned_m is not None and math.dist(s.pos_ned_m, target) <= radius_m

        self.wait_until(near, timeout_s,
                        f"position N {north_m:g} E {east_m:g} up {up_m:g} within {radius_m:g} m",
                        limit_s)

    def wait_landed(self, *, disarmed: bool = True, timeout_s: float = 60.0,
                    limit_s: float | None = None) -> None:
        def done(s: VehicleState) -> bool:
            return bool(s.landed) and (not disarmed or not s.armed)

        self.wait_until(done, timeout_s, "landed" + (" and disarmed" if disarmed else ""),
                        limit_s)

    # -- requests ------------------------------------------------------------------------
    def request_message(self, msg_id: int, name: str, *, timeout_s: float = 1.0,
                        retries: int = 2):
        """MAV_CMD_REQUEST_MESSAGE and wait for the message; returns it."""
        for _ in range(retries + 1):
            t0 = time.monotonic()
            self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, param1=msg_id, timeout_s=timeout_s,
                         retries=retries, name=f"request {name}")
            msg = self.recv(name, max(0.0, timeout_s - (time.monotonic() - t0)) + 0.2)
            if msg is not None:
                return msg
        raise Timeout(f"{name} requested but not received")

    def home(self, *, timeout_s: float = 3.0) -> tuple[float, float, float]:
        """Home (lat, lon [deg], alt AMSL [m]); requests HOME_POSITION if not heard yet."""
        if self.state.home is None:
            msg = self.recv("HOME_POSITION", min(0.3, timeout_s))
            if msg is None:
                self.request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION",
                                     timeout_s=min(1.0, timeout_s))
        return self.state.home

    def expects(self, name: str) -> bool:
        """Will ``name`` arrive periodically? (streamed by default, or granted.)"""
        if name in self.streams:
            return self.streams[name] != "refused"
        return self.dialect.streams_by_default

    def request_streams(self, rates_hz: dict[str, float] | None = None, *,
                        timeout_s: float = 0.5) -> dict[str, str]:
        """Ask for telemetry (default :data:`TELEMETRY_HZ`): SET_MESSAGE_INTERVAL per
        message; for what that does not get, on ArduPilot, REQUEST_DATA_STREAM for the
        stream group it belongs to (the only way before SET_MESSAGE_INTERVAL, and
        MAVProxy's). Returns (and keeps in :attr:`streams`) ``{message: "interval" |
        "data stream" | "refused"}``.
        """
        rates = TELEMETRY_HZ if rates_hz is None else rates_hz
        how: dict[str, str] = {}
        unsupported = False
        for name, hz in rates.items():
            result = None
            if not unsupported:
                try:
                    result = self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                          param1=getattr(mavlink, f"MAVLINK_MSG_ID_{name}"),
                                          param2=1e6 / hz, timeout_s=timeout_s, retries=1,
                                          check=False, name=f"stream {name}")
                except Timeout:
                    pass
                # no answer or UNSUPPORTED: the command itself is unknown, skip the rest
                unsupported = result in (None, mavlink.MAV_RESULT_UNSUPPORTED)
            how[name] = "interval" if result == MAV_RESULT_ACCEPTED else "refused"
        groups = self.dialect.stream_groups
        group_hz: dict[int, float] = {}
        for name, got in how.items():
            if got == "refused" and name in groups:
                group_hz[groups[name]] = max(group_hz.get(groups[name], 0.0), rates[name])
                how[name] = "data stream"
        for stream_id, hz in group_hz.items():
            self.mav.request_data_stream_send(self.target_system, self.target_component,
                                              stream_id, max(1, round(hz)), 1)
        self.streams.update(how)
        return how

    def autopilot_version(self, *, timeout_s: float = 1.0):
        return self.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                    "AUTOPILOT_VERSION", timeout_s=timeout_s)

    def set_message_interval(self, msg_id: int, interval_us: float, *,
                             timeout_s: float = 1.0) -> None:
        """SET_MESSAGE_INTERVAL (µs; -1 off, 0 the vehicle's default)."""
        self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, param1=msg_id, param2=interval_us,
                     timeout_s=timeout_s, name="set message interval")

    def get_message_interval(self, msg_id: int, *, timeout_s: float = 1.0) -> int:
        """The vehicle's interval for a message [µs] (-1 off, 0 unknown); Timeout when it
        sends no MESSAGE_INTERVAL (ArduPilot may only ACK). The answer may come before the
        ACK (ArduPilot sends it first) or after it (PX4)."""
        answers = []

        def catch(m) -> None:
            if m.get_type() == "MESSAGE_INTERVAL" and m.message_id == msg_id:
                answers.append(m)

        self.listeners.append(catch)
        try:
            self.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, param1=msg_id,
                         timeout_s=timeout_s, name="get message interval")
            if not answers:
                self.recv("MESSAGE_INTERVAL", timeout_s, lambda m: m.message_id == msg_id)
        finally:
            self.listeners.remove(catch)
        if not answers:
            raise Timeout(f"no MESSAGE_INTERVAL from the vehicle within {timeout_s:g} s")
        return int(answers[-1].interval_us)

    # -- parameters ----------------------------------------------------------------------
    def param_encoding(self, *, timeout_s: float = 1.0) -> str:
        """How the vehicle packs integer parameters: BYTEWISE or C_CAST.

        From AUTOPILOT_VERSION's capability bits (asked once), else the autopilot's
        (:func:`gcs_tools.dialect.encoding_from_capabilities`), as MAVSDK and
        QGroundControl decide it.
        """
        if self._param_encoding is None:
            self.request_capabilities(timeout_s=timeout_s)
            self._param_encoding = dialects.encoding_from_capabilities(self.capabilities,
                                                                       self.dialect)
        return self._param_encoding

    def request_capabilities(self, *, timeout_s: float = 1.0) -> int | None:
        """AUTOPILOT_VERSION.capabilities (None if the vehicle does not say), asked with
        REQUEST_MESSAGE, then the older REQUEST_AUTOPILOT_CAPABILITIES."""
        if self.capabilities is not None:
            return self.capabilities
        for command, p1 in ((mavlink.MAV_CMD_REQUEST_MESSAGE,
                             mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                            (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)):
            try:
                result = self.command(command, param1=p1, timeout_s=timeout_s / 2, retries=1,
                                      check=False, name="request AUTOPILOT_VERSION")
            except Timeout:
                continue
            if result == MAV_RESULT_ACCEPTED and self.capabilities is None:
                self.recv("AUTOPILOT_VERSION", timeout_s)
            if self.capabilities is not None:
                break
        return self.capabilities

    @property
    def dialect(self) -> dialects.Dialect:
        return self.state.dialect

    def _param_from(self, msg) -> Param:
        p = Param(param_name(msg.param_id),
                  decode_param_value(msg, self._param_encoding or self.dialect.param_encoding),
                  int(msg.param_type), int(msg.param_index))
        self._params[p.name] = p
        return p

    def param_get(self, name: str, *, timeout_s: float = 1.0, retries: int = 2) -> Param:
        """Read one parameter by name; raises ParamError if the vehicle has no such name."""
        if len(name) > 16:
            raise ParamError(f"parameter name {name!r} longer than 16 characters")
        self.param_encoding()
        t0 = time.monotonic()
        for _ in range(retries + 1):
            self.mav.param_request_read_send(self.target_system, self.target_component,
                                             name.encode(), -1)
            msg = self.recv(("PARAM_VALUE", "PARAM_ERROR"), timeout_s,
                            lambda m: param_name(m.param_id) == name)
            if msg is None:
                continue
            if msg.get_type() == "PARAM_ERROR":
                raise ParamError(f"{name}: unknown to the vehicle "
                                 f"({self._reason_since(t0) or f'PARAM_ERROR {msg.error}'})")
            return self._param_from(msg)
        raise Timeout(f"{name}: no PARAM_VALUE after {retries + 1} requests of {timeout_s:g} s "
                      "(unknown name?)")

    def param_set(self, name: str, value: float | int, *, ptype: int | None = None,
                  timeout_s: float = 1.0, retries: int = 2) -> Param:
        """Set a parameter and return it as the vehicle echoes it.

        The type is the vehicle's (read first when not cached); the value goes in the
        vehicle's encoding (:meth:`param_encoding`: bytewise on PX4, C cast on ArduPilot),
        and a value that encoding cannot carry exactly is refused before anything is sent.
        Raises ParamError when the vehicle keeps another value (out of range, refused) or
        does not know the name.
        """
        if isinstance(value, float) and not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not finite")
        encoding = self.param_encoding()
        if ptype is None:
            known = self._params.get(name) or self.param_get(name, timeout_s=timeout_s,
                                                             retries=retries)
            ptype = known.type
        raw = encode_param_value(name, value, ptype, encoding)
        value = float(value) if ptype == REAL32 else int(value)
        payload = raw + struct.pack("<BB16sB", self.target_system, self.target_component,
                                    name.encode(), ptype)
        t0 = time.monotonic()
        for _ in range(retries + 1):
            self._send_raw(self.mav.param_set_encode(self.target_system, self.target_component,
                                                     name.encode(), 0.0, ptype), payload)
            msg = self.recv(("PARAM_VALUE", "PARAM_ERROR"), timeout_s,
                            lambda m: param_name(m.param_id) == name)
            if msg is None:
                continue
            if msg.get_type() == "PARAM_ERROR":
                self.pump(0.05)
                raise ParamError(f"{name}: set to {value} refused "
                                 f"({self._reason_since(t0) or f'PARAM_ERROR {msg.error}'})")
            p = self._param_from(msg)
            same = p.value == value if ptype != REAL32 else float32(p.value) == float32(value)
            if not same:
                self.pump(0.05)
                reason = self._reason_since(t0)
                raise ParamError(f"{name}: set to {value} refused, value in force {p.value}"
                                 + (f" ({reason})" if reason else ""))
            return p
        raise Timeout(f"{name}: no PARAM_VALUE echo after {retries + 1} attempts")

    def _send_raw(self, msg, payload: bytes) -> None:
        """Send ``msg`` with exactly ``payload`` as its payload (pymavlink would pack the
        fields, round-tripping an INT32's bit pattern through a float)."""
        buf = msg._pack(self.mav, msg.crc_extra, payload)
        self.mav.file.write(buf)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        self.mav.total_bytes_sent += len(buf)

    def param_list(self, *, timeout_s: float = 20.0, quiet_s: float = 0.5,
                   progress: Callable[[int, int], None] | None = None) -> dict[str, Param]:
        """Every parameter (PARAM_REQUEST_LIST, then the missing ones by index)."""
        self.param_encoding()
        by_index: dict[int, Param] = {}
        count = None
        deadline = time.monotonic() + timeout_s
        self.mav.param_request_list_send(self.target_system, self.target_component)
        requested_missing = 0
        while count is None or len(by_index) < count:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                got = len(by_index)
                raise Timeout(f"parameter list incomplete after {timeout_s:g} s "
                              f"({got} of {count if count is not None else '?'})")
            msg = self.recv("PARAM_VALUE", min(quiet_s, remaining))
            if msg is None:
                if count is None:
                    self.mav.param_request_list_send(self.target_system, self.target_component)
                    continue
                missing = [i for i in range(count) if i not in by_index][:20]
                requested_missing += len(missing)
                for i in missing:
                    self.mav.param_request_read_send(self.target_system, self.target_component,
                                                     b"", i)
                continue
            count = int(msg.param_count)
            p = self._param_from(msg)
            if 0 <= p.index < count:
                by_index[p.index] = p
            if progress is not None:
                progress(len(by_index), count)
        return {p.name: p for p in sorted(by_index.values(), key=lambda p: p.index)}

    # -- missions ------------------------------------------------------------------------
    def _for_us(self, msg) -> bool:
        return msg.target_system in (0, self.source_system) and \
            msg.target_component in (0, self.source_component) and \
            getattr(msg, "mission_type", 0) == mavlink.MAV_MISSION_TYPE_MISSION

    def _send_item(self, it: MissionItem, legacy: bool) -> None:
        """Answer a request for ``it``: MISSION_ITEM_INT (exact integer coordinates), also
        for a legacy MISSION_REQUEST when the vehicle claims MAV_PROTOCOL_CAPABILITY_
        MISSION_INT (ArduPilot asks the legacy way and takes either); otherwise the float
        MISSION_ITEM built from the same integers."""
        seq = it.seq
        caps = self.capabilities or 0
        if not legacy or caps & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT:
            self.mav.mission_item_int_send(
                self.target_system, self.target_component, seq, it.frame, it.command,
                int(seq == 0), it.autocontinue, it.param1, it.param2, it.param3,
                it.param4, it.x, it.y, it.z, 0)
        else:
            self.mav.mission_item_send(
                self.target_system, self.target_component, seq, it.frame, it.command,
                int(seq == 0), it.autocontinue, it.param1, it.param2, it.param3,
                it.param4, mf.from_int_xy(it.x, it.frame), mf.from_int_xy(it.y, it.frame),
                it.z, 0)

    def to_vehicle_items(self, items: list[MissionItem]) -> list[MissionItem]:
        """The items as this vehicle takes them; on PX4 unchanged.

        ArduPilot: home comes first as item 0 (the vehicle rewrites it with its home),
        every item one seq later and DO_JUMP targets with it; and since its missions have
        no local frames (AP_Mission refuses MAV_FRAME_LOCAL_NED), a navigation item in
        LOCAL_NED becomes GLOBAL_RELATIVE_ALT_INT about the vehicle's home, through the
        same topocentric frame (:mod:`gcs_tools.geo`), so one file flies alike on both.
        """
        if not self.dialect.mission_home_item:
            return list(items)
        lat, lon, alt = self.home()
        home = MissionItem(seq=0, frame=mavlink.MAV_FRAME_GLOBAL,
                           command=mavlink.MAV_CMD_NAV_WAYPOINT, x=int(round(lat * 1e7)),
                           y=int(round(lon * 1e7)), z=float(alt))
        out = [home]
        for it in items:
            it = dataclasses.replace(
                it, seq=it.seq + 1,
                param1=it.param1 + 1 if it.command == mavlink.MAV_CMD_DO_JUMP else it.param1)
            if it.frame == mavlink.MAV_FRAME_LOCAL_NED and \
                    it.command in mf.NAV_POSITION_COMMANDS:
                up = -it.z if math.isfinite(it.z) else 0.0
                if it.command == mavlink.MAV_CMD_NAV_TAKEOFF and it.x == 0 and it.y == 0:
                    # a takeoff "here" (the YAML's): climb where it is, no position
                    x = y = 0
                else:
                    ilat, ilon, _ = ned_to_geodetic((lat, lon, alt), it.x / 1e4, it.y / 1e4, -up)
                    x, y = int(round(ilat * 1e7)), int(round(ilon * 1e7))
                it = dataclasses.replace(it, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                         x=x, y=y, z=up)
            out.append(it)
        return out

    def from_vehicle_items(self, items: list[MissionItem]) -> list[MissionItem]:
        """The vehicle's items in a file's numbering: ArduPilot's home item (0) is dropped
        (and kept in :attr:`mission_home`), seqs and DO_JUMP targets one less."""
        if not self.dialect.mission_home_item or not items:
            return list(items)
        h = items[0]
        self.mission_home = (h.x / 1e7, h.y / 1e7, h.z)
        return [dataclasses.replace(
            it, seq=it.seq - 1,
            param1=it.param1 - 1 if it.command == mavlink.MAV_CMD_DO_JUMP else it.param1)
            for it in items[1:]]

    @property
    def mission_seq_offset(self) -> int:
        """Vehicle seq of the first item of a file (1 on ArduPilot, home being 0)."""
        return 1 if self.dialect.mission_home_item else 0

    def mission_upload(self, items: list[MissionItem], *, timeout_s: float = 1.0,
                       retries: int = 5, progress: Callable[[int, int], None] | None = None,
                       resend_s: float = 0.25) -> None:
        """Upload a mission (MISSION_COUNT, answer each MISSION_REQUEST(_INT), MISSION_ACK).

        Made for lossy links: after ``resend_s`` without an answer the last message is sent
        again (the COUNT, or the last item, which makes the vehicle re-request or re-send
        its ACK); duplicated and late requests are answered again. Gives up after
        ``timeout_s`` x (``retries`` + 1) without any answer.

        Raises :class:`MissionRejected` with the vehicle's MAV_MISSION_RESULT when it
        refuses (the old mission stays in force), :class:`Timeout` when it falls silent.
        """
        for i, it in enumerate(items):
            if it.seq != i:
                raise ValueError(f"item {i} has seq {it.seq}")
        self.request_capabilities()  # may legacy requests be answered with ITEM_INT?
        items = self.to_vehicle_items(items)
        #: what was uploaded, as a download reads it back (file numbering, vehicle frames)
        self.uploaded_items = self.from_vehicle_items(items)
        n = len(items)
        t0 = time.monotonic()
        self.mav.mission_count_send(self.target_system, self.target_component, n, 0)
        requested: set[int] = set()
        last: tuple[int, bool] | None = None  # last item sent (seq, legacy)
        last_answer = last_send = time.monotonic()
        give_up_s = timeout_s * (retries + 1)
        kinds = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
        while True:
            msg = self.recv(kinds, min(resend_s, timeout_s), self._for_us)
            now = time.monotonic()
            if msg is None:
                if now - last_answer > give_up_s:
                    raise Timeout(f"mission upload: vehicle silent for {now - last_answer:.1f} s "
                                  f"(last item requested: {last[0] if last else None})")
                if now - last_send >= resend_s:
                    last_send = now
                    if last is None:
                        self.mav.mission_count_send(self.target_system, self.target_component,
                                                    n, 0)
                    else:
                        self._send_item(items[last[0]], last[1])
                continue
            last_answer = now
            if msg.get_type() == "MISSION_ACK":
                ok = msg.type == mavlink.MAV_MISSION_ACCEPTED
                if ok and (last is not None and last[0] == n - 1 or n == 0):
                    return
                if ok:
                    # an ACK ACCEPTED before the last item: a stale ACK of an earlier transfer
                    continue
                self.pump(0.05)
                raise MissionRejected(msg.type, last[0] if last else None,
                                      self._reason_since(t0))
            seq = int(msg.seq)
            if not 0 <= seq < n:
                raise MissionRejected(mavlink.MAV_MISSION_INVALID_SEQUENCE, seq,
                                      f"vehicle requested item {seq} of {n}")
            if last is not None and seq < last[0] and seq in requested:
                continue  # a late duplicate of a request already answered
            requested.add(seq)
            last = (seq, msg.get_type() == "MISSION_REQUEST")
            last_send = now
            self._send_item(items[seq], last[1])
            if progress is not None:
                progress(len(requested), n)

    def mission_download(self, *, timeout_s: float = 1.0, retries: int = 5,
                         progress: Callable[[int, int], None] | None = None,
                         window: int = 8, resend_s: float = 0.25) -> list[MissionItem]:
        """Download the mission (MISSION_REQUEST_LIST, COUNT, REQUEST_INT per item, ACK).

        Pipelined as MAVProxy does: up to ``window`` requests in flight, each asked again
        after ``resend_s`` without its item; items may come in any order, duplicated.
        Gives up after ``timeout_s`` x (``retries`` + 1) without a new item.
        """
        give_up_s = timeout_s * (retries + 1)
        msg = None
        t_start = time.monotonic()
        while msg is None:
            self.mav.mission_request_list_send(self.target_system, self.target_component, 0)
            msg = self.recv("MISSION_COUNT", min(resend_s, timeout_s), self._for_us)
            if msg is None and time.monotonic() - t_start > give_up_s:
                raise Timeout("mission download: no MISSION_COUNT")
        n = int(msg.count)
        got: dict[int, MissionItem] = {}
        asked: dict[int, float] = {}  # seq -> when last requested
        next_seq = 0
        last_progress = time.monotonic()
        kinds = ("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK")
        while len(got) < n:
            now = time.monotonic()
            while len(asked) < window and next_seq < n:
                self.mav.mission_request_int_send(self.target_system, self.target_component,
                                                  next_seq, 0)
                asked[next_seq] = now
                next_seq += 1
            for seq, t in list(asked.items()):
                if now - t >= resend_s:
                    self.mav.mission_request_int_send(self.target_system,
                                                      self.target_component, seq, 0)
                    asked[seq] = now
            if now - last_progress > give_up_s:
                missing = sorted(set(range(n)) - set(got))
                raise Timeout(f"mission download: item {missing[0]} of {n} not received "
                              f"({len(got)} of {n} after {give_up_s:g} s without progress)")
            item = self.recv(kinds, min(resend_s, timeout_s) / 2, self._for_us)
            if item is None:
                continue
            if item.get_type() == "MISSION_ACK":
                if item.type == mavlink.MAV_MISSION_ACCEPTED:
                    continue  # stale (e.g. the end of an upload): not for this download
                raise MissionRejected(item.type, min(asked) if asked else None,
                                      "download refused")
            seq = int(item.seq)
            if seq in got or not 0 <= seq < n:
                continue  # a duplicate
            if item.get_type() == "MISSION_ITEM":
                x, y = mf.to_int_xy(item.x, item.frame), mf.to_int_xy(item.y, item.frame)
            else:
                x, y = int(item.x), int(item.y)
            got[seq] = MissionItem(seq=seq, frame=int(item.frame), command=int(item.command),
                                   current=int(item.current),
                                   autocontinue=int(item.autocontinue), param1=item.param1,
                                   param2=item.param2, param3=item.param3,
                                   param4=item.param4, x=x, y=y, z=item.z)
            asked.pop(seq, None)
            last_progress = time.monotonic()
            if progress is not None:
                progress(len(got), n)
        self.mav.mission_ack_send(self.target_system, self.target_component, 0, 0)
        return self.from_vehicle_items([got[i] for i in range(n)])

    def mission_clear(self, *, timeout_s: float = 1.0, retries: int = 3) -> None:
        """MISSION_CLEAR_ALL and its MISSION_ACK."""
        t0 = time.monotonic()
        for _ in range(retries + 1):
            self.mav.mission_clear_all_send(self.target_system, self.target_component, 0)
            ack = self.recv("MISSION_ACK", timeout_s, self._for_us)
            if ack is None:
                continue
            if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                raise MissionRejected(ack.type, None, self._reason_since(t0))
            return
        raise Timeout("mission clear: no MISSION_ACK")

    def mission_start(self, first_seq: int = 0, *, timeout_s: float = 1.0) -> None:
        """MAV_CMD_MISSION_START from item ``first_seq`` (the vehicle switches to PX4's
        MISSION / ArduCopter's AUTO)."""
        self.command(mavlink.MAV_CMD_MISSION_START, param1=first_seq, param2=0,
                     timeout_s=timeout_s, name="mission start")


_COMMAND_IDS = {k: v.name.removeprefix("MAV_CMD_") for k, v in mavlink.enums["MAV_CMD"].items()}


def _command_name(command: int) -> str:
    return _COMMAND_IDS.get(int(command), f"command {command}")


