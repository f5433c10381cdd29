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
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim import quat
from sim._jit import njit
from sim.layout import IMU, IMU_SLICES, STATE, layout
from sim.layout import STATE_SLICES as S
from sim.quadrotor import _P, ENV_SIZE, _specific_force_kernel, pack_params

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


def isa_pressure_pa(alt_amsl_m: float) -> float:
    """Static pressure of the ISA troposphere at an altitude AMSL [Pa]."""
    return ISA_P0_PA * ((ISA_T0_K - ISA_LAPSE_K_M * alt_amsl_m) / ISA_T0_K) ** ISA_EXPONENT


def isa_altitude_m(pressure_pa: float) -> float:
    """Altitude AMSL of a static pressure in the ISA troposphere [m] (inverse of the above)."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXPONENT))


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
def _delta_v_specific_force(x0, x1, dt, g, out):
    """Mean specific force over the step x0 -> x1 in the body frame at x1:
    ``R(q1)ᵀ((v1 − v0)/dt − g e3)``: what an IMU integrating delta velocities reads, the
    ground's impulse at touchdown included."""
    v, q = STATE.vel_ned_m_s, STATE.q_frd_to_ned
    fx = (x1[v] - x0[v]) / dt
    fy = (x1[v + 1] - x0[v + 1]) / dt
    fz = (x1[v + 2] - x0[v + 2]) / dt - g
    qw, qx, qy, qz = x1[q], x1[q + 1], x1[q + 2], x1[q + 3]
    out[0] = (1.0 - 2.0 * (qy * qy + qz * qz)) * fx + 2.0 * (qx * qy + qw * qz) * fy \
        + 2.0 * (qx * qz - qw * qy) * fz
    out[1] = 2.0 * (qx * qy - qw * qz) * fx + (1.0 - 2.0 * (qx * qx + qz * qz)) * fy \
        + 2.0 * (qy * qz + qw * qx) * fz
    out[2] = 2.0 * (qx * qz + qw * qy) * fx + 2.0 * (qy * qz - qw * qx) * fy \
        + (1.0 - 2.0 * (qx * qx + qy * qy)) * fz


@njit
def _delta_angle_rate(x0, x1, dt, out):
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
    out[0], out[1], out[2] = k * vx / dt, k * vy / dt, k * vz / dt


