"""Every subcommand against a running emulator (``python -m fc --speedup 4``) over UDP.

The ground tools see the vehicle only through MAVLink on 127.0.0.1; the checks use numbers
the flight must produce (a 20 m square, a 5 m takeoff) and the failure paths a script
relies on (rejections -> 1, bad files -> 2 and nothing sent, a lost vehicle -> 3).
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from pyulog import ULog

from gcs_tools import missionfile as mf
from gcs_tools.errors import CommandRejected, Exit
from gcs_tools.link import Vehicle

from .conftest import SQUARE, start_emulator

WPL_WITH_HOME = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t22\t0\t0\t0\tnan\t0\t0\t5.0\t1
2\t0\t3\t16\t0\t1.5\t0\tnan\t47.3978\t8.5457\t5.0\t1
3\t0\t2\t178\t1\t3.0\t-1\t0\t0\t0\t0\t1
4\t0\t3\t16\t2\t0\t0\t45\t47.3979\t8.5456\t7.5\t1
5\t0\t3\t21\t0\t0\t0\tnan\t0\t0\t0\t1
"""


def _ulog_topic(path, name):
    ulog = ULog(str(path))
    return next(d for d in ulog.data_list if d.name == name).data


# -- status and monitor ----------------------------------------------------------------------
def test_status_shows_the_vehicle(gcs, shared_emulator):
    r = gcs("status", "--url", shared_emulator.url, "--json")
    assert r.code == 0, r.err
    s = json.loads(r.out)
    assert (s["sysid"], s["compid"], s["autopilot"], s["type"]) == (1, 1, "PX4", "quadrotor")
    assert (s["mode"], s["armed"], s["landed_state"]) == ("HOLD", False, "ON_GROUND")
    assert s["home"]["lat_deg"] == pytest.approx(47.397742, abs=1e-6)
    assert s["home"]["alt_amsl_m"] == pytest.approx(488.0)
    assert s["global"]["lat_deg"] == pytest.approx(47.397742, abs=1e-6)
    assert s["position_ned_m"] == pytest.approx([0, 0, 0], abs=0.01)
    assert 15.0 < s["battery_v"] < 17.0 and s["battery_pct"] == 100
    assert "MISSION_INT" in s["version"]
    assert s["rates_hz"]["ATTITUDE"] > 0
    assert s["vehicle_clock_speed"] > 0
    r = gcs("connect", "--url", shared_emulator.url)
    assert r.code == 0 and "HOLD" in r.out and "disarmed" in r.out


def test_monitor_refreshes_with_stream_rates(gcs, shared_emulator):
    r = gcs("connect", "--monitor", "--plain", "--duration", "1.6", "--interval", "0.5",
            "--url", shared_emulator.url)
    assert r.code == 0, r.err
    blocks = [b for b in r.out.split("\n\n") if b.strip()]
    assert len(blocks) >= 3
    last = blocks[-1]
    assert "streams" in last and "HEARTBEAT" in last
    rate = float(last.split("ATTITUDE ", 1)[1].split("Hz")[0])
    assert rate > 10.0  # 50 Hz of vehicle time, faster in wall time at --speedup 4


# -- parameters ------------------------------------------------------------------------------
def test_param_get_decodes_real32_and_bytewise_int32(gcs, shared_emulator):
    r = gcs("param", "get", "MIS_TAKEOFF_ALT", "FC_ATT_RATE", "CTRL_TYPE", "MAV_SYS_ID",
            "--url", shared_emulator.url)
    assert r.code == 0, r.err
    values = {ln.split()[0]: ln.split()[1:] for ln in r.out.splitlines()}
    assert values == {"MIS_TAKEOFF_ALT": ["2.5", "REAL32"], "FC_ATT_RATE": ["500", "INT32"],
                      "CTRL_TYPE": ["0", "INT32"], "MAV_SYS_ID": ["1", "INT32"]}


