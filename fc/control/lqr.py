"""Euler-angle LQR controller, thesis section 3.2, with the Euler-Lagrange torque map.

Design model (hover linearisation, NED, about the current heading ψ = 0)::

    x = [p (3), v (3), η (3), η' (3)]      η = [φ, θ, ψ] ZYX Euler angles
    u = [δT, u_φ, u_θ, u_ψ]                δT: thrust above m g [N]; u_η: torque [N m]

    p'  = v
    v'  = [−g θ,  g φ,  −δT / m]            (δa_x = −g θ, δa_y = g φ, δa_z = −δT/m)
    η'' = I⁻¹ u_η

    A = [[0, I3, 0, 0],       B = [[0,        0  ],
         [0, 0,  G, 0],            [−e3/m,    0  ],
         [0, 0,  0, I3],           [0,        0  ],
         [0, 0,  0, 0 ]]           [0,        I⁻¹]]      G = [[0, −g, 0], [g, 0, 0], [0, 0, 0]]

``K = R⁻¹ Bᵀ P`` (P: the stabilising continuous Riccati solution, ``scipy.linalg``; the
``K`` of ``control.lqr``) with diagonal ``Q``, ``R`` from the gains; K is recomputed when
they change. The law is ``u = u_ff − K (x − x_ref)``.

Reference and heading frame. Horizontal position and velocity errors are rotated by −ψ
(the vehicle's heading), so the ψ = 0 linearisation holds at any heading; the heading error
is wrapped to [−π, π). The acceleration feed-forward ``a_ref`` (heading frame) enters as
the reference attitude and thrust that produce it through eq. 2.8 with ψ = 0:
``θ_ref = atan2(−a_x, g − a_z)``, ``φ_ref = atan2(a_y, √(a_x² + (g − a_z)²))``,
``δT_ff = −m a_z`` (to first order exactly the linear model's steady state).

Two rates, one law. The position loop computes ``u_pos = u_ff − K[:, 0:6] e_pv`` and
holds it with ``η_ref``, ``η'_ref``; the attitude loop adds ``−K[:, 6:12] e_att`` with
``e_att = [wrap(η − η_ref), η' − η'_ref]``. On the same state the two give exactly the
monolithic law (test_lqr.py checks this).

Output maps (the Euler-Lagrange model, eqs. 2.5, 2.8, 2.9). The linear law asks for
``η''_d = I⁻¹ u_η``; the torque that realises it on the nonlinear model is the
Euler-Lagrange inverse dynamics in generalised coordinates, mapped to the body::

    W(η) = [[1, 0, −sθ], [0, cφ, sφ cθ], [0, −sφ, cφ cθ]]      ω = W η'   (eq. 2.5, ZYX)
    𝕀(η) = Wᵀ I W                                              inertia in Euler coordinates
    C(η, η') = Wᵀ I Ẇ + Wᵀ [ω]× I W                            Coriolis (Annex A):
                                                   C η' = 𝕀' η' − ½ ∂_η(η'ᵀ 𝕀 η')
    τ_η  = 𝕀 η''_d + C η'                                      eq. 2.9
    τ    = W⁻ᵀ τ_η                                             generalised -> body torque

Tilt limit (not in the thesis; the quaternion law has the same ``tilt_max``): the attitude
the position part steers to, ``η_ref + K_ηη⁻¹ u_pos,η`` (``K_ηη = K[1:4, 6:9]``), has its
roll/pitch scaled to at most ``tilt_max`` and ``u_pos,η`` is recomputed from the limited
attitude. Without it a large position error makes the linear law command tilts far past
90° (where the hover linearisation means nothing), e.g. recovering from a maneuver.

The thrust through eq. 2.8 is ``T = (m g + δT) / (cφ cθ)`` (vertical component = m g + δT,
``cφ cθ`` floored at 0.5) in position modes; in attitude mode ``T = thrust_n``.

Rate mode (``Setpoint.rates``: body rates ω_d FRD + thrust, PX4's Acro). Euler rates mean
nothing to a pilot asking for body rates (and are singular at θ = ±90°, where an Acro
flip goes), so the rate loop is the same law's rate part on the body rates, with the
rigid-body inverse dynamics in place of the Euler-Lagrange map::

    K_ω = K[1:4, 9:12]         the LQR gain on η' (at hover η' = ω, W = I)
    τ   = −K_ω (ω − ω_d) + ω × I ω,   T = thrust_n

For Q, R diagonal and I diagonal the hover model decouples by axis, so K_ω is diagonal and
each axis is first order, I ω' = −K_ω,ii (ω − ω_d), time constant I_ii / K_ω,ii; no
integral (the LQR has none). Torque is clipped as in the attitude loop; no singularity.

The singularity and how this degrades. ``det W = cos θ``: the Euler rates
``η' = W⁻¹ ω`` and the map ``W⁻ᵀ`` blow up at θ = ±90°, and φ, ψ are undefined there.
When ``|cos θ| < sing_cos`` (of the vehicle, or of the attitude target in attitude mode)
the controller (1) reports it (``ControlOutput.singular``, and ``status_text`` when it
starts and when it ends), (2) evaluates W, W⁻¹, W⁻ᵀ with ``|cos θ|`` clamped to
``sing_cos``, so every term stays bounded by 1/sing_cos, and (3) clips each torque
component to what the rotors can produce. Output is always finite; what it does to the
flight inside that band is the point of the comparison (it is not a recovery mode).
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
from sim._jit import njit, njit_inline
from sim.layout import STATE, STATE_SLICES, layout, span
from sim.quat import from_euler_t, to_euler, to_euler_t, wrap_pi

#: the design model's state x and input u (module docstring)
X = layout("LqrModelState", pos=3, vel=3, eta=3, eta_rate=3)
U = layout("LqrModelInput", thrust=1, torque=3)
N_STATE = X.size
N_INPUT = U.size


def hover_model(mass_kg: float, inertia_kg_m2, gravity_m_s2: float):
    """``(A, B)`` of the 12-state hover linearisation (module docstring), NED, ψ = 0."""
    a = np.zeros((N_STATE, N_STATE))
    b = np.zeros((N_STATE, N_INPUT))
    a[span(X, "pos"), span(X, "vel")] = np.eye(3)
    a[X.vel, X.eta + 1] = -gravity_m_s2  # δa_x = −g θ
    a[X.vel + 1, X.eta] = gravity_m_s2  # δa_y = g φ
    a[span(X, "eta"), span(X, "eta_rate")] = np.eye(3)
    b[X.vel + 2, U.thrust] = -1.0 / mass_kg  # δa_z = −δT / m
    b[span(X, "eta_rate"), span(U, "torque")] = np.linalg.inv(
        np.asarray(inertia_kg_m2, dtype=np.float64))
    return a, b


def lqr_gain(a, b, q, r) -> np.ndarray:
    """``K`` minimising ∫ xᵀQx + uᵀRu for x' = Ax + Bu: ``K = R⁻¹ Bᵀ P``, P the stabilising
    solution of the continuous algebraic Riccati equation (``scipy.linalg``).

    The ``K`` of ``control.lqr`` to 1e-9 relative (test_lqr_gain.py: every airframe preset,
    several weight sets).
    """
    # not control.lqr: importing python-control pulls in scipy.signal and matplotlib
    # (~0.9 s of a ~1.6 s boot). Imported here: a vehicle flying the quaternion law never
    # needs scipy.linalg (~80 ms)
    from scipy.linalg import solve_continuous_are  # noqa: PLC0415

    a, b, q, r = (np.asarray(m, dtype=np.float64) for m in (a, b, q, r))
    with _one_blas_thread():
        p = solve_continuous_are(a, b, q, r)
        return np.linalg.solve(r, b.T @ p)  # R⁻¹ Bᵀ P without forming R⁻¹


_BLAS = None  # threadpoolctl's controller of the loaded BLAS libraries (made once: ~3 ms)


def _one_blas_thread():
    """A context with one BLAS thread (threadpoolctl; numpy's and scipy's OpenBLAS).

    The Riccati solve is on 24x24 matrices, where BLAS worker threads never help, and
    once woken they spin ~0.1 s on another core after the call: 110 ms of CPU after a
    2.5 ms solve here, more than a 10 s headless flight costs (~30 ms), on every flight
    built with the LQR in a process that did not ask for one thread before numpy loaded
    (``fc.single_threaded_blas``: ``python -m fc`` does; a notebook, a serial sweep, a
    test does not)."""
    global _BLAS  # noqa: PLW0603
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController  # noqa: PLC0415

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


# Packed constants (one float64 vector for the kernels).
PARAMS = layout(
    "LqrParams",
    mass_kg=1,
    gravity_m_s2=1,
    inertia_kg_m2=9,  # row-major
    inertia_inv=9,  # inverse inertia, row-major
    torque_max_nm=3,  # torque clip per axis
    thrust_max_n=1,  # thrust limit
    sing_cos=1,  # |cos θ| below which the singularity is declared and W clamped
    k_ee_inv=9,  # inverse of K[1:4, 6:9] (equivalent attitude target), row-major
    k_ee=9,  # K[1:4, 6:9], row-major
    tilt_max_rad=1,  # tilt limit of the equivalent attitude target
)

# Held target (written by the position loop, read by the attitude loop).
TARGET = layout(
    "LqrTarget",
    u=4,  # u_pos = [δT, u_φ, u_θ, u_ψ] (attitude and rate mode: [T, 0, 0, 0])
    eta_rad=3,  # η_ref
    eta_rate_rad_s=3,  # η'_ref; rate mode: the body rates ω_d FRD [rad/s]
    mode=1,  # 0 translation, 1 attitude, 2 body rates (MODE_RATE)
    q_target=4,  # attitude target for logs
)


@njit_inline
def _w_matrices_into(phi, s_th, c_th, w, wi):
    """W and W⁻¹ for ω = W η' (ZYX), with the given (possibly clamped) cos θ, into the
    3x3 arrays ``w``, ``wi``."""
    cp, sp = math.cos(phi), math.sin(phi)
    w[:] = 0.0
    w[0, 0], w[0, 2] = 1.0, -s_th
    w[1, 1], w[1, 2] = cp, sp * c_th
    w[2, 1], w[2, 2] = -sp, cp * c_th
    wi[:] = 0.0
    t = s_th / c_th
    wi[0, 0], wi[0, 1], wi[0, 2] = 1.0, sp * t, cp * t
    wi[1, 1], wi[1, 2] = cp, -sp
    wi[2, 1], wi[2, 2] = sp / c_th, cp / c_th


@njit
def _w_matrices(phi, s_th, c_th):
    """:func:`_w_matrices_into` into new arrays: ``(W, W⁻¹)``."""
    w, wi = np.empty((3, 3)), np.empty((3, 3))
    _w_matrices_into(phi, s_th, c_th, w, wi)
    return w, wi


@njit_inline
def _clamped_cos(c, c_min):
    if abs(c) >= c_min:
        return c
    return c_min if c >= 0.0 else -c_min


# Small products written into a caller's array (scalar loops: no BLAS call, and no heap
# allocation in the 500 Hz attitude loop; ``out`` must not alias an input).
@njit_inline
def _mm_into(a, b, out):
    """a @ b for 3x3."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit_inline
