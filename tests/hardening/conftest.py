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


class Process:
    """A child process whose output lines are read by a thread; ``expect`` a pattern."""

    def __init__(self, args: list[str], cwd, stdin: bool = False):
        import queue  # noqa: PLC0415
        import subprocess  # noqa: PLC0415
        import threading  # noqa: PLC0415

        self.proc = subprocess.Popen(args, cwd=cwd, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def expect(self, pattern: str, timeout: float = 10.0):
        import queue  # noqa: PLC0415
        import re  # noqa: PLC0415

        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while (left := end - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                break
            self.seen.append(line)
            if m := rx.search(line):
                return m
        raise AssertionError(f"{pattern!r} not seen in {timeout} s; last lines:\n"
                             + "\n".join(self.seen[-30:]))

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def stop(self, quit_command: str | None = None, grace_s: float = 3.0,
             kill: bool = False) -> None:
        """Quit command, then SIGTERM (or SIGKILL with ``kill``: MAVProxy ignores TERM)."""
        import subprocess  # noqa: PLC0415

        if self.proc.poll() is None and quit_command is not None:
            try:
                self.send(quit_command)
                self.proc.wait(grace_s)
            except (OSError, subprocess.TimeoutExpired):
                pass
        if self.proc.poll() is None and kill:
            self.proc.kill()
            self.proc.wait(5)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
