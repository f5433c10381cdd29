"""Error-state extended Kalman filter: IMU dead reckoning corrected by GPS, baro and mag.

Formulation (as PX4's EKF2, reduced to the states a quadrotor in still air needs):

- Nominal state (layout :data:`NOM`): attitude quaternion body->NED, velocity and position NED,
  gyro bias [rad/s] and accelerometer bias [m/s²] in the body frame. It is integrated at
  the IMU rate (strapdown: ``q ← q ⊗ exp((ω_m − b_g) dt)``, ``v ← v + (R (f_m − b_a) + g e3)
  dt``, ``p ← p + v dt + ½ a dt²``), so the controllers get an estimate every tick.
- Error state (15, layout :data:`ERR`): ``δθ`` (rotation vector in NED, true ``q = exp(δθ) ⊗
  q̂``, EKF2's choice), ``δv``, ``δp``, ``δb_g``, ``δb_a``. Its covariance is predicted at
  ``EKF2_PREDICT_US`` (10 ms, EKF2's default) with the first-order transition
  ``F = I + A Δt`` built from the interval's mean rotation ``R̄`` and specific force
  ``f̄``::

      δθ' = −R̄ δb_g            δv' = −[R̄ f̄]× δθ − R̄ δb_a            δp' = δv

  and process noise per step (EKF2's parameters and units): ``(EKF2_GYR_NOISE Δt)²`` on
  δθ, ``(EKF2_ACC_NOISE Δt)²`` on δv, ``(EKF2_GYR_B_NOISE Δt)²`` and
  ``(EKF2_ACC_B_NOISE Δt)²`` on the biases.
- Measurements are fused one scalar at a time (as EKF2) with the innovation computed
  against the nominal state the measurement was linearised at, so a vector measurement
  gives exactly the batch update; the error is injected and reset afterwards. Each
  measurement has an innovation gate (EKF2_*_GATE, in standard deviations): the test ratio
  ``ν² / (gate² S)`` above 1 rejects the whole measurement (as EKF2 does per sensor).
  GPS position/velocity (delayed by ``EKF2_GPS_DELAY``: compared with the nominal state
  of that time, kept in a short history, and the correction applied now), baro height
  (ISA altitude minus home altitude), magnetic heading against the World Magnetic Model
  field at home (heading only, as EKF2's heading fusion; its Jacobian keeps the first-order
  coupling of tilt errors into the measured heading).

Tested against filterpy's ExtendedKalmanFilter running the same model on recorded sensor
data, and for consistency (NEES/NIS) over a Monte-Carlo set (tests/fc/test_ekf.py).
"""

from __future__ import annotations

import math

import numpy as np

from fc.params import EKF_PARAMS
from sim._jit import njit, njit_inline
from sim.layout import STATE, layout, slices
from sim.quat import to_dcm

#: the nominal state (sim/layout.py's layout(); the kernels index it through NOM.*)
NOM = layout(
    "Nominal",
    q_frd_to_ned=4,  # attitude [w, x, y, z], body FRD -> NED
    vel_ned_m_s=3,
    pos_ned_m=3,
    gyro_bias_rad_s=3,  # b_g, FRD
    accel_bias_m_s2=3,  # b_a, FRD
)
NS = slices(NOM)
#: the error state: δθ (rotation vector, NED), then the nominal state's other fields
ERR = layout(
    "ErrorState",
    rot_ned_rad=3,
    vel_ned_m_s=3,
    pos_ned_m=3,
    gyro_bias_rad_s=3,
    accel_bias_m_s2=3,
)
ES = slices(ERR)

#: the estimator's parameters and their defaults (fc/params.py EKF_PARAMS: PX4 EKF2's names)
EKF_DEFAULTS = {s.name: float(s.default) for s in EKF_PARAMS}

#: EKF2's ratio of the vertical to the horizontal GPS noise ("a typical ratio of
#: vacc/hacc": EKF2 gnss_height_control.cpp, and the vertical velocity variance in
#: gps_control.cpp updateGnssVel and covariance.cpp initialiseCovariance)
GPS_VERT_FACTOR = 1.5

#: per-step accumulators of the strapdown for the covariance prediction: R dt (row-major),
#: R f dt, dt
ACC = layout("PredictAcc", r_dt=9, rf_dt=3, dt=1)
#: one row of the delayed-GPS history: the nominal velocity and position at a step
HIST = layout("GpsHistory", vel_ned_m_s=3, pos_ned_m=3)
HS = slices(HIST)


