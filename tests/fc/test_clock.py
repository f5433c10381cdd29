"""fc/clock.py: pacing logic with an injected clock (no wall-clock assertions)."""

import sys
import threading

import numpy as np
import pytest

from fc.clock import LockstepClock, tune_pacing_thread
from fc.runner import Simulation


class FakeTime:
    """A monotonic clock that only moves when something waits (or a test moves it)."""

    def __init__(self):
        self.ns = 1_000_000_000
        self.idles, self.sleeps = [], []

    def monotonic_ns(self):
        return self.ns

    def idle(self, s):
        self.idles.append(s)
        self.ns += int(round(s * 1e9))

    def sleep(self, s):
        self.sleeps.append(s)
        self.ns += max(int(round(s * 1e9)), 1000)


def paced(ft, **kw):
    return LockstepClock(1000, speedup=1.0, monotonic_ns=ft.monotonic_ns, sleep=ft.sleep,
                         idle=ft.idle, **kw)


def test_without_spin_the_clock_idles_to_the_deadline_and_never_spins():
    ft = FakeTime()
    clock = paced(ft)
    assert clock.wait_tick(0) == 0
    start = ft.ns
    ft.ns += 300_000  # the tick took 0.3 ms
    assert clock.wait_tick(1) == 0
    assert ft.ns == start + 1_000_000
    assert ft.idles == [pytest.approx(700e-6)] and ft.sleeps == []


def test_a_spin_idles_to_spin_ns_before_the_deadline_then_yields():
    ft = FakeTime()
    clock = paced(ft, spin_ns=120_000)
    clock.wait_tick(0)
    start = ft.ns
    assert clock.wait_tick(1) == 0
    assert ft.idles == [pytest.approx(880e-6)]
    assert ft.sleeps == [0] * 120  # each fake sleep(0) moves 1 us
    assert ft.ns == start + 1_000_000


def test_batched_ticks_start_early_and_report_lateness_against_their_own_deadline():
    ft = FakeTime()
    clock = paced(ft, ticks_per_wake=4)
    assert clock.wait_tick(0) == 0
    t0 = ft.ns
    assert [clock.wait_tick(n) for n in (1, 2, 3)] == [0, 0, 0]  # early: not waited for
    assert ft.ns == t0 and ft.idles == []
    assert clock.wait_tick(4) == 0 and ft.ns == t0 + 4_000_000  # the next wake-up
    ft.ns += 6_500_000  # the loop stalls 6.5 ms after tick 4 started
    late = [clock.wait_tick(n) for n in (5, 6, 7)]
    assert late == [5_500_000, 4_500_000, 3_500_000]  # 0 before this change
    assert clock.wait_tick(8) == 2_500_000  # a wake-up that is already late does not wait
    assert len(ft.idles) == 1


def test_spin_must_not_be_negative():
    with pytest.raises(ValueError, match="spin"):
        LockstepClock(1000, speedup=1.0, spin_ns=-1)


def test_tuning_applies_to_the_calling_thread_only_and_never_raises():
    got = {}
    linux = sys.platform.startswith("linux")
    before = open("/proc/self/timerslack_ns").read() if linux else None  # noqa: SIM115
    t = threading.Thread(target=lambda: got.update(tune_pacing_thread()))
    t.start()
    t.join()
    if linux:
        assert got.get("timer_slack_ns") == 1000
        with open("/proc/self/timerslack_ns") as f:  # the main thread's: untouched
            assert f.read() == before
    else:
        assert got == {}


@pytest.mark.parametrize("ticks_per_wake", [1, 3])
def test_simulated_time_and_state_do_not_depend_on_pacing(ticks_per_wake):
    ref = Simulation("x500")
    ref.run(0.05)
    ft = FakeTime()
    sim = Simulation("x500")
    sim.run(0.05, clock=paced(ft, ticks_per_wake=ticks_per_wake))
    assert sim.scheduler.tick == ref.scheduler.tick == 50
    assert np.array_equal(sim.state, ref.state)


