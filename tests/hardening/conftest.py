"""Helpers for the hardening tests: a hand-ticked endpoint bench, signed ground stations.

:class:`Bench` is the real :class:`fc.mavlink.MavlinkEndpoint` on a FakeFC
(tests/mavlink/fake_fc.py) over real UDP on 127.0.0.1, ticked by the test itself
(``pump``), so a test decides exactly when the vehicle reads: no thread, no timing luck.
"""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from tests.emulator_process import ChildProcess
from tests.mavlink.conftest import ManualClock, run_ticks
from tests.mavlink.fake_fc import FakeFC
from tests.mavlink.gcs import Gcs

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))


def sign(gcs: Gcs, key: bytes, link_id: int = 0, timestamp: int | None = None) -> Gcs:
    """Make ``gcs`` sign what it sends (and check what it receives) with ``key``."""
    s = gcs.mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.link_id = link_id
    s.timestamp = timestamp if timestamp is not None else \
        int((time.time() - 1420070400) * 100_000)
    s.allow_unsigned_callback = None
    return gcs


class Bench:
    """FakeFC + endpoint + one ground station (the output), ticked by hand."""

    def __init__(self, key: bytes | None = None, gcs_key: bytes | None = None,
                 manual_clock: bool = False):
        self.fc = FakeFC()
        self.gcs = Gcs(255, 190)
        if gcs_key is not None:
            sign(self.gcs, gcs_key)
        self.clock = ManualClock() if manual_clock else None
        self.ep = MavlinkEndpoint(self.fc, outputs=[("127.0.0.1", self.gcs.port)],
                                  bind_ports=[0], wall_clock=self.clock or time.monotonic,
                                  signing_key=key)
        self.gcs.vehicle = self.ep.local_addresses[0]
        self.clients: list[Gcs] = [self.gcs]

    def client(self, sysid: int = 245, compid: int = 190, key: bytes | None = None) -> Gcs:
        g = Gcs(sysid, compid, vehicle=self.ep.local_addresses[0])
        if key is not None:
            sign(g, key)
        self.clients.append(g)
        return g

    def pump(self, ticks: int = 5) -> None:
        """``ticks`` base ticks, each after a short pause (loopback delivery)."""
        for _ in range(ticks):
            time.sleep(0.0005)
            run_ticks(self.fc, self.ep, 1)

    def close(self) -> None:
        self.ep.close()
        for g in self.clients:
            g.close()
        assert self.ep.stats.handler_errors == 0


@pytest.fixture
def bench():
    b = Bench()
    yield b
    b.close()


def arm_msg(g: Gcs, arm: float = 1.0):
    return g.mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm,
                                     *[float("nan")] * 6)


# -- the real emulator with an inside view, and a ground station that measures in vehicle time
class EmulatorRun:
    """``python -m tests.hardening.run_emulator`` (the real emulator) sending to ``ports``;
    :meth:`finish` waits for its end and returns its RESULT (ticks, task runs, stats)."""

    def __init__(self, tmp_path, ports: list[int], duration_s: float, speedup: float = 4.0,
                 extra: list[str] | None = None):
        import sys  # noqa: PLC0415
        from pathlib import Path  # noqa: PLC0415

        from tests.emulator_process import assert_port_free  # noqa: PLC0415

        for p in ports:
            assert_port_free(p)
        args = [sys.executable, "-m", "tests.hardening.run_emulator", "--speedup",
                str(speedup), "--duration", str(duration_s), "--data-dir",
                str(tmp_path / "data"), "--no-log", *(extra or [])]
        for p in ports:
            args += ["--out", f"udp:127.0.0.1:{p}"]
        self.proc = ChildProcess(args, cwd=Path(__file__).resolve().parents[2])
        self.banner = self.proc.expect(r"^quadfc: .*", timeout=60).group(0)

    def finish(self, timeout_s: float = 60.0, now: bool = False) -> dict:
        """The RESULT at the end of the run; ``now``: end it first (SIGTERM, clean stop)."""
        import json  # noqa: PLC0415
        import signal  # noqa: PLC0415

        if now and self.proc.proc.poll() is None:
            self.proc.proc.send_signal(signal.SIGTERM)
        try:
            line = self.proc.expect(r"^RESULT (.*)$", timeout=timeout_s).group(1)
        finally:
            self.proc.stop()
        return json.loads(line)


class TimedGcs(Gcs):
    """A ground station on a fixed port (an output of the vehicle) that tracks the vehicle's
    clock from telemetry and measures command latency in *vehicle* (simulated) time.

    :meth:`timed_command` sends a COMMAND_LONG and a TIMESYNC request in one datagram; both
    are handled in the same pass, so the TIMESYNC answer's ``tc1`` is the vehicle time when
    the command was handled. The send time in vehicle time is bounded below by the newest
    ``time_boot_ms`` received before sending, so ``tc1 - that`` is an upper bound of the
    command's latency in simulated time (telemetry at 500 Hz: 2 ms resolution).
    """

    def __init__(self, port: int, sysid: int = 255, compid: int = 190):
        import socket  # noqa: PLC0415

        super().__init__(sysid, compid)
        self.sock.close()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.port = port
        self.last_ms = 0
        self.attitude_ms: list[int] = []
        self.heartbeats: list[tuple[int, object]] = []  # (vehicle ms of the last telemetry, msg)
        self.handled: dict[int, float] = {}  # TIMESYNC ts1 -> vehicle ms when handled
        self.acks: dict[int, list] = {}
        self.messages = 0

    def recv(self, timeout: float = 1.0) -> list:
        msgs = super().recv(timeout)
        for m in msgs:
            self.messages += 1
            t = m.get_type()
            if t == "ATTITUDE":
                self.attitude_ms.append(m.time_boot_ms)
            if hasattr(m, "time_boot_ms"):
                self.last_ms = max(self.last_ms, m.time_boot_ms)
            if t == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.heartbeats.append((self.last_ms, m))
            elif t == "TIMESYNC" and m.tc1 != 0:
                self.handled[m.ts1] = m.tc1 / 1e6
            elif t == "COMMAND_ACK":
                self.acks.setdefault(m.command, []).append(m)
        return msgs

    def pump(self, duration_s: float) -> None:
        end = time.monotonic() + duration_s
        while (left := end - time.monotonic()) > 0:
            self.recv(left)

    def timed_command(self, key: int, command: int = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
                      *params: float) -> float:
        """Send; return the vehicle time [ms] it was sent at (lower bound)."""
        p = list(params or (30,)) + [0.0] * (7 - len(params or (30,)))
        data = self.mav.command_long_encode(1, 1, command, 0, *p).pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        data += self.mav.timesync_encode(0, key).pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        sent_ms = self.last_ms
        self.send_raw(data)
        return sent_ms
