"""Transport and robustness: junk is dropped without side effects, the next valid command
is answered; several clients; outputs without listeners; busy ports refused."""

from __future__ import annotations

import math
import random
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from fc.mavlink.codec import frame

from .fake_fc import FakeFC
from .gcs import Gcs

M = mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def arm_frame(g: Gcs, v1: bool = False) -> bytes:
    msg = g.mav.command_long_encode(1, 1, ARM, 0, 1, *[math.nan] * 6)
    data = msg.pack(g.mav, force_mavlink1=v1)
    g.mav.seq = (g.mav.seq + 1) % 256
    return data


def junk_datagrams(g: Gcs) -> list[bytes]:
    rnd = random.Random(3)
    good = arm_frame(g)
    bad_crc = bytearray(good)
    bad_crc[-2] ^= 0x55
    v1_bad = bytearray(arm_frame(g, v1=True))
    v1_bad[-1] ^= 0x01
    return [
        b"",
        b"\x00" * 300,
        bytes(rnd.randrange(256) for _ in range(500)),
        b"\xfd" * 64,  # magic bytes only
        b"\xfe\xff" + bytes(20),  # v1 header announcing 255 bytes, truncated
        good[:15],  # truncated MAVLink 2 frame
        bytes(bad_crc),
        bytes(v1_bad),
        frame(0x0BEEF, 0, b"\x01\x02\x03", 0, 255, 190),  # unknown message id
        b"\xfd" + bytes(9) + bytes(2),  # header of an empty payload, nonsense id
        bytes(70_000 % 65_000),  # oversized (5 kB)
        good[:-1],  # last CRC byte missing
    ]


def test_junk_then_valid_command_answered(vehicle):
    g, fc, ep = vehicle.gcs, vehicle.fc, vehicle.ep
    for data in junk_datagrams(g):
        g.send_raw(data)
    assert g.recv_match("COMMAND_ACK", timeout=0.4) is None  # nothing executed
    assert fc.calls == []
    g.send_raw(arm_frame(g))
    assert g.ack(ARM).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls == [("arm", True, False)]
    s = ep.stats
    assert s.rx_bad >= 8 and s.rx_unknown >= 1 and s.rx_oversized == 1
    assert s.handler_errors == 0


def test_broken_frame_does_not_swallow_next_datagram(vehicle):
    """A frame cut in two datagrams is not reassembled (UDP keeps frame boundaries), and
    its first half must not corrupt the valid frame that follows in the next datagram."""
    g = vehicle.gcs
    data = arm_frame(g)
    g.send_raw(data[:20])
    g.send_raw(arm_frame(g))
    assert g.ack(ARM).result == M.MAV_RESULT_ACCEPTED
    assert g.recv_match("COMMAND_ACK", timeout=0.3) is None  # one ACK: no reassembly
    assert vehicle.fc.calls == [("arm", True, False)]


def test_mavlink1_command_answered_and_garbage_around_a_frame(vehicle):
    g = vehicle.gcs
    g.send_raw(arm_frame(g, v1=True))
    assert g.ack(ARM).result == M.MAV_RESULT_ACCEPTED
    g.command_long(ARM, 0, *[math.nan] * 6)  # disarm, then the same wrapped in junk
    assert g.ack(ARM) is not None
    disarm = g.mav.command_long_encode(1, 1, ARM, 0, 0, 21196, *[math.nan] * 5).pack(g.mav)
    g.send_raw(b"\xfe\x09junk" + disarm + b"\xfd\x05")
    assert g.ack(ARM).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.fc.calls[-1] == ("arm", False, True)


def test_own_echo_ignored(vehicle):
    """A forwarding ground station echoing our own frames (sysid 1, compid 1) is ignored."""
    g = vehicle.gcs
    echo = mavlink.MAVLink(None, 1, 1)
    g.send_raw(echo.command_long_encode(1, 1, ARM, 0, 1, *[0.0] * 6).pack(echo))
    assert g.recv_match("COMMAND_ACK", timeout=0.3) is None
    assert vehicle.ep.stats.rx_ignored >= 1


def test_gcs_heartbeat_reaches_the_vehicle(vehicle):
    g = vehicle.gcs
    g.send(g.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    other_vehicle = mavlink.MAVLink(None, 2, 1)
    g.send_raw(other_vehicle.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0,
                                              0).pack(other_vehicle))
    g.command_long(M.MAV_CMD_REQUEST_MESSAGE, 0)  # a round trip: both were handled by now
    g.ack(M.MAV_CMD_REQUEST_MESSAGE)
    assert vehicle.fc.gcs_heartbeats == [(255, 190)]