@njit
def _rotate_q(st, at, vx, vy, vz, right):
    """``q ← q ⊗ exp(v)`` (right, body increment) or ``exp(v) ⊗ q`` (left, NED error), for
    the quaternion ``q = st[at:at + 4]``."""
    a = math.sqrt(vx * vx + vy * vy + vz * vz)
    if a < 1e-12:
        dw, s = 1.0, 0.5
    else:
        dw, s = math.cos(0.5 * a), math.sin(0.5 * a) / a
    dx, dy, dz = vx * s, vy * s, vz * s
    if right:
        pw, px, py, pz, qw, qx, qy, qz = st[at], st[at + 1], st[at + 2], st[at + 3], dw, dx, dy, dz
    else:
        pw, px, py, pz, qw, qx, qy, qz = dw, dx, dy, dz, st[at], st[at + 1], st[at + 2], st[at + 3]
    w = pw * qw - px * qx - py * qy - pz * qz
    x = pw * qx + px * qw + py * qz - pz * qy
    y = pw * qy - px * qz + py * qw + pz * qx
    z = pw * qz + px * qy - py * qx + pz * qw
    n = math.sqrt(w * w + x * x + y * y + z * z)
    st[at], st[at + 1], st[at + 2], st[at + 3] = w / n, x / n, y / n, z / n


@njit_inline
def strapdown(nom, gyro, accel, dt, g, acc, out):
    """One IMU sample: integrate the nominal state, accumulate ``R dt`` and ``R f dt`` for
    the covariance step, and write the controllers' estimate ``out`` (plant layout:
    pos, vel, quat, rate; the rotor slots are left alone)."""
    ba, bg, v, p = NOM.accel_bias_m_s2, NOM.gyro_bias_rad_s, NOM.vel_ned_m_s, NOM.pos_ned_m
    # the attitude at the sample's start as sim.quat.to_dcm's matrix, in scalars (no
    # array allocated per sample)
    q0 = NOM.q_frd_to_ned
    w, x, y, z = nom[q0], nom[q0 + 1], nom[q0 + 2], nom[q0 + 3]
    r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
    r10, r11, r12 = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
    r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    fx, fy, fz = accel[0] - nom[ba], accel[1] - nom[ba + 1], accel[2] - nom[ba + 2]
    a0 = r00 * fx + r01 * fy + r02 * fz
    a1 = r10 * fx + r11 * fy + r12 * fz
    a2 = r20 * fx + r21 * fy + r22 * fz
    rd = ACC.r_dt
    acc[rd] += r00 * dt
    acc[rd + 1] += r01 * dt
    acc[rd + 2] += r02 * dt
    acc[rd + 3] += r10 * dt
    acc[rd + 4] += r11 * dt
    acc[rd + 5] += r12 * dt
    acc[rd + 6] += r20 * dt
    acc[rd + 7] += r21 * dt
    acc[rd + 8] += r22 * dt
    acc[ACC.rf_dt] += a0 * dt
    acc[ACC.rf_dt + 1] += a1 * dt
    acc[ACC.rf_dt + 2] += a2 * dt
    acc[ACC.dt] += dt
    a2 += g
    nom[p] += nom[v] * dt + 0.5 * a0 * dt * dt
    nom[p + 1] += nom[v + 1] * dt + 0.5 * a1 * dt * dt
    nom[p + 2] += nom[v + 2] * dt + 0.5 * a2 * dt * dt
    nom[v] += a0 * dt
    nom[v + 1] += a1 * dt
    nom[v + 2] += a2 * dt
    wx, wy, wz = gyro[0] - nom[bg], gyro[1] - nom[bg + 1], gyro[2] - nom[bg + 2]
    _rotate_q(nom, NOM.q_frd_to_ned, wx * dt, wy * dt, wz * dt, True)
    for i in range(3):
        out[STATE.pos_ned_m + i] = nom[p + i]
        out[STATE.vel_ned_m_s + i] = nom[v + i]
    for i in range(4):
        out[STATE.q_frd_to_ned + i] = nom[NOM.q_frd_to_ned + i]
    out[STATE.rate_frd_rad_s], out[STATE.rate_frd_rad_s + 1], out[STATE.rate_frd_rad_s + 2] = \
        wx, wy, wz


#: :func:`predict_kernel`'s counters (``Ekf.count``): IMU samples since the last covariance
#: step, samples per covariance step (EKF2_PREDICT_US), the next row of the GPS history
PCOUNT = layout("PredictCount", samples=1, every=1, hist_i=1)


@njit_inline
def predict_kernel(nom, gyro, accel, dt, g, acc, out, p_mat, noise, hist_t, hist, count,
                   time_us):
    """:meth:`Ekf.predict` (one IMU sample ending at ``time_us``): the strapdown, and every
    ``count[PCOUNT.every]``-th sample the covariance step and a row of the delayed-GPS
    history (the nominal velocity and position then). One kernel, so that the flight
    loop's compiled segment (fc/segment.py) runs exactly what the Python path runs."""
    strapdown(nom, gyro, accel, dt, g, acc, out)
    count[PCOUNT.samples] += 1
    if count[PCOUNT.samples] >= count[PCOUNT.every]:
        count[PCOUNT.samples] = 0
        predict_covariance(p_mat, acc, noise)
        i = count[PCOUNT.hist_i]
        hist_t[i] = time_us
        for j in range(3):
            hist[i, HIST.vel_ned_m_s + j] = nom[NOM.vel_ned_m_s + j]
            hist[i, HIST.pos_ned_m + j] = nom[NOM.pos_ned_m + j]
        count[PCOUNT.hist_i] = (i + 1) % hist_t.shape[0]


