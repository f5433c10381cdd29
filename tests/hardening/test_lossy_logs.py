"""Log download by MAVSDK's log_files plugin through a lossy relay (tests/hardening/relay.py):
a fifth of the datagrams lost each way, the file still arrives byte-exact."""

import asyncio
import os
import time
import warnings

from fc.mavlink import MavlinkEndpoint
from fc.mavlink.files import ExposedFiles
from tests.emulator_process import free_udp_port
from tests.mavlink.conftest import SimLoop
from tests.mavlink.fake_fc import FakeFC

from .relay import Faults, LossyRelay

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    from mavsdk import System
    from mavsdk.log_files import LogFilesError


def test_mavsdk_log_download_completes_at_20_percent_loss_each_way(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    content = os.urandom(30_000)
    (logs / "2026-12-17_09-00-00_vehicle1_000.ulg").write_bytes(content)
    client_port = free_udp_port()
    relay = LossyRelay(client_port, Faults(drop=0.2, seed=31), Faults(drop=0.2, seed=32))
    fc = FakeFC()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", relay.vehicle_port)], bind_ports=[0],
                         wall_clock=time.monotonic)
    ep.files = ExposedFiles({"log": (logs, "*.ulg")})
    loop = SimLoop(fc, ep, speed=1.0).start()

    async def run():
        drone = System(port=free_udp_port())
        await drone.connect(system_address=f"udpin://127.0.0.1:{client_port}")
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
        # the list is one LOG_ENTRY here: when it is lost MAVSDK gives up, so ask again
        for _ in range(10):
            try:
                entries = await asyncio.wait_for(drone.log_files.get_entries(), 30)
                break
            except LogFilesError:
                continue
        assert [e.size_bytes for e in entries] == [len(content)]
        out = tmp_path / "got.ulg"

        async def fetch():
            async for _progress in drone.log_files.download_log_file(entries[0], str(out)):
                pass
        t0 = time.monotonic()
        await asyncio.wait_for(fetch(), 120)
        print(f"\n30 kB at 20 % loss each way: {time.monotonic() - t0:.1f} s, relay dropped "
              f"{relay.up.dropped} up / {relay.down.dropped} down")
        assert out.read_bytes() == content
    try:
        asyncio.run(run())
        assert relay.down.dropped > 50 and relay.up.dropped > 0  # the loss was real
    finally:
        loop.stop()
        relay.close()
        ep.close()
    assert not loop.errors and ep.stats.handler_errors == 0
