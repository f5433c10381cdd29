"""Geofence geometry and PX4's rule against independent checks; enforcement and RTL to the
closest rally point in lockstep flights."""

import math

import numpy as np
import pytest
from matplotlib.path import Path
from test_flight import make_sim, take_off

from fc import modes
from fc.fence import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_CIRCLE_INCLUSION,
    FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION,
    RALLY_POINT,
    Area,
    areas_from_items,
    closest_return_point,
    inside_fence,
)
from fc.geo import LocalFrame
from fc.mission import MissionItem
from fc.modes import Failsafe, Result


def test_polygon_contains_matches_matplotlib_on_random_star_polygons():
    rng = np.random.default_rng(7)
    for _ in range(40):
        n = int(rng.integers(3, 12))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(5, 50, n)  # star-shaped, usually not convex
        verts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        area = Area(FENCE_POLYGON_INCLUSION, vertices_ne_m=tuple(map(tuple, verts)))
        pts = rng.uniform(-55, 55, (300, 2))
        ref = Path(verts).contains_points(pts)
        ours = np.array([area.contains(float(a), float(b)) for a, b in pts])
        # points within 1e-9 m of an edge may go either way; none are drawn there
        assert (ours == ref).all()


def test_px4_rule_inclusions_any_exclusions_none():
    incl = Area(FENCE_CIRCLE_INCLUSION, center_ne_m=(0.0, 0.0), radius_m=10.0)
    incl2 = Area(FENCE_POLYGON_INCLUSION, vertices_ne_m=((20, -5), (30, -5), (30, 5), (20, 5)))
    excl = Area(FENCE_CIRCLE_EXCLUSION, center_ne_m=(5.0, 0.0), radius_m=2.0)
    excl2 = Area(FENCE_POLYGON_EXCLUSION, vertices_ne_m=((24, -1), (26, -1), (26, 1), (24, 1)))
    areas = (incl, incl2, excl, excl2)
    assert inside_fence(areas, 0.0, 0.0)
    assert inside_fence(areas, 22.0, 0.0)  # in the second inclusion only
    assert not inside_fence(areas, 15.0, 0.0)  # in no inclusion
    assert not inside_fence(areas, 5.5, 0.0)  # inside an exclusion within an inclusion
    assert not inside_fence(areas, 25.0, 0.0)
    assert inside_fence((excl,), 50.0, 50.0)  # exclusions only: everywhere else is inside
    assert not inside_fence((excl,), 5.0, 0.0)
    assert inside_fence((), 1e6, 1e6)


def test_areas_from_items_in_local_ned():
    geo = LocalFrame(47.397742, 8.545594, 488.0)
    lat, lon, _ = geo.to_geodetic([30.0, -20.0, 0.0])
    items = [MissionItem(0, 6, FENCE_CIRCLE_INCLUSION, param1=12.5, x=round(lat * 1e7),
                         y=round(lon * 1e7), mission_type=1)]
    (area,) = areas_from_items(items, geo)
    assert area.center_ne_m == pytest.approx((30.0, -20.0), abs=0.02)  # 1e-7 deg ~ 1.1 cm
    assert area.radius_m == 12.5


def test_closest_return_point_is_home_or_the_nearest_rally_point():
    rally = [(100.0, 0.0), (0.0, 40.0)]
    assert closest_return_point(rally, 90.0, 5.0) == (100.0, 0.0)
    assert closest_return_point(rally, 0.0, 30.0) == (0.0, 40.0)
    assert closest_return_point(rally, 5.0, 5.0) == (0.0, 0.0)
    assert closest_return_point([], 500.0, 500.0) == (0.0, 0.0)


def fence_items(fc, corners_ne_m, command=FENCE_POLYGON_INCLUSION):
    items = []
    for i, (n, e) in enumerate(corners_ne_m):
        lat, lon, _ = fc.geo.to_geodetic([n, e, 0.0])
        items.append(MissionItem(i, 6, command, param1=float(len(corners_ne_m)),
                                 x=round(lat * 1e7), y=round(lon * 1e7), mission_type=1))
    return items


def test_polygon_breach_does_gf_action_and_clears_health():
    sim = make_sim()
    fc = sim.fc
    fc.fence.replace(fence_items(fc, [(-10, -10), (20, -10), (20, 10), (-10, 10)]))
    take_off(sim, 5.0)
    fc.cmd_reposition(*fc.geo.to_geodetic([40.0, 0.0, -5.0])[:2], fc.home[2] + 5.0)
    sim.run(20.0, until=lambda: fc.failsafe is Failsafe.GEOFENCE)
    # GF_ACTION 2 (Hold), PX4's default
    assert fc.px4_mode == modes.HOLD and fc.failsafe is Failsafe.GEOFENCE
    assert 20.0 < fc.pos_ned_m[0] < 23.0  # at the boundary, plus the stopping distance


def test_arming_outside_an_inclusion_fence_is_denied():
    sim = make_sim()
    fc = sim.fc
    fc.fence.replace(fence_items(fc, [(10, 10), (20, 10), (20, 20), (10, 20)]))
    ok, why = fc.prearm_ok()
    assert not ok and "geofence" in why
    fc.params.set("GF_ACTION", 0)  # no action: PX4 does not check
    assert fc.prearm_ok()[0]
    fc.fence.clear()
    fc.params.set("GF_ACTION", 2)
    assert fc.prearm_ok()[0] and fc.fence_areas == ()


def test_rtl_lands_at_the_closest_rally_point():
    sim = make_sim()
    fc = sim.fc
    fc.params.set("RTL_RETURN_ALT", 8.0)
    points = [(25.0, 5.0), (-30.0, 0.0)]
    items = []
    for i, (n, e) in enumerate(points):
        lat, lon, _ = fc.geo.to_geodetic([n, e, 0.0])
        items.append(MissionItem(i, 6, RALLY_POINT, x=round(lat * 1e7), y=round(lon * 1e7),
                                 z=15.0, mission_type=2))
    fc.rally.replace(items)
    take_off(sim, 5.0)
    fc.cmd_reposition(*fc.geo.to_geodetic([18.0, 0.0, -5.0])[:2], fc.home[2] + 5.0)
    sim.run(12.0)
    assert fc.cmd_rtl()[0] == Result.ACCEPTED
    sim.run(60.0, until=lambda: fc.landed)
    assert fc.landed
    assert math.dist(fc.pos_ned_m[:2], points[0]) < 0.5  # 7 m from it, 18 m from home
