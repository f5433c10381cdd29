"""The fixed-rate task scheduler: one base tick, a declarative task table, timing statistics.

Modelled on ArduPilot's AP_Scheduler: every task has a rate; a task is due when at least
``base_rate / rate`` ticks have passed since it last ran; due tasks run in table order, so
the table reads in data-flow order. The scheduler owns no clock: the caller advances it one
tick at a time (lockstep or real-time pacing is the clock's business, fc/clock.py), and a
``timer_ns`` function (``time.perf_counter_ns`` by default, injectable in tests) measures
how long each task ran.

Timing statistics are kept as counters and log-spaced histograms (a sample is appended per
task run and binned by a compiled kernel every 1024 ticks), from which mean, p50, p99 and
max are read:
- run time per task and for the whole tick,
- overruns: a task run longer than its budget,
- tick lateness: how late a tick started against its deadline (real time only),
- slipped ticks: ticks started two or more base periods late,
- load: busy time / elapsed wall time of the tick (SYS_STATUS.load).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sim._jit import njit

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TaskSpec:
    """A row of the task table.

    ``rate`` is a rate in Hz, the string ``"base"`` (every tick) or the name of a parameter
    holding the rate (so rates are tunable and validated like any other parameter).
    ``free_running_every`` > 1: in free-running lockstep (:attr:`Scheduler.free_running`:
    ticks back to back, ~10 µs of wall time apart) the task runs only once every this many
    of its periods.
    """

    name: str
    rate: float | str
    budget_us: float
    description: str = ""
    free_running_every: int = 1


class RateError(ValueError):
    """A task rate that the base tick cannot realise exactly."""


def ticks_per_run(base_rate_hz: int, rate_hz: float) -> int:
    """Interval of a task in base ticks; the rate must divide the base rate exactly."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise RateError(f"rate {rate_hz} Hz is not a positive number")
    interval = base_rate_hz / rate_hz
    if rate_hz > base_rate_hz or abs(interval - round(interval)) > 1e-9:
        raise RateError(
            f"rate {rate_hz:g} Hz does not divide the base rate {base_rate_hz} Hz "
            f"(allowed: {', '.join(f'{base_rate_hz / n:g}' for n in _divisors(base_rate_hz)[:8])}"
            " ...)"
        )
    return int(round(interval))


def _divisors(n: int) -> list[int]:
    return [d for d in range(1, n + 1) if n % d == 0]


@njit
def _bin_samples(samples, counts, limit_ns):
    """Add ``samples`` [ns] (negative ones as 0) to the bins ``counts`` of
    :class:`Histogram`; return their total, maximum and how many are >= ``limit_ns``
    (none when it is negative). Compiled: numpy's per-call overhead made binning a
    handful of samples cost ~14 µs, and the loop bins 11 histograms per second."""
    total = 0
    top = 0
    over = 0
    last = counts.shape[0] - 1
    for k in range(samples.shape[0]):
        a = max(samples[k], 0)
        total += a
        top = max(top, a)
        if 0 <= limit_ns <= a:
            over += 1
        if a < 16:
            i = a
        else:
            bits = 0  # the bit length of a
            v = a
            while v:
                v >>= 1
                bits += 1
            i = (bits << 3) | ((a >> (bits - 4)) & 7)
        counts[min(i, last)] += 1
    return total, top, over