@njit
def transition(acc, f_mat):
    """``F = I + A Δt`` of the error state over the accumulated interval (``acc``)."""
    th, v, p, bg, ba = ERR.rot_ned_rad, ERR.vel_ned_m_s, ERR.pos_ned_m, ERR.gyro_bias_rad_s, \
        ERR.accel_bias_m_s2
    for i in range(ERR.size):
        for j in range(ERR.size):
            f_mat[i, j] = 1.0 if i == j else 0.0
    for i in range(3):
        for j in range(3):
            rdt = acc[ACC.r_dt + 3 * i + j]
            f_mat[th + i, bg + j] = -rdt  # δθ' = −R δb_g
            f_mat[v + i, ba + j] = -rdt  # δv' = −R δb_a
        f_mat[p + i, v + i] = acc[ACC.dt]  # δp' = δv
    fx, fy, fz = acc[ACC.rf_dt], acc[ACC.rf_dt + 1], acc[ACC.rf_dt + 2]  # R f Δt
    # δv' = −[R f]× δθ
    f_mat[v, th + 1], f_mat[v, th + 2] = fz, -fy
    f_mat[v + 1, th], f_mat[v + 1, th + 2] = -fz, fx
    f_mat[v + 2, th], f_mat[v + 2, th + 1] = fy, -fx


@njit
def predict_covariance(p_mat, acc, noise):
    """``P ← F P Fᵀ + Q`` over the accumulated interval; resets the accumulators.
    ``noise`` = [gyro, accel, gyro bias, accel bias] (EKF2_*_NOISE).

    ``F = I + A`` (:func:`transition`) has four non-zero 3x3 blocks of ``A``, so the
    product is taken block-wise on them (~900 multiply-adds instead of the dense
    products' ~6800; tests/fc/test_ekf.py holds it against filterpy's dense one)::

        T = F P:     T_θ = P_θ − R̄Δt P_bg     T_v = P_v + M P_θ − R̄Δt P_ba
                     T_p = P_p + Δt P_v        (the bias rows are P's)
        P' = T Fᵀ:   the same on the columns, ``M = −[R̄ f̄ Δt]×``."""
    th, v, p, bg, ba = ERR.rot_ned_rad, ERR.vel_ned_m_s, ERR.pos_ned_m, ERR.gyro_bias_rad_s, \
        ERR.accel_bias_m_s2
    n = ERR.size
    dt = acc[ACC.dt]
    fx, fy, fz = acc[ACC.rf_dt], acc[ACC.rf_dt + 1], acc[ACC.rf_dt + 2]  # R f Δt
    # M = A's δv-δθ block (transition()): rows [0, fz, −fy], [−fz, 0, fx], [fy, −fx, 0]
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = 0.0, fz, -fy
    m[1, 0], m[1, 1], m[1, 2] = -fz, 0.0, fx
    m[2, 0], m[2, 1], m[2, 2] = fy, -fx, 0.0
    t = np.empty((n, n))
    for j in range(n):
        for i in range(3):
            ti = p_mat[th + i, j]
            tv = p_mat[v + i, j]
            for k in range(3):
                rdt = acc[ACC.r_dt + 3 * i + k]
                ti -= rdt * p_mat[bg + k, j]
                tv += m[i, k] * p_mat[th + k, j] - rdt * p_mat[ba + k, j]
            t[th + i, j] = ti
            t[v + i, j] = tv
            t[p + i, j] = p_mat[p + i, j] + dt * p_mat[v + i, j]
            t[bg + i, j] = p_mat[bg + i, j]
            t[ba + i, j] = p_mat[ba + i, j]
    for r in range(n):
        for i in range(3):
            ci = t[r, th + i]
            cv = t[r, v + i]
            for k in range(3):
                rdt = acc[ACC.r_dt + 3 * i + k]
                ci -= t[r, bg + k] * rdt
                cv += t[r, th + k] * m[i, k] - t[r, ba + k] * rdt
            p_mat[r, th + i] = ci
            p_mat[r, v + i] = cv
            p_mat[r, p + i] = t[r, p + i] + dt * t[r, v + i]
            p_mat[r, bg + i] = t[r, bg + i]
            p_mat[r, ba + i] = t[r, ba + i]
    for k in range(4):
        q = (noise[k] * dt) ** 2
        # gyro noise drives δθ, accel noise δv, the bias noises the biases
        at = (th, v, bg, ba)[k]
        for i in range(3):
            p_mat[at + i, at + i] += q
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (p_mat[i, j] + p_mat[j, i])
            p_mat[i, j] = s
            p_mat[j, i] = s
    for i in range(ACC.size):
        acc[i] = 0.0


