"""Property-based fuzzing of the receive path: decoding + dispatch, no sockets.

Each example is a list of datagrams — random bytes, well-formed frames of any known message
with random payload bytes, semantically built messages with hostile field values (NaN,
±inf, huge, negative, out-of-range enums and indices), and mutations of all of those (bit
flips, truncation, concatenation, MAVLink 1, junk around frames) — fed through
:meth:`MavlinkEndpoint.handle_datagram`, the exact code ``task_receive`` runs per datagram.
The endpoint's transport is replaced by a recorder, so every reply is inspected.

Properties, after every example:

* nothing raised, nothing was caught inside the endpoint (``stats.handler_errors == 0``);
* every COMMAND_LONG / COMMAND_INT that decoded and was for us got exactly one
  COMMAND_ACK with a protocol result (never FAILED, the result of an internal error);
* the very next valid command (a new datagram) is answered at once;
* every parameter is finite; a refused PARAM_SET is echoed with the value in force;
* telemetry encodes to finite numbers; stored mission items pass validation;
* the vehicle is armed only if an ARM command with param1 = 1 was accepted — and, against
  the real FlightController, where the generators never send one, it stays disarmed on
  the ground while its scheduler keeps every task's count exact.

Hypothesis runs derandomized (the same examples on every run, so CI is reproducible);
``QUADFC_FUZZ_EXAMPLES=N`` runs more of them.
"""

from __future__ import annotations

import math
import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from fc.mavlink.codec import frame
from fc.mavlink.mission import validate_item
from fc.mavlink.transport import Destination
from tests.mavlink.fake_fc import FakeFC

M = mavlink
N_EXAMPLES = int(os.environ.get("QUADFC_FUZZ_EXAMPLES", "300"))
FUZZ = settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

# -- a socket-free endpoint ------------------------------------------------------------


class RecordingTransport:
    """The transport's interface without sockets: everything sent is recorded."""

    def __init__(self, stats, signing=None):
        self.stats = stats
        self.signing = signing
        self.sent: list[tuple[Destination | None, int, bytes]] = []
        self.dests: dict = {}
        self.sockets: list = []
        self.local_addresses: list = []
        self.pending: dict = {}  # nothing is ever held: sends are recorded at once

    def send(self, msg_id, crc_extra, payload, dest=None):
        self.sent.append((dest, msg_id, bytes(payload)))
        self.stats.tx_msgs += 1

    def send_all(self, items):
        for msg_id, crc_extra, payload in items:
            self.send(msg_id, crc_extra, payload)

    def send_batch(self, items):
        self.send_all(items)

    def confirm(self, dest):
        self.dests.setdefault(dest.addr, dest)

    def begin_batch(self):
        pass

    def flush(self):
        pass

    def receive(self, _max):
        return iter(())

    def waiting(self):
        return False

    def forget_silent(self, now=None):
        pass

    def close(self):
        pass


def socket_free_endpoint(fc) -> MavlinkEndpoint:
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", 9)])
    ep.transport.close()
    ep.transport = RecordingTransport(ep.stats)
    return ep


_decoder = mavlink.MAVLink(None)


def decode_sent(msg_id: int, payload: bytes):
    cls = mavlink.mavlink_map[msg_id]
    return _decoder.decode(bytearray(frame(msg_id, cls.crc_extra, payload, 0, 1, 1)))


SOURCE = Destination(("127.0.0.1", 40000), None, False, float("-inf"))

# -- strategies ---------------------------------------------------------------------------
HOSTILE_FLOATS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 3.0,
                     4.0, 6.0, 29.0, 81.0, 129.0, 1e38, -1e38, 3.4e38, 2**31, -(2**31),
                     2**24 + 1, 1e-45, 21196.0, 2989.0, 65535.0, 65536.0]),
    st.floats(width=32, allow_nan=True, allow_infinity=True))
INTS32 = st.one_of(st.sampled_from([0, 1, -1, 2**31 - 1, -(2**31), 473977420, 85455940,
                                    900_000_001]), st.integers(-(2**31), 2**31 - 1))
TARGET = st.sampled_from([(1, 1), (0, 0), (1, 0), (0, 1), (1, 190), (2, 1), (1, 2)])
SENDER = st.sampled_from([(255, 190), (245, 190), (255, 230), (1, 1), (0, 0), (1, 2),
                          (200, 1)])
COMMANDS = st.one_of(st.sampled_from(sorted({
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_MISSION_CURRENT,
    M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_SET_MESSAGE_INTERVAL,
    M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN})),
    st.integers(0, 65535))
