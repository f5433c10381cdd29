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
behind runs its ticks back to back until it has caught up. A timed wait on Linux wakes
late by the thread's timer slack (50 µs by default) plus the wake-up latency, so the
thread that paces the loop asks for a 1 µs slack and a short scheduler slice
(:func:`tune_pacing_thread`), and the clock can spin the last ``spin_ns`` before a deadline
with ``sleep(0)`` (0 by default: a spin costs CPU on every wake-up).
"""

from __future__ import annotations

import ctypes
import platform
import sys
import time
from collections.abc import Callable

#: prctl(2) option: the calling thread's timer slack [ns]
PR_SET_TIMERSLACK = 29
#: the slack the pacing thread asks for: timed waits wake within ~1 µs of their timeout
#: (plus the scheduler's wake-up latency) instead of up to 50 µs after it
PACING_TIMER_SLACK_NS = 1_000
#: the time slice the pacing thread asks the fair scheduler for (EEVDF, Linux >= 6.12:
#: ``sched_attr.sched_runtime`` of a SCHED_OTHER thread, 0.1..100 ms). A shorter slice
#: means an earlier virtual deadline, so the woken loop preempts a CPU-bound process at
#: once instead of waiting for the end of its slice (~1.4–3 ms on 2 cores); its CPU share
#: stays the fair one. Older kernels ignore it.
PACING_SLICE_NS = 100_000
_SCHED_OTHER = 0
#: (sched_setattr, sched_getattr) syscall numbers; glibc < 2.41 has no wrapper
_SCHED_ATTR_SYSCALLS = {"x86_64": (314, 315), "aarch64": (274, 275)}
#: ticks per wake-up of a paced ``python -m fc`` (its ``--ticks-per-wake`` default; a
#: LockstepClock built in code wakes every tick unless told otherwise). With the default
#: streams (ATTITUDE, ATTITUDE_QUATERNION and LOCAL_POSITION_NED at 50 Hz:
#: fc/mavlink/streams.py) a wake-up every 40 ticks at 1 kHz, 25 a second (each datagram: 2
#: of each of those ...), instead of 1 000; each costs CPU, on a
#: shared VM mostly the caches refilled after the sleep (~1 ms a wake-up, docs/BENCHMARKS.md).
#: Ticks run up to 39 periods early, no telemetry batch leaves more than 34 early
#: (LockstepClock.wakes_at)
DEFAULT_TICKS_PER_WAKE = 40
#: a wake-up due at the n-th tick after the last comes up to n // WAKE_LEAD_DIVISOR ticks
#: sooner when telemetry is due then (LockstepClock.wakes_at): 5 for n = 40, which keeps
#: the wake-ups on the 50 Hz ATTITUDE ticks (every 40th) however a stream off their grid
#: falls (a 30 Hz one is due 0, 7, 14 ... 34 ticks after one of them), and the batch that
#: starts a wake-up leaves at its tick's deadline
WAKE_LEAD_DIVISOR = 8


class _SchedAttr(ctypes.Structure):
    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32),
                ("sched_flags", ctypes.c_uint64), ("sched_nice", ctypes.c_int32),
                ("sched_priority", ctypes.c_uint32), ("sched_runtime", ctypes.c_uint64),
                ("sched_deadline", ctypes.c_uint64), ("sched_period", ctypes.c_uint64)]


def tune_pacing_thread(timer_slack_ns: int = PACING_TIMER_SLACK_NS,
                       slice_ns: int = PACING_SLICE_NS) -> dict[str, int]:
    """Make the calling thread's wake-ups precise and prompt; returns what was applied.

    Linux only, unprivileged, this thread only: ``prctl(PR_SET_TIMERSLACK)`` and, for a
    thread of the normal policy (a ``chrt``/``nice`` choice of the user is kept),
    ``sched_setattr`` with a short slice. Elsewhere, or when a call fails, nothing changes.
    """
    applied: dict[str, int] = {}
    if not sys.platform.startswith("linux"):
        return applied
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(timer_slack_ns), 0, 0, 0) == 0:
            applied["timer_slack_ns"] = timer_slack_ns
        calls = _SCHED_ATTR_SYSCALLS.get(platform.machine())
        if calls and slice_ns:
            attr = _SchedAttr()
            if libc.syscall(calls[1], 0, ctypes.byref(attr), ctypes.sizeof(attr), 0) == 0 \
                    and attr.sched_policy == _SCHED_OTHER:
                attr.size = ctypes.sizeof(attr)
                attr.sched_flags = 0
                attr.sched_runtime = slice_ns
                if libc.syscall(calls[0], 0, ctypes.byref(attr), 0) == 0:
                    applied["slice_ns"] = slice_ns
    except (OSError, AttributeError):
        pass
    return applied


class LockstepClock:
    """Simulated time paced at ``speedup`` × real time, or free-running when None."""

    def __init__(self, base_rate_hz: int, speedup: float | None = None,
                 monotonic_ns: Callable[[], int] = time.monotonic_ns,
                 sleep: Callable[[float], None] = time.sleep,
                 idle: Callable[[float], None] | None = None, ticks_per_wake: int = 1,
                 spin_ns: int = 0):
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
        #: with :attr:`sends_at`, the fewest ticks from one wake-up to the next: n less
        #: n // WAKE_LEAD_DIVISOR (n itself below 8: a wake-up every n-th tick)
        self.min_wake_ticks = self.ticks_per_wake - self.ticks_per_wake // WAKE_LEAD_DIVISOR
        if spin_ns < 0:
            raise ValueError(f"spin must be >= 0 ns, got {spin_ns}")
        #: idle until this long before a deadline, then spin (``sleep(0)``) to it: on time
        #: to a few µs, at the CPU cost of the spin on every wake-up (120 µs at 1 kHz is
        #: ~6 % of a core on a VM). 0: idle up to the deadline and accept the wake-up
        #: latency (tens of µs with a 1 µs timer slack, see :func:`tune_pacing_thread`).
        self.spin_ns = int(spin_ns)
        self.wall_period_ns = (
            0 if speedup is None else int(round(1e9 / (self.base_rate_hz * speedup))))
        self._t0_ns: int | None = None
        #: what leaves the vehicle when (the runner sets it from its MAVLink link): called
        #: with a tick, True if telemetry is due at it; monotonic (False up to some tick,
        #: True from it on, as things stand). With it, wake-ups follow the telemetry
        #: instead of the tick count: see :meth:`wakes_at`
        self.sends_at: Callable[[int], bool] | None = None
        self._wake_tick: int | None = None  # the tick of the last wake-up
        self._decided = (-1, False)  # (tick, wakes_at(tick)) of the last decision

    @property
    def paced(self) -> bool:
        return self.speedup is not None

    @property
    def free_running(self) -> bool:
        """Ticks back to back, as fast as the CPU allows (no speed-up given)."""
        return self.speedup is None

    def restart(self) -> None:
        """Forget the time origin (e.g. after a pause); the next tick starts now."""
        self._t0_ns = None
        self._wake_tick = None

    def wakes_at(self, tick: int) -> bool:
        """Whether :meth:`wait_tick` for ``tick`` starts a wake-up (may wait), rather than
        running the tick right after the previous one.

        Without :attr:`sends_at`: every ``ticks_per_wake``-th tick. With it (a paced
        vehicle with a link), n = ``ticks_per_wake`` > 1: the first tick at least
        m = n - n // 8 (:attr:`min_wake_ticks`) after the last wake-up at which telemetry
        is due, and at the latest the n-th. So wake-ups are m to n ticks apart (n = 40:
        25 to 29 a second at 1 kHz, 25 with the default streams), every tick runs at most
        n - 1 periods before its deadline (a setpoint that arrives meanwhile takes effect
        at the next tick to run: up to n - 1 periods of simulated time late against the
        wall clock), the batch of a wake-up's first tick leaves at its deadline, and no
        batch leaves more than m - 1 periods early (34 ms for n = 40 at 1 kHz): the
        batches of a wake-up's ticks go out together before the loop sleeps
        (fc/runner.py), and from tick m of a wake-up on nothing is due before the next.
        """
        if self.speedup is None:
            return False
        n = self.ticks_per_wake
        if self.sends_at is None or n < 2:
            return not tick % n
        decided_tick, wakes = self._decided
        if decided_tick == tick:
            return wakes
        last = self._wake_tick
        since = n if last is None or tick <= last else tick - last
        wakes = since >= n or (since >= self.min_wake_ticks and self.sends_at(tick))
        self._decided = (tick, wakes)
        return wakes

    def next_wake(self, tick: int, limit: int) -> int:
        """The first tick after ``tick``, and before ``limit``, that starts a wake-up as
        things stand (:meth:`wakes_at`), else ``limit``: a loop may run the ticks before
        it back to back in one go when nothing in them changes what decides it (a
        compiled segment: fc/runner.py). Nothing is decided for those ticks (each is
        decided when its tick comes). :attr:`sends_at` is monotonic (telemetry due from
        some tick on, as things stand), so the first tick at which it holds is found by
        bisection: a few calls instead of one per tick."""
        n = self.ticks_per_wake
        if self.speedup is None:
            return limit
        if self.sends_at is None or n < 2:
            return min((tick // n + 1) * n, limit)
        last = self._wake_tick
        if last is None or tick < last:  # (wakes_at: the next tick wakes)
            return min(tick + 1, limit)
        hi = last + n  # at the latest the n-th tick after the last wake-up
        lo = max(tick + 1, last + self.min_wake_ticks)  # at the earliest the m-th
        if lo < hi and self.sends_at(hi - 1):
            while lo < hi - 1:
                mid = (lo + hi - 1) // 2
                if self.sends_at(mid):
                    hi = mid + 1
                else:
                    lo = mid + 1
            hi = lo
        return min(max(hi, tick + 1), limit)

    def wait_tick(self, tick: int) -> int:
        """Wait until tick ``tick`` is due; return how late it starts [ns] (0 when free).

        A tick that starts early (the 2nd..nth of a wake-up) is 0 late; one that starts
        after its own deadline (a wake-up or a tick before it ran late) reports that.
        """
        if self.speedup is None:
            return 0
        now = self.monotonic_ns()
        if self._t0_ns is None:
            self._t0_ns = now - tick * self.wall_period_ns
        deadline = self._t0_ns + tick * self.wall_period_ns
        if not self.wakes_at(tick):
            return max(0, now - deadline)
        self._wake_tick = tick
        spin_ns = self.spin_ns
        while True:
            remaining = deadline - now
            if remaining <= 0:
                return -remaining
            if remaining > spin_ns:
                self.idle((remaining - spin_ns) / 1e9)
            else:
                # spin out the last stretch: sleep(0) yields the core without timer slack
                self.sleep(0)
            now = self.monotonic_ns()


class RealTimeClock(LockstepClock):
    """Ticks paced by the wall clock (speed-up 1)."""

    def __init__(self, base_rate_hz: int, **kwargs):
        super().__init__(base_rate_hz, speedup=1.0, **kwargs)