def test_ping_and_timesync_answered(vehicle):
    g = vehicle.gcs
    g.send(g.mav.ping_encode(123456, 7, 0, 0))
    pong = g.recv_match("PING")
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == \
        (123456, 7, 255, 190)
    g.send(g.mav.timesync_encode(0, 987654321))
    ts = g.recv_match("TIMESYNC")
    assert ts.ts1 == 987654321 and 0 < ts.tc1 <= vehicle.fc.time_us * 1000


def test_client_that_talks_first_to_a_bound_port():
    """PX4 SITL style: the vehicle listens on a fixed port; a client that sends there is
    remembered and streamed to, alongside the configured output."""
    fc = FakeFC()
    port = _free_port()
    out = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", out.port)], bind_ports=[port])
    client = Gcs(245, 190, vehicle=("127.0.0.1", port))
    try:
        assert ep.local_addresses == [("127.0.0.1", port)]
        client.send(client.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0,
                                                0, 0))
        for _ in range(30):
            fc.tick()
            ep.task_receive()
            ep.task_telemetry()
        ep.task_heartbeat()
        for g in (out, client):
            hb = g.recv_match("HEARTBEAT", timeout=1)
            assert hb is not None and hb.get_srcSystem() == 1
        client.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148)
        for _ in range(100):
            fc.tick()
            ep.task_receive()
            ep.task_telemetry()
        # each destination has its own sequence numbers: no false gaps for either
        for g in (out, client):
            seqs = [m.get_seq() for m in g.collect(0.2)]
            assert len(seqs) > 10
            assert seqs == [(seqs[0] + i) % 256 for i in range(len(seqs))]
    finally:
        ep.close()
        out.close()
        client.close()


def test_output_without_listener_is_harmless():
    """ECONNREFUSED from an absent ground station is ignored, the other output still works."""
    fc = FakeFC()
    dead = _free_port()
    live = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", dead), ("127.0.0.1", live.port)])
    try:
        for _ in range(300):
            fc.tick()
            ep.task_receive()
            ep.task_telemetry()
            if fc.time_us % 100_000 == 0:
                ep.task_heartbeat()
        # the ICMP port-unreachable comes back as ECONNREFUSED on the next sendto/recvfrom
        # of that socket; both are swallowed
        assert ep.stats.handler_errors == 0
        assert live.recv_match("HEARTBEAT", timeout=1) is not None
        assert len(live.collect(0.2, "ATTITUDE")) >= 10
    finally:
        ep.close()
        live.close()


def test_busy_bind_port_is_refused():
    holder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    holder.bind(("127.0.0.1", 0))
    try:
        with pytest.raises(OSError):
            MavlinkEndpoint(FakeFC(), outputs=[("127.0.0.1", 9)],
                            bind_ports=[holder.getsockname()[1]])
    finally:
        holder.close()


def test_signing_key_is_checked():
    """Signing is implemented (tests/hardening/test_signing.py); a bad key is refused."""
    for bad in (b"k" * 31, bytes(32)):  # wrong length; all zero means "signing off"
        with pytest.raises(ValueError):
            MavlinkEndpoint(FakeFC(), outputs=[("127.0.0.1", 9)], signing_key=bad)
    with MavlinkEndpoint(FakeFC(), outputs=[("127.0.0.1", 9)], signing_key=b"k" * 32) as ep:
        assert ep.signing is not None


def test_flood_is_bounded_per_tick(vehicle):
    """1000 datagrams at once: handled over several ticks, none lost, loop keeps ticking."""
    g = vehicle.gcs
    for _ in range(1000):
        g.send(g.mav.ping_encode(1, 2, 2, 1))  # pings addressed elsewhere: ignored
    g.command_long(ARM, 1, *[math.nan] * 6)
    assert g.ack(ARM, timeout=5).result == M.MAV_RESULT_ACCEPTED  # liveness, not speed
    assert vehicle.ep.stats.rx_msgs >= 1000


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _datagrams(sock: socket.socket) -> list[bytes]:
    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recvfrom(65536)[0])
    except BlockingIOError:
        return out
    finally:
        sock.setblocking(True)


