"""The ground tools against an ArduCopter-behaving peer (tests/gcs_tools/ardupilot_peer.py).

Each check is one the PX4 dialect gets wrong on ArduCopter: integer parameters C cast to
float, modes numbered, streams off until asked for, home at mission item 0, NAV_TAKEOFF
relative in GUIDED, landing seen without EXTENDED_SYS_STATE, MESSAGE_INTERVAL sent before
the ACK of GET_MESSAGE_INTERVAL (or not at all). MAVLink over UDP on 127.0.0.1 only.
"""

from __future__ import annotations

import pytest

from gcs_tools.errors import Exit
from gcs_tools.link import C_CAST, Vehicle, decode_param_value, mavlink

from .ardupilot_peer import ArduCopterPeer
from .conftest import SQUARE as _SQUARE
from .conftest import free_udp_port


@pytest.fixture
def copter():
    peer = ArduCopterPeer(free_udp_port()).start()
    yield peer
    peer.stop()


def _param_sets(peer, name: str) -> list:
    return [m for m in list(peer.received) if m.get_type() == "PARAM_SET"
            and m.param_id == name]


# -- parameters ------------------------------------------------------------------------------
def test_int32_set_on_a_c_cast_vehicle_reads_back(gcs, copter):
    r = gcs("param", "set", "RTL_ALT", "2000", "--url", copter.url)
    assert r.code == 0, r.err
    assert r.out.split()[:4] == ["RTL_ALT", "1500", "->", "2000"]
    assert copter.params["RTL_ALT"][1] == 2000
    (sent,) = _param_sets(copter, "RTL_ALT")
    assert sent.param_value == 2000.0 and sent.param_type == mavlink.MAV_PARAM_TYPE_INT32
    r = gcs("param", "get", "RTL_ALT", "SYSID_THISMAV", "FENCE_ENABLE", "--url", copter.url)
    assert r.code == 0, r.err
    assert r.out.split() == ["RTL_ALT", "2000", "INT32", "SYSID_THISMAV", "1", "INT16",
                             "FENCE_ENABLE", "0", "INT8"]
    r = gcs("param", "set", "ANGLE_MAX", "-4500", "--url", copter.url)  # negative INT16
    assert r.code == 0 and copter.params["ANGLE_MAX"][1] == -4500


def test_the_encoding_comes_from_the_capability_bits(copter):
    with Vehicle.connect(copter.url, timeout_s=5) as v:
        assert v.param_encoding() == C_CAST
        assert v.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        assert v.dialect.name == "ArduPilot"


def test_a_value_the_c_cast_cannot_carry_is_never_written(gcs, copter):
    # 2**24 + 1 has no float32: a C-cast vehicle would get 16777216
    r = gcs("param", "set", "LOG_BITMASK", str(2 ** 24 + 1), "--url", copter.url)
    assert r.code == Exit.FAILED and "2**24" in r.err
    assert _param_sets(copter, "LOG_BITMASK") == []
    assert copter.params["LOG_BITMASK"][1] == 176126
    r = gcs("param", "set", "FENCE_ENABLE", "300", "--url", copter.url)  # INT8
    assert r.code == Exit.FAILED and "outside the range" in r.err
    assert _param_sets(copter, "FENCE_ENABLE") == []
    assert gcs("param", "set", "LOG_BITMASK", str(2 ** 24), "--url", copter.url).code == 0
    assert copter.params["LOG_BITMASK"][1] == 2 ** 24


def test_param_list_and_diff_against_an_ardupilot_defaults_file(gcs, copter, tmp_path):
    r = gcs("param", "list", "--json", "--url", copter.url)
    assert r.code == 0, r.err
    import json

    listed = json.loads(r.out)
    want = {name: value for name, (_t, value) in copter.params.items()}
    assert listed.keys() == want.keys()
    for name, value in want.items():
        assert listed[name] == pytest.approx(value, rel=1e-7), name
    # ArduPilot's own style: NAME VALUE, integers and floats as its tools write them
    defaults = tmp_path / "copter.parm"
    lines = ["# ArduCopter defaults"]
    for name, (_t, value) in copter.params.items():
        lines.append(f"{name} {value:g}" if isinstance(value, float) else f"{name} {value}")
    lines.append("RTL_ALT,1500.000000")  # Mission Planner's comma and six decimals
    defaults.write_text("\n".join(ln for ln in lines if not ln.startswith("RTL_ALT "))
                        + "\n")
    r = gcs("param", "diff", defaults, "--url", copter.url)
    assert r.code == 0, r.out + r.err
    assert r.err.startswith("0 differ")
    assert gcs("param", "set", "RTL_ALT", "2500", "--url", copter.url).code == 0
    r = gcs("param", "diff", defaults, "--url", copter.url)
    assert r.code == Exit.FAILED
    assert r.out.split()[:5] == ["RTL_ALT", "file", "1500", "vehicle", "2500"]


