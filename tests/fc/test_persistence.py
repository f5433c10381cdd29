"""Parameters and the mission survive a restart; a kill -9 mid-save never corrupts a file."""

import json
import math
import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from fc.emulator import Emulator
from fc.mission import MissionItem
from fc.params import atomic_write_text


def free_outputs():
    return [("127.0.0.1", 9)]  # discard port: nothing listens, sends are ignored


def test_parameters_and_mission_survive_a_restart(tmp_path):
    items = [MissionItem(seq=i, frame=6, command=16, param1=0.0, param2=2.0, param4=math.nan,
                         x=473977420 + 100 * i, y=85455940, z=10.0 + i) for i in range(50)]
    emu = Emulator(data_dir=tmp_path, outputs=free_outputs())
    emu.sim.fc.params.set("MIS_TAKEOFF_ALT", 7.5)
    emu.sim.fc.params.set("CTRL_TYPE", 1)
    emu.sim.fc.mission.replace(items)
    emu.close()

    again = Emulator(data_dir=tmp_path, outputs=free_outputs())
    try:
        fc = again.sim.fc
        assert fc.params["MIS_TAKEOFF_ALT"] == 7.5
        assert fc.params["CTRL_TYPE"] == 1 and fc.controller.name == "lqr"
        assert len(fc.mission) == 50
        for a, b in zip(fc.mission.items, items, strict=True):
            assert (a.x, a.y, a.z, a.command, a.frame) == (b.x, b.y, b.z, b.command, b.frame)
            assert math.isnan(a.param4)
    finally:
        again.close()


def test_fence_and_rally_survive_a_restart_and_a_broken_fence_file_is_not_loaded(tmp_path):
    fence = [MissionItem(seq=i, frame=6, command=5001, param1=3.0, x=473977420 + 500 * dx,
                         y=85455940 + 500 * dy, mission_type=1)
             for i, (dx, dy) in enumerate(((-1, -1), (1, -1), (0, 1)))]
    rally = [MissionItem(seq=0, frame=6, command=5100, x=473977520, y=85455940, z=12.0,
                         mission_type=2)]
    emu = Emulator(data_dir=tmp_path, outputs=free_outputs())
    emu.sim.fc.fence.replace(fence)
    emu.sim.fc.rally.replace(rally)
    emu.close()
    again = Emulator(data_dir=tmp_path, outputs=free_outputs())
    try:
        fc = again.sim.fc
        assert [(a.command, a.x, a.y) for a in fc.fence.items] == \
            [(b.command, b.x, b.y) for b in fence]
        assert len(fc.fence_areas) == 1 and fc.rally.items[0].z == 12.0
    finally:
        again.close()
    data = json.loads((tmp_path / "fence.json").read_text())
    data["items"] = data["items"][:2]  # a triangle cut to two vertices
    (tmp_path / "fence.json").write_text(json.dumps(data))
    third = Emulator(data_dir=tmp_path, outputs=free_outputs())
    try:
        assert third.sim.fc.fence.items == () and third.sim.fc.fence_areas == ()
        assert any("fence.json" in p for p in third.problems)
    finally:
        third.close()


def test_a_corrupt_parameter_file_does_not_stop_the_vehicle_booting(tmp_path):
    (tmp_path / "params.json").write_text("{not json")
    emu = Emulator(data_dir=tmp_path, outputs=free_outputs())
    try:
        assert emu.problems and "params.json" in emu.problems[0]
        assert any("Storage" in e[2] for e in emu.sim.fc.events if e[0] == "statustext")
    finally:
        emu.close()


WRITER = textwrap.dedent("""
    import sys
    from fc.params import atomic_write_text
    path = sys.argv[1]
    versions = [("A" * 400_000), ("B" * 400_000)]
    i = 0
    print("ready", flush=True)
    while True:
        atomic_write_text(path, '{"v": "' + versions[i % 2] + '"}')
        i += 1
""")


@pytest.mark.parametrize("seed", [1])
def test_kill_9_during_saves_leaves_the_old_or_the_new_file(tmp_path, seed):
    rng = random.Random(seed)
    path = tmp_path / "params.json"
    atomic_write_text(path, '{"v": "' + "A" * 400_000 + '"}')
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    for _ in range(25):
        child = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], env=env,
                                 stdout=subprocess.PIPE, text=True)
        assert child.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.05))
        child.send_signal(signal.SIGKILL)
        child.wait()
        value = json.loads(path.read_text())["v"]  # parses: never torn
        assert value in ("A" * 400_000, "B" * 400_000)
    leftovers = [p for p in tmp_path.iterdir() if p.name != "params.json"]
    assert all(p.name.startswith(".params.json.") for p in leftovers)  # only temp files


def test_a_parameter_set_is_on_disk_when_its_echo_arrives(tmp_path):
    """PARAM_SET over UDP, wait for the PARAM_VALUE echo with the new value, kill -9 the
    vehicle 0-2 ms later, 8 times: the value is in params.json every time (the echo waits
    for the write, fc/mavlink/params.py), and the vehicle boots with the last one."""
    from pymavlink import mavutil  # noqa: PLC0415

    from tests.emulator_process import EmulatorProcess  # noqa: PLC0415

    rng = random.Random(20)
    data = tmp_path / "data" / "params.json"
    value = 5.0
    for _ in range(8):
        value += 0.25
        emu = EmulatorProcess(tmp_path, extra=["--no-log"])
        gcs = mavutil.mavlink_connection(emu.url, source_system=255, source_component=190)
        try:
            assert gcs.wait_heartbeat(timeout=10) is not None
            echo = None
            deadline = time.monotonic() + 10.0
            while echo is None and time.monotonic() < deadline:
                gcs.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", value,
                                       mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                end = time.monotonic() + 0.5  # MAVSDK's retry interval
                while echo is None and time.monotonic() < end:
                    m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
                    if m is not None and m.param_id == "MPC_XY_CRUISE" and \
                            abs(m.param_value - value) < 1e-6:
                        echo = m
            assert echo is not None, "no echo of the new value"
            time.sleep(rng.uniform(0.0, 0.002))
            emu.proc.kill()
            emu.proc.wait(10)
        finally:
            gcs.close()
            if emu.proc.poll() is None:
                emu.proc.kill()
                emu.proc.wait(10)
        saved = json.loads(data.read_text())["params"]
        assert saved.get("MPC_XY_CRUISE") == pytest.approx(value, abs=1e-6)
    again = Emulator(data_dir=tmp_path / "data", outputs=free_outputs())
    try:
        assert again.sim.fc.params["MPC_XY_CRUISE"] == pytest.approx(value, abs=1e-6)
    finally:
        again.close()
