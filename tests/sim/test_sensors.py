"""Sensor models against their configured statistics, rates, latency and the ISA/WMM."""

import math

import numpy as np
import pytest

from sim.airframe import AirframeError, airframe_from_dict, load_airframe
from sim.quadrotor import Quadrotor, make_state
from sim.sensors import (
    GPS_RATE_HZ,
    SENSOR_SPECS,
    Sensors,
    earth_field_ned_gauss,
    isa_altitude_m,
    isa_pressure_pa,
)

AF = load_airframe("x500")
RATE = 1000


def record_imu(sensors, state, n):
    out = np.empty((n, 6))
    for i in range(n):
        sensors.sample(state)
        out[i] = sensors.imu
    return out


def allan_deviation(x, dt, taus):
    """Overlapping Allan deviation of rate samples ``x`` (IEEE Std 952 / Kalibr)."""
    theta = np.concatenate([[0.0], np.cumsum(x) * dt])
    out = []
    for tau in taus:
        m = int(round(tau / dt))
        d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
        out.append(np.sqrt(np.mean(d * d) / (2 * tau * tau)))
    return np.array(out)


def test_imu_white_noise_allan_slope_and_level_are_the_configured_density():
    """At rest, with no bias drift, the Allan deviation is N/sqrt(tau): slope -1/2 and
    sigma(1 s) = N. 60 s at 1 kHz, 3 axes: each sigma estimate within ~5 % (1 sigma of an
    Allan estimate at tau is ~1/sqrt(2 T/tau)), bounds at 15 %."""
    s = Sensors(AF, {"gyro_bias_rw": 0.0, "accel_bias_rw": 0.0}, seed=3, base_rate_hz=RATE)
    data = record_imu(s, make_state(), 60_000)
    taus = np.array([0.01, 0.1, 1.0])
    for axis, key in ((0, "gyro_noise"), (4, "accel_noise")):
        n = dict((k, d) for k, _, d, *_ in SENSOR_SPECS)[key]
        ad = allan_deviation(data[:, axis], 1.0 / RATE, taus)
        slope = np.polyfit(np.log(taus), np.log(ad), 1)[0]
        assert slope == pytest.approx(-0.5, abs=0.05)
        assert ad[2] == pytest.approx(n, rel=0.15)  # sigma(1 s) = N
        assert ad[0] == pytest.approx(n / math.sqrt(0.01), rel=0.15)


def test_imu_bias_random_walk_allan_slope_and_level_are_the_configured_density():
    """With the white noise off and a pure random walk (tau = 0), sigma(tau) = K sqrt(tau/3):
    slope +1/2, sigma(3 s) = K. 200 s of data: sigma at 3 s within ~15 %, bounds 30 %."""
    k_rw = 1e-3
    s = Sensors(AF, {"gyro_noise": 0.0, "gyro_bias_rw": k_rw, "gyro_bias_tau": 0.0,
                     "gyro_bias_on": 0.0}, seed=5, base_rate_hz=RATE)
    data = record_imu(s, make_state(), 200_000)
    taus = np.array([0.3, 1.0, 3.0])
    ads = [allan_deviation(data[:, i], 1.0 / RATE, taus) for i in range(3)]
    ad = np.sqrt(np.mean(np.square(ads), axis=0))
    slope = np.polyfit(np.log(taus), np.log(ad), 1)[0]
    assert slope == pytest.approx(0.5, abs=0.1)
    assert ad[2] == pytest.approx(k_rw, rel=0.3)


def test_imu_reads_rates_and_specific_force_of_the_true_state():
    """Noise off: the gyro is the body rate, the accelerometer the plant's specific force
    (hovering: thrust = weight, -g along body z; resting on the ground: R^T [0, 0, -g])."""
    quiet = {k: 0.0 for k, *_ in SENSOR_SPECS if k not in ("gps_pos_corr", "gps_vel_corr",
                                                             "gps_delay", "gps_nsat")}
    s = Sensors(AF, quiet, seed=1, base_rate_hz=RATE)
    plant = Quadrotor(AF)
    x = plant.hover_state((0.0, 0.0, -5.0))
    x[10:13] = [0.1, -0.2, 0.3]
    s.sample(x)
    assert np.allclose(s.gyro_frd_rad_s, [0.1, -0.2, 0.3], atol=1e-15)
    assert np.allclose(s.accel_frd_m_s2, plant.specific_force_frd(x), atol=1e-12)
    s.sample(make_state())
    assert np.allclose(s.accel_frd_m_s2, [0.0, 0.0, -AF.gravity_m_s2], atol=1e-12)


def test_gps_rate_latency_and_noise_statistics():
    """8 Hz in simulated time, each solution delivered exactly SIM_GPS_DELAY after it was
    measured; position noise a Gauss-Markov process of stationary sigma
    q/sqrt(1-phi^2) (horizontal; vertical 1.5x)."""
    s = Sensors(AF, {"gps_delay": 0.11}, seed=11, base_rate_hz=RATE)
    x = make_state(pos_ned_m=(3.0, -4.0, -10.0))
    deliveries, noise = [], []
    for tick in range(400_000):
        s.sample(x)
        if s.new_gps:
            deliveries.append((tick * 1000, s.gps.time_us))
            noise.append(s.gps.pos_ned_m - x[0:3])
    d = np.array(deliveries)
    assert np.all(np.diff(d[:, 1]) == 1_000_000 // GPS_RATE_HZ)  # 125 ms apart
    assert np.all(d[:, 0] - d[:, 1] == 110_000)  # delivered 110 ms after measurement
    assert d[0, 1] == 0
    noise = np.array(noise)
    spec = {k: v for k, _, v, *_ in SENSOR_SPECS}
    sigma = spec["gps_pos_noise"] / math.sqrt(1 - spec["gps_pos_corr"] ** 2)
    # 3200 correlated samples (correlation ~4 samples): ~4 % sampling error, bound 15 %
    assert noise[:, 0].std() == pytest.approx(sigma, rel=0.15)
    assert noise[:, 2].std() == pytest.approx(1.5 * sigma, rel=0.15)
    lag1 = np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1]
    assert lag1 == pytest.approx(spec["gps_pos_corr"], abs=0.05)
    assert s.gps.fix_type == 3 and s.gps.satellites == 10


