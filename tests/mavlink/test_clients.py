"""Integration: the real emulator (``python -m fc``) with unmodified MAVProxy and MAVSDK.

Each test starts the emulator on its own free port (``--out``), with a temporary data
directory, and drives the real client as a user would. The clients are test dependencies
(pyproject.toml): a missing one is a failure, not a skip.
"""

from __future__ import annotations

import asyncio
import math
import os
import sys
import time
from pathlib import Path

import pytest

from tests.emulator_process import (
    ChildProcess,
    EmulatorProcess,
    free_tcp_port,
    free_udp_port,
)

REPO = Path(__file__).resolve().parents[2]
T0 = time.monotonic()


def start_emulator(port: int, data_dir: Path, speedup: float = 1.0) -> EmulatorProcess:
    return EmulatorProcess(data_dir, [port], speedup=speedup, extra=["--duration", "600"])


def test_mavproxy(tmp_path):
    """Parameters (FTP NAK -> PARAM_REQUEST_LIST), bytewise INT32, a WPL mission with a home
    item, arming and a PX4 mode by DO_SET_MODE, the mode shown from HEARTBEAT."""
    port = free_udp_port()
    emu = start_emulator(port, tmp_path / "data")
    wpl = tmp_path / "mission.txt"
    wpl.write_text("QGC WPL 110\n"
                   "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1\n"
                   "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t5.0\t1\n"
                   "2\t0\t3\t16\t0\t2\t0\t0\t47.398\t8.5458\t10.0\t1\n"
                   "3\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1\n")
    mp = ChildProcess([os.path.join(os.path.dirname(sys.executable), "mavproxy.py"),
                  f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}"],
                 cwd=tmp_path, stdin=True)
    try:
        mp.expect(r"online system 1", timeout=15)
        # MAVProxy asks for the parameter file by FTP first; the vehicle NAKs it
        # (test_params.py::test_ftp_nak) and MAVProxy falls back to the list at once
        # (1.8 s measured, against its 12 s FTP timeout when ignored): how soon depends on
        # the machine's load, so only that the list arrives is asserted here
        n = int(mp.expect(r"Received (\d+) parameters", timeout=30).group(1))
        assert n > 30
        mp.send("param show GF_ACTION")
        mp.expect(r"GF_ACTION\s+2\b")  # INT32, bytewise
        mp.send("param set MIS_TAKEOFF_ALT 4.5")
        for _ in range(10):  # "show" prints MAVProxy's copy: updated by the PARAM_VALUE echo
            mp.send("param show MIS_TAKEOFF_ALT")
            if mp.expect(r"MIS_TAKEOFF_ALT\s+(\S+)").group(1) == "4.5":
                break
            time.sleep(0.2)
        else:
            raise AssertionError("PARAM_SET not echoed")
        mp.send(f"wp load {wpl}")
        mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout=10)
        mp.send("wp list")
        mp.expect(r"Requesting 4 waypoints")
        mp.expect(r"Saved 4 waypoints", timeout=5)  # the download completed (no final ACK)
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.send("long DO_SET_MODE 1 4 4")  # MISSION (MAVProxy's "mode" is broken for PX4)
        mp.expect(r"DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode (MISSION|AUTO)", timeout=5)
    finally:
        mp.stop(quit_command="exit", grace_s=1.0, kill=True)  # MAVProxy ignores SIGTERM
        emu.stop()