@njit
def _imu_kernel(x, x_prev, p, env, cfg, noise, row, bias, out):
    """One IMU sample of the true state ``x`` into ``out`` = [gyro(3), accel(3)].

    ``noise[row]`` holds 12 standard normals: gyro white, gyro bias drive, accel white,
    accel bias drive; ``bias`` = [b_g(3), b_a(3)] is advanced in place (exact discrete
    Gauss-Markov step, a random walk when the correlation time is 0).
    """
    dt = cfg[_CFG.dt]
    sf = np.empty(3)
    rate = np.empty(3)
    if x_prev.shape[0] == x.shape[0]:
        _delta_v_specific_force(x_prev, x, dt, p[_G], sf)
        _delta_angle_rate(x_prev, x, dt, rate)
    else:
        w, r = STATE.rotor_rad_s, STATE.rate_frd_rad_s
        _specific_force_kernel(x, x[w], x[w + 1], x[w + 2], x[w + 3], p, env, sf)
        rate[0], rate[1], rate[2] = x[r], x[r + 1], x[r + 2]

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
            truth = rate[i] if k == 0 else sf[i]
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
        The home frame's geodesy (the GPS reports latitude/longitude).
    """

    def __init__(self, airframe, values: dict, seed: int = 0,
                 base_rate_hz: int = 1000, home=(47.397742, 8.545594, 488.0),
                 to_geodetic=None):
        missing = SENSOR_PARAM.keys() - values.keys()
        if missing:
            raise ValueError(f"Sensors: no value for {', '.join(sorted(missing))}")
        self.values = {k: float(values[k]) for k in SENSOR_PARAM}
        self.base_rate_hz = int(base_rate_hz)
        self.dt_s = 1.0 / self.base_rate_hz
        self.home = tuple(float(v) for v in home)
        self.to_geodetic = to_geodetic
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
        self._apply()
        self._noise = self._rng_imu.standard_normal((_NOISE_BLOCK, 12))
        self._row = 0
        self.imu = np.zeros(IMU.size)  # the latest [gyro FRD rad/s, accel FRD m/s^2]
        self.field_ned_gauss = earth_field_ned_gauss(*self.home)
        self.mag_frd_gauss = np.zeros(3)
        self.baro_pa = isa_pressure_pa(self.home[2])
        self.baro_temp_c = ISA_T0_K - ISA_LAPSE_K_M * self.home[2] - 273.15
        self._baro_drift_pa = 0.0
        self._gps_pos_noise = np.zeros(3)
        self._gps_vel_noise = np.zeros(3)
        self._gps_queue: deque[tuple[int, GpsReading]] = deque()
        self.gps: GpsReading | None = None  # the latest delivered
        self.tick = 0
        ticks = self.base_rate_hz
        self._baro_every = max(1, ticks // BARO_RATE_HZ)
        self._mag_every = max(1, ticks // MAG_RATE_HZ)
        self._gps_every = max(1, ticks // GPS_RATE_HZ)
        # which sensor produced a sample this tick (SCALED_IMU etc. send the latest)
        self.new_baro = self.new_mag = self.new_gps = False
        #: injected failures: sensor name ("gyro", "accel", "mag", "baro", "gps") -> type
        self.failures: dict[str, int] = {}
        self._stuck: dict[str, object] = {}
        self._rng_fail = np.random.Generator(np.random.PCG64(self.seed + 0x5EED))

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
        if self._row == _NOISE_BLOCK:
            self._noise = self._rng_imu.standard_normal((_NOISE_BLOCK, 12))
            self._row = 0
        _imu_kernel(state, self._no_prev if prev_state is None else prev_state,
                    self._p if plant_params is None else plant_params,
                    self._env if env is None else env, self._cfg, self._noise, self._row,
                    self.imu_bias, self.imu)
        self._row += 1
        self.new_baro = tick % self._baro_every == 0
        if self.new_baro:
            self._sample_baro(state)
        self.new_mag = tick % self._mag_every == 0
        if self.new_mag:
            self._sample_mag(state)
        if tick % self._gps_every == 0:
            self._measure_gps(time_us, state)
        q = self._gps_queue
        self.new_gps = bool(q) and q[0][0] <= time_us
        if self.new_gps:
            while q and q[0][0] <= time_us:
                self.gps = q.popleft()[1]
        if self.failures:
            self._apply_failures()
        self.tick = tick + 1

    # -- the compiled segment's part (fc/segment.py) ------------------------------------
    def imu_only_samples(self) -> int:
        """How many samples from now on are the IMU's alone: no baro, mag or GPS
        measurement, no GPS delivery due, noise left in the block, no IMU failure. Those a
        compiled segment takes (``_imu_kernel`` on :meth:`imu_kernel_arrays`, as
        :meth:`sample`), the others are :meth:`sample`'s."""
        f = self.failures
        if f and ("gyro" in f or "accel" in f):  # (baro, mag, GPS failures act on theirs)
            return 0
        t = self.tick
        n = min(-t % self._baro_every, -t % self._mag_every, -t % self._gps_every,
                _NOISE_BLOCK - self._row)
        q = self._gps_queue
        if q and n:
            # the first tick whose time (sample(): tick * 1e6 // rate, in µs) reaches the
            # delivery: ceil(deliver_us * rate / 1e6)
            first = -(-q[0][0] * self.base_rate_hz // 1_000_000)
            n = min(n, max(0, first - t))
        return n

    def imu_kernel_arrays(self) -> tuple:
        """``_imu_kernel``'s arrays as :meth:`sample` passes them: the configuration, the
        noise block (its next row ``_row``), the bias (advanced in place), the output."""
        return self._cfg, self._noise, self.imu_bias, self.imu

    def imu_only_done(self, samples: int, noise_row: int) -> None:
        """``samples`` IMU-only samples (:meth:`imu_only_samples`) were taken elsewhere, up
        to noise row ``noise_row``: the counters and flags as :meth:`sample` leaves them."""
        self._row = noise_row
        self.tick += samples
        self.new_baro = self.new_mag = self.new_gps = False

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
                self.mag_frd_gauss = self._stuck["mag"].copy()
            elif kind == FAIL_GARBAGE:
                self.mag_frd_gauss = self.mag_frd_gauss + \
                    GARBAGE_MAG_GAUSS * rng.standard_normal(3)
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
                lat, lon, alt = self.to_geodetic(pos) if self.to_geodetic is not None else \
                    (g.lat_deg, g.lon_deg, g.alt_amsl_m - shift[2])
                self.gps = GpsReading(**{**g.__dict__, "pos_ned_m": pos, "lat_deg": lat,
                                         "lon_deg": lon, "alt_amsl_m": alt})

    def _sample_baro(self, state) -> None:
        alt = self.home[2] - float(state[STATE.pos_ned_m + 2])
        self._baro_drift_pa += self.values["baro_drift"] * self._baro_every * self.dt_s
        noise = self.values["baro_noise"] * self._rng_baro.standard_normal()
        self.baro_pa = isa_pressure_pa(alt) + noise + self._baro_drift_pa
        self.baro_temp_c = ISA_T0_K - ISA_LAPSE_K_M * alt - 273.15

    def _sample_mag(self, state) -> None:
        # R(q)^T m: body reading of the earth field
        r = quat.to_dcm(np.asarray(state[S.q_frd_to_ned], dtype=np.float64))
        sigma = self.values["mag_noise"]
        self.mag_frd_gauss = r.T @ self.field_ned_gauss + \
            self._rng_mag.standard_normal(3) * np.array([sigma, sigma, MAG_NOISE_Z_FACTOR * sigma])

    def _measure_gps(self, time_us: int, state) -> None:
        v = self.values
        g = self._rng_gps.standard_normal(6)
        self._gps_pos_noise = v["gps_pos_corr"] * self._gps_pos_noise + \
            v["gps_pos_noise"] * g[:3] * np.array([1.0, 1.0, GPS_POS_NOISE_DOWN_FACTOR])
        self._gps_vel_noise = v["gps_vel_corr"] * self._gps_vel_noise + \
            v["gps_vel_noise"] * g[3:] * np.array([1.0, 1.0, GPS_VEL_NOISE_DOWN_FACTOR])
        pos = np.array(state[S.pos_ned_m], dtype=float) + self._gps_pos_noise
        vel = np.array(state[S.vel_ned_m_s], dtype=float) + self._gps_vel_noise
        nsat = int(v["gps_nsat"])
        fix = nsat >= 4
        if self.to_geodetic is not None:
            lat, lon, alt = self.to_geodetic(pos)
        else:
            lat, lon, alt = self.home[0], self.home[1], self.home[2] - pos[2]
        reading = GpsReading(
            time_us=time_us, lat_deg=lat, lon_deg=lon, alt_amsl_m=alt, pos_ned_m=pos,
            vel_ned_m_s=vel, fix_type=3 if fix else 0, satellites=nsat,
            eph_m=GPS_EPH_M if fix else 100.0, epv_m=GPS_EPV_M if fix else 100.0,
            sacc_m_s=GPS_SACC_M_S if fix else 100.0, hdop=GPS_HDOP if fix else 100.0,
            vdop=GPS_VDOP if fix else 100.0)
        deliver_us = time_us + int(round(v["gps_delay"] * 1e6))
        self._gps_queue.append((deliver_us, reading))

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
