"""Reference trajectories with analytic derivatives (pos, vel, acc, yaw, yaw rate).

Every trajectory has ``duration_s``, ``start_on_ground`` (the flight starts landed at
``sample(0).pos_ned_m`` with the z set to 0, else hovering there) and ``sample(t_s) ->
Setpoint`` (NED; after ``duration_s`` it holds its final setpoint). Derivatives are closed
forms, never finite differences (tests/control/test_trajectories.py checks them against
finite differences).

=============  ===================================================================
name           what
=============  ===================================================================
``hover``      take off from the ground (quintic climb) and hold
``step``       hover, then a 1 m position step (no feed-forward: a true step)
``circle``     horizontal circle, angular rate ramped in smoothly
``figure8``    horizontal lemniscate of Gerono-like Lissajous (1:2), ramped in
``spiral``     the thesis' eq. 3.1 as read in DESIGN.md, after a climb from the ground
``flip``       360° roll (attitude setpoints + body-rate feed-forward), then hold
``pitch90``    pitch up through 90° to ``pitch_max`` and back (Euler angles break), hold
``yaw180``     hover while the heading sweeps through ±180° (yaw wrap)
``square``     :class:`WaypointPath` round a square (the mission benchmark)
=============  ===================================================================

:class:`WaypointPath` is what missions use: straight legs between waypoints, corners blended
inside the acceptance radius, speed/acceleration/jerk-limited, stopping at the last point.
"""

from __future__ import annotations

import bisect
import inspect
import math
from collections.abc import Callable, Sequence

import numpy as np

from fc.control.setpoint import Setpoint

NAN = math.nan
G_STD = 9.81  # gravity of the thesis' spiral formula [m/s^2] (eq. 3.1 uses g = 9.81)


def _quintic(x: float) -> tuple[float, float, float]:
    """Smooth 0 -> 1 on x in [0, 1] with zero slope and curvature at both ends: s, s', s''."""
    if x <= 0.0:
        return 0.0, 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0, 0.0
    x2 = x * x
    return (
        x2 * x * (10.0 - 15.0 * x + 6.0 * x2),
        30.0 * x2 * (1.0 - x) ** 2,
        60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
    )


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _quat_mul(p, q) -> np.ndarray:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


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


# ------------------------------------------------------------------------------ simple ones
class Hover(Trajectory):
    """Take off from the ground at ``pos_xy_m`` and hold ``altitude_m`` (quintic climb).

    The climb lasts ``1.875 altitude / climb_speed`` (peak speed = ``climb_speed``).
    """

    def __init__(
        self,
        altitude_m: float = 2.0,
        pos_xy_m=(0.0, 0.0),
        climb_m_s: float = 1.0,
        duration_s: float = 10.0,
        yaw_rad: float = 0.0,
        start_on_ground: bool = True,
    ):
        self.altitude_m = float(altitude_m)
        self.xy = np.array(pos_xy_m, dtype=float)
        self.climb_s = 1.875 * self.altitude_m / climb_m_s if start_on_ground else 0.0
        self.duration_s = float(duration_s)
        self.yaw_rad = float(yaw_rad)
        self.start_on_ground = bool(start_on_ground)

    def sample(self, t_s: float) -> Setpoint:
        if self.climb_s > 0.0:
            s, ds, dds = _quintic(t_s / self.climb_s)
            c = self.climb_s
            z, vz, az = (
                -self.altitude_m * s,
                -self.altitude_m * ds / c,
                -self.altitude_m * dds / c**2,
            )
        else:
            z, vz, az = -self.altitude_m, 0.0, 0.0
        return Setpoint(
            pos_ned_m=(self.xy[0], self.xy[1], z),
            vel_ned_m_s=(0.0, 0.0, vz),
            acc_ned_m_s2=(0.0, 0.0, az),
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=0.0,
        )


