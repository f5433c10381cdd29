"""What the navigator flies: :class:`WaypointPath`, a time-parameterised path through NED
waypoints (straight legs, corners blended inside the acceptance radius, speed-, acceleration-
and jerk-limited, stopping at the last point), and :class:`Trajectory`, the interface every
reference has (``duration_s``, ``sample(t_s) -> Setpoint``).

The analytic reference trajectories of the offline experiments (hover, step, circle, the
thesis' spiral, ...) build on :class:`Trajectory` in fc/lab/trajectories.py.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

from fc.control.setpoint import Setpoint

NAN = math.nan


class Trajectory:
    """Base: a hold at the final setpoint after ``duration_s``."""

    duration_s: float = 0.0
    start_on_ground: bool = False

    def sample(self, t_s: float) -> Setpoint:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def start_pos_ned_m(self) -> np.ndarray:
        """Where the flight starts (z = 0 when it starts on the ground)."""
        p = self.sample(0.0)
        pos = np.array(p.pos_ned_m if not math.isnan(p.pos_ned_m[0]) else np.zeros(3))
        if self.start_on_ground:
            pos[2] = 0.0
        return pos

    @property
    def start_yaw_rad(self) -> float:
        y = self.sample(0.0).yaw_rad
        return 0.0 if math.isnan(y) else y


class _Piece:
    """1-D motion over [t0, t0 + T]: v = v0 + (v1 − v0) S(x), S = 3x² − 2x³ (x = τ/T).

    a = (v1 − v0) 6x(1 − x)/T is continuous and zero at both ends; jerk is bounded,
    6|Δv|/T² at most. Constant speed when v0 = v1.
    """

    __slots__ = ("t0", "T", "s0", "v0", "dv")

    def __init__(self, t0, T, s0, v0, v1):  # noqa: N803
        self.t0, self.T, self.s0, self.v0, self.dv = t0, T, s0, v0, v1 - v0

    @property
    def length(self) -> float:
        return (self.v0 + 0.5 * self.dv) * self.T

    def eval(self, t: float) -> tuple[float, float, float]:
        tau = min(max(t - self.t0, 0.0), self.T)
        if self.T <= 0.0:
            return self.s0, self.v0 + self.dv, 0.0
        x = tau / self.T
        s = self.s0 + self.v0 * tau + self.dv * self.T * (x**3 - 0.5 * x**4)
        v = self.v0 + self.dv * x * x * (3.0 - 2.0 * x)
        a = self.dv * 6.0 * x * (1.0 - x) / self.T
        return s, v, a


class WaypointPath(Trajectory):
    """A time-parameterised path through NED waypoints, as a mission's navigator flies it.

    Straight legs at up to ``cruise_m_s``; at each inner waypoint the two legs are blended
    inside the acceptance radius; the path starts at rest on the first waypoint and stops
    on the last. ``sample(t)`` is a bisection and a few flops (it runs at the navigator
    rate).

    Parameters
    ----------
    waypoints_ned_m : sequence of (3,)
        At least 2 points [m].
    cruise_m_s : float
        Speed on the legs [m/s].
    acceptance_m : float
        Acceptance radius [m]: each corner blend starts and ends within this distance of
        the waypoint (and within half of either leg).
    accel_m_s2, jerk_m_s3 : float
        Limits on the reference's acceleration and jerk (the corner's lateral acceleration
        included).
    yaw_rad : float
        Heading setpoint (NaN: hold the heading).

    Notes
    -----
    Corner blend. Over the blend time ``T_b`` the incoming leg's speed goes v_c -> 0 and the
    outgoing leg's 0 -> v_c with the same smoothstep S, superposed (the velocity vector turns
    from v_c u_in to v_c u_out). Each leg covers ``d = v_c T_b / 2`` in the blend, with
    ``d = min(acceptance, leg/2)``; the path passes ``0.375 d sin(Δ/2)`` inside the corner
    (Δ = turn angle). The peak acceleration ``1.5 v_c² sin(Δ/2)/d`` and jerk
    ``3 v_c³ sin(Δ/2)/d²`` give the corner speed
    ``v_c = min(cruise, √(a d / (1.5 sin(Δ/2))), ∛(j d² / (3 sin(Δ/2))))``, then lowered
    where a leg is too short to change speed in (forward/backward passes).
    Along a leg, speed changes are smoothstep pieces of duration
    ``max(1.5 |Δv| / a, √(6 |Δv| / j))``.
    """

    def __init__(
        self,
        waypoints_ned_m: Sequence,
        cruise_m_s: float = 5.0,
        acceptance_m: float = 2.0,
        accel_m_s2: float = 4.0,
        jerk_m_s3: float = 12.0,
        yaw_rad: float = NAN,
    ):
        wp = np.array(waypoints_ned_m, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) < 2:
            raise ValueError("waypoints_ned_m must be at least 2 points of 3 coordinates")
        if not (cruise_m_s > 0 and acceptance_m >= 0 and accel_m_s2 > 0 and jerk_m_s3 > 0):
            raise ValueError("cruise, acceleration and jerk must be > 0, acceptance >= 0")
        diff = np.diff(wp, axis=0)
        keep = np.linalg.norm(diff, axis=1) > 1e-9  # drop repeated points
        # kept point each given point is (a repeat is the point it repeats)
        self._kept_index = np.concatenate([[0], np.cumsum(keep)]).tolist()
        wp = np.vstack([wp[:1], wp[1:][keep]])
        if len(wp) < 2:
            raise ValueError("waypoints_ned_m: all points coincide")
        self.waypoints = wp
        self.cruise, self.accept, self.a_max, self.j_max = (
            cruise_m_s,
            acceptance_m,
            accel_m_s2,
            jerk_m_s3,
        )
        self.yaw_rad = float(yaw_rad)
        seg = np.diff(wp, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.dirs = seg / self.lengths[:, None]
        self._points_f, self._dirs_f = wp.tolist(), self.dirs.tolist()  # for sample()
        self._lengths_f = self.lengths.tolist()
        n = len(self.lengths)
        # corner k between leg k-1 and leg k, k = 1..n-1; index 0 and n: start/stop at rest
        d = np.zeros(n + 1)
        vc = np.zeros(n + 1)
        for k in range(1, n):
            cos_turn = float(np.clip(self.dirs[k - 1] @ self.dirs[k], -1.0, 1.0))
            sin_half = math.sqrt(max(0.0, 0.5 * (1.0 - cos_turn)))
            d[k] = min(acceptance_m, 0.5 * self.lengths[k - 1], 0.5 * self.lengths[k])
            if d[k] <= 0.0:
                continue
            v = cruise_m_s
            if sin_half > 1e-9:
                v = min(
                    v,
                    math.sqrt(accel_m_s2 * d[k] / (1.5 * sin_half)),
                    (jerk_m_s3 * d[k] ** 2 / (3.0 * sin_half)) ** (1.0 / 3.0),
                )
            vc[k] = v
        # legs must be long enough to change speed between corners
        free = self.lengths - d[:-1] - d[1:]
        for k in range(n - 1, 0, -1):  # backward: can stop/slow for what follows
            vc[k] = min(vc[k], self._reachable(vc[k + 1], free[k]))
        for k in range(1, n):  # forward: can speed up from what precedes
            vc[k] = min(vc[k], self._reachable(vc[k - 1], free[k - 1]))
        self.corner_speed = vc
        self.blend_m = d
        self._build(d, vc)

    # -- 1-D speed changes -------------------------------------------------------------
    def _ramp_time(self, dv: float) -> float:
        dv = abs(dv)
        if dv == 0.0:
            return 0.0
        return max(1.5 * dv / self.a_max, math.sqrt(6.0 * dv / self.j_max))

    def _ramp_dist(self, v0: float, v1: float) -> float:
        return 0.5 * (v0 + v1) * self._ramp_time(v1 - v0)

    def _reachable(self, v0: float, dist: float) -> float:
        """Highest speed reachable from ``v0`` (or from which ``v0`` is reachable) in ``dist``."""
        lo, hi = v0, self.cruise
        if self._ramp_dist(v0, hi) <= dist:
            return hi
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self._ramp_dist(v0, mid) <= dist:
                lo = mid
            else:
                hi = mid
        return lo

    def _profile(self, t0: float, s0: float, dist: float, va: float, vb: float) -> list[_Piece]:
        """Pieces from speed va to vb over dist, cruising as fast as allowed in between."""
        lo, hi = max(va, vb), self.cruise
        need = self._ramp_dist(va, lo) + self._ramp_dist(lo, vb)
        if need > dist * (1.0 + 1e-9) + 1e-9:  # passes guarantee this does not happen
            raise ValueError("WaypointPath: infeasible speed change (internal error)")
        if self._ramp_dist(va, hi) + self._ramp_dist(hi, vb) <= dist:
            vp = hi
        else:
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if self._ramp_dist(va, mid) + self._ramp_dist(mid, vb) <= dist:
                    lo = mid
                else:
                    hi = mid
            vp = lo
        pieces = []
        t, s = t0, s0
        cruise = dist - self._ramp_dist(va, vp) - self._ramp_dist(vp, vb)
        for v_from, v_to, T in (  # noqa: N806
            (va, vp, self._ramp_time(vp - va)),
            (vp, vp, cruise / vp if vp > 0.0 and cruise > 1e-12 else 0.0),
            (vp, vb, self._ramp_time(vb - vp)),
        ):
            if T <= 0.0:
                continue
            p = _Piece(t, T, s, v_from, v_to)
            pieces.append(p)
            t += T
            s += p.length
        return pieces

    def _build(self, d, vc) -> None:
        n = len(self.lengths)
        self._legs: list[list[_Piece]] = []
        self._leg_start: list[float] = []
        self._leg_starts_t: list[list[float]] = []
        t = 0.0
        for i in range(n):
            pieces = []
            if i > 0 and d[i] > 0.0:  # blend-in, overlapping the previous leg's blend-out
                tb = 2.0 * d[i] / vc[i]
                pieces.append(_Piece(t, tb, 0.0, 0.0, vc[i]))
            self._leg_start.append(t)
            s0 = d[i] if i > 0 else 0.0
            t_mid = t + (pieces[0].T if pieces else 0.0)
            mid = self._profile(t_mid, s0, self.lengths[i] - s0 - d[i + 1], vc[i], vc[i + 1])
            pieces += mid
            t = mid[-1].t0 + mid[-1].T if mid else t_mid
            if i < n - 1 and d[i + 1] > 0.0:  # blend-out
                tb = 2.0 * d[i + 1] / vc[i + 1]
                pieces.append(_Piece(t, tb, self.lengths[i] - d[i + 1], vc[i + 1], 0.0))
                # next leg starts now; this one ends at t + tb
            self._legs.append(pieces)
            self._leg_starts_t.append([p.t0 for p in pieces])
        last = self._legs[-1][-1]
        self.duration_s = last.t0 + last.T
        self._leg_end = [p[-1].t0 + p[-1].T for p in self._legs]

    @property
    def arrival_time_s(self) -> float:
        """When the reference stops on the last waypoint [s]."""
        return self.duration_s

    @property
    def pass_times_s(self) -> list[float]:
        """When the reference passes each of the given waypoints [s], one per point given
        (a repeated point has the time of the one it repeats).

        The first point at 0, the last at :attr:`duration_s`; an inner corner at the middle
        of its blend, where the incoming and outgoing speeds are equal and the reference is
        closest to the corner (``0.375 d sin(Δ/2)`` inside it), or at the end of the
        incoming leg when the corner has no blend. The navigator counts a waypoint the
        smoothed path cut as reached once the reference has passed it
        (fc/navigator.py ``_follow``).
        """
        times = [0.0]
        for k in range(1, len(self._legs)):
            blend = self.blend_m[k]
            mid = blend / self.corner_speed[k] if blend > 0.0 else 0.0  # half of 2 d / v_c
            times.append(self._leg_start[k] + mid)
        times.append(self.duration_s)
        return [times[i] for i in self._kept_index]

    def _leg_eval(self, i: int, t: float) -> tuple[float, float, float]:
        pieces = self._legs[i]
        j = bisect.bisect_right(self._leg_starts_t[i], t) - 1
        return pieces[max(j, 0)].eval(t)

    def sample(self, t_s: float) -> Setpoint:
        k = bisect.bisect_right(self._leg_start, t_s) - 1
        k = min(max(k, 0), len(self._legs) - 1)
        s, v, a = self._leg_eval(k, t_s)
        # plain floats (the same operations, so the same bits as on numpy 3-vectors, which
        # would cost most of a sample): this runs at the navigator rate
        (wx, wy, wz), (ux, uy, uz) = self._points_f[k], self._dirs_f[k]
        pos = [wx + ux * s, wy + uy * s, wz + uz * s]
        vel = [ux * v, uy * v, uz * v]
        acc = [ux * a, uy * a, uz * a]
        if k > 0 and t_s < self._leg_end[k - 1]:  # still finishing the previous leg's blend
            sp, vp, ap = self._leg_eval(k - 1, t_s)
            px, py, pz = self._dirs_f[k - 1]
            back = self._lengths_f[k - 1] - sp
            pos = [pos[0] - px * back, pos[1] - py * back, pos[2] - pz * back]
            vel = [vel[0] + px * vp, vel[1] + py * vp, vel[2] + pz * vp]
            acc = [acc[0] + px * ap, acc[1] + py * ap, acc[2] + pz * ap]
        return Setpoint.of_floats(pos, vel, acc, self.yaw_rad,
                                  NAN if math.isnan(self.yaw_rad) else 0.0)
