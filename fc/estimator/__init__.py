"""State estimators the controllers fly on, selected by ``FC_EST_TYPE`` (at boot).

- ``truth`` (0, default): the plant's true state, a perfect estimate (ideal mode: the
  comparisons of the control laws and the exact-number tests use it).
- ``ekf`` (1): :class:`fc.estimator.ekf.Ekf` fed by the simulated sensors (sim/sensors.py):
  IMU every tick, baro 20 Hz, mag 50 Hz, GPS 8 Hz with its latency; beside it the wind
  from the drag (:class:`fc.estimator.wind.WindEstimator`, EKF2_DRAG_CTRL).

Both implement :class:`Estimator`: ``update(time_us) -> ndarray`` in the plant's state
layout (sim/layout.py STATE), preflight and health for the commander and telemetry, and
the filter, sensors and GPS solution behind the estimate (None on truth), so the
flight controller and the MAVLink streams read one interface whatever the kind. No I/O.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from fc.estimator.ekf import ERR, ES, Ekf, fuse_baro_kernel, fuse_mag_kernel, receive_gps_kernel
from fc.estimator.wind import WindEstimator
from sim._jit import njit
from sim.geodesy import geodetic_to_ned
from sim.layout import IMU_SLICES
from sim.sensors import BARO, GPSR, NEW_BARO, NEW_GPS, NEW_MAG, GpsReading, Sensors, isa_altitude_m

#: FC_EST_TYPE values
TRUTH, EKF = 0, 1
NAMES = {TRUTH: "truth", EKF: "ekf"}

# convergence for arming: this vehicle's own gates, PX4 has none like them (its commander
# arms on EKF2's innovation test ratios and GPS checks; the test ratios are checked here
# too). GPS must have been fused this long [s], the horizontal position/velocity/tilt
# standard deviations below these [m, m/s, rad]; the fix is used only with at least
# EKF2_REQ_NSATS satellites and eph below EKF2_REQ_EPH (parameters)
REQ_GPS_FUSED_S, REQ_POS_SD_M, REQ_VEL_SD_M_S, REQ_TILT_SD_RAD = 1.0, 1.0, 0.5, 0.05
#: beyond these standard deviations the estimate counts as diverged [m, m/s]
DIVERGED_POS_SD_M, DIVERGED_VEL_SD_M_S = 50.0, 10.0
#: GPS (position or velocity) and baro innovations both beyond these: the estimate is
#: lost [m, m/s]
LOST_INNOV_M, LOST_VEL_INNOV_M_S = 10.0, 5.0
#: accelerometer/magnetometer averaging time for the initial alignment at rest [s]
ALIGN_S = 0.3
#: GPS not fused for this long counts as lost (PX4: EKF2 gps timeout 0.5 s .. a few s) [s]
GPS_TIMEOUT_S = 1.0


@njit
def _beyond(v, limit):
    """``np.abs(v).max() > limit``, NaN as numpy has it (a NaN makes the max NaN: False)."""
    worst = 0.0
    for x in v:
        if math.isnan(x):
            return False
        worst = max(worst, abs(x))
    return worst > limit


@njit
def _lost(pos_innov, vel_innov, hgt_innov):
    """:attr:`EkfEstimator.lost` of the last innovations (GPS position, velocity, baro)."""
    gps_off = _beyond(pos_innov, LOST_INNOV_M) or _beyond(vel_innov, LOST_VEL_INNOV_M_S)
    return gps_off and _beyond(hgt_innov, LOST_INNOV_M)


@njit
def _diverged(nom, p_mat, pos_innov, vel_innov, hgt_innov):
    """:attr:`EkfEstimator.diverged` of an aligned filter, in one call (the navigation
    task asks at its rate): not finite, lost, or the position or velocity standard
    deviation beyond DIVERGED_*."""
    for x in nom:
        if not math.isfinite(x):
            return True
    n = p_mat.shape[0]
    for i in range(n):
        for j in range(n):
            if not math.isfinite(p_mat[i, j]):
                return True
    if _lost(pos_innov, vel_innov, hgt_innov):
        return True
    sd = np.empty(3)
    for k in range(2):
        at = ERR.pos_ned_m if k == 0 else ERR.vel_ned_m_s
        for i in range(3):
            sd[i] = np.sqrt(p_mat[at + i, at + i])
        if _beyond(sd, DIVERGED_POS_SD_M if k == 0 else DIVERGED_VEL_SD_M_S):
            return True
    return False


@njit
def fuse_aiding(flags, now_us, baro, mag, gps_row, home_alt_m, frame, p_mat, dx, nom, hist,
                hist_t, stat, rejected, gps_t, fprm, field, recv, delivered):
    """:meth:`EkfEstimator.update`'s fusions of a tick's aiding readings (the NEW_* flags
    of sim.sensors.aid_kernel) with no sensor blocked: the baro height, the magnetic
    heading, the GPS solution delivered (``gps_row``, its position from the home frame
    ``frame``: ``receive_gps_kernel``; ``recv`` gets the delivery count ``delivered``,
    then whether a fix is held). The compiled segment's (fc/segment.py); the Python path
    calls the same fusion kernels."""
    if flags & NEW_BARO:
        fuse_baro_kernel(p_mat, dx, nom, hist, stat, rejected, fprm,
                         isa_altitude_m(baro[BARO.pa]) - home_alt_m)
    if flags & NEW_MAG:
        fuse_mag_kernel(p_mat, dx, nom, hist, stat, rejected, fprm, mag, field)
    if flags & NEW_GPS:
        pos = np.empty(3)
        geodetic_to_ned(gps_row[GPSR.lat_deg], gps_row[GPSR.lon_deg],
                        gps_row[GPSR.alt_amsl_m], frame, pos)
        v = GPSR.vel_ned_m_s
        recv[0] = delivered
        receive_gps_kernel(p_mat, dx, nom, hist, hist_t, stat, rejected, gps_t, fprm,
                           recv[1:2], now_us, pos, gps_row[v:v + 3],
                           int(gps_row[GPSR.time_us]), gps_row[GPSR.fix_type],
                           gps_row[GPSR.satellites], gps_row[GPSR.eph_m],
                           gps_row[GPSR.sacc_m_s], gps_row[GPSR.epv_m])


@runtime_checkable
class Estimator(Protocol):
    """What the flight controller and telemetry read from an estimator (either kind)."""

    name: str
    ekf: Ekf | None
    """The filter (ESTIMATOR_STATUS test ratios, uncertainties), None on truth."""
    sensors: Sensors | None
    """The simulated sensors it reads (HIGHRES_IMU, SCALED_*; failure injection), None on
    truth (ideal mode: telemetry derives the readings from the state)."""
    gps: GpsReading | None
    """The latest GPS solution received (GPS_RAW_INT), None before the first or on truth."""

    def update(self, time_us: int) -> np.ndarray:
        """The estimate after the tick ending at ``time_us`` (STATE layout)."""

    def preflight(self) -> str | None:
        """Why the estimate is not good enough to arm on, or None."""

    def gps_ok(self, time_us: int | None = None) -> bool:
        """A horizontal position reference is being fused (always, on truth)."""

    @property
    def healthy(self) -> bool: ...

    @property
    def diverged(self) -> bool: ...

    @property
    def lost(self) -> bool: ...

    @property
    def height_sd_m(self) -> float:
        """Standard deviation of the height estimate [m] (0: exact)."""


class TruthEstimator:
    """The plant's state as the estimate (``source()`` returns it each tick): a perfect
    estimate, with no filter, sensors or receiver behind it."""

    name = "truth"
    ekf: Ekf | None = None
    sensors: Sensors | None = None
    gps: GpsReading | None = None
    healthy, diverged, lost = True, False, False
    height_sd_m = 0.0

    def __init__(self, source):
        self.source = source

    def update(self, time_us: int) -> np.ndarray:
        # the plant's step is pure (a new array each tick): no copy needed
        return self.source()

    def preflight(self) -> str | None:
        return None

    def gps_ok(self, time_us: int | None = None) -> bool:
        return True


class EkfEstimator:
    """The EKF on the simulated sensors. ``sensors`` is a :class:`sim.sensors.Sensors`
    sampled by the world before the FC's tasks run; ``geo`` the home frame."""

    name = "ekf"

    def __init__(self, sensors, params, geo, gravity_m_s2: float, imu_dt_s: float):
        self.sensors = sensors
        self.geo = geo
        self.home_alt_m = geo.home[2]
        self.ekf = Ekf(params, sensors.field_ned_gauss, gravity_m_s2, imu_dt_s)
        #: the wind from the drag the accelerometer reads (EKF2_DRAG_CTRL, wind.py)
        self.wind = WindEstimator(self.ekf, params, imu_dt_s)
        self.out = self.ekf.out
        self._gps_obj: GpsReading | None = None  # the latest GPS solution received,
        self._gps_at = 0  # of this delivery count (Sensors.gps_delivered)
        #: the delivery count of the latest received (a compiled segment's fuse_aiding
        #: writes it: the sensors' latest then), whether a good fix is held (have_fix)
        self.received = np.zeros(2, dtype=np.int64)
        self.blocked: set[str] = set()  # aiding sensors cut by failure injection
        self._align_sum = np.zeros(6)  # [accel FRD (3), mag FRD (3)]
        self._align_n = [0, 0]

    def update(self, time_us: int) -> np.ndarray:
        s, ekf = self.sensors, self.ekf
        imu = s.imu
        if not ekf.aligned:
            # at rest after boot: average the accelerometer and magnetometer over
            # ALIGN_S before taking tilt and heading from them (EKF2 low-passes them too)
            self._align_sum[0:3] += imu[IMU_SLICES.accel_frd_m_s2]
            self._align_n[0] += 1
            if s.new_mag:
                self._align_sum[3:6] += s.mag_frd_gauss
                self._align_n[1] += 1
            if self._align_n[0] * ekf.imu_dt >= ALIGN_S and self._align_n[1] > 0:
                ekf.align(self._align_sum[0:3] / self._align_n[0],
                          self._align_sum[3:6] / self._align_n[1],
                          (0.0, 0.0, -(s.baro_alt_amsl_m - self.home_alt_m)))
            return self.out
        ekf.predict(imu[IMU_SLICES.gyro_frd_rad_s], imu[IMU_SLICES.accel_frd_m_s2], time_us)
        self.wind.sample(imu)
        if s.new_baro and "baro" not in self.blocked:
            ekf.fuse_baro(isa_altitude_m(s.baro_pa) - self.home_alt_m)
        if s.new_mag and "mag" not in self.blocked:
            ekf.fuse_mag(s.mag_frd_gauss)
        if s.new_gps and "gps" not in self.blocked:
            self._gps(s.gps)
        return self.out

    @property
    def gps(self) -> GpsReading | None:
        """The latest GPS solution received (GPS_RAW_INT), None before the first."""
        n = int(self.received[0])
        if n != self._gps_at:  # received in a compiled segment: the sensors' latest
            self._gps_obj, self._gps_at = self.sensors.gps, n
        return self._gps_obj

    @property
    def have_fix(self) -> bool:
        """A good fix is held (the first one reset the horizontal state)."""
        return bool(self.received[1])

    def _gps(self, g) -> None:
        self._gps_obj = g
        self._gps_at = self.received[0] = self.sensors.gps_delivered
        ekf = self.ekf
        pos = self.geo.to_ned(g.lat_deg, g.lon_deg, g.alt_amsl_m)
        receive_gps_kernel(ekf.P, ekf.dx, ekf.nom, ekf._hist, ekf._hist_t, ekf.status,
                           ekf.rejected_n, ekf.gps_t, ekf.fprm, self.received[1:2],
                           int(ekf.time_us), pos, np.asarray(g.vel_ned_m_s, dtype=np.float64),
                           int(g.time_us), float(g.fix_type), float(g.satellites),
                           float(g.eph_m), float(g.sacc_m_s), float(g.epv_m))

    # -- status ---------------------------------------------------------------------------
    def gps_ok(self, time_us: int | None = None) -> bool:
        t = self.ekf.time_us if time_us is None else time_us
        last = self.ekf.last_gps_fuse_us
        return last is not None and t - last <= GPS_TIMEOUT_S * 1e6

    def preflight(self) -> str | None:
        """Why the estimate is not good enough to arm on, or None (PX4's wording)."""
        ekf = self.ekf
        if not ekf.aligned:
            return "attitude not aligned"
        if self.gps is None or self.gps.fix_type < 3:
            return "GPS fix too low"
        if self.gps.satellites < ekf.p["EKF2_REQ_NSATS"]:
            return "not enough GPS satellites"
        if not self.gps_ok() or ekf.gps_fused_since_us is None or \
                ekf.time_us - ekf.gps_fused_since_us < REQ_GPS_FUSED_S * 1e6:
            return "estimate not converged (GPS)"
        if ekf.sd(ES.pos_ned_m)[0:2].max() > REQ_POS_SD_M:
            return "horizontal position estimate error too high"
        if ekf.sd(ES.vel_ned_m_s).max() > REQ_VEL_SD_M_S:
            return "velocity estimate error too high"
        if ekf.sd(ES.rot_ned_rad)[0:2].max() > REQ_TILT_SD_RAD:
            return "attitude estimate error too high"
        if max(ekf.test_ratio.values()) > 1.0:
            return "estimator innovation test failed"
        return None

    @property
    def healthy(self) -> bool:
        return self.ekf.aligned and all(math.isfinite(v) for v in self.ekf.nom)

    @property
    def height_sd_m(self) -> float:
        if not self.ekf.aligned:
            return 0.0
        return float(np.sqrt(self.ekf.P[ERR.pos_ned_m + 2, ERR.pos_ned_m + 2]))

    @property
    def diverged(self) -> bool:
        """Not finite, or the position/velocity uncertainty beyond any use (EKF2 resets
        or declares the estimate invalid there; this vehicle lands)."""
        ekf = self.ekf
        if not ekf.aligned:
            return False
        innov = ekf.innov
        return bool(_diverged(ekf.nom, ekf.P, innov["pos"], innov["vel"], innov["hgt"]))

    @property
    def lost(self) -> bool:
        """Both independent references (GPS position or velocity, baro height) disagree
        with the estimate beyond LOST_*: the estimate, not a sensor, is wrong (a failed
        IMU)."""
        innov = self.ekf.innov
        return bool(_lost(innov["pos"], innov["vel"], innov["hgt"]))


def make_estimator(kind: int, sim_state_source, sensors, params, geo, airframe, base_rate_hz
                   ) -> Estimator:
    if kind == EKF:
        return EkfEstimator(sensors, params, geo, airframe.gravity_m_s2, 1.0 / base_rate_hz)
    return TruthEstimator(sim_state_source)
