"""The telemetry task's idle ticks: it works only at the simulated times something is due
(the wake-up MavlinkEndpoint.task_telemetry sets, telemetry_idle_until_us), and the
streams of every link keep their exact intervals in simulated time."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.endpoint import MISSION_CHECK_US, MavlinkEndpoint

from .fake_fc import FakeFC
from .gcs import Gcs

M = mavlink
ATT = M.MAVLINK_MSG_ID_ATTITUDE


def _attitude_ms(g: Gcs) -> list[int]:
    return [m.time_boot_ms for m in g.collect(0.2, "ATTITUDE")]


def test_the_task_works_exactly_at_the_due_ticks_and_each_link_keeps_its_interval():
    """Two ground stations (the output, and a learned client with its own stream set),
    every stream off but ATTITUDE: 400 Hz (2500 µs: gaps of 3, 2, 3, 2 ms) to the output,
    7 ms to the client, no timing report. Over 3 simulated seconds the task has work at
    exactly the ticks where one of the two is due or the 20 ms mission check falls, and
    each client gets its own ATTITUDE at exactly its own interval."""
    fc = FakeFC()
    fc.params.set("FC_TIMING_RPT", 0.0)
    a = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", a.port)])
    b = Gcs(245, 190, vehicle=ep.local_addresses[0])
    try:
        ep.streams.interval_us[:] = [0] * len(ep.streams.interval_us)
        ep.streams.next_due_us = -1
        b.send(b.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        deadline = time.monotonic() + 2.0
        while len(ep.transport.dests) < 2 and time.monotonic() < deadline:
            ep.task_receive()  # b becomes a known client
        (dest_b,) = [d for d in ep.transport.dests.values() if not d.permanent]
        assert ep.streams.set_interval(ATT, 2500, fc.time_us) == 2500
        assert ep.streams_for(dest_b).set_interval(ATT, 7000, fc.time_us) == 7000
        ep.task_telemetry()  # tick 0: starts every stream
        a.drain()
        b.drain()
        worked = []
        for _ in range(3000):
            fc.tick()
            now = fc.time_us
            if ep.telemetry_idle_until_us() <= now:
                worked.append(now)
            sent = ep.stats.tx_msgs
            ep.task_telemetry()
            if ep.stats.tx_msgs != sent:
                assert worked and worked[-1] == now  # never sends on a tick it called idle
        a_times, b_times = set(), set()
        t = 0
        while t < 3_000_000:  # deadline accumulation (fc/mavlink/streams.py)
            t += 2500
            a_times.add(-(-t // 1000) * 1000)  # the first 1 ms tick at or after it
        b_times = set(range(7000, 3_000_001, 7000))
        checks = set(range(MISSION_CHECK_US, 3_000_001, MISSION_CHECK_US))
        # the timing report is off: its parameter is looked at again once a second
        params = set(range(1_000_000, 3_000_001, 1_000_000))
        assert worked == sorted(a_times | b_times | checks | params)
        att_a, att_b = _attitude_ms(a), _attitude_ms(b)
        gaps_a = [y - x for x, y in zip(att_a, att_a[1:], strict=False)]
        assert len(att_a) == 1200 and sum(gaps_a) == 2997
        assert set(gaps_a) == {2, 3} and gaps_a.count(3) in (599, 600)
        assert len(att_b) == 428 and {y - x for x, y in zip(att_b, att_b[1:],
                                                            strict=False)} == {7}
    finally:
        ep.close()
        a.close()
        b.close()


def test_an_event_or_a_new_interval_is_handled_at_the_next_tick():
    """Between due ticks the task idles, but a STATUSTEXT from the flight controller and
    a SET_MESSAGE_INTERVAL (StreamScheduler.on_change) are acted on at the next tick."""
    fc = FakeFC()
    g = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", g.port)])
    try:
        ep.streams.interval_us[:] = [0] * len(ep.streams.interval_us)
        ep.streams.next_due_us = -1
        ep.task_telemetry()
        fc.tick()
        ep.task_telemetry()  # the next wake-up is the mission check, 20 ms from the start
        assert ep.telemetry_idle_until_us() > fc.time_us
        fc.statustext(6, "hello")
        assert ep.telemetry_idle_until_us() == fc.time_us
        fc.tick()
        ep.task_telemetry()
        assert [m.text for m in g.collect(0.2, "STATUSTEXT")] == ["hello"]
        assert ep.telemetry_idle_until_us() > fc.time_us
        ep.streams.set_interval(ATT, 5000, fc.time_us)
        assert ep.telemetry_idle_until_us() <= fc.time_us
        for _ in range(21):
            fc.tick()
            ep.task_telemetry()
        stamps = _attitude_ms(g)
        # set at 2 ms: on its grid from 5 ms (StreamScheduler.set_interval), every 5 ms
        assert stamps == [5, 10, 15, 20]
    finally:
        ep.close()
        g.close()


def _grid(now_us: int) -> int:
    """The next multiple of 20 ms after ``now_us``: where a quiet stretch ends."""
    return (now_us // 20_000 + 1) * 20_000


def test_free_running_receive_is_idle_20_ms_at_a_time_while_nothing_waits():
    """receive_idle_until_us (the compiled segments' skip of the receive row): up to the
    next multiple of 20 simulated ms (the navigation row's grid) from the first look while
    the sockets are empty, the same stretch however often it is asked; a datagram that
    came meanwhile makes it "now" once the stretch is over, and a run of the task starts
    a new look."""
    from fc.mavlink.endpoint import FREE_RUNNING_RECEIVE_QUIET_US  # noqa: PLC0415

    fc = FakeFC()
    g = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", g.port)])
    g.vehicle = ep.local_addresses[0]
    try:
        assert FREE_RUNNING_RECEIVE_QUIET_US == 20_000
        first = ep.receive_idle_until_us()
        assert first == fc.time_us + 20_000
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        time.sleep(0.05)  # in the socket now
        for _ in range(19):
            fc.tick()
            assert ep.receive_idle_until_us() == first
        fc.tick()  # the stretch is over: the datagram waits
        assert ep.receive_idle_until_us() == fc.time_us
        for _ in range(10):  # on a loaded machine the CPU budget may carry a datagram's
            ep.task_receive()  # end over to the next run: "now" until it is done
            if ep.receive_idle_until_us() > fc.time_us:
                break
        assert fc.gcs_heartbeats == [(255, 190)]  # handled
        assert ep.receive_idle_until_us() == _grid(fc.time_us)
    finally:
        ep.close()
        g.close()


def _endpoint_counting_polls():
    """A FakeFC's endpoint with a ground station, and the simulated times of its socket
    polls (``transport.waiting``)."""
    fc = FakeFC()
    g = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", g.port)])
    g.vehicle = ep.local_addresses[0]
    polls = []
    waiting = ep.transport.waiting
    ep.transport.waiting = lambda: polls.append(fc.time_us) or waiting()
    return fc, g, ep, polls


def test_an_idle_receive_run_starts_the_quiet_stretch_itself():
    """Free-running, a receive run that finds the sockets empty (nothing in progress) is
    the look: the quiet stretch starts at its tick, without a second poll by
    receive_idle_until_us; a run that handled a datagram leaves the next look to it."""
    from fc.mavlink.endpoint import FREE_RUNNING_RECEIVE_QUIET_US  # noqa: PLC0415

    fc, g, ep, polls = _endpoint_counting_polls()
    try:
        fc.tick()
        ep.task_receive()
        assert polls == [fc.time_us]
        assert ep.receive_idle_until_us() == _grid(fc.time_us) == FREE_RUNNING_RECEIVE_QUIET_US
        assert polls == [fc.time_us]  # no second look
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        time.sleep(0.05)
        fc.tick()
        assert ep.receive_idle_until_us() == FREE_RUNNING_RECEIVE_QUIET_US  # (its stretch)
        ep.task_receive()  # the row runs (its stretch was cut short): reads the datagram
        assert fc.gcs_heartbeats == [(255, 190)]
        n = len(polls)
        for _ in range(10):  # a look of its own after a datagram, "now" until it is done
            if ep.receive_idle_until_us() > fc.time_us:
                break
            ep.task_receive()
        assert len(polls) > n
        assert ep.receive_idle_until_us() == _grid(fc.time_us)
    finally:
        ep.close()
        g.close()


def test_free_running_receive_runs_inside_the_quiet_stretch_do_not_poll():
    """Free-running (a lockstep loop's Python ticks), the receive runs inside the quiet
    stretch an idle look started are no-ops, as the compiled segments' runs are: no poll;
    a datagram that came meanwhile is read by the first run after the stretch."""
    from fc.mavlink.endpoint import FREE_RUNNING_RECEIVE_QUIET_US  # noqa: PLC0415

    fc, g, ep, polls = _endpoint_counting_polls()
    ep.free_running(True)
    try:
        fc.tick()
        ep.task_receive()
        start = fc.time_us
        assert polls == [start]
        g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        time.sleep(0.05)  # in the socket now
        end = _grid(start)  # (the first look at 1 ms: a 19 ms stretch)
        assert end == FREE_RUNNING_RECEIVE_QUIET_US
        while fc.time_us + 1000 < end:
            fc.tick()
            ep.task_receive()
        assert polls == [start] and fc.gcs_heartbeats == []
        fc.tick()  # the stretch is over
        for _ in range(10):  # (a loaded machine's CPU budget may carry the datagram over)
            ep.task_receive()
            if fc.gcs_heartbeats:
                break
        assert polls[1] == end
        assert fc.gcs_heartbeats == [(255, 190)]
    finally:
        ep.free_running(False)
        ep.close()
        g.close()
