"""Fixtures: a fake vehicle + the real endpoint + a tick loop, and ground stations.

:class:`SimLoop` plays the flight controller's scheduler: a background thread that
advances the simulated clock 1 ms per tick and calls the endpoint's tasks as the real loop
does (receive and telemetry every tick, heartbeat every 1000 ticks), paced at ``speed`` x
real time so a Python client keeps up. Stream rates are measured in simulated time
(time_boot_ms), so they do not depend on the pacing.

The endpoint and the fake are touched only by the loop thread, except for reads of plain
attributes (``fc.calls``, ``fc.mission.items``) and the :class:`ManualClock`, whose value
is one float.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

from fc.mavlink import MavlinkEndpoint

from .fake_fc import FakeFC
from .gcs import Gcs

TICK_US = 1000


class ManualClock:
    """A wall clock the test moves by hand (protocol timeouts without waiting)."""

    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt_s: float) -> None:
        self.t += dt_s


class SimLoop:
    """The tick loop in a thread: fc.tick(); receive; telemetry; heartbeat at 1 Hz."""

    def __init__(self, fc: FakeFC, ep: MavlinkEndpoint, speed: float | None = 1.0):
        self.fc, self.ep, self.speed = fc, ep, speed
        self.ticks = 0
        self.errors: list[BaseException] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="simloop", daemon=True)

    def start(self) -> SimLoop:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def call(self, fn):
        """Run ``fn()`` between two ticks (to change the fake's state safely)."""
        with self._lock:
            return fn()

    def _run(self) -> None:
        period = None if self.speed is None else TICK_US * 1e-6 / self.speed
        t0 = time.perf_counter()
        try:
            while not self._stop.is_set():
                with self._lock:
                    if self.ticks % 1000 == 0:
                        self.ep.task_heartbeat()
                    self.fc.tick(TICK_US)
                    self.ep.task_receive()
                    self.ep.task_telemetry()
                    self.ticks += 1
                if period is not None:
                    delay = t0 + self.ticks * period - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                else:
                    time.sleep(0)  # free-running, but let the client's thread in
        except BaseException as exc:  # noqa: BLE001 - reported by the fixture
            self.errors.append(exc)


def run_ticks(fc: FakeFC, ep: MavlinkEndpoint, n: int) -> None:
    """``n`` ticks in the calling thread (lockstep, deterministic): no SimLoop needed."""
    for _ in range(n):
        if fc.time_us % 1_000_000 == 0:
            ep.task_heartbeat()
        fc.tick(TICK_US)
        ep.task_receive()
        ep.task_telemetry()


@dataclass
class Vehicle:
    fc: FakeFC
    ep: MavlinkEndpoint
    loop: SimLoop
    gcs: Gcs
    clock: ManualClock | None


def make_vehicle(speed: float | None = 1.0, manual_clock: bool = False,
                 gcs_ids: tuple[int, int] = (255, 190)) -> Vehicle:
    fc = FakeFC()
    gcs = Gcs(*gcs_ids)
    clock = ManualClock() if manual_clock else None
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", gcs.port)], bind_ports=[0],
                         wall_clock=clock or time.monotonic)
    gcs.vehicle = ep.local_addresses[0]
    loop = SimLoop(fc, ep, speed).start()
    return Vehicle(fc, ep, loop, gcs, clock)


def close_vehicle(v: Vehicle) -> None:
    v.loop.stop()
    v.ep.close()
    v.gcs.close()
    assert not v.loop.errors, v.loop.errors  # nothing may escape the endpoint's tasks
    assert v.ep.stats.handler_errors == 0, "an exception was caught inside the endpoint"


@pytest.fixture
def vehicle():
    """Fake vehicle + endpoint at real-time pace, one ground station (255/190)."""
    v = make_vehicle()
    yield v
    close_vehicle(v)


@pytest.fixture
def vehicle_manual_clock():
    """As ``vehicle``, with a hand-moved wall clock for protocol timeouts."""
    v = make_vehicle(manual_clock=True)
    yield v
    close_vehicle(v)


@pytest.fixture
def fast_vehicle():
    """As ``vehicle``, with the loop free-running (lockstep as fast as it goes)."""
    v = make_vehicle(speed=None)
    yield v
    close_vehicle(v)