def _paced_link_run(ticks_per_wake: int):
    """0.2 s of a simulated vehicle, paced by a fake clock, sending to a ground socket:
    the frames it got (type, seq) and the datagrams; what is held at each wait-up."""
    from fc.mavlink.endpoint import MavlinkEndpoint  # noqa: PLC0415
    from tests.mavlink.gcs import Gcs  # noqa: PLC0415

    g = Gcs()
    sim = Simulation("x500")
    ep = MavlinkEndpoint(sim.fc, outputs=[("127.0.0.1", g.port)])
    ep.streams.set_interval(30, 1000, 0, min_interval_us=1000)  # ATTITUDE: a batch a tick
    sim.attach_link(ep)
    ft = FakeTime()
    held_at_wait = []
    idle = ft.idle

    def waiting(s):
        held_at_wait.append(bool(ep.transport.pending))
        idle(s)

    ft.idle = waiting
    polls = []
    poll = ep.transport.waiting
    ep.transport.waiting = lambda: polls.append(sim.scheduler.tick) or poll()
    try:
        sim.run(0.2, clock=paced(ft, ticks_per_wake=ticks_per_wake))
        assert not ep.transport.pending and not ep.transport.hold_all  # all out at the end
        datagrams = []
        g.sock.settimeout(0.2)
        try:
            while True:
                datagrams.append(g.sock.recvfrom(65536)[0])
        except TimeoutError:
            pass
        frames = [(m.get_type(), m.get_seq()) for d in datagrams
                  for m in g.mav.parse_buffer(d) or []]
        return frames, datagrams, held_at_wait, polls
    finally:
        ep.close()
        g.close()


def test_a_wake_up_sends_its_ticks_telemetry_in_one_datagram_before_it_sleeps():
    """Paced, several ticks per wake-up: the frames of a wake-up's ticks go out together,
    before the loop waits (nothing is held while it sleeps), the same frames in the same
    order as one tick per wake-up sends, in no more datagrams than wake-ups; the receive
    task reads the sockets at the first tick of each wake-up."""
    frames_1, datagrams_1, _, polls_1 = _paced_link_run(1)
    frames_8, datagrams_8, held, polls_8 = _paced_link_run(8)  # telemetry due at every
    assert frames_8 == frames_1 and len(frames_1) > 200  # tick: a wake-up every 7 ticks
    assert len(datagrams_8) <= 50 < 200 <= len(datagrams_1)  # (8 - 8 // 8)
    # the sockets are read every tick with one tick per wake-up, else at each wake-up's
    # first tick only
    assert polls_1 == list(range(200)) and polls_8 == list(range(0, 200, 7))
    assert held and not any(held)


def _wake_ticks(clock) -> list[int]:
    """The ticks at which ``clock`` starts a wake-up, as they happen (wrapped wait_tick)."""
    wakes = []
    wait = clock.wait_tick

    def wait_tick(tick):
        late = wait(tick)
        if clock._wake_tick == tick:
            wakes.append(tick)
        return late

    clock.wait_tick = wait_tick
    return wakes


