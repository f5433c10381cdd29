"""The ArduCopter identity (``python -m fc --autopilot ardupilot``) against pymavlink.

One real emulator for the module (simulated time at 5x), spoken to as ArduCopter SITL is:
ardupilotmega dialect, C-cast parameters, home as mission item 0, stream groups,
ArduCopter's mode numbers. Expected values are ArduCopter's (ArduCopter/mode.h,
GCS_Mavlink.cpp, libraries/GCS_MAVLink/GCS_Common.cpp, GCS_Param.cpp, AP_Mission).
"""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as apm

from fc.vehicle import DEFAULT_HOME
from tests.emulator_process import EmulatorProcess

M = apm
SPEEDUP = 5.0
#: instance 3: sysid 4, so nothing another test's vehicle (sysid 1) sends can be taken for it
INSTANCE = 3
SYSID = 1 + INSTANCE
GUIDED, LOITER, STABILIZE, LAND = 4, 5, 0, 9


class Link:
    """A pymavlink ground station (sysid 255) on the emulator's output port."""

    def __init__(self, url: str):
        self.mav = mavutil.mavlink_connection(url, source_system=255, source_component=190,
                                              dialect="ardupilotmega")
        self.hb = self.recv("HEARTBEAT", timeout=30)
        assert self.hb is not None

    def recv(self, kind, cond=lambda m: True, timeout: float = 15.0):
        """The next message of ``kind`` (a name or a list) from our vehicle meeting ``cond``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.mav.recv_match(type=kind, blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == SYSID and cond(m):
                return m
        return None

    def heartbeat(self) -> None:
        self.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, cmd: int, *params: float, timeout: float = 15.0):
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.mav.command_long_send(SYSID, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", lambda m: m.command == cmd, timeout)

    def set_mode(self, number: int):
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def mode(self) -> int:
        return self.recv("HEARTBEAT").custom_mode

    def param(self, name: str):
        self.mav.mav.param_request_read_send(SYSID, 1, name.encode(), -1)
        return self.recv("PARAM_VALUE", lambda m: m.param_id == name, 10.0)

    def param_set(self, name: str, value: float, ptype: int):
        self.mav.mav.param_set_send(SYSID, 1, name.encode(), value, ptype)
        return self.recv("PARAM_VALUE", lambda m: m.param_id == name, 10.0)


@pytest.fixture(scope="module")
def link(tmp_path_factory):
    emu = EmulatorProcess(tmp_path_factory.mktemp("apm"), speedup=SPEEDUP,
                          extra=["--autopilot", "ardupilot", "--duration", "900",
                                 "--instance", str(INSTANCE)])
    g = Link(emu.url)
    try:
        yield g
    finally:
        g.mav.close()
        emu.stop()


def test_identity_heartbeat_and_autopilot_version(link):
    hb = link.hb
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert mavutil.mode_string_acm(hb.custom_mode) == "STABILIZE"  # ArduCopter's boot mode
    ack = link.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = link.recv("AUTOPILOT_VERSION")
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert av.flight_sw_version >> 24 == 4


def test_streams_off_until_requested_then_by_group_and_interval(link):
    """Only HEARTBEAT until asked; REQUEST_DATA_STREAM(POSITION, 2 Hz) gives
    GLOBAL_POSITION_INT and LOCAL_POSITION_NED every 500 ms of simulated time and nothing
    else; SET_MESSAGE_INTERVAL is ACKed only; GET_MESSAGE_INTERVAL's answer comes first."""
    # ten HEARTBEATs (1 Hz of vehicle time): 10 simulated seconds, however loaded the machine
    seen, heartbeats = set(), 0
    end = time.monotonic() + 60.0
    while heartbeats < 10 and time.monotonic() < end:
        m = link.mav.recv_match(blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == SYSID:
            seen.add(m.get_type())
            heartbeats += m.get_type() == "HEARTBEAT"
    assert heartbeats == 10, "the vehicle's heartbeat did not come"
    assert seen <= {"HEARTBEAT", "STATUSTEXT"}, seen
    link.mav.mav.request_data_stream_send(SYSID, 1, M.MAV_DATA_STREAM_POSITION, 2, 1)
    stamps = []
    other = set()
    end = time.monotonic() + 15.0  # 3 simulated seconds; wall time for a loaded machine
    while time.monotonic() < end and len(stamps) < 6:
        m = link.mav.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != SYSID:
            continue
        if m.get_type() == "GLOBAL_POSITION_INT":
            stamps.append(m.time_boot_ms)
        elif m.get_type() not in ("HEARTBEAT", "STATUSTEXT", "LOCAL_POSITION_NED",
                                  "NAMED_VALUE_FLOAT"):  # quadfc's loop-timing report
            other.add(m.get_type())
    assert len(stamps) == 6 and not other, (stamps, other)
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    # the first sample goes at the tick after the request, then every 500 ms exactly
    assert 499 <= gaps[0] <= 500 and set(gaps[1:]) == {500}, gaps
    sr = link.param("SR0_POSITION")
    assert sr.param_value == 2.0 and sr.param_type == M.MAV_PARAM_TYPE_INT16

    link.mav.mav.command_long_send(SYSID, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                   M.MAVLINK_MSG_ID_ATTITUDE, 100_000, 0, 0, 0, 0, 0)
    order = []
    end = time.monotonic() + 10.0
    while time.monotonic() < end and len([o for o in order if o == "ATTITUDE"]) < 3:
        m = link.mav.recv_match(type=["COMMAND_ACK", "MESSAGE_INTERVAL", "ATTITUDE"],
                                blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == SYSID:
            order.append(m.get_type())
    assert "COMMAND_ACK" in order and "MESSAGE_INTERVAL" not in order
    link.mav.mav.command_long_send(SYSID, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                   M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    first = link.recv(["COMMAND_ACK", "MESSAGE_INTERVAL"],
                      lambda m: getattr(m, "command", M.MAV_CMD_GET_MESSAGE_INTERVAL)
                      == M.MAV_CMD_GET_MESSAGE_INTERVAL)
    assert first.get_type() == "MESSAGE_INTERVAL" and first.interval_us == 100_000
    assert link.recv("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_GET_MESSAGE_INTERVAL
                     ).result == M.MAV_RESULT_ACCEPTED
    # SIMSTATE (EXTRA1) carries the truth: at rest on the ground at home
    link.mav.mav.request_data_stream_send(SYSID, 1, M.MAV_DATA_STREAM_EXTRA1, 4, 1)
    sim = link.recv("SIMSTATE")
    assert abs(sim.lat - round(DEFAULT_HOME[0] * 1e7)) <= 1
    assert abs(sim.lng - round(DEFAULT_HOME[1] * 1e7)) <= 1
    assert abs(sim.roll) < 1e-3 and abs(sim.pitch) < 1e-3
    assert link.param("SR0_EXTRA1").param_value == 4.0


def test_parameters_c_cast_names_and_units(link):
    """ArduPilot's names and units over the same table: RTL_ALT is RTL_RETURN_ALT in cm,
    an INT32 sent as a float (C cast), not as its bytes; a set round-trips."""
    rtl = link.param("RTL_ALT")
    assert rtl.param_type == M.MAV_PARAM_TYPE_INT32 and rtl.param_value == 6000.0
    link.mav.mav.param_request_read_send(SYSID, 1, b"RTL_RETURN_ALT", -1)  # the PX4 name
    assert link.recv("PARAM_VALUE", lambda m: m.param_id == "RTL_RETURN_ALT", 2.0) is None
    assert link.param("SYSID_THISMAV").param_value == SYSID  # MAV_SYS_ID
    echo = link.param_set("RTL_ALT", 2000.0, M.MAV_PARAM_TYPE_INT32)
    assert echo.param_value == 2000.0
    raw = echo.get_msgbuf()[10:14]  # PARAM_VALUE's float field, first in the payload
    assert raw == struct.pack("<f", 2000.0)  # cast, not the int32's bytes
    refused = link.param_set("RTL_ALT", 2000.5, M.MAV_PARAM_TYPE_INT32)
    assert refused.param_value == 2000.0  # not an integer: refused, old value echoed
    speed = link.param_set("WPNAV_SPEED", 750.0, M.MAV_PARAM_TYPE_REAL32)
    assert speed.param_value == 750.0 and speed.param_type == M.MAV_PARAM_TYPE_REAL32
    fence = link.param_set("FENCE_ACTION", 2.0, M.MAV_PARAM_TYPE_INT8)  # always land
    assert fence.param_value == 2.0
    assert link.param_set("FENCE_ACTION", 7.0, M.MAV_PARAM_TYPE_INT8).param_value == 2.0
    link.mav.mav.param_request_list_send(SYSID, 1)
    names = {}
    while (m := link.recv("PARAM_VALUE", timeout=2.0)) is not None:
        names[m.param_id] = m
        if len(names) == m.param_count:
            break
    assert len(names) == m.param_count
    assert {"WPNAV_SPEED", "RTL_ALT", "FENCE_RADIUS", "BATT_LOW_MAH", "SR0_EXT_STAT"} <= set(names)
    assert not {"MPC_XY_CRUISE", "GF_ACTION", "BAT_LOW_THR"} & set(names)
    assert names["BATT_LOW_MAH"].param_value == pytest.approx(0.15 * 5000, abs=0.1)
    link.param_set("RTL_ALT", 3000.0, M.MAV_PARAM_TYPE_INT32)
    link.param_set("WPNAV_SPEED", 500.0, M.MAV_PARAM_TYPE_REAL32)


def _upload(link, items) -> int:
    link.mav.mav.mission_count_send(SYSID, 1, len(items), 0)
    while True:
        m = link.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
        assert m is not None
        if m.get_type() == "MISSION_ACK":
            return m.type
        link.mav.mav.send(items[m.seq])


def _download(link):
    link.mav.mav.mission_request_list_send(SYSID, 1, 0)
    count = link.recv("MISSION_COUNT").count
    out = []
    for seq in range(count):
        link.mav.mav.mission_request_int_send(SYSID, 1, seq, 0)
        out.append(link.recv("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
    return out


def _item(seq, cmd, lat=0.0, lon=0.0, alt=0.0, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    return M.MAVLink_mission_item_int_message(SYSID, 1, seq, frame, cmd, 0, 1, 0, 0, 0, 0,
                                              int(round(lat * 1e7)), int(round(lon * 1e7)),
                                              alt, 0)


def test_mission_item_0_is_home(link):
    """AP_Mission: the uploaded item 0 is replaced by home; the others come back exactly,
    and MISSION_CURRENT counts from 1."""
    lat, lon, alt = DEFAULT_HOME
    items = [_item(0, M.MAV_CMD_NAV_WAYPOINT, 10.0, 20.0, 5.0, M.MAV_FRAME_GLOBAL_INT),
             _item(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 10.0),
             _item(2, M.MAV_CMD_NAV_WAYPOINT, lat + 2e-4, lon + 1.2345e-5, 10.0)]
    assert _upload(link, items) == M.MAV_MISSION_ACCEPTED
    got = _download(link)
    assert len(got) == 3
    assert (got[0].x, got[0].y, got[0].z) == (round(lat * 1e7), round(lon * 1e7), alt)
    for sent, back in zip(items[1:], got[1:], strict=True):
        assert (back.seq, back.command, back.frame, back.x, back.y, back.z) == \
            (sent.seq, sent.command, sent.frame, sent.x, sent.y, sent.z)
    link.mav.mav.command_long_send(SYSID, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                   M.MAVLINK_MSG_ID_MISSION_CURRENT, 0, 0, 0, 0, 0, 0)
    cur = link.recv("MISSION_CURRENT")
    assert (cur.seq, cur.total) == (1, 2)


def test_modes_refusals_and_relative_takeoff(link):
    """ArduCopter's set_mode refusals (FAILED + its STATUSTEXT), takeoff only armed in
    GUIDED, param7 above home (10 m, not 10 m AMSL), still GUIDED after it, AUTO refused
    on the ground without a takeoff item first, then LAND."""
    link.heartbeat()
    assert link.set_mode(1).result == M.MAV_RESULT_FAILED  # ACRO
    assert link.recv("STATUSTEXT", lambda m: m.text.startswith("Mode change to ACRO failed"))
    assert link.set_mode(99).result == M.MAV_RESULT_FAILED
    assert link.recv("STATUSTEXT", lambda m: m.text == "No such mode 99")
    assert link.set_mode(GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert link.mode() == GUIDED
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == \
        M.MAV_RESULT_FAILED  # disarmed
    assert link.command(M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_FAILED  # disarmed
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    # a mission that does not start with a takeoff is refused on the ground (ModeAuto::init)
    lat, lon, _ = DEFAULT_HOME
    assert _upload(link, [_item(0, M.MAV_CMD_NAV_WAYPOINT),
                          _item(1, M.MAV_CMD_NAV_WAYPOINT, lat + 1e-4, lon, 5.0)]) == \
        M.MAV_MISSION_ACCEPTED
    assert link.set_mode(3).result == M.MAV_RESULT_FAILED
    assert link.recv("STATUSTEXT", lambda m: m.text == "Auto: Missing Takeoff Cmd")
    assert link.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10).result == \
        M.MAV_RESULT_ACCEPTED
    link.mav.mav.request_data_stream_send(SYSID, 1, M.MAV_DATA_STREAM_POSITION, 5, 1)
    top = 0.0
    end = time.monotonic() + 30.0
    while time.monotonic() < end:
        link.heartbeat()
        pos = link.recv("GLOBAL_POSITION_INT")
        top = max(top, pos.relative_alt / 1000.0)
        if abs(pos.relative_alt / 1000.0 - 10.0) < 0.1 and abs(pos.vz) < 10:
            break
    assert abs(pos.relative_alt / 1000.0 - 10.0) < 0.1 and top < 10.5, top
    time.sleep(1.0)
    assert link.mode() == GUIDED  # ArduCopter stays in the mode it took off in
    # GUIDED flies a position target as a waypoint (Guided_WP) and stays GUIDED
    link.mav.mav.request_data_stream_send(SYSID, 1, M.MAV_DATA_STREAM_POSITION, 10, 1)
    mask = 0xDF8  # position only (velocity, acceleration, yaw, yaw rate ignored)
    end = time.monotonic() + 30.0
    while time.monotonic() < end:
        link.heartbeat()
        link.mav.mav.set_position_target_local_ned_send(0, SYSID, 1, M.MAV_FRAME_LOCAL_NED,
                                                        mask, 8.0, -4.0, -10.0,
                                                        0, 0, 0, 0, 0, 0, 0, 0)
        lp = link.recv("LOCAL_POSITION_NED")
        if math.dist((lp.x, lp.y, lp.z), (8.0, -4.0, -10.0)) < 0.2 and \
                math.hypot(lp.vx, lp.vy) < 0.1:
            break
    assert math.dist((lp.x, lp.y, lp.z), (8.0, -4.0, -10.0)) < 0.2, lp
    assert link.mode() == GUIDED
    assert link.command(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED  # set_mode(LAND)
    assert link.mode() == LAND
    end = time.monotonic() + 30.0
    while time.monotonic() < end:
        link.heartbeat()
        hb = link.recv("HEARTBEAT")
        if not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            break
    assert hb.custom_mode == LAND and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


# -- the name map, without a vehicle ----------------------------------------------------

def test_ardupilot_name_map_covers_the_table_once_and_converts_both_ways():
    """ARDUPILOT_NAMES: each entry names a table parameter, no name collides, and every
    default survives table -> ArduPilot -> table (integers in ArduPilot's units)."""
    from fc.mavlink.dialect import INT_TYPES, STREAM_RATE_PARAMS, ArduCopter  # noqa: PLC0415
    from fc.params import ARDUPILOT_NAMES, ParamError, ParamStore, build_specs  # noqa: PLC0415
    from sim.airframe import load_airframe  # noqa: PLC0415

    from .fake_fc import FakeFC  # noqa: PLC0415

    store = ParamStore(build_specs(load_airframe("x500")))
    assert {n.table_name for n in ARDUPILOT_NAMES} <= {s.name for s in store.specs}
    assert len({n.table_name for n in ARDUPILOT_NAMES}) == len(ARDUPILOT_NAMES)
    fc = FakeFC()
    fc.params = store
    wire = ArduCopter(fc).params
    assert sorted(w.table for w in wire if w.table) == sorted(s.name for s in store.specs)
    assert [w.name for w in wire if w.table is None] == list(STREAM_RATE_PARAMS)
    assert all(len(w.name) <= 16 for w in wire) and len({w.name for w in wire}) == len(wire)
    for w in wire:
        if w.table is None:
            continue
        default = store.spec(w.table).default
        there = w.to_wire(default)
        if w.type in INT_TYPES:
            assert isinstance(there, int)
        assert w.from_wire(float(there)) == pytest.approx(default, rel=1e-6, abs=1e-9), w.name
    by_name = {w.name: w for w in wire}
    assert by_name["RTL_ALT"].to_wire(30.0) == 3000 and by_name["RTL_ALT"].from_wire(2000) == 20
    assert by_name["BATT_LOW_MAH"].to_wire(0.15) == pytest.approx(750.0)  # 5000 mAh pack
    # 0 report only, 1 RTL, 2 land, 4 brake or land <-> (PX4's) warning, Return, Land, Hold
    fence = by_name["FENCE_ACTION"]
    assert [fence.from_wire(v) for v in (0, 1, 2, 4)] == [1, 3, 5, 2]
    with pytest.raises(ParamError):
        fence.from_wire(3)  # SmartRTL-or-RTL-or-land: no such action here


def test_copter_mode_numbers_are_pymavlinks():
    """Every ArduCopter mode number the identity knows names the mode pymavlink (what
    MAVProxy and most scripts use) gives it, and the named constants are those numbers."""
    from fc.mavlink import dialect  # noqa: PLC0415

    acm = mavutil.mode_mapping_acm
    assert {n: name for n, (name, _, _) in dialect.COPTER_MODES.items()} == \
        {n: acm[n] for n in dialect.COPTER_MODES}
    for name in ("STABILIZE", "ALT_HOLD", "AUTO", "GUIDED", "LOITER", "RTL", "CIRCLE", "LAND",
                 "POSHOLD", "BRAKE", "AVOID_ADSB", "SMART_RTL", "FOLLOW"):
        assert acm[getattr(dialect, name)] == name
    # pymavlink's numbers the table leaves out are ones ArduCopter itself dropped
    # (8 POSITION, 10 OF_LOITER) or newer than the 4.7.0-dev source it follows
    assert set(acm) - set(dialect.COPTER_MODES) <= {8, 10, 29}


def test_stabilize_and_acro_fly_the_sticks(link):
    """With MANUAL_CONTROL coming (ArduCopter's RC override) STABILIZE and ACRO are
    accepted and shown by number, arming in them needs the throttle low, and they fly:
    full throttle in STABILIZE climbs. Runs after the landing above (disarmed, LAND)."""
    top_m = [0.0]

    def sticks(z, seconds):
        """Send sticks at 20 Hz for ``seconds``, reading what comes meanwhile."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            link.mav.mav.manual_control_send(SYSID, 0, 0, z, 0, 0)
            stop = time.monotonic() + 0.05
            while (m := link.mav.recv_match(blocking=True, timeout=0.01)) is not None or \
                    time.monotonic() < stop:
                if m is not None and m.get_type() == "GLOBAL_POSITION_INT" and \
                        m.get_srcSystem() == SYSID:
                    top_m[0] = max(top_m[0], m.relative_alt / 1000.0)
                if time.monotonic() >= stop:
                    break

    sticks(0, 0.3)
    for number in (1, STABILIZE):  # ACRO, then STABILIZE
        assert link.set_mode(number).result == M.MAV_RESULT_ACCEPTED
        sticks(0, 0.2)
        assert link.mode() == number
    sticks(1000, 0.3)
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_FAILED
    sticks(0, 0.3)
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    link.mav.mav.request_data_stream_send(SYSID, 1, M.MAV_DATA_STREAM_POSITION, 10, 1)
    sticks(1000, 1.5)  # 1.5 s of full throttle (7.5 s of vehicle time at 5x)
    assert top_m[0] > 2.0  # climbing, above 2 m
    sticks(0, 0.1)
    assert link.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196).result == \
        M.MAV_RESULT_ACCEPTED  # forced disarm in the air (the vehicle falls: test over)
