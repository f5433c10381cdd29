"""Quaternion state-feedback controller, thesis section 3.3 (eqs. 3.13-3.25), in NED/FRD.

Position loop (held between its ticks)::

    F_d  = m (a_ref − g e3) − K_p,trs e_p − K_d,trs e_v          e_p = p − p_ref, e_v = v − v_ref
    b3_d = −F_d / |F_d|                                          desired body z (down) axis
    q_d  = q_tilt(e3 → b3_d) ⊗ q_yaw(ψ_d)                        eq. 3.17
    ω_d  = [0, 0, ψ'_d]  (desired body frame)                    yaw-rate feed-forward

Attitude loop::

    q_e = q_d* ⊗ q,  flipped to w >= 0 (the short way round)     eq. 3.13
    λ_e = 2 ln q_e  (atan2 form, sim.quat.log_vector)            eq. 3.25
    τ   = −K_p,rot λ_e − K_d,rot (ω − ω_d) + ω × I ω             eq. 3.23
    T   = −F_d · b3   (F_d on the current thrust axis, >= 0)

Rate mode (``Setpoint.rates``: body rates ω_d FRD + thrust, PX4's Acro) uses the same
attitude-loop law with the attitude error removed (q_e = 1, λ_e = 0, ω_d in the current
body frame)::

    τ = −K_d,rot (ω − ω_d) + ω × I ω,   T = thrust_n

so on the rigid body (I ω' = τ − ω × I ω) each axis of a diagonal I is first order,
I ω' = −K_d,rot (ω − ω_d), time constant I_ii / K_d,rot (no integral: a torque disturbance
leaves a rate error τ_d / K_d,rot, the law's own stiffness; PX4's rate loop has an
integrator, the thesis law has none and this does not add one).

The thesis' K matrices are diagonal; here the horizontal and vertical translation gains,
and the roll/pitch and yaw rotation gains, may differ (thesis Table 1 has them equal).
Translation errors in position mode are masked per axis group by the setpoint
(:mod:`fc.control.setpoint`): velocity mode feeds back no position error, acceleration mode
neither. In attitude mode (``q_att`` + ``thrust_n``) the target is used as given, with the
body-rate feed-forward; a 360° flip is a valid setpoint (no singularity anywhere).

Choices beyond the thesis (PX4 does the same): the desired thrust axis is tilted at most
``tilt_max`` from vertical in position modes (horizontal direction kept), and the thrust
is clamped to ``[0, airframe.max_thrust_n]``. The thrust axis is computed from F_d with its
upward component at least 0.1 m g (PX4's minimum thrust), so a demand to accelerate down
faster than gravity gives a level attitude and zero thrust instead of turning the vehicle
over (the thesis' law, taken literally, would fly inverted to push down).

Both loops are numba kernels doing scalar arithmetic (``sim._jit.njit``).
"""

from __future__ import annotations

import math

import numpy as np

from fc.control.base import ControllerBase, rotor_thrust_n
from fc.control.setpoint import (
    MODE_ATTITUDE,
    MODE_RATE,
    REF,
    ControlOutput,
    Setpoint,
    refusal,
    resolve_setpoint,
)
from sim._jit import njit
from sim.layout import STATE, STATE_SLICES, layout, span
from sim.quat import (
    heading_of,
    log_vector_t,
    multiply_t,
    rotate_t,
)

# Packed constants and gains (one float64 vector for the kernels).
GAINS = layout(
    "QuatGains",
    mass_kg=1,
    gravity_m_s2=1,
    kp_xy=1,  # K_p,trs horizontal [N/m]
    kp_z=1,  # K_p,trs vertical [N/m]
    kd_xy=1,  # K_d,trs horizontal [N s/m]
    kd_z=1,  # K_d,trs vertical [N s/m]
    kpr_xy=1,  # K_p,rot roll/pitch [N m/rad]
    kpr_z=1,  # K_p,rot yaw [N m/rad]
    kdr_xy=1,  # K_d,rot roll/pitch [N m s/rad]
    kdr_z=1,  # K_d,rot yaw [N m s/rad]
    cos_tilt_max=1,  # cos(tilt_max)
    thrust_max_n=1,  # thrust limit
    inertia_kg_m2=9,  # row-major
    qd_rate_ff=1,  # fraction of q_d's own rate fed forward (eq. 3.25 in full: 1)
    pos_dt_s=1,  # the position loop's period [s] (q_d's rate is a difference over it)
)

