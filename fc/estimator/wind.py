"""Wind from the rotor and body drag: PX4 EKF2's multicopter drag fusion, beside the EKF.

Physics. A multicopter's thrust is along body z, so the accelerometer's body-x/y specific
force is the aerodynamic drag of the air-relative velocity ``u = Rᵀ (v − w)`` alone (the
plant's drag, sim/quadrotor.py: ``f_i = −(d_i + c_i |u_i|) u_i``). With the EKF's velocity
and attitude the wind ``w`` is then observable: EKF2's drag fusion (PX4
src/modules/ekf2/EKF/aid_sources/drag/drag_fusion.cpp, ``EKF2_DRAG_CTRL``) predicts::

    a_i = −½ ρ u_i |u| / EKF2_BCOEF_i − EKF2_MCOEF u_i          i = body x, y

(bluff-body drag, ballistic coefficient [kg/m²], and rotor momentum drag [1/s]) and fuses
the measured ``a_i`` (accelerometer minus its bias estimate, averaged over the drag sample
interval) with variance ``max(EKF2_DRAG_NOISE, 0.5)`` behind a 5-sigma gate, as EKF2.

Filter. EKF2 carries the wind in its main state; here it is a small Kalman filter of its
own (the main EKF, fc/estimator/ekf.py, is unchanged) with four states: the wind north and
east [m/s] and the residual body-x/y accelerometer bias ``β = b − b̂`` [m/s²] the EKF has
not learnt. ``β`` stands for what EKF2's joint covariance knows and a decoupled wind filter
would otherwise forget: a horizontal accel bias reads exactly like drag, so in hover at a
fixed heading the wind is known only to ``σ_β / EKF2_MCOEF`` (yawing, or flying at other
headings, separates them as it separates the EKF's own bias from tilt). ``β`` starts with
the EKF's x/y bias covariance and walks with ``EKF2_ACC_B_NOISE``; when the EKF learns its
bias (yawing separates bias from tilt there too) β moves with it and takes the EKF's
variance (a pseudo-measurement, :func:`wind_step`); the wind walks with
``EKF2_WIND_NSD`` (EKF2's wind process noise) from ``WIND_INIT_SD_M_S``.

Rate. The accelerometer is averaged over ``DRAG_SAMPLE_PREDICTS`` EKF prediction periods
(EKF2 setDragData: at least 5 IMU samples of its 100 Hz filter: 20 Hz) and fused then, in
the air only (EKF2: ``in_air``); on the ground the drag model does not hold (the ground
reaction cancels the drag) and the filter only predicts.

Density. The plant's drag coefficients do not change with altitude, so the filter uses
the sea-level density ``RHO0`` both here and where fc/params.py converts the airframe's
``drag_quad_n_s2_m2`` into ``EKF2_BCOEF_*``, and does not scale ``EKF2_MCOEF`` by
``√(ρ/ρ0)`` (EKF2 does, for real rotors' mass flow): the model is the plant's, exactly.

WIND_COV (PX4 mavlink streams/WIND_COV.hpp): wind_x/y = north/east, wind_z 0,
``var_horiz = var_north + var_east``, ``var_vert`` 0. No I/O here.
"""

from __future__ import annotations

import math

import numpy as np

from fc.estimator.ekf import ERR, ES, NOM
from sim._jit import njit, njit_inline
from sim.layout import IMU_SLICES, layout
from sim.quat import to_dcm

#: ISA sea-level density [kg/m³] (PX4 atmosphere::kAirDensitySeaLevelStandardAtmos)
RHO0 = 1.225
#: EKF2 drag_fusion.cpp: the innovation gate [SD] and the floor of the noise [(m/s²)²]
DRAG_GATE_SD, DRAG_NOISE_MIN = 5.0, 0.5
#: EKF2 setDragData: the drag sample is the mean of at least this many filter samples
#: (its 100 Hz prediction), here EKF prediction periods (EKF2_PREDICT_US)
DRAG_SAMPLE_PREDICTS = 5
#: EKF2 drag_fusion.cpp: a ballistic coefficient at or below this turns the bluff-body
#: term off; a momentum coefficient at or below this turns that term off
BCOEF_MIN_KG_M2, MCOEF_MIN_1_S = 1.0, 0.001
#: initial wind standard deviation [m/s] per axis. EKF2 starts at 1 m/s
#: (initial_wind_uncertainty); 10 m/s here so that a start in a strong wind is inside the
#: reported uncertainty (the NEES test), the first samples pull the estimate there at once
WIND_INIT_SD_M_S = 10.0

#: the EKF's bias variance below β's by this factor counts as news about β (a yaw, a
#: thrust change); the EKF's slow drift in hover (its tilt-bias correlation, not
#: knowledge of the bias) does not, so β stays the conservative prior there
BETA_NEWS_RATIO = 2.0

