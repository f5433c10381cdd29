"""Parameter protocol: list, read, set (REAL32 and bytewise INT32), refusals, FTP NAK."""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from fc.mavlink.params import LIST_BATCH
from fc.params import ParamType

from .conftest import run_ticks
from .fake_fc import FakeFC
from .gcs import Gcs

M = mavlink


def int32_of(msg) -> int:
    """The int32 a bytewise PARAM_VALUE carries (from the frame's raw payload bytes)."""
    buf = msg.get_msgbuf()
    payload = bytes(buf[10:10 + buf[1]]).ljust(25, b"\0")
    return struct.unpack("<i", payload[:4])[0]


def value_of(msg, spec_type) -> float | int:
    return int32_of(msg) if spec_type == ParamType.INT32 else msg.param_value


def param_set(g, name: str, value: float | int, ptype: int) -> None:
    if ptype == M.MAV_PARAM_TYPE_INT32:  # bytewise: the int's bytes in the float field
        value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
    g.send(g.mav.param_set_encode(1, 1, name.encode(), value, ptype))


def value_msg(g, name: str, timeout: float = 1.0):
    return g.recv_match("PARAM_VALUE", lambda m: m.param_id == name, timeout)


def test_full_list_count_indices(vehicle):
    g, store = vehicle.gcs, vehicle.fc.params
    g.drain()
    t0 = time.perf_counter()
    g.send(g.mav.param_request_list_encode(1, 1))
    got = {}
    while len(got) < len(store):
        m = g.recv_match("PARAM_VALUE", timeout=1.0)
        assert m is not None, f"list stalled at {len(got)}"
        got[m.param_index] = m
    elapsed = time.perf_counter() - t0
    assert sorted(got) == list(range(len(store)))  # 0-based, each once
    for index, m in got.items():
        spec = store.by_index(index)
        assert m.param_id == spec.name and m.param_count == len(store)
        assert m.param_type == int(spec.type)
        assert value_of(m, spec.type) == pytest.approx(store.get(spec.name), rel=1e-6)
    print(f"\n  param list over UDP at 1x: {len(store)} in {elapsed * 1e3:.1f} ms wall")


def test_list_rate_and_spread_in_simulated_time():
    """LIST_BATCH (8) per 1 ms tick: 8000 params/s of simulated time, never all in one
    tick. Driven in lockstep, so the figure does not depend on the machine's load."""
    fc = FakeFC()
    g = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", g.port)])
    try:
        g.vehicle = ep.local_addresses[0]
        run_ticks(fc, ep, 5)
        g.drain()
        g.send(g.mav.param_request_list_encode(1, 1))
        per_tick = []
        while sum(per_tick) < len(fc.params) and len(per_tick) < 100:
            run_ticks(fc, ep, 1)
            per_tick.append(len(g.collect(0.003, "PARAM_VALUE")))
        assert sum(per_tick) == len(fc.params)
        assert max(per_tick) == LIST_BATCH
        rate = sum(per_tick) / (len(per_tick) * 1e-3)
        assert rate >= 2000  # [params per simulated second]
    finally:
        ep.close()
        g.close()


def test_list_with_target_component_0_and_restart(vehicle):
    """QGC asks with target_component 0, and again on reconnect: the list restarts."""
    g = vehicle.gcs
    g.send(g.mav.param_request_list_encode(1, 0))
    g.send(g.mav.param_request_list_encode(1, 0))
    n = len(vehicle.fc.params)
    msgs = []
    while {m.param_index for m in msgs} != set(range(n)):  # however slow the machine
        m = g.recv_match("PARAM_VALUE", timeout=2.0)
        assert m is not None, f"list stalled at {len(msgs)}"
        msgs.append(m)
    msgs += g.collect(0.3, "PARAM_VALUE")  # the rest of the restarted list, if any
    assert len(msgs) <= 2 * n


def test_read_by_name_and_index(vehicle):
    g, store = vehicle.gcs, vehicle.fc.params
    g.send(g.mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1))
    m = value_msg(g, "MPC_XY_CRUISE")
    assert m.param_value == pytest.approx(5.0) and m.param_index == store.index("MPC_XY_CRUISE")
    index = store.index("GF_ACTION")
    g.send(g.mav.param_request_read_encode(1, 1, b"", index))
    m = value_msg(g, "GF_ACTION")
    assert m.param_type == M.MAV_PARAM_TYPE_INT32 and int32_of(m) == 2


def test_set_real32_echoed_to_every_ground_station(vehicle):
    g, store = vehicle.gcs, vehicle.fc.params
    param_set(g, "MIS_TAKEOFF_ALT", 7.5, M.MAV_PARAM_TYPE_REAL32)
    m = value_msg(g, "MIS_TAKEOFF_ALT")
    assert m.param_value == 7.5 and store.get("MIS_TAKEOFF_ALT") == 7.5


