"""Geofence areas and rally points: geometry and PX4's rules, no I/O.

The items arrive over the mission protocol (mission_type 1 = fence, 2 = rally; validated
in fc/mavlink/fence.py) and are stored verbatim in a :class:`fc.mission.MissionStore`
each; this module turns them into local-NED geometry about home.

PX4's rule (src/modules/navigator/geofence.cpp, ``Geofence::checkPolygons``): the vehicle
is inside the fence when it is inside at least one inclusion area (polygon or circle) --
or there is no inclusion area -- and outside every exclusion area. Altitude is limited by
GF_MAX_VER_DIST only (fence vertices carry no altitude). A breach triggers GF_ACTION, as
the distance limits GF_MAX_HOR_DIST / GF_MAX_VER_DIST do.

Rally points (PX4 rtl.cpp with RTL_TYPE 0): Return flies to the closest of home and the
rally points, horizontally from where the return starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fc.modes import MavCmd

# the fence and rally items' MAV_CMDs (fc.modes.MavCmd, checked against pymavlink)
#: where a breached fixed-wing returns to: accepted and kept (MAVProxy's `fence load` sends
#: one first), not used by a multicopter (PX4 geofence.cpp skips it, ArduCopter ignores it)
FENCE_RETURN_POINT = MavCmd.NAV_FENCE_RETURN_POINT
FENCE_POLYGON_INCLUSION = MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION
FENCE_POLYGON_EXCLUSION = MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
FENCE_CIRCLE_INCLUSION = MavCmd.NAV_FENCE_CIRCLE_INCLUSION
FENCE_CIRCLE_EXCLUSION = MavCmd.NAV_FENCE_CIRCLE_EXCLUSION
RALLY_POINT = MavCmd.NAV_RALLY_POINT
POLYGONS = (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION)
CIRCLES = (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION)
INCLUSIONS = (FENCE_POLYGON_INCLUSION, FENCE_CIRCLE_INCLUSION)


@dataclass(frozen=True)
class Area:
    """One fence area in local NED about home: a polygon (vertices) or a circle."""

    command: int
    vertices_ne_m: tuple[tuple[float, float], ...] = ()
    center_ne_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0

    @property
    def inclusion(self) -> bool:
        return self.command in INCLUSIONS

    def contains(self, north_m: float, east_m: float) -> bool:
        if self.command in CIRCLES:
            cn, ce = self.center_ne_m
            return math.hypot(north_m - cn, east_m - ce) <= self.radius_m
        # crossing number (W. R. Franklin's pnpoly, as PX4's insidePolygon)
        inside = False
        verts = self.vertices_ne_m
        n0, e0 = verts[-1]
        for n1, e1 in verts:
            if (e1 > east_m) != (e0 > east_m) and \
                    north_m < (n0 - n1) * (east_m - e1) / (e0 - e1) + n1:
                inside = not inside
            n0, e0 = n1, e1
        return inside


def areas_from_items(items, geo) -> tuple[Area, ...]:
    """Fence items (validated: polygons complete) -> areas; ``geo``: fc.geo.LocalFrame."""
    areas: list[Area] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command == FENCE_RETURN_POINT:
            i += 1
            continue
        if it.command in CIRCLES:
            n, e, _ = geo.to_ned(it.x * 1e-7, it.y * 1e-7, geo.home[2])
            areas.append(Area(it.command, center_ne_m=(float(n), float(e)),
                              radius_m=float(it.param1)))
            i += 1
            continue
        count = int(it.param1)
        verts = []
        for v in items[i:i + count]:
            n, e, _ = geo.to_ned(v.x * 1e-7, v.y * 1e-7, geo.home[2])
            verts.append((float(n), float(e)))
        areas.append(Area(it.command, vertices_ne_m=tuple(verts)))
        i += count
    return tuple(areas)


def inside_fence(areas, north_m: float, east_m: float) -> bool:
    """PX4's rule: inside some inclusion area (if there is one) and outside all exclusions."""
    had_inclusion = inside_inclusion = False
    for area in areas:
        inside = area.contains(north_m, east_m)
        if area.inclusion:
            had_inclusion = True
            inside_inclusion = inside_inclusion or inside
        elif inside:
            return False
    return inside_inclusion or not had_inclusion


def closest_return_point(rally_ne_m, north_m: float, east_m: float) -> tuple[float, float]:
    """Home (0, 0) or the closest rally point, horizontally from (north, east)."""
    best, best_d = (0.0, 0.0), math.hypot(north_m, east_m)
    for n, e in rally_ne_m:
        d = math.hypot(north_m - n, east_m - e)
        if d < best_d:
            best, best_d = (n, e), d
    return best