class Step(Trajectory):
    """Hover at ``start_ned_m``, then at ``t_step_s`` a position step of ``size_m`` along
    ``axis`` (0 north, 1 east, 2 down). A pure step: velocity and acceleration stay 0."""

    def __init__(
        self,
        size_m: float = 1.0,
        axis: int = 0,
        t_step_s: float = 1.0,
        start_ned_m=(0.0, 0.0, -2.0),
        duration_s: float = 8.0,
        yaw_rad: float = 0.0,
    ):
        self.size_m = float(size_m)
        self.axis = int(axis)
        self.t_step_s = float(t_step_s)
        self.start = np.array(start_ned_m, dtype=float)
        self.duration_s = float(duration_s)
        self.yaw_rad = float(yaw_rad)

    def sample(self, t_s: float) -> Setpoint:
        p = self.start.copy()
        if t_s >= self.t_step_s:
            p[self.axis] += self.size_m
        return Setpoint(
            pos_ned_m=p,
            vel_ned_m_s=np.zeros(3),
            acc_ned_m_s2=np.zeros(3),
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=0.0,
        )


class _RampedPhase:
    """Phase φ(t) whose rate ramps smoothly from 0 to ω over ``ramp_s`` (cubic smoothstep):
    φ' = ω S(t/T), S = 3x² − 2x³; φ = ω T (x³ − x⁴/2) during the ramp."""

    def __init__(self, omega: float, ramp_s: float):
        self.omega, self.ramp = float(omega), float(ramp_s)

    def __call__(self, t: float) -> tuple[float, float, float]:
        w, tr = self.omega, self.ramp
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < tr:
            x = t / tr
            return (
                w * tr * (x**3 - 0.5 * x**4),
                w * (3 * x * x - 2 * x**3),
                w / tr * 6 * x * (1 - x),
            )
        return w * tr * 0.5 + w * (t - tr), w, 0.0


class Circle(Trajectory):
    """Horizontal circle of ``radius_m`` about ``center_ned_m`` at ``speed_m_s``, starting at
    ``center + (radius, 0, 0)`` (north of the centre), rate ramped in over ``ramp_s``."""

    def __init__(
        self,
        radius_m: float = 2.0,
        speed_m_s: float = 2.0,
        center_ned_m=(0.0, 0.0, -2.0),
        ramp_s: float = 2.0,
        duration_s: float = 20.0,
        yaw_rad: float = 0.0,
    ):
        self.r = float(radius_m)
        self.center = np.array(center_ned_m, dtype=float)
        self.phase = _RampedPhase(speed_m_s / self.r, ramp_s)
        self.duration_s = float(duration_s)
        self.yaw_rad = float(yaw_rad)

    def sample(self, t_s: float) -> Setpoint:
        ph, dph, ddph = self.phase(min(t_s, self.duration_s))
        if t_s > self.duration_s:
            dph = ddph = 0.0
        c, s, r = math.cos(ph), math.sin(ph), self.r
        pos = self.center + (r * c, r * s, 0.0)
        vel = (-r * s * dph, r * c * dph, 0.0)
        acc = (-r * s * ddph - r * c * dph**2, r * c * ddph - r * s * dph**2, 0.0)
        return Setpoint(
            pos_ned_m=pos,
            vel_ned_m_s=vel,
            acc_ned_m_s2=acc,
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=0.0,
        )


