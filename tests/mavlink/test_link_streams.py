"""Streams per link: SET_MESSAGE_INTERVAL changes the rates of the client it came from
only (PX4's per-instance streams); intervals checked exactly in simulated time."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from .gcs import Gcs

M = mavlink
ATT, GPI = M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


def deltas_ms(msgs) -> set[int]:
    t = [m.time_boot_ms for m in msgs]
    return {b - a for a, b in zip(t, t[1:], strict=False)}


def set_interval(g: Gcs, msg_id: int, interval_us: float) -> int:
    g.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us, *[math.nan] * 5)
    return g.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL).result


def get_interval(g: Gcs, msg_id: int) -> int:
    g.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id, *[math.nan] * 6)
    assert g.ack(M.MAV_CMD_GET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    return g.recv_match("MESSAGE_INTERVAL", lambda m: m.message_id == msg_id).interval_us


def test_a_second_ground_station_keeps_its_rates(vehicle):
    a = vehicle.gcs  # the vehicle's output
    b = Gcs(245, 190, vehicle=vehicle.ep.local_addresses[0])  # a learned client (MAVSDK ids)
    try:
        b.send(b.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        assert b.recv_match("ATTITUDE", timeout=2.0) is not None  # b gets telemetry
        assert set_interval(a, ATT, 2000) == M.MAV_RESULT_ACCEPTED  # a: 500 Hz
        assert set_interval(b, GPI, -1) == M.MAV_RESULT_ACCEPTED  # b: no positions
        assert set_interval(b, ATT, 100_000) == M.MAV_RESULT_ACCEPTED  # b: 10 Hz
        assert (get_interval(a, ATT), get_interval(a, GPI)) == (2000, 100_000)
        assert (get_interval(b, ATT), get_interval(b, GPI)) == (100_000, -1)
        a.drain()
        b.drain()
        got_a = a.collect(0.8, ("ATTITUDE", "GLOBAL_POSITION_INT"))
        got_b = b.collect(0.8, ("ATTITUDE", "GLOBAL_POSITION_INT"))
        att_a = [m for m in got_a if m.get_type() == "ATTITUDE"]
        gpi_a = [m for m in got_a if m.get_type() == "GLOBAL_POSITION_INT"]
        assert deltas_ms(att_a) == {2} and len(att_a) > 200
        assert deltas_ms(gpi_a) == {100} and len(gpi_a) >= 5  # a's default, untouched
        assert [m for m in got_b if m.get_type() == "GLOBAL_POSITION_INT"] == []
        assert deltas_ms([m for m in got_b if m.get_type() == "ATTITUDE"]) == {100}
        # b back to the default: its own set, now equal to the defaults again
        assert set_interval(b, ATT, 0) == M.MAV_RESULT_ACCEPTED
        assert get_interval(b, ATT) == 20_000 and get_interval(a, ATT) == 2000
    finally:
        b.close()


def test_a_forgotten_client_loses_its_own_rates(vehicle_manual_clock):
    v = vehicle_manual_clock
    b = Gcs(245, 190, vehicle=v.ep.local_addresses[0])
    try:
        b.send(b.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        assert set_interval(b, GPI, -1) == M.MAV_RESULT_ACCEPTED
        assert len(v.ep.link_streams) == 1
        v.loop.call(lambda: v.clock.advance(v.ep.transport.peer_timeout_s + 1.0))
        v.loop.call(v.ep.transport.forget_silent)
        v.gcs.drain()
        assert len(v.gcs.collect(0.2, "ATTITUDE")) >= 2  # telemetry ticks ran since
        assert v.loop.call(lambda: len(v.ep.link_streams)) == 0
    finally:
        b.close()
