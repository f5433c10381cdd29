"""Telemetry from the sensor models and the EKF: HIGHRES_IMU, SCALED_IMU, SCALED_PRESSURE,
GPS_RAW_INT, ESTIMATOR_STATUS and the SYS_STATUS bits MAVSDK's health plugin reads."""

import math
from typing import Protocol

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from fc.estimator import Estimator
from fc.mavlink.codec import Decoder, frame
from fc.mavlink.estimator_status import FLAGS_GOOD
from fc.mavlink.streams import STREAMS, Telemetry
from fc.params import ParamStore, build_specs
from fc.runner import Simulation
from sim.airframe import load_airframe

AF = load_airframe("x500")
SPEC = {s.name: s for s in STREAMS}


def decode(name, tel):
    spec = SPEC[name]
    data = frame(spec.msg_id, spec.crc_extra, spec.build(tel), 0, 1, 1)
    (msg, _), = list(Decoder().split_datagram(data))
    return msg


def ekf_sim(**params):
    p = ParamStore(build_specs(AF))
    p.set("FC_EST_TYPE", 1)
    for k, v in params.items():
        p.set(k, v)
    return Simulation(AF, params=p)


def test_imu_and_pressure_messages_carry_the_sensor_readings():
    sim = ekf_sim()
    sim.run(0.5)
    tel, s = Telemetry(sim.fc), sim.sensors
    hi = decode("HIGHRES_IMU", tel)
    assert (hi.xgyro, hi.ygyro, hi.zgyro) == pytest.approx(tuple(s.imu[0:3]), rel=1e-6)
    assert (hi.xacc, hi.yacc, hi.zacc) == pytest.approx(tuple(s.imu[3:6]), rel=1e-6)
    assert (hi.xmag, hi.ymag, hi.zmag) == pytest.approx(tuple(s.mag_frd_gauss), rel=1e-6)
    assert hi.abs_pressure == pytest.approx(s.baro_pa / 100.0, rel=1e-6)
    assert hi.zacc == pytest.approx(-9.8, abs=0.6) and hi.abs_pressure == pytest.approx(
        956.1, abs=0.5)  # ISA at 488 m: 956.1 hPa
    sc = decode("SCALED_IMU", tel)
    assert sc.zacc == round(s.imu[5] / 9.80665 * 1000) and sc.xgyro == round(s.imu[0] * 1000)
    sp = decode("SCALED_PRESSURE", tel)
    assert sp.press_abs == pytest.approx(s.baro_pa / 100.0, rel=1e-6)
    assert sp.temperature == round(s.baro_temp_c * 100)


def test_estimator_status_and_health_bits_follow_the_ekf():
    sim = ekf_sim()
    tel = Telemetry(sim.fc)
    sim.run(0.1)  # not aligned yet
    ss = decode("SYS_STATUS", tel)
    assert not ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert not ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
    assert decode("ESTIMATOR_STATUS", tel).flags == 0
    sim.run(2.0)
    ss = decode("SYS_STATUS", tel)
    for bit in (M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_AHRS,
                M.MAV_SYS_STATUS_PREARM_CHECK):  # MAVSDK: global position ok, armable
        assert ss.onboard_control_sensors_health & bit
        assert ss.onboard_control_sensors_present & bit
    es = decode("ESTIMATOR_STATUS", tel)
    want = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_POS_HORIZ_ABS
            | M.ESTIMATOR_POS_VERT_ABS)
    assert es.flags & want == want
    ekf = sim.fc.estimator.ekf
    assert es.pos_horiz_ratio == pytest.approx(math.sqrt(ekf.test_ratio["pos"]), rel=1e-5)
    assert 0 < es.pos_horiz_accuracy == pytest.approx(np.hypot(*ekf.sd(slice(6, 8))),
                                                      rel=1e-5)
    # GPS gone (no satellites): after the timeout the GPS bit drops, the estimate is
    # flagged dead reckoning, and position telemetry keeps coming from the estimate
    sim.fc.params.set("SIM_GPS_NSAT", 0)
    sim.run(1.5)
    ss = decode("SYS_STATUS", tel)
    assert not ss.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    es = decode("ESTIMATOR_STATUS", tel)
    assert es.flags & M.ESTIMATOR_PRED_POS_HORIZ_ABS
    assert not es.flags & M.ESTIMATOR_POS_HORIZ_ABS
    lp = decode("LOCAL_POSITION_NED", tel)
    assert lp.x == pytest.approx(sim.fc.est[0], abs=1e-5)