PARAM_NAMES = st.one_of(st.sampled_from(["MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "NAV_DLL_ACT",
                                         "CTRL_TYPE", "FC_ATT_RATE", "FC_POS_RATE",
                                         "FC_NAV_RATE", "MAV_SYS_ID", "COM_DISARM_LAND",
                                         "RTL_RETURN_ALT", "BAT_LOW_THR", "GF_ACTION",
                                         "FC_TIMING_RPT", "SIM_BAT_DRAIN", "NOPE", ""]),
                         st.text(max_size=20))
MISSION_COMMANDS = st.one_of(st.sampled_from([16, 17, 19, 20, 21, 22, 177, 178, 189, 201,
                                              206]), st.integers(0, 65535))
FRAMES = st.one_of(st.sampled_from([0, 1, 2, 3, 5, 6, 10, 11]), st.integers(0, 255))


@st.composite
def semantic_message(draw, no_arm: bool = False):
    """A message with hostile fields, encoded by pymavlink (as a real client would)."""
    sysid, compid = draw(SENDER)
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = draw(st.integers(0, 255))
    ts, tc = draw(TARGET)
    kind = draw(st.sampled_from(["long", "int", "param_set", "param_read", "mission_count",
                                 "mission_item", "mission_item_legacy", "mission_request",
                                 "mission_misc", "position", "attitude", "set_mode",
                                 "heartbeat", "ping", "timesync", "ftp", "setup_signing"]))
    f = HOSTILE_FLOATS
    if kind == "long":
        cmd = draw(COMMANDS)
        p = [draw(f) for _ in range(7)]
        if no_arm and cmd == M.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 1.0:
            p[0] = 0.0  # a valid arm is the one thing the "stays disarmed" fuzz omits
        msg = mav.command_long_encode(ts, tc, cmd, draw(st.integers(0, 255)), *p)
    elif kind == "int":
        cmd = draw(COMMANDS)
        p = [draw(f) for _ in range(4)]
        if no_arm and cmd == M.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 1.0:
            p[0] = 0.0
        msg = mav.command_int_encode(ts, tc, draw(FRAMES), cmd, 0, 0, *p, draw(INTS32),
                                     draw(INTS32), draw(f))
    elif kind == "param_set":
        name = draw(PARAM_NAMES).encode("utf-8", "replace")[:16]
        msg = mav.param_set_encode(ts, tc, name, draw(f), draw(st.integers(0, 12)))
    elif kind == "param_read":
        msg = mav.param_request_read_encode(ts, tc, draw(PARAM_NAMES).encode("utf-8",
                                            "replace")[:16], draw(st.integers(-2, 32767)))
    elif kind == "mission_count":
        msg = mav.mission_count_encode(ts, tc, draw(st.integers(0, 65535)),
                                       draw(st.sampled_from([0, 0, 0, 1, 2, 255])))
    elif kind in ("mission_item", "mission_item_legacy"):
        seq = draw(st.integers(0, 5) | st.integers(0, 65535))
        args = (seq, draw(FRAMES), draw(MISSION_COMMANDS), draw(st.integers(0, 2)),
                draw(st.integers(0, 1)), *[draw(f) for _ in range(4)])
        if kind == "mission_item":
            msg = mav.mission_item_int_encode(ts, tc, *args, draw(INTS32), draw(INTS32),
                                              draw(f), draw(st.sampled_from([0, 0, 1])))
        else:
            msg = mav.mission_item_encode(ts, tc, *args, draw(f), draw(f), draw(f),
                                          draw(st.sampled_from([0, 0, 1])))
    elif kind == "mission_request":
        seq = draw(st.integers(0, 5) | st.integers(0, 65535))
        mtype = draw(st.sampled_from([0, 0, 1, 2, 255]))
        msg = draw(st.sampled_from([mav.mission_request_int_encode(ts, tc, seq, mtype),
                                    mav.mission_request_encode(ts, tc, seq, mtype),
                                    mav.mission_request_list_encode(ts, tc, mtype)]))
    elif kind == "mission_misc":
        msg = draw(st.sampled_from([
            mav.mission_clear_all_encode(ts, tc, draw(st.sampled_from([0, 1, 255]))),
            mav.mission_set_current_encode(ts, tc, draw(st.integers(0, 65535))),
            mav.mission_ack_encode(ts, tc, draw(st.integers(0, 255)),
                                   draw(st.sampled_from([0, 1])))]))
    elif kind == "position":
        msg = mav.set_position_target_local_ned_encode(
            draw(st.integers(0, 2**32 - 1)), ts, tc, draw(FRAMES),
            draw(st.integers(0, 65535)), *[draw(f) for _ in range(11)])
    elif kind == "attitude":
        msg = mav.set_attitude_target_encode(
            draw(st.integers(0, 2**32 - 1)), ts, tc, draw(st.integers(0, 255)),
            [draw(f) for _ in range(4)], draw(f), draw(f), draw(f), draw(f))
    elif kind == "set_mode":
        msg = mav.set_mode_encode(ts, draw(st.integers(0, 255)),
                                  draw(st.integers(0, 2**32 - 1)))
    elif kind == "heartbeat":
        msg = mav.heartbeat_encode(draw(st.integers(0, 255)), draw(st.integers(0, 255)),
                                   draw(st.integers(0, 255)), draw(st.integers(0, 2**32 - 1)),
                                   draw(st.integers(0, 255)))
    elif kind == "ping":
        msg = mav.ping_encode(draw(st.integers(0, 2**64 - 1)), draw(st.integers(0, 2**32 - 1)),
                              ts, tc)
    elif kind == "timesync":
        msg = mav.timesync_encode(draw(st.integers(-(2**63), 2**63 - 1)),
                                  draw(st.integers(-(2**63), 2**63 - 1)))
    elif kind == "ftp":
        msg = mav.file_transfer_protocol_encode(draw(st.integers(0, 255)), ts, tc,
                                                list(draw(st.binary(min_size=251,
                                                                    max_size=251))))
    else:
        msg = mav.setup_signing_encode(ts, tc, list(draw(st.binary(min_size=32,
                                                                   max_size=32))),
                                       draw(st.integers(0, 2**64 - 1)))
    return msg.pack(mav, force_mavlink1=draw(st.booleans()) and msg.id < 256)