# Held target (written by the position loop, read by the attitude loop).
TARGET = layout(
    "QuatTarget",
    force_ned_n=3,  # F_d
    q_d=4,  # desired attitude
    rate_d_rad_s=3,  # ω_d, desired body frame
    thrust_n=1,  # thrust in attitude and rate mode
    mode=1,  # 0 translation (thrust = F_d on the axis), 1 attitude (thrust as given),
    # 2 body rates (MODE_RATE: no attitude error, ω_d = rate_d_rad_s in the current body frame)
    qd_prev_valid=1,  # 1: q_d holds the previous position run's target (for its rate)
)

F_MIN_FRAC = 0.1  # upward force floor for the thrust-axis computation, fraction of m g


@njit
def _position_kernel(state, pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate, g, hold, tgt):
    """Position loop: resolve the setpoint, compute F_d, q_d, ω_d into ``tgt``."""
    ref = np.empty(REF.size)
    psi = heading_of(state[STATE.q_frd_to_ned : STATE.q_frd_to_ned + 4])
    code = resolve_setpoint(pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate, psi, hold[0], ref)
    if code < 0:
        return code
    hold[0] = ref[REF.yaw_hold_rad]
    if code == MODE_ATTITUDE or code == MODE_RATE:  # the target as given, thrust as given
        if code == MODE_ATTITUDE:
            for i in range(4):
                tgt[TARGET.q_d + i] = ref[REF.q_att + i]
        for i in range(3):
            tgt[TARGET.rate_d_rad_s + i] = ref[REF.rate_frd_rad_s + i]
            tgt[TARGET.force_ned_n + i] = 0.0
        tgt[TARGET.thrust_n] = ref[REF.thrust_n]
        tgt[TARGET.mode] = 1.0 if code == MODE_ATTITUDE else 2.0
        tgt[TARGET.qd_prev_valid] = 0.0
        return code

    m = g[GAINS.mass_kg]
    for i in range(3):
        kp = g[GAINS.kp_xy] if i < 2 else g[GAINS.kp_z]
        kd = g[GAINS.kd_xy] if i < 2 else g[GAINS.kd_z]
        e_p = ref[REF.mask_pos + i] * (state[STATE.pos_ned_m + i] - ref[REF.pos_ned_m + i])
        e_v = ref[REF.mask_vel + i] * (state[STATE.vel_ned_m_s + i] - ref[REF.vel_ned_m_s + i])
        tgt[TARGET.force_ned_n + i] = m * ref[REF.acc_ned_m_s2 + i] - kp * e_p - kd * e_v
    tgt[TARGET.force_ned_n + 2] -= m * g[GAINS.gravity_m_s2]

    fx, fy, fz = tgt[TARGET.force_ned_n], tgt[TARGET.force_ned_n + 1], tgt[TARGET.force_ned_n + 2]
    # the axis is computed with at least F_MIN_FRAC m g upward (PX4's minimum thrust):
    # a demand to accelerate down faster than gravity must not turn the vehicle over
    fz = min(fz, -F_MIN_FRAC * m * g[GAINS.gravity_m_s2])
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    if fn < 1e-9:
        bx, by, bz = 0.0, 0.0, 1.0
    else:
        bx, by, bz = -fx / fn, -fy / fn, -fz / fn
    cmax = g[GAINS.cos_tilt_max]
    if bz < cmax:  # limit the tilt, keeping the horizontal direction (PX4 limitTilt)
        h = math.sqrt(bx * bx + by * by)
        smax = math.sqrt(max(0.0, 1.0 - cmax * cmax))
        if h < 1e-12:
            bx, by = smax, 0.0
        else:
            bx, by = smax * bx / h, smax * by / h
        bz = cmax
    # shortest rotation taking e3 to b3_d: normalize([1 + e3·b3, e3 × b3]) (eq. 3.16)
    tw, tx, ty = 1.0 + bz, -by, bx
    tn = math.sqrt(tw * tw + tx * tx + ty * ty)
    half = 0.5 * ref[REF.yaw_rad]
    # eq. 3.17: q_d = q_tilt ⊗ q_yaw (in components: no arrays)
    qd = multiply_t(tw / tn, tx / tn, ty / tn, 0.0, math.cos(half), 0.0, 0.0, math.sin(half))
    tgt[TARGET.rate_d_rad_s] = 0.0
    tgt[TARGET.rate_d_rad_s + 1] = 0.0
    tgt[TARGET.rate_d_rad_s + 2] = ref[REF.yaw_rate_rad_s]
    ff = g[GAINS.qd_rate_ff]
    if ff > 0.0 and tgt[TARGET.qd_prev_valid] > 0.5 and tgt[TARGET.mode] < 0.5:
        # eq. 3.25's 2 d/dt ln q_d: q_d's body rate, from the previous run's q_d over one
        # position period (desired frame); blended with the yaw-rate-only feed-forward
        d = TARGET.q_d
        dw, dx, dy, dz = multiply_t(tgt[d], -tgt[d + 1], -tgt[d + 2], -tgt[d + 3],
                                    qd[0], qd[1], qd[2], qd[3])
        if dw < 0.0:
            dw, dx, dy, dz = -dw, -dx, -dy, -dz
        rot = log_vector_t(dw, dx, dy, dz)
        dt = g[GAINS.pos_dt_s]
        for i in range(3):
            r0 = tgt[TARGET.rate_d_rad_s + i]
            tgt[TARGET.rate_d_rad_s + i] = r0 + ff * (rot[i] / dt - r0)
    for i in range(4):
        tgt[TARGET.q_d + i] = qd[i]
    tgt[TARGET.qd_prev_valid] = 1.0
    tgt[TARGET.thrust_n] = 0.0
    tgt[TARGET.mode] = 0.0
    return code