def test_gps_raw_int_is_the_receiver_solution():
    sim = ekf_sim()
    sim.run(1.0)
    g = sim.fc.estimator.gps
    m = decode("GPS_RAW_INT", Telemetry(sim.fc))
    assert m.fix_type == M.GPS_FIX_TYPE_3D_FIX and m.satellites_visible == 10
    assert (m.lat, m.lon) == (round(g.lat_deg * 1e7), round(g.lon_deg * 1e7))
    assert m.time_usec == g.time_us  # measured, not delivered (110 ms earlier)
    assert (m.eph, m.epv, m.h_acc, m.v_acc) == (70, 110, 900, 1780)  # PX4 sensor_gps_sim


def test_sim_state_is_the_truth_off_by_default_and_on_request():
    """SIM_STATE (108) carries the plant's state; the estimate's LOCAL_POSITION_NED differs
    from it by the estimation error. Off by default (rate 0), on REQUEST_MESSAGE."""
    assert SPEC["SIM_STATE"].rate_hz == 0
    sim = ekf_sim()
    sim.run(1.0)
    tel = Telemetry(sim.fc)
    ss = decode("SIM_STATE", tel)
    x = sim.state
    lat, lon, alt = sim.fc.geo.to_geodetic(x[0:3])
    assert (ss.q1, ss.q2, ss.q3, ss.q4) == pytest.approx(tuple(x[6:10]), abs=1e-7)
    assert (ss.vn, ss.ve, ss.vd) == pytest.approx(tuple(x[3:6]), abs=1e-6)
    assert (ss.lat_int, ss.lon_int) == (round(lat * 1e7), round(lon * 1e7))
    assert ss.zacc == pytest.approx(-9.80665, abs=1e-4)  # resting: the ground holds it
    lp = decode("LOCAL_POSITION_NED", tel)
    assert lp.x == pytest.approx(sim.fc.est[0], abs=1e-5) and lp.x != pytest.approx(x[0],
                                                                                   abs=1e-9)


def test_sim_state_on_request_over_mavlink():
    from fc.mavlink import MavlinkEndpoint
    from tests.mavlink.gcs import Gcs

    sim = ekf_sim()
    gcs = Gcs(255, 190)
    ep = MavlinkEndpoint(sim.fc, outputs=[("127.0.0.1", gcs.port)], bind_ports=[0])
    sim.attach_link(ep)
    gcs.vehicle = ep.local_addresses[0]
    try:
        sim.run(0.5)
        assert not [m for m in gcs.collect(0.1) if m.get_type() == "SIM_STATE"]
        gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_SIM_STATE, 0, 0, 0, 0,
                         0, 0)
        import time

        for _ in range(20):
            time.sleep(0.001)
            sim.run(0.002)
        msg = gcs.recv_match("SIM_STATE", timeout=1.0)
        assert msg is not None and msg.vd == pytest.approx(sim.state[5], abs=0.01)
    finally:
        ep.close()
        gcs.close()


class OnlyTheEstimator:
    """The wrapped estimator with only fc.estimator.Estimator's members visible."""

    def __init__(self, est):
        object.__setattr__(self, "_est", est)

    def __getattr__(self, name):
        if name not in ESTIMATOR_MEMBERS:
            raise AttributeError(f"telemetry used estimator.{name}, which Estimator lacks")
        return getattr(self._est, name)


ESTIMATOR_MEMBERS = frozenset(
    n for n in dir(Estimator) if not n.startswith("_") and n not in dir(Protocol)
) | frozenset(Estimator.__annotations__)


@pytest.mark.parametrize("kind", [0, 1], ids=["truth", "ekf"])
def test_both_estimators_give_telemetry_the_estimator_protocol_and_nothing_else(kind):
    """Each kind has every member (truth: no filter, sensors or fix, GPS always usable),
    and every stream builds on an estimator that exposes nothing but those."""
    sim = ekf_sim(FC_EST_TYPE=kind)
    sim.run(0.5)
    est = sim.fc.estimator
    assert isinstance(est, Estimator) and est.name == ("truth", "ekf")[kind]
    for name in ESTIMATOR_MEMBERS:
        getattr(est, name)
    if kind == 0:
        assert (est.ekf, est.sensors, est.gps) == (None, None, None)
        assert est.gps_ok() and est.height_sd_m == 0.0
    else:
        assert est.ekf is not None and est.sensors is sim.sensors and est.gps is not None
    want = {name: SPEC[name].build(Telemetry(sim.fc)) for name in SPEC}
    sim.fc.estimator = OnlyTheEstimator(est)
    tel = Telemetry(sim.fc)
    for name, payload in want.items():
        assert SPEC[name].build(tel) == payload, name
    if kind == 0:  # a perfect estimate
        assert decode("ESTIMATOR_STATUS", tel).flags == FLAGS_GOOD
