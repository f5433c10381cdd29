"""Geofence and rally over the mission protocol (mission_type 1, 2), pymavlink over UDP:
round trips, validation with the right MAV_MISSION_RESULT, nothing partial kept, clears."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.fence import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_CIRCLE_INCLUSION,
    FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION,
    RALLY_POINT,
)
from fc.mavlink.dialect import ArduCopter, Px4
from fc.mission import MissionItem

from .gcs import Gcs

M = mavlink
FENCE, RALLY = M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY
GLOBAL_INT = M.MAV_FRAME_GLOBAL_INT
LAT0, LON0 = 473_977_420, 85_455_940


def vertex(seq, cmd, n, dlat, dlon, mission_type=FENCE):
    return MissionItem(seq, GLOBAL_INT, cmd, 0, 1, float(n), 0.0, 0.0, 0.0,
                       LAT0 + dlat, LON0 + dlon, 0.0, mission_type)


def square(start, cmd, half=1000):
    """A 4-vertex polygon about home, ``half`` x 1e-7 deg each side (~11 m per 1000)."""
    corners = [(-half, -half), (half, -half), (half, half), (-half, half)]
    return [vertex(start + i, cmd, 4, a, b) for i, (a, b) in enumerate(corners)]


def plan():
    items = square(0, FENCE_POLYGON_INCLUSION, 3000)
    items += square(4, FENCE_POLYGON_EXCLUSION, 500)
    items.append(vertex(8, FENCE_CIRCLE_EXCLUSION, 20.0, 2000, 2000))
    items.append(vertex(9, FENCE_CIRCLE_INCLUSION, 300.0, 0, 0))
    return items


def rally_points():
    return [MissionItem(i, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, RALLY_POINT, 0, 1, 0.0, 0.0,
                        0.0, 0.0, LAT0 + 900 * i, LON0 - 400 * i, 15.0, RALLY)
            for i in range(1, 4)]


def upload(g: Gcs, items, mission_type: int, timeout: float = 5.0):
    g.send(g.mav.mission_count_encode(1, 1, len(items), mission_type))
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = g.recv_match(("MISSION_REQUEST_INT", "MISSION_ACK"), timeout=1)
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return m
        assert m.mission_type == mission_type
        it = items[m.seq]
        g.send(g.mav.mission_item_int_encode(1, 1, m.seq, it.frame, it.command, 0, 1,
                                             it.param1, it.param2, it.param3, it.param4,
                                             it.x, it.y, it.z, mission_type))
    raise TimeoutError("no MISSION_ACK")


def download(g: Gcs, mission_type: int) -> list:
    g.send(g.mav.mission_request_list_encode(1, 1, mission_type))
    count = g.recv_match("MISSION_COUNT", lambda m: m.mission_type == mission_type)
    got = []
    for seq in range(count.count):
        g.send(g.mav.mission_request_int_encode(1, 1, seq, mission_type))
        got.append(g.recv_match("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s))
    return got


def fields(items):
    return [(it.command, it.frame, it.param1, it.x, it.y, it.z) for it in items]


def test_autopilot_version_claims_fence_and_rally():
    for dialect in (Px4, ArduCopter):
        assert dialect.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        assert dialect.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY


def test_fence_and_rally_round_trip_into_their_own_stores(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    ack = upload(g, plan(), FENCE)
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, FENCE)
    ack = upload(g, rally_points(), RALLY)
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, RALLY)
    assert fc.mission.items == ()  # the mission is not touched
    assert fields(fc.fence.items) == fields(plan())
    assert fields(fc.rally.items) == fields(rally_points())
    back = download(g, FENCE)
    assert [(m.command, m.frame, m.param1, m.x, m.y, m.mission_type) for m in back] == \
        [(it.command, it.frame, it.param1, it.x, it.y, FENCE) for it in plan()]
    assert [(m.x, m.y, m.z) for m in download(g, RALLY)] == \
        [(it.x, it.y, it.z) for it in rally_points()]


def bad(items, index, **change):
    out = list(items)
    out[index] = MissionItem(**{**out[index].__dict__, **change})
    return out


@pytest.mark.parametrize(("items", "result"), [
    (square(0, FENCE_POLYGON_INCLUSION)[:3] + [vertex(3, FENCE_CIRCLE_INCLUSION, 50, 0, 0)],
     M.MAV_MISSION_INVALID_PARAM1),  # a circle inside an unfinished polygon
    ([vertex(i, FENCE_POLYGON_INCLUSION, 2, i, i) for i in range(2)],
     M.MAV_MISSION_INVALID_PARAM1),  # fewer than 3 vertices
    (square(0, FENCE_POLYGON_INCLUSION)[:3], M.MAV_MISSION_INVALID_PARAM1),  # ends inside
    (bad(square(0, FENCE_POLYGON_INCLUSION), 2, param1=5.0), M.MAV_MISSION_INVALID_PARAM1),
    (bad(square(0, FENCE_POLYGON_INCLUSION), 1, x=950_000_000), M.MAV_MISSION_INVALID_PARAM5_X),
    (bad(square(0, FENCE_POLYGON_INCLUSION), 1, y=-1_900_000_000),
     M.MAV_MISSION_INVALID_PARAM6_Y),
    ([vertex(0, FENCE_CIRCLE_INCLUSION, float("nan"), 0, 0)], M.MAV_MISSION_INVALID_PARAM1),
    ([vertex(0, FENCE_CIRCLE_EXCLUSION, -3.0, 0, 0)], M.MAV_MISSION_INVALID_PARAM1),
    ([vertex(0, FENCE_POLYGON_INCLUSION, float("nan"), 0, 0)], M.MAV_MISSION_INVALID_PARAM1),
    ([vertex(0, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0)], M.MAV_MISSION_UNSUPPORTED),
    (bad([vertex(0, FENCE_CIRCLE_INCLUSION, 50, 0, 0)], 0, frame=M.MAV_FRAME_LOCAL_NED),
     M.MAV_MISSION_UNSUPPORTED_FRAME),
])
def test_bad_fence_refused_and_the_old_one_kept(vehicle, items, result):
    g, fc = vehicle.gcs, vehicle.fc
    assert upload(g, plan(), FENCE).type == M.MAV_MISSION_ACCEPTED
    ack = upload(g, items, FENCE)
    assert (ack.type, ack.mission_type) == (result, FENCE)
    assert fields(fc.fence.items) == fields(plan())


@pytest.mark.parametrize(("change", "result"), [
    ({"z": float("nan")}, M.MAV_MISSION_INVALID_PARAM7),
    ({"x": -910_000_000}, M.MAV_MISSION_INVALID_PARAM5_X),
    ({"command": M.MAV_CMD_NAV_WAYPOINT}, M.MAV_MISSION_UNSUPPORTED),
])
def test_bad_rally_point_refused_and_the_old_ones_kept(vehicle, change, result):
    g, fc = vehicle.gcs, vehicle.fc
    assert upload(g, rally_points(), RALLY).type == M.MAV_MISSION_ACCEPTED
    ack = upload(g, bad(rally_points(), 1, **change), RALLY)
    assert (ack.type, ack.mission_type) == (result, RALLY)
    assert fields(fc.rally.items) == fields(rally_points())


def test_clear_by_type_and_all(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    assert upload(g, plan(), FENCE).type == M.MAV_MISSION_ACCEPTED
    assert upload(g, rally_points(), RALLY).type == M.MAV_MISSION_ACCEPTED
    g.send(g.mav.mission_clear_all_encode(1, 1, RALLY))
    ack = g.recv_match("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, RALLY)
    assert fc.rally.items == () and len(fc.fence.items) == 10
    g.send(g.mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_ALL))
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert fc.fence.items == () and fc.rally.items == ()
    assert upload(g, plan(), FENCE).type == M.MAV_MISSION_ACCEPTED
    g.send(g.mav.mission_count_encode(1, 1, 0, FENCE))  # an empty upload clears too
    assert g.recv_match("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert fc.fence.items == ()


def test_an_item_of_another_type_ends_the_upload(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    items = square(0, FENCE_POLYGON_INCLUSION)
    g.send(g.mav.mission_count_encode(1, 1, 4, FENCE))
    req = g.recv_match("MISSION_REQUEST_INT")
    assert (req.seq, req.mission_type) == (0, FENCE)
    it = items[0]
    g.send(g.mav.mission_item_int_encode(1, 1, 0, it.frame, it.command, 0, 1, it.param1, 0, 0,
                                         0, it.x, it.y, 0.0, RALLY))
    ack = g.recv_match("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ERROR, FENCE)
    assert fc.fence.items == ()