class FigureEight(Trajectory):
    """``x = A sin φ``, ``y = (A/2) sin 2φ`` about ``center_ned_m``; φ ramped in; one lap
    takes ``period_s``."""

    def __init__(
        self,
        size_m: float = 3.0,
        period_s: float = 12.0,
        center_ned_m=(0.0, 0.0, -2.0),
        ramp_s: float = 2.0,
        duration_s: float = 26.0,
        yaw_rad: float = 0.0,
    ):
        self.a = float(size_m)
        self.center = np.array(center_ned_m, dtype=float)
        self.phase = _RampedPhase(2.0 * math.pi / period_s, ramp_s)
        self.duration_s = float(duration_s)
        self.yaw_rad = float(yaw_rad)

    def sample(self, t_s: float) -> Setpoint:
        ph, dph, ddph = self.phase(min(t_s, self.duration_s))
        if t_s > self.duration_s:
            dph = ddph = 0.0
        a = self.a
        s1, c1, s2, c2 = math.sin(ph), math.cos(ph), math.sin(2 * ph), math.cos(2 * ph)
        pos = self.center + (a * s1, 0.5 * a * s2, 0.0)
        vel = (a * c1 * dph, a * c2 * dph, 0.0)
        acc = (a * (c1 * ddph - s1 * dph**2), a * (c2 * ddph - 2.0 * s2 * dph**2), 0.0)
        return Setpoint(
            pos_ned_m=pos,
            vel_ned_m_s=vel,
            acc_ned_m_s2=acc,
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=0.0,
        )


class Spiral(Trajectory):
    """The thesis' spiral, eq. 3.1 as read in DESIGN.md, after a climb from the ground.

    With ``s = (t − climb_s) / t_f`` in [0, 1]::

        x = x0 + ν s cos(2π ω̄ s),  y = y0 + ν s sin(2π ω̄ s)
        h = (z0 + ½ g s²) · h_scale / (1 + g/2)          z_NED = −h

    t_f = 400 s, ν = 8 m, ω̄ = 5 turns, x0 = y0 = 0.1 m, z0 = 2, h_scale = 15, g = 9.81
    (h goes 5.08 m -> 17.5 m). Before it, a quintic climb of ``climb_s`` (40 s, the
    thesis' "elevation" phase) from the ground at (x0, y0) to h(0).
    """

    start_on_ground = True

    def __init__(
        self,
        t_f_s: float = 400.0,
        nu_m: float = 8.0,
        turns: float = 5.0,
        x0_m: float = 0.1,
        y0_m: float = 0.1,
        z0: float = 2.0,
        h_scale: float = 15.0,
        g: float = G_STD,
        climb_s: float = 40.0,
        yaw_rad: float = 0.0,
    ):
        self.t_f, self.nu, self.turns = float(t_f_s), float(nu_m), float(turns)
        self.x0, self.y0, self.z0, self.h_scale, self.g = x0_m, y0_m, z0, h_scale, g
        self.climb_s = float(climb_s)
        self.duration_s = self.climb_s + self.t_f
        self.yaw_rad = float(yaw_rad)

    def height(self, s: float) -> tuple[float, float, float]:
        """h(s), dh/ds, d²h/ds² [m]."""
        k = self.h_scale / (1.0 + self.g / 2.0)
        return (self.z0 + 0.5 * self.g * s * s) * k, self.g * s * k, self.g * k

    def sample(self, t_s: float) -> Setpoint:
        if t_s < self.climb_s:
            h0 = self.height(0.0)[0]
            q, dq, ddq = _quintic(t_s / self.climb_s)
            c = self.climb_s
            return Setpoint(
                pos_ned_m=(self.x0, self.y0, -h0 * q),
                vel_ned_m_s=(0.0, 0.0, -h0 * dq / c),
                acc_ned_m_s2=(0.0, 0.0, -h0 * ddq / c**2),
                yaw_rad=self.yaw_rad,
                yaw_rate_rad_s=0.0,
            )
        s = min((t_s - self.climb_s) / self.t_f, 1.0)
        moving = t_s - self.climb_s < self.t_f
        w = 2.0 * math.pi * self.turns
        c, sn = math.cos(w * s), math.sin(w * s)
        nu = self.nu
        # d/ds and d²/ds² of ν s cos(ws), ν s sin(ws)
        dx = nu * (c - w * s * sn)
        dy = nu * (sn + w * s * c)
        ddx = nu * (-2.0 * w * sn - w * w * s * c)
        ddy = nu * (2.0 * w * c - w * w * s * sn)
        h, dh, ddh = self.height(s)
        k1 = 1.0 / self.t_f if moving else 0.0
        k2 = k1 * k1
        return Setpoint(
            pos_ned_m=(self.x0 + nu * s * c, self.y0 + nu * s * sn, -h),
            vel_ned_m_s=(dx * k1, dy * k1, -dh * k1),
            acc_ned_m_s2=(ddx * k2, ddy * k2, -ddh * k2),
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=0.0,
        )


