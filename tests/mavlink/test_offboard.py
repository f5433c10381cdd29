"""Offboard setpoints: type_mask -> Setpoint fields (NaN = not set); bad input never passes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.control.setpoint import Setpoint

M = mavlink
NAN = math.nan
POSITION_YAW = 0x9F8  # MAVSDK offboard set_position_ned
VELOCITY_YAW = 0x9C7  # MAVSDK set_velocity_ned


def pos_target(g, mask: int, frame: int = M.MAV_FRAME_LOCAL_NED, xyz=(1.0, 2.0, -3.0),
               vel=(0.5, -0.5, 0.25), acc=(0.0, 0.0, 0.0), yaw=0.7, yaw_rate=0.1) -> None:
    g.send(g.mav.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *xyz, *vel, *acc,
                                                      yaw, yaw_rate))


def latest(v, n_before: int):
    """The setpoint that reached the vehicle after ``n_before`` (waits up to 0.5 s)."""
    for _ in range(50):
        if len(v.fc.setpoints) > n_before:
            return v.fc.setpoints[-1]
        v.gcs.recv(0.01)
    return None


def nan_mask(a) -> list[bool]:
    return [math.isnan(x) for x in np.atleast_1d(a)]


def test_position_and_yaw(vehicle):
    pos_target(vehicle.gcs, POSITION_YAW)
    sp = latest(vehicle, 0)
    assert isinstance(sp, Setpoint)
    assert list(sp.pos_ned_m) == [1.0, 2.0, -3.0] and sp.yaw_rad == pytest.approx(0.7)
    assert all(nan_mask(sp.vel_ned_m_s)) and all(nan_mask(sp.acc_ned_m_s2))
    assert math.isnan(sp.yaw_rate_rad_s) and all(nan_mask(sp.q_att))
    assert math.isnan(sp.thrust_n)


def test_velocity_and_yaw(vehicle):
    pos_target(vehicle.gcs, VELOCITY_YAW, xyz=(NAN, NAN, NAN))  # ignored fields may be NaN
    sp = latest(vehicle, 0)
    assert list(sp.vel_ned_m_s) == [0.5, -0.5, 0.25]
    assert all(nan_mask(sp.pos_ned_m)) and sp.yaw_rad == pytest.approx(0.7)


def test_every_ignore_bit_maps_to_its_field(vehicle):
    """Each of the 11 field bits alone: exactly that field is NaN in the setpoint."""
    fields = [("pos_ned_m", 0), ("pos_ned_m", 1), ("pos_ned_m", 2), ("vel_ned_m_s", 0),
              ("vel_ned_m_s", 1), ("vel_ned_m_s", 2), ("acc_ned_m_s2", 0),
              ("acc_ned_m_s2", 1), ("acc_ned_m_s2", 2)]
    for bit in range(len(fields)):
        n = len(vehicle.fc.setpoints)
        pos_target(vehicle.gcs, 1 << bit)
        sp = latest(vehicle, n)
        for other, (oname, oaxis) in enumerate(fields):
            value = getattr(sp, oname)[oaxis]
            assert math.isnan(value) == (other == bit), (bit, oname, oaxis)
        assert not math.isnan(sp.yaw_rad) and not math.isnan(sp.yaw_rate_rad_s)
    for bit, name in ((10, "yaw_rad"), (11, "yaw_rate_rad_s")):
        n = len(vehicle.fc.setpoints)
        pos_target(vehicle.gcs, 1 << bit)
        sp = latest(vehicle, n)
        assert math.isnan(getattr(sp, name))


@pytest.mark.parametrize("kwargs, why", [
    (dict(mask=POSITION_YAW, xyz=(NAN, 2.0, -3.0)), "x=nan"),
    (dict(mask=POSITION_YAW, xyz=(1.0, math.inf, -3.0)), "y=inf"),
    (dict(mask=POSITION_YAW, yaw=NAN), "yaw=nan"),
    (dict(mask=VELOCITY_YAW, vel=(0.0, NAN, 0.0)), "vy=nan"),
    (dict(mask=POSITION_YAW, frame=M.MAV_FRAME_BODY_NED), "frame 8"),
    (dict(mask=POSITION_YAW | 512), "FORCE"),
])
def test_bad_position_target_never_reaches_the_vehicle(vehicle, kwargs, why):
    mask = kwargs.pop("mask")
    pos_target(vehicle.gcs, mask, **kwargs)
    st = vehicle.gcs.recv_match("STATUSTEXT")
    assert why in st.text and st.severity == M.MAV_SEVERITY_WARNING
    assert vehicle.fc.setpoints == []


def test_refusals_rate_limited(vehicle):
    g = vehicle.gcs
    for _ in range(20):
        pos_target(g, POSITION_YAW, xyz=(NAN, 0, 0))
    texts = g.collect(0.4, "STATUSTEXT")
    assert len(texts) == 1
    assert vehicle.ep.offboard.refused == 20


def test_fc_refusal_reason_is_relayed(vehicle_manual_clock):
    v = vehicle_manual_clock
    v.loop.call(lambda: setattr(v.fc, "px4_mode", (99, 99)))  # the fake refuses then
    pos_target(v.gcs, POSITION_YAW)
    assert v.gcs.recv_match("STATUSTEXT").text == "Offboard setpoint refused: test"


def att_target(g, mask: int, q=(1.0, 0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), thrust=0.5):
    g.send(g.mav.set_attitude_target_encode(0, 1, 1, mask, list(q), *rates, thrust))


def test_attitude_target_q_and_thrust(vehicle):
    c, s = math.cos(0.2), math.sin(0.2)
    att_target(vehicle.gcs, 7, q=(c, s, 0.0, 0.0), rates=(NAN, NAN, NAN), thrust=0.5)
    sp = latest(vehicle, 0)
    assert list(sp.q_att) == pytest.approx([c, s, 0, 0], abs=1e-7)
    assert sp.thrust_n == pytest.approx(0.5 * vehicle.fc.max_thrust_n)
    assert all(nan_mask(sp.rate_frd_rad_s)) and all(nan_mask(sp.pos_ned_m))
    att_target(vehicle.gcs, 0, q=(c, s, 0.0, 0.0), rates=(1.0, 2.0, 3.0), thrust=0.25)
    sp = latest(vehicle, 1)
    assert list(sp.rate_frd_rad_s) == [1.0, 2.0, 3.0]


def test_attitude_target_body_rates(vehicle):
    """Attitude ignored (bit 7, MAVSDK set_attitude_rate's mask 128): a body-rate setpoint."""
    att_target(vehicle.gcs, 128, q=(1.0, 0.0, 0.0, 0.0), rates=(0.5, -0.25, 1.0), thrust=0.4)
    sp = latest(vehicle, 0)
    assert sp.is_rate and all(nan_mask(sp.q_att))
    assert list(sp.rate_frd_rad_s) == [0.5, -0.25, 1.0]
    assert sp.thrust_n == pytest.approx(0.4 * vehicle.fc.max_thrust_n)
    sp.validate()  # the flight controller's rules take it (a partial set: test_rate_mode.py)


@pytest.mark.parametrize("kwargs, why", [
    (dict(thrust=1.5), "thrust"),
    (dict(thrust=-0.1), "thrust"),
    (dict(thrust=NAN), "thrust"),
    (dict(q=(NAN, 0, 0, 0)), "q"),
    (dict(q=(0.0, 0.0, 0.0, 0.0)), "unit"),
    (dict(mask=7 | 32), "thrust_body"),
    (dict(mask=3, rates=(0.0, 0.0, math.inf)), "body_yaw_rate"),
])
def test_bad_attitude_target_refused(vehicle, kwargs, why):
    att_target(vehicle.gcs, kwargs.pop("mask", 7), **kwargs)
    assert why in vehicle.gcs.recv_match("STATUSTEXT").text
    assert vehicle.fc.setpoints == []


def test_other_target_ignored(vehicle):
    g = vehicle.gcs
    g.send(g.mav.set_position_target_local_ned_encode(0, 2, 1, 1, POSITION_YAW, 1, 2, 3, 0, 0,
                                                      0, 0, 0, 0, 0, 0))
    assert g.recv_match("STATUSTEXT", timeout=0.3) is None
    assert vehicle.fc.calls == []