@pytest.mark.parametrize(("n", "interval_us", "expected"), [
    # n = 40 (m = 35): due every 7 ticks: the first due at least 35 after the last wake-up
    (40, 7000, list(range(0, 200, 35))),
    (40, 36_000, [0, 36, 72, 108, 144, 180]),  # due every 36 ticks: each of them
    (40, 50_000, [0, 40, 80, 120, 160]),  # due every 50: at the latest the 40th tick
    (20, 19_000, list(range(0, 200, 19))),  # n = 20 (m = 18): due every 19: each
    (20, 17_000, [0, 20, 40, 60, 80, 100, 119, 139, 159, 179, 199]),  # 17 < 18: the 20th
    # until one falls at 18 or 19 after a wake-up (119 = 7 x 17)
    (20, 30_000, list(range(0, 200, 20))),  # 30 > 20: the 20th tick each time
    (7, 1000, list(range(0, 200, 7))),  # n < 8 (m = n): every n-th tick
])
def test_wake_ups_follow_the_telemetry(n, interval_us, expected):
    """With a link, ticks_per_wake n is the longest burst: a wake-up comes at the first
    tick at least m = n - n // 8 after the previous one at which telemetry is due, else at
    the n-th; so a batch that starts a wake-up leaves at its tick's deadline."""
    from fc.mavlink.endpoint import MavlinkEndpoint  # noqa: PLC0415
    from tests.mavlink.gcs import Gcs  # noqa: PLC0415

    g = Gcs()
    sim = Simulation("x500")
    sim.fc.params.set("FC_TIMING_RPT", 0.0)
    ep = MavlinkEndpoint(sim.fc, outputs=[("127.0.0.1", g.port)])
    ep.streams.interval_us[:] = [0] * len(ep.streams.interval_us)
    ep.streams.set_interval(30, interval_us, 0, min_interval_us=1000)  # ATTITUDE only
    sim.attach_link(ep)
    ft = FakeTime()
    clock = paced(ft, ticks_per_wake=n)
    assert clock.min_wake_ticks == n - n // 8
    wakes = _wake_ticks(clock)
    try:
        sim.run(0.2, clock=clock)
        assert wakes == expected
        assert clock.sends_at is None  # the runner's hook is gone with the run
        stamps = [m.time_boot_ms for m in g.collect(0.2, "ATTITUDE")]
        assert stamps == list(range(0, 200, interval_us // 1000))
    finally:
        ep.close()
        g.close()


@pytest.mark.parametrize("lpn_hz", [None, 30.0])
def test_the_default_wakes_every_40th_tick_with_the_default_streams(lpn_hz):
    """python -m fc's default (40 ticks per wake-up) with the default streams and timing
    report, at 1 kHz: a wake-up every 40 ticks, on the 50 Hz ATTITUDE ticks (25 a second),
    its datagram sent before the loop sleeps with the telemetry of its 40 ticks: 2
    ATTITUDE and 2 ATTITUDE_QUATERNION, 2 LOCAL_POSITION_NED (50 Hz, the default) or, set
    to 30 Hz (off the 20 ms grid), 1 or 2, each stamped with its own tick; the first from
    the wake-up's own tick (it leaves at that tick's deadline), the last at most 34 ticks
    after it (the bound: m - 1 = 40 - 5 - 1)."""
    from fc.clock import DEFAULT_TICKS_PER_WAKE  # noqa: PLC0415
    from fc.mavlink.endpoint import MavlinkEndpoint  # noqa: PLC0415
    from tests.mavlink.gcs import Gcs  # noqa: PLC0415

    assert DEFAULT_TICKS_PER_WAKE == 40
    g = Gcs()
    sim = Simulation("x500")
    ep = MavlinkEndpoint(sim.fc, outputs=[("127.0.0.1", g.port)])
    sim.attach_link(ep)
    try:
        if lpn_hz is not None:  # (its first at the next 20 ms, then every 33.3 ms)
            assert ep.streams.set_interval(32,  # LOCAL_POSITION_NED
                                           round(1e6 / lpn_hz), 0)
        sim.run(0.1)  # free-running: the streams started (tick 1), ATTITUDE due every 20
        clock = paced(FakeTime(), ticks_per_wake=DEFAULT_TICKS_PER_WAKE)
        wakes = _wake_ticks(clock)
        sim.run(1.0, clock=clock)
        assert wakes == list(range(100, 1100, 40))
        g.sock.settimeout(0.2)
        datagrams = []
        try:
            while True:
                datagrams.append(g.sock.recvfrom(65536)[0])
        except TimeoutError:
            pass
        # the free-running part's first, then one per wake-up (the last sent at the end):
        # the stamped messages of each
        stamped = [[(m.get_type(), m.time_boot_ms) for m in g.mav.parse_buffer(d) or []
                    if hasattr(m, "time_boot_ms")] for d in datagrams]
        stamped = [b for b in stamped if b]
        first = next(i for i, b in enumerate(stamped) if b[0][1] >= 100)
        per_wake = stamped[first:]
        assert len(per_wake) == len(wakes)
        for wake, batch in zip(wakes, per_wake, strict=True):
            ms = [t for _, t in batch]
            types = [k for k, _ in batch]
            assert min(ms) == ms[0] == wake and max(ms) - wake <= 34, (wake, batch)
            assert [t for k, t in batch if k == "ATTITUDE"] == [wake, wake + 20]
            assert [t for k, t in batch if k == "ATTITUDE_QUATERNION"] == [wake, wake + 20]
            assert types.count("LOCAL_POSITION_NED") in ((1, 2) if lpn_hz else (2,))
        # the LOCAL_POSITION_NED ticks all there, each in the wake-up it falls in
        lpn = [t for b in per_wake for k, t in b if k == "LOCAL_POSITION_NED"]
        assert lpn == sorted(lpn) and len(lpn) == (lpn_hz or 50)
        assert all(wake <= t < wake + 40 for wake, b in zip(wakes, per_wake, strict=True)
                   for k, t in b if k == "LOCAL_POSITION_NED")
    finally:
        ep.close()
        g.close()


def test_a_paced_tick_with_python_rows_runs_its_compiled_rows_in_the_segment_bit_for_bit():
    """Paced, 20 ticks per wake-up, a hovering vehicle: a tick whose position row is
    Python's (here: wrapped, a row with no compiled form) runs its rows before that one
    (sensors, attitude, motors) in the segment and the rest in Python, its plant step owed
    to the next segment, as free-running does; a wake-up's first tick too, after its
    wait. The flight and every row's runs are those of the Python loop."""
    runs = []
    for compiled in (False, True):
        sim = Simulation("x500", "quat")
        sim.compiled_segments = compiled
        task = sim.scheduler.task("position")
        task.fn = lambda fn=task.fn: fn()
        assert sim.fc.cmd_takeoff(float("nan"))[0] == 0 and sim.fc.cmd_arm(True)[0] == 0
        sim.run(2.0)  # free-running: in the air
        ft = FakeTime()
        clock = paced(ft, ticks_per_wake=20)
        partial, wake_ticks, position_due, order = [], [], [], []
        wait, run_tick = clock.wait_tick, sim.scheduler.run_tick
        segment = sim._segment.run
        position = [t.spec.name for t in sim.scheduler.tasks].index("position")

        def wait_tick(tick, clock=clock, wait=wait, wake_ticks=wake_ticks, order=order):
            if clock.wakes_at(tick):
                wake_ticks.append(tick)
            late = wait(tick)
            order.append(("wait", tick))
            return late

        def segment_run(*args, sim=sim, segment=segment, order=order, **kw):
            order.append(("segment", sim.scheduler.tick))
            return segment(*args, **kw)

        def counted(lateness_ns=0, period_ns=None, first_row=0, sim=sim, partial=partial,
                    run_tick=run_tick, position_due=position_due, position=position):
            sch = sim.scheduler
            if sch.tick >= sch.tasks[position].next_tick:
                position_due.append(sch.tick)
            if first_row:
                partial.append((sch.tick, first_row))
            run_tick(lateness_ns, period_ns, first_row)

        clock.wait_tick = wait_tick
        sim.scheduler.run_tick = counted
        sim._segment.run = segment_run
        sim.run(0.5, clock=clock)
        runs.append((sim, partial, wake_ticks, position_due, order))
    (a, pa, wa, pos_a, _), (b, pb, wb, pos_b, order) = runs
    assert not pa and pos_a == pos_b and len(pos_a) == 50  # 100 Hz for 0.5 s
    # each position tick ran its first rows compiled, a wake-up's first (every other one
    # here) too
    assert pb == [(tick, position) for tick in pos_a]
    assert wa == wb and len(wb) == 25 and set(wb) < set(pos_a)
    # a wake-up's first tick: the segment starts after its wait
    assert all(order.index(("wait", t)) < order.index(("segment", t)) for t in wb)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.fc.est, b.fc.est)
    assert [(t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.runs, t.next_tick) for t in b.scheduler.tasks]
    assert a.scheduler.tick == b.scheduler.tick


@pytest.mark.parametrize("n", [1, 2, 3, 8, 20, 40])
def test_next_wake_is_the_first_tick_wakes_at_would_wake(n):
    """next_wake bisects the monotonic sends_at: the same tick as asking wakes_at tick by
    tick, for telemetry due from any tick on, from any tick between two wake-ups, and
    without deciding anything for the ticks it looked at."""
    ft = FakeTime()
    for due_from in (None, 0, 3, 9, 10, 11, 17, 19, 20, 21, 34, 35, 36, 40):
        for tick in range(0, 44):
            for limit in (tick + 1, tick + 5, 200):
                clock = paced(ft, ticks_per_wake=n)
                clock.sends_at = None if due_from is None else \
                    (lambda t, d=due_from: t >= d)
                clock.wait_tick(0)  # the last wake-up: tick 0
                clock.wakes_at(tick)
                decided = clock._decided
                expected = tick + 1
                while expected < limit and not clock.wakes_at(expected):
                    expected += 1
                clock._decided = decided
                assert clock.next_wake(tick, limit) == expected, (due_from, tick, limit)
                assert clock._decided == decided
