"""The closed-loop modes of the quaternion law about hover, continuous and as flown.

Small-angle model of one horizontal axis (x, and the tilt θ that accelerates it), the
quaternion law's cascade (fc/control/quaternion.py, thesis eqs. 3.22-3.23)::

    x'' = −g θ                              thrust m g tilted by θ (nose down: θ < 0 -> +x)
    θ_d = (K_p,trs x + K_d,trs x') / (m g)  the tilt that makes F_d (position loop)
    I θ'' = −K_p,rot (θ − θ_d) − K_d,rot θ' the attitude loop (no tilt-rate feed-forward)

Continuous: the eigenvalues of that 4-state system. As flown: the position law runs every
``1/pos_rate`` s and holds θ_d, the attitude law every ``1/att_rate`` s and holds the torque,
and the rigid body integrates exactly in between (zero-order holds on the base tick, the
order of fc/tasks.py: attitude before position within a tick); the modes are the logarithms
of the eigenvalues of the map over one position period.

With the thesis' Table 1 (m = 1 kg, I = 0.2 kg m², K_p,trs = 10, K_d,trs = 2, K_p,rot = 30,
K_d,rot = 5) the cascade leaves a weakly damped pair: 0.531 Hz, ζ = 0.026 continuous, and
ζ = 0.015 (time constant 19.9 s) with the 100 Hz position loop and 500 Hz attitude loop —
the oscillation the spiral flights show (docs/CONTROL.md). The translation loop alone
(s² + 2 s + 10: ζ = 0.32) and the attitude loop alone (ζ = 1.0) are both well damped; the
mode is their coupling through the tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class Mode:
    """One eigenvalue ``s`` [1/s] with its frequency [Hz], damping ratio and time constant [s]."""

    s: complex

    @property
    def freq_hz(self) -> float:
        return abs(self.s.imag) / (2.0 * math.pi)

    @property
    def zeta(self) -> float:
        return -self.s.real / abs(self.s)

    @property
    def time_constant_s(self) -> float:
        return -1.0 / self.s.real if self.s.real < 0 else math.inf


def _gains(airframe, gains: dict) -> tuple[float, float, float, float, float, float]:
    return (airframe.mass_kg, airframe.gravity_m_s2, float(gains["kp_trs"]),
            float(gains["kd_trs"]), float(gains["kp_rot"]), float(gains["kd_rot"]))


def continuous_modes(airframe, gains: dict, axis: int = 1) -> list[Mode]:
    """Eigenvalues of the continuous cascade (module docstring), slowest-damped first;
    ``axis`` 1 = pitch (x motion), 0 = roll (y motion)."""
    m, g, kp, kd, kpr, kdr = _gains(airframe, gains)
    inertia = float(airframe.inertia_kg_m2[axis, axis])
    a = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -g, 0.0], [0.0, 0.0, 0.0, 1.0],
                  [kpr * kp / (m * g * inertia), kpr * kd / (m * g * inertia), -kpr / inertia,
                   -kdr / inertia]])
    return sorted((Mode(complex(s)) for s in np.linalg.eigvals(a)), key=lambda md: md.zeta)


def sampled_modes(airframe, gains: dict, base_rate_hz: int = 1000, att_rate_hz: int = 500,
                  pos_rate_hz: int = 100, axis: int = 1) -> list[Mode]:
    """The modes as the flight controller flies them (module docstring), slowest-damped
    first (only the oscillatory and stable-real ones that the period map resolves)."""
    m, g, kp, kd, kpr, kdr = _gains(airframe, gains)
    inertia = float(airframe.inertia_kg_m2[axis, axis])
    dt = 1.0 / base_rate_hz
    att_every, pos_every = base_rate_hz // att_rate_hz, base_rate_hz // pos_rate_hz
    # z = [x, v, θ, ω, θ_d (held), τ (held)]
    ac = np.zeros((5, 5))
    ac[0, 1], ac[1, 2], ac[2, 3], ac[3, 4] = 1.0, -g, 1.0, 1.0 / inertia
    e = expm(ac * dt)  # exact step of [x, v, θ, ω] with τ (the 5th state) held
    step = np.eye(6)
    step[:4, :4], step[:4, 5] = e[:4, :4], e[:4, 4]
    period = np.eye(6)
    for k in range(pos_every):
        t = np.eye(6)
        if k % att_every == 0:  # attitude law (first in the tick)
            u = np.eye(6)
            u[5, :] = 0.0
            u[5, 2], u[5, 3], u[5, 4] = -kpr, -kdr, kpr
            t = u @ t
        if k % pos_every == 0:  # position law, after attitude: θ_d for the next run
            u = np.eye(6)
            u[4, :] = 0.0
            u[4, 0], u[4, 1] = kp / (m * g), kd / (m * g)
            t = u @ t
        period = step @ t @ period
    lam = np.linalg.eigvals(period)
    lam = lam[np.abs(lam) > 1e-12]
    modes = [Mode(complex(np.log(lam_i.astype(complex)) * pos_rate_hz)) for lam_i in lam]
    return sorted(modes, key=lambda md: md.zeta)
