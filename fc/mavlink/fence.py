"""Validation of geofence and rally items (mission_type 1 and 2) as they arrive.

The transfer itself is the mission protocol's (fc/mavlink/mission.py): the same upload,
download and clear, one store per mission type, nothing kept of a refused upload. What is
refused, with which MAV_MISSION_RESULT (PX4's mavlink_mission.cpp and navigator/geofence.cpp
accept the same item set):

- a command other than the four fence areas and the return point (rally: other than
  MAV_CMD_NAV_RALLY_POINT):
  MAV_MISSION_UNSUPPORTED; a frame other than a global one: MAV_MISSION_UNSUPPORTED_FRAME;
- latitude / longitude out of range: INVALID_PARAM5_X / INVALID_PARAM6_Y;
- a polygon vertex count below 3 or not an integer, a vertex whose count differs from its
  polygon's first, a polygon the upload ends inside of: INVALID_PARAM1 (the vertex count);
- a circle radius not finite or not positive: INVALID_PARAM1;
- a rally altitude not finite: INVALID_PARAM7.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fc.fence import CIRCLES, FENCE_RETURN_POINT, POLYGONS, RALLY_POINT
from fc.mission import MissionItem

M = mavlink
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


def _position_result(item: MissionItem) -> int:
    if item.frame not in GLOBAL_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if not -900_000_000 <= item.x <= 900_000_000:
        return M.MAV_MISSION_INVALID_PARAM5_X
    if not -1_800_000_000 <= item.y <= 1_800_000_000:
        return M.MAV_MISSION_INVALID_PARAM6_Y
    return M.MAV_MISSION_ACCEPTED


def validate_fence_item(item: MissionItem, previous: list[MissionItem], count: int) -> int:
    """MAV_MISSION_RESULT for fence item ``item`` after ``previous`` of ``count`` items."""
    if item.command not in POLYGONS and item.command not in CIRCLES \
            and item.command != FENCE_RETURN_POINT:
        return M.MAV_MISSION_UNSUPPORTED
    result = _position_result(item)
    if result != M.MAV_MISSION_ACCEPTED:
        return result
    p1 = item.param1
    # the polygon the previous items left open, and how many of its vertices are still due
    due, open_cmd, open_count = 0, None, 0
    i = 0
    while i < len(previous):
        it = previous[i]
        if it.command in POLYGONS:
            n = int(it.param1)
            have = min(n, len(previous) - i)
            if have < n:
                due, open_cmd, open_count = n - have, it.command, n
            i += have
        else:
            i += 1
    if due:
        if item.command != open_cmd or p1 != open_count:
            return M.MAV_MISSION_INVALID_PARAM1
        due -= 1
    elif item.command in POLYGONS:
        if not (math.isfinite(p1) and p1 == int(p1) and p1 >= 3):
            return M.MAV_MISSION_INVALID_PARAM1
        due = int(p1) - 1
    elif item.command in CIRCLES and not (math.isfinite(p1) and p1 > 0):  # radius [m]
        return M.MAV_MISSION_INVALID_PARAM1
    if len(previous) + 1 + due > count:
        return M.MAV_MISSION_INVALID_PARAM1  # the upload would end inside this polygon
    return M.MAV_MISSION_ACCEPTED


def validate_rally_item(item: MissionItem) -> int:
    if item.command != RALLY_POINT:
        return M.MAV_MISSION_UNSUPPORTED
    result = _position_result(item)
    if result != M.MAV_MISSION_ACCEPTED:
        return result
    if not math.isfinite(item.z) or abs(item.z) > 100_000.0:
        return M.MAV_MISSION_INVALID_PARAM7
    return M.MAV_MISSION_ACCEPTED
