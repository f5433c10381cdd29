"""The emulator process' wiring: instances side by side, outputs."""

import os
import subprocess
import sys

import pytest

from fc import BLAS_THREAD_VARS, single_threaded_blas
from fc.emulator import GCS_PORT, MAX_INSTANCE, Emulator, default_outputs


def test_instances_share_the_ground_station_port_and_never_collide_with_it():
    ports = [default_outputs(n) for n in range(MAX_INSTANCE + 1)]
    assert all(out[0] == ("127.0.0.1", GCS_PORT) for out in ports)
    api = [out[1][1] for out in ports]
    assert api == list(range(14540, 14550)) and GCS_PORT not in api


def test_an_instance_has_its_own_sysid(tmp_path):
    emu = Emulator(instance=3, data_dir=tmp_path, outputs=[("127.0.0.1", 9)], log=False)
    try:
        assert emu.sim.fc.sysid == 4
    finally:
        emu.close()


@pytest.mark.parametrize("instance", [-1, MAX_INSTANCE + 1])
def test_instances_outside_the_range_are_refused(tmp_path, instance):
    with pytest.raises(ValueError, match="instance"):
        Emulator(instance=instance, data_dir=tmp_path, outputs=[("127.0.0.1", 9)])


def test_single_threaded_blas_asks_for_one_thread_and_keeps_a_users_choice(monkeypatch):
    for name in BLAS_THREAD_VARS:
        monkeypatch.delenv(name, raising=False)
    single_threaded_blas()
    assert os.environ["OPENBLAS_NUM_THREADS"] == os.environ["MKL_NUM_THREADS"] == "1"
    for name in BLAS_THREAD_VARS:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")  # a user's size: OpenBLAS would honour it
    single_threaded_blas()
    assert "OPENBLAS_NUM_THREADS" not in os.environ and "MKL_NUM_THREADS" not in os.environ


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts Linux threads")
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: BLAS starts no threads")
def test_the_cli_loads_numpy_with_one_blas_thread():
    """python -m fc asks for one BLAS thread before numpy loads: numpy's OpenBLAS then
    starts no worker thread (without it, it starts one per extra core)."""
    count = "import numpy, os; print(len(os.listdir('/proc/self/task')))"
    env = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARS}

    def threads(code: str) -> int:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, timeout=60, check=True)
        return int(out.stdout.strip().splitlines()[-1])

    assert threads("import fc.__main__; " + count) == 1
    assert threads(count) > 1  # the control: numpy alone starts BLAS workers here