def test_param_set_refused_and_unknown(gcs, shared_emulator):
    url = shared_emulator.url
    r = gcs("param", "set", "MPC_XY_CRUISE", "4.25", "--url", url)
    assert r.code == 0 and "-> 4.25" in r.out
    r = gcs("param", "set", "FC_NAV_RATE", "25", "--url", url)
    assert r.code == 0 and "50 -> 25" in r.out
    r = gcs("param", "set", "FC_NAV_RATE", "3", "--url", url)  # does not divide 1000 Hz
    assert r.code == Exit.FAILED
    assert "refused, value in force 25" in r.err and "divide" in r.err
    assert gcs("param", "set", "MPC_XY_CRUISE", "99", "--url", url).code == Exit.FAILED
    r = gcs("param", "set", "CTRL_TYPE", "0.5", "--url", url)
    assert r.code == Exit.FAILED and "not an integer" in r.err
    r = gcs("param", "get", "NO_SUCH_PARAM", "--url", url)
    assert r.code == Exit.FAILED and "unknown to the vehicle" in r.err
    r = gcs("param", "get", "MPC_XY_CRUISE", "FC_NAV_RATE", "--url", url)
    assert r.out.split() == ["MPC_XY_CRUISE", "4.25", "REAL32", "FC_NAV_RATE", "25", "INT32"]
    assert gcs("param", "set", "FC_NAV_RATE", "50", "--url", url).code == 0
    assert gcs("param", "set", "MPC_XY_CRUISE", "5", "--url", url).code == 0


def test_param_save_diff_load(gcs, shared_emulator, tmp_path):
    url = shared_emulator.url
    qgc, mp = tmp_path / "all.params", tmp_path / "all.parm"
    assert gcs("param", "save", qgc, "--url", url).code == 0
    assert gcs("param", "save", mp, "--url", url).code == 0
    lines = [ln for ln in qgc.read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) > 40 and "1\t1\tMIS_TAKEOFF_ALT\t2.5\t9" in lines
    assert "1\t1\tFC_ATT_RATE\t500\t6" in lines
    assert gcs("param", "diff", qgc, "--url", url).code == 0
    assert gcs("param", "set", "MIS_TAKEOFF_ALT", "3.5", "--url", url).code == 0
    r = gcs("param", "diff", mp, "--url", url)
    assert r.code == Exit.FAILED
    assert r.out.split()[:5] == ["MIS_TAKEOFF_ALT", "file", "2.5", "vehicle", "3.5"]
    r = gcs("param", "load", qgc, "--url", url)
    assert r.code == 0 and "changed 1," in r.out
    assert gcs("param", "diff", qgc, "--url", url).code == 0
    r = gcs("param", "list", "MPC_XY_*", "--json", "--url", url)
    # values as the vehicle holds them: float32 (0.6 reads 0.6000000238...)
    assert json.loads(r.out) == pytest.approx(
        {"MPC_XY_CRUISE": 5.0, "MPC_XY_MAN_EXPO": 0.6, "MPC_XY_VEL_MAX": 12.0}, rel=1e-7)
    bad = tmp_path / "bad.parm"
    bad.write_text("MIS_TAKEOFF_ALT 3\nNOT_A_PARAM 1\n")
    r = gcs("param", "load", bad, "--url", url)
    assert r.code == Exit.FAILED and "NOT_A_PARAM (line 2)" in r.err
    assert gcs("param", "set", "MIS_TAKEOFF_ALT", "2.5", "--url", url).code == 0


# -- missions --------------------------------------------------------------------------------
def test_mission_upload_download_round_trip(gcs, shared_emulator, tmp_path):
    url = shared_emulator.url
    wpl = tmp_path / "m.waypoints"
    wpl.write_text(WPL_WITH_HOME)
    r = gcs("mission", "upload", wpl, "--verify", "--url", url)
    assert r.code == 0, r.err
    assert "uploaded 5 items" in r.out and "verified: 5 items match" in r.out
    plan = tmp_path / "back.plan"
    assert gcs("mission", "download", plan, "--url", url).code == 0
    sent, back = mf.load(wpl).items, mf.load(plan).items
    assert len(back) == 5 and all(a.same_as(b) for a, b in zip(sent, back, strict=True))
    # download as WPL: the home line is the vehicle's, the items follow
    r = gcs("mission", "download", "-", "--url", url)
    assert r.out.splitlines()[1].split("\t")[8:11] == ["47.39774200", "8.54559400", "488.000000"]
    again = mf.read_wpl(r.out)
    assert all(a.same_as(b) for a, b in zip(sent, again.items, strict=True))


def test_malformed_mission_uploads_nothing(gcs, shared_emulator, tmp_path):
    url = shared_emulator.url
    good = tmp_path / "good.yaml"
    good.write_text(SQUARE)
    assert gcs("mission", "upload", good, "--url", url).code == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text(SQUARE.replace("  - [20, 20, 5]", "  - [20, 20]"))
    r = gcs("mission", "upload", bad, "--url", url)
    assert r.code == Exit.USAGE
    assert f"{bad}:4: waypoint 1: expected [north, east, up]" in r.err
    with Vehicle.connect(url, timeout_s=5) as v:
        items = v.mission_download()
    assert [it.command for it in items] == [22, 16, 16, 16, 16]  # still the good one
    assert items[2].x == 200000 and items[2].y == 200000