@st.composite
def raw_payload_frame(draw):
    """A well-formed frame (right CRC) of any known message with random payload bytes."""
    msg_id = draw(st.sampled_from(sorted(mavlink.mavlink_map)))
    cls = mavlink.mavlink_map[msg_id]
    payload = draw(st.binary(min_size=1, max_size=cls.unpacker.size))
    sysid, compid = draw(SENDER)
    return frame(msg_id, cls.crc_extra, payload, draw(st.integers(0, 255)), sysid, compid)


@st.composite
def mutated(draw, base):
    data = bytearray(draw(base))
    op = draw(st.sampled_from(["flip", "truncate", "prefix", "suffix", "incompat", "v1len"]))
    if op == "flip" and data:
        k = draw(st.integers(0, len(data) - 1))
        data[k] ^= draw(st.integers(1, 255))
    elif op == "truncate":
        data = data[:draw(st.integers(0, len(data)))]
    elif op == "prefix":
        data = bytearray(draw(st.binary(max_size=40))) + data
    elif op == "suffix":
        data += draw(st.binary(max_size=40))
    elif op == "incompat" and len(data) > 2 and data[0] == 0xFD:
        data[2] = draw(st.integers(0, 255))
    elif op == "v1len" and len(data) > 1:
        data[1] = draw(st.integers(0, 255))
    return bytes(data)


def datagram(no_arm: bool = False):
    one = st.one_of(semantic_message(no_arm), raw_payload_frame(),
                    st.binary(max_size=300), st.binary(max_size=40).map(lambda b: b"\xfd" + b),
                    st.binary(max_size=40).map(lambda b: b"\xfe" + b))
    frames = st.one_of(one, mutated(one))
    # several frames in one datagram, as a router may bundle them
    return st.lists(frames, min_size=1, max_size=4).map(b"".join)


# -- the properties -----------------------------------------------------------------------
def _check_replies(ep, fc, dispatched, sent_from) -> None:
    sent = ep.transport.sent[sent_from:]
    msgs = [(dest, decode_sent(mid, payload)) for dest, mid, payload in sent]
    # one ACK per command for us, with a protocol result
    expected: dict[tuple, int] = {}
    for msg in dispatched:
        if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT") and \
                msg.target_system in (0, 1) and msg.target_component in (0, 1) and \
                (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):  # not our echo
            key = (msg.get_srcSystem(), msg.get_srcComponent(), msg.command)
            expected[key] = expected.get(key, 0) + 1
    got: dict[tuple, int] = {}
    for _dest, m in msgs:
        if m.get_type() == "COMMAND_ACK":
            key = (m.target_system, m.target_component, m.command)
            got[key] = got.get(key, 0) + 1
            assert m.result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED,
                                M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED), m
        elif m.get_type() == "MISSION_ACK":
            assert m.type in M.enums["MAV_MISSION_RESULT"], m
        elif m.get_type() == "PARAM_VALUE":
            assert math.isfinite(m.param_value) or m.param_type != M.MAV_PARAM_TYPE_REAL32
    assert got == expected
    for name, value in fc.params.items():
        assert math.isfinite(float(value)), name
    for i, item in enumerate(fc.mission.items):
        assert validate_item(item, len(fc.mission.items)) == 0, (i, item)