AX, AY = IMU_SLICES.accel_frd_m_s2.start, IMU_SLICES.accel_frd_m_s2.start + 1
W, B = slice(0, 2), slice(2, 4)  # state: wind N/E, residual bias body x/y
#: the kernel's parameter vector (built from the parameter table at each step)
PRM = layout("WindParams", in_air=1, wind_nsd=1, acc_b_noise=1, bcoef_x=1, bcoef_y=1,
             mcoef=1, drag_noise=1)
#: the parameters PRM holds from the table
_PRM_NAMES = ("EKF2_WIND_NSD", "EKF2_ACC_B_NOISE", "EKF2_BCOEF_X", "EKF2_BCOEF_Y",
              "EKF2_MCOEF", "EKF2_DRAG_NOISE")
#: the kernel's counters: drag samples fused, rejected by the gate (per axis)
CNT = layout("WindCounts", fused=1, rejected=1)
#: the accelerometer's sums between two steps: body-x and body-y specific force [m/s²],
#: and the samples summed
SUMS = layout("WindSums", ax=1, ay=1, n=1)


@njit_inline
def accumulate(sums, ax, ay, every):
    """One IMU sample's body-x/y specific force into ``sums`` (:data:`SUMS`); at the
    ``every``-th sample the sums are cleared and ``(samples, mean x, mean y)`` returned
    for a step, else ``(0, 0, 0)``. :meth:`WindEstimator.sample` and the flight loop's
    compiled segment (fc/segment.py) both call it."""
    sums[SUMS.ax] += ax
    sums[SUMS.ay] += ay
    sums[SUMS.n] += 1.0
    n = sums[SUMS.n]
    if n < every:
        return 0, 0.0, 0.0
    mean_x, mean_y = sums[SUMS.ax] / n, sums[SUMS.ay] / n
    for i in range(SUMS.size):
        sums[i] = 0.0
    return int(n), mean_x, mean_y


@njit
def _scalar_update(x, p_mat, h, nu, r):
    """Fuse one scalar of innovation ``nu``, row ``h``, variance ``r`` (Joseph form, so
    ``P`` stays symmetric and positive at 20 Hz for hours). Returns the innovation
    variance."""
    n = x.shape[0]
    ph = p_mat @ h
    s = r
    for i in range(n):
        s += h[i] * ph[i]
    k = ph / s
    for i in range(n):
        x[i] += k[i] * nu
    a = np.eye(n)
    for i in range(n):
        for j in range(n):
            a[i, j] -= k[i] * h[j]
    p_new = a @ p_mat @ a.T
    for i in range(n):
        for j in range(n):
            p_mat[i, j] = p_new[i, j] + r * k[i] * k[j]
    return s


@njit
def _innovation_variance(p_mat, h, r):
    s = r
    n = h.shape[0]
    for i in range(n):
        for j in range(n):
            s += h[i] * p_mat[i, j] * h[j]
    return s


