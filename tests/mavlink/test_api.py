"""fc.mavlink.api.VehicleApi: both flight controllers implement it, and the endpoint needs
nothing beyond it.

1. The real ``FlightController`` and the tests' ``FakeFC`` are instances of the runtime
   Protocol, and every method has the Protocol's parameters (names, order).
2. An endpoint whose ``fc`` exposes *only* the Protocol's members (any other attribute
   raises) builds every stream and answers every kind of message it handles, with no
   error caught inside it: had a module used anything else, its handler would have failed.
"""

from __future__ import annotations

import inspect
import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink import MavlinkEndpoint
from fc.mavlink.api import MEMBERS, VehicleApi
from fc.mavlink.transport import Destination
from fc.runner import Simulation

from .fake_fc import FakeFC

M = mavlink


def real_fc():
    return Simulation("x500", "quat").fc


def _methods():
    return [name for name in sorted(MEMBERS)
            if inspect.isfunction(inspect.getattr_static(VehicleApi, name, None))]


@pytest.mark.parametrize("make", [FakeFC, real_fc], ids=["FakeFC", "FlightController"])
def test_implements_the_protocol_with_its_signatures(make):
    fc = make()
    assert isinstance(fc, VehicleApi)
    missing = [name for name in MEMBERS if not hasattr(fc, name)]
    assert not missing
    for name in _methods():
        want = list(inspect.signature(getattr(VehicleApi, name)).parameters)[1:]  # no self
        have = list(inspect.signature(getattr(fc, name)).parameters)
        assert have[:len(want)] == want, name
        # anything beyond the Protocol's parameters must be optional
        extra = list(inspect.signature(getattr(fc, name)).parameters.values())[len(want):]
        assert all(p.default is not inspect.Parameter.empty for p in extra), name
    for name in sorted(MEMBERS - set(_methods())):
        getattr(fc, name)  # properties and attributes are readable


def test_protocol_lists_what_a_missing_member_would_break():
    fake = FakeFC()
    del fake.failsafe
    assert not isinstance(fake, VehicleApi)


class OnlyTheApi:
    """The wrapped vehicle with only VehicleApi's members visible."""

    def __init__(self, fc):
        object.__setattr__(self, "_fc", fc)
        object.__setattr__(self, "touched", set())

    def __getattr__(self, name):
        if name not in MEMBERS:
            raise AttributeError(f"the endpoint used fc.{name}, which VehicleApi lacks")
        self.touched.add(name)
        return getattr(self._fc, name)

    def __setattr__(self, name, value):
        raise AttributeError(f"the endpoint set fc.{name}")


def _frames(mav):
    """One of each message the endpoint handles, in an order that exercises each."""
    nan = math.nan
    yield mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    for cmd, params in [
        (M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)),
        (M.MAV_CMD_REQUEST_MESSAGE, (M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)),
        (M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_HIGHRES_IMU, 10000, 0, 0, 0, 0, 0)),
        (M.MAV_CMD_GET_HOME_POSITION, (nan,) * 7),
        (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1, 0, 0, 0, 0, 0, 0)),
        (M.MAV_CMD_NAV_TAKEOFF, (nan,) * 7),
        (M.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, nan, nan, nan, nan, nan)),
        (M.MAV_CMD_DO_SET_MODE, (1, 4, 3, nan, nan, nan, nan)),
        (M.MAV_CMD_DO_CHANGE_SPEED, (1, 3.0, -1, nan, nan, nan, nan)),
        (M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, nan, nan, nan, nan)),
        (M.MAV_CMD_MISSION_START, (0, 0, nan, nan, nan, nan, nan)),
        (M.MAV_CMD_DO_SET_MISSION_CURRENT, (0, nan, nan, nan, nan, nan, nan)),
        (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, (nan,) * 7),
        (M.MAV_CMD_NAV_LAND, (nan,) * 7),
        (M.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196, nan, nan, nan, nan, nan)),
    ]:
        yield mav.command_long_encode(1, 1, cmd, 0, *params)
    yield mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16 | 3 << 24)
    yield mav.param_request_list_encode(1, 1)
    yield mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1)
    yield mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 6.0, M.MAV_PARAM_TYPE_REAL32)
    yield mav.mission_count_encode(1, 1, 2, 0)
    for seq in range(2):
        yield mav.mission_item_int_encode(1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                          M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 2, 0, nan,
                                          473977420 + 1000 * seq, 85455940, 10.0, 0)
    yield mav.mission_request_list_encode(1, 1, 0)
    yield mav.mission_request_int_encode(1, 1, 0, 0)
    yield mav.mission_set_current_encode(1, 1, 1)
    yield mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x9F8,
                                                   0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0)
    yield mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5)
    yield mav.manual_control_encode(1, 500, -250, 750, 0, 1)
    yield mav.ping_encode(0, 1, 0, 0)
    yield mav.timesync_encode(0, 123)
    yield mav.mission_clear_all_encode(1, 1, 0)


def test_the_endpoint_runs_on_nothing_but_the_protocol():
    fake = FakeFC()
    fc = OnlyTheApi(fake)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    with MavlinkEndpoint(fc, outputs=[("127.0.0.1", 40008)]) as ep:
        gcs = Destination(("127.0.0.1", 40007), ep.sockets[0], False, 0.0)
        ep.warm_up()  # every stream's builder and the on-request messages
        for spec in ep.streams.specs:
            ep.streams.set_interval(spec.msg_id, 10_000, 0)
        for msg in _frames(mav):
            assert ep.handle_datagram(bytes(msg.pack(mav)), gcs) == 1, msg.get_type()
            fake.tick(10_000)
            ep.task_telemetry()
        for _ in range(200):  # streams, events, parameter list batches, timing report
            fake.tick(10_000)
            ep.task_receive()
            ep.task_telemetry()
        ep.task_heartbeat()
        assert ep.stats.handler_errors == 0
    # the calls reached the vehicle through the Protocol's methods
    assert {"cmd_arm", "cmd_set_mode", "cmd_takeoff", "set_position_target", "params",
            "mission", "on_gcs_heartbeat", "timing_report", "set_manual_control"} <= fc.touched