def test_gps_without_enough_satellites_reports_no_fix():
    s = Sensors(AF, {"gps_nsat": 3, "gps_delay": 0.0}, seed=1, base_rate_hz=RATE)
    s.sample(make_state())
    assert s.new_gps and s.gps.fix_type == 0 and s.gps.eph_m == 100.0


def test_baro_is_the_isa_atmosphere_with_its_noise():
    """ISA: 101325 Pa at sea level, 89874.6 Pa at 1000 m, 15 C - 6.5 C/km (ICAO tables);
    the sensor at 488 m + 10 m reads it with 1 Pa white noise."""
    assert isa_pressure_pa(0.0) == pytest.approx(101325.0)
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, abs=0.5)
    assert isa_altitude_m(isa_pressure_pa(488.0)) == pytest.approx(488.0, abs=1e-9)
    s = Sensors(AF, seed=2, base_rate_hz=RATE, home=(47.0, 8.0, 488.0))
    x = make_state(pos_ned_m=(0.0, 0.0, -10.0))
    p = []
    for _ in range(20_000):
        s.sample(x)
        if s.new_baro:
            p.append(s.baro_pa)
    p = np.array(p)
    assert len(p) == 400  # 20 Hz
    assert p.mean() == pytest.approx(isa_pressure_pa(498.0), abs=0.2)
    assert p.std() == pytest.approx(1.0, rel=0.15)
    assert s.baro_temp_c == pytest.approx(15.0 - 6.5 * 0.498, abs=1e-9)


def test_mag_reads_the_world_magnetic_model_field_in_the_body():
    """WMM-2025 at Zurich: ~48.4 uT total, inclination ~63.5 deg, declination ~3.7 deg (NOAA
    calculator for 2026); the body reading is R^T m with 0.02 gauss noise."""
    m = earth_field_ned_gauss(47.397742, 8.545594, 488.0)
    assert np.linalg.norm(m) == pytest.approx(0.484, abs=0.005)
    assert math.degrees(math.atan2(m[2], math.hypot(m[0], m[1]))) == pytest.approx(63.5,
                                                                                      abs=0.5)
    assert math.degrees(math.atan2(m[1], m[0])) == pytest.approx(3.7, abs=0.5)
    s = Sensors(AF, seed=4, base_rate_hz=RATE)
    x = make_state(quat=(math.cos(0.5), 0.0, 0.0, math.sin(0.5)))  # yaw 1 rad
    readings = []
    for _ in range(10_000):
        s.sample(x)
        if s.new_mag:
            readings.append(s.mag_frd_gauss.copy())
    readings = np.array(readings)
    c, sn = math.cos(1.0), math.sin(1.0)
    expect = np.array([c * m[0] + sn * m[1], -sn * m[0] + c * m[1], m[2]])
    assert np.allclose(readings.mean(axis=0), expect, atol=0.006)  # 500 samples, 0.02 sd
    assert readings[:, 0].std() == pytest.approx(0.02, rel=0.15)


def test_same_seed_same_readings_other_seed_other_readings():
    def run(seed):
        s = Sensors(AF, seed=seed, base_rate_hz=RATE)
        x = make_state(pos_ned_m=(0, 0, -3.0))
        rows = []
        for _ in range(500):
            s.sample(x)
            rows.append(np.concatenate([s.imu, s.mag_frd_gauss, [s.baro_pa],
                                        s.gps.pos_ned_m if s.gps else np.zeros(3)]))
        return np.array(rows)

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_airframe_sensors_table_overrides_defaults_and_bad_values_are_refused():
    base = {"body": {"mass_kg": 1.0, "inertia_kg_m2": [0.01, 0.01, 0.02]},
            "rotor": {"k_thrust": 1e-5, "k_drag": 1e-7, "speed_max_rad_s": 1000.0}}
    af = airframe_from_dict({**base, "sensors": {"gyro_noise": 1e-3, "gps_nsat": 12}})
    assert af.sensors == {"gyro_noise": 1e-3, "gps_nsat": 12.0}
    from fc.params import ParamStore, build_specs

    params = ParamStore(build_specs(af))
    assert params["SIM_GYRO_ND"] == pytest.approx(1e-3) and params["SIM_GPS_NSAT"] == 12
    for bad in ({"gyro_noise": -1.0}, {"gyro_noise": float("nan")}, {"nonsense": 1.0},
                {"gps_pos_corr": 1.5}, {"baro_noise": "loud"}):
        with pytest.raises(AirframeError, match="sensors"):
            airframe_from_dict({**base, "sensors": bad})


def test_sensor_parameters_out_of_range_or_nan_are_refused_like_any_parameter():
    from fc.params import ParamError, ParamStore, build_specs

    params = ParamStore(build_specs(AF))
    for name, bad in (("SIM_GYRO_ND", -1.0), ("SIM_GYRO_ND", float("nan")),
                      ("SIM_GPS_P_CORR", 1.0), ("SIM_GPS_NSAT", 2.5), ("EKF2_GPS_P_NOISE", 0.0),
                      ("SIM_SEED", -1)):
        with pytest.raises(ParamError):
            params.set(name, bad)
    assert params["SIM_GYRO_ND"] == pytest.approx(2.0 * 35.0 / 3600.0 / 180.0 * math.pi)