def _mtm_into(a, b, out):
    """aᵀ @ b for 3x3."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]


@njit_inline
def _mv_into(a, v, out):
    """3x3 @ 3-vector."""
    for i in range(3):
        out[i] = a[i, 0] * v[0] + a[i, 1] * v[1] + a[i, 2] * v[2]


@njit
def _mv(a, v):
    out = np.empty(3)
    _mv_into(a, v, out)
    return out


#: 3x3 scratch matrices of the Euler-Lagrange terms (:func:`_euler_lagrange_into`)
EL_WORK = 9


@njit_inline
def _euler_lagrange_into(eta, eta_d, inertia, c_min, work):
    """``(W, W⁻¹, 𝕀(η), C(η, η'))`` of eqs. 2.5/2.9 as views of ``work`` (EL_WORK, 3, 3)
    (``|cos θ|`` clamped to ``c_min``)."""
    w, wi, wdot, iw, skew, t1, t2, j, c = (work[0], work[1], work[2], work[3], work[4],
                                           work[5], work[6], work[7], work[8])
    phi, th = eta[0], eta[1]
    s_th = math.sin(th)
    c_th = _clamped_cos(math.cos(th), c_min)
    _w_matrices_into(phi, s_th, c_th, w, wi)
    cp, sp = math.cos(phi), math.sin(phi)
    dphi, dth = eta_d[0], eta_d[1]
    # Ẇ (θ' enters through s_th and c_th; the clamp is treated as a constant)
    wdot[:] = 0.0
    wdot[0, 2] = -c_th * dth
    wdot[1, 1] = -sp * dphi
    wdot[1, 2] = cp * dphi * c_th - sp * s_th * dth
    wdot[2, 1] = -cp * dphi
    wdot[2, 2] = -sp * dphi * c_th - cp * s_th * dth
    _mm_into(inertia, w, iw)
    _mtm_into(w, iw, j)  # 𝕀(η) = Wᵀ I W
    om0 = w[0, 0] * eta_d[0] + w[0, 1] * eta_d[1] + w[0, 2] * eta_d[2]  # ω = W η'
    om1 = w[1, 0] * eta_d[0] + w[1, 1] * eta_d[1] + w[1, 2] * eta_d[2]
    om2 = w[2, 0] * eta_d[0] + w[2, 1] * eta_d[1] + w[2, 2] * eta_d[2]
    skew[:] = 0.0
    skew[0, 1], skew[0, 2], skew[1, 0] = -om2, om1, om2
    skew[1, 2], skew[2, 0], skew[2, 1] = -om0, -om1, om0
    _mm_into(inertia, wdot, t1)
    _mtm_into(w, t1, c)  # Wᵀ I Ẇ
    _mm_into(skew, iw, t1)
    _mtm_into(w, t1, t2)  # Wᵀ [ω]x I W
    for r in range(3):
        for q in range(3):
            c[r, q] += t2[r, q]  # C(η, η') = Wᵀ I Ẇ + Wᵀ [ω]x I W
    return w, wi, j, c


@njit
def euler_lagrange_terms(eta, eta_d, inertia, c_min):
    """``(W, W⁻¹, 𝕀(η), C(η, η'))`` of eqs. 2.5/2.9 (``|cos θ|`` clamped to ``c_min``)."""
    return _euler_lagrange_into(eta, eta_d, inertia, c_min, np.empty((EL_WORK, 3, 3)))


@njit
def _position_kernel(state, pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate, k, p, hold, tgt):
    """Position loop: u_pos = u_ff − K[:, 0:6] e_pv (heading frame), η_ref, η'_ref."""
    # (the Euler angles, errors and attitude in components: sim.quat's *_t forms, no
    # arrays but ``ref``)
    q = STATE.q_frd_to_ned
    eta = to_euler_t(state[q], state[q + 1], state[q + 2], state[q + 3])
    psi = eta[2]
    ref = np.empty(REF.size)
    code = resolve_setpoint(pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate, psi, hold[0], ref)
    if code < 0:
        return code
    hold[0] = ref[REF.yaw_hold_rad]
    c_min = p[PARAMS.sing_cos]
    if code == MODE_ATTITUDE:
        eta_r = to_euler(ref[REF.q_att : REF.q_att + 4])
        c_r = _clamped_cos(math.cos(eta_r[1]), c_min)
        _, wi = _w_matrices(eta_r[0], math.sin(eta_r[1]), c_r)
        etad_r = _mv(wi, ref[REF.rate_frd_rad_s : REF.rate_frd_rad_s + 3])
        tgt[TARGET.u] = ref[REF.thrust_n]
        for i in range(3):
            tgt[TARGET.u + 1 + i] = 0.0
            tgt[TARGET.eta_rad + i] = eta_r[i]
            tgt[TARGET.eta_rate_rad_s + i] = etad_r[i]
        for i in range(4):
            tgt[TARGET.q_target + i] = ref[REF.q_att + i]
        tgt[TARGET.mode] = 1.0
        return code
    if code == MODE_RATE:
        tgt[TARGET.u] = ref[REF.thrust_n]
        for i in range(3):
            tgt[TARGET.u + 1 + i] = 0.0
            tgt[TARGET.eta_rad + i] = eta[i]
            tgt[TARGET.eta_rate_rad_s + i] = ref[REF.rate_frd_rad_s + i]
        for i in range(4):
            tgt[TARGET.q_target + i] = state[STATE.q_frd_to_ned + i]
        tgt[TARGET.mode] = 2.0
        return code

    m, g = p[PARAMS.mass_kg], p[PARAMS.gravity_m_s2]
    cy, sy = math.cos(psi), math.sin(psi)
    sp, sv = STATE.pos_ned_m, STATE.vel_ned_m_s
    ex = ref[REF.mask_pos] * (state[sp] - ref[REF.pos_ned_m])
    ey = ref[REF.mask_pos + 1] * (state[sp + 1] - ref[REF.pos_ned_m + 1])
    evx = ref[REF.mask_vel] * (state[sv] - ref[REF.vel_ned_m_s])
    evy = ref[REF.mask_vel + 1] * (state[sv + 1] - ref[REF.vel_ned_m_s + 1])
    e = (cy * ex + sy * ey, -sy * ex + cy * ey,
         ref[REF.mask_pos + 2] * (state[sp + 2] - ref[REF.pos_ned_m + 2]),
         cy * evx + sy * evy, -sy * evx + cy * evy,
         ref[REF.mask_vel + 2] * (state[sv + 2] - ref[REF.vel_ned_m_s + 2]))
    ax = cy * ref[REF.acc_ned_m_s2] + sy * ref[REF.acc_ned_m_s2 + 1]
    ay = -sy * ref[REF.acc_ned_m_s2] + cy * ref[REF.acc_ned_m_s2 + 1]
    fz = g - ref[REF.acc_ned_m_s2 + 2]
    tgt[TARGET.eta_rad] = math.atan2(ay, math.sqrt(ax * ax + fz * fz))
    tgt[TARGET.eta_rad + 1] = math.atan2(-ax, fz)
    tgt[TARGET.eta_rad + 2] = ref[REF.yaw_rad]
    tgt[TARGET.eta_rate_rad_s] = 0.0
    tgt[TARGET.eta_rate_rad_s + 1] = 0.0
    tgt[TARGET.eta_rate_rad_s + 2] = ref[REF.yaw_rate_rad_s]
    for r in range(4):
        u = -m * ref[REF.acc_ned_m_s2 + 2] if r == 0 else 0.0
        for j in range(6):
            u -= k[r, X.pos + j] * e[j]  # e = [e_p, e_v]: K[:, 0:6]
        tgt[TARGET.u + r] = u
    # attitude the law steers to (zero attitude-rate error): η_ref + K_ηη⁻¹ u_pos,η
    eff0, eff1, eff2 = 0.0, 0.0, 0.0
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += p[PARAMS.k_ee_inv + 3 * i + j] * tgt[TARGET.u + 1 + j]
        if i == 0:
            eff0 = tgt[TARGET.eta_rad] + s
        elif i == 1:
            eff1 = tgt[TARGET.eta_rad + 1] + s
        else:
            eff2 = tgt[TARGET.eta_rad + 2] + s
    # tilt limit (as the quaternion law's tilt_max, PX4 style): scale roll/pitch of that
    # attitude and give the position part the torque that steers to the limited one
    tilt = math.sqrt(eff0 * eff0 + eff1 * eff1)
    if tilt > p[PARAMS.tilt_max_rad]:
        k = p[PARAMS.tilt_max_rad] / tilt
        eff0 *= k
        eff1 *= k
        eff = (eff0, eff1, eff2)
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += p[PARAMS.k_ee + 3 * i + j] * (eff[j] - tgt[TARGET.eta_rad + j])
            tgt[TARGET.u + 1 + i] = s
    qt = from_euler_t(eff0, eff1, eff2)
    for i in range(4):
        tgt[TARGET.q_target + i] = qt[i]
    tgt[TARGET.mode] = 0.0
    return code


@njit
def _rate_kernel(state, k, p, tgt, out):
    """Rate mode of :func:`_attitude_kernel`: the LQR's η' gain on the body-rate error and
    the rigid-body inverse dynamics (no Euler angles, so no singularity)."""
    w = STATE.rate_frd_rad_s
    i = PARAMS.inertia_kg_m2
    h = np.empty(3)
    for r in range(3):
        h[r] = p[i + 3 * r] * state[w] + p[i + 3 * r + 1] * state[w + 1] + \
            p[i + 3 * r + 2] * state[w + 2]
    wx, wy, wz = state[w], state[w + 1], state[w + 2]
    gyro = np.empty(3)
    gyro[0], gyro[1], gyro[2] = wy * h[2] - wz * h[1], wz * h[0] - wx * h[2], wx * h[1] - wy * h[0]
    for r in range(3):
        s = gyro[r]
        for j in range(3):
            s -= k[U.torque + r, X.eta_rate + j] * (state[w + j] - tgt[TARGET.eta_rate_rad_s + j])
        lim = p[PARAMS.torque_max_nm + r]
        out[1 + r] = min(max(s, -lim), lim)
    out[0] = min(max(tgt[TARGET.u], 0.0), p[PARAMS.thrust_max_n])
    for r in range(4):
        out[4 + r] = state[STATE.q_frd_to_ned + r]
    out[8] = 0.0


#: 3x3 blocks of the scratch array ``LqrController`` passes its attitude kernel (kept in
#: the kernel's signature, which the flight loop's compiled segment calls, fc/segment.py;
#: the kernel now works in scalars and does not touch it)
ATT_WORK = EL_WORK + 7


@njit
def _attitude_kernel(state, k, p, tgt, work, out):
    """Attitude loop: u = u_pos − K[:, 6:12] e_att, then the Euler-Lagrange output maps.

    ``work`` (ATT_WORK, 3, 3) is unused (module docstring of :data:`ATT_WORK`).
    ``out`` = [T, τ_x, τ_y, τ_z, q_target (4), singular (0/1)]. Rate mode (``tgt`` mode 2):
    ``τ = −K[1:4, 9:12] (ω − ω_d) + ω × I ω`` (module docstring), q_target the attitude now.

    The torque map ``τ = W⁻ᵀ (𝕀 η'' + C η')`` with ``𝕀 = Wᵀ I W`` and ``C = Wᵀ I Ẇ +
    Wᵀ [ω]× I W`` (eqs. 2.5, 2.9) is evaluated in the form it reduces to, since ``W⁻ᵀ Wᵀ
    = 1`` (W and W⁻¹ are built from the same, possibly clamped, cos θ, so this holds in the
    clamped band too)::

        τ = I (W η'' + Ẇ η') + ω × I ω,      ω = W η'

    the same law to rounding, in scalars: ~60 flops instead of five 3x3 products through
    scratch matrices (~0.5 µs -> ~0.15 µs per run at 500 Hz; :func:`euler_lagrange_terms`
    keeps the matrices, which test_lqr.py checks against the Lagrangian).
    """
    if tgt[TARGET.mode] > 1.5:
        _rate_kernel(state, k, p, tgt, out)
        return
    q = STATE.q_frd_to_ned
    phi, th, psi = to_euler_t(state[q], state[q + 1], state[q + 2], state[q + 3])
    c_min = p[PARAMS.sing_cos]
    c_raw = math.cos(th)
    singular = abs(c_raw) < c_min
    if tgt[TARGET.mode] > 0.5 and abs(math.cos(tgt[TARGET.eta_rad + 1])) < c_min:
        singular = True
    s_th = math.sin(th)
    c_th = _clamped_cos(c_raw, c_min)
    cp, sp = math.cos(phi), math.sin(phi)
    # Euler rates from body rates, η' = W⁻¹ ω (singular at cos θ = 0: clamped)
    w = STATE.rate_frd_rad_s
    wx, wy, wz = state[w], state[w + 1], state[w + 2]
    t = s_th / c_th
    ed0 = wx + sp * t * wy + cp * t * wz
    ed1 = cp * wy - sp * wz
    ed2 = sp / c_th * wy + cp / c_th * wz
    r = TARGET.eta_rad
    v = TARGET.eta_rate_rad_s
    e0, e1, e2 = wrap_pi(phi - tgt[r]), wrap_pi(th - tgt[r + 1]), wrap_pi(psi - tgt[r + 2])
    f0, f1, f2 = ed0 - tgt[v], ed1 - tgt[v + 1], ed2 - tgt[v + 2]
    u_thrust, u0, u1, u2 = 0.0, 0.0, 0.0, 0.0
    for row in range(4):  # e = [e_η, e_η']: K[:, 6:12]
        s = tgt[TARGET.u + row] - k[row, X.eta] * e0 - k[row, X.eta + 1] * e1 - \
            k[row, X.eta + 2] * e2 - k[row, X.eta_rate] * f0 - k[row, X.eta_rate + 1] * f1 - \
            k[row, X.eta_rate + 2] * f2
        if row == 0:
            u_thrust = s
        elif row == 1:
            u0 = s
        elif row == 2:
            u1 = s
        else:
            u2 = s
    n = PARAMS.inertia_inv  # η'' = I⁻¹ u_η
    a0 = p[n] * u0 + p[n + 1] * u1 + p[n + 2] * u2
    a1 = p[n + 3] * u0 + p[n + 4] * u1 + p[n + 5] * u2
    a2 = p[n + 6] * u0 + p[n + 7] * u1 + p[n + 8] * u2
    # W η'' + Ẇ η' (Ẇ: θ' enters through sin θ and the clamped cos θ, the clamp taken as
    # a constant, as in _euler_lagrange_into), and ω = W η'
    sc, cc = sp * c_th, cp * c_th
    b0 = a0 - s_th * a2 - c_th * ed1 * ed2
    b1 = cp * a1 + sc * a2 - sp * ed0 * ed1 + (cp * ed0 * c_th - sp * s_th * ed1) * ed2
    b2 = -sp * a1 + cc * a2 - cp * ed0 * ed1 + (-sp * ed0 * c_th - cp * s_th * ed1) * ed2
    om0 = ed0 - s_th * ed2
    om1 = cp * ed1 + sc * ed2
    om2 = -sp * ed1 + cc * ed2
    i = PARAMS.inertia_kg_m2
    h0 = p[i] * om0 + p[i + 1] * om1 + p[i + 2] * om2
    h1 = p[i + 3] * om0 + p[i + 4] * om1 + p[i + 5] * om2
    h2 = p[i + 6] * om0 + p[i + 7] * om1 + p[i + 8] * om2
    tau0 = p[i] * b0 + p[i + 1] * b1 + p[i + 2] * b2 + (om1 * h2 - om2 * h1)
    tau1 = p[i + 3] * b0 + p[i + 4] * b1 + p[i + 5] * b2 + (om2 * h0 - om0 * h2)
    tau2 = p[i + 6] * b0 + p[i + 7] * b1 + p[i + 8] * b2 + (om0 * h1 - om1 * h0)
    lim = PARAMS.torque_max_nm
    out[1] = min(max(tau0, -p[lim]), p[lim])
    out[2] = min(max(tau1, -p[lim + 1]), p[lim + 1])
    out[3] = min(max(tau2, -p[lim + 2]), p[lim + 2])
    if tgt[TARGET.mode] > 0.5:
        thrust = u_thrust
    else:
        tilt = max(cp * c_raw, 0.5)  # the vehicle's own cos θ (eq. 2.8), not clamped
        thrust = (p[PARAMS.mass_kg] * p[PARAMS.gravity_m_s2] + u_thrust) / tilt
    out[0] = min(max(thrust, 0.0), p[PARAMS.thrust_max_n])
    for j in range(4):
        out[4 + j] = tgt[TARGET.q_target + j]
    out[8] = 1.0 if singular else 0.0


def torque_limits_nm(airframe) -> np.ndarray:
    """Per-axis torque the rotors can produce about hover-mid thrust [N m] (the clip)."""
    a = np.asarray(airframe.allocation_matrix)
    span = airframe.rotor_speed_max_rad_s**2 - airframe.rotor_speed_min_rad_s**2
    return 0.5 * np.abs(a[1:4]).sum(axis=1) * span


class LqrController(ControllerBase):
    """The thesis' Euler-Lagrange LQR (section 3.2), NED/FRD. See the module docstring.

    Parameters
    ----------
    airframe : sim.airframe.Airframe
        Mass, inertia, gravity, limits; ``airframe.controller["lqr"]`` holds default weights.
    gains : dict, optional
        Overrides, keys of ``GAIN_SPECS``.

    Attributes
    ----------
    K : ndarray (4, 12)
        The LQR gain in force (read-only copy semantics: recomputed by :meth:`set_gains`).
    A, B : ndarray
        The design model.
    """

    name = "lqr"
    # key, default, min, max, unit, description (Q/R: diagonal LQR weights)
    GAIN_SPECS = (
        ("q_xy", 1.0, 1e-6, 1e6, "1/m^2", "Q weight, horizontal position error"),
        ("q_z", 1.0, 1e-6, 1e6, "1/m^2", "Q weight, vertical position error"),
        ("q_vxy", 1.0, 0.0, 1e6, "s^2/m^2", "Q weight, horizontal velocity error"),
        ("q_vz", 1.0, 0.0, 1e6, "s^2/m^2", "Q weight, vertical velocity error"),
        ("q_tilt", 1.0, 1e-6, 1e6, "1/rad^2", "Q weight, roll and pitch angle error"),
        ("q_yaw", 1.0, 1e-6, 1e6, "1/rad^2", "Q weight, yaw angle error"),
        ("q_tiltrate", 0.1, 0.0, 1e6, "s^2/rad^2", "Q weight, roll and pitch rate error"),
        ("q_yawrate", 0.1, 0.0, 1e6, "s^2/rad^2", "Q weight, yaw rate error"),
        ("r_thrust", 0.1, 1e-9, 1e6, "1/N^2", "R weight, thrust deviation"),
        ("r_tilt", 1.0, 1e-9, 1e6, "1/(N m)^2", "R weight, roll and pitch torque"),
        ("r_yaw", 1.0, 1e-9, 1e6, "1/(N m)^2", "R weight, yaw torque"),
        ("sing_cos", 0.1, 0.01, 0.5, "", "|cos pitch| below which Euler singularity is declared"),
        ("tilt_max", 60.0, 5.0, 170.0, "deg", "Max tilt of the position loop's attitude target"),
    )

    def __init__(self, airframe, gains: dict | None = None):
        self.A, self.B = hover_model(
            airframe.mass_kg, airframe.inertia_kg_m2, airframe.gravity_m_s2
        )
        self._p = np.zeros(PARAMS.size)
        inertia = np.asarray(airframe.inertia_kg_m2, dtype=np.float64)
        self._p[PARAMS.mass_kg] = airframe.mass_kg
        self._p[PARAMS.gravity_m_s2] = airframe.gravity_m_s2
        self._p[span(PARAMS, "inertia_kg_m2")] = inertia.ravel()
        self._p[span(PARAMS, "inertia_inv")] = np.linalg.inv(inertia).ravel()
        self._p[span(PARAMS, "torque_max_nm")] = torque_limits_nm(airframe)
        self._p[PARAMS.thrust_max_n] = airframe.max_thrust_n
        self._k = np.zeros((N_INPUT, N_STATE))
        self._tgt = np.zeros(TARGET.size)
        self._work = np.zeros((ATT_WORK, 3, 3))  # the attitude loop's scratch
        self._singular = False
        super().__init__(airframe, gains)
        self._tgt[TARGET.q_target] = 1.0
        self._tgt[TARGET.mode] = 1.0

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 - the control-theory name
        """State weight, diag over x = [p, v, η, η'] (heading frame)."""
        k = self._gains
        return np.diag(
            [
                k["q_xy"],
                k["q_xy"],
                k["q_z"],
                k["q_vxy"],
                k["q_vxy"],
                k["q_vz"],
                k["q_tilt"],
                k["q_tilt"],
                k["q_yaw"],
                k["q_tiltrate"],
                k["q_tiltrate"],
                k["q_yawrate"],
            ]
        )

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        """Input weight, diag over u = [δT, u_φ, u_θ, u_ψ]."""
        k = self._gains
        return np.diag([k["r_thrust"], k["r_tilt"], k["r_tilt"], k["r_yaw"]])

    @property
    def K(self) -> np.ndarray:  # noqa: N802
        """LQR gain (4, 12) in force (a copy)."""
        return self._k.copy()

    def _apply_gains(self) -> None:
        k = lqr_gain(self.A, self.B, self.Q, self.R)
        kee = k[span(U, "torque"), span(X, "eta")]
        self._k[:] = k
        self._p[span(PARAMS, "k_ee_inv")] = np.linalg.inv(kee).ravel()
        self._p[span(PARAMS, "k_ee")] = kee.ravel()
        self._p[PARAMS.tilt_max_rad] = math.radians(self._gains["tilt_max"])
        self._p[PARAMS.sing_cos] = self._gains["sing_cos"]

    def reset(self, state) -> None:
        """Bumpless (re)start: hold the current attitude, the rotors' thrust and heading."""
        x = np.asarray(state, dtype=np.float64)
        eta = to_euler(x[STATE_SLICES.q_frd_to_ned])
        self._tgt[:] = 0.0
        self._tgt[TARGET.u] = min(rotor_thrust_n(self.airframe, x), self._p[PARAMS.thrust_max_n])
        self._tgt[span(TARGET, "eta_rad")] = eta
        self._tgt[span(TARGET, "q_target")] = x[STATE_SLICES.q_frd_to_ned]
        self._tgt[TARGET.mode] = 1.0
        self._yaw_hold[0] = float(eta[2])
        self._singular = False
        self.status_text = None

    def position_kernel(self) -> tuple:
        """``(kernel, args)``: :meth:`update_position` is ``kernel(state, *setpoint fields,
        *args)``, the fields in Setpoint.kernel_fields' order (the compiled segment of the
        flight loop calls the same kernel, fc/segment.py)."""
        return _position_kernel, (self._k, self._p, self._yaw_hold, self._tgt)

    def update_position(self, state, sp: Setpoint) -> None:
        """Position loop (~100 Hz): hold ``u_pos``, ``η_ref``, ``η'_ref``.

        Raises
        ------
        SetpointError
            If ``sp`` is a refused combination (the held target is then unchanged).
        """
        # (the fields spelled out: Setpoint.kernel_fields' order, without its tuple)
        code = _position_kernel(state, sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2,
                                sp.yaw_rad, sp.yaw_rate_rad_s, sp.q_att, sp.thrust_n,
                                sp.rate_frd_rad_s, self._k, self._p, self._yaw_hold, self._tgt)
        if code < 0:
            raise refusal(code)

    #: :meth:`update_attitude`'s kernel output: its size and the index of the singularity
    #: flag, for the flight loop's compiled segment (fc/segment.py)
    ATTITUDE_OUT, SINGULAR_AT = 9, 8

    def attitude_kernel(self) -> tuple:
        """``(kernel, args)``: :meth:`update_attitude` is ``kernel(state, *args, out)``
        (the compiled segment of the flight loop calls the same kernel, fc/segment.py)."""
        return _attitude_kernel, (self._k, self._p, self._tgt, self._work)

    @property
    def singular(self) -> bool:
        """The attitude loop's last run was near the Euler singularity (its STATUSTEXT
        goes out when this changes)."""
        return self._singular

    def update_attitude(self, state) -> ControlOutput:
        """Attitude loop (~500 Hz): attitude part of the law and the Euler-Lagrange maps."""
        out = np.empty(9)  # fresh: the ControlOutput keeps views of it, not copies
        _attitude_kernel(state, self._k, self._p, self._tgt, self._work, out)
        singular = out.item(8) > 0.5
        if singular != self._singular:
            self._singular = singular
            pitch = math.degrees(to_euler(state[STATE_SLICES.q_frd_to_ned])[1])
            c_min = self._gains["sing_cos"]
            self.status_text = (
                f"LQR: Euler singularity, pitch {pitch:.1f} deg (|cos| < {c_min:g}): "
                "Euler rates and torque map clamped"
                if singular
                else f"LQR: Euler singularity cleared, pitch {pitch:.1f} deg"
            )
        return ControlOutput(out.item(0), out[1:4], out[4:8], singular)
