"""The command line without a vehicle: help, exit codes, failure paths, offline tools."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from gcs_tools import fly, timing
from gcs_tools.errors import Exit, FileFormatError
from gcs_tools.link import Param
from gcs_tools.mission import cross_track_m, judged_until, planned_path
from gcs_tools.missionfile import read_yaml
from gcs_tools.param import read_param_file, same_value
from tests.emulator_process import ROOT, free_udp_port

SUBCOMMANDS = [
    ["connect"], ["status"], ["mission"], ["mission", "upload"], ["mission", "download"],
    ["mission", "clear"], ["mission", "run"], ["mission", "check"], ["param"],
    ["param", "list"], ["param", "get"], ["param", "set"], ["param", "save"],
    ["param", "load"], ["param", "diff"], ["fly"], ["timing"], ["log"], ["log", "record"],
    ["log", "info"], ["plot"], ["compare"],
]


@pytest.mark.parametrize("words", SUBCOMMANDS, ids=" ".join)
def test_help_everywhere(gcs, words):
    r = gcs(*words, "--help")
    assert r.code == 0
    assert "usage: python -m gcs_tools" in r.out


def test_no_subcommand_and_bad_options_are_usage_errors(gcs):
    assert gcs().code == Exit.USAGE
    r = gcs("mission", "upload")  # missing FILE
    assert r.code == Exit.USAGE and "required" in r.err
    assert gcs("timing", "--duration", "soon").code == Exit.USAGE
    assert gcs("status", "--timeout", "-1").code == Exit.USAGE


def test_no_vehicle_is_exit_3_within_the_timeout(gcs):
    port = free_udp_port()
    r = gcs("status", "--url", f"udpin:127.0.0.1:{port}", "--timeout", "1")
    assert r.code == Exit.NO_VEHICLE
    assert "no vehicle heartbeat" in r.err
    # it waited the timeout, and gave up after it (10 s of margin: a loaded 2-core machine)
    assert 0.9 < r.seconds < 11.0


def test_no_vehicle_exit_code_of_the_process():
    """What a shell script sees: the real process' exit status."""
    port = free_udp_port()
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "gcs_tools", "param", "get", "MIS_TAKEOFF_ALT",
                           "--url", f"udpin:127.0.0.1:{port}", "--timeout", "0.5"],
                          cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 3
    assert "error: no vehicle heartbeat" in proc.stderr
    assert time.monotonic() - t0 < 10


def test_busy_port_is_refused_with_exit_4(gcs):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = gcs("status", "--url", f"udpin:127.0.0.1:{port}", "--timeout", "60")
    assert r.code == Exit.LINK
    assert "already in use" in r.err
    assert r.seconds < 30  # refused at once, not after the 60 s heartbeat timeout


def test_malformed_mission_fails_before_connecting(gcs, tmp_path):
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n"
                   "1\t0\t3\t16\t0\t0\t0\t0\t47.39\t8.54\n")
    port = free_udp_port()
    for action in ("upload", "run"):
        r = gcs("mission", action, bad, "--url", f"udpin:127.0.0.1:{port}", "--timeout", "60")
        assert r.code == Exit.USAGE  # 2, not 3: the file was refused before any waiting
        assert f"{bad}:3: expected 12 fields" in r.err
        assert r.seconds < 30  # not after the 60 s heartbeat timeout


def test_mission_check_lists_items(gcs, tmp_path):
    f = tmp_path / "sq.csv"
    f.write_text("north,east,up\n20,0,5\n20,20,5\n")
    r = gcs("mission", "check", f)
    assert r.code == 0
    assert "csv, 2 items" in r.out and "NAV_WAYPOINT" in r.out
    r = gcs("mission", "check", tmp_path / "missing.yaml")
    assert r.code == Exit.USAGE and "cannot read" in r.err