@njit
def fuse(p_mat, dx, h_mat, innov, var, gate):
    """Sequential scalar fusion of ``len(innov)`` rows of ``H`` with innovations (against the
    linearisation point) and variances. Returns the largest test ratio; fuses nothing and
    leaves ``dx``, ``P`` alone when any ratio exceeds 1 (rejected). ``innov`` is
    overwritten with the test ratios."""
    m = innov.shape[0]
    # gate on the a-priori innovations, as EKF2 (all axes of a sensor together)
    worst = 0.0
    ph = np.empty(ERR.size)
    ratios = np.empty(m)
    for k in range(m):
        s = _innovation_variance(p_mat, h_mat, k, var[k], ph)
        ratios[k] = innov[k] * innov[k] / (gate * gate * s)
        worst = max(worst, ratios[k])
    if worst > 1.0:
        for k in range(m):
            innov[k] = ratios[k]
        return worst
    for k in range(m):
        s = _innovation_variance(p_mat, h_mat, k, var[k], ph)
        nu = innov[k]
        for i in range(ERR.size):
            nu -= h_mat[k, i] * dx[i]
        for i in range(ERR.size):
            dx[i] += ph[i] / s * nu
        for i in range(ERR.size):
            for j in range(ERR.size):
                p_mat[i, j] -= ph[i] * ph[j] / s
        innov[k] = ratios[k]
    return worst


@njit
def _innovation_variance(p_mat, h_mat, k, var, ph):
    """``S = h P hᵀ + R`` of row ``k`` of ``H``; ``ph`` gets ``P hᵀ``."""
    s = var
    for i in range(ERR.size):
        acc = 0.0
        for j in range(ERR.size):
            acc += p_mat[i, j] * h_mat[k, j]
        ph[i] = acc
    for i in range(ERR.size):
        s += h_mat[k, i] * ph[i]
    return s


@njit
def inject(nom, dx):
    """Add the error estimate to the nominal state (``q ← exp(δθ) ⊗ q``) and zero it."""
    th = ERR.rot_ned_rad
    _rotate_q(nom, NOM.q_frd_to_ned, dx[th], dx[th + 1], dx[th + 2], False)
    for i in range(3):
        nom[NOM.vel_ned_m_s + i] += dx[ERR.vel_ned_m_s + i]
        nom[NOM.pos_ned_m + i] += dx[ERR.pos_ned_m + i]
        nom[NOM.gyro_bias_rad_s + i] += dx[ERR.gyro_bias_rad_s + i]
        nom[NOM.accel_bias_m_s2 + i] += dx[ERR.accel_bias_m_s2 + i]
    for i in range(ERR.size):
        dx[i] = 0.0


@njit
def fuse_inject(p_mat, dx, nom, hist, h_mat, innov, var, gate):
    """:func:`_fuse_kind` after its bookkeeping, in one call: :func:`fuse`, then (accepted)
    the correction added to the delayed-GPS history too (so the next delayed innovation
    is taken against the corrected past, as if it had been fused then) and injected
    (:func:`inject`); rejected, ``dx`` is zeroed. Returns the largest test ratio."""
    ratio = fuse(p_mat, dx, h_mat, innov, var, gate)
    if ratio > 1.0:
        for i in range(ERR.size):
            dx[i] = 0.0
        return ratio
    for r in range(hist.shape[0]):
        for i in range(3):
            hist[r, HIST.vel_ned_m_s + i] += dx[ERR.vel_ned_m_s + i]
    for r in range(hist.shape[0]):
        for i in range(3):
            hist[r, HIST.pos_ned_m + i] += dx[ERR.pos_ned_m + i]
    inject(nom, dx)
    return ratio


#: the fusions' status (``Ekf.status``): each kind's last test ratio, then its last
#: innovations (against the nominal state, before the fusion) as ESTIMATOR_STATUS, the
#: preflight and the health checks read them (``Ekf.test_ratio``, ``Ekf.innov``)
STAT = layout("EkfStatus", ratio_pos=1, ratio_vel=1, ratio_hgt=1, ratio_mag=1,
              innov_pos=3, innov_vel=3, innov_hgt=1, innov_mag=1)
#: the kinds of fusion (``Ekf.rejected`` counts per kind, STAT's ratio of each)
KIND_POS, KIND_VEL, KIND_HGT, KIND_MAG = 0, 1, 2, 3
KINDS = ("pos", "vel", "hgt", "mag")
_INNOV_AT = (STAT.innov_pos, STAT.innov_vel, STAT.innov_hgt, STAT.innov_mag)
#: the fusions' parameters (``Ekf.fprm``, from EKF2_*: set_params)
FPRM = layout("FuseParams", gps_v_noise=1, gps_p_noise=1, gps_v_gate=1, gps_p_gate=1,
              baro_noise=1, baro_gate=1, mag_noise=1, mag_gate=1, req_nsats=1, req_eph=1)
#: GPS fusion times (``Ekf.gps_t``, µs; -1: never): first fused (of the current run of
#: fusions), last fused
GPS_T = layout("GpsTimes", fused_since=1, last_fused=1)


@njit
def _fuse_kind(kind, p_mat, dx, nom, hist, stat, rejected, h_mat, innov, var, gate):
    """:func:`fuse_inject` with the bookkeeping of one kind: its innovations and test
    ratio into ``stat``, a rejection counted. Returns whether it was fused."""
    at = _INNOV_AT[kind]
    for i in range(innov.shape[0]):
        stat[at + i] = innov[i]
    ratio = fuse_inject(p_mat, dx, nom, hist, h_mat, innov, var, gate)
    stat[kind] = ratio  # (STAT's ratios are at the kinds' indices)
    if ratio > 1.0:
        rejected[kind] += 1
        return False
    return True


