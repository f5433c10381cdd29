"""Mixer: collective thrust and body torque -> rotor speed commands, with saturation priorities.

The airframe's allocation matrix maps squared rotor speeds to the wrench,
``[T, τ_x, τ_y, τ_z] = A Ω²``; the mixer inverts it (``M = pinv(A)``, exact for the
quad frames) in ``Ω²`` space, where the limits are ``[Ω_min², Ω_max²]`` per rotor.

Saturation priority (docs/CONVENTIONS.md: collective thrust and roll/pitch before yaw, as PX4
and ArduPilot)::

    w = (M[:,0] T − shift)  +  α (M[:,1] τ_x + M[:,2] τ_y)  +  β M[:,3] τ_z

1. thrust: ``T`` is clamped to what four rotors can give with equal speeds;
2. roll/pitch, scaled together (the torque direction is kept): if their spread does not
   fit between the limits, ``α`` scales it to fit; if rotors then exceed the top limit,
   the collective is lowered by the excess (``shift``), as PX4's mixer does without
   air-mode; if rotors fall below the bottom limit, ``α`` is reduced (the collective is
   not raised: no air-mode);
3. yaw: the largest ``β ∈ [0, 1]`` in what remains; yaw is given up first, as in PX4's
   and ArduPilot's mixers.

So the collective is kept except at the top end, where attitude wins: keeping it there
(the literal priority) leaves no roll/pitch authority at full thrust, and a flip recovery
that asks for full thrust then loses the attitude (tests/control/test_mixer.py and the
flip test show both). ``saturated`` is set when anything is cut. The kernel is compiled with
``sim._jit.njit``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim._jit import njit


@dataclass
class MixerOutput:
    """Result of :meth:`Mixer.mix`.

    Attributes
    ----------
    rotor_cmd_rad_s : ndarray (4,)
        Rotor speed commands [rad/s], motor order of the frame, within the limits.
    saturated : bool
        Thrust, roll/pitch or yaw had to be cut.
    thrust_n : float
        Collective thrust the commands produce (at steady motor speed) [N].
    torque_frd_nm : ndarray (3,)
        Body torque the commands produce [N m].
    rp_scale, yaw_scale : float
        The α, β of the module docstring (1 = not cut).
    """

    rotor_cmd_rad_s: np.ndarray
    saturated: bool
    thrust_n: float
    torque_frd_nm: np.ndarray
    rp_scale: float = 1.0
    yaw_scale: float = 1.0


@njit
def _fit(base, d, scale, lo, hi):
    """Largest s in [0, 1] with lo <= base + s (scale d) <= hi for all 4 rotors (``scale
    d`` taken element by element: no array for it)."""
    s = 1.0
    for i in range(4):
        di = scale * d[i]
        if di > 0.0:
            room = (hi - base[i]) / di
        elif di < 0.0:
            room = (lo - base[i]) / di
        else:
            continue
        s = min(s, room)
    return max(s, 0.0)


@njit
def mix_kernel(thrust, tx, ty, tz, m, a, lo, hi, rotor_out, out):
    """Rotor commands into ``rotor_out[0:4]``; ``out[0:4]`` wrench produced, ``out[4:6]``
    α, β; ``out[6:14]`` the collective and differential squared speeds it works in (no
    array allocated: the flight loop mixes at 500 Hz, and an allocation costs more than
    this arithmetic).

    Returns 1 if saturated, else 0.
    """
    sat = 0
    # 1. collective thrust within what equal rotor speeds can give
    t_lo, t_hi = 0.0, math.inf
    for i in range(4):
        if m[i, 0] > 0.0:
            t_lo = max(t_lo, lo / m[i, 0])
            t_hi = min(t_hi, hi / m[i, 0])
    t = thrust
    if t < t_lo:
        t = t_lo
        if thrust < t_lo * (1.0 - 1e-12):
            sat = 1
    elif t > t_hi:
        t, sat = t_hi, 1
    base, d = out[6:10], out[10:14]
    for i in range(4):
        base[i] = m[i, 0] * t
        d[i] = m[i, 1] * tx + m[i, 2] * ty
    # 2. roll/pitch: fit the span, give up collective at the top, scale at the bottom
    dmin, dmax = math.inf, -math.inf
    for i in range(4):
        dmin = min(dmin, d[i])
        dmax = max(dmax, d[i])
    alpha = 1.0
    if dmax - dmin > hi - lo:
        alpha = (hi - lo) / (dmax - dmin)
    top = -math.inf
    for i in range(4):
        top = max(top, base[i] + alpha * d[i])
    if top > hi:  # lower the collective rather than lose roll/pitch (PX4 without air-mode)
        shift = top - hi
        sat = 1
        for i in range(4):
            base[i] -= shift
    alpha *= _fit(base, d, alpha, lo, hi)
    for i in range(4):
        base[i] += alpha * d[i]
        d[i] = m[i, 3] * tz
    # 3. yaw in what is left
    beta = _fit(base, d, 1.0, lo, hi)
    if alpha < 1.0 or beta < 1.0:
        sat = 1
    for i in range(4):
        w2 = min(max(base[i] + beta * d[i], lo), hi)
        base[i] = w2
        rotor_out[i] = math.sqrt(w2)
    for r in range(4):
        out[r] = a[r, 0] * base[0] + a[r, 1] * base[1] + a[r, 2] * base[2] + a[r, 3] * base[3]
    out[4] = alpha
    out[5] = beta
    return sat


class Mixer:
    """Inverse allocation with rotor-speed limits and saturation priorities.

    Parameters
    ----------
    airframe : sim.airframe.Airframe
        Allocation matrix and rotor speed limits.

    Examples
    --------
    >>> from sim.airframe import load_airframe
    >>> af = load_airframe("x500")
    >>> out = Mixer(af).mix(af.mass_kg * af.gravity_m_s2, np.zeros(3))
    >>> bool(np.allclose(out.rotor_cmd_rad_s, af.hover_rotor_speed_rad_s))
    True
    """

    def __init__(self, airframe):
        self.airframe = airframe
        self.allocation = np.array(airframe.allocation_matrix, dtype=np.float64)
        self.inverse = np.linalg.pinv(self.allocation)
        self.lo = float(airframe.rotor_speed_min_rad_s) ** 2
        self.hi = float(airframe.rotor_speed_max_rad_s) ** 2
        self._out = np.empty(14)  # (mix_kernel's out: the wrench, α, β, its scratch)

    def mix(self, thrust_n: float, torque_frd_nm) -> MixerOutput:
        """Rotor speed commands for a collective thrust [N] and body torque FRD [N m]."""
        rotor = np.empty(4)
        sat = self.mix_into(thrust_n, torque_frd_nm, rotor)
        out = self._out
        return MixerOutput(rotor, sat, float(out[0]), out[1:4].copy(), float(out[4]),
                           float(out[5]))

    def mix_into(self, thrust_n: float, torque_frd_nm, rotor_cmd_rad_s: np.ndarray) -> bool:
        """:meth:`mix` writing the rotor commands into ``rotor_cmd_rad_s`` (float64, 4);
        returns whether it saturated. The motors task's path: it runs at the attitude
        rate, where building a MixerOutput cost more than the mixing."""
        tx, ty, tz = (torque_frd_nm if type(torque_frd_nm) is np.ndarray
                      else np.asarray(torque_frd_nm, dtype=np.float64)).tolist()
        return bool(mix_kernel(float(thrust_n), tx, ty, tz, self.inverse, self.allocation,
                               self.lo, self.hi, rotor_cmd_rad_s, self._out))