def test_param_files_both_formats_and_errors(tmp_path):
    qgc = tmp_path / "a.params"
    qgc.write_text("# Onboard parameters\n1\t1\tMIS_TAKEOFF_ALT\t5.0\t9\n1\t1\tCTRL_TYPE\t1\t6\n")
    assert read_param_file(qgc) == {"MIS_TAKEOFF_ALT": (5.0, 9, 2), "CTRL_TYPE": (1, 6, 3)}
    mp = tmp_path / "b.parm"
    mp.write_text("MPC_XY_CRUISE 3.5\nCTRL_TYPE,1  # lqr\n")
    got = read_param_file(mp)
    assert got["MPC_XY_CRUISE"][0] == 3.5 and got["CTRL_TYPE"][0] == 1
    assert isinstance(got["CTRL_TYPE"][0], int)
    mp.write_text("MPC_XY_CRUISE 3.5\nMPC_XY_CRUISE 4\n")
    with pytest.raises(FileFormatError, match="listed twice") as err:
        read_param_file(mp)
    assert err.value.line == 2
    mp.write_text("A_VERY_LONG_PARAMETER_NAME 1\n")
    with pytest.raises(FileFormatError, match="1..16 characters"):
        read_param_file(mp)
    mp.write_text("X nan\n")
    with pytest.raises(FileFormatError, match="not finite"):
        read_param_file(mp)
    # floats compare as float32, what MAVLink carries
    assert same_value(Param("BAT_LOW_THR", 0.15000000596046448, 9), 0.15)
    assert not same_value(Param("BAT_LOW_THR", 0.15000000596046448, 9), 0.151)


def test_fly_script_errors_name_the_line(gcs, tmp_path):
    f = tmp_path / "f.yaml"
    f.write_text("steps:\n  - arm\n  - takeoff: 5\n  - goto: {north: 1, east: 2}\n")
    r = gcs("fly", f, "--check-only")
    assert r.code == Exit.USAGE and f"{f}:4: step 2 (goto): missing up" in r.err
    f.write_text("steps:\n  - arm\n  - jump: 3\n")
    r = gcs("fly", f, "--url", f"udpin:127.0.0.1:{free_udp_port()}", "--timeout", "60")
    assert r.code == Exit.USAGE and "unknown step 'jump'" in r.err
    assert r.seconds < 30  # refused before the 60 s heartbeat timeout
    f.write_text("steps:\n  - offboard:\n      setpoints:\n        - {north: 1, east: 1}\n")
    r = gcs("fly", f, "--check-only")
    assert r.code == Exit.USAGE and ":4: " in r.err and "needs north, east, up" in r.err


def test_fly_check_only_lists_steps_of_yaml_and_python(gcs, tmp_path):
    f = tmp_path / "f.yaml"
    f.write_text("timeout: 60\nsteps:\n  - arm\n  - takeoff: {alt: 5, timeout: 30}\n"
                 "  - attitude: {pitch: -5, thrust: 0.5, for: 1}\n  - land\n")
    r = gcs("fly", f, "--check-only")
    assert r.code == 0
    assert "takeoff(alt=5.0, timeout=30.0)  (line 4)" in r.out
    p = tmp_path / "f.py"
    p.write_text("STEPS = ['arm', {'takeoff': 3}, {'wait': 1}, 'land']\n")
    r = gcs("fly", p, "--check-only")
    assert r.code == 0 and "wait(seconds=1.0)" in r.out
    p.write_text("def fly(flight):\n    flight.arm()\n")
    assert "fly(flight) function" in gcs("fly", p, "--check-only").out
    p.write_text("def fly(flight:\n")
    r = gcs("fly", p, "--check-only")
    assert r.code == Exit.USAGE and "syntax error" in r.err