def test_param_value_decoding_bytewise_and_c_cast():
    mav = mavlink.MAVLink(None)
    msg = mav.param_value_encode(b"RTL_ALT", 1500.0, mavlink.MAV_PARAM_TYPE_INT32, 1, 0)
    msg.pack(mav)
    decoded = mavlink.MAVLink(None).decode(bytearray(msg.get_msgbuf()))
    assert decode_param_value(decoded, C_CAST) == 1500
    # the same float read bytewise is the integer with the float's bit pattern
    assert decode_param_value(decoded) == 1153138688


# -- identity, modes, streams ----------------------------------------------------------------
def test_status_requests_the_streams_and_names_the_mode(gcs, copter):
    r = gcs("status", "--json", "--url", copter.url)
    assert r.code == 0, r.err
    import json

    s = json.loads(r.out)
    assert (s["autopilot"], s["type"], s["mode"], s["armed"]) == \
        ("ArduPilot", "quadrotor", "STABILIZE", False)
    assert s["battery_v"] == pytest.approx(12.4) and s["battery_pct"] == 93
    assert s["position_ned_m"] == pytest.approx([0, 0, 0])
    assert s["global"]["lat_deg"] == pytest.approx(47.397742, abs=1e-7)
    assert (s["landed_state"], s["landed"]) == ("ON_GROUND", True)
    assert set(s["streams_requested"].values()) == {"interval"}
    assert "PARAM_ENCODE_C_CAST" in s["version"]
    # SET_MESSAGE_INTERVAL at the requested rates [s of vehicle time]
    assert copter.intervals_s["ATTITUDE"] == pytest.approx(0.1)
    assert copter.intervals_s["SYS_STATUS"] == pytest.approx(0.5)


def test_without_set_message_interval_streams_come_by_request_data_stream(gcs):
    with ArduCopterPeer(free_udp_port(), message_interval=False) as copter:
        r = gcs("status", "--json", "--url", copter.url)
        assert r.code == 0, r.err
        import json

        s = json.loads(r.out)
        streams = s["streams_requested"]
        assert streams.pop("EXTENDED_SYS_STATE") == "refused"  # in no ArduCopter group
        assert set(streams.values()) == {"data stream"}
        asked = {m.req_stream_id: m.req_message_rate for m in copter.received
                 if m.get_type() == "REQUEST_DATA_STREAM"}
        assert asked == {mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: 2,
                         mavlink.MAV_DATA_STREAM_POSITION: 10,
                         mavlink.MAV_DATA_STREAM_EXTRA1: 10}
        assert s["battery_v"] == pytest.approx(12.4)
        assert s["position_ned_m"] == pytest.approx([0, 0, 0])
        # landed from HEARTBEAT (STANDBY) when EXTENDED_SYS_STATE never comes
        assert (s["landed_state"], s["landed"]) == (None, True)
        assert "landed" in gcs("status", "--url", copter.url).out


def test_modes_by_arducopter_name(copter):
    with Vehicle.connect(copter.url, timeout_s=5) as v:
        for name in ("GUIDED", "LOITER", "ALT_HOLD", "BRAKE", "STABILIZE"):
            v.set_mode(name)
            assert copter.mode == mavlink_mode(name) and v.state.mode_name == name
        sent = copter.commands(mavlink.MAV_CMD_DO_SET_MODE)[-1]
        assert (sent.param1, sent.param2) == (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0)
        with pytest.raises(ValueError, match="unknown ArduPilot mode 'HOLD'.*GUIDED"):
            v.set_mode("HOLD")


#: ArduCopter/mode.h, enum class Number (written out: an independent check of the table used)
MODE_NUMBERS = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
                "LAND": 9, "BRAKE": 17}


def mavlink_mode(name: str) -> int:
    return MODE_NUMBERS[name]


# -- missions --------------------------------------------------------------------------------
WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.3978123\t8.5457321\t5.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.3979877\t8.5456789\t7.5\t1
4\t0\t2\t177\t1\t2\t0\t0\t0\t0\t0\t1
5\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


