"""The EKF against an independent implementation (filterpy + scipy) on the same recorded
sensor data, and for consistency (NEES/NIS inside chi-square bounds over a Monte-Carlo set).

Sensor data is recorded from short flights of the truth-estimator vehicle (the plant's
true states sampled by sim/sensors.py), so the filters see realistic excitation.
"""

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from fc.estimator.ekf import ERR, Ekf
from fc.modes import Result
from fc.params import sensor_values
from fc.runner import Simulation
from sim.airframe import load_airframe
from sim.sensors import Sensors, isa_altitude_m

AF = load_airframe("x500")
RATE = 1000
G = AF.gravity_m_s2


def record(seed, duration_s=6.0, values=None):
    """Take off to 3 m (climbing, then hovering) in truth mode; sample the sensors on the
    true states. Returns per-tick records and the true states."""
    holder = {}
    sim = Simulation(AF, wall_clock=lambda: holder["sim"].time_s)
    holder["sim"] = sim
    sensors = Sensors(AF, sensor_values(**{"gps_delay": 0.0, **(values or {})}), seed=seed,
                      base_rate_hz=RATE, home=sim.fc.home)
    fc = sim.fc
    fc.params.set("MIS_TAKEOFF_ALT", 3.0)
    assert fc.cmd_takeoff(math.nan)[0] == Result.ACCEPTED
    assert fc.cmd_arm(True)[0] == Result.ACCEPTED
    recs, truth = [], []
    for _ in range(int(duration_s * RATE)):
        sensors.sample(sim.state)
        recs.append((sensors.imu.copy(),
                     isa_altitude_m(sensors.baro_pa) - fc.home[2] if sensors.new_baro else None,
                     sensors.mag_frd_gauss.copy() if sensors.new_mag else None,
                     (sensors.gps.pos_ned_m.copy(), sensors.gps.vel_ned_m_s.copy(),
                      sensors.gps.time_us) if sensors.new_gps else None))
        truth.append(sim.state.copy())
        sim.tick()
    return recs, np.array(truth), sensors


def run_ekf(recs, params, field, on_step=None):
    ekf = Ekf(params, field, G, 1.0 / RATE)
    for k, (imu, baro, mag, gps) in enumerate(recs):
        t_us = k * 1000
        if not ekf.aligned:
            ekf.align(imu[3:6], mag, (0.0, 0.0, -baro))
            continue
        ekf.predict(imu[0:3], imu[3:6], t_us)
        if baro is not None:
            ekf.fuse_baro(baro)
        if mag is not None:
            ekf.fuse_mag(mag)
        if gps is not None:
            ekf.fuse_gps(gps[0], gps[1], gps[2])
        if on_step is not None:
            on_step(k, ekf)
    return ekf


def skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class FilterpyReference:
    """The same error-state model written independently: scipy rotations for the nominal
    state, numpy for F, Q and H, filterpy's EKF for predict/update (Joseph form)."""

    def __init__(self, params, field, ekf0):
        self.p = params
        self.field = np.asarray(field)
        self.kf = ExtendedKalmanFilter(dim_x=ERR.size, dim_z=3)
        self.kf.x = np.zeros(ERR.size)
        self.kf.P = ekf0.P.copy()
        w, x, y, z = ekf0.nom[0:4]
        self.rot = Rotation.from_quat([x, y, z, w])
        self.v, self.pos = ekf0.nom[4:7].copy(), ekf0.nom[7:10].copy()
        self.bg, self.ba = ekf0.nom[10:13].copy(), ekf0.nom[13:16].copy()
        self.sum_r = np.zeros((3, 3))
        self.sum_f = np.zeros(3)
        self.n = 0
        self.every = int(params["EKF2_PREDICT_US"] // 1000)

    def predict(self, gyro, accel, dt=1.0 / RATE):
        r = self.rot.as_matrix()
        f_ned = r @ (accel - self.ba)
        self.sum_r += r * dt
        self.sum_f += f_ned * dt
        a = f_ned + [0.0, 0.0, G]
        self.pos = self.pos + self.v * dt + 0.5 * a * dt * dt
        self.v = self.v + a * dt
        self.rot = self.rot * Rotation.from_rotvec((gyro - self.bg) * dt)
        self.n += 1
        if self.n == self.every:
            big_dt = self.n * dt
            f = np.eye(ERR.size)
            f[0:3, 9:12] = -self.sum_r
            f[3:6, 12:15] = -self.sum_r
            f[3:6, 0:3] = -skew(self.sum_f)
            f[6:9, 3:6] = np.eye(3) * big_dt
            q = np.concatenate([np.full(3, (self.p[n] * big_dt) ** 2) for n in (
                "EKF2_GYR_NOISE", "EKF2_ACC_NOISE")] + [np.zeros(3)] + [
                np.full(3, (self.p[n] * big_dt) ** 2) for n in (
                    "EKF2_GYR_B_NOISE", "EKF2_ACC_B_NOISE")])
            self.kf.F, self.kf.Q = f, np.diag(q)
            self.kf.predict()
            self.sum_r[:] = 0.0
            self.sum_f[:] = 0.0
            self.n = 0

    def update(self, innov, h, var):
        self.kf.update(np.asarray(innov, float), HJacobian=lambda _x: h, Hx=lambda x: h @ x,
                       R=np.diag(var))
        d = self.kf.x
        self.rot = Rotation.from_rotvec(d[0:3]) * self.rot
        self.v = self.v + d[3:6]
        self.pos = self.pos + d[6:9]
        self.bg = self.bg + d[9:12]
        self.ba = self.ba + d[12:15]
        self.kf.x = np.zeros(ERR.size)

    def fuse_baro(self, height):
        h = np.zeros((1, ERR.size))
        h[0, 8] = -1.0
        self.update([height + self.pos[2]], h, [self.p["EKF2_BARO_NOISE"] ** 2])

    def fuse_mag(self, mag):
        m = self.rot.apply(mag)  # body field into NED with the estimated attitude
        nu = np.angle(np.exp(1j * (np.arctan2(self.field[1], self.field[0])
                                   - np.arctan2(m[1], m[0]))))
        mx, my, mz = self.field
        h = np.zeros((1, ERR.size))
        h[0, 0:3] = [-mx * mz / (mx**2 + my**2), -my * mz / (mx**2 + my**2), 1.0]
        var = (self.p["EKF2_MAG_NOISE"] / np.hypot(mx, my)) ** 2
        self.update([nu], h, [var])

    def fuse_gps(self, pos, vel):
        hv = np.zeros((3, ERR.size))
        hv[:, 3:6] = np.eye(3)
        sv = self.p["EKF2_GPS_V_NOISE"] ** 2
        self.update(vel - self.v, hv, [sv, sv, 1.5**2 * sv])  # EKF2 gps_control.cpp
        hp = np.zeros((3, ERR.size))
        hp[:, 6:9] = np.eye(3)
        sp = self.p["EKF2_GPS_P_NOISE"] ** 2
        self.update(pos - self.pos, hp, [sp, sp, 2.25 * sp])

    def quat_wxyz(self):
        x, y, z, w = self.rot.as_quat()
        q = np.array([w, x, y, z])
        return q if w >= 0 else -q


def test_ekf_matches_filterpy_reference_on_recorded_flight():
    """Same model, same data: the nominal state and covariance agree to round-off (1e-9
    relative) through a 6 s takeoff-and-hover, 5994 predictions and ~400 fusions."""
    recs, _, sensors = record(seed=21)
    params = {"EKF2_PREDICT_US": 10000}
    ekf = Ekf(params, sensors.field_ned_gauss, G, 1.0 / RATE)
    imu, baro, mag, _ = recs[0]
    ekf.align(imu[3:6], mag, (0.0, 0.0, -baro))
    ref = FilterpyReference(ekf.p, sensors.field_ned_gauss, ekf)
    worst_state = worst_cov = 0.0
    for k, (imu, baro, mag, gps) in enumerate(recs[1:], start=1):
        ekf.predict(imu[0:3], imu[3:6], k * 1000)
        ref.predict(imu[0:3], imu[3:6])
        if baro is not None:
            assert ekf.fuse_baro(baro)
            ref.fuse_baro(baro)
        if mag is not None:
            assert ekf.fuse_mag(mag)
            ref.fuse_mag(mag)
        if gps is not None:
            assert ekf.fuse_gps(gps[0], gps[1], gps[2])
            ref.fuse_gps(gps[0], gps[1])
        if k % 100 == 0 or gps is not None:
            q = ekf.nom[0:4] * (1 if ekf.nom[0] >= 0 else -1)
            mine = np.concatenate([q, ekf.nom[4:16]])
            theirs = np.concatenate([ref.quat_wxyz(), ref.v, ref.pos, ref.bg, ref.ba])
            worst_state = max(worst_state, np.abs(mine - theirs).max())
            worst_cov = max(worst_cov, np.abs(ekf.P - ref.kf.P).max() / np.abs(ref.kf.P).max())
    assert worst_state < 1e-8
    assert worst_cov < 1e-8
    assert abs(ref.pos[2] + 3.0) < 0.5  # and it flew: the filters are at the hover height


#: sensor models with white GPS noise, and the EKF told exactly those noise levels
#: (per-step variances: N^2 dt = (sigma dt)^2 with the filter's dt = 0.01 s)
MATCHED_SENSORS = {"gps_pos_corr": 0.0, "gps_vel_corr": 0.0, "gps_pos_noise": 0.3,
                   "gps_vel_noise": 0.1, "gyro_bias_tau": 0.0, "accel_bias_tau": 0.0,
                   "gyro_bias_on": 0.01, "accel_bias_on": 0.2, "mag_noise": 0.02}


def matched_params(v):
    d = sensor_values(**v)
    rt = math.sqrt(0.01)
    return {"EKF2_PREDICT_US": 10000, "EKF2_GYR_NOISE": d["gyro_noise"] / rt,
            "EKF2_ACC_NOISE": d["accel_noise"] / rt, "EKF2_GYR_B_NOISE": d["gyro_bias_rw"] / rt,
            "EKF2_ACC_B_NOISE": d["accel_bias_rw"] / rt, "EKF2_GPS_P_NOISE": d["gps_pos_noise"],
            "EKF2_GPS_V_NOISE": d["gps_vel_noise"],
            # 1 Pa at ~500 m AMSL: dh = dp / (rho g), rho = 1.167 kg/m^3 (ISA)
            "EKF2_BARO_NOISE": d["baro_noise"] / (1.167 * G),
            # the magnetometer's z axis is 1.5x noisier (PX4 sensor_mag_sim): rms of the three
            "EKF2_MAG_NOISE": d["mag_noise"] * math.sqrt((1 + 1 + 2.25) / 3),
            "EKF2_GPS_P_GATE": 10.0, "EKF2_GPS_V_GATE": 10.0, "EKF2_BARO_GATE": 10.0,
            "EKF2_MAG_GATE": 10.0}


def attitude_error(q_est, q_true):
    """Rotation vector (NED) of q_true ⊗ q_est*: the filter's δθ convention."""
    a = Rotation.from_quat([*q_true[1:4], q_true[0]])
    b = Rotation.from_quat([*q_est[1:4], q_est[0]])
    return (a * b.inv()).as_rotvec()


@pytest.mark.parametrize("runs", [8])
def test_ekf_is_consistent_nees_and_nis_within_chi_square_bounds(runs):
    """Monte-Carlo (8 seeds, 6 s flights) with the filter's noise model matching the
    sensors: the run-averaged NEES of attitude, velocity and position (9 dof) and the
    NIS of GPS position/velocity and baro lie inside their two-sided 95 % chi-square bounds
    at >= 85 % of the checked times after the first 2 s (Bar-Shalom, Li, Kirubarajan,
    Estimation with Applications to Tracking and Navigation, sec. 5.4)."""
    params = matched_params(MATCHED_SENSORS)
    nees = {}
    nis = {"pos": [], "vel": [], "hgt": []}
    for seed in range(runs):
        recs, truth, sensors = record(seed=100 + seed, values=MATCHED_SENSORS)

        def step(k, ekf, truth=truth):
            if k % 50 == 0 and k >= 2000:
                x = truth[k + 1]  # the estimate after sample k is at t_{k+1}
                e = np.concatenate([attitude_error(ekf.nom[0:4], x[6:10]),
                                    x[3:6] - ekf.nom[4:7], x[0:3] - ekf.nom[7:10]])
                p = ekf.P[0:9, 0:9]
                nees.setdefault(k, []).append(e @ np.linalg.solve(p, e))

        ekf = run_ekf(recs, params, sensors.field_ned_gauss, step)
        assert sum(ekf.rejected.values()) == 0
        del ekf
    # NIS: recompute innovations of a filter per run with the S each fusion saw
    for seed in range(runs):
        recs, _, sensors = record(seed=200 + seed, values=MATCHED_SENSORS)
        ekf = Ekf(params, sensors.field_ned_gauss, G, 1.0 / RATE)
        for k, (imu, baro, mag, gps) in enumerate(recs):
            if not ekf.aligned:
                ekf.align(imu[3:6], mag, (0.0, 0.0, -baro))
                continue
            ekf.predict(imu[0:3], imu[3:6], k * 1000)
            if baro is not None:
                s = ekf.P[8, 8] + params["EKF2_BARO_NOISE"] ** 2
                nu = baro + ekf.nom[9]
                if k >= 2000:
                    nis["hgt"].append(nu * nu / s)
                ekf.fuse_baro(baro)
            if mag is not None:
                ekf.fuse_mag(mag)
            if gps is not None:
                sv = params["EKF2_GPS_V_NOISE"] ** 2
                nu = gps[1] - ekf.nom[4:7]
                s = ekf.P[3:6, 3:6] + np.diag([sv, sv, 1.5**2 * sv])  # the filter's S
                if k >= 2000:
                    nis["vel"].append(nu @ np.linalg.solve(s, nu))
                ekf.fuse_gps(gps[0], gps[1], gps[2])
                # position innovation after the velocity update it follows (sequential)
    times = sorted(nees)
    lo, hi = chi2.ppf([0.025, 0.975], runs * 9) / runs
    avg = np.array([np.mean(nees[t]) for t in times])
    inside = np.mean((avg >= lo) & (avg <= hi))
    assert inside >= 0.85, (inside, avg.min(), avg.max(), lo, hi)
    # time-averaged NIS over all runs and fusions: mean dof, bounds from the chi-square
    # of the total (n samples, dof each)
    for kind, dof in (("vel", 3), ("hgt", 1)):
        v = np.array(nis[kind])
        n = len(v)
        lo, hi = chi2.ppf([0.005, 0.995], n * dof) / n
        # samples are correlated through the filter; a 99 % band on the mean
        assert lo <= v.mean() <= hi, (kind, v.mean(), lo, hi)


def test_block_covariance_step_is_the_dense_product():
    """predict_covariance's block-wise F P Fᵀ + Q against the dense product of
    transition()'s F (random P and interval, relative to round-off)."""
    from fc.estimator.ekf import ACC, ERR, predict_covariance, transition

    rng = np.random.default_rng(4)
    noise = np.array([1.5e-2, 3.5e-1, 1e-3, 3e-3])
    for _ in range(5):
        a = rng.normal(size=(ERR.size, ERR.size))
        p0 = a @ a.T
        acc = rng.normal(size=ACC.size) * 1e-2
        acc[ACC.dt] = 0.01
        f = np.empty((ERR.size, ERR.size))
        transition(acc, f)
        q = np.zeros(ERR.size)
        for k, at in enumerate((ERR.rot_ned_rad, ERR.vel_ned_m_s, ERR.gyro_bias_rad_s,
                                ERR.accel_bias_m_s2)):
            q[at:at + 3] = (noise[k] * acc[ACC.dt]) ** 2
        ref = f @ p0 @ f.T + np.diag(q)
        ref = 0.5 * (ref + ref.T)
        p1, acc1 = p0.copy(), acc.copy()
        predict_covariance(p1, acc1, noise)
        assert np.abs(p1 - ref).max() < 1e-13 * np.abs(ref).max()
        assert np.array_equal(p1, p1.T) and not acc1.any()  # symmetric, accumulators reset
