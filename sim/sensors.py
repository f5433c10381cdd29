"""Sensor models: IMU, barometer, magnetometer and GPS as functions of the plant's true state.

Each reading is the truth plus seeded noise: the same seed and the same flight give the
same readings bit for bit (one ``numpy.random.PCG64`` stream per sensor, drawn in blocks).
Nothing here knows about the flight controller; the runner hands the readings to it.

Models (defaults in fc/params.py SENSOR_PARAMS, each with its source; an airframe file's
``[sensors]`` table overrides them, and they are parameters ``SIM_*`` at run time):

- IMU, every base tick (1 kHz): ``gyro = ω + b_g + n_g``, ``accel = f + b_a + n_a`` with
  ``f = Rᵀ(a − g e3)`` the plant's specific force (ground reaction included). White noise
  of density ``N`` [unit/√Hz] has standard deviation ``N/√dt`` per sample; each bias is a
  first-order Gauss-Markov process with driving density ``K`` [unit/s/√Hz] and correlation
  time ``τ`` (a random walk for ``τ = 0``), plus a turn-on bias drawn once at boot. This is
  the model of PX4 SITL's Gazebo-classic IMU plugin (gazebo_imu_plugin, ADIS16448 numbers)
  and of Kalibr's IMU noise model: the Allan deviation has slope −½ with
  ``σ(τ=1 s) = N`` and slope +½ with ``σ(τ=3 s) = K`` (tests/sim/test_sensors.py).
- Barometer at 20 Hz: pressure of the ISA troposphere at the true altitude AMSL
  (``T = 288.15 K − 0.0065 K/m · h``, ``p = 101325 Pa (T/288.15 K)^5.2559``), plus white
  noise and a linear drift; temperature of the same atmosphere.
- Magnetometer at 50 Hz: the World Magnetic Model (pygeomag, WMM-2025) field at home,
  rotated into the body, plus white noise [gauss].
- GPS at 8 Hz (PX4 sensor_gps_sim: 125 ms), delivered ``SIM_GPS_DELAY`` after it was
  measured: position and velocity plus first-order Gauss-Markov noise (PX4 sensor_gps_sim's
  model and constants), 3D fix with ``SIM_GPS_NSAT`` satellites, PX4's eph/epv/hdop/vdop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim._jit import njit, njit_inline
from sim.geodesy import ned_to_geodetic
from sim.layout import IMU, IMU_SLICES, STATE, layout
from sim.quadrotor import _P, ENV_SIZE, _specific_force_kernel, pack_params
from sim.quat import to_dcm

# ISA troposphere (ICAO Doc 7488; the same constants as PX4's sensor_baro_sim and
# ArduPilot's AP_Baro): sea-level temperature and pressure, lapse rate, g M / (R L)
ISA_T0_K, ISA_P0_PA, ISA_LAPSE_K_M, ISA_EXPONENT = 288.15, 101325.0, 0.0065, 5.2558774


#: the models' constants: key (the airframe file's ``[sensors]`` table, ``Sensors.values``)
#: -> parameter. Defaults, ranges and sources are the parameters' (fc/params.py
#: SENSOR_PARAMS: the one table).
SENSOR_PARAM: dict[str, str] = {
    "gyro_noise": "SIM_GYRO_ND",
    "gyro_bias_rw": "SIM_GYRO_RW",
    "gyro_bias_tau": "SIM_GYRO_TAU",
    "gyro_bias_on": "SIM_GYRO_B0",
    "accel_noise": "SIM_ACC_ND",
    "accel_bias_rw": "SIM_ACC_RW",
    "accel_bias_tau": "SIM_ACC_TAU",
    "accel_bias_on": "SIM_ACC_B0",
    "baro_noise": "SIM_BARO_NOISE",
    "baro_drift": "SIM_BARO_DRIFT",
    "mag_noise": "SIM_MAG_NOISE",
    "gps_delay": "SIM_GPS_DELAY",
    "gps_pos_noise": "SIM_GPS_P_NOISE",
    "gps_pos_corr": "SIM_GPS_P_CORR",
    "gps_vel_noise": "SIM_GPS_V_NOISE",
    "gps_vel_corr": "SIM_GPS_V_CORR",
    "gps_nsat": "SIM_GPS_NSAT",
}
#: output rates [Hz] (PX4 sensor_baro_sim 20 Hz, sensor_mag_sim 50 Hz, sensor_gps_sim 8 Hz)
BARO_RATE_HZ, MAG_RATE_HZ, GPS_RATE_HZ = 20, 50, 8
#: PX4 sensor_gps_sim (SensorGpsSim.cpp): the down axis' position noise is 1.5x, its velocity
#: noise 1.2x the north/east axes'
GPS_POS_NOISE_DOWN_FACTOR, GPS_VEL_NOISE_DOWN_FACTOR = 1.5, 1.2
#: PX4 sensor_mag_sim: the z axis' noise is 1.5x the x/y axes' (0.03 vs 0.02 gauss)
MAG_NOISE_Z_FACTOR = 1.5
#: PX4 sensor_gps_sim's reported accuracies with a fix [m, m, m/s] and dops
GPS_EPH_M, GPS_EPV_M, GPS_SACC_M_S, GPS_HDOP, GPS_VDOP = 0.9, 1.78, 0.4, 0.7, 1.1


#: failure types (MAVLink FAILURE_TYPE numbers) the models implement (Sensors.fail)
FAIL_OK, FAIL_OFF, FAIL_STUCK, FAIL_GARBAGE, FAIL_WRONG = 0, 1, 2, 3, 4
#: garbage: the IMU's white noise times this; baro and mag noise [Pa, gauss]; GPS position
#: noise and the wrong fix's offset north [m]
GARBAGE_IMU_FACTOR, GARBAGE_BARO_PA, GARBAGE_MAG_GAUSS, GARBAGE_GPS_M, WRONG_GPS_M = \
    100.0, 1000.0, 1.0, 50.0, 50.0


def check_overrides(table: dict, where: str) -> dict:
    """The ``[sensors]`` table of an airframe file, checked: known keys, finite numbers
    (the ranges are the parameters', checked where the table is built: fc/params.py).
    Raises ValueError naming the key."""
    out = {}
    for key, value in table.items():
        if key not in SENSOR_PARAM:
            raise ValueError(f"{where}: unknown key in [sensors]: {key!r} "
                             f"(known: {', '.join(SENSOR_PARAM)})")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: [sensors] {key} = {value!r} is not a number") from None
        if not math.isfinite(v):
            raise ValueError(f"{where}: [sensors] {key} = {value} is not finite")
        out[key] = v
    return out


@njit
def isa_pressure_kernel(alt_amsl_m):
    """Static pressure of the ISA troposphere at an altitude AMSL [Pa]."""
    return ISA_P0_PA * ((ISA_T0_K - ISA_LAPSE_K_M * alt_amsl_m) / ISA_T0_K) ** ISA_EXPONENT


@njit
def isa_altitude_kernel(pressure_pa):
    """Altitude AMSL of a static pressure in the ISA troposphere [m] (inverse of the above)."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXPONENT))


@njit
def isa_temperature_kernel(alt_amsl_m):
    """Temperature of the ISA troposphere at an altitude AMSL [°C]."""
    return ISA_T0_K - ISA_LAPSE_K_M * alt_amsl_m - 273.15


# For Python callers the same source as plain Python (``py_func``): the telemetry's
# SCALED_PRESSURE calls it in ideal mode, where a first call of a compiled function in
# flight (its load from the disk cache, tens of ms) is a late tick at 4x real time
isa_pressure_pa = getattr(isa_pressure_kernel, "py_func", isa_pressure_kernel)
isa_altitude_m = getattr(isa_altitude_kernel, "py_func", isa_altitude_kernel)
isa_temperature_c = getattr(isa_temperature_kernel, "py_func", isa_temperature_kernel)


def earth_field_ned_gauss(lat_deg: float, lon_deg: float, alt_amsl_m: float,
                          year: float = 2026.0) -> np.ndarray:
    """Geomagnetic field NED [gauss] from the World Magnetic Model (pygeomag)."""
    from pygeomag import GeoMag  # noqa: PLC0415 - loads its coefficient file on first use

    r = GeoMag().calculate(glat=lat_deg, glon=lon_deg, alt=alt_amsl_m / 1000.0, time=year)
    return np.array([r.x, r.y, r.z]) * 1e-5  # nT -> gauss


_G = _P.gravity_m_s2  # offset of gravity in the plant's packed parameters
# No full-scale clipping: the plant's ground contact stops the vehicle within one tick,
# and the IMU has to see that whole velocity change, as a real one sees a landing.
# IMU configuration vector (one array argument for the kernel): gyro white-noise density,
# bias random-walk density, bias correlation time; the same for the accelerometer; dt
_CFG = layout("ImuConfig", gn=1, grw=1, gtau=1, an=1, arw=1, atau=1, dt=1)
_NOISE_BLOCK = 2048  # IMU samples per block of pre-drawn normal numbers


@njit
def _delta_v_specific_force(x0, x1, dt, g):
    """Mean specific force over the step x0 -> x1 in the body frame at x1:
    ``R(q1)ᵀ((v1 − v0)/dt − g e3)``: what an IMU integrating delta velocities reads, the
    ground's impulse at touchdown included."""
    v, q = STATE.vel_ned_m_s, STATE.q_frd_to_ned
    fx = (x1[v] - x0[v]) / dt
    fy = (x1[v + 1] - x0[v + 1]) / dt
    fz = (x1[v + 2] - x0[v + 2]) / dt - g
    qw, qx, qy, qz = x1[q], x1[q + 1], x1[q + 2], x1[q + 3]
    return ((1.0 - 2.0 * (qy * qy + qz * qz)) * fx + 2.0 * (qx * qy + qw * qz) * fy
            + 2.0 * (qx * qz - qw * qy) * fz,
            2.0 * (qx * qy - qw * qz) * fx + (1.0 - 2.0 * (qx * qx + qz * qz)) * fy
            + 2.0 * (qy * qz + qw * qx) * fz,
            2.0 * (qx * qz + qw * qy) * fx + 2.0 * (qy * qz - qw * qx) * fy
            + (1.0 - 2.0 * (qx * qx + qy * qy)) * fz)


@njit
def _delta_angle_rate(x0, x1, dt):
    """Mean body rate over the step: the rotation vector of ``q0* ⊗ q1`` over dt (what a
    delta-angle IMU reads; the ground levelling a vehicle at touchdown included)."""
    q = STATE.q_frd_to_ned
    aw, ax, ay, az = x0[q], -x0[q + 1], -x0[q + 2], -x0[q + 3]
    bw, bx, by, bz = x1[q], x1[q + 1], x1[q + 2], x1[q + 3]
    w = aw * bw - ax * bx - ay * by - az * bz
    vx = aw * bx + ax * bw + ay * bz - az * by
    vy = aw * by - ax * bz + ay * bw + az * bx
    vz = aw * bz + ax * by - ay * bx + az * bw
    if w < 0.0:
        w, vx, vy, vz = -w, -vx, -vy, -vz
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    k = 2.0 / w if n < 1e-12 else 2.0 * math.atan2(n, w) / n
    return k * vx / dt, k * vy / dt, k * vz / dt


@njit_inline
def _imu_kernel(x, x_prev, p, env, cfg, noise, row, bias, out):
    """One IMU sample of the true state ``x`` into ``out`` = [gyro(3), accel(3)].

    ``noise[row]`` holds 12 standard normals: gyro white, gyro bias drive, accel white,
    accel bias drive; ``bias`` = [b_g(3), b_a(3)] is advanced in place (exact discrete
    Gauss-Markov step, a random walk when the correlation time is 0).
    """
    dt = cfg[_CFG.dt]
    if x_prev.shape[0] == x.shape[0]:
        sf0, sf1, sf2 = _delta_v_specific_force(x_prev, x, dt, p[_G])
        rate0, rate1, rate2 = _delta_angle_rate(x_prev, x, dt)
    else:
        w, r = STATE.rotor_rad_s, STATE.rate_frd_rad_s
        sf = np.empty(3)
        _specific_force_kernel(x, x[w], x[w + 1], x[w + 2], x[w + 3], p, env, sf)
        sf0, sf1, sf2 = sf[0], sf[1], sf[2]
        rate0, rate1, rate2 = x[r], x[r + 1], x[r + 2]

    sq = math.sqrt(dt)
    for k in range(2):
        n_white = cfg[_CFG.gn] if k == 0 else cfg[_CFG.an]
        k_rw = cfg[_CFG.grw] if k == 0 else cfg[_CFG.arw]
        tau = cfg[_CFG.gtau] if k == 0 else cfg[_CFG.atau]
        if tau > 0.0:
            phi = math.exp(-dt / tau)
            # variance of the discrete drive for the continuous density k_rw
            sd = k_rw * math.sqrt(0.5 * tau * (1.0 - phi * phi))
        else:
            phi = 1.0
            sd = k_rw * sq
        at = IMU.gyro_frd_rad_s if k == 0 else IMU.accel_frd_m_s2
        for i in range(3):
            j = at + i
            if k == 0:
                truth = rate0 if i == 0 else rate1 if i == 1 else rate2
            else:
                truth = sf0 if i == 0 else sf1 if i == 1 else sf2
            out[j] = truth + bias[j] + n_white / sq * noise[row, 6 * k + i]
            bias[j] = phi * bias[j] + sd * noise[row, 6 * k + 3 + i]


@dataclass
class GpsReading:
    """One GPS solution as the receiver reports it (delivered ``delay`` after ``time_us``)."""

    time_us: int  # when it was measured
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_ned_m: np.ndarray  # the same point in the home NED frame
    vel_ned_m_s: np.ndarray
    fix_type: int  # 0 no fix, 3 3D fix
    satellites: int
    eph_m: float
    epv_m: float
    sacc_m_s: float
    hdop: float
    vdop: float


#: the aiding sensors' constants, one array for their kernels (Sensors._apply): home,
#: noise densities, the baro's drift per sample [Pa], the GPS' Gauss-Markov constants,
#: satellites, delay [µs], whether ``frame`` is the home frame (else the fix's geodetic
#: position is home's shifted by the height: no frame given)
AID = layout("AidConfig", home_lat=1, home_lon=1, home_alt=1, baro_noise=1,
             baro_drift_step=1, mag_noise=1, gps_pos_noise=1, gps_pos_corr=1,
             gps_vel_noise=1, gps_vel_corr=1, gps_nsat=1, gps_delay_us=1, geo=1)
#: the aiding sensors' counters (int64): each one's next row of its noise block, the GPS
#: queue's head and length, GPS solutions delivered, the last tick's NEW_* flags; then
#: the sample periods [ticks] and the base rate [Hz]
AIDN = layout("AidCount", baro_row=1, mag_row=1, gps_row=1, q_head=1, q_len=1,
              delivered=1, flags=1, baro_every=1, mag_every=1, gps_every=1, rate=1)
#: :func:`aid_kernel`'s flags: which sensor produced a reading this tick
NEW_BARO, NEW_MAG, NEW_GPS = 1, 2, 4
#: the barometer's state: pressure [Pa], temperature [°C], drift so far [Pa]
BARO = layout("Baro", pa=1, temp_c=1, drift_pa=1)
#: one GPS solution as a row (GpsReading's fields)
GPSR = layout("GpsRow", time_us=1, lat_deg=1, lon_deg=1, alt_amsl_m=1, pos_ned_m=3,
              vel_ned_m_s=3, fix_type=1, satellites=1, eph_m=1, epv_m=1, sacc_m_s=1,
              hdop=1, vdop=1)
#: the GPS' Gauss-Markov noise: position, velocity NED
GM = layout("GpsNoise", pos_ned_m=3, vel_ned_m_s=3)
#: samples per pre-drawn noise block of each aiding sensor (baro 51 s, mag 20 s, GPS 128 s)
AID_BLOCK = 1024
#: solutions the GPS queue holds (SIM_GPS_DELAY <= 0.5 s at 8 Hz: at most 5 in flight)
GPS_QUEUE = 16


@njit
def _measure_gps(time_us, x, cfg, noise, row, gm, frame, q_t, q, cnt):
    """One GPS solution of the true state ``x`` at ``time_us`` into the queue (delivered
    SIM_GPS_DELAY later): the Gauss-Markov noise stepped on ``noise[row]``, PX4
    sensor_gps_sim's accuracies, the geodetic position from the home frame."""
    for i in range(3):
        down = i == 2
        gm[GM.pos_ned_m + i] = cfg[AID.gps_pos_corr] * gm[GM.pos_ned_m + i] + \
            cfg[AID.gps_pos_noise] * noise[row, i] * (GPS_POS_NOISE_DOWN_FACTOR if down
                                                      else 1.0)
        gm[GM.vel_ned_m_s + i] = cfg[AID.gps_vel_corr] * gm[GM.vel_ned_m_s + i] + \
            cfg[AID.gps_vel_noise] * noise[row, 3 + i] * (GPS_VEL_NOISE_DOWN_FACTOR if down
                                                          else 1.0)
    slot = (cnt[AIDN.q_head] + cnt[AIDN.q_len]) % q_t.shape[0]
    r = q[slot]
    for i in range(3):
        r[GPSR.pos_ned_m + i] = x[STATE.pos_ned_m + i] + gm[GM.pos_ned_m + i]
        r[GPSR.vel_ned_m_s + i] = x[STATE.vel_ned_m_s + i] + gm[GM.vel_ned_m_s + i]
    n, e, d = r[GPSR.pos_ned_m], r[GPSR.pos_ned_m + 1], r[GPSR.pos_ned_m + 2]
    if cfg[AID.geo] > 0.5:
        lat, lon, alt = ned_to_geodetic(n, e, d, frame)
    else:
        lat, lon, alt = cfg[AID.home_lat], cfg[AID.home_lon], cfg[AID.home_alt] - d
    nsat = cfg[AID.gps_nsat]
    fix = nsat >= 4.0
    r[GPSR.time_us] = time_us
    r[GPSR.lat_deg], r[GPSR.lon_deg], r[GPSR.alt_amsl_m] = lat, lon, alt
    r[GPSR.fix_type], r[GPSR.satellites] = 3.0 if fix else 0.0, nsat
    r[GPSR.eph_m] = GPS_EPH_M if fix else 100.0
    r[GPSR.epv_m] = GPS_EPV_M if fix else 100.0
    r[GPSR.sacc_m_s] = GPS_SACC_M_S if fix else 100.0
    r[GPSR.hdop] = GPS_HDOP if fix else 100.0
    r[GPSR.vdop] = GPS_VDOP if fix else 100.0
    q_t[slot] = time_us + int(cfg[AID.gps_delay_us])
    cnt[AIDN.q_len] += 1


@njit
def aid_kernel(tick, x, cfg, cnt, field, frame, baro, mag, gm, noise_b, noise_m, noise_g,
               q_t, q, last):
    """The barometer, magnetometer and GPS at base tick ``tick`` on the true state ``x``
    (each at its rate, :data:`AIDN`), then the GPS solutions due delivered into ``last``.
    Returns the NEW_* flags (also in ``cnt[AIDN.flags]``). Each sensor's noise block
    must have a row left when it samples (:meth:`Sensors.sample` draws the next block
    first; a compiled segment ends before: :meth:`Sensors.kernel_samples`).

    - baro: the ISA pressure at the true altitude AMSL plus white noise and the drift;
    - mag: ``Rᵀ(q) m_ned`` plus white noise (z 1.5x);
    - GPS: :func:`_measure_gps`, delivered at the first tick at or after its time."""
    time_us = tick * 1_000_000 // cnt[AIDN.rate]
    flags = 0
    if tick % cnt[AIDN.baro_every] == 0:
        alt = cfg[AID.home_alt] - x[STATE.pos_ned_m + 2]
        baro[BARO.drift_pa] += cfg[AID.baro_drift_step]
        row = cnt[AIDN.baro_row]
        baro[BARO.pa] = isa_pressure_kernel(alt) + cfg[AID.baro_noise] * noise_b[row] + \
            baro[BARO.drift_pa]
        baro[BARO.temp_c] = isa_temperature_kernel(alt)
        cnt[AIDN.baro_row] = row + 1
        flags |= NEW_BARO
    if tick % cnt[AIDN.mag_every] == 0:
        q0 = STATE.q_frd_to_ned
        r = to_dcm(x[q0:q0 + 4])
        row = cnt[AIDN.mag_row]
        sigma = cfg[AID.mag_noise]
        for i in range(3):  # R(q)ᵀ m: the body reading of the earth field
            m = r[0, i] * field[0] + r[1, i] * field[1] + r[2, i] * field[2]
            mag[i] = m + noise_m[row, i] * (MAG_NOISE_Z_FACTOR * sigma if i == 2 else sigma)
        cnt[AIDN.mag_row] = row + 1
        flags |= NEW_MAG
    if cnt[AIDN.gps_every] > 0 and tick % cnt[AIDN.gps_every] == 0:  # (0: measured
        row = cnt[AIDN.gps_row]                                          # elsewhere)
        _measure_gps(time_us, x, cfg, noise_g, row, gm, frame, q_t, q, cnt)
        cnt[AIDN.gps_row] = row + 1
    while cnt[AIDN.q_len] > 0 and q_t[cnt[AIDN.q_head]] <= time_us:
        head = cnt[AIDN.q_head]
        for i in range(GPSR.size):
            last[i] = q[head, i]
        cnt[AIDN.q_head] = (head + 1) % q_t.shape[0]
        cnt[AIDN.q_len] -= 1
        cnt[AIDN.delivered] += 1
        flags |= NEW_GPS
    cnt[AIDN.flags] = flags
    return flags


def _reading(row) -> GpsReading:
    """A GPS row (:data:`GPSR`) as the receiver's report."""
    return GpsReading(
        time_us=int(row[GPSR.time_us]), lat_deg=float(row[GPSR.lat_deg]),
        lon_deg=float(row[GPSR.lon_deg]), alt_amsl_m=float(row[GPSR.alt_amsl_m]),
        pos_ned_m=row[GPSR.pos_ned_m:GPSR.pos_ned_m + 3].copy(),
        vel_ned_m_s=row[GPSR.vel_ned_m_s:GPSR.vel_ned_m_s + 3].copy(),
        fix_type=int(row[GPSR.fix_type]), satellites=int(row[GPSR.satellites]),
        eph_m=float(row[GPSR.eph_m]), epv_m=float(row[GPSR.epv_m]),
        sacc_m_s=float(row[GPSR.sacc_m_s]), hdop=float(row[GPSR.hdop]),
        vdop=float(row[GPSR.vdop]))


class Sensors:
    """The vehicle's sensors, sampled from the plant's true state.

    Parameters
    ----------
    airframe : sim.airframe.Airframe
    values : dict
        ``{key: value}`` for every key of :data:`SENSOR_PARAM` (the parameters' values;
        ``fc.params.sensor_values`` gives the defaults).
    seed : int
        One seed for all noise; each sensor gets its own stream (``SeedSequence.spawn``),
        so turning one sensor's failure on does not shift another's noise.
    base_rate_hz : int
        IMU rate (every base tick).
    home : (lat_deg, lon_deg, alt_amsl_m)
    to_geodetic : callable(pos_ned_m) -> (lat, lon, alt)
        The home frame's geodesy (the GPS reports latitude/longitude). A
        ``fc.geo.LocalFrame``'s ``to_geodetic`` is computed in the kernels on its frame
        array (``geo_frame``: the same closed form); another callable is called per fix.
    geo_frame : ndarray, optional
        The home frame's array (sim/geodesy.py make_frame) instead of ``to_geodetic``.
    """

    def __init__(self, airframe, values: dict, seed: int = 0,
                 base_rate_hz: int = 1000, home=(47.397742, 8.545594, 488.0),
                 to_geodetic=None, geo_frame=None):
        missing = SENSOR_PARAM.keys() - values.keys()
        if missing:
            raise ValueError(f"Sensors: no value for {', '.join(sorted(missing))}")
        self.values = {k: float(values[k]) for k in SENSOR_PARAM}
        self.base_rate_hz = int(base_rate_hz)
        self.dt_s = 1.0 / self.base_rate_hz
        self.home = tuple(float(v) for v in home)
        self.to_geodetic = to_geodetic
        if geo_frame is None and getattr(to_geodetic, "__name__", None) == "to_geodetic":
            # a LocalFrame's method: its frame array, for the kernels
            geo_frame = getattr(getattr(to_geodetic, "__self__", None), "frame", None)
        if geo_frame is not None:
            geo_frame = np.ascontiguousarray(geo_frame, dtype=np.float64)
            self.to_geodetic = None  # (the kernels convert on the frame)
        #: another geodesy, called in Python per fix (a compiled segment ends before)
        self._geo_call = self.to_geodetic
        self._frame = np.zeros(12) if geo_frame is None else geo_frame
        self._p = pack_params(airframe)
        self._env = np.zeros(ENV_SIZE)  # still air, no external force
        self._no_prev = np.zeros(0)  # "no previous state": the kernel's specific force
        self.seed = int(seed)
        imu_ss, baro_ss, mag_ss, gps_ss, bias_ss = np.random.SeedSequence(self.seed).spawn(5)
        self._rng_imu = np.random.Generator(np.random.PCG64(imu_ss))
        self._rng_baro = np.random.Generator(np.random.PCG64(baro_ss))
        self._rng_mag = np.random.Generator(np.random.PCG64(mag_ss))
        self._rng_gps = np.random.Generator(np.random.PCG64(gps_ss))
        rng_bias = np.random.Generator(np.random.PCG64(bias_ss))
        self.imu_bias = np.concatenate([
            rng_bias.normal(0.0, self.values["gyro_bias_on"], 3),
            rng_bias.normal(0.0, self.values["accel_bias_on"], 3)])
        self._cfg = np.zeros(_CFG.size)
        ticks = self.base_rate_hz
        #: the aiding sensors' constants, counters and periods (AID, AIDN)
        self._aid = np.zeros(AID.size)
        self._aidn = np.zeros(AIDN.size, dtype=np.int64)
        n = self._aidn
        n[AIDN.baro_every] = max(1, ticks // BARO_RATE_HZ)
        n[AIDN.mag_every] = max(1, ticks // MAG_RATE_HZ)
        n[AIDN.gps_every] = max(1, ticks // GPS_RATE_HZ)
        n[AIDN.rate] = ticks
        # the blocks are drawn when first needed (the same numbers as one draw per sample)
        n[AIDN.baro_row] = n[AIDN.mag_row] = n[AIDN.gps_row] = AID_BLOCK
        self._noise_b = np.zeros(AID_BLOCK)
        self._noise_m = np.zeros((AID_BLOCK, 3))
        self._noise_g = np.zeros((AID_BLOCK, 6))
        self._apply()
        self._noise = self._rng_imu.standard_normal((_NOISE_BLOCK, 12))
        self._row = 0
        self.imu = np.zeros(IMU.size)  # the latest [gyro FRD rad/s, accel FRD m/s^2]
        self.field_ned_gauss = earth_field_ned_gauss(*self.home)
        self.mag_frd_gauss = np.zeros(3)  # (written in place by the kernel)
        self._baro = np.zeros(BARO.size)  # pressure, temperature, drift
        self._baro[BARO.pa] = isa_pressure_pa(self.home[2])
        self._baro[BARO.temp_c] = isa_temperature_c(self.home[2])
        self._gm = np.zeros(GM.size)  # the GPS' Gauss-Markov noise
        #: the GPS solutions measured, not yet delivered: a ring of rows (GPSR) and their
        #: delivery times [µs]; the latest delivered one's row
        self._gps_q_t = np.zeros(GPS_QUEUE, dtype=np.int64)
        self._gps_q = np.zeros((GPS_QUEUE, GPSR.size))
        self._gps_last = np.zeros(GPSR.size)
        self._gps_obj: GpsReading | None = None
        self._gps_n = 0  # the delivery count _gps_obj is of
        self.tick = 0
        self._baro_every = int(n[AIDN.baro_every])
        self._mag_every = int(n[AIDN.mag_every])
        self._gps_every = int(n[AIDN.gps_every])
        #: the tick at which each aiding sensor's block is used up (its next sample draws
        #: the next block: baro, mag, GPS; the first blocks at the first samples), the
        #: first of them
        self._refill = [0, 0, 0]
        self._aid_until = 0
        # which sensor produced a sample this tick (SCALED_IMU etc. send the latest)
        self.new_baro = self.new_mag = self.new_gps = False
        #: injected failures: sensor name ("gyro", "accel", "mag", "baro", "gps") -> type
        self.failures: dict[str, int] = {}
        self._stuck: dict[str, object] = {}
        self._rng_fail = np.random.Generator(np.random.PCG64(self.seed + 0x5EED))

    # -- the readings the kernels keep in arrays ------------------------------------------
    @property
    def baro_pa(self) -> float:
        return float(self._baro[BARO.pa])

    @baro_pa.setter
    def baro_pa(self, value: float) -> None:
        self._baro[BARO.pa] = value

    @property
    def baro_temp_c(self) -> float:
        return float(self._baro[BARO.temp_c])

    @property
    def gps(self) -> GpsReading | None:
        """The latest delivered GPS solution (None before the first)."""
        n = int(self._aidn[AIDN.delivered])
        if n != self._gps_n:
            self._gps_obj, self._gps_n = _reading(self._gps_last), n
        return self._gps_obj

    @gps.setter
    def gps(self, reading: GpsReading | None) -> None:  # (failure injection)
        self._gps_obj, self._gps_n = reading, int(self._aidn[AIDN.delivered])

    @property
    def gps_delivered(self) -> int:
        """GPS solutions delivered so far."""
        return int(self._aidn[AIDN.delivered])

    def fail(self, name: str, ftype: int) -> None:
        """Inject (or with FAIL_OK clear) a failure of one sensor: off (no samples; the
        IMU reads zeros), stuck (the last sample repeated), garbage (large noise), wrong
        (GPS only: a fix 50 m north of the truth)."""
        if ftype == FAIL_OK:
            self.failures.pop(name, None)
            return
        self.failures[name] = ftype
        self._stuck[name] = {"gyro": self.imu[IMU_SLICES.gyro_frd_rad_s].copy(),
                             "accel": self.imu[IMU_SLICES.accel_frd_m_s2].copy(),
                             "mag": self.mag_frd_gauss.copy(), "baro": self.baro_pa,
                             "gps": self.gps}[name]

    def set(self, key: str, value: float) -> None:
        """Change one model constant (a SIM_* parameter changed)."""
        self.values[key] = float(value)
        self._apply()

    def _apply(self) -> None:
        v, c = self.values, self._cfg
        c[_CFG.gn], c[_CFG.grw], c[_CFG.gtau] = \
            v["gyro_noise"], v["gyro_bias_rw"], v["gyro_bias_tau"]
        c[_CFG.an], c[_CFG.arw], c[_CFG.atau] = \
            v["accel_noise"], v["accel_bias_rw"], v["accel_bias_tau"]
        c[_CFG.dt] = self.dt_s
        a = self._aid
        a[AID.home_lat], a[AID.home_lon], a[AID.home_alt] = self.home
        a[AID.baro_noise] = v["baro_noise"]
        a[AID.baro_drift_step] = v["baro_drift"] * int(self._aidn[AIDN.baro_every]) * \
            self.dt_s
        a[AID.mag_noise] = v["mag_noise"]
        a[AID.gps_pos_noise], a[AID.gps_pos_corr] = v["gps_pos_noise"], v["gps_pos_corr"]
        a[AID.gps_vel_noise], a[AID.gps_vel_corr] = v["gps_vel_noise"], v["gps_vel_corr"]
        a[AID.gps_nsat] = int(v["gps_nsat"])
        a[AID.gps_delay_us] = int(round(v["gps_delay"] * 1e6))
        a[AID.geo] = 0.0 if self._geo_call is not None or not self._frame.any() else 1.0

    # -- sampling ------------------------------------------------------------------------
    def sample(self, state: np.ndarray, env: np.ndarray | None = None,
               plant_params: np.ndarray | None = None,
               prev_state: np.ndarray | None = None) -> None:
        """One base tick at the true ``state``: the IMU every tick, the others at their
        rates (``new_baro`` / ``new_mag`` / ``new_gps`` say which produced a reading).
        ``env`` is the plant's environment vector (wind, external force: sim.layout.ENV)
        and ``plant_params`` its packed parameters when they differ from the airframe's
        (a motor failure), so the accelerometer reads the specific force the plant has.
        With ``prev_state`` (the state one base tick earlier) the accelerometer reads the
        step's mean specific force from the velocity change instead (impacts included)."""
        tick = self.tick
        time_us = tick * 1_000_000 // self.base_rate_hz
        self.draw_used_blocks()
        _imu_kernel(state, self._no_prev if prev_state is None else prev_state,
                    self._p if plant_params is None else plant_params,
                    self._env if env is None else env, self._cfg, self._noise, self._row,
                    self.imu_bias, self.imu)
        self._row += 1
        n = self._aidn
        gps_now = tick % self._gps_every == 0
        if gps_now and self._geo_call is not None:  # another geodesy: measured here
            self._measure_gps_python(time_us, state)
            n[AIDN.gps_every] = 0  # (the kernel measures nothing now)
        flags = aid_kernel(tick, state, self._aid, n, self.field_ned_gauss, self._frame,
                           self._baro, self.mag_frd_gauss, self._gm, self._noise_b,
                           self._noise_m, self._noise_g, self._gps_q_t, self._gps_q,
                           self._gps_last)
        n[AIDN.gps_every] = self._gps_every
        self.new_baro = bool(flags & NEW_BARO)
        self.new_mag = bool(flags & NEW_MAG)
        self.new_gps = bool(flags & NEW_GPS)
        if self.failures:
            self._apply_failures()
        self.tick = tick + 1

    def next_draw_tick(self) -> int:
        """The first tick (from now) whose sample needs a noise block drawn
        (:meth:`draw_used_blocks`)."""
        return min(self.tick + _NOISE_BLOCK - self._row, self._aid_until)

    def draw_used_blocks(self) -> bool:
        """Draw the next block of each sensor's noise whose block the sample at this tick
        (``tick``) needs and has used up, as :meth:`sample` does first; True if one was
        drawn. Each sensor draws from its own generator, so a block drawn here (the
        compiled segment's caller, fc/segment.py, before a segment that goes on through
        that sample) holds the same numbers as one drawn by the sample."""
        tick, drawn = self.tick, False
        if self._row == _NOISE_BLOCK:
            # the next block in place (the same numbers as a fresh draw): the array stays
            # the one fc/segment.py's kernel was handed (imu_kernel_arrays)
            self._rng_imu.standard_normal(out=self._noise)
            self._row, drawn = 0, True
        if tick == self._aid_until:  # an aiding sensor's block used up
            n = self._aidn
            for k, (row, every, rng, noise) in enumerate((
                    (AIDN.baro_row, self._baro_every, self._rng_baro, self._noise_b),
                    (AIDN.mag_row, self._mag_every, self._rng_mag, self._noise_m),
                    (AIDN.gps_row, self._gps_every, self._rng_gps, self._noise_g))):
                if n[row] == AID_BLOCK and tick % every == 0:
                    noise[:] = rng.standard_normal(noise.shape)
                    n[row] = 0
                    drawn = True
                    self._refill[k] = tick + AID_BLOCK * every
            self._aid_until = min(self._refill)
        return drawn

    def _measure_gps_python(self, time_us: int, state) -> None:
        """The kernel's GPS measurement with a geodesy of the caller's (``to_geodetic``)."""
        n = self._aidn
        _measure_gps(time_us, state, self._aid, self._noise_g, n[AIDN.gps_row], self._gm,
                     self._frame, self._gps_q_t, self._gps_q, n)
        n[AIDN.gps_row] += 1
        row = self._gps_q[(n[AIDN.q_head] + n[AIDN.q_len] - 1) % GPS_QUEUE]
        lat, lon, alt = self._geo_call(row[GPSR.pos_ned_m:GPSR.pos_ned_m + 3].copy())
        row[GPSR.lat_deg], row[GPSR.lon_deg], row[GPSR.alt_amsl_m] = lat, lon, alt

    # -- the compiled segment's part (fc/segment.py) ------------------------------------
    def imu_only_samples(self) -> int:
        """How many samples from now on are the IMU's alone: no baro, mag or GPS
        measurement, no GPS delivery due, noise left in the block, no IMU failure."""
        if self._imu_failed():
            return 0
        t = self.tick
        n = min(-t % self._baro_every, -t % self._mag_every, -t % self._gps_every,
                _NOISE_BLOCK - self._row)
        if n:
            n = min(n, max(0, self.next_delivery_tick() - t))
        return n

    def kernel_samples(self) -> int:
        """How many samples from now on a compiled segment may take with the aiding
        sensors in them (``_imu_kernel`` and :func:`aid_kernel` on
        :meth:`kernel_arrays`, as :meth:`sample`): up to the first that needs Python (a
        GPS fix converted by another geodesy) or a noise block drawn (IMU or an aiding
        sensor's, :meth:`draw_used_blocks`: the segment's caller draws it before the next
        segment); with a failure injected the IMU-only samples (:meth:`imu_only_samples`:
        the failures act in Python)."""
        if self.failures:
            return self.imu_only_samples()
        t = self.tick
        n = min(_NOISE_BLOCK - self._row, self._aid_until - t)
        if self._geo_call is not None:
            n = min(n, -t % self._gps_every)
        return n

    def next_delivery_tick(self) -> int:
        """The first tick (from now) at which a GPS solution is delivered."""
        t, a, rate = self.tick, self._aidn, self.base_rate_hz
        if a[AIDN.q_len]:
            deliver_us = int(self._gps_q_t[a[AIDN.q_head]])
        else:  # the next one measured
            t_g = t + (-t % self._gps_every)
            deliver_us = t_g * 1_000_000 // rate + int(self._aid[AID.gps_delay_us])
        # the first tick whose time (tick * 1e6 // rate, in µs) reaches it
        return max(t, -(-deliver_us * rate // 1_000_000))

    def _imu_failed(self) -> bool:
        f = self.failures
        return bool(f) and ("gyro" in f or "accel" in f)

    def imu_kernel_arrays(self) -> tuple:
        """``_imu_kernel``'s arrays as :meth:`sample` passes them: the configuration, the
        noise block (its next row ``_row``), the bias (advanced in place), the output.
        The same arrays for the sensors' life (every one is written in place)."""
        return self._cfg, self._noise, self.imu_bias, self.imu

    def aid_kernel_arrays(self) -> tuple:
        """:func:`aid_kernel`'s arrays after ``tick, x`` as :meth:`sample` passes them
        (the same arrays for the sensors' life)."""
        return (self._aid, self._aidn, self.field_ned_gauss, self._frame, self._baro,
                self.mag_frd_gauss, self._gm, self._noise_b, self._noise_m, self._noise_g,
                self._gps_q_t, self._gps_q, self._gps_last)

    def kernel_done(self, samples: int, noise_row: int, aiding: bool) -> None:
        """``samples`` samples (:meth:`kernel_samples`, or :meth:`imu_only_samples`
        without ``aiding``) were taken elsewhere, up to IMU noise row ``noise_row``: the
        counters and flags as :meth:`sample` leaves them."""
        self._row = noise_row
        self.tick += samples
        flags = int(self._aidn[AIDN.flags]) if aiding and samples else 0
        self.new_baro = bool(flags & NEW_BARO)
        self.new_mag = bool(flags & NEW_MAG)
        self.new_gps = bool(flags & NEW_GPS)

    def imu_only_done(self, samples: int, noise_row: int) -> None:
        """:meth:`kernel_done` of IMU-only samples."""
        self.kernel_done(samples, noise_row, False)

    def _geodetic(self, pos, g, shift) -> tuple[float, float, float]:
        """The geodetic position of a shifted fix (failure injection)."""
        if self._aid[AID.geo] > 0.5:
            return ned_to_geodetic(float(pos[0]), float(pos[1]), float(pos[2]), self._frame)
        if self._geo_call is not None:
            return self._geo_call(pos)
        return g.lat_deg, g.lon_deg, g.alt_amsl_m - shift[2]

    def _apply_failures(self) -> None:
        f, rng = self.failures, self._rng_fail
        for name, sl, density in (
                ("gyro", IMU_SLICES.gyro_frd_rad_s, self.values["gyro_noise"]),
                ("accel", IMU_SLICES.accel_frd_m_s2, self.values["accel_noise"])):
            kind = f.get(name)
            if kind == FAIL_OFF:
                self.imu[sl] = 0.0
            elif kind == FAIL_STUCK:
                self.imu[sl] = self._stuck[name]
            elif kind == FAIL_GARBAGE:
                sd = GARBAGE_IMU_FACTOR * density / math.sqrt(self.dt_s)
                self.imu[sl] += sd * rng.standard_normal(3)
        kind = f.get("baro")
        if kind is not None and self.new_baro:
            if kind == FAIL_OFF:
                self.new_baro = False
            elif kind == FAIL_STUCK:
                self.baro_pa = self._stuck["baro"]
            elif kind == FAIL_GARBAGE:
                self.baro_pa += GARBAGE_BARO_PA * rng.standard_normal()
        kind = f.get("mag")
        if kind is not None and self.new_mag:
            if kind == FAIL_OFF:
                self.new_mag = False
            elif kind == FAIL_STUCK:
                self.mag_frd_gauss[:] = self._stuck["mag"]
            elif kind == FAIL_GARBAGE:
                self.mag_frd_gauss += GARBAGE_MAG_GAUSS * rng.standard_normal(3)
        kind = f.get("gps")
        if kind is not None and self.new_gps:
            g = self.gps
            if kind == FAIL_OFF:
                self.new_gps = False
                self.gps = self._stuck["gps"]
            elif kind == FAIL_STUCK and self._stuck["gps"] is not None:
                old = self._stuck["gps"]
                self.gps = GpsReading(**{**old.__dict__, "time_us": g.time_us})
            elif kind in (FAIL_GARBAGE, FAIL_WRONG):
                shift = GARBAGE_GPS_M * rng.standard_normal(3) if kind == FAIL_GARBAGE \
                    else np.array([WRONG_GPS_M, 0.0, 0.0])
                pos = g.pos_ned_m + shift
                lat, lon, alt = self._geodetic(pos, g, shift)
                self.gps = GpsReading(**{**g.__dict__, "pos_ned_m": pos, "lat_deg": lat,
                                         "lon_deg": lon, "alt_amsl_m": alt})

    # -- views -----------------------------------------------------------------------------
    @property
    def gyro_frd_rad_s(self) -> np.ndarray:
        return self.imu[IMU_SLICES.gyro_frd_rad_s]

    @property
    def accel_frd_m_s2(self) -> np.ndarray:
        return self.imu[IMU_SLICES.accel_frd_m_s2]

    @property
    def baro_alt_amsl_m(self) -> float:
        return isa_altitude_m(self.baro_pa)