def test_euler_to_quaternion_matches_closed_forms():
    assert fly.euler_to_quat(0, 0, 0) == pytest.approx([1, 0, 0, 0])
    assert fly.euler_to_quat(0, 0, math.pi / 2) == pytest.approx(
        [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    w, x, y, z = fly.euler_to_quat(0, math.radians(-5), 0)
    assert math.degrees(2 * math.atan2(y, w)) == pytest.approx(-5)
    assert x == z == 0


def test_cross_track_is_the_distance_to_the_planned_polyline():
    m = read_yaml("waypoints:\n  - [20, 0, 5]\n  - [20, 20, 5]\n")
    path = planned_path(m.items, None, (0.0, 0.0, -5.0))
    assert path == [(0.0, 0.0, -5.0), (20.0, 0.0, -5.0), (20.0, 20.0, -5.0)]
    assert cross_track_m((10.0, 1.5, -5.0), path) == pytest.approx(1.5)
    assert cross_track_m((21.0, 10.0, -5.0), path) == pytest.approx(1.0)
    assert cross_track_m((10.0, 0.0, -3.0), path) == pytest.approx(2.0)  # vertical too
    assert cross_track_m((-3.0, -4.0, -5.0), path) == pytest.approx(5.0)  # before the start
    # a landing descends at the item's point (here: the last waypoint's); RTL ends judging
    m = read_yaml("takeoff: 5\nwaypoints:\n  - [20, 0, 5]\n  - [20, 20, 5]\nend: land\n")
    path = planned_path(m.items, None, (0.0, 0.0, 0.0))
    assert path == [(0.0, 0.0, 0.0), (0.0, 0.0, -5.0), (20.0, 0.0, -5.0), (20.0, 20.0, -5.0),
                    (20.0, 20.0, -5.0), (20.0, 20.0, 0.0)]
    assert cross_track_m((20.0, 20.0, -2.0), path) == pytest.approx(0.0)
    rtl = read_yaml("waypoints:\n  - [20, 0, 5]\nend: rtl\n")
    assert planned_path(rtl.items, None, (0.0, 0.0, -5.0))[-1] == (20.0, 0.0, -5.0)
    assert judged_until(rtl.items) == 1


def _report(**over) -> timing.TimingReport:
    base = dict(stream="ATTITUDE", interval_us=20000.0, window_wall_s=2.0,
                window_vehicle_s=8.0, vehicle_speed=4.0, received=400, expected=401.0, lost=1,
                rate_hz_vehicle=50.0, boot_jitter_us=timing.stats([0.0] * 10),
                arrival_jitter_us=timing.stats([10.0] * 98 + [900.0, 1000.0]),
                phase_jitter_us=timing.stats([1.0]), rtt_ms=timing.stats([0.5, 2.0]),
                load_pct=timing.stats([20.0, 30.0]),
                vehicle={"SLIPS": 12.0, "LATE_P99": 400.0},
                vehicle_window={"SLIPS": 2.0, "OVERRUNS": 0.0})
    base.update(over)
    return timing.TimingReport(**base)


def test_timing_thresholds_pass_and_fail():
    r = _report()
    assert r.failures(timing.Thresholds()) == []
    assert r.failures(timing.Thresholds(max_slips=2, p99_jitter_us=900, max_load_pct=30,
                                        max_late_p99_us=400, max_rtt_ms=2,
                                        min_rate_ratio=0.99)) == []
    fails = r.failures(timing.Thresholds(max_slips=0, p99_jitter_us=500, max_overruns=0,
                                         min_rate_ratio=1.0))
    assert [f.split(":")[0] for f in fails] == ["max_slips", "p99_jitter_us", "min_rate_ratio"]
    # a figure the vehicle did not report fails its threshold instead of passing silently
    assert _report(vehicle_window={}).failures(timing.Thresholds(max_slips=100)) != []
    lines = "\n".join(timing.format_report(r, timing.Thresholds(max_slips=0)))
    assert "FAIL (<= 0)" in lines and "gap jitter, arrival" in lines


def test_percentiles_and_fit():
    assert timing.percentile(list(range(1, 101)), 99) == 99
    assert timing.percentile([5.0], 50) == 5.0
    assert math.isnan(timing.percentile([], 50))
    a, b = timing.linear_fit([0, 1, 2, 3], [1, 3, 5, 7])
    assert (a, b) == pytest.approx((1, 2))


def _synthetic_ulog(path):
    """A 10 s flight written with the vehicle's ULogWriter: climb to 5 m, hold."""
    from fc.ulog import ULogWriter

    w = ULogWriter(path, info={"sys_name": "quadfc"}, params={"MIS_TAKEOFF_ALT": 5.0})
    for k in range(1001):
        t_us = k * 10_000
        t = k / 100
        z = -min(5.0, 1.5 * t)
        yaw = 0.1 * t
        q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        w.write("vehicle_attitude", t_us, *q)
        w.write("vehicle_local_position", t_us, 0.1 * t, 0.0, z, 0.1, 0.0, 0.0, yaw)
        w.write("vehicle_local_position_setpoint", t_us, 0.1 * t, 0.0, z, 0.1, 0.0, 0.0,
                0.0, 0.0, 0.0, yaw)
        w.write("vehicle_angular_velocity", t_us, 0.0, 0.0, 0.1)
        w.write("vehicle_attitude_setpoint", t_us, *q, 0.0, 0.0, -0.5)
        w.write("vehicle_thrust_setpoint", t_us, 0.0, 0.0, -20.0)
        w.write("vehicle_torque_setpoint", t_us, 0.01, -0.01, 0.0)
        w.write("rotor_speeds", t_us, *([700.0] * 4), *([699.0] * 4))
        w.write("controller_status", t_us, 0, False, False, True, 4, 3, 2)
        if k % 10 == 0:
            w.write("battery_status", t_us, 16.0, 10.0, 0.9)
            w.write("loop_timing", t_us, 20.0 + k % 7, 150.0 + k % 13, 500.0 + k % 11, k // 100,
                    0)
    w.close()


def test_plot_a_vehicle_ulog(gcs, tmp_path):
    log = tmp_path / "flight.ulg"
    _synthetic_ulog(log)
    from gcs_tools.plot import load_ulog

    data = load_ulog(log)
    pos = data["vehicle_local_position"]
    assert pos["t"][-1] == pytest.approx(10.0)
    assert pos["z"][-1] == pytest.approx(-5.0)
    r = gcs("plot", log, "--out", tmp_path / "png")
    assert r.code == 0
    names = sorted(p.name for p in (tmp_path / "png").iterdir())
    assert names == ["attitude.png", "position.png", "rotors.png", "thrust_torque.png",
                     "timing.png"]
    for name in names:
        head = (tmp_path / "png" / name).read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n"
    r = gcs("log", "info", log)
    assert r.code == 0 and "vehicle_local_position" in r.out and "1001 samples" in r.out


def test_plot_refuses_what_is_not_a_log(gcs, tmp_path):
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"\x00" * 64)
    r = gcs("plot", junk)
    assert r.code == Exit.USAGE and "no MAVLink messages" in r.err
    r = gcs("plot", tmp_path / "nope.ulg")
    assert r.code == Exit.USAGE and "no such file" in r.err


def test_tlog_writer_is_read_back_by_pymavlink(tmp_path):
    """The .tlog format: big-endian uint64 µs timestamp, then the MAVLink frame."""
    from pymavlink.dialects.v20 import common as mavlink

    from gcs_tools.log import TlogWriter, read_tlog

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    path = tmp_path / "t.tlog"
    w = TlogWriter(path)
    sent = []
    for i in range(5):
        msg = mav.attitude_encode(i * 20, 0.1 * i, 0.0, 0.0, 0.0, 0.0, 0.0)
        msg.pack(mav)
        mav.seq += 1
        w(msg)
        sent.append(msg)
        time.sleep(0.002)
    w.close()
    got = list(read_tlog(path))
    assert [m.time_boot_ms for _t, m in got] == [0, 20, 40, 60, 80]
    assert [m.roll for _t, m in got] == pytest.approx([0.1 * i for i in range(5)])
    stamps = [t for t, _m in got]
    assert stamps == sorted(stamps) and abs(stamps[0] - time.time()) < 60
    raw = path.read_bytes()
    assert int.from_bytes(raw[:8], "big") & 3 == 0  # received-message mark
    assert raw[8] == 0xFD  # MAVLink 2 frame follows the timestamp


def test_compare_maps_a_refused_trajectory_to_usage(gcs, tmp_path):
    r = gcs("compare", "--trajectory", "no_such_thing", "--duration", "1", "--out",
            tmp_path / "cmp")
    assert r.code == Exit.USAGE


def test_json_safe():
    assert timing.json_safe({"a": [1.0, math.nan], "b": np.float64(2.0).item()}) == \
        {"a": [1.0, None], "b": 2.0}
    json.dumps(timing.json_safe({"x": math.inf}), allow_nan=False)


def test_compare_writes_the_report(gcs, tmp_path):
    out = tmp_path / "cmp"
    r = gcs("compare", "--trajectory", "hover", "--duration", "0.5", "--out", out)
    assert r.code == 0, r.err
    text = (out / "report.md").read_text()
    assert "| rms_pos_err_m |" in text and "quat" in text and "lqr" in text
    assert f"report: {out / 'report.md'}" in r.out
    assert any(p.suffix == ".png" for p in out.iterdir())