def test_rejected_upload_is_exit_1_and_keeps_the_old_mission(gcs, shared_emulator, tmp_path):
    url = shared_emulator.url
    good = tmp_path / "good.yaml"
    good.write_text(SQUARE)
    assert gcs("mission", "upload", good, "--url", url).code == 0
    bad = tmp_path / "unsupported.waypoints"
    bad.write_text(WPL_WITH_HOME.replace("4\t0\t3\t16\t2", "4\t0\t3\t31000\t2"))
    r = gcs("mission", "upload", bad, "--url", url)
    assert r.code == Exit.FAILED
    assert "mission rejected: UNSUPPORTED (3) at item 3" in r.err
    with Vehicle.connect(url, timeout_s=5) as v:
        assert len(v.mission_download()) == 5  # the square, untouched
        v.mission_clear()
        assert v.mission_download() == []


def test_mission_clear(gcs, shared_emulator, tmp_path):
    url = shared_emulator.url
    f = tmp_path / "m.csv"
    f.write_text("north,east,up\n5,0,3\n")
    assert gcs("mission", "upload", f, "--url", url).code == 0
    r = gcs("mission", "clear", "--url", url)
    assert r.code == 0 and "cleared" in r.out
    r = gcs("mission", "download", "-", "--url", url)
    assert r.out.strip().splitlines()[1:] == [r.out.strip().splitlines()[1]]  # home only


# -- commands through the library ------------------------------------------------------------
def test_command_results_and_rejections(shared_emulator):
    with Vehicle.connect(shared_emulator.url, timeout_s=5) as v:
        assert v.command(31010, check=False) == 3  # MAV_CMD_USER_1: UNSUPPORTED
        with pytest.raises(CommandRejected) as err:
            v.set_mode("MANUAL")  # needs RC input the emulator does not have
        assert err.value.result == 2 and "needs an RC" in err.value.reason
        with pytest.raises(CommandRejected, match="DENIED"):
            v.set_mode("MISSION")  # no mission uploaded
        assert v.get_message_interval(30) == 20000  # ATTITUDE at 50 Hz


# -- timing ----------------------------------------------------------------------------------
def test_timing_passes_generous_thresholds(gcs, shared_emulator, tmp_path):
    out = tmp_path / "timing.json"
    r = gcs("timing", "--url", shared_emulator.url, "--duration", "2", "--rate", "50",
            "--rtt-count", "5", "--json", out, "--p99-jitter-us", "1e6", "--max-slips", "1e9",
            "--max-rtt-ms", "1e4", "--min-rate-ratio", "0.5", "--max-load-pct", "100")
    assert r.code == 0, r.out + r.err
    doc = json.loads(out.read_text())
    assert doc["ok"] is True and doc["failures"] == []
    assert doc["interval_us"] == 20000
    assert doc["received"] > 20
    assert doc["rate_hz_vehicle"] == pytest.approx(50.0, rel=0.05)
    # streams are scheduled in the vehicle's own clock: most gaps are exactly 20 ms there
    assert doc["boot_jitter_us"]["p50"] == 0.0
    assert doc["rtt_ms"]["n"] == 5
    assert {"LOAD", "SLIPS", "TICK_P99"} <= set(doc["vehicle"])
    assert "gap jitter, arrival" in r.out and "pass (<= 1e+06)" in r.out
    with Vehicle.connect(shared_emulator.url, timeout_s=5) as v:
        assert v.get_message_interval(30) == 20000  # restored to the default


def test_timing_fails_impossible_thresholds(gcs, shared_emulator):
    r = gcs("timing", "--url", shared_emulator.url, "--duration", "1.5", "--rate", "100",
            "--rtt-count", "3", "--json", "-", "--p99-jitter-us", "0.001",
            "--max-rtt-ms", "0.000001")
    assert r.code == Exit.FAILED
    doc = json.loads(r.out)
    assert doc["ok"] is False
    assert [f.split(":")[0] for f in doc["failures"]] == ["p99_jitter_us", "max_rtt_ms"]
    assert doc["interval_us"] == 10000
    assert "timing threshold(s) not met" in r.err


