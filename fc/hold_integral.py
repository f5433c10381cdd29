"""Horizontal position-error integral, applied as a setpoint correction outside the laws.

Why. Neither control law (docs/CONTROL.md) has integral action. On the EKF a horizontal
accelerometer bias cannot be told from tilt in hover (both read as the same body-x/y
specific force until the vehicle yaws or changes its thrust), so the estimated attitude is
off by ``b / g`` and the law, levelling the *estimated* attitude, holds a true tilt that
pushes it off the point by ``m b / k_p`` for good (the accelerometer's turn-on bias,
SIM_ACC_B0, ~0.2 m/s² per axis: up to ~0.1 m); a steady wind's drag does the same.
PX4's position controller removes such offsets with a velocity-error integrator
(mc_pos_control PositionControl.cpp, ``MPC_XY_VEL_I_ACC``: "allows to eliminate steady
state errors in disturbances like wind").

What. Each position step, while a law flies the vehicle in position or velocity mode::

    i  += (p_sp − p) Δt                     (north, east; frozen while the mixer saturates)
    a_ff = a_ff,sp + FC_XY_POS_I · i        (clamped to A_MAX_M_S2)

the law receiving the setpoint with this acceleration feed-forward, which both laws take
as the setpoint's ``acc_ned_m_s2`` (fc/control/setpoint.py): the laws' own equations are
unchanged, they fly a corrected setpoint. In PX4's cascade (velocity setpoint
``MPC_XY_P (p_sp − p)``, integrated with ``MPC_XY_VEL_I_ACC``) a held position error is
integrated with ``MPC_XY_P · MPC_XY_VEL_I_ACC = 0.95 · 0.4 = 0.38`` m/s² per m s, and the
integrator's pole sits near ``0.38 / 1.71 = 0.22`` 1/s (1.71 1/s²: PX4's effective
position stiffness ``MPC_XY_P · MPC_XY_VEL_P_ACC``). The laws here are stiffer (the x500's
quaternion law ``k_p / m = 9`` 1/s²), so the default ``FC_XY_POS_I = 2.0`` 1/s³ puts the
pole at the same place (``2.0 / 9 = 0.22`` 1/s; ``s³ + 5.4 s² + 9 s + 2`` is stable).

When. Only on the EKF: with the truth estimator (``FC_EST_TYPE = 0``, the thesis
comparison and the exact-number tests) there is no estimate error to integrate away and
the laws fly exactly as written; ``FC_XY_POS_I = 0`` turns it off on the EKF too. The
integral restarts whenever the laws (re)start flying the vehicle (engage after takeoff,
a landing) and in attitude or acceleration-only setpoints it is held and not applied.
"""

from __future__ import annotations

import math

import numpy as np

from fc.control.setpoint import Setpoint
from sim._jit import njit

NAN = math.nan

#: the largest correction [m/s²] (anti-windup): 0.3 g, ~17° of tilt, beyond the drag of a
#: 15 m/s wind on the x500 (1.9 m/s²) plus a 3-sigma turn-on bias (0.6 m/s²)
A_MAX_M_S2 = 0.3 * 9.80665


@njit
def _apply_kernel(sp_pos, sp_vel, sp_acc, sp_thrust, pos_ned_m, gain_1_s3, dt_s, saturated,
                  state, f_pos, f_vel, f_acc) -> bool:
    """:meth:`XYIntegral.apply`'s step (``gain_1_s3`` > 0) on the setpoint's arrays:
    integrates into ``state`` (∫ north, east; the correction north, east) and writes the
    corrected position, velocity and acceleration into ``f_*``. False (nothing written,
    the state held) for a setpoint without a horizontal position or velocity, or with a
    thrust (attitude, acceleration-only)."""
    px, py = sp_pos[0], sp_pos[1]
    have_pos = not (math.isnan(px) or math.isnan(py))
    have_vel = not (math.isnan(sp_vel[0]) or math.isnan(sp_vel[1]))
    if not (have_pos or have_vel) or not math.isnan(sp_thrust):
        return False
    i0, i1 = state[0], state[1]
    if have_pos and not saturated:
        i0 += (px - pos_ned_m[0]) * dt_s
        i1 += (py - pos_ned_m[1]) * dt_s
    ax, ay = gain_1_s3 * i0, gain_1_s3 * i1
    norm = math.sqrt(ax * ax + ay * ay)
    if norm > A_MAX_M_S2:  # clamp the state too, so it unwinds at once
        scale = A_MAX_M_S2 / norm
        ax, ay = ax * scale, ay * scale
        i0, i1 = ax / gain_1_s3, ay / gain_1_s3
    state[0], state[1], state[2], state[3] = i0, i1, ax, ay
    acc_n, acc_e = sp_acc[0], sp_acc[1]
    if math.isnan(acc_n) or math.isnan(acc_e):
        acc_n = acc_e = 0.0
    for k in range(3):
        f_pos[k] = sp_pos[k]
        f_vel[k] = sp_vel[k]
    f_acc[0], f_acc[1], f_acc[2] = acc_n + ax, acc_e + ay, sp_acc[2]
    return True


class XYIntegral:
    """The integral state and its application (see the module docstring)."""

    def __init__(self) -> None:
        #: the kernel's state: ∫ (p_sp − p) dt north, east [m s], then the acceleration
        #: last applied north, east [m/s²] (views below)
        self._state = np.zeros(4)
        self.i_ne_m_s = self._state[0:2]
        self.correction_ne_m_s2 = self._state[2:4]
        self._held = False  # True once apply integrated since the last reset (state nonzero)
        #: the setpoint :meth:`apply` returns, rewritten in place by each call (a new
        #: one per position step cost ~0.9 µs more); q_att, thrust, body rates stay NaN
        self._flown = Setpoint.of_floats((NAN,) * 3, (NAN,) * 3, (NAN,) * 3, NAN, NAN)

    def reset(self) -> None:
        self.i_ne_m_s[:] = 0.0
        self.correction_ne_m_s2[:] = 0.0
        self._held = False  # the state is zero

    def apply(self, sp: Setpoint, pos_ned_m, gain_1_s3: float, dt_s: float,
              saturated: bool) -> Setpoint:
        """The setpoint to fly: ``sp`` with the integral's acceleration added (``sp``
        itself when nothing applies; ``sp`` is never modified). The corrected setpoint is
        the integral's own, rewritten by the next call: fly it, do not keep it."""
        if gain_1_s3 <= 0.0:
            if self._held:  # (off: the state zeroed once, not every step)
                self.reset()
            return sp
        self._held = True
        f = self._flown
        # one kernel call (the arithmetic on Python floats was ~3 of the position task's
        # ~4.4 µs on the EKF, at 100 Hz)
        if not _apply_kernel(sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, sp.thrust_n,
                             pos_ned_m, gain_1_s3, dt_s, saturated, self._state,
                             f.pos_ned_m, f.vel_ned_m_s, f.acc_ned_m_s2):
            return sp  # attitude or acceleration-only setpoint: held, not applied
        f.yaw_rad, f.yaw_rate_rad_s = float(sp.yaw_rad), float(sp.yaw_rate_rad_s)
        return f
