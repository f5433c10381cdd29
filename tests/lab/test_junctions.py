"""Every reference is continuous in position, velocity, acceleration and heading where its
pieces join (climb -> spiral, take-off -> hold, ramped phases, waypoint legs and corners):
scanned over the whole trajectory at two steps, a continuous signal's largest change
halves with the step, a jump does not. The 1 m ``step`` is a step on purpose; the attitude
maneuvers (flip, pitch90) switch setpoint mode at their ends, which is not a junction of
one reference, and are left out."""

from __future__ import annotations

import numpy as np
import pytest

from fc.lab.trajectories import Spiral, make_trajectory

TRANSLATION = ["hover", "circle", "figure8", "spiral", "yaw180", "square"]
NO_YAW = {"square"}  # yaw left free (NaN) throughout: the vehicle keeps its heading


def _largest_change(traj, h: float) -> np.ndarray:
    """max over t of |x(t + h) − x(t)| for p, v, a (3-D norms) and the yaw, over [0, T)."""
    ts = np.arange(0.0, traj.duration_s - h, h)
    sps = [traj.sample(t) for t in ts]
    out = []
    for field in ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2"):
        x = np.array([getattr(s, field) for s in sps])
        out.append(np.linalg.norm(np.diff(x, axis=0), axis=1).max())
    # the yaw where it is given (NaN: free), wrapped, over its finite stretches; NaN if none
    yaw = np.array([s.yaw_rad for s in sps])
    given = np.isfinite(yaw[:-1]) & np.isfinite(yaw[1:])
    step = np.angle(np.exp(1j * np.diff(yaw)[given]))
    out.append(np.abs(step).max() if given.any() else np.nan)
    return np.array(out)


CASES = [(n, {}) for n in TRANSLATION] + [("spiral", {"yaw": "thesis"})]  # + eq. 3.10 heading


@pytest.mark.parametrize(("name", "kw"), CASES, ids=[n + "-" + "-".join(kw.values())
                                                    for n, kw in CASES])
def test_reference_is_continuous_at_every_junction(name, kw):
    traj = make_trajectory(name, **kw)
    h = 0.02 if traj.duration_s > 100 else 0.004
    big, small = _largest_change(traj, h), _largest_change(traj, h / 2)
    # continuous (Lipschitz) signals: halving the step halves the largest change (0.5);
    # a jump keeps it (1.0). 0.7 sits between; 1e-12 ignores signals that are constant.
    assert np.isnan(big[3]) == np.isnan(small[3]) == (name in NO_YAW)
    checked = 3 if name in NO_YAW else 4
    for label, b, s in zip(("position", "velocity", "acceleration", "yaw")[:checked],
                           big[:checked], small[:checked], strict=True):
        assert s <= 0.7 * b + 1e-12, f"{name}: {label} jumps ({s:.3g} at h/2 vs {b:.3g} at h)"


def test_the_literal_two_phase_spiral_would_fail_the_check():
    """The climb that ends at rest (the thesis' phases read literally) has a 0.02 m/s
    velocity step at 40 s: the scan finds it."""

    class AtRest(Spiral):
        def sample(self, t_s):
            sp = super().sample(t_s)
            if t_s < self.climb_s:
                sp.vel_ned_m_s[:2] = 0.0
                sp.acc_ned_m_s2[:2] = 0.0
            return sp

    traj = AtRest()
    traj.duration_s = 60.0
    big, small = _largest_change(traj, 0.004), _largest_change(traj, 0.002)
    assert small[1] > 0.9 * big[1] and big[1] == pytest.approx(0.02, rel=0.05)