@njit
def _attitude_kernel(state, g, tgt, out):
    """Attitude loop: torque from the held q_d, ω_d; thrust on the current axis.

    ``out`` = [T, τ_x, τ_y, τ_z, q_target (4)]. Rate mode (``tgt`` mode 2): no attitude
    error, ω_d is the current body frame's, q_target the current attitude.
    """
    # in components (sim.quat's ``*_t`` forms): the same arithmetic as the array forms
    # without their six small arrays per run (~0.3 µs of its ~0.35 µs, at 500 Hz)
    q = STATE.q_frd_to_ned
    qw, qx, qy, qz = state[q], state[q + 1], state[q + 2], state[q + 3]
    rate_mode = tgt[TARGET.mode] > 1.5
    r = TARGET.rate_d_rad_s
    if rate_mode:
        lam0, lam1, lam2 = 0.0, 0.0, 0.0
        wd0, wd1, wd2 = tgt[r], tgt[r + 1], tgt[r + 2]
    else:
        d = TARGET.q_d
        # q_e = q_d* ⊗ q
        ew, ex, ey, ez = multiply_t(tgt[d], -tgt[d + 1], -tgt[d + 2], -tgt[d + 3],
                                    qw, qx, qy, qz)
        if ew < 0.0:  # q and −q are the same attitude: take the short way round
            ew, ex, ey, ez = -ew, -ex, -ey, -ez
        lam0, lam1, lam2 = log_vector_t(ew, ex, ey, ez)
        # ω_d in the current body frame: q_e* ⊗ [0, ω_d] ⊗ q_e
        wd0, wd1, wd2 = rotate_t(ew, -ex, -ey, -ez, tgt[r], tgt[r + 1], tgt[r + 2])
    w = STATE.rate_frd_rad_s
    wx, wy, wz = state[w], state[w + 1], state[w + 2]
    i = GAINS.inertia_kg_m2
    hx = g[i] * wx + g[i + 1] * wy + g[i + 2] * wz
    hy = g[i + 3] * wx + g[i + 4] * wy + g[i + 5] * wz
    hz = g[i + 6] * wx + g[i + 7] * wy + g[i + 8] * wz
    out[1] = -g[GAINS.kpr_xy] * lam0 - g[GAINS.kdr_xy] * (wx - wd0) + (wy * hz - wz * hy)
    out[2] = -g[GAINS.kpr_xy] * lam1 - g[GAINS.kdr_xy] * (wy - wd1) + (wz * hx - wx * hz)
    out[3] = -g[GAINS.kpr_z] * lam2 - g[GAINS.kdr_z] * (wz - wd2) + (wx * hy - wy * hx)
    if tgt[TARGET.mode] > 0.5:
        t = tgt[TARGET.thrust_n]
    else:
        b3x, b3y, b3z = rotate_t(qw, qx, qy, qz, 0.0, 0.0, 1.0)  # the body z axis in NED
        f = TARGET.force_ned_n
        t = -(tgt[f] * b3x + tgt[f + 1] * b3y + tgt[f + 2] * b3z)
    out[0] = min(max(t, 0.0), g[GAINS.thrust_max_n])
    if rate_mode:
        out[4], out[5], out[6], out[7] = qw, qx, qy, qz
    else:
        for k in range(4):
            out[4 + k] = tgt[TARGET.q_d + k]