class _BodyRotation(Trajectory):
    """Hold ``start_ned_m``; during [t_start, t_start + maneuver_s] attitude setpoints
    ``q = q_yaw(ψ0) ⊗ exp(axis · angle(τ)/2)`` with body-rate feed-forward
    ``axis · angle'(τ)`` and thrust ``thrust_to_weight · m g``; then hold again."""

    axis = np.array([1.0, 0.0, 0.0])

    def __init__(
        self,
        mass_kg: float = 1.0,
        gravity_m_s2: float = 9.81,
        start_ned_m=(0.0, 0.0, -15.0),
        t_start_s: float = 2.0,
        maneuver_s: float = 1.0,
        thrust_to_weight: float = 0.6,
        hold_s: float = 5.0,
        yaw_rad: float = 0.0,
    ):
        self.start = np.array(start_ned_m, dtype=float)
        self.t0, self.T = float(t_start_s), float(maneuver_s)
        self.thrust_n = float(thrust_to_weight) * mass_kg * gravity_m_s2
        self.duration_s = self.t0 + self.T + float(hold_s)
        self.yaw_rad = float(yaw_rad)
        h = 0.5 * self.yaw_rad
        self.q_yaw = np.array([math.cos(h), 0.0, 0.0, math.sin(h)])

    def angle(self, x: float) -> tuple[float, float]:  # pragma: no cover - abstract
        """Angle [rad] and d angle / dx at x in [0, 1]."""
        raise NotImplementedError

    def sample(self, t_s: float) -> Setpoint:
        x = (t_s - self.t0) / self.T
        if 0.0 <= x <= 1.0:
            a, da = self.angle(x)
            h = 0.5 * a
            q_rot = np.concatenate(([math.cos(h)], self.axis * math.sin(h)))
            q = _quat_mul(self.q_yaw, q_rot)
            return Setpoint.attitude(q, self.thrust_n, self.axis * (da / self.T))
        return Setpoint.position(
            self.start, np.zeros(3), np.zeros(3), yaw_rad=self.yaw_rad, yaw_rate_rad_s=0.0
        )

    def attitude_at(self, t_s: float) -> np.ndarray:
        """The attitude target at ``t_s`` (identity-yaw hold outside the maneuver)."""
        sp = self.sample(t_s)
        return sp.q_att if sp.is_attitude else self.q_yaw.copy()


class Flip(_BodyRotation):
    """A 360° roll: angle = 2π (x − sin(2πx)/2π), rate 0 at both ends, peak 4π/T."""

    def angle(self, x):
        return (
            2.0 * math.pi * (x - math.sin(2.0 * math.pi * x) / (2.0 * math.pi)),
            2.0 * math.pi * (1.0 - math.cos(2.0 * math.pi * x)),
        )


class PitchThrough90(_BodyRotation):
    """Pitch up through 90° to ``pitch_max_deg`` and back: angle = θ_max (1 − cos 2πx)/2.

    Where Euler angles break: past 90° the ZYX angles jump (θ folds back, φ and ψ jump by
    180°) and ``W(η)`` is singular at 90°.
    """

    axis = np.array([0.0, 1.0, 0.0])

    def __init__(
        self,
        pitch_max_deg: float = 120.0,
        maneuver_s: float = 1.2,
        thrust_to_weight: float = 0.5,
        start_ned_m=(0.0, 0.0, -30.0),
        **kw,
    ):
        self.pitch_max = math.radians(pitch_max_deg)
        super().__init__(
            maneuver_s=maneuver_s, thrust_to_weight=thrust_to_weight, start_ned_m=start_ned_m, **kw
        )

    def angle(self, x):
        return (
            0.5 * self.pitch_max * (1.0 - math.cos(2.0 * math.pi * x)),
            math.pi * self.pitch_max * math.sin(2.0 * math.pi * x),
        )


