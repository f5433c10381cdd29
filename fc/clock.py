"""Clocks that pace the base tick: lockstep (simulated time) and real time (wall clock).

Simulated time always advances by exactly one base period per tick, so the vehicle's
behaviour never depends on the machine. The clocks only decide *when* the next tick starts
in wall time:

- :class:`LockstepClock` with ``speedup=None`` runs ticks back to back, as fast as the CPU
  allows (deterministic, the mode for tests and batch runs); with a ``speedup`` factor it
  paces simulated time at ``speedup`` × wall time.
- :class:`RealTimeClock` is the same pacing at speed-up 1: ticks follow the wall clock.

Pacing uses absolute deadlines ``t0 + n · period / speedup`` on the monotonic clock, so a
late tick does not push every later tick back (error does not accumulate): a loop that fell
behind runs its ticks back to back until it has caught up. ``sleep`` on Linux overshoots by
~50–100 µs, so the clock sleeps to just before the deadline and then spins the remainder.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class LockstepClock:
    """Simulated time paced at ``speedup`` × real time, or free-running when None."""

    #: sleep this much short of a deadline, then spin (Linux timer slack is ~50 µs)
    SPIN_NS = 120_000

    def __init__(self, base_rate_hz: int, speedup: float | None = None,
                 monotonic_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep,
                 idle: Callable[[float], None] | None = None, ticks_per_wake: int = 1):
        if speedup is not None and not speedup > 0:
            raise ValueError(f"speed-up must be positive, got {speedup}")
        self.base_rate_hz = int(base_rate_hz)
        self.speedup = speedup
        self.monotonic_ns = monotonic_ns
        self.sleep = sleep
        #: how to spend a wait of t seconds; the emulator waits on its sockets instead of
        #: sleeping, so a request arriving between ticks is answered at once (fc/emulator.py)
        self.idle = idle or sleep
        if ticks_per_wake < 1:
            raise ValueError(f"ticks per wake must be >= 1, got {ticks_per_wake}")
        #: wake once every this many ticks and run them back to back: the first at its
        #: deadline, the others up to (n - 1) periods early. Each wake-up costs CPU (on a VM
        #: a bare 1 kHz sleep loop alone is ~3 % of a core), so n > 1 trades the timing of
        #: single ticks for CPU; simulated time is the same either way.
        self.ticks_per_wake = int(ticks_per_wake)
        self.wall_period_ns = (
            0 if speedup is None else int(round(1e9 / (self.base_rate_hz * speedup))))
        self._t0_ns: int | None = None

    @property
    def paced(self) -> bool:
        return self.speedup is not None

    def restart(self) -> None:
        """Forget the time origin (e.g. after a pause); the next tick starts now."""
        self._t0_ns = None

    def wait_tick(self, tick: int) -> int:
        """Wait until tick ``tick`` is due; return how late it starts [ns] (0 when free)."""
        if self.speedup is None or tick % self.ticks_per_wake:
            return 0
        now = self.monotonic_ns()
        if self._t0_ns is None:
            self._t0_ns = now - tick * self.wall_period_ns
        deadline = self._t0_ns + tick * self.wall_period_ns
        while True:
            remaining = deadline - now
            if remaining <= 0:
                return -remaining
            if remaining > self.SPIN_NS:
                self.idle((remaining - self.SPIN_NS) / 1e9)
            else:
                # spin out the last stretch: sleep(0) yields the core without timer slack
                self.sleep(0)
            now = self.monotonic_ns()


class RealTimeClock(LockstepClock):
    """Ticks paced by the wall clock (speed-up 1)."""

    def __init__(self, base_rate_hz: int, **kwargs):
        super().__init__(base_rate_hz, speedup=1.0, **kwargs)