@njit
def wind_step(x, p_mat, nom, ekf_p, bias_ref, ax, ay, dt, prm, innov, ratio, counts):
    """One drag sample interval: predict over ``dt``, follow the EKF's bias, then, in the
    air, fuse the mean body-x/y specific force ``ax, ay`` (EKF2 drag_fusion.cpp's model
    and gate).

    Following the EKF's bias: β is the bias the EKF has not learnt. When the EKF's
    estimate moves by Δ (it learns the x/y bias from yawing or thrust changes: gravity and
    GPS, information independent of the drag), the residual moves by −Δ; and when the
    EKF's bias variance falls below 1/BETA_NEWS_RATIO of β's, that is news about β:
    "β = 0 to the EKF's variance", fused as a pseudo-measurement of variance
    ``R = 1 / (1/P_ekf − 1/P_β)`` so that β's variance becomes the EKF's (the wind,
    correlated with β, moves with it)."""
    q_w = prm[PRM.wind_nsd] ** 2 * dt  # density² dt (EKF2: wind_vel_nsd)
    q_b = (prm[PRM.acc_b_noise] * dt) ** 2  # the EKF's convention (ekf.py)
    p_mat[0, 0] += q_w
    p_mat[1, 1] += q_w
    p_mat[2, 2] += q_b
    p_mat[3, 3] += q_b
    ba, eb = NOM.accel_bias_m_s2, ERR.accel_bias_m_s2
    for i in range(2):  # the residual moves by −Δ when the EKF's estimate moves by Δ
        x[2 + i] -= nom[ba + i] - bias_ref[i]
        bias_ref[i] = nom[ba + i]
    h = np.zeros(4)
    for i in range(2):  # the EKF's bias variance far below β's: "β = 0" to its variance
        j = 2 + i
        p_ekf, p_beta = ekf_p[eb + i, eb + i], p_mat[j, j]
        if p_ekf > 0.0 and p_beta > BETA_NEWS_RATIO * p_ekf:
            h[:] = 0.0
            h[j] = 1.0
            _scalar_update(x, p_mat, h, -x[j], 1.0 / (1.0 / p_ekf - 1.0 / p_beta))
    if prm[PRM.in_air] < 0.5:
        return
    bx, by, mcoef = prm[PRM.bcoef_x], prm[PRM.bcoef_y], prm[PRM.mcoef]
    use_bx, use_by, use_m = bx > BCOEF_MIN_KG_M2, by > BCOEF_MIN_KG_M2, \
        mcoef > MCOEF_MIN_1_S
    if not (use_bx or use_by or use_m):
        return
    if not use_m:
        mcoef = 0.0
    r = to_dcm(nom[NOM.q_frd_to_ned:NOM.q_frd_to_ned + 4])  # body -> NED
    v = NOM.vel_ned_m_s
    rel = np.array([nom[v] - x[0], nom[v + 1] - x[1], nom[v + 2]])  # EKF2: no vertical wind
    u = r.T @ rel  # air-relative velocity, body FRD
    speed = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    binv = np.zeros(2)
    if use_bx:
        binv[0] = 1.0 / bx
    if use_by:
        binv[1] = 1.0 / by
    uxy = math.sqrt(u[0] * u[0] + u[1] * u[1])
    if use_bx and use_by and uxy > 1e-6:
        # EKF2: an elliptic distribution between the two axes' coefficients
        e = math.sqrt((binv[0] * u[0]) ** 2 + (binv[1] * u[1]) ** 2) / uxy
        binv[0] = e
        binv[1] = e
    noise = max(prm[PRM.drag_noise], DRAG_NOISE_MIN)
    measured = (ax - nom[ba], ay - nom[ba + 1])
    da_du = np.zeros(3)
    for i in range(2):
        if not (binv[i] > 0.0 or use_m):
            continue
        k_b = 0.5 * RHO0 * binv[i]
        predicted = -k_b * u[i] * speed - mcoef * u[i] + x[2 + i]
        # ∂a_i/∂u_k = −mcoef δ_ik − k_b (δ_ik |u| + u_i u_k / |u|); ∂u/∂w_j = −Rᵀ e_j
        da_du[:] = 0.0
        da_du[i] = -mcoef - k_b * speed
        if speed > 1e-6:
            for k in range(3):
                da_du[k] -= k_b * u[i] * u[k] / speed
        h[:] = 0.0
        for j in range(2):
            h[j] = -(da_du[0] * r[j, 0] + da_du[1] * r[j, 1] + da_du[2] * r[j, 2])
        h[2 + i] = 1.0
        s = _innovation_variance(p_mat, h, noise)
        nu = measured[i] - predicted
        innov[i] = nu
        ratio[i] = nu * nu / (DRAG_GATE_SD * DRAG_GATE_SD * s)
        if not (ratio[i] < 1.0 and math.isfinite(s)):
            counts[CNT.rejected] += 1
            continue
        _scalar_update(x, p_mat, h, nu, noise)
        counts[CNT.fused] += 1




