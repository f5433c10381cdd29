"""Mission protocol: upload/download round trips, failures that keep the old mission, items
validated with the right MAV_MISSION_RESULT; fence and rally in tests/mavlink/test_fence.py."""

from __future__ import annotations

import math
import struct
import time
from dataclasses import astuple

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mission import MAX_ITEMS, MissionItem

from .conftest import close_vehicle, make_vehicle
from .gcs import Gcs

M = mavlink
NAN = math.nan


def waypoints(n: int, start_seq: int = 0) -> list[MissionItem]:
    """MAVSDK-style plan: NAV_WAYPOINT (frame 6, yaw NaN) + DO_CHANGE_SPEED items."""
    items = []
    for i in range(n):
        seq = start_seq + i
        if i % 4 == 3:
            items.append(MissionItem(seq, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED,
                                     0, 1, 1.0, 4.0 + i % 7, -1.0, 0.0, 0, 0, NAN))
        else:
            items.append(MissionItem(seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                     M.MAV_CMD_NAV_WAYPOINT, 1 if seq == 0 else 0, 1,
                                     float(i % 3), 1.5, 0.0, NAN, 473_977_420 + 37 * i,
                                     85_455_940 - 11 * i, 10.0 + 0.25 * i))
    return items


def item_msg(g: Gcs, it: MissionItem, seq: int | None = None):
    return g.mav.mission_item_int_encode(1, 1, it.seq if seq is None else seq, it.frame,
                                         it.command, it.current, it.autocontinue, it.param1,
                                         it.param2, it.param3, it.param4, it.x, it.y, it.z, 0)


def upload(g: Gcs, items: list[MissionItem], timeout: float = 5.0):
    """Answer the vehicle's requests until its MISSION_ACK (a MAVSDK-like uploader).
    Returns the ACK and the seqs requested, in order."""
    g.send(g.mav.mission_count_encode(1, 1, len(items), 0))
    end = time.monotonic() + timeout
    requests: list[int] = []
    while time.monotonic() < end:
        m = g.recv_match(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), timeout=1)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m, requests
        requests.append(m.seq)
        assert (m.target_system, m.target_component) == (g.sysid, g.compid)
        g.send(item_msg(g, items[m.seq]))
    raise TimeoutError("no MISSION_ACK")


def assert_each_requested_once(requests: list[int], n: int) -> None:
    """Every item asked for in order, and asked again only as a retry: the vehicle re-asks
    the item it waits for after its retry timeout (fc/mavlink/mission.py, 50 ms at least
    in wall time), which a stall of this loaded 2-core machine can exceed now and then. A
    repeat is therefore allowed only of the item asked for last, and rarely (at most
    2 + n/50); a vehicle re-asking every item, or asking out of order, fails."""
    firsts = list(dict.fromkeys(requests))
    assert firsts == list(range(n))
    repeats = [i for i in range(1, len(requests)) if requests[i] == requests[i - 1]]
    assert len(requests) - n == len(repeats) <= 2 + n // 50, requests


def download(g: Gcs, pipeline: int = 1) -> list:
    """MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for every seq (``pipeline`` ahead)."""
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    count = g.recv_match("MISSION_COUNT").count
    got: dict[int, object] = {}
    next_req = 0
    while len(got) < count:
        while next_req < count and next_req < len(got) + pipeline:
            g.send(g.mav.mission_request_int_encode(1, 1, next_req, 0))
            next_req += 1
        m = g.recv_match("MISSION_ITEM_INT", timeout=1)
        assert m is not None, f"no item after {len(got)}"
        got[m.seq] = m
    return [got[i] for i in range(count)]


def same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def stored(fc) -> list[tuple]:
    """The vehicle's mission as comparable tuples (NaN replaced by a marker)."""
    return [tuple("NaN" if isinstance(v, float) and math.isnan(v) else v
                  for v in astuple(it)) for it in fc.mission.items]


def plain(items: list[MissionItem]) -> list[tuple]:
    return [tuple("NaN" if isinstance(v, float) and math.isnan(v) else v
                  for v in astuple(it)) for it in items]


def assert_items_equal(msgs, items: list[MissionItem], current_seq: int = 0) -> None:
    assert len(msgs) == len(items)
    for m, it in zip(msgs, items, strict=True):
        assert (m.seq, m.frame, m.command, m.autocontinue, m.x, m.y) == \
            (it.seq, it.frame, it.command, it.autocontinue, it.x, it.y)
        for a, b in ((m.param1, it.param1), (m.param2, it.param2), (m.param3, it.param3),
                     (m.param4, it.param4), (m.z, it.z)):
            assert same_float(a, b), (m.seq, a, b)
        assert m.current == (1 if it.seq == current_seq else 0)


