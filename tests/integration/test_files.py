"""MAVSDK-Python's log_files and ftp plugins against the real emulator: list, download
byte-exact, the log being written not served, writes refused (at 20 % loss:
tests/hardening/test_lossy_logs.py)."""

import asyncio
import os
import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    from mavsdk import System
    from mavsdk.ftp import FtpError

from tests.emulator_process import EmulatorProcess, free_udp_port

from .test_mavsdk import first

NAMES = ("2026-12-17_09-00-00_vehicle1_000.ulg", "2026-12-17_09-30-00_vehicle1_001.ulg")


def make_logs(tmp_path, sizes):
    logs = tmp_path / "logs"
    logs.mkdir()
    contents = {}
    for name, size in zip(NAMES, sizes, strict=False):
        contents[name] = os.urandom(size)
        (logs / name).write_bytes(contents[name])
    return contents


async def connect(port) -> System:
    drone = System(port=free_udp_port())
    await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
    await first(drone.core.connection_state(), lambda s: s.is_connected)
    return drone


def test_log_files_and_ftp_download_and_the_flight_log_in_progress(tmp_path):
    contents = make_logs(tmp_path, (150_000, 3_000))
    emu = EmulatorProcess(tmp_path)

    async def run():
        drone = await connect(emu.port)
        entries = await drone.log_files.get_entries()
        assert [e.size_bytes for e in entries] == [len(contents[n]) for n in NAMES]
        for entry, name in zip(entries, NAMES, strict=True):
            out = tmp_path / f"got_{entry.id}.ulg"
            async for _progress in drone.log_files.download_log_file(entry, str(out)):
                pass
            assert out.read_bytes() == contents[name]
        listing = await drone.ftp.list_directory("/log")
        print("FTP listing:", listing.dirs, listing.files)
        assert sorted(f.split("\t")[0] for f in listing.files) == sorted(NAMES)
        local = tmp_path / "ftp"
        local.mkdir()
        async for _progress in drone.ftp.download(f"/log/{NAMES[0]}", str(local), True):
            pass
        assert (local / NAMES[0]).read_bytes() == contents[NAMES[0]]
        assert await drone.ftp.are_files_identical(str(local / NAMES[0]), f"/log/{NAMES[0]}")
        with pytest.raises(FtpError):
            await drone.ftp.remove_file(f"/log/{NAMES[0]}")
        with pytest.raises(FtpError):
            async for _progress in drone.ftp.upload(str(local / NAMES[0]), "/log"):
                pass
        assert (tmp_path / "logs" / NAMES[0]).exists()
        # arming starts a flight log: it is not listed while it is being written
        await first(drone.telemetry.health(), lambda h: h.is_armable)
        await drone.action.arm()
        await asyncio.sleep(1.0)
        assert len(list((tmp_path / "logs").glob("*.ulg"))) == 3
        assert len(await drone.log_files.get_entries()) == 2
        await drone.action.disarm()
        await asyncio.sleep(1.0)
        entries = await drone.log_files.get_entries()
        assert len(entries) == 3 and entries[2].size_bytes > 0  # closed: now it is served
    try:
        asyncio.run(run())
    finally:
        assert emu.stop() == 0, emu.output[-2000:]