@njit
def fuse_baro_kernel(p_mat, dx, nom, hist, stat, rejected, fprm, height_m):
    """:meth:`Ekf.fuse_baro`: the baro height above home [m] (up) against ``−p_down``."""
    h = np.zeros((1, ERR.size))
    h[0, ERR.pos_ned_m + 2] = -1.0  # up = -down
    innov = np.empty(1)
    innov[0] = height_m + nom[NOM.pos_ned_m + 2]
    var = np.empty(1)
    var[0] = fprm[FPRM.baro_noise] ** 2
    return _fuse_kind(KIND_HGT, p_mat, dx, nom, hist, stat, rejected, h, innov, var,
                      fprm[FPRM.baro_gate])


@njit
def mag_heading_innovation(q, mag_frd, field_ned, noise_gauss, h_th):
    """(heading innovation [rad], its variance); ``h_th`` gets H on δθ: with
    ``q = exp(δθ) ⊗ q̂`` the body field rotated by R̂ is ``m − δθ × m``; its heading is
    short of the earth field's by ``δθ_z − (m_x m_z δθ_x + m_y m_z δθ_y) / m_h²`` to first
    order."""
    r = to_dcm(q)
    m0 = r[0, 0] * mag_frd[0] + r[0, 1] * mag_frd[1] + r[0, 2] * mag_frd[2]
    m1 = r[1, 0] * mag_frd[0] + r[1, 1] * mag_frd[1] + r[1, 2] * mag_frd[2]
    nu = math.atan2(field_ned[1], field_ned[0]) - math.atan2(m1, m0)
    nu = (nu + math.pi) % (2.0 * math.pi) - math.pi
    mx, my, mz = field_ned[0], field_ned[1], field_ned[2]
    h2 = mx * mx + my * my
    # tilting the estimate about x/y moves the vertical field into the horizontal plane
    h_th[0], h_th[1], h_th[2] = -mx * mz / h2, -my * mz / h2, 1.0
    return nu, noise_gauss * noise_gauss / h2


@njit
def fuse_mag_kernel(p_mat, dx, nom, hist, stat, rejected, fprm, mag_frd, field_ned):
    """:meth:`Ekf.fuse_mag`: the magnetic heading (:func:`mag_heading_innovation`)."""
    q0 = NOM.q_frd_to_ned
    h = np.zeros((1, ERR.size))
    h_th = np.empty(3)
    innov = np.empty(1)
    var = np.empty(1)
    innov[0], var[0] = mag_heading_innovation(nom[q0:q0 + 4], mag_frd, field_ned,
                                              fprm[FPRM.mag_noise], h_th)
    for i in range(3):
        h[0, ERR.rot_ned_rad + i] = h_th[i]
    return _fuse_kind(KIND_MAG, p_mat, dx, nom, hist, stat, rejected, h, innov, var,
                      fprm[FPRM.mag_gate])


@njit
def reset_horizontal_kernel(nom, p_mat, hist_t, pos_n, pos_e, vel_n, vel_e, pos_sd, vel_sd):
    """:meth:`Ekf.reset_horizontal`: horizontal position and velocity to a fix, their
    covariance rows and columns to the fix's variances, the GPS history forgotten."""
    nom[NOM.pos_ned_m], nom[NOM.pos_ned_m + 1] = pos_n, pos_e
    nom[NOM.vel_ned_m_s], nom[NOM.vel_ned_m_s + 1] = vel_n, vel_e
    for k in range(2):
        at, sd = (ERR.pos_ned_m, pos_sd) if k == 0 else (ERR.vel_ned_m_s, vel_sd)
        for i in range(at, at + 2):
            for j in range(ERR.size):
                p_mat[i, j] = 0.0
                p_mat[j, i] = 0.0
        for i in range(at, at + 2):
            p_mat[i, i] = sd * sd
    for i in range(hist_t.shape[0]):
        hist_t[i] = -1


@njit
def receive_gps_kernel(p_mat, dx, nom, hist, hist_t, stat, rejected, gps_t, fprm, have_fix,
                       now_us, pos_ned_m, vel_ned_m_s, measured_us, fix_type, satellites,
                       eph_m, sacc_m_s, epv_m):
    """A GPS solution received (``EkfEstimator._gps``): used only with a 3D fix, at least
    EKF2_REQ_NSATS satellites and eph at most EKF2_REQ_EPH (else the fix counts as lost,
    ``have_fix[0] = 0``); the first good fix resets the horizontal state to it (as EKF2:
    to its accuracy, at least the parameters' noise, as :func:`fuse_gps_kernel`), then
    it is fused. Returns whether it was fused."""
    if not (fix_type >= 3 and satellites >= fprm[FPRM.req_nsats] and
            eph_m <= fprm[FPRM.req_eph]):
        have_fix[0] = 0
        return False
    if have_fix[0] == 0:
        reset_horizontal_kernel(nom, p_mat, hist_t, pos_ned_m[0], pos_ned_m[1],
                                vel_ned_m_s[0], vel_ned_m_s[1],
                                max(eph_m, fprm[FPRM.gps_p_noise]),
                                max(sacc_m_s, fprm[FPRM.gps_v_noise]))
        have_fix[0] = 1
    return fuse_gps_kernel(p_mat, dx, nom, hist, hist_t, stat, rejected, gps_t, fprm, now_us,
                           pos_ned_m, vel_ned_m_s, measured_us, eph_m, sacc_m_s, epv_m)


