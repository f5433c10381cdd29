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
``spiral``     the thesis' eq. 3.1 (docs/CONTROL.md), after a climb from the ground
``flip``       360° roll (attitude setpoints + body-rate feed-forward), then hold
``pitch90``    pitch up through 90° to ``pitch_max`` and back (Euler angles break), hold
``yaw180``     hover while the heading sweeps through ±180° (yaw wrap)
``square``     :class:`fc.waypoints.WaypointPath` round a square (the mission benchmark)
=============  ===================================================================

:class:`fc.waypoints.WaypointPath`, what missions fly, lives with the navigator in
fc/waypoints.py (the emulator needs it; nothing in fc/ outside fc/lab needs these).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable

import numpy as np

from fc.control.setpoint import Setpoint
from fc.waypoints import Trajectory, WaypointPath
from sim import quat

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


def hermite5(p0, v0, a0, p1, v1, a1, duration_s: float) -> np.ndarray:
    """Coefficients ``c`` (axes, 6) of the quintic ``p(t) = Σ c_k t^k`` on ``[0, T]`` that
    leaves ``p0, v0, a0`` and arrives at ``p1, v1, a1``: the junction of two pieces is then
    continuous in position, velocity and acceleration."""
    t = float(duration_s)
    m = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                  [1, t, t**2, t**3, t**4, t**5], [0, 1, 2 * t, 3 * t**2, 4 * t**3, 5 * t**4],
                  [0, 0, 2, 6 * t, 12 * t**2, 20 * t**3]], dtype=float)
    rhs = np.array([p0, v0, a0, p1, v1, a1], dtype=float)  # (6, axes)
    return np.linalg.solve(m, rhs).T


