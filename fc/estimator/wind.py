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
variance (a pseudo-measurement, :meth:`WindEstimator._follow_the_ekf_bias`); the wind walks with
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

from fc.estimator.ekf import ES, NS
from sim.layout import IMU_SLICES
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


class WindEstimator:
    """Wind north/east from the drag the accelerometer reads (module docstring).

    Parameters
    ----------
    ekf : fc.estimator.ekf.Ekf
        The filter whose velocity, attitude and accel bias the drag is referred to.
    params : mapping
        EKF2_DRAG_CTRL, EKF2_DRAG_NOISE, EKF2_BCOEF_X/Y, EKF2_MCOEF, EKF2_WIND_NSD,
        EKF2_ACC_B_NOISE (read at each fusion, so a change applies at once).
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
        self.started = False  # the first in-air fusion started the states
        #: the flight controller's "in the air" (the runner wires the land detector)
        self.in_air = lambda: False
        self.innov = np.zeros(2)
        self.test_ratio = np.zeros(2)
        self.fused = 0
        self.rejected = 0
        self._ax = self._ay = 0.0
        self._n = 0
        self._bias_ref = np.zeros(2)  # the EKF's x/y accel bias β is relative to

    # -- per IMU sample ------------------------------------------------------------------
    def sample(self, imu) -> None:
        """One IMU sample (after the EKF's prediction of it): accumulate, fuse when due."""
        self._ax += imu[AX]
        self._ay += imu[AY]
        self._n += 1
        if self._n >= self.every:
            n = self._n
            ax, ay = self._ax / n, self._ay / n
            self._ax = self._ay = 0.0
            self._n = 0
            self.step(ax, ay, n * self.imu_dt)

    # -- filter --------------------------------------------------------------------------
    def start(self) -> None:
        """Wind zero to WIND_INIT_SD_M_S, β zero to the EKF's x/y bias covariance."""
        self.x[:] = 0.0
        self.P[:] = 0.0
        self.P[W, W] = np.eye(2) * WIND_INIT_SD_M_S**2
        b = ES.accel_bias_m_s2.start
        self.P[B, B] = self.ekf.P[b:b + 2, b:b + 2]
        self._bias_ref[:] = self.ekf.nom[NS.accel_bias_m_s2][0:2]
        self.started = True

    def _follow_the_ekf_bias(self) -> None:
        """β is the bias the EKF has not learnt. When the EKF's estimate moves by Δ (it
        learns the x/y bias from yawing or thrust changes: gravity and GPS, information
        independent of the drag), the residual moves by −Δ; and when the EKF's bias
        variance falls below half of β's, that is news about β: "β = 0 to the EKF's variance",
        fused as a pseudo-measurement of variance ``R = 1 / (1/P_ekf − 1/P_β)`` so that
        β's variance becomes the EKF's (the wind, correlated with β, moves with it)."""
        b_now = self.ekf.nom[NS.accel_bias_m_s2][0:2]
        self.x[B] -= b_now - self._bias_ref
        self._bias_ref[:] = b_now
        b = ES.accel_bias_m_s2.start
        for i in (2, 3):
            p_ekf, p_beta = self.ekf.P[b + i - 2, b + i - 2], self.P[i, i]
            if not p_beta > BETA_NEWS_RATIO * p_ekf > 0.0:
                continue
            r = 1.0 / (1.0 / p_ekf - 1.0 / p_beta)
            k = self.P[:, i] / (p_beta + r)
            self.x -= k * self.x[i]
            a = np.eye(4)
            a[:, i] -= k
            self.P = a @ self.P @ a.T + r * np.outer(k, k)

    def step(self, accel_x_m_s2: float, accel_y_m_s2: float, dt_s: float) -> None:
        """Predict over ``dt_s``, then fuse the mean body-x/y specific force of it."""
        p = self.params
        if not p["EKF2_DRAG_CTRL"] or not self.ekf.aligned:
            self.started = False
            return
        if not self.started:
            if not self.in_air():
                return
            self.start()
        q_w = p["EKF2_WIND_NSD"] ** 2 * dt_s  # density² dt (EKF2: wind_vel_nsd)
        q_b = (p["EKF2_ACC_B_NOISE"] * dt_s) ** 2  # the EKF's convention (ekf.py)
        self.P[0, 0] += q_w
        self.P[1, 1] += q_w
        self.P[2, 2] += q_b
        self.P[3, 3] += q_b
        self._follow_the_ekf_bias()
        if self.in_air():
            self._fuse(accel_x_m_s2, accel_y_m_s2)

    def _fuse(self, ax: float, ay: float) -> None:
        p, ekf = self.params, self.ekf
        bx, by = p["EKF2_BCOEF_X"], p["EKF2_BCOEF_Y"]
        mcoef = p["EKF2_MCOEF"]
        use_bx, use_by, use_m = bx > BCOEF_MIN_KG_M2, by > BCOEF_MIN_KG_M2, \
            mcoef > MCOEF_MIN_1_S
        if not (use_bx or use_by or use_m):
            return
        mcoef = mcoef if use_m else 0.0
        r = to_dcm(ekf.nom[NS.q_frd_to_ned])  # body -> NED
        v = ekf.nom[NS.vel_ned_m_s]
        rel = np.array([v[0] - self.x[0], v[1] - self.x[1], v[2]])  # EKF2: no vertical wind
        u = r.T @ rel  # air-relative velocity, body FRD
        speed = math.sqrt(u @ u)
        binv = np.array([1.0 / bx if use_bx else 0.0, 1.0 / by if use_by else 0.0])
        if use_bx and use_by and math.hypot(u[0], u[1]) > 1e-6:
            # EKF2: an elliptic distribution between the two axes' coefficients
            binv[:] = math.hypot(binv[0] * u[0], binv[1] * u[1]) / math.hypot(u[0], u[1])
        bias = ekf.nom[NS.accel_bias_m_s2]
        measured = (ax - bias[0], ay - bias[1])
        noise = max(p["EKF2_DRAG_NOISE"], DRAG_NOISE_MIN)
        # ∂u/∂w_j = −Rᵀ e_j (j = north, east): rows of R
        du_dw = -r[0:2, :].T  # (3 body axes, 2 wind axes)
        for i in (0, 1):
            if not (binv[i] > 0.0 or use_m):
                continue
            k_b = 0.5 * RHO0 * binv[i]
            predicted = -k_b * u[i] * speed - mcoef * u[i] + self.x[2 + i]
            # ∂a_i/∂u_k = −mcoef δ_ik − k_b (δ_ik |u| + u_i u_k / |u|)
            da_du = np.zeros(3)
            da_du[i] = -mcoef - k_b * speed
            if speed > 1e-6:
                da_du -= k_b * u[i] * u / speed
            h = np.zeros(4)
            h[W] = da_du @ du_dw
            h[2 + i] = 1.0
            ph = self.P @ h
            s = h @ ph + noise
            nu = measured[i] - predicted
            self.innov[i] = nu
            self.test_ratio[i] = nu * nu / (DRAG_GATE_SD**2 * s)
            if self.test_ratio[i] >= 1.0 or not math.isfinite(s):
                self.rejected += 1
                continue
            k = ph / s
            self.x += k * nu
            # Joseph form: P stays symmetric and positive at 20 Hz for hours
            a = np.eye(4) - np.outer(k, h)
            self.P = a @ self.P @ a.T + noise * np.outer(k, k)
            self.fused += 1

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