@njit
def _past(nom, hist_t, hist, now_us, time_us, out):
    """Nominal [vel, pos] (HIST) at the latest step not after ``time_us``; now's if none
    kept or ``time_us`` is not in the past."""
    best, at = -1, -1
    if time_us < now_us:
        for i in range(hist_t.shape[0]):
            t = hist_t[i]
            if 0 <= t <= time_us and t > best:
                best, at = t, i
    for j in range(3):
        if at < 0:
            out[HIST.vel_ned_m_s + j] = nom[NOM.vel_ned_m_s + j]
            out[HIST.pos_ned_m + j] = nom[NOM.pos_ned_m + j]
        else:
            out[HIST.vel_ned_m_s + j] = hist[at, HIST.vel_ned_m_s + j]
            out[HIST.pos_ned_m + j] = hist[at, HIST.pos_ned_m + j]


@njit
def fuse_gps_kernel(p_mat, dx, nom, hist, hist_t, stat, rejected, gps_t, fprm, now_us,
                    pos_ned_m, vel_ned_m_s, measured_us, eph_m, sacc_m_s, epv_m):
    """:meth:`Ekf.fuse_gps`: velocity, then position, against the nominal state of
    ``measured_us`` (the history), the correction applied now (``now_us``). Returns
    whether both were fused (then the fusion times ``gps_t`` move)."""
    var_v = max(fprm[FPRM.gps_v_noise], sacc_m_s) ** 2
    var_p = max(fprm[FPRM.gps_p_noise], eph_m) ** 2
    var_h = max(epv_m, GPS_VERT_FACTOR * fprm[FPRM.gps_p_noise]) ** 2
    past = np.empty(HIST.size)
    ok = True
    for k in range(2):  # velocity, then position
        vel = k == 0
        _past(nom, hist_t, hist, now_us, measured_us, past)  # (the first fusion moved it)
        h = np.zeros((3, ERR.size))
        innov = np.empty(3)
        var = np.empty(3)
        for i in range(3):
            h[i, (ERR.vel_ned_m_s if vel else ERR.pos_ned_m) + i] = 1.0
            innov[i] = vel_ned_m_s[i] - past[HIST.vel_ned_m_s + i] if vel else \
                pos_ned_m[i] - past[HIST.pos_ned_m + i]
        if vel:
            var[0], var[1], var[2] = var_v, var_v, var_v * GPS_VERT_FACTOR ** 2
        else:
            var[0], var[1], var[2] = var_p, var_p, var_h
        fused = _fuse_kind(KIND_VEL if vel else KIND_POS, p_mat, dx, nom, hist, stat,
                           rejected, h, innov, var,
                           fprm[FPRM.gps_v_gate] if vel else fprm[FPRM.gps_p_gate])
        ok = ok and fused
    if ok:
        if gps_t[GPS_T.fused_since] < 0:
            gps_t[GPS_T.fused_since] = now_us
        gps_t[GPS_T.last_fused] = now_us
    return ok


def initial_attitude(accel_frd, mag_frd, field_ned) -> np.ndarray:
    """Attitude from one accelerometer sample (tilt: it reads −g up) and one magnetometer
    sample (heading against the earth field's horizontal direction)."""
    ax, ay, az = accel_frd
    roll = math.atan2(-ay, -az)
    pitch = math.atan2(ax, math.hypot(ay, az))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    mx, my, mz = mag_frd
    # the body reading rotated back by roll and pitch: the field in the heading frame
    hx = cp * mx + sp * sr * my + sp * cr * mz
    hy = cr * my - sr * mz
    yaw = math.atan2(field_ned[1], field_ned[0]) - math.atan2(hy, hx)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cpp, spp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    crr, srr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return np.array([crr * cpp * cy + srr * spp * sy, srr * cpp * cy - crr * spp * sy,
                     crr * spp * cy + srr * cpp * sy, crr * cpp * sy - srr * spp * cy])