def poly5(c: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration of :func:`hermite5`'s polynomial at ``t_s``."""
    t = float(t_s)
    p = ((((c[:, 5] * t + c[:, 4]) * t + c[:, 3]) * t + c[:, 2]) * t + c[:, 1]) * t + c[:, 0]
    v = (((5 * c[:, 5] * t + 4 * c[:, 4]) * t + 3 * c[:, 3]) * t + 2 * c[:, 2]) * t + c[:, 1]
    a = ((20 * c[:, 5] * t + 12 * c[:, 4]) * t + 6 * c[:, 3]) * t + 2 * c[:, 2]
    return p, v, a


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
        # the arrays built directly (Setpoint.of_floats: the constructor's coercion is
        # a third of the setpoint's cost); the flight controller validates it on entry
        return Setpoint.of_floats(*self.sample_floats(t_s))

    def sample_floats(self, t_s: float) -> tuple:
        """:meth:`sample`'s fields as floats: ``(pos, vel, acc, yaw, yaw_rate)``, the
        vectors as 3-tuples (``Setpoint.of_floats``' arguments)."""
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
        x, y = self.xy.tolist()
        return (x, y, z), (0.0, 0.0, vz), (0.0, 0.0, az), self.yaw_rad, 0.0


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


class _RampedCurve(Trajectory):
    """A closed curve about ``center_ned_m`` traced at phase rate ``omega`` rad/s, ramped in
    over ``ramp_s`` (``_RampedPhase``) and held still after ``duration_s``; a subclass gives
    the curve's offset from the centre and its first two derivatives (``_curve``)."""

    def __init__(self, omega: float, center_ned_m, ramp_s: float, duration_s: float,
                 yaw_rad: float):
        self.center = np.array(center_ned_m, dtype=float)
        self.phase = _RampedPhase(omega, ramp_s)
        self.duration_s = float(duration_s)
        self.yaw_rad = float(yaw_rad)

    def _curve(self, ph: float, dph: float, ddph: float) -> tuple[tuple, tuple, tuple]:
        """Offset [m], velocity [m/s] and acceleration [m/s²] at phase ``ph`` and its rates."""
        raise NotImplementedError

    def sample(self, t_s: float) -> Setpoint:
        # (the arrays built directly, Setpoint.of_floats, validated by the flight
        # controller on entry)
        return Setpoint.of_floats(*self.sample_floats(t_s))

    def sample_floats(self, t_s: float) -> tuple:
        """:meth:`sample`'s fields as floats: ``(pos, vel, acc, yaw, yaw_rate)``, the
        vectors as 3-tuples (``Setpoint.of_floats``' arguments)."""
        if t_s > self.duration_s:
            ph = self.phase(self.duration_s)[0]
            dph = ddph = 0.0
        else:
            ph, dph, ddph = self.phase(t_s)
        (ox, oy, oz), vel, acc = self._curve(ph, dph, ddph)
        cx, cy, cz = self.center.tolist()
        # (float sums: the same doubles as the array sum ``center + offset``)
        return (cx + ox, cy + oy, cz + oz), vel, acc, self.yaw_rad, 0.0


class Circle(_RampedCurve):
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
        super().__init__(speed_m_s / self.r, center_ned_m, ramp_s, duration_s, yaw_rad)

    def _curve(self, ph, dph, ddph):
        c, s, r = math.cos(ph), math.sin(ph), self.r
        return ((r * c, r * s, 0.0), (-r * s * dph, r * c * dph, 0.0),
                (-r * s * ddph - r * c * dph**2, r * c * ddph - r * s * dph**2, 0.0))


class FigureEight(_RampedCurve):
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
        super().__init__(2.0 * math.pi / period_s, center_ned_m, ramp_s, duration_s, yaw_rad)

    def _curve(self, ph, dph, ddph):
        a = self.a
        s1, c1, s2, c2 = math.sin(ph), math.cos(ph), math.sin(2 * ph), math.cos(2 * ph)
        return ((a * s1, 0.5 * a * s2, 0.0), (a * c1 * dph, a * c2 * dph, 0.0),
                (a * (c1 * ddph - s1 * dph**2), a * (c2 * ddph - 2.0 * s2 * dph**2), 0.0))


def eq_3_10_heading(r_ned_m, v_ned_m_s, a_ned_m_s2) -> tuple[float, float]:
    """The thesis' eq. 3.10 taken as a heading, ``ψ = acos(r·ṙ / (|r||ṙ|))`` [rad], and its
    time derivative [rad/s] from ``ṙ`` and ``r̈``; (0, 0) where it is not defined (r or ṙ
    zero, or r ∥ ṙ, where acos has no derivative)."""
    r, v, a = (np.asarray(x, dtype=float) for x in (r_ned_m, v_ned_m_s, a_ned_m_s2))
    nr, nv = float(np.linalg.norm(r)), float(np.linalg.norm(v))
    if nr == 0.0 or nv == 0.0:
        return 0.0, 0.0
    u = float(r @ v)
    c = u / (nr * nv)
    if abs(c) >= 1.0:
        return (0.0 if c > 0 else math.pi), 0.0
    # c = u/(|r||v|): ċ = u̇/(|r||v|) − c (|r|˙/|r| + |v|˙/|v|), u̇ = |v|² + r·a,
    # |r|˙ = u/|r|, |v|˙ = v·a/|v|
    du = nv * nv + float(r @ a)
    dc = du / (nr * nv) - c * (u / (nr * nr) + float(v @ a) / (nv * nv))
    return math.acos(c), -dc / math.sqrt(1.0 - c * c)


class Spiral(Trajectory):
    """The thesis' spiral, eq. 3.1 as read in docs/CONTROL.md, after a climb from the ground.

    With ``s = (t − climb_s) / t_f`` in [0, 1]::

        x = x0 + ν s cos(2π ω̄ s),  y = y0 + ν s sin(2π ω̄ s)
        h = (z0 + ½ g s²) · h_scale / (1 + g/2)          z_NED = −h

    t_f = 400 s, ν = 8 m, ω̄ = 5 turns, x0 = y0 = 0.1 m, z0 = 2, h_scale = 15, g = 9.81
    (h goes 5.08 m -> 17.5 m). Before it, a climb of ``climb_s`` (40 s, the thesis'
    "elevation" phase) from rest on the ground at (x0, y0) to the spiral's start: a quintic
    (:func:`hermite5`) that arrives with the spiral's own velocity (ν/t_f = 0.02 m/s north)
    and acceleration, so the junction is continuous. (A climb that ends at rest, as the
    thesis' two phases read literally, steps the reference velocity by 0.02 m/s at 40 s,
    which sets off the weakly damped mode of Table 1's gains: docs/CONTROL.md.)

    ``yaw="thesis"`` replaces the fixed heading ``yaw_rad`` by the thesis' eq. 3.10,
    ``ψ_d = acos(r_d·ṙ_d / (|r_d||ṙ_d|))`` on the reference's NED position from home and its
    velocity (yaw rate: its closed-form time derivative), with two treatments where it is
    not defined or not continuous: over the first ``yaw_ramp_s`` it is multiplied by the
    quintic 0 -> 1 the climbs use (eq. 3.10 starts at ~90.5°, a heading step on the
    ground, from the vehicle's heading 0), and after the spiral's end, where ṙ_d = 0, the
    heading is held at its value on arrival.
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
        yaw: str = "fixed",
        yaw_ramp_s: float = 5.0,
    ):
        if yaw not in ("fixed", "thesis"):
            raise ValueError(f"spiral yaw must be 'fixed' or 'thesis', not {yaw!r}")
        if not yaw_ramp_s > 0.0:
            raise ValueError(f"spiral yaw_ramp_s must be > 0, not {yaw_ramp_s!r}")
        self.yaw, self.yaw_ramp_s = yaw, float(yaw_ramp_s)
        self.t_f, self.nu, self.turns = float(t_f_s), float(nu_m), float(turns)
        self.x0, self.y0, self.z0, self.h_scale, self.g = x0_m, y0_m, z0, h_scale, g
        self.climb_s = float(climb_s)
        self.duration_s = self.climb_s + self.t_f
        self.yaw_rad = float(yaw_rad)
        if self.climb_s > 0.0:
            start = self._spiral(0.0)
            self._climb = hermite5((self.x0, self.y0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                   start.pos_ned_m, start.vel_ned_m_s, start.acc_ned_m_s2,
                                   self.climb_s)

    def height(self, s: float) -> tuple[float, float, float]:
        """h(s), dh/ds, d²h/ds² [m]."""
        k = self.h_scale / (1.0 + self.g / 2.0)
        return (self.z0 + 0.5 * self.g * s * s) * k, self.g * s * k, self.g * k

    def sample(self, t_s: float) -> Setpoint:
        if t_s < self.climb_s:
            p, v, a = poly5(self._climb, max(t_s, 0.0))
            sp = Setpoint(pos_ned_m=p, vel_ned_m_s=v, acc_ned_m_s2=a, yaw_rad=self.yaw_rad,
                          yaw_rate_rad_s=0.0)
        else:
            sp = self._spiral(t_s - self.climb_s)
        if self.yaw == "thesis":
            if t_s >= self.duration_s:  # ṙ_d = 0: hold the heading of the last moving instant
                end = self._spiral(math.nextafter(self.t_f, 0.0))
                psi, _ = eq_3_10_heading(end.pos_ned_m, end.vel_ned_m_s, end.acc_ned_m_s2)
                dpsi = 0.0
            else:
                psi, dpsi = eq_3_10_heading(sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2)
            # the quintic ramp from the vehicle's heading 0 on the ground
            s, ds, _ = _quintic(max(t_s, 0.0) / self.yaw_ramp_s)
            sp.yaw_rad = s * psi
            sp.yaw_rate_rad_s = s * dpsi + ds / self.yaw_ramp_s * psi
        return sp

    def _spiral(self, t_s: float) -> Setpoint:
        """The spiral ``t_s`` after its start (held at its end after t_f)."""
        s = min(t_s / self.t_f, 1.0)
        moving = t_s < self.t_f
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
            q = quat.multiply(self.q_yaw, q_rot)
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
            yaw_rad=quat.wrap_pi(self.y0 + self.dy * s),
            yaw_rate_rad_s=self.dy * ds / self.T,
        )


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
