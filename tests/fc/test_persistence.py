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