def _run_held_or_not(hold: bool) -> tuple[list, list[bytes], int]:
    fc = FakeFC()
    out = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", out.port)])
    # the hold's wall clock advances 0.1 ms per reading, as if each tick took 0.1 ms:
    # however loaded the machine, the ticks are "well under HOLD_NS" apart
    fake_ns = iter(range(0, 10**12, 100_000))
    ep.transport.monotonic_ns = lambda: next(fake_ns)
    try:
        ep.free_running(hold)
        for _ in range(200):
            fc.tick()
            ep.task_receive()
            ep.task_telemetry()
        ep.free_running(False)
        time.sleep(0.05)
        datagrams = _datagrams(out.sock)
        frames = [(m.get_type(), m.get_seq(), m.get_payload())
                  for d in datagrams for m in out.mav.parse_buffer(d) or []]
        return frames, datagrams, ep.stats.tx_msgs
    finally:
        ep.close()
        out.close()


def test_holding_across_ticks_sends_the_same_frames_in_fewer_datagrams():
    """A free-running loop lets telemetry fill datagrams across ticks
    (free_running): the client gets exactly the frames of the unheld run, byte for
    byte and in order, in fewer datagrams, and nothing stays held once holding is off."""
    frames, datagrams, sent = _run_held_or_not(False)
    held_frames, held_datagrams, held_sent = _run_held_or_not(True)
    assert sent == len(frames) == held_sent == len(held_frames) > 20
    assert held_frames == frames
    seqs = [seq for _, seq, _ in held_frames]
    assert seqs == [(seqs[0] + i) % 256 for i in range(len(seqs))]
    assert all(len(d) <= 1200 for d in held_datagrams)
    # ticks 0.1 ms apart (the fake clock), well under HOLD_NS: most batches were held
    assert len(held_datagrams) < len(datagrams) / 2


def test_held_frames_go_out_on_an_idle_tick_once_the_hold_time_passed():
    """Free-running with every stream off: a STATUSTEXT held to fill a datagram goes out
    on an idle tick (the 20 ms mission check's) once HOLD_NS of wall time passed, not at
    the next batch (which could be a second of simulated time away)."""
    from fc.mavlink.endpoint import MISSION_CHECK_US  # noqa: PLC0415

    fc = FakeFC()
    g = Gcs()
    ep = MavlinkEndpoint(fc, outputs=[("127.0.0.1", g.port)])
    try:
        ep.streams.interval_us[:] = [0] * len(ep.streams.interval_us)
        ep.streams.next_due_us = -1
        fc.params.set("FC_TIMING_RPT", 0.0)
        ep.free_running(True)
        for text in ("first", "second"):  # the first goes at once, the second is held
            fc.statustext(6, text)
            fc.tick()
            ep.task_telemetry()
        assert ep.transport.pending
        time.sleep(2 * ep.transport.HOLD_NS / 1e9)
        # idle ticks, nothing due, no event: a mission check among them
        for _ in range(MISSION_CHECK_US // 1000 + 1):
            fc.tick()
            ep.task_telemetry()
        assert not ep.transport.pending
        texts = [m.text for m in g.collect(0.3, "STATUSTEXT")]
        assert texts == ["first", "second"]
    finally:
        ep.close()
        g.close()


def test_free_running_lockstep_reads_the_sockets_every_fifth_tick_and_still_answers(tmp_path):
    """Free-running, the receive task runs once every FREE_RUNNING_RECEIVE_EVERY ticks
    (ticks come every ~10 µs of wall time: no poll syscall per tick): exactly 200 runs in
    1000 ticks, a command waiting in the socket is answered, and the task is back at the
    base rate once the loop returns."""
    from fc.clock import LockstepClock  # noqa: PLC0415
    from fc.emulator import Emulator  # noqa: PLC0415
    from fc.tasks import FREE_RUNNING_RECEIVE_EVERY  # noqa: PLC0415

    g = Gcs()
    emu = Emulator(data_dir=tmp_path, outputs=[("127.0.0.1", g.port)], bind_ports=[0],
                   log=False)
    try:
        clock = LockstepClock(1000)
        sched, task = emu.sim.scheduler, emu.sim.scheduler.task("receive")
        emu.run(clock, 0.1)
        assert sched.rate_hz("receive") == 1000
        g.vehicle = emu.link.local_addresses[0]
        g.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        time.sleep(0.01)  # the datagram is in the socket before the first tick
        runs = task.runs
        emu.run(clock, 1.0)
        assert task.runs - runs == 1000 // FREE_RUNNING_RECEIVE_EVERY == 200
        assert sched.rate_hz("receive") == 1000 and not sched.free_running
        assert task.interval_ticks == 1
        assert emu.link.stats.rx_msgs == 1
        assert g.ack(M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
    finally:
        emu.close()
        g.close()