def test_1000_items_round_trip_field_by_field():
    v = make_vehicle(speed=None)  # lockstep, free-running: the loop is not the bottleneck
    try:
        items = waypoints(1000)
        t0 = time.perf_counter()
        ack, requests = upload(v.gcs, items)
        upload_s = time.perf_counter() - t0
        assert ack.type == M.MAV_MISSION_ACCEPTED
        assert_each_requested_once(requests, 1000)
        assert stored(v.fc) == plain(items)  # stored verbatim, NaN included
        t0 = time.perf_counter()
        msgs = download(v.gcs, pipeline=5)
        download_s = time.perf_counter() - t0
        assert_items_equal(msgs, items)
        # speed is a benchmark figure (docs/BENCHMARKS.md, 500-item upload), not asserted
        print(f"\n  1000 items: upload {upload_s:.3f} s, download {download_s:.3f} s")
    finally:
        close_vehicle(v)


def test_upload_at_real_time_pace(vehicle):
    """At 1x (one receive per 1 ms tick) every item is requested once, bar a rare retry
    after a stall: each request is answered before the vehicle would ask again (its upload
    time is a benchmark figure)."""
    items = waypoints(200)
    ack, requests = upload(vehicle.gcs, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert_each_requested_once(requests, 200)
    assert stored(vehicle.fc) == plain(items)


def test_legacy_mission_item_and_mission_request(vehicle):
    """MISSION_ITEM (float lat/lon) is converted; the client is then asked the legacy way
    and a MISSION_REQUEST download gives floats back."""
    g = vehicle.gcs
    g.send(g.mav.mission_count_encode(1, 1, 3, 0))
    assert g.recv_match("MISSION_REQUEST_INT").seq == 0
    g.send(g.mav.mission_item_encode(1, 1, 0, M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 1, 1,
                                     0, 2, 0, NAN, 47.3977421, 8.5455942, 500.0))
    assert g.recv_match("MISSION_REQUEST").seq == 1  # legacy from now on
    g.send(g.mav.mission_item_encode(1, 1, 1, M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT,
                                     0, 1, 0, 2, 0, NAN, 12.5, -3.25, -10.0))
    assert g.recv_match("MISSION_REQUEST").seq == 2
    g.send(g.mav.mission_item_encode(1, 1, 2, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, 0, 1,
                                     0, 3, 0, 0, NAN, NAN, NAN))
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    items = vehicle.fc.mission.items
    f32 = lambda v: struct.unpack("<f", struct.pack("<f", v))[0]  # noqa: E731
    # float32 on the wire (why MISSION_ITEM_INT exists): ~0.4 m of latitude resolution
    assert (items[0].x, items[0].y) == (round(f32(47.3977421) * 1e7), round(f32(8.5455942) * 1e7))
    assert (items[1].x, items[1].y) == (125000, -32500)  # local: m * 1e4
    assert (items[2].x, items[2].y) == (0, 0)
    g.send(g.mav.mission_request_encode(1, 1, 0, 0))
    m = g.recv_match("MISSION_ITEM")
    assert (m.x, m.y) == (pytest.approx(47.3977421, abs=1e-5), pytest.approx(8.5455942,
                                                                             abs=1e-5))
    assert math.isnan(m.param4) and m.z == 500.0


def test_pipelined_stateless_download_without_final_ack(vehicle):
    """MAVProxy: 5 requests ahead, repeats, out of order, never a final ACK."""
    g = vehicle.gcs
    items = waypoints(12)
    assert upload(g, items)[0].type == M.MAV_MISSION_ACCEPTED
    vehicle.loop.call(lambda: vehicle.fc.mission.set_current(4))
    for seq in (7, 2, 2, 11, 0, 4):
        g.send(g.mav.mission_request_int_encode(1, 1, seq, 0))
        m = g.recv_match("MISSION_ITEM_INT")
        assert m.seq == seq and m.current == (1 if seq == 4 else 0)
        assert (m.target_system, m.target_component) == (255, 190)
    assert_items_equal(download(g, pipeline=5), items, current_seq=4)
    g.send(g.mav.mission_request_int_encode(1, 1, 12, 0))  # beyond the end
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_INVALID_SEQUENCE
    # no ACK was ever sent for those downloads: a new upload still works
    assert upload(g, waypoints(3))[0].type == M.MAV_MISSION_ACCEPTED


def test_abandoned_upload_keeps_old_mission(vehicle_manual_clock):
    v = vehicle_manual_clock
    g = v.gcs
    old = waypoints(5)
    assert upload(g, old)[0].type == M.MAV_MISSION_ACCEPTED
    new = waypoints(10)
    g.send(g.mav.mission_count_encode(1, 1, 10, 0))
    for seq in range(3):
        assert g.recv_match("MISSION_REQUEST_INT").seq == seq
        g.send(item_msg(g, new[seq]))
    assert g.recv_match("MISSION_REQUEST_INT").seq == 3
    assert g.recv_match("MISSION_REQUEST_INT", timeout=0.3) is None  # no wall time passed
    for _ in range(5):  # 0.6 s of silence each: the same seq is asked again
        v.clock.advance(0.6)
        assert g.recv_match("MISSION_REQUEST_INT").seq == 3
    v.clock.advance(0.6)
    ack = g.recv_match("MISSION_ACK")
    assert ack.type == M.MAV_MISSION_ERROR
    assert "abandoned" in g.recv_match("STATUSTEXT").text
    assert stored(v.fc) == plain(old)
    v.clock.advance(5)
    assert g.recv_match("MISSION_REQUEST_INT", timeout=0.3) is None  # really given up


def test_duplicates_ignored_out_of_sequence_rerequested(vehicle_manual_clock):
    v = vehicle_manual_clock
    g = v.gcs
    items = waypoints(4)
    g.send(g.mav.mission_count_encode(1, 1, 4, 0))
    assert g.recv_match("MISSION_REQUEST_INT").seq == 0
    g.send(item_msg(g, items[0]))
    assert g.recv_match("MISSION_REQUEST_INT").seq == 1
    for _ in range(5):
        g.send(item_msg(g, items[0]))  # duplicates: no request storm
    assert g.recv_match("MISSION_REQUEST_INT", timeout=0.3) is None
    g.send(item_msg(g, items[3]))  # ahead of the expected one
    assert g.recv_match("MISSION_REQUEST_INT").seq == 1
    for seq in (1, 2, 3):
        g.send(item_msg(g, items[seq]))
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert stored(v.fc) == plain(items)
    g.send(item_msg(g, items[3]))  # our ACK "lost": the last item again gets it again
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED


def test_new_count_restarts_upload(vehicle):
    g = vehicle.gcs
    g.send(g.mav.mission_count_encode(1, 1, 5, 0))
    assert g.recv_match("MISSION_REQUEST_INT").seq == 0
    g.send(item_msg(g, waypoints(5)[0]))
    assert g.recv_match("MISSION_REQUEST_INT").seq == 1
    items = waypoints(2)
    ack, _ = upload(g, items)  # a new COUNT: starts again at seq 0
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert stored(vehicle.fc) == plain(items)


def test_second_client_cannot_hijack_an_upload(vehicle):
    g = vehicle.gcs
    other = Gcs(245, 190, vehicle=vehicle.ep.local_addresses[0])
    try:
        g.send(g.mav.mission_count_encode(1, 1, 2, 0))
        assert g.recv_match("MISSION_REQUEST_INT").seq == 0
        other.send(other.mav.mission_count_encode(1, 1, 3, 0))
        ack = other.recv_match("MISSION_ACK")
        assert ack.type == M.MAV_MISSION_ERROR and ack.target_system == 245
        other.send(item_msg(other, waypoints(1)[0]))  # its items are ignored
        items = waypoints(2)
        for seq in (0, 1):
            g.send(item_msg(g, items[seq]))
        assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
        assert stored(vehicle.fc) == plain(items)
    finally:
        other.close()


def _bad(it: MissionItem, **changes) -> MissionItem:
    return MissionItem(**{**it.__dict__, **changes})


WP = waypoints(1)[0]


@pytest.mark.parametrize("item, result", [
    (_bad(WP, frame=M.MAV_FRAME_LOCAL_ENU), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (_bad(WP, frame=M.MAV_FRAME_GLOBAL_TERRAIN_ALT), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (_bad(WP, frame=M.MAV_FRAME_MISSION), M.MAV_MISSION_UNSUPPORTED_FRAME),
    (_bad(WP, command=M.MAV_CMD_NAV_LOITER_TURNS), M.MAV_MISSION_UNSUPPORTED),
    (_bad(WP, command=31000), M.MAV_MISSION_UNSUPPORTED),
    (_bad(WP, x=910_000_000), M.MAV_MISSION_INVALID_PARAM5_X),
    (_bad(WP, y=-1_800_000_001), M.MAV_MISSION_INVALID_PARAM6_Y),
    (_bad(WP, z=NAN), M.MAV_MISSION_INVALID_PARAM7),
    (_bad(WP, z=math.inf), M.MAV_MISSION_INVALID_PARAM7),
    (_bad(WP, param1=-1.0), M.MAV_MISSION_INVALID_PARAM1),
    (_bad(WP, param2=math.inf), M.MAV_MISSION_INVALID_PARAM2),
    (_bad(WP, param4=-math.inf), M.MAV_MISSION_INVALID_PARAM4),
    (_bad(WP, command=M.MAV_CMD_NAV_LOITER_TIME, param1=NAN), M.MAV_MISSION_INVALID_PARAM1),
    (MissionItem(0, 2, M.MAV_CMD_DO_JUMP, 0, 1, 5.0, 1.0), M.MAV_MISSION_INVALID_PARAM1),
    (MissionItem(0, 2, M.MAV_CMD_DO_JUMP, 0, 1, 0.0, NAN), M.MAV_MISSION_INVALID_PARAM2),
    (MissionItem(0, 2, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, NAN), M.MAV_MISSION_INVALID_PARAM2),
], ids=lambda x: "" if isinstance(x, MissionItem) else M.enums["MAV_MISSION_RESULT"][x].name)
def test_invalid_item_refused_old_mission_kept(vehicle, item, result):
    g = vehicle.gcs
    old = waypoints(2)
    assert upload(g, old)[0].type == M.MAV_MISSION_ACCEPTED
    ack, _ = upload(g, [waypoints(1)[0], _bad(item, seq=1)])
    assert ack.type == result
    assert stored(vehicle.fc) == plain(old)


def test_accepted_item_kinds(vehicle):
    """RTL and LAND need no altitude; camera/gimbal items are kept verbatim (ignored by
    execution); NaN params where a default exists."""
    items = [MissionItem(0, 3, M.MAV_CMD_NAV_TAKEOFF, 1, 1, NAN, NAN, NAN, NAN, 0, 0, 5.0),
             MissionItem(1, 6, M.MAV_CMD_NAV_LOITER_UNLIM, 0, 1, 0, 0, 0, NAN, 1, 2, 5.0),
             MissionItem(2, 5, M.MAV_CMD_NAV_LOITER_TIME, 0, 1, 3.0, 0, 0, NAN, 1, 2, 500.0),
             MissionItem(3, 2, M.MAV_CMD_IMAGE_START_CAPTURE, 0, 1, 0, 1, 0, NAN, 0, 0, NAN),
             MissionItem(4, 2, M.MAV_CMD_DO_JUMP, 0, 1, 1.0, -1.0, 0, 0, 0, 0, 0.0),
             MissionItem(5, 1, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, NAN, 50000, -20000, -5.0),
             MissionItem(6, 2, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 0, 0, 0, 0, 0, 0, NAN),
             MissionItem(7, 3, M.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, NAN, 0, 0, NAN)]
    ack, _ = upload(vehicle.gcs, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert_items_equal(download(vehicle.gcs), items)


def test_too_many_items_no_space(vehicle):
    g = vehicle.gcs
    g.send(g.mav.mission_count_encode(1, 1, MAX_ITEMS + 1, 0))
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
    assert MAX_ITEMS >= 1000


def test_an_unknown_mission_type_is_refused(vehicle):
    g = vehicle.gcs
    g.send(g.mav.mission_request_list_encode(1, 1, 7))
    count = g.recv_match("MISSION_COUNT")
    assert (count.count, count.mission_type) == (0, 7)
    g.send(g.mav.mission_count_encode(1, 1, 4, 7))
    ack = g.recv_match("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_UNSUPPORTED, 7)


def test_clear_all_and_empty_upload(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    assert upload(g, waypoints(3))[0].type == M.MAV_MISSION_ACCEPTED
    g.send(g.mav.mission_clear_all_encode(1, 1, 0))
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert fc.mission.items == ()
    assert upload(g, waypoints(3))[0].type == M.MAV_MISSION_ACCEPTED
    g.send(g.mav.mission_count_encode(1, 1, 0, 0))  # PX4: an empty upload clears
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert fc.mission.items == ()
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    assert g.recv_match("MISSION_COUNT").count == 0


def test_set_current_reports_mission_current_at_once(vehicle):
    """MAVSDK sends MISSION_SET_CURRENT and waits for MISSION_CURRENT with that seq."""
    g = vehicle.gcs
    assert upload(g, waypoints(6))[0].type == M.MAV_MISSION_ACCEPTED
    mc = g.recv_match("MISSION_CURRENT", lambda m: m.total == 6, timeout=1.5)
    assert (mc.seq, mc.mission_state) == (0, 2)  # not started
    # the 1 Hz stream off: a MISSION_CURRENT that comes now is the one sent on the change
    g.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_MISSION_CURRENT, -1)
    assert g.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
    g.drain()
    g.send(g.mav.mission_set_current_encode(1, 1, 4))
    mc = g.recv_match("MISSION_CURRENT", lambda m: m.seq == 4, timeout=2.0)
    assert mc is not None
    assert vehicle.fc.calls[-1] == ("set_mission_current", 4)
    g.send(g.mav.mission_set_current_encode(1, 1, 40))  # no such item
    assert "40" in g.recv_match("STATUSTEXT").text
    assert g.recv_match("MISSION_CURRENT", timeout=0.3).seq == 4