def test_mavproxy_flies_the_arducopter_identity(tmp_path):
    """MAVProxy's own ArduPilot commands, no workaround: parameters by ArduPilot name in
    cm (C cast), `wp load` with home as item 0, `mode GUIDED`, `arm throttle`,
    `takeoff 10`, `mode AUTO` (the mission goes on from the takeoff), `mode RTL`,
    `mode LAND` to the auto-disarm; `fence load` / `fence list` (an inclusion polygon round
    the flight, after MAVProxy's return point) and `rally load` / `rally list`."""
    port = free_udp_port()
    emu = EmulatorProcess(tmp_path / "data", [port], speedup=4.0,
                          extra=["--autopilot", "ardupilot", "--duration", "600"])
    wpl = tmp_path / "mission.txt"
    wpl.write_text("QGC WPL 110\n"
                   "0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1\n"
                   "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10.0\t1\n"
                   "2\t0\t3\t16\t0\t2\t0\t0\t47.39790\t8.5456\t10.0\t1\n"
                   "3\t0\t3\t16\t0\t2\t0\t0\t47.39790\t8.5458\t10.0\t1\n")
    # MAVProxy's fence file: the return point, then the polygon closed on its first vertex
    fence = tmp_path / "fence.txt"
    fence.write_text("47.397742 8.545594\n47.3970 8.5445\n47.3990 8.5445\n47.3990 8.5470\n"
                     "47.3970 8.5470\n47.3970 8.5445\n")
    rally = tmp_path / "rally.txt"
    rally.write_text("RALLY 47.39776 8.54560 30 0 0 0\n")
    mp = ChildProcess([os.path.join(os.path.dirname(sys.executable), "mavproxy.py"),
                       f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={tmp_path}"],
                      cwd=tmp_path, stdin=True)
    try:
        mp.expect(r"online system 1", timeout=15)
        mp.expect(r"Mode STABILIZE", timeout=5)  # ArduCopter's boot mode, from HEARTBEAT
        mp.expect(r"Received \d+ parameters", timeout=15)
        mp.send("param show RTL_ALT")
        mp.expect(r"RTL_ALT\s+6000\b")  # RTL_RETURN_ALT 60 m, in cm, an INT32 cast to float
        mp.send("param set RTL_ALT 2000")
        for _ in range(10):
            mp.send("param show RTL_ALT")
            if mp.expect(r"RTL_ALT\s+(\S+)").group(1) in ("2000", "2000.0"):
                break
            time.sleep(0.2)
        else:
            raise AssertionError("PARAM_SET RTL_ALT not echoed as 2000")
        mp.send(f"wp load {wpl}")
        mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", timeout=10)
        mp.send("wp list")
        mp.expect(r"Requesting 4 waypoints")
        mp.expect(r"Saved 4 waypoints", timeout=5)
        mp.send(f"fence load {fence}")
        mp.expect(r"Got MISSION_ACK: TYPE_FENCE: ACCEPTED", timeout=10)
        mp.send("fence list")
        mp.expect(r"Requesting 5 fence items")
        for lat, lon in [(47.397742, 8.545594), (47.3970, 8.5445), (47.3990, 8.5445),
                         (47.3990, 8.5470), (47.3970, 8.5470)]:  # back verbatim, in order
            m = mp.expect(r"^(500[01]) 0 (\S+) (\S+) .* p1=(\S+)", timeout=5)
            assert (float(m.group(2)), float(m.group(3))) == pytest.approx((lat, lon), abs=1e-7)
            assert float(m.group(4)) == (0.0 if m.group(1) == "5000" else 4.0)  # vertex count
        mp.expect(r"Saved 5 fence items", timeout=5)
        mp.send(f"rally load {rally}")
        mp.expect(r"Got MISSION_ACK: TYPE_RALLY: ACCEPTED", timeout=10)
        mp.send("rally list")
        m = mp.expect(r"^5100 \d+ (\S+) (\S+) ", timeout=10)
        assert (float(m.group(1)), float(m.group(2))) == pytest.approx((47.39776, 8.54560),
                                                                      abs=1e-7)
        mp.expect(r"Saved 1 rally items", timeout=5)
        mp.send("mode GUIDED")
        mp.expect(r"DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode GUIDED", timeout=5)
        mp.send("arm throttle")
        mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED")
        mp.send("takeoff 10")
        mp.expect(r"NAV_TAKEOFF: ACCEPTED")
        time.sleep(10.0 / 1.5 / 4.0 + 1.0)  # 10 m at MPC_TKO_SPEED 1.5 m/s, 4x
        mp.send("mode AUTO")
        mp.expect(r"Mode AUTO", timeout=5)
        mp.expect(r"waypoint 3", timeout=30)  # MISSION_CURRENT reached the last item
        mp.send("mode RTL")
        mp.expect(r"Mode RTL", timeout=5)
        mp.send("mode LAND")
        mp.expect(r"Mode LAND", timeout=5)
        mp.expect(r"DISARMED", timeout=40)  # landed, then COM_DISARM_LAND
    finally:
        mp.stop(quit_command="exit", grace_s=1.0, kill=True)
        emu.stop()


@pytest.mark.filterwarnings("ignore::FutureWarning")
def test_mavsdk(tmp_path):
    """Connect and health, params, a mission round trip, arm, takeoff, mission to the end,
    offboard, land: MAVSDK's PX4 paths, unmodified."""
    from mavsdk import System  # noqa: PLC0415
    from mavsdk.mission import MissionItem, MissionPlan  # noqa: PLC0415
    from mavsdk.offboard import PositionNedYaw  # noqa: PLC0415

    port = free_udp_port()
    emu = start_emulator(port, tmp_path / "data", speedup=2.0)

    async def fly() -> None:
        drone = System(port=free_tcp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        async for health in drone.telemetry.health():
            if health.is_global_position_ok and health.is_home_position_ok and \
                    health.is_armable:
                break
        version = await drone.info.get_version()
        assert (version.flight_sw_major, version.flight_sw_minor) == (1, 15)
        await drone.param.set_param_float("MPC_XY_CRUISE", 6.0)
        assert await drone.param.get_param_float("MPC_XY_CRUISE") == 6.0
        await drone.param.set_param_int("NAV_DLL_ACT", 1)
        assert await drone.param.get_param_int("NAV_DLL_ACT") == 1
        await drone.action.set_takeoff_altitude(3.0)
        home = await anext(drone.telemetry.position())
        nan = math.nan
        items = [MissionItem(home.latitude_deg + 2e-5 * i, home.longitude_deg, 4.0, 5.0, True,
                             nan, nan, MissionItem.CameraAction.NONE, nan, nan, nan, nan, nan,
                             MissionItem.VehicleAction.NONE) for i in range(1, 4)]
        await drone.mission.upload_mission(MissionPlan(items))
        plan = await drone.mission.download_mission()
        assert [round(i.latitude_deg, 7) for i in plan.mission_items] == \
            [round(i.latitude_deg, 7) for i in items]
        await drone.action.arm()
        await drone.action.takeoff()
        async for in_air in drone.telemetry.in_air():
            if in_air:
                break
        async for pos in drone.telemetry.position():
            if pos.relative_altitude_m > 2.5:
                break
        await drone.mission.start_mission()
        async for progress in drone.mission.mission_progress():
            if progress.current == progress.total:
                break
        assert await drone.mission.is_mission_finished()
        await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -3.0, 0.0))
        await drone.offboard.start()
        await asyncio.sleep(1.0)
        await drone.offboard.stop()
        await drone.action.land()

    try:
        asyncio.run(asyncio.wait_for(fly(), timeout=60))
    finally:
        emu.stop()