def first_tick_at(time_us: int, base_rate_hz: int) -> int:
    """The first base tick whose time (``tick * 10^6 // base_rate_hz`` [µs], as
    ``fc.time_us``) reaches ``time_us``: where a row whose owner waits until then is due."""
    return -(-time_us * base_rate_hz // 1_000_000)


def next_on_grid(now_us: int, period_us: int) -> int:
    """The first multiple of ``period_us`` after ``now_us`` [µs]: the next mark of a grid
    of simulated time (the telemetry's mission check, the flight log's battery rows)."""
    return (now_us // period_us + 1) * period_us


@njit
def _quantile_bins(counts, n, q_lo, q_hi):
    """The bins holding quantiles ``q_lo`` and ``q_hi`` of ``counts`` (``n`` samples): the
    first bin whose cumulative count reaches ``q n`` (``searchsorted(cumsum, q n)``), in
    one pass; and the highest bin with a sample (-1: none). Compiled: the loop timing's
    once-a-second report reads four histograms' figures, each several numpy calls."""
    lo_at, hi_at = q_lo * n, q_hi * n
    lo = hi = counts.shape[0]
    top = -1
    c = 0
    for i in range(counts.shape[0]):
        k = counts[i]
        if k:
            top = i
        c += k
        if lo == counts.shape[0] and c >= lo_at:
            lo = i
        if hi == counts.shape[0] and c >= hi_at:
            hi = i
    return lo, hi, top


class Histogram:
    """Histogram of durations in ns with 8 bins per octave (12.5 % wide), fixed memory.

    The tick only appends a sample to ``pending`` (tens of nanoseconds); :meth:`flush`
    bins the pending samples with numpy, and runs every ``Scheduler.FLUSH_TICKS`` and
    before any figure is read. Bins: values below 16 ns have a bin each; above, bin
    ``8 b + s`` holds ``[(8 + s) 2^(b-4), (9 + s) 2^(b-4))``, ``b`` the bit length of the
    value and ``s`` its next three bits.
    """

    SIZE = 8 * 40  # up to 2^39 ns, ~9 minutes

    def __init__(self, limit_ns: int | None = None) -> None:
        self.counts = np.zeros(self.SIZE, dtype=np.int64)
        self.pending: list[int] = []
        self.n = 0
        self.total_ns = 0
        self.max_ns = 0
        #: samples at or above ``limit_ns`` are counted exactly in ``over`` (overruns,
        #: slipped ticks): counted when binned, so the tick does not compare each sample
        self.limit_ns = limit_ns
        self.over = 0
        #: pending samples of 0 ns, counted rather than listed (a free-running compiled
        #: segment's ticks are never late: listing and binning its ~10 zeros per call was
        #: ~0.3 µs of each 10-tick period of a headless flight)
        self.zeros = 0
        #: pending runs of one value, flat: value, count, value, count, ... (a compiled
        #: segment's ticks, each its even share: one pair per segment instead of ~10
        #: samples to list, convert and bin)
        self.repeats: list[int] = []

    def count(self) -> int:
        """Samples so far, binned or pending."""
        return self.n + len(self.pending) + self.zeros + sum(self.repeats[1::2])

    def pending_ns(self) -> int:
        """The sum of the pending samples."""
        r = self.repeats
        return sum(self.pending) + sum(v * c for v, c in zip(r[0::2], r[1::2], strict=True))

    def add(self, ns: int) -> None:
        self.pending.append(ns)

    def flush(self) -> None:
        if self.zeros:  # bin 0 (values below 16 ns have a bin each), as _bin_samples would
            self.counts[0] += self.zeros
            self.n += self.zeros
            if self.limit_ns == 0:
                self.over += self.zeros
            self.zeros = 0
        if not (self.pending or self.repeats):
            return
        a = np.array(self.pending, dtype=np.int64)
        self.pending.clear()
        if self.repeats:  # (the same samples as listed one by one: binning has no order)
            r = np.array(self.repeats, dtype=np.int64)
            a = np.concatenate((a, np.repeat(r[0::2], r[1::2])))
            self.repeats.clear()
        limit = -1 if self.limit_ns is None else int(self.limit_ns)
        total, top, over = _bin_samples(a, self.counts, limit)
        self.n += int(a.size)
        self.total_ns += int(total)
        self.max_ns = max(self.max_ns, int(top))
        self.over += int(over)

    @staticmethod
    def upper_edge_ns(i: int) -> int:
        """Exclusive upper edge of bin ``i``."""
        if i < 32:
            return i + 1
        b, s = i >> 3, i & 7
        return (9 + s) << (b - 4)

    def quantile_ns(self, q: float) -> float:
        """Upper edge of the bin holding quantile ``q`` (an upper bound, within 12.5 %)."""
        return self.quantiles_ns(q, q)[0]

    def quantiles_ns(self, q_lo: float, q_hi: float) -> tuple[float, float]:
        """:meth:`quantile_ns` of two quantiles, in one pass over the bins."""
        self.flush()
        if self.n == 0:
            return 0.0, 0.0
        lo, hi, _ = _quantile_bins(self.counts, self.n, q_lo, q_hi)
        last = self.SIZE - 1
        return (float(min(self.upper_edge_ns(min(lo, last)), self.max_ns)),
                float(min(self.upper_edge_ns(min(hi, last)), self.max_ns)))

    def _like(self, counts: np.ndarray) -> Histogram:
        """A histogram with this one's limit on ``counts`` (no bins of its own allocated:
        ``__init__``'s fields, set here)."""
        h = Histogram.__new__(Histogram)
        h.counts, h.pending, h.repeats = counts, [], []
        h.n = h.total_ns = h.max_ns = h.over = h.zeros = 0
        h.limit_ns = self.limit_ns
        return h

    def copy(self) -> Histogram:
        self.flush()
        h = self._like(self.counts.copy())
        h.n, h.total_ns, h.max_ns, h.over = self.n, self.total_ns, self.max_ns, self.over
        return h

    def since(self, earlier: Histogram) -> Histogram:
        """What was added after the snapshot ``earlier`` (a copy taken then).

        The maximum of the window is the upper edge of its highest bin (never above the
        true maximum so far), so windows cost nothing in the tick.
        """
        self.flush()
        h = self._like(self.counts - earlier.counts)
        h.n, h.total_ns = self.n - earlier.n, self.total_ns - earlier.total_ns
        h.over = self.over - earlier.over
        top = _quantile_bins(h.counts, 0, 0.0, 0.0)[2]
        if top >= 0:
            h.max_ns = int(min(self.upper_edge_ns(top), self.max_ns))
        return h

    def summary_us(self) -> dict[str, float]:
        self.flush()
        mean = self.total_ns / self.n / 1e3 if self.n else 0.0
        p50, p99 = self.quantiles_ns(0.5, 0.99)
        return {"n": self.n, "mean_us": mean, "p50_us": p50 / 1e3, "p99_us": p99 / 1e3,
                "max_us": self.max_ns / 1e3}


class Task:
    """A task of the table bound to its function, with its statistics.

    The tick only calls ``fn``, appends its run time to ``samples`` and sets ``next_tick``;
    run and overrun counts come from the histogram (``hist.over`` counts runs over the
    budget when the samples are binned)."""

    __slots__ = ("spec", "_fn", "rate_interval_ticks", "interval_ticks", "next_tick", "hist",
                 "samples", "errors", "_runs_before", "_compiled", "_row")

    #: bumped whenever any row's function is set: fc/segment.py re-reads the rows' kinds
    #: then, instead of comparing every row's function on every call (~1 µs of its ~10)
    fn_version = 0

    def __init__(self, spec: TaskSpec, fn: Callable[[], None], interval_ticks: int,
                 compiled: np.ndarray | None = None, row: int = 0):
        self.spec = spec
        self.fn = fn
        #: interval of the task's rate [ticks]; ``interval_ticks`` is the one in force
        #: (longer in free-running lockstep for a task that declares it)
        self.rate_interval_ticks = interval_ticks
        self.interval_ticks = interval_ticks
        self.next_tick = 0  # due at tick 0
        self.errors = 0
        self._runs_before = 0  # runs forgotten by reset_stats (the count stays cumulative)
        #: runs inside compiled segments (fc/segment.py): counted, not timed one by one, in
        #: element ``row`` of ``compiled`` (Scheduler.compiled_runs: the segment's kernel
        #: counts them there, no per-row write-back)
        self._compiled = np.zeros(1, dtype=np.int64) if compiled is None else compiled
        self._row = 0 if compiled is None else int(row)
        self._new_hist()

    @property
    def compiled_runs(self) -> int:
        """Runs inside compiled segments (fc/segment.py)."""
        return int(self._compiled[self._row])

    @compiled_runs.setter
    def compiled_runs(self, runs: int) -> None:
        self._compiled[self._row] = runs

    @property
    def fn(self) -> Callable[[], None]:
        """What the row runs (the scheduler's loop calls ``_fn``: one slot read)."""
        return self._fn

    @fn.setter
    def fn(self, fn: Callable[[], None]) -> None:
        self._fn = fn
        Task.fn_version += 1

    def _new_hist(self) -> None:
        # an overrun is a run longer than the budget: at or above budget + 1 ns
        self.hist = Histogram(limit_ns=int(self.spec.budget_us * 1000) + 1)
        self.samples = self.hist.pending  # the list the tick appends to

    @property
    def runs(self) -> int:
        return self._runs_before + self.hist.count() + self.compiled_runs

    @property
    def overruns(self) -> int:
        self.hist.flush()
        return self.hist.over


class Scheduler:
    """Runs the task table, one base tick per :meth:`run_tick` call.

    Parameters
    ----------
    base_rate_hz : int
        The base tick rate (the physics/IMU rate).
    tasks : sequence of (TaskSpec, callable)
        The table, in the order tasks run within a tick.
    rate_of : callable(str) -> float, optional
        Resolves a parameter-named rate (``TaskSpec.rate`` given as a parameter name).
    timer_ns : callable() -> int
        Monotonic timer used for run-time statistics.
    """

    #: bin the pending timing samples every this many ticks (a power of two)
    FLUSH_TICKS = 1024
    #: refresh the load figure every this many ticks (a power of two; 0.256 s at 1 kHz)
    LOAD_TICKS = 256

    def __init__(self, base_rate_hz: int, tasks: Sequence[tuple[TaskSpec, Callable[[], None]]],
                 rate_of: Callable[[str], float] | None = None,
                 timer_ns: Callable[[], int] = time.perf_counter_ns):
        self.base_rate_hz = int(base_rate_hz)
        self.period_ns = 1_000_000_000 // self.base_rate_hz
        self.rate_of = rate_of
        self.timer_ns = timer_ns
        tasks = list(tasks)
        #: each row's runs inside compiled segments (Task.compiled_runs; fc/segment.py's
        #: kernel adds to it)
        self.compiled_runs = np.zeros(len(tasks), dtype=np.int64)
        self.tasks = [Task(spec, fn, ticks_per_run(self.base_rate_hz, self._resolve(spec)),
                           self.compiled_runs, row)
                      for row, (spec, fn) in enumerate(tasks)]
        self._by_name = {t.spec.name: t for t in self.tasks}
        #: bumped whenever a task's interval changes (rate parameter, free-running)
        self.intervals_version = 0
        self.tick = 0
        self._free_running = False
        #: wall time a tick is allowed [ns]: the base period, shorter with a speed-up
        self._allowed_ns = self.period_ns
        self._reset_loop_stats()

    def _reset_loop_stats(self) -> None:
        self.tick_hist = Histogram()  # whole-tick run time
        # tick start lateness (real time); two base periods late or more is a slipped tick
        self.late_hist = Histogram(limit_ns=2 * self.period_ns)
        self._tick_samples = self.tick_hist.pending
        self._late_samples = self.late_hist.pending
        # allowed wall time of the ticks before the current _allowed_ns, and their count
        self._elapsed_prior_ns = 0
        self._ticks_prior = 0
        #: the tick histogram's count and busy time at the load window's start (running
        #: figures: a flush from anywhere, e.g. a quantile read, leaves them as they are)
        self._load_mark = (0, 0)
        self.load_percent = 0.0
        # compiled segments (fc/segment.py): one sample per call [ns], and their ticks
        self.segment_hist = Histogram()
        self._segment_samples = self.segment_hist.pending
        self.segment_ticks = 0
        self._tick_repeats = self.tick_hist.repeats

    def _resolve(self, spec: TaskSpec) -> float:
        if spec.rate == "base":
            return float(self.base_rate_hz)
        if isinstance(spec.rate, str):
            if self.rate_of is None:
                raise RateError(f"task {spec.name}: rate {spec.rate!r} needs a parameter lookup")
            return float(self.rate_of(spec.rate))
        return float(spec.rate)

    @property
    def time_us(self) -> int:
        """Time of the current tick since boot [µs] (exact for rates dividing 1 MHz)."""
        return self.tick * 1_000_000 // self.base_rate_hz

    def task(self, name: str) -> Task:
        return self._by_name[name]

    def set_rate(self, name: str, rate_hz: float) -> None:
        """Change a task's rate; it takes effect at the next tick (due again ``interval``
        ticks after its last run)."""
        task = self._by_name[name]
        task.rate_interval_ticks = ticks_per_run(self.base_rate_hz, rate_hz)
        self._apply_interval(task)

    def _apply_interval(self, task: Task) -> None:
        self.intervals_version += 1  # fc/segment.py re-reads the intervals
        interval = task.rate_interval_ticks
        if self._free_running:
            interval *= task.spec.free_running_every
        if task.runs:
            task.next_tick += interval - task.interval_ticks
        task.interval_ticks = interval  # not started yet: stays due at tick 0

    def rate_hz(self, name: str) -> float:
        """The task's rate [Hz] (its table rate or parameter; free-running aside)."""
        return self.base_rate_hz / self._by_name[name].rate_interval_ticks

    @property
    def free_running(self) -> bool:
        """Free-running lockstep: ticks run back to back, so a task with
        ``TaskSpec.free_running_every`` > 1 runs that many times less often (the receive
        task: a socket poll every tick would cost more than the tick's own work)."""
        return self._free_running

    @free_running.setter
    def free_running(self, on: bool) -> None:
        if bool(on) == self._free_running:
            return
        self._free_running = bool(on)
        for task in self.tasks:
            if task.spec.free_running_every != 1:
                self._apply_interval(task)

    def run_tick(self, lateness_ns: int = 0, period_ns: int | None = None,
                 first_row: int = 0) -> None:
        """Run every task due at the current tick, then advance to the next tick.

        ``lateness_ns`` is how late the tick started against its deadline (from the clock);
        ``period_ns`` the wall time the tick is allowed (default: the base period; with a
        speed-up it is shorter), used for the load figure.

        This is the hot path of the whole emulator (thousands of times per second), so it
        only runs the due tasks and appends raw samples; counting, binning and the load
        figure happen every ``FLUSH_TICKS`` ticks. ``first_row`` > 0: the rows before it
        ran already, in a compiled segment (fc/segment.py).
        """
        if period_ns is not None and period_ns != self._allowed_ns:
            self._set_allowed(period_ns)
        timer = self.timer_ns
        tick = self.tick
        # one timer read per task run: a task's time runs from the previous read (so the
        # due checks of the tasks skipped before it, tens of ns, count as its time)
        start = prev = timer()
        for task in self.tasks if not first_row else self.tasks[first_row:]:
            if tick >= task.next_tick:
                try:
                    task._fn()
                except Exception:  # noqa: BLE001 - a faulting task must not stop the loop
                    self._task_failed(task)
                now = timer()
                task.samples.append(now - prev)
                prev = now
                task.next_tick = tick + task.interval_ticks
        self._tick_samples.append(prev - start)
        self._late_samples.append(lateness_ns)
        self.tick = tick + 1
        if not tick & (self.LOAD_TICKS - 1):
            if tick & (self.FLUSH_TICKS - 1):
                self._refresh_load()
            else:
                self._flush()

    def account_segment(self, ticks: int, elapsed_ns: int, lateness_ns: int = 0,
                        period_ns: int | None = None) -> None:
        """``ticks`` base ticks ran in one compiled segment (fc/segment.py) in
        ``elapsed_ns``: advance the tick, give each of them an even share of the time in
        the tick histogram (plant step included: it ran inside), and do the load refresh
        or binning that a tick inside would have done.

        Paced (``period_ns``: the wall period, ``lateness_ns``: how late the first tick
        started, as :meth:`run_tick` takes them), tick k of the segment counts as started
        k shares after the first, against a deadline k periods after the first's: late by
        ``max(0, lateness_ns - k (period_ns - share))``, what a clock reading before each
        tick would have said. Free-running there is no deadline: 0."""
        self._segment_samples.append(elapsed_ns)
        if period_ns is not None and period_ns != self._allowed_ns:
            self._set_allowed(period_ns)
        if not ticks:  # only the end of a tick and the start of the next (fc/segment.py)
            return
        share = elapsed_ns // ticks
        self._tick_repeats += (share, ticks)  # (ticks samples of share: Histogram.repeats)
        if lateness_ns > 0 and period_ns is not None:
            gain = period_ns - share  # each tick starts this much less late than the last
            self._late_samples.extend([max(0, lateness_ns - k * gain) for k in range(ticks)])
        else:
            self.late_hist.zeros += ticks
        self.segment_ticks += ticks
        before = self.tick - 1  # the tick before the first
        self.tick = before + 1 + ticks
        # whether the last tick is in another block of FLUSH_TICKS (LOAD_TICKS) ticks than
        # the one before the first (both powers of two: the bits above the block's differ)
        moved = (before + ticks) ^ before
        if moved & -self.FLUSH_TICKS:
            self._flush()
        elif moved & -self.LOAD_TICKS:
            self._refresh_load()

    def _set_allowed(self, period_ns: int) -> None:
        """The wall time a tick is allowed changed (a paced loop's period)."""
        self._refresh_load()
        self._elapsed_prior_ns = self.elapsed_ns
        self._ticks_prior = self.tick_hist.count()
        self._allowed_ns = period_ns

    def _refresh_load(self) -> None:
        """Load over the ticks since the previous refresh: busy / allowed wall time (the
        ticks run in Python and the compiled segments' alike: the tick histogram's)."""
        count, busy = self.tick_hist.count(), self.busy_ns
        count0, busy0 = self._load_mark
        self._load_mark = (count, busy)
        if count > count0:
            self.load_percent = 100.0 * (busy - busy0) / ((count - count0) * self._allowed_ns)

    def _flush(self) -> None:
        """Bin the pending samples (the load figure first: it reads them)."""
        self._refresh_load()
        for t in self.tasks:
            t.hist.flush()
        self.tick_hist.flush()
        self.late_hist.flush()
        self.segment_hist.flush()

    @property
    def slipped_ticks(self) -> int:
        """Ticks started two or more base periods late."""
        self.late_hist.flush()
        return self.late_hist.over

    @property
    def busy_ns(self) -> int:
        """Time spent in ticks since boot (or the last reset_stats) [ns]."""
        return self.tick_hist.total_ns + self.tick_hist.pending_ns()

    @property
    def elapsed_ns(self) -> int:
        """Wall time those ticks were allowed [ns]."""
        return self._elapsed_prior_ns + \
            (self.tick_hist.count() - self._ticks_prior) * self._allowed_ns

    def reset_stats(self) -> None:
        """Forget the timing statistics so far (e.g. the boot tick that loads the kernels);
        run counts stay cumulative."""
        for t in self.tasks:
            t._runs_before = t.runs
            t.compiled_runs = 0
            t._new_hist()
        self._reset_loop_stats()

    def window(self, tasks: Sequence[str] | None = None) -> dict:
        """Timing since the previous call (µs): what the ground's loop-timing test sees.

        Counters (slipped ticks, overruns) are cumulative, so a ground station takes their
        difference over its own window; percentiles, maxima and load are of this window.
        ``tasks``: the tasks whose run times to report, those of them in the table
        (default all; each costs a copy and two percentiles of its histogram).
        """
        names = [t.spec.name for t in self.tasks] if tasks is None else \
            [name for name in tasks if name in self._by_name]
        prev = getattr(self, "_window_prev", None)
        snap = {"tick": self.tick_hist.copy(), "late": self.late_hist.copy(),
                "busy": self.busy_ns, "elapsed": self.elapsed_ns,
                "tasks": {name: self._by_name[name].hist.copy() for name in names}}
        self._window_prev = snap
        if prev is None:
            prev = {"tick": Histogram(), "late": Histogram(), "busy": 0, "elapsed": 0,
                    "tasks": {}}
        elapsed = snap["elapsed"] - prev["elapsed"]
        return {
            "tick": snap["tick"].since(prev["tick"]).summary_us(),
            "lateness": snap["late"].since(prev["late"]).summary_us(),
            "load_pct": 100.0 * (snap["busy"] - prev["busy"]) / elapsed if elapsed else 0.0,
            "slipped_ticks": self.slipped_ticks,
            "overruns": sum(t.overruns for t in self.tasks),
            "tasks": {name: h.since(prev["tasks"].get(name) or Histogram()).summary_us()
                      for name, h in snap["tasks"].items()},
        }

    def _task_failed(self, task: Task) -> None:
        """Count a task's exception; log the first ones (a bug, reported, not fatal)."""
        task.errors += 1
        if task.errors <= 3 or task.errors % 1000 == 0:
            log.exception("task %s raised (%d times so far)", task.spec.name, task.errors)

    # -- reporting ---------------------------------------------------------------------
    def report(self) -> dict:
        """Timing statistics per task and for the loop (all times in µs)."""
        tasks = {}
        for t in self.tasks:
            s = t.hist.summary_us()
            s.update(rate_hz=self.base_rate_hz / t.interval_ticks, runs=t.runs,
                     overruns=t.overruns, budget_us=t.spec.budget_us, errors=t.errors)
            tasks[t.spec.name] = s
        late = self.late_hist.summary_us()
        return {
            "base_rate_hz": self.base_rate_hz,
            "ticks": self.tick,
            "tick": self.tick_hist.summary_us(),
            "lateness": late,
            "slipped_ticks": self.slipped_ticks,
            "overruns": sum(t.overruns for t in self.tasks),
            "load_pct": 100.0 * self.busy_ns / self.elapsed_ns if self.elapsed_ns else 0.0,
            "tasks": tasks,
            "segment": self.segment_summary(),
        }

    def segment_summary(self) -> dict:
        """Compiled segments (fc/segment.py): calls, ticks they ran, time per call (µs)
        and per tick of them (plant step included)."""
        h = self.segment_hist
        s = h.summary_us()
        s["calls"], s["ticks"] = h.count(), self.segment_ticks
        s["us_per_tick"] = h.total_ns / 1e3 / self.segment_ticks if self.segment_ticks else 0.0
        return s

    def format_report(self) -> str:
        """The report as a fixed-width table (printed on exit)."""
        r = self.report()
        lines = [f"loop: {r['ticks']} ticks at {r['base_rate_hz']} Hz, load {r['load_pct']:.1f} %,"
                 f" slipped {r['slipped_ticks']}, overruns {r['overruns']},"
                 f" lateness p99 {r['lateness']['p99_us']:.0f} us max {r['lateness']['max_us']:.0f}"
                 " us",
                 f"{'task':<12}{'Hz':>7}{'runs':>10}{'mean us':>9}{'p50':>8}{'p99':>8}{'max':>9}"
                 f"{'budget':>8}{'over':>7}"]
        for name, s in r["tasks"].items():
            lines.append(f"{name:<12}{s['rate_hz']:>7g}{s['runs']:>10}{s['mean_us']:>9.1f}"
                         f"{s['p50_us']:>8.1f}{s['p99_us']:>8.1f}{s['max_us']:>9.1f}"
                         f"{s['budget_us']:>8g}{s['overruns']:>7}")
        seg = r["segment"]
        if seg["calls"]:
            lines.append(f"compiled segments: {seg['calls']} calls, {seg['ticks']} ticks"
                         f" ({seg['us_per_tick']:.1f} us per tick, plant included; the"
                         " rows' runs in them are counted above, their times are not)")
        return "\n".join(lines)