def _uploaded(peer) -> list:
    return [m for m in list(peer.received) if m.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")]


@pytest.mark.parametrize("mission_int", [True, False])
def test_mission_upload_puts_home_at_item_0_and_verifies(gcs, tmp_path, mission_int):
    from gcs_tools import missionfile as mf

    path = tmp_path / "m.waypoints"
    path.write_text(WPL)
    items = mf.load(path).items  # the file's items without its home line
    with ArduCopterPeer(free_udp_port(), mission_int=mission_int) as copter:
        # a vehicle without MISSION_INT keeps what float32 degrees carry (~0.3 m): a
        # verify would rightly differ, so it is only asked where the integers go through
        verify = ("--verify",) if mission_int else ()
        r = gcs("mission", "upload", path, *verify, "--url", copter.url)
        assert r.code == 0, r.err
        if mission_int:
            assert f"verified: {len(items)} items match" in r.out
        stored = copter.mission
        assert len(stored) == len(items) + 1
        home = stored[0]
        assert (home[1], home[2]) == (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT)
        assert (home[7], home[8], home[9]) == (473977420, 85455940, 488.0)
        for it, st in zip(items, stored[1:], strict=True):
            assert st[2] == it.command
            if mission_int:
                assert (st[7], st[8]) == (it.x, it.y)  # exact integer coordinates
        assert stored[4][3] == 1.0  # DO_JUMP to the file's line 1: the vehicle's item 1
        # the peer asked with the legacy MISSION_REQUEST; the answer is its capability's
        sent = {m.get_type() for m in _uploaded(copter)}
        assert sent == ({"MISSION_ITEM_INT"} if mission_int else {"MISSION_ITEM"})
        if not mission_int:  # the float item is the exact integer / 1e7, as float32
            from gcs_tools.link import float32

            wp = next(m for m in _uploaded(copter) if m.seq == 2)
            assert (wp.x, wp.y) == (float32(473978123 / 1e7), float32(85457321 / 1e7))
        out = tmp_path / "back.waypoints"
        r = gcs("mission", "download", out, "--url", copter.url)
        assert r.code == 0, r.err
        assert any(m.get_type() == "MISSION_REQUEST_INT" for m in copter.received)
        back = mf.load(out)
        assert back.home == pytest.approx((47.397742, 8.545594, 488.0))
        assert [(it.command, it.param1) for it in back.items] == \
            [(it.command, it.param1) for it in items]
        if mission_int:
            assert [(it.x, it.y) for it in back.items] == [(it.x, it.y) for it in items]


# -- flying ----------------------------------------------------------------------------------
FLY = """steps:
  - takeoff: 10
  - goto: {north: 15, east: 5, up: 10, radius: 0.5, timeout: 30}
  - check: {north: 15, east: 5, up: 10, tol: 0.5, armed: true, mode: GUIDED, landed: false}
  - mode: BRAKE
  - land
"""


@pytest.mark.parametrize("message_interval", [True, False])
def test_fly_takes_off_in_guided_relative_and_sees_the_landing(gcs, tmp_path, message_interval):
    script = tmp_path / "f.yaml"
    script.write_text(FLY)
    with ArduCopterPeer(free_udp_port(), message_interval=message_interval) as copter:
        r = gcs("fly", script, "--url", copter.url)
        assert r.code == 0, r.out + r.err
        (takeoff,) = copter.commands(mavlink.MAV_CMD_NAV_TAKEOFF)
        assert takeoff.param7 == 10.0  # metres above home, not AMSL (488 + 10)
        # GUIDED and armed before NAV_TAKEOFF, in that order
        order = [(m.command, m.param1, m.param2) for m in copter.received
                 if m.get_type() == "COMMAND_LONG" and m.command in (
                     mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                     mavlink.MAV_CMD_NAV_TAKEOFF)][:3]
        assert [c for c, _p1, _p2 in order] == [mavlink.MAV_CMD_DO_SET_MODE,
                                                 mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                                 mavlink.MAV_CMD_NAV_TAKEOFF]
        assert order[0][2] == MODE_NUMBERS["GUIDED"] and order[1][1] == 1
        # landed, disarmed, where it was: the land step waited for that
        assert copter.land_complete and not copter.armed
        assert copter.pos == pytest.approx([15, 5, 0], abs=0.3)
        # without SET_MESSAGE_INTERVAL no EXTENDED_SYS_STATE ever came: landing was seen
        # from HEARTBEAT (STANDBY, disarmed) alone
        assert ("EXTENDED_SYS_STATE" in copter.intervals_s) == message_interval


SQUARE = _SQUARE + "end: land\n"


def test_mission_run_flies_the_square_in_auto(gcs, copter, tmp_path):
    import json

    path = tmp_path / "sq.yaml"
    path.write_text(SQUARE)
    out = tmp_path / "sum.json"
    r = gcs("mission", "run", path, "--json", out, "--max-xtrack", "0.5", "--mission-timeout",
            "60", "--step-timeout", "30", "--url", copter.url)
    assert r.code == 0, r.out + r.err
    sm = json.loads(out.read_text())
    assert sm["completed"] and sm["outcome"] == "complete"
    n = sm["file_items"]
    assert sm["reached"] == list(range(n))  # the file's numbering, not the vehicle's
    assert sm["takeoff_alt_m"] == 5.0 and sm["max_alt_m"] == pytest.approx(5.0, abs=0.3)
    assert sm["final_position_ned_m"] == pytest.approx([0, 0, 0], abs=0.3)
    assert copter.commands(mavlink.MAV_CMD_NAV_TAKEOFF)[0].param7 == 5.0
    assert not copter.armed


@pytest.mark.parametrize("interval_reply", [True, False], ids=["reply-before-ack", "ack-only"])
def test_timing_on_arducopter(gcs, tmp_path, interval_reply):
    """ArduPilot sends MESSAGE_INTERVAL before the ACK: the tool takes it there; with no
    answer at all it measures the interval from the arriving messages instead."""
    import json

    out = tmp_path / "t.json"
    with ArduCopterPeer(free_udp_port(), interval_reply=interval_reply) as copter:
        r = gcs("timing", "--rate", "20", "--duration", "2", "--rtt-count", "3", "--json", out,
                "--url", copter.url)
    assert r.code == 0, r.out + r.err
    rep = json.loads(out.read_text())
    if interval_reply:
        assert rep["interval_source"] == "MESSAGE_INTERVAL"
        assert rep["interval_us"] == 50_000  # what --rate 20 set, as the vehicle reports it
    else:
        assert rep["interval_source"] == "measured"
        # the peer sends every 50 ms of its clock to the nearest 10 ms loop step (at x5 speed)
        assert 40e3 <= rep["interval_us"] <= 60e3
        assert "measured" in r.out
    assert rep["received"] > 20 and rep["vehicle_speed"] == pytest.approx(5.0, rel=0.2)
    assert rep["rtt_ms"]["n"] == 3


def test_a_local_mission_goes_to_ardupilot_in_the_relative_frame(gcs, copter, tmp_path):
    from gcs_tools.geo import ned_to_geodetic

    path = tmp_path / "sq.yaml"
    path.write_text(SQUARE)
    r = gcs("mission", "upload", path, "--verify", "--url", copter.url)
    assert r.code == 0, r.err  # the verify compares with what ArduPilot was sent
    stored = copter.mission[1:]
    assert {st[1] for st in stored} == {mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
    takeoff, wp1 = stored[0], stored[1]
    assert (takeoff[2], takeoff[7], takeoff[8], takeoff[9]) == \
        (mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 5.0)
    lat, lon, _ = ned_to_geodetic((47.397742, 8.545594, 488.0), 20.0, 0.0, -5.0)
    assert (wp1[7], wp1[8], wp1[9]) == (round(lat * 1e7), round(lon * 1e7), 5.0)


def test_a_script_that_imported_pymavlink_first_still_speaks_mavlink_2(copter):
    """pymavlink picks MAVLink 1 when imported before MAVLINK20 is set; the library must
    not inherit that (MISSION_ITEM_INT's mission_type is a MAVLink 2 extension)."""
    import os
    import subprocess
    import sys

    from tests.emulator_process import ROOT

    script = (
        "from pymavlink import mavutil\n"  # first, without MAVLINK20
        "from gcs_tools.link import Vehicle\n"
        "from gcs_tools.missionfile import MissionItem\n"
        f"v = Vehicle.connect({copter.url!r}, timeout_s=10)\n"
        "v.mission_upload([MissionItem(seq=0, frame=6, command=16, x=473978123, "
        "y=85457321, z=5.0)])\n"
        "print(type(v.mav).__module__, v.mission_download()[0].x)\n")
    env = {k: val for k, val in os.environ.items() if k != "MAVLINK20"}
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, text=True,
                         capture_output=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["pymavlink.dialects.v20.ardupilotmega", "473978123"]
