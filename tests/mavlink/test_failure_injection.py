"""MAV_CMD_INJECT_FAILURE over MAVLink (real endpoint, UDP on 127.0.0.1, the vehicle on the
EKF, ticked in simulated time): COMMAND_ACK results and STATUSTEXT reasons, and the
MAVLink-signal failure silencing the vehicle until OK restores it."""

import math
import time

import pytest
from pymavlink.dialects.v20 import common as M

from fc.mavlink import MavlinkEndpoint
from fc.params import ParamStore, build_specs
from fc.runner import Simulation
from sim.airframe import load_airframe
from tests.mavlink.gcs import Gcs

CMD = M.MAV_CMD_INJECT_FAILURE


@pytest.fixture
def link():
    p = ParamStore(build_specs(load_airframe("x500")))
    p.set("FC_EST_TYPE", 1)
    sim = Simulation("x500", params=p)
    gcs = Gcs(255, 190)
    ep = MavlinkEndpoint(sim.fc, outputs=[("127.0.0.1", gcs.port)], bind_ports=[0])
    sim.attach_link(ep)
    gcs.vehicle = ep.local_addresses[0]
    yield sim, gcs, ep
    ep.close()
    gcs.close()


def ask(sim, gcs, *params):
    gcs.drain()
    gcs.command_long(CMD, *params)
    for _ in range(50):
        time.sleep(0.001)
        sim.run(0.002)
    ack = gcs.ack(CMD)
    texts = [m.text for m in gcs.collect(0.05, "STATUSTEXT")]
    return ack.result, texts


def test_refusals_are_acked_with_the_reason(link):
    sim, gcs, _ = link
    r, texts = ask(sim, gcs, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0, 0, 0, 0, 0)
    assert r == M.MAV_RESULT_DENIED and any("SYS_FAILURE_EN" in t for t in texts)
    sim.fc.params.set("SYS_FAILURE_EN", 1)
    for params, result, words in (
            ((77, 1, 0), M.MAV_RESULT_UNSUPPORTED, "unit 77 not supported"),
            ((M.FAILURE_UNIT_SENSOR_BARO, M.FAILURE_TYPE_WRONG, 0), M.MAV_RESULT_UNSUPPORTED,
             "baro wrong not supported"),
            ((M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 9), M.MAV_RESULT_DENIED,
             "no motor instance 9"),
            ((M.FAILURE_UNIT_SENSOR_GPS, math.nan, 0), M.MAV_RESULT_DENIED, "type nan")):
        r, texts = ask(sim, gcs, *params, 0, 0, 0, 0)
        assert r == result and any(words in t for t in texts), (params, r, texts)
    r, texts = ask(sim, gcs, M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_TYPE_STUCK, 0, 0, 0, 0, 0)
    assert r == M.MAV_RESULT_ACCEPTED and "Failure injected: mag stuck" in texts
    assert sim.sensors.failures == {"mag": M.FAILURE_TYPE_STUCK}


def test_mavlink_signal_off_silences_the_vehicle_until_ok(link):
    sim, gcs, _ = link
    sim.fc.params.set("SYS_FAILURE_EN", 1)
    r, _ = ask(sim, gcs, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, M.FAILURE_TYPE_OFF, 0, 0, 0,
               0, 0)
    assert r == M.MAV_RESULT_ACCEPTED
    gcs.drain()
    for _ in range(20):
        time.sleep(0.001)
        sim.run(0.1)  # 2 s simulated: streams at 50 Hz and the 1 Hz heartbeat would come
    assert not [m for m in gcs.collect(0.1) if m.get_type() in ("HEARTBEAT", "ATTITUDE")]
    r, _ = ask(sim, gcs, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, M.FAILURE_TYPE_OK, 0, 0, 0,
               0, 0)
    assert r == M.MAV_RESULT_ACCEPTED
    for _ in range(20):
        time.sleep(0.001)
        sim.run(0.1)
    assert any(m.get_type() == "HEARTBEAT" for m in gcs.collect(0.1))
