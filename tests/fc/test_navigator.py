"""The navigator's waypoint rules, with the vehicle's position given by the test.

The mission script (``Navigator._mission``) is run tick by tick on a real flight
controller whose estimate the test sets, so where the "vehicle" is relative to the
reference is exact rather than the product of a controller's tracking error.
"""

import math

import numpy as np
import pytest

from fc.mission import MissionItem
from fc.modes import MavCmd
from fc.runner import Simulation
from fc.waypoints import WaypointPath
from sim.layout import STATE_SLICES


def test_pass_times_are_where_the_reference_comes_closest_to_each_waypoint():
    pts = [(0, 0, -10), (0, 0, -10), (20, 0, -10), (20, 20, -10), (20, 20, -10), (0, 20, -12)]
    path = WaypointPath(pts, cruise_m_s=5.0, acceptance_m=2.0)
    times = path.pass_times_s
    assert len(times) == len(pts)
    assert times[0] == times[1] == 0.0 and times[-1] == path.duration_s
    assert times[3] == times[4]  # the repeated point is passed when the one it repeats is
    t = np.linspace(0.0, path.duration_s, 100_001)
    pos = np.array([path.sample(float(ti)).pos_ned_m for ti in t])
    for i in (2, 3):
        d = np.linalg.norm(pos - np.array(pts[i], float), axis=1)
        assert times[i] == pytest.approx(t[d.argmin()], abs=2 * (t[1] - t[0]))
        # the corner is cut by 0.375 d sin(Δ/2) (WaypointPath notes): 90° turn, d = 2 m
        assert d.min() == pytest.approx(0.375 * 2.0 * math.sin(math.pi / 4), rel=1e-6)


def test_pass_time_without_corner_blend_is_the_end_of_the_incoming_leg():
    path = WaypointPath([(0, 0, -5), (10, 0, -5), (10, 10, -5)], acceptance_m=0.0)
    assert path.pass_times_s[1] == pytest.approx(path._leg_end[0])
    assert path.sample(path.pass_times_s[1]).pos_ned_m == pytest.approx([10, 0, -5])


def test_a_corner_the_vehicle_misses_by_less_than_twice_the_radius_counts_once_passed():
    """A vehicle 1.5 acceptance radii above the reference never comes within the radius of
    the corner; the corner is reached as soon as the reference has passed it (not when the
    last waypoint's grace period runs out)."""
    sim = Simulation("x500", "quat")
    fc, nav = sim.fc, sim.fc.navigator
    radius, alt = 2.0, 10.0
    corners = [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0)]
    items = [MissionItem(seq=i, frame=1, command=MavCmd.NAV_WAYPOINT, x=int(n * 1e4),
                         y=int(e * 1e4), z=-alt, param2=radius)
             for i, (n, e) in enumerate(corners)]
    fc.mission.replace(items)
    fc.landed = False
    fc.est[STATE_SLICES.pos_ned_m] = (0.0, 0.0, -alt)
    script = nav._mission()
    path = WaypointPath([(0, 0, -alt)] + [(n, e, -alt) for n, e in corners],
                        cruise_m_s=nav.cruise_m_s(), acceptance_m=radius,
                        accel_m_s2=min(fc.params["MPC_ACC_HOR"], fc.params["MPC_ACC_UP_MAX"],
                                       fc.params["MPC_ACC_DOWN_MAX"]))
    reached_at = {}
    dt_us, t0_us = 20_000, fc.time_us
    for _ in range(5000):
        sp = next(script)
        t = (fc.time_us - t0_us) * 1e-6
        for ev in fc.events:
            if ev[0] == "mission_item_reached":
                reached_at.setdefault(ev[1], t)
        fc.events.clear()
        if len(reached_at) == len(items):
            break
        fc.time_us += dt_us
        # the "vehicle": the reference, 1.5 radii higher
        fc.est[STATE_SLICES.pos_ned_m] = sp.pos_ned_m + (0.0, 0.0, -1.5 * radius)
    # the inner corners: reached within a tick of the reference passing them
    for seq in (0, 1):
        assert reached_at[seq] == pytest.approx(path.pass_times_s[seq + 1], abs=0.05)
    assert reached_at[1] < path.duration_s  # long before the grace period (duration + 5 s)