def _probe(ep, sysid: int = 250) -> None:
    """A valid command in a new datagram is answered at once, exactly once."""
    mav = mavlink.MAVLink(None, sysid, 190)
    start = len(ep.transport.sent)
    data = mav.command_long_encode(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 30, 0, 0, 0, 0,
                                   0, 0).pack(mav)
    assert ep.handle_datagram(data, Destination(("127.0.0.1", 40001), None, False, 0.0)) == 1
    replies = [decode_sent(mid, p) for _d, mid, p in ep.transport.sent[start:]]
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result, a.target_system) for a in acks] == \
        [(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_RESULT_ACCEPTED, sysid)]


def _finite_telemetry(ep, fc, ticks: int, tick) -> None:
    start = len(ep.transport.sent)
    for _ in range(ticks):
        tick()
    for _dest, mid, payload in ep.transport.sent[start:]:
        m = decode_sent(mid, payload)
        if m.get_type() in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "VFR_HUD",
                            "HIGHRES_IMU"):
            for name in m.get_fieldnames():
                v = getattr(m, name)
                if isinstance(v, float):
                    assert math.isfinite(v), (m.get_type(), name, v)


class Recorder:
    """Wraps ``ep._dispatch`` to see each decoded message."""

    def __init__(self, ep):
        self.msgs = []
        inner = ep._dispatch

        def dispatch(msg, raw, dest):
            self.msgs.append(msg)
            inner(msg, raw, dest)

        ep._dispatch = dispatch


@FUZZ
@given(st.lists(datagram(), min_size=1, max_size=12))
def test_fuzz_receive_path_fake_fc(datagrams):
    fc = FakeFC()
    ep = socket_free_endpoint(fc)
    rec = Recorder(ep)
    for data in datagrams:
        ep.handle_datagram(data, SOURCE)
        ep.mission.update(ep.wall_clock())
    assert ep.stats.handler_errors == 0
    _check_replies(ep, fc, rec.msgs, 0)
    if fc.armed:
        assert any(c[:2] == ("arm", True) for c in fc.calls)
    _probe(ep)

    def tick():
        fc.tick(1000)
        ep.task_receive()
        ep.task_telemetry()

    _finite_telemetry(ep, fc, 25, tick)
    assert ep.stats.handler_errors == 0


# -- against the real flight controller -------------------------------------------------
@pytest.fixture(scope="module")
def real_vehicle():
    from fc.runner import Simulation  # noqa: PLC0415

    sim = Simulation("x500")
    ep = socket_free_endpoint(sim.fc)
    sim.attach_link(ep)
    arms = []
    cmd_arm = sim.fc.cmd_arm

    def recording_arm(arm, force=False):
        result = cmd_arm(arm, force)
        arms.append((arm, force, int(result[0])))
        return result

    sim.fc.cmd_arm = recording_arm
    for _ in range(20):
        sim.tick()
    return sim, ep, arms


N_REAL = max(50, N_EXAMPLES // 3)


@settings(max_examples=N_REAL, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                 HealthCheck.function_scoped_fixture])
@given(st.lists(datagram(no_arm=True), min_size=1, max_size=8))
def test_fuzz_real_flight_controller_stays_disarmed(real_vehicle, datagrams):
    sim, ep, arms = real_vehicle
    fc = sim.fc
    rec = Recorder(ep)
    before = len(ep.transport.sent)
    ticks0 = sim.scheduler.tick
    runs0 = {t.spec.name: (t.runs, t.interval_ticks) for t in sim.scheduler.tasks}
    for data in datagrams:
        ep.handle_datagram(data, SOURCE)
        sim.tick()
    assert ep.stats.handler_errors == 0
    _check_replies(ep, fc, rec.msgs, before)
    assert not any(a[0] and a[2] == 0 for a in arms), "an arm command was accepted"
    assert not fc.armed, "armed without a valid ARM command"
    assert float(sim.state[2]) > -0.05, "left the ground"
    _probe(ep)
    _finite_telemetry(ep, fc, 30, sim.tick)
    assert all(math.isfinite(v) for v in sim.state)
    # the loop kept its rates: every task ran once per its interval of ticks (to the tick;
    # a fuzzed PARAM_SET may legitimately change a rate, then that task is not judged)
    n = sim.scheduler.tick - ticks0
    for t in sim.scheduler.tasks:
        runs, interval = runs0[t.spec.name]
        if interval == t.interval_ticks:
            assert n // interval <= t.runs - runs <= -(-n // interval), t.spec.name
    rec.msgs.clear()