class Ekf:
    """The filter: IMU in at the base rate, aiding measurements when they come.

    Parameters
    ----------
    params : mapping
        EKF2_* values (defaults :data:`EKF_DEFAULTS` for missing names).
    field_ned_gauss : (3,)
        Earth magnetic field at home (the World Magnetic Model, as EKF2's tables).
    gravity_m_s2 : float
    imu_dt_s : float
        IMU sample period (the base tick).
    """

    HISTORY = 64  # covariance steps of nominal velocity/position kept for delayed GPS

    def __init__(self, params, field_ned_gauss, gravity_m_s2=9.80665, imu_dt_s=0.001):
        self.p = dict(EKF_DEFAULTS)
        if params is not None:
            for name in EKF_DEFAULTS:
                if name in params:
                    self.p[name] = float(params[name])
        self.field = np.asarray(field_ned_gauss, float)
        self.g = float(gravity_m_s2)
        self.imu_dt = float(imu_dt_s)
        self.nom = np.zeros(NOM.size)
        self.nom[NOM.q_frd_to_ned] = 1.0
        self.dx = np.zeros(ERR.size)
        self.P = np.zeros((ERR.size, ERR.size))
        self.acc = np.zeros(ACC.size)
        self.out = np.zeros(STATE.size)
        self.out[STATE.q_frd_to_ned] = 1.0
        self.noise = np.zeros(4)
        self.fprm = np.zeros(FPRM.size)  # the fusions' parameters (FPRM)
        #: predict_kernel's counters (PCOUNT): samples since the covariance step, samples
        #: per step, the history's next row
        self.count = np.zeros(PCOUNT.size, dtype=np.int64)
        self.set_params(self.p)
        self.time_us = 0
        self.aligned = False
        #: the fusions' state for their kernels: test ratios and innovations (STAT),
        #: rejections per kind (KINDS), GPS fusion times (GPS_T)
        self.status = np.zeros(STAT.size)
        self.rejected_n = np.zeros(len(KINDS), dtype=np.int64)
        self.gps_t = np.full(GPS_T.size, -1, dtype=np.int64)
        st = self.status
        #: each kind's last innovations (views of ``status``)
        self.innov = {"pos": st[STAT.innov_pos:STAT.innov_pos + 3],
                      "vel": st[STAT.innov_vel:STAT.innov_vel + 3],
                      "hgt": st[STAT.innov_hgt:STAT.innov_hgt + 1],
                      "mag": st[STAT.innov_mag:STAT.innov_mag + 1]}
        self._hist_t = np.full(self.HISTORY, -1, dtype=np.int64)
        self._hist = np.zeros((self.HISTORY, HIST.size))

    def set_params(self, values) -> None:
        self.p.update({k: float(v) for k, v in values.items() if k in EKF_DEFAULTS})
        self.noise[:] = [self.p["EKF2_GYR_NOISE"], self.p["EKF2_ACC_NOISE"],
                         self.p["EKF2_GYR_B_NOISE"], self.p["EKF2_ACC_B_NOISE"]]
        self.count[PCOUNT.every] = max(1, int(round(self.p["EKF2_PREDICT_US"] * 1e-6 /
                                                    self.imu_dt)))
        p, f = self.p, self.fprm
        f[FPRM.gps_v_noise], f[FPRM.gps_p_noise] = p["EKF2_GPS_V_NOISE"], p["EKF2_GPS_P_NOISE"]
        f[FPRM.gps_v_gate], f[FPRM.gps_p_gate] = p["EKF2_GPS_V_GATE"], p["EKF2_GPS_P_GATE"]
        f[FPRM.baro_noise], f[FPRM.baro_gate] = p["EKF2_BARO_NOISE"], p["EKF2_BARO_GATE"]
        f[FPRM.mag_noise], f[FPRM.mag_gate] = p["EKF2_MAG_NOISE"], p["EKF2_MAG_GATE"]
        f[FPRM.req_nsats], f[FPRM.req_eph] = p["EKF2_REQ_NSATS"], p["EKF2_REQ_EPH"]

    # -- the fusions' status, as dicts and times ---------------------------------------
    @property
    def test_ratio(self) -> dict[str, float]:
        """Each kind's last test ratio ``ν² / (gate² S)`` (above 1: rejected)."""
        st = self.status
        return {"pos": float(st[STAT.ratio_pos]), "vel": float(st[STAT.ratio_vel]),
                "hgt": float(st[STAT.ratio_hgt]), "mag": float(st[STAT.ratio_mag])}

    @property
    def rejected(self) -> dict[str, int]:
        """Measurements rejected by their gate, per kind."""
        return dict(zip(KINDS, self.rejected_n.tolist(), strict=True))

    @property
    def gps_fused_since_us(self) -> int | None:
        t = int(self.gps_t[GPS_T.fused_since])
        return None if t < 0 else t

    @property
    def last_gps_fuse_us(self) -> int | None:
        t = int(self.gps_t[GPS_T.last_fused])
        return None if t < 0 else t

    @property
    def predict_every(self) -> int:
        """IMU samples per covariance step (EKF2_PREDICT_US)."""
        return int(self.count[PCOUNT.every])

    # -- initialisation ----------------------------------------------------------------
    def align(self, accel_frd, mag_frd, pos_ned_m=(0.0, 0.0, 0.0)) -> None:
        """Start the filter at rest: attitude from the accel and mag, biases zero."""
        self.nom[NS.q_frd_to_ned] = initial_attitude(accel_frd, mag_frd, self.field)
        self.nom[NS.vel_ned_m_s] = 0.0
        self.nom[NS.pos_ned_m] = pos_ned_m
        self.nom[NS.gyro_bias_rad_s] = 0.0
        self.nom[NS.accel_bias_m_s2] = 0.0
        # EKF2 covariance.cpp initialiseCovariance: EKF2_ANGERR_INIT on the attitude (here
        # on heading too), the GPS noise on velocity and horizontal position (vertical
        # velocity x GPS_VERT_FACTOR), the baro noise on height, the switch-on biases
        p = self.p
        var_v = p["EKF2_GPS_V_NOISE"] ** 2
        var_p = p["EKF2_GPS_P_NOISE"] ** 2
        sd = np.zeros(ERR.size)
        sd[ES.rot_ned_rad] = p["EKF2_ANGERR_INIT"] ** 2
        sd[ES.vel_ned_m_s] = (var_v, var_v, var_v * GPS_VERT_FACTOR**2)
        sd[ES.pos_ned_m] = (var_p, var_p, p["EKF2_BARO_NOISE"] ** 2)
        sd[ES.gyro_bias_rad_s] = p["EKF2_GBIAS_INIT"] ** 2
        sd[ES.accel_bias_m_s2] = p["EKF2_ABIAS_INIT"] ** 2
        self.P[:] = np.diag(sd)
        self.acc[:] = 0.0
        self.aligned = True

    def reset_horizontal(self, pos_ne_m, vel_ne_m_s, pos_sd_m, vel_sd_m_s) -> None:
        """Reset horizontal position and velocity to a GPS fix (EKF2 does at its first fix)."""
        reset_horizontal_kernel(self.nom, self.P, self._hist_t, float(pos_ne_m[0]),
                                float(pos_ne_m[1]), float(vel_ne_m_s[0]),
                                float(vel_ne_m_s[1]), float(pos_sd_m), float(vel_sd_m_s))

    # -- prediction --------------------------------------------------------------------
    def predict(self, gyro_frd, accel_frd, time_us: int) -> None:
        """One IMU sample (period ``imu_dt_s``) ending at ``time_us``."""
        predict_kernel(self.nom, gyro_frd, accel_frd, self.imu_dt, self.g, self.acc,
                       self.out, self.P, self.noise, self._hist_t, self._hist, self.count,
                       time_us)
        self.time_us = time_us

    def _at(self, time_us: int) -> np.ndarray:
        """Nominal [vel, pos] at (the latest step not after) ``time_us``; now if none kept."""
        out = np.empty(HIST.size)
        _past(self.nom, self._hist_t, self._hist, self.time_us, time_us, out)
        return out

    # -- fusion (the kernels' bookkeeping: Ekf.status, rejected_n, gps_t) ------------------
    def fuse_gps(self, pos_ned_m, vel_ned_m_s, measured_us: int,
                 eph_m: float = 0.0, sacc_m_s: float = 0.0, epv_m: float = 0.0) -> bool:
        """GPS velocity, then position, measured at ``measured_us``. The noise is the larger
        of the parameter and the receiver's accuracy (``eph_m``, ``epv_m``, ``sacc_m_s``),
        as EKF2: ``max(sacc, EKF2_GPS_V_NOISE)`` (vertical x1.5, gps_control.cpp),
        ``max(eph, EKF2_GPS_P_NOISE)`` and vertically ``max(epv, 1.5 EKF2_GPS_P_NOISE)``
        (gnss_height_control.cpp)."""
        return bool(fuse_gps_kernel(
            self.P, self.dx, self.nom, self._hist, self._hist_t, self.status,
            self.rejected_n, self.gps_t, self.fprm, int(self.time_us),
            np.asarray(pos_ned_m, dtype=np.float64), np.asarray(vel_ned_m_s, dtype=np.float64),
            int(measured_us), float(eph_m), float(sacc_m_s), float(epv_m)))

    def fuse_baro(self, height_m: float) -> bool:
        """Baro height above home [m] (up)."""
        return bool(fuse_baro_kernel(self.P, self.dx, self.nom, self._hist, self.status,
                                     self.rejected_n, self.fprm, float(height_m)))

    def fuse_mag(self, mag_frd_gauss) -> bool:
        """Magnetic heading (EKF2's EKF2_MAG_TYPE heading fusion): the body field rotated
        into NED by the estimated attitude, its horizontal direction against the earth
        field's. Heading only, so the magnetometer never corrects tilt (and, through the
        tilt-velocity correlation, velocity and position) but through the first-order
        coupling of a tilt error into the measured heading."""
        return bool(fuse_mag_kernel(self.P, self.dx, self.nom, self._hist, self.status,
                                    self.rejected_n, self.fprm,
                                    np.asarray(mag_frd_gauss, dtype=np.float64), self.field))

    def fusion_arrays(self) -> tuple:
        """The fusion kernels' arrays after ``P, dx, nom``: the history, its times, the
        status, the rejections, the GPS times, the parameters, the earth field."""
        return (self._hist, self._hist_t, self.status, self.rejected_n, self.gps_t,
                self.fprm, self.field)

    # -- status ---------------------------------------------------------------------------
    def sd(self, block: slice) -> np.ndarray:
        return np.sqrt(np.diag(self.P)[block])

    @property
    def state(self) -> np.ndarray:
        return self.nom