class YawThrough180(Trajectory):
    """Hover at ``start_ned_m`` while the heading goes from ``yaw0_deg`` by ``sweep_deg``
    (quintic), through ±180°; ``yaw_rad`` is reported wrapped to [−π, π)."""

    def __init__(
        self,
        yaw0_deg: float = 120.0,
        sweep_deg: float = 120.0,
        t_start_s: float = 1.0,
        sweep_s: float = 4.0,
        start_ned_m=(0.0, 0.0, -5.0),
        hold_s: float = 3.0,
    ):
        self.y0, self.dy = math.radians(yaw0_deg), math.radians(sweep_deg)
        self.t0, self.T = float(t_start_s), float(sweep_s)
        self.start = np.array(start_ned_m, dtype=float)
        self.duration_s = self.t0 + self.T + float(hold_s)

    def sample(self, t_s: float) -> Setpoint:
        s, ds, _ = _quintic((t_s - self.t0) / self.T)
        return Setpoint.position(
            self.start,
            np.zeros(3),
            np.zeros(3),
            yaw_rad=_wrap(self.y0 + self.dy * s),
            yaw_rate_rad_s=self.dy * ds / self.T,
        )


# ---------------------------------------------------------------------------- waypoints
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


def square_mission(
    side_m: float = 20.0,
    altitude_m: float = 10.0,
    cruise_m_s: float = 5.0,
    acceptance_m: float = 2.0,
    **kw,
) -> WaypointPath:
    """The mission benchmark: round a square (north, east, south, west) back to the start,
    starting hovering at the first corner (origin) at ``altitude_m``."""
    z = -altitude_m
    pts = [(0.0, 0.0, z), (side_m, 0.0, z), (side_m, side_m, z), (0.0, side_m, z), (0.0, 0.0, z)]
    return WaypointPath(pts, cruise_m_s=cruise_m_s, acceptance_m=acceptance_m, **kw)


class WithoutAcceleration(Trajectory):
    """``trajectory`` with its acceleration feed-forward removed (position + velocity
    references only, as the thesis' type-0 laws use them)."""

    def __init__(self, trajectory: Trajectory):
        self.inner = trajectory
        self.duration_s = trajectory.duration_s
        self.start_on_ground = trajectory.start_on_ground

    def sample(self, t_s: float) -> Setpoint:
        sp = self.inner.sample(t_s)
        if not sp.is_attitude:
            sp.acc_ned_m_s2 = np.full(3, NAN)
        return sp


TRAJECTORIES: dict[str, Callable[..., Trajectory]] = {
    "hover": Hover,
    "step": Step,
    "circle": Circle,
    "figure8": FigureEight,
    "spiral": Spiral,
    "flip": Flip,
    "pitch90": PitchThrough90,
    "yaw180": YawThrough180,
    "square": square_mission,
}


def make_trajectory(name: str, **kw) -> Trajectory:
    """A trajectory from the registry; ``kw`` go to its constructor.

    Unknown keywords for that trajectory are dropped if they are ``mass_kg`` or
    ``gravity_m_s2`` (so a caller may always pass the airframe's), refused otherwise.
    """
    try:
        factory = TRAJECTORIES[name]
    except KeyError:
        raise ValueError(f"unknown trajectory {name!r}; known: {', '.join(TRAJECTORIES)}") from None
    params = inspect.signature(factory).parameters
    takes_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    if not takes_kw or name == "square":
        for soft in ("mass_kg", "gravity_m_s2"):
            if soft in kw and soft not in params:
                kw.pop(soft)
    return factory(**kw)