# -- logs ------------------------------------------------------------------------------------
def test_log_record_is_a_tlog_pymavlink_reads(gcs, shared_emulator, tmp_path):
    from pymavlink import mavutil

    tlog = tmp_path / "flight.tlog"
    r = gcs("log", "record", tlog, "--duration", "1.5", "--url", shared_emulator.url)
    assert r.code == 0, r.err
    mlog = mavutil.mavlink_connection(str(tlog))
    counts: dict[str, int] = {}
    boots = []
    while (m := mlog.recv_match()) is not None:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        if m.get_type() == "ATTITUDE":
            boots.append(m.time_boot_ms)
            assert m.get_srcSystem() == 1
    assert counts["HEARTBEAT"] >= 1 and counts["ATTITUDE"] > 20
    assert boots == sorted(boots)
    r = gcs("plot", tlog, "--out", tmp_path / "png")
    assert r.code == 0
    assert {p.name for p in (tmp_path / "png").iterdir()} >= {"position.png", "attitude.png",
                                                            "timing.png"}


def test_lost_vehicle_is_exit_3(gcs, tmp_path):
    emu = start_emulator(tmp_path, "--duration", "6")  # 6 s vehicle time = 1.5 s wall
    try:
        r = gcs("log", "record", tmp_path / "x.tlog", "--duration", "20", "--url", emu.url)
    finally:
        emu.stop()
    assert r.code == Exit.NO_VEHICLE
    assert "lost: no HEARTBEAT" in r.err
    assert r.seconds < 19  # gave up on the silence, before the 20 s it was asked to record


# -- flights ---------------------------------------------------------------------------------
def test_mission_run_flies_the_20m_square(gcs, emulator, tmp_path):
    f = tmp_path / "square.yaml"
    f.write_text(SQUARE)
    out = tmp_path / "summary.json"
    r = gcs("mission", "run", f, "--url", emulator.url, "--json", out, "--max-xtrack", "2.0")
    assert r.code == 0, r.out + r.err
    s = json.loads(out.read_text())
    assert s["completed"] and s["items_reached"] == 5 and s["reached"] == [0, 1, 2, 3, 4]
    assert s["max_cross_track_m"] < 1.0  # corners blended within the 2 m acceptance radius
    assert s["max_alt_m"] == pytest.approx(5.0, abs=0.3)
    assert s["final_position_ned_m"][:2] == pytest.approx([0, 0], abs=1.0)
    assert s["final_position_ned_m"][2] == pytest.approx(0, abs=0.1)
    # 80 m at the default 5 m/s cruise, plus corners: longer than 16 s of vehicle time
    assert 16.0 < s["mission_duration_s"] < 120.0
    assert "COMPLETED" in r.out and "5 of 5 reached" in r.out
    # the vehicle's own log of the same flight
    emulator.stop()
    (log,) = emulator.ulogs()
    pos = _ulog_topic(log, "vehicle_local_position")
    assert -pos["z"].min() == pytest.approx(5.0, abs=0.3)
    assert pos["x"].max() == pytest.approx(20.0, abs=1.0)
    assert pos["y"].max() == pytest.approx(20.0, abs=1.0)
    assert pos["z"][-1] == pytest.approx(0.0, abs=0.05)
    status = _ulog_topic(log, "controller_status")
    assert status["armed"].all()  # one log per arming: it ends at the disarm


def test_mission_run_with_a_cross_track_limit_it_cannot_meet(gcs, emulator, tmp_path):
    f = tmp_path / "square.csv"
    f.write_text("north,east,up\n8,0,3\n8,8,3\n")
    r = gcs("mission", "run", f, "--url", emulator.url, "--max-xtrack", "0.000001", "-q")
    assert r.code == Exit.FAILED
    assert "cross-track" in r.err and "2 of 2 reached" in r.out


