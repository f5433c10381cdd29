"""The task table runner and the clocks, in simulated time (deterministic, exact)."""

import numpy as np
import pytest

from fc.clock import LockstepClock
from fc.scheduler import Histogram, RateError, Scheduler, TaskSpec, ticks_per_run


def make(rates, base=1000, timer=None):
    """A scheduler whose tasks record the tick at which they ran."""
    calls = {name: [] for name in rates}
    sched = None

    def recorder(name):
        return lambda: calls[name].append(sched.tick)

    table = [(TaskSpec(name, rate, 100), recorder(name)) for name, rate in rates.items()]
    kwargs = {"timer_ns": timer} if timer else {}
    sched = Scheduler(base, table, **kwargs)
    return sched, calls


@pytest.mark.parametrize("duration_s", [1, 3])
def test_every_task_runs_rate_times_duration_at_its_instants(duration_s):
    rates = {"sensors": "base", "attitude": 500, "position": 100, "nav": 50, "hb": 1}
    sched, calls = make(rates)
    for _ in range(1000 * duration_s):
        sched.run_tick()
    for name, rate in rates.items():
        hz = 1000 if rate == "base" else rate
        assert len(calls[name]) == hz * duration_s
        step = 1000 // hz
        assert calls[name] == list(range(0, 1000 * duration_s, step))


def test_tasks_run_in_table_order_within_a_tick():
    order = []
    table = [(TaskSpec(n, "base", 10), (lambda n=n: order.append(n))) for n in "abc"]
    sched = Scheduler(100, table)
    sched.run_tick()
    sched.run_tick()
    assert order == list("abcabc")


def test_rate_change_takes_effect_at_the_next_tick():
    sched, calls = make({"pos": 100})
    for _ in range(25):          # runs at 0, 10, 20
        sched.run_tick()
    sched.set_rate("pos", 500)   # interval 2 ticks: due again at tick 25 (>= 2 since 20)
    for _ in range(10):
        sched.run_tick()
    assert calls["pos"] == [0, 10, 20, 25, 27, 29, 31, 33]
    assert sched.rate_hz("pos") == 500


@pytest.mark.parametrize("rate", [400, 300, 3, 0, -5, 2000, float("nan")])
def test_a_rate_that_does_not_divide_the_base_rate_is_refused(rate):
    sched, _ = make({"pos": 100})
    with pytest.raises(RateError, match="rate"):
        sched.set_rate("pos", rate)
    assert sched.rate_hz("pos") == 100  # unchanged


def test_divisor_rates_are_accepted():
    assert [ticks_per_run(1000, r) for r in (1000, 500, 250, 200, 125, 100, 50, 1)] == \
        [1, 2, 4, 5, 8, 10, 20, 1000]


def test_slow_task_counts_overruns_and_others_keep_their_rates():
    """A fake timer makes 'slow' take 5 ms of measured time every run."""
    now = [0]

    def timer():
        return now[0]

    def slow():
        now[0] += 5_000_000

    def fast():
        now[0] += 1_000

    fast_runs = []
    table = [(TaskSpec("slow", 10, budget_us=1000), slow),
             (TaskSpec("fast", "base", budget_us=100), lambda: (fast(), fast_runs.append(1)))]
    sched = Scheduler(1000, table, timer_ns=timer)
    for _ in range(2000):
        sched.run_tick()
    r = sched.report()
    assert r["tasks"]["slow"]["runs"] == 20 and r["tasks"]["slow"]["overruns"] == 20
    assert r["tasks"]["fast"]["runs"] == 2000 and r["tasks"]["fast"]["overruns"] == 0
    assert len(fast_runs) == 2000
    assert r["tasks"]["slow"]["max_us"] == pytest.approx(5000.0)


def test_late_ticks_are_counted_as_slipped_when_two_periods_late():
    sched, _ = make({"a": "base"})
    for lateness in (0, 500_000, 1_999_999, 2_000_000, 5_000_000):
        sched.run_tick(lateness_ns=lateness)
    assert sched.slipped_ticks == 2
    assert sched.report()["lateness"]["max_us"] == pytest.approx(5000.0)