def test_set_int32_bytewise(vehicle):
    g, store = vehicle.gcs, vehicle.fc.params
    param_set(g, "NAV_DLL_ACT", 3, M.MAV_PARAM_TYPE_INT32)
    m = value_msg(g, "NAV_DLL_ACT")
    assert (m.param_type, int32_of(m)) == (M.MAV_PARAM_TYPE_INT32, 3)
    assert store.get("NAV_DLL_ACT") == 3
    # a client that sends an integer parameter as a plain REAL32 value is understood too
    param_set(g, "NAV_DLL_ACT", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert int32_of(value_msg(g, "NAV_DLL_ACT")) == 1 and store.get("NAV_DLL_ACT") == 1


@pytest.mark.parametrize("name, value, ptype", [
    ("MIS_TAKEOFF_ALT", math.nan, M.MAV_PARAM_TYPE_REAL32),
    ("MIS_TAKEOFF_ALT", math.inf, M.MAV_PARAM_TYPE_REAL32),
    ("MIS_TAKEOFF_ALT", 1e6, M.MAV_PARAM_TYPE_REAL32),  # out of [0.5, 100]
    ("NAV_DLL_ACT", 9, M.MAV_PARAM_TYPE_INT32),  # out of [0, 6]
    ("NAV_DLL_ACT", 1.5, M.MAV_PARAM_TYPE_REAL32),  # not an integer
    ("NAV_DLL_ACT", 0, M.MAV_PARAM_TYPE_INT64),  # type that does not fit a float
])
def test_refused_set_echoes_old_value_and_says_why(vehicle, name, value, ptype):
    g, store = vehicle.gcs, vehicle.fc.params
    old = store.get(name)
    param_set(g, name, value, ptype) if ptype != M.MAV_PARAM_TYPE_INT64 else \
        g.send(g.mav.param_set_encode(1, 1, name.encode(), 0.0, ptype))
    m = value_msg(g, name)
    assert value_of(m, store.spec(name).type) == pytest.approx(old)
    assert store.get(name) == old
    assert name in g.recv_match("STATUSTEXT", lambda s: name in s.text).text


def test_unknown_name_statustext_and_param_error(vehicle):
    g = vehicle.gcs
    for send in (lambda: param_set(g, "NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32),
                 lambda: g.send(g.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))):
        send()
        err = g.recv_match("PARAM_ERROR")
        assert err.param_id == "NO_SUCH_PARAM" and err.error == 1  # DOES_NOT_EXIST
        assert (err.target_system, err.target_component) == (255, 190)
        assert "NO_SUCH_PARAM" in g.recv_match("STATUSTEXT").text
    assert g.recv_match("PARAM_VALUE", timeout=0.3) is None


def test_sixteen_char_name(vehicle):
    """A 16-character name fills param_id without a terminator."""
    store = vehicle.fc.params
    names = [s.name for s in store.specs if len(s.name) == 16]
    assert names, "the table has no 16-character name to test with"
    g = vehicle.gcs
    g.send(g.mav.param_request_read_encode(1, 1, names[0].encode(), -1))
    assert value_msg(g, names[0]) is not None


def test_change_by_the_vehicle_is_broadcast(vehicle):
    v = vehicle
    v.loop.call(lambda: v.fc.params.set("RTL_RETURN_ALT", 42.0))
    assert value_msg(v.gcs, "RTL_RETURN_ALT").param_value == 42.0


def test_ftp_nak(vehicle):
    """MAVProxy's @PARAM/param.pck request gets NAK (FileNotFound); closing a session that
    is not open, InvalidSession (the FTP server: tests/mavlink/test_files.py)."""
    g = vehicle.gcs
    name = b"@PARAM/param.pck"
    header = struct.pack("<HBBBBBBI", 17, 0, 4, len(name), 0, 0, 0, 0)  # OpenFileRO
    payload = list(header + name) + [0] * (251 - 12 - len(name))
    g.send(g.mav.file_transfer_protocol_encode(0, 1, 1, payload))
    m = g.recv_match("FILE_TRANSFER_PROTOCOL")
    seq, session, opcode, size, req_opcode = struct.unpack("<HBBBB", bytes(m.payload[:6]))
    assert (m.target_system, m.target_component) == (255, 190)
    assert (seq, opcode, size, req_opcode, m.payload[12]) == (18, 129, 1, 4, 10)
    header = struct.pack("<HBBBBBBI", 18, 0, 1, 0, 0, 0, 0, 0)  # TerminateSession
    g.send(g.mav.file_transfer_protocol_encode(0, 1, 1, list(header) + [0] * 239))
    m = g.recv_match("FILE_TRANSFER_PROTOCOL")
    assert (m.payload[3], m.payload[5], m.payload[12]) == (129, 1, 4)  # NAK, InvalidSession