def test_takeoff_to_5m_ends_at_z_minus_5_in_the_ulog(gcs, emulator, tmp_path):
    f = tmp_path / "hover.py"  # the Python form of a flight script: fly(flight)
    f.write_text("def fly(flight):\n"
                 "    flight.arm()\n"
                 "    flight.takeoff(5.0, timeout_s=40)\n"
                 "    flight.wait(3.0)\n"
                 "    flight.check(up=5.0, tol=0.2, armed=True, mode='HOLD')\n")
    r = gcs("fly", f, "--url", emulator.url)
    assert r.code == 0, r.out + r.err
    assert emulator.stop() == 0  # SIGTERM while hovering: the ULog is closed cleanly
    (log,) = emulator.ulogs()
    pos = _ulog_topic(log, "vehicle_local_position")
    sp = _ulog_topic(log, "vehicle_local_position_setpoint")
    assert pos["z"][0] == pytest.approx(0.0, abs=0.01)
    assert pos["z"][-1] == pytest.approx(-5.0, abs=0.1)
    assert sp["z"][-1] == pytest.approx(-5.0, abs=0.01)
    assert np.all(np.diff(pos["timestamp"].astype(np.int64)) > 0)
    att = _ulog_topic(log, "vehicle_attitude")
    assert math.hypot(att["q[1]"][-1], att["q[2]"][-1]) < 0.02  # level in the hover
    status = _ulog_topic(log, "controller_status")
    assert (status["armed"][-1], status["main_mode"][-1], status["sub_mode"][-1]) == (1, 4, 3)


HOP = """timeout: 200
steps:
  - arm
  - takeoff: 4
  - goto: {north: 8, east: 0, up: 4, radius: 0.4}
  - check: {north: 8, east: 0, up: 4, tol: 0.5}
  - offboard:
      setpoints:
        - {north: 8, east: 6, up: 5, yaw: 90, until_reached: true, radius: 0.4}
        - {velocity: [0, -1, 0], for: 2}
  - check: {north: 8, east: 4, up: 5, tol: 0.6}
  - attitude: {roll: 0, pitch: -5, thrust: hover, for: 1}
  - mode: HOLD
  - wait: 1
  - param: {MPC_XY_CRUISE: 3}
  - land
  - check: {armed: false, landed: true}
"""


def test_fly_script_with_goto_offboard_attitude_and_land(gcs, emulator, tmp_path):
    f = tmp_path / "hop.yaml"
    f.write_text(HOP)
    out = tmp_path / "fly.json"
    r = gcs("fly", f, "--url", emulator.url, "--json", out)
    assert r.code == 0, r.out + r.err
    doc = json.loads(out.read_text())
    assert doc["ok"] and [s["kind"] for s in doc["steps"]] == [
        "arm", "takeoff", "goto", "check", "offboard", "check", "attitude", "mode", "wait",
        "param", "land", "check"]
    assert doc["steps"][8]["vehicle_s"] == pytest.approx(1.0, abs=0.1)  # vehicle time
    assert "hover thrust estimate" in r.out
    with Vehicle.connect(emulator.url, timeout_s=5) as v:
        assert v.param_get("MPC_XY_CRUISE").value == 3.0


def test_fly_step_timeouts_and_rejections_fail_the_flight(gcs, emulator, tmp_path):
    f = tmp_path / "far.yaml"
    f.write_text("steps:\n  - arm\n  - takeoff: 3\n  - goto: {north: 500, east: 0, up: 3, "
                 "timeout: 1}\n  - land\n")
    t0 = time.monotonic()
    r = gcs("fly", f, "--url", emulator.url, "--json", tmp_path / "f.json")
    assert r.code == Exit.FAILED
    assert "step 2 goto (line 4)" in r.err and "not within 1 s" in r.err
    assert time.monotonic() - t0 < 30
    doc = json.loads((tmp_path / "f.json").read_text())
    assert [s["ok"] for s in doc["steps"]] == [True, True, False]
    f.write_text("steps:\n  - mode: MANUAL\n")
    r = gcs("fly", f, "--url", emulator.url)
    assert r.code == Exit.FAILED and "DENIED" in r.err
    f.write_text("steps:\n  - check: {up: 50, tol: 1}\n")
    r = gcs("fly", f, "--url", emulator.url)
    assert r.code == Exit.FAILED and "expected 50" in r.err


def test_a_repeated_mode_command_is_executed(shared_emulator):
    """HOLD -> POSCTL -> HOLD -> POSCTL with DO_SET_MODE, each a new command (confirmation 0)."""
    from gcs_tools.link import mavlink

    with Vehicle.connect(shared_emulator.url, timeout_s=5) as v:
        for main in (3, 4, 3):
            sub = 3 if main == 4 else 0
            assert v.command(mavlink.MAV_CMD_DO_SET_MODE, param1=1, param2=main,
                             param3=sub) == 0
            v.wait_until(lambda s, m=(main, sub): s.mode == m, 3.0, f"mode {main},{sub}")
        v.set_mode("HOLD")