class QuaternionController(ControllerBase):
    """The thesis' quaternion controller (section 3.3), NED/FRD.

    Parameters
    ----------
    airframe : sim.airframe.Airframe
        Mass, inertia, gravity and thrust limit; ``airframe.controller["quat"]`` holds the
        default gains (over ``GAIN_SPECS``).
    gains : dict, optional
        Overrides, keys of ``GAIN_SPECS``.

    Notes
    -----
    Thesis Table 1 gains (K_p,trs = 10, K_d,trs = 2, K_p,rot = 30, K_d,rot = 5) are absolute,
    so they belong to the 1 kg / 0.2 kg m² thesis airframe; other airframes carry their own.
    """

    name = "quat"
    # key, default, min, max, unit, description  (defaults: thesis Table 1)
    GAIN_SPECS = (
        ("kp_trs", 10.0, 0.0, 1000.0, "N/m", "Horizontal position gain K_p,trs (thesis eq 3.22)"),
        ("kd_trs", 2.0, 0.0, 1000.0, "N s/m", "Horizontal velocity gain K_d,trs"),
        ("kp_trs_z", 10.0, 0.0, 1000.0, "N/m", "Vertical position gain K_p,trs"),
        ("kd_trs_z", 2.0, 0.0, 1000.0, "N s/m", "Vertical velocity gain K_d,trs"),
        ("kp_rot", 30.0, 0.0, 1000.0, "N m/rad", "Roll/pitch attitude gain K_p,rot (eq 3.23)"),
        ("kd_rot", 5.0, 0.0, 100.0, "N m s/rad", "Roll/pitch rate gain K_d,rot"),
        ("kp_rot_z", 30.0, 0.0, 1000.0, "N m/rad", "Yaw attitude gain K_p,rot"),
        ("kd_rot_z", 5.0, 0.0, 100.0, "N m s/rad", "Yaw rate gain K_d,rot"),
        ("tilt_max", 60.0, 5.0, 170.0, "deg", "Max tilt of the thrust axis in position modes"),
        ("qd_rate_ff", 0.0, 0.0, 1.0, "",
         "Fraction of q_d's rate fed forward (thesis eq. 3.25 as written: 1; 0: yaw rate only)"),
    )

    def __init__(self, airframe, gains: dict | None = None):
        self._g = np.zeros(GAINS.size)
        self._g[GAINS.mass_kg] = airframe.mass_kg
        self._g[GAINS.gravity_m_s2] = airframe.gravity_m_s2
        self._g[GAINS.thrust_max_n] = airframe.max_thrust_n
        inertia = np.asarray(airframe.inertia_kg_m2, dtype=np.float64)
        self._g[span(GAINS, "inertia_kg_m2")] = inertia.ravel()
        self._g[GAINS.pos_dt_s] = 0.01  # the flight controller sets its FC_POS_RATE's
        self._tgt = np.zeros(TARGET.size)
        super().__init__(airframe, gains)
        self._tgt[TARGET.q_d] = 1.0
        self._tgt[TARGET.mode] = 1.0  # until reset/update: level, zero thrust

    def _apply_gains(self) -> None:
        k = self._gains
        g = self._g
        g[GAINS.kp_xy], g[GAINS.kp_z] = k["kp_trs"], k["kp_trs_z"]
        g[GAINS.kd_xy], g[GAINS.kd_z] = k["kd_trs"], k["kd_trs_z"]
        g[GAINS.kpr_xy], g[GAINS.kpr_z] = k["kp_rot"], k["kp_rot_z"]
        g[GAINS.kdr_xy], g[GAINS.kdr_z] = k["kd_rot"], k["kd_rot_z"]
        g[GAINS.cos_tilt_max] = math.cos(math.radians(k["tilt_max"]))
        g[GAINS.qd_rate_ff] = k["qd_rate_ff"]

    @property
    def position_period_s(self) -> float:
        """The position loop's period, over which q_d's rate is differenced [s]."""
        return float(self._g[GAINS.pos_dt_s])

    @position_period_s.setter
    def position_period_s(self, value: float) -> None:
        self._g[GAINS.pos_dt_s] = float(value)

    def reset(self, state) -> None:
        """Bumpless (re)start: hold the current attitude, the rotors' thrust and heading."""
        x = np.asarray(state, dtype=np.float64)
        self._tgt[:] = 0.0
        self._tgt[span(TARGET, "q_d")] = x[STATE_SLICES.q_frd_to_ned]
        thrust_n = rotor_thrust_n(self.airframe, x)
        self._tgt[TARGET.thrust_n] = min(thrust_n, self._g[GAINS.thrust_max_n])
        self._tgt[TARGET.mode] = 1.0
        self._yaw_hold[0] = float(heading_of(x[STATE_SLICES.q_frd_to_ned]))
        self.status_text = None

    def position_kernel(self) -> tuple:
        """``(kernel, args)``: :meth:`update_position` is ``kernel(state, *setpoint fields,
        *args)``, the fields in Setpoint.kernel_fields' order (the compiled segment of the
        flight loop calls the same kernel, fc/segment.py)."""
        return _position_kernel, (self._g, self._yaw_hold, self._tgt)

    def update_position(self, state, sp: Setpoint) -> None:
        """Position loop (~100 Hz): compute and hold F_d, q_d, ω_d.

        Raises
        ------
        SetpointError
            If ``sp`` is a refused combination (the held target is then unchanged).
        """
        # (the fields spelled out: Setpoint.kernel_fields' order, without its tuple)
        code = _position_kernel(state, sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2,
                                sp.yaw_rad, sp.yaw_rate_rad_s, sp.q_att, sp.thrust_n,
                                sp.rate_frd_rad_s, self._g, self._yaw_hold, self._tgt)
        if code < 0:
            raise refusal(code)

    #: :meth:`update_attitude`'s kernel output: its size and the index of a singularity
    #: flag (-1: none), for the flight loop's compiled segment (fc/segment.py)
    ATTITUDE_OUT, SINGULAR_AT = 8, -1

    def attitude_kernel(self) -> tuple:
        """``(kernel, args)``: :meth:`update_attitude` is ``kernel(state, *args, out)``
        (the compiled segment of the flight loop calls the same kernel, fc/segment.py)."""
        return _attitude_kernel, (self._g, self._tgt)

    def update_attitude(self, state) -> ControlOutput:
        """Attitude loop (~500 Hz) on the held target."""
        out = np.empty(8)  # fresh: the ControlOutput keeps views of it, not copies
        _attitude_kernel(state, self._g, self._tgt, out)
        return ControlOutput(out.item(0), out[1:4], out[4:8], False)

    @property
    def force_target_ned_n(self) -> np.ndarray:
        """The held F_d [N] (NED; zeros in attitude and rate mode)."""
        return self._tgt[span(TARGET, "force_ned_n")].copy()