class WindEstimator:
    """Wind north/east from the drag the accelerometer reads (module docstring).

    Parameters
    ----------
    ekf : fc.estimator.ekf.Ekf
        The filter whose velocity, attitude and accel bias the drag is referred to.
    params : mapping
        EKF2_DRAG_CTRL, EKF2_DRAG_NOISE, EKF2_BCOEF_X/Y, EKF2_MCOEF, EKF2_WIND_NSD,
        EKF2_ACC_B_NOISE (read at each step, so a change applies at once).
    imu_dt_s : float
        The IMU sample period (one :meth:`sample` call per sample).
    """

    def __init__(self, ekf, params, imu_dt_s: float):
        self.ekf = ekf
        self.params = params
        self.imu_dt = float(imu_dt_s)
        self.every = DRAG_SAMPLE_PREDICTS * ekf.predict_every
        self.x = np.zeros(4)
        self.P = np.zeros((4, 4))
        self.started = False  # the first in-air step started the states
        #: the flight controller's "in the air" (the runner wires the land detector)
        self.in_air = lambda: False
        self.innov = np.zeros(2)
        self.test_ratio = np.zeros(2)
        self.counts = np.zeros(CNT.size, dtype=np.int64)
        self._prm = np.zeros(PRM.size)
        self.sums = np.zeros(SUMS.size)  # the samples since the last step (accumulate)
        self._bias_ref = np.zeros(2)  # the EKF's x/y accel bias β is relative to
        #: whether _prm's parameters must be read again from the table: always for a plain
        #: mapping, after a change of one of them for a ParamStore (its listeners)
        self._prm_stale = True
        self._prm_static = hasattr(params, "subscribe")
        if self._prm_static:
            params.subscribe(_PRM_NAMES, self._params_changed)

    @property
    def fused(self) -> int:
        return int(self.counts[CNT.fused])

    @property
    def rejected(self) -> int:
        return int(self.counts[CNT.rejected])

    # -- per IMU sample ------------------------------------------------------------------
    def sample(self, imu) -> None:
        """One IMU sample (after the EKF's prediction of it): accumulate, step when due."""
        n, ax, ay = accumulate(self.sums, imu[AX], imu[AY], self.every)
        if n:
            self.step(ax, ay, n * self.imu_dt)

    def samples_before_step(self) -> int:
        """IMU samples :meth:`sample` only accumulates before the one that steps."""
        return max(0, self.every - 1 - int(self.sums[SUMS.n]))

    def compiled_step(self) -> np.ndarray | None:
        """For a compiled segment (fc/segment.py): ``wind_step``'s parameter vector when
        a step now is that kernel alone, as :meth:`step` would run it (the states
        started, drag fusion on, the EKF aligned: nothing a segment changes, nor the
        parameters or the land detector), else None (the step is :meth:`step`'s)."""
        if not (self.started and self.params["EKF2_DRAG_CTRL"] and self.ekf.aligned):
            return None
        self._step_params(self.in_air())
        return self._prm

    def accumulated(self) -> tuple[float, float, int]:
        """The body-x/y specific force summed since the last step [m/s²], and the count."""
        s = self.sums
        return float(s[SUMS.ax]), float(s[SUMS.ay]), int(s[SUMS.n])

    # -- filter --------------------------------------------------------------------------
    def start(self) -> None:
        """Wind zero to WIND_INIT_SD_M_S, β zero to the EKF's x/y bias covariance."""
        self.x[:] = 0.0
        self.P[:] = 0.0
        self.P[W, W] = np.eye(2) * WIND_INIT_SD_M_S**2
        b = ES.accel_bias_m_s2.start
        self.P[B, B] = self.ekf.P[b:b + 2, b:b + 2]
        self._bias_ref[:] = self.ekf.nom[NOM.accel_bias_m_s2:NOM.accel_bias_m_s2 + 2]
        self.started = True

    def step(self, accel_x_m_s2: float, accel_y_m_s2: float, dt_s: float) -> None:
        """Predict over ``dt_s``, then fuse the mean body-x/y specific force of it."""
        p = self.params
        if not p["EKF2_DRAG_CTRL"] or not self.ekf.aligned:
            self.started = False
            return
        in_air = self.in_air()
        if not self.started:
            if not in_air:
                return
            self.start()
        self._step_params(in_air)
        wind_step(self.x, self.P, self.ekf.nom, self.ekf.P, self._bias_ref, accel_x_m_s2,
                  accel_y_m_s2, dt_s, self._prm, self.innov, self.test_ratio, self.counts)

    def kernel_arrays(self) -> tuple:
        """The sums (:func:`accumulate`), then ``wind_step``'s arrays after the EKF's (as
        :meth:`step` passes them): the state, its covariance, the bias reference, the
        parameters, the innovations, the test ratios, the counters."""
        return self.sums, self.x, self.P, self._bias_ref, self._prm, self.innov, \
            self.test_ratio, self.counts

    def _params_changed(self, name: str, value: float) -> None:
        self._prm_stale = True

    def _step_params(self, in_air: bool) -> None:
        """``wind_step``'s parameter vector from the parameter table, now (the table's
        part read again only after a change, for a ParamStore: ~2 µs of each segment)."""
        p, prm = self.params, self._prm
        prm[PRM.in_air] = 1.0 if in_air else 0.0
        if not self._prm_stale:
            return
        self._prm_stale = not self._prm_static
        prm[PRM.wind_nsd] = p["EKF2_WIND_NSD"]
        prm[PRM.acc_b_noise] = p["EKF2_ACC_B_NOISE"]
        prm[PRM.bcoef_x] = p["EKF2_BCOEF_X"]
        prm[PRM.bcoef_y] = p["EKF2_BCOEF_Y"]
        prm[PRM.mcoef] = p["EKF2_MCOEF"]
        prm[PRM.drag_noise] = p["EKF2_DRAG_NOISE"]

    # -- output --------------------------------------------------------------------------
    @property
    def wind_ned_m_s(self) -> np.ndarray:
        return np.array([self.x[0], self.x[1], 0.0])

    def estimate(self) -> tuple[np.ndarray, float, float]:
        """For WIND_COV: wind NED [m/s], horizontal variance (north + east, as PX4) and
        vertical variance (0: none estimated, as PX4) [m²/s²]; before the states start
        (on the ground, drag fusion off): zero wind of unknown (NaN) variance."""
        if not self.started:
            return np.zeros(3), math.nan, math.nan
        return self.wind_ned_m_s, float(self.P[0, 0] + self.P[1, 1]), 0.0
