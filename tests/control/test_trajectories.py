"""Trajectories: analytic derivatives vs finite differences, the thesis spiral formula,
attitude maneuvers' rate feed-forward, and the waypoint path's limits and geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fc.lab.trajectories import TRAJECTORIES, make_trajectory, square_mission
from fc.waypoints import WaypointPath

TRANSLATION = ["hover", "circle", "figure8", "spiral", "yaw180", "square"]


def _sample(traj, ts):
    sps = [traj.sample(t) for t in ts]
    p = np.array([s.pos_ned_m for s in sps])
    v = np.array([s.vel_ned_m_s for s in sps])
    a = np.array([s.acc_ned_m_s2 for s in sps])
    y = np.array([s.yaw_rad for s in sps])
    r = np.array([s.yaw_rate_rad_s for s in sps])
    return p, v, a, y, r


@pytest.mark.parametrize(("name", "kw"), [(n, {}) for n in TRANSLATION]
                         + [("spiral", {"yaw": "thesis"})])
def test_derivatives_match_finite_differences(name, kw):
    traj = make_trajectory(name, **kw)
    h = 1e-4
    rng = np.random.default_rng(7)
    ts = np.sort(rng.uniform(0.0, traj.duration_s, 60))
    p0, v0, a0, y0, r0 = _sample(traj, ts)
    pp, vp, _, yp, _ = _sample(traj, ts + h)
    pm, vm, _, ym, _ = _sample(traj, ts - h)
    scale_v = max(1.0, np.abs(v0).max())
    scale_a = max(1.0, np.abs(a0).max())
    np.testing.assert_allclose((pp - pm) / (2 * h), v0, atol=1e-5 * scale_v)
    # acceleration is continuous but jerk may step (waypoint pieces): looser tolerance
    np.testing.assert_allclose((vp - vm) / (2 * h), a0, atol=2e-3 * scale_a)
    if not np.all(np.isnan(y0)):
        dy = ((yp - ym + math.pi) % (2 * math.pi) - math.pi) / (2 * h)
        np.testing.assert_allclose(dy, r0, atol=1e-5)


def test_spiral_thesis_heading_is_eq_3_10_where_defined():
    """``yaw="thesis"``: ψ_d = acos(r_d·ṙ_d / (|r_d||ṙ_d|)) (eq. 3.10) on eq. 3.1's position,
    its velocity by central differences as the thesis computes it, at sampled spiral
    times; in the climb, on the reference's own position and velocity; the quintic ramp
    over the first 5 s; after the end, the heading on arrival held."""
    sp = make_trajectory("spiral", yaw="thesis")
    g, t_f, nu, turns = 9.81, 400.0, 8.0, 5.0

    def r(t):  # eq. 3.1 at t after the spiral's start, NED from home
        s = t / t_f
        h = (2.0 + 0.5 * g * s * s) * 15.0 / (1.0 + g / 2.0)
        w = 2 * math.pi * turns * s
        return np.array([0.1 + nu * s * math.cos(w), 0.1 + nu * s * math.sin(w), -h])

    def acos_angle(p, v):
        return math.acos(p @ v / (np.linalg.norm(p) * np.linalg.norm(v)))

    dt = 1e-3
    for t in np.linspace(0.5, t_f - 0.5, 37):
        want = acos_angle(r(t), (r(t + dt) - r(t - dt)) / (2 * dt))
        assert sp.sample(sp.climb_s + t).yaw_rad == pytest.approx(want, abs=1e-6)
    for t in (6.0, 10.0, 20.0, 39.0):  # the climb, after the ramp
        ref = sp.sample(t)
        want = acos_angle(np.asarray(ref.pos_ned_m), np.asarray(ref.vel_ned_m_s))
        assert ref.yaw_rad == pytest.approx(want, abs=1e-12)
    # the ramp: x³(10 − 15x + 6x²) of eq. 3.10's heading; eq. 3.10 starts near 90.5°
    ref = sp.sample(2.5)
    want = acos_angle(np.asarray(ref.pos_ned_m), np.asarray(ref.vel_ned_m_s))
    assert ref.yaw_rad == pytest.approx(0.5 * want, abs=1e-12)
    assert sp.sample(0.0).yaw_rad == 0.0 and sp.sample(0.0).yaw_rate_rad_s == 0.0
    early = sp.sample(1e-3)
    assert math.degrees(acos_angle(np.asarray(early.pos_ned_m),
                                   np.asarray(early.vel_ned_m_s))) == pytest.approx(90.5, abs=0.1)
    end = acos_angle(r(t_f), (r(t_f) - r(t_f - dt)) / dt)
    for t in (t_f, t_f + 50.0):
        held = sp.sample(sp.climb_s + t)
        assert held.yaw_rad == pytest.approx(end, abs=1e-4) and held.yaw_rate_rad_s == 0.0
    assert make_trajectory("spiral").sample(100.0).yaw_rad == 0.0  # default: today's yaw 0
    with pytest.raises(ValueError, match="yaw"):
        make_trajectory("spiral", yaw="eq3.10")


def test_step_is_a_step():
    traj = make_trajectory("step", size_m=1.0, axis=0, t_step_s=1.0)
    a, b = traj.sample(0.999), traj.sample(1.0)
    assert b.pos_ned_m[0] - a.pos_ned_m[0] == pytest.approx(1.0)
    assert np.all(b.vel_ned_m_s == 0.0) and np.all(b.acc_ned_m_s2 == 0.0)


def test_spiral_matches_design_formula_at_sample_times():
    sp = make_trajectory("spiral")
    g, t_f, nu, turns = 9.81, 400.0, 8.0, 5.0
    for s in np.linspace(0.0, 1.0, 41):
        p = sp.sample(sp.climb_s + s * t_f).pos_ned_m
        x = 0.1 + nu * s * math.cos(2 * math.pi * turns * s)
        y = 0.1 + nu * s * math.sin(2 * math.pi * turns * s)
        h = (2.0 + 0.5 * g * s * s) * 15.0 / (1.0 + g / 2.0)
        np.testing.assert_allclose(p, (x, y, -h), atol=1e-12)
    assert -sp.sample(sp.climb_s).pos_ned_m[2] == pytest.approx(5.0804, abs=1e-3)
    assert -sp.sample(sp.duration_s).pos_ned_m[2] == pytest.approx(17.54, abs=0.01)  # "17.5"
    assert sp.start_on_ground and sp.start_pos_ned_m[2] == 0.0
    np.testing.assert_allclose(sp.sample(0.0).vel_ned_m_s, 0.0, atol=1e-12)


@pytest.mark.parametrize("name, axis, total", [("flip", 0, 2 * math.pi), ("pitch90", 1, None)])
def test_attitude_maneuvers_rate_feedforward_is_the_attitude_derivative(name, axis, total):
    traj = make_trajectory(name, mass_kg=2.0, gravity_m_s2=9.8)
    t0, T = traj.t0, traj.T  # noqa: N806
    h = 1e-5
    for t in np.linspace(t0 + 0.01, t0 + T - 0.01, 25):
        sp = traj.sample(t)
        assert sp.is_attitude
        sp.validate()
        qm, qp = traj.sample(t - h).q_att, traj.sample(t + h).q_att
        dq = (qp - qm) / (2 * h)
        # q' = ½ q ⊗ [0, ω]  ->  ω = 2 (q* ⊗ q')_vec
        w, x, y, z = sp.q_att
        conj = np.array([w, -x, -y, -z])
        prod = np.array([
            conj[0] * dq[0] - conj[1] * dq[1] - conj[2] * dq[2] - conj[3] * dq[3],
            conj[0] * dq[1] + conj[1] * dq[0] + conj[2] * dq[3] - conj[3] * dq[2],
            conj[0] * dq[2] - conj[1] * dq[3] + conj[2] * dq[0] + conj[3] * dq[1],
            conj[0] * dq[3] + conj[1] * dq[2] - conj[2] * dq[1] + conj[3] * dq[0],
        ])  # fmt: skip
        np.testing.assert_allclose(2 * prod[1:], sp.rate_frd_rad_s, atol=1e-5)
    if total is not None:  # a full turn: back to the start attitude, one turn of rate
        np.testing.assert_allclose(np.abs(traj.sample(t0 + T).q_att), [1, 0, 0, 0], atol=1e-12)
        ts = np.linspace(t0, t0 + T, 2001)
        rate = np.array([traj.sample(t).rate_frd_rad_s[axis] for t in ts])
        assert np.trapezoid(rate, ts) == pytest.approx(total, rel=1e-5)
    assert not traj.sample(t0 + T + 0.1).is_attitude  # then position hold


def test_pitch90_passes_through_90_degrees():
    traj = make_trajectory("pitch90")
    pitch = [2 * math.asin(min(1.0, traj.sample(traj.t0 + traj.T / 2).q_att[2]))]
    assert math.degrees(pitch[0]) == pytest.approx(120.0)


def test_registry():
    assert {"hover", "step", "circle", "figure8", "spiral", "flip", "pitch90", "yaw180",
            "square"} <= set(TRAJECTORIES)  # fmt: skip
    with pytest.raises(ValueError, match="unknown trajectory"):
        make_trajectory("loop-the-loop")
    for name in TRAJECTORIES:  # every one samples valid setpoints over its duration
        traj = make_trajectory(name)
        for t in np.linspace(0.0, traj.duration_s + 1.0, 50):
            traj.sample(t).validate()


def test_waypoint_path_limits_and_geometry():
    path = square_mission(side_m=20.0, altitude_m=10.0, cruise_m_s=5.0, acceptance_m=2.0)
    ts = np.arange(0.0, path.duration_s + 1.0, 0.005)
    p, v, a, _, _ = _sample(path, ts)
    speed, acc = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
    assert speed.max() <= 5.0 + 1e-9 and speed.max() > 4.99
    assert acc.max() <= path.a_max * (1 + 1e-6)
    jerk = np.linalg.norm(np.diff(a, axis=0), axis=1) / 0.005
    assert jerk.max() <= path.j_max * 1.05
    np.testing.assert_allclose(p[0], (0, 0, -10), atol=1e-12)
    np.testing.assert_allclose(p[-1], (0, 0, -10), atol=1e-9)
    assert speed[0] == 0.0 and speed[-1] < 1e-12
    for wp in path.waypoints[1:-1]:  # every corner passed inside its acceptance radius
        d = np.linalg.norm(p - wp, axis=1).min()
        assert 0.0 < d <= 2.0
        # corner speed from turn angle and acceptance radius (Notes of WaypointPath)
    vc = math.sqrt(path.a_max * 2.0 / (1.5 * math.sin(math.pi / 4)))
    vj = (path.j_max * 4.0 / (3.0 * math.sin(math.pi / 4))) ** (1 / 3)
    np.testing.assert_allclose(path.corner_speed[1:-1], min(vc, vj, 5.0), rtol=1e-12)
    # the path never leaves the square's band by more than the corner cut
    assert np.all(np.abs(p[:, 2] + 10.0) < 1e-9)
    assert p[:, 0].max() <= 20.0 + 1e-9 and p[:, 1].max() <= 20.0 + 1e-9
    assert path.arrival_time_s < 23.6


def test_waypoint_path_short_legs_and_reversal():
    pts = [(0, 0, -5), (1.0, 0, -5), (1.0, 0.5, -5), (0.0, 0.5, -5), (6.0, 0.5, -5)]
    path = WaypointPath(pts, cruise_m_s=8.0, acceptance_m=3.0)
    ts = np.arange(0.0, path.duration_s, 0.002)
    p, v, a, _, _ = _sample(path, ts)
    assert np.all(np.isfinite(p)) and np.linalg.norm(a, axis=1).max() <= path.a_max * (1 + 1e-6)
    np.testing.assert_allclose(p[-1], pts[-1], atol=1e-6)
    assert np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) < 8.0 * 0.002 + 1e-9)
    rev = WaypointPath([(0, 0, -5), (5, 0, -5), (0, 0, -5)], acceptance_m=1.0)
    q = np.array([rev.sample(t).pos_ned_m for t in np.arange(0, rev.duration_s, 0.01)])
    assert 4.0 <= q[:, 0].max() <= 5.0  # turns back within the acceptance radius