def test_load_is_busy_time_over_allowed_time():
    now = [0]

    def work():
        now[0] += 250_000  # 25 % of a 1 ms tick

    sched = Scheduler(1000, [(TaskSpec("w", "base", 1000), work)], timer_ns=lambda: now[0])
    for _ in range(1000):
        sched.run_tick()
    assert sched.load_percent == pytest.approx(25.0)
    assert sched.report()["load_pct"] == pytest.approx(25.0)


def test_the_load_window_counts_every_tick_whatever_flushes_the_histogram():
    """The load figure of each window of Scheduler.LOAD_TICKS ticks is its busy time over
    its allowed time, ticks run in Python and compiled segments' alike, also when
    something else flushes the tick histogram in the middle of a window (the ULog
    recorder's 1 Hz quantile read did: the window then skipped ticks)."""
    now = [0]
    cost = [0]

    def work():
        now[0] += cost[0]

    sched = Scheduler(1000, [(TaskSpec("w", "base", 1000), work)], timer_ns=lambda: now[0])
    n = Scheduler.LOAD_TICKS
    sched.run_tick()  # tick 0: a refresh (each window ends at a tick that is a multiple of n)
    for window, (python_ns, segment_ns) in enumerate([(100_000, 500_000), (800_000, 0),
                                                      (300_000, 300_000)]):
        cost[0] = python_ns
        for _ in range(n // 2 - 1):
            sched.run_tick()
        sched.tick_hist.quantile_ns(0.99)  # a flush from outside, mid-window
        sched.account_segment(10, 10 * segment_ns)  # ten ticks in one segment
        cost[0] = 0
        for _ in range(n - (n // 2 - 1) - 10):  # the window's other ticks: idle
            sched.run_tick()
        busy = (n // 2 - 1) * python_ns + 10 * segment_ns
        assert sched.load_percent == pytest.approx(100.0 * busy / (n * 1_000_000)), window


def test_histogram_quantiles_bound_the_true_values():
    sched, _ = make({"a": "base"})
    h = sched.tick_hist
    for ns in range(1000, 101_000, 100):  # uniform 1..101 us
        h.add(ns)
    s = h.summary_us()
    assert 50.0 <= s["p50_us"] <= 50.0 * 1.13
    assert 99.0 <= s["p99_us"] <= 101.0
    assert s["max_us"] == pytest.approx(100.9)


def test_histogram_quantiles_and_window_maximum_are_numpys_searchsorted_and_last_bin():
    """The compiled one-pass quantiles (_quantile_bins) against numpy's definition on the
    same bins: ``searchsorted(cumsum(counts), q n)``, and a window's maximum against the
    upper edge of its last nonzero bin, for random samples of many magnitudes."""
    from fc.scheduler import Histogram

    rng = np.random.default_rng(7)
    for trial in range(40):
        h = Histogram()
        for ns in rng.lognormal(8 + trial % 5, 2.0, size=int(rng.integers(1, 400))):
            h.add(int(ns))
        before = h.copy()
        for ns in rng.lognormal(9, 1.5, size=int(rng.integers(0, 50))):
            h.add(int(ns))
        h.flush()
        cum = np.cumsum(h.counts)
        for q in (0.0, 0.5, 0.9, 0.99, 1.0):
            i = min(int(np.searchsorted(cum, q * h.n)), Histogram.SIZE - 1)
            assert h.quantile_ns(q) == float(min(Histogram.upper_edge_ns(i), h.max_ns))
        w = h.since(before)
        nonzero = np.flatnonzero(w.counts)
        want = int(min(Histogram.upper_edge_ns(int(nonzero[-1])), h.max_ns)) \
            if nonzero.size else 0
        assert w.max_ns == want and w.n == int(w.counts.sum())


class FakeTime:
    """A monotonic clock that only moves when something sleeps."""

    def __init__(self):
        self.ns = 1_000_000_000
        self.sleeps = []

    def monotonic_ns(self):
        return self.ns

    def sleep(self, s):
        self.sleeps.append(s)
        self.ns += max(int(s * 1e9), 1000)


def test_paced_clock_uses_absolute_deadlines():
    ft = FakeTime()
    clock = LockstepClock(1000, speedup=2.0, monotonic_ns=ft.monotonic_ns, sleep=ft.sleep)
    assert clock.wall_period_ns == 500_000
    assert clock.wait_tick(0) == 0
    start = ft.ns
    ft.ns += 3_000_000  # the loop stalls 3 ms: ticks 1..6 are due already
    late = [clock.wait_tick(n) for n in range(1, 7)]
    assert late == [2_500_000, 2_000_000, 1_500_000, 1_000_000, 500_000, 0]
    assert ft.ns == start + 3_000_000  # caught up without sleeping
    clock.wait_tick(8)  # then waits for tick 8's deadline, not 'now + period'
    assert start + 4_000_000 <= ft.ns < start + 4_000_000 + 2_000


def test_free_running_lockstep_never_waits():
    ft = FakeTime()
    clock = LockstepClock(1000, speedup=None, monotonic_ns=ft.monotonic_ns, sleep=ft.sleep)
    assert [clock.wait_tick(n) for n in range(100)] == [0] * 100
    assert ft.sleeps == []


def test_free_running_mode_runs_a_declared_task_at_its_lower_rate_and_restores_it():
    calls = {"rx": [], "tx": []}
    sched = None
    table = [(TaskSpec("rx", "base", 100, free_running_every=5),
              lambda: calls["rx"].append(sched.tick)),
             (TaskSpec("tx", 500, 100, free_running_every=1),
              lambda: calls["tx"].append(sched.tick))]
    sched = Scheduler(1000, table)
    assert LockstepClock(1000).free_running and not LockstepClock(1000, 2.0).free_running
    for _ in range(10):
        sched.run_tick()
    sched.free_running = True
    for _ in range(100):
        sched.run_tick()
    assert sched.rate_hz("rx") == 1000  # the table's rate; the mode is separate
    sched.set_rate("rx", 500)  # a rate change while free-running keeps the factor
    for _ in range(100):
        sched.run_tick()
    sched.free_running = False
    for _ in range(10):
        sched.run_tick()
    rx = calls["rx"]
    assert rx[:10] == list(range(10))
    assert rx[10:30] == list(range(14, 110, 5))  # due 5 ticks after the run at tick 9
    assert rx[30:40] == list(range(119, 210, 10))  # 500 Hz x 1/5: every 10 ticks
    assert rx[40:] == [211, 213, 215, 217, 219]  # back at 500 Hz
    assert calls["tx"] == list(range(0, 220, 2))  # undeclared: untouched by the mode


def test_window_reports_only_what_happened_since_the_previous_window():
    now = [0]
    cost = [1_000]

    def work():
        now[0] += cost[0]

    sched = Scheduler(1000, [(TaskSpec("w", "base", 10), work)], timer_ns=lambda: now[0])
    for _ in range(1000):
        sched.run_tick()
    first = sched.window()
    assert first["tasks"]["w"]["n"] == 1000 and first["tasks"]["w"]["p99_us"] < 1.2
    cost[0] = 50_000  # 50 us per run from now on
    for _ in range(500):
        sched.run_tick(lateness_ns=3_000_000)
    second = sched.window()
    assert second["tasks"]["w"]["n"] == 500
    assert 50.0 <= second["tasks"]["w"]["p50_us"] <= 56.5  # upper bin edge, within 12 %
    assert second["load_pct"] == pytest.approx(5.0)
    assert second["slipped_ticks"] == 500  # counters stay cumulative
    assert second["lateness"]["max_us"] == pytest.approx(3000.0, rel=0.13)
    sched.reset_stats()
    assert sched.report()["tasks"]["w"]["runs"] == 1500 and sched.slipped_ticks == 0


def test_a_task_that_raises_is_counted_and_the_loop_goes_on():
    def broken():
        raise RuntimeError("bug")

    runs = []
    table = [(TaskSpec("broken", 100, 10), broken), (TaskSpec("ok", "base", 10),
                                                       lambda: runs.append(1))]
    sched = Scheduler(1000, table)
    for _ in range(1000):
        sched.run_tick()
    assert sched.report()["tasks"]["broken"]["errors"] == 100
    assert len(runs) == 1000


def test_waking_every_n_ticks_runs_the_others_at_once_and_keeps_deadlines():
    ft = FakeTime()
    clock = LockstepClock(1000, speedup=1.0, monotonic_ns=ft.monotonic_ns, sleep=ft.sleep,
                          ticks_per_wake=4)
    clock.wait_tick(0)
    start = ft.ns
    sleeps_before = len(ft.sleeps)
    assert [clock.wait_tick(n) for n in (1, 2, 3)] == [0, 0, 0]
    assert len(ft.sleeps) == sleeps_before and ft.ns == start  # no waiting in between
    clock.wait_tick(4)  # the next wake is at tick 4's own deadline
    assert start + 4_000_000 <= ft.ns < start + 4_000_000 + 2_000
    with pytest.raises(ValueError, match="ticks per wake"):
        LockstepClock(1000, speedup=1.0, ticks_per_wake=0)


def test_histogram_bins_match_the_bit_length_rule():
    """Each sample lands in bin ``8 b + s`` (b its bit length, s its next three bits),
    below 16 ns in a bin of its own, beyond the last bin in the last; negative as 0.
    Checked against Python's int.bit_length, sample by sample."""
    import random

    from fc.scheduler import Histogram

    rng = random.Random(7)
    samples = [-5, 0, 1, 15, 16, 17, 31, 32, 1023, 1024, 2**39, 2**45] + \
        [rng.randrange(0, 2**38) >> rng.randrange(0, 38) for _ in range(3000)]
    h = Histogram(limit_ns=1000)
    for ns in samples:
        h.add(ns)
    h.flush()
    expected = [0] * Histogram.SIZE
    for ns in samples:
        a = max(ns, 0)
        b = a.bit_length()
        i = a if a < 16 else (b << 3) | ((a >> (b - 4)) & 7)
        expected[min(i, Histogram.SIZE - 1)] += 1
    assert h.counts.tolist() == expected
    assert h.n == len(samples) and h.total_ns == sum(max(ns, 0) for ns in samples)
    assert h.max_ns == 2**45 and h.over == sum(ns >= 1000 for ns in samples)


@pytest.mark.parametrize("limit_ns", [None, 0, 5, 2_000_000])
def test_counted_zeros_are_the_same_histogram_as_listed_ones(limit_ns):
    """Histogram.zeros (a compiled segment's never-late ticks) bins as zero samples
    appended one by one would: counts, total, maximum, overruns and quantiles."""
    listed, counted = Histogram(limit_ns), Histogram(limit_ns)
    samples = [0, 7, 15, 16, 300, 0, 2_500_000, 41]
    for h in (listed, counted):
        h.pending.extend(samples)
    listed.pending.extend([0] * 37)
    counted.zeros += 37
    assert listed.count() == counted.count() == len(samples) + 37
    for h in (listed, counted):
        h.flush()
    assert np.array_equal(listed.counts, counted.counts)
    assert (listed.n, listed.total_ns, listed.max_ns, listed.over) == \
        (counted.n, counted.total_ns, counted.max_ns, counted.over)
    assert listed.summary_us() == counted.summary_us()
    assert counted.zeros == 0


@pytest.mark.parametrize("limit_ns", [None, 0, 5_000, 2_000_000])
def test_repeated_samples_are_the_same_histogram_as_listed_ones(limit_ns):
    """Histogram.repeats (a compiled segment's ticks: one (share, count) pair per call)
    bins as the samples appended one by one would: pending count and sum before the
    flush, then counts, total, maximum, overruns and quantiles."""
    rng = np.random.default_rng(3)
    listed, paired = Histogram(limit_ns), Histogram(limit_ns)
    for _ in range(200):
        loose = rng.integers(0, 3_000_000, rng.integers(0, 4)).tolist()
        share, count = int(rng.integers(0, 3_000_000)), int(rng.integers(1, 12))
        for h in (listed, paired):
            h.pending.extend(loose)
        listed.pending.extend([share] * count)
        paired.repeats += (share, count)
        if rng.random() < 0.05:  # flushed now and then, as the scheduler does
            assert listed.count() == paired.count()
            assert listed.pending_ns() == paired.pending_ns()
            listed.flush()
            paired.flush()
    assert listed.count() == paired.count() and listed.pending_ns() == paired.pending_ns()
    for h in (listed, paired):
        h.flush()
    assert np.array_equal(listed.counts, paired.counts)
    assert (listed.n, listed.total_ns, listed.max_ns, listed.over) == \
        (paired.n, paired.total_ns, paired.max_ns, paired.over)
    assert [listed.quantile_ns(q) for q in (0.5, 0.9, 0.99)] == \
        [paired.quantile_ns(q) for q in (0.5, 0.9, 0.99)]
    assert paired.repeats == [] and listed.n > 1000
