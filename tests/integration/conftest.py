import pytest

from tests.emulator_process import EmulatorProcess, free_udp_port


@pytest.fixture
def emulator(tmp_path, request):
    """A running emulator; parametrise with ``indirect`` to pass the controller name."""
    controller = getattr(request, "param", "quat")
    port = free_udp_port()
    emu = EmulatorProcess(tmp_path, [port], extra=["--controller", controller])
    yield emu
    rc = emu.stop()
    assert rc == 0, emu.output[-2000:]
