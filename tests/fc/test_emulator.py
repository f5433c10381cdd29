"""The emulator process' wiring: instances side by side, outputs."""

import pytest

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
