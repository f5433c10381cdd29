"""Hostile values, one of each kind (commands, parameters, setpoints, mission items), each
refused with the protocol's own answer — and the very next valid command answered in the
same tick.

(The fuzz in test_fuzz.py throws millions of combinations at the same path; these are the
cases a person reads: what exactly comes back.)
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from .conftest import Bench, arm_msg

M = mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM
NAN, INF = math.nan, math.inf


def replies(b: Bench, types=None) -> list:
    return b.gcs.collect(0.05, types)


def next_command_answered(b: Bench) -> None:
    b.gcs.drain()
    b.gcs.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, 30)
    b.pump(1)
    acks = [m for m in replies(b, "COMMAND_ACK")]
    assert [(a.command, a.result) for a in acks] == \
        [(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_RESULT_ACCEPTED)]


@pytest.mark.parametrize("p1", [NAN, INF, -INF, 2.0, -1.0, 1e38])
def test_arm_with_bad_param1_is_denied(bench, p1):
    """ArduCopter SITL 4.7 aborts on ARM with param1 = NaN; here: DENIED + the reason."""
    b = bench
    b.gcs.command_long(ARM, p1, *[NAN] * 6)
    b.pump(2)
    msgs = replies(b)
    ack = next(m for m in msgs if m.get_type() == "COMMAND_ACK")
    assert (ack.command, ack.result) == (ARM, M.MAV_RESULT_DENIED)
    assert any(m.get_type() == "STATUSTEXT" and "param1" in m.text for m in msgs)
    assert not b.fc.armed and b.fc.calls == []
    next_command_answered(b)


@pytest.mark.parametrize("cmd,params", [
    (M.MAV_CMD_NAV_TAKEOFF, [NAN] * 6 + [INF]),
    (M.MAV_CMD_DO_SET_MODE, [1, NAN, 3, 0, 0, 0, 0]),
    (M.MAV_CMD_DO_SET_MODE, [INF, 4, 3, 0, 0, 0, 0]),
    (M.MAV_CMD_DO_REPOSITION, [-1, 1, 0, NAN, 91.0, 8.5, 500.0]),
    (M.MAV_CMD_DO_CHANGE_SPEED, [1, INF, -1, 0, 0, 0, 0]),
    (M.MAV_CMD_MISSION_START, [INF, 0, 0, 0, 0, 0, 0]),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, [30, NAN, 0, 0, 0, 0, 0]),
    (M.MAV_CMD_REQUEST_MESSAGE, [NAN, 0, 0, 0, 0, 0, 0]),
    (M.MAV_CMD_DO_SET_MISSION_CURRENT, [1e9, 0, 0, 0, 0, 0, 0]),
])
def test_commands_with_hostile_params_are_denied(bench, cmd, params):
    b = bench
    b.gcs.command_long(cmd, *params)
    b.pump(2)
    acks = [m for m in replies(b, "COMMAND_ACK")]
    assert [(a.command, a.result) for a in acks] == [(cmd, M.MAV_RESULT_DENIED)]
    assert b.fc.calls == []
    next_command_answered(b)


def test_param_set_nan_inf_out_of_range_echoes_the_value_in_force(bench):
    b = bench
    before = b.fc.params.get("MIS_TAKEOFF_ALT")
    for value in (NAN, INF, -INF, 1e30, -5.0):
        b.gcs.send(b.gcs.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", value,
                                              M.MAV_PARAM_TYPE_REAL32))
        b.pump(2)
        msgs = replies(b)
        echo = next(m for m in msgs if m.get_type() == "PARAM_VALUE")
        assert echo.param_id == "MIS_TAKEOFF_ALT" and echo.param_value == pytest.approx(before)
        assert any(m.get_type() == "PARAM_ERROR" for m in msgs)
        assert any(m.get_type() == "STATUSTEXT" and "refused" in m.text for m in msgs)
    assert b.fc.params.get("MIS_TAKEOFF_ALT") == before
    next_command_answered(b)


@pytest.mark.parametrize("field,value,code", [
    ("x", 900_000_001, M.MAV_MISSION_INVALID_PARAM5_X),
    ("z", INF, M.MAV_MISSION_INVALID_PARAM7),
    ("z", NAN, M.MAV_MISSION_INVALID_PARAM7),
    ("param1", INF, M.MAV_MISSION_INVALID_PARAM1),
    ("param2", -3.0, M.MAV_MISSION_INVALID_PARAM2),
    ("frame", 99, M.MAV_MISSION_UNSUPPORTED_FRAME),
    ("command", 31337, M.MAV_MISSION_UNSUPPORTED),
])
def test_bad_mission_item_refused_old_mission_kept(bench, field, value, code):
    b = bench
    g = b.gcs
    fields = dict(seq=0, frame=6, command=16, current=0, autocontinue=1, param1=0.0,
                  param2=2.0, param3=0.0, param4=NAN, x=473977420, y=85455940, z=10.0)

    def item(**over):
        f = dict(fields, **over)
        return g.mav.mission_item_int_encode(1, 1, f["seq"], f["frame"], f["command"],
                                             f["current"], f["autocontinue"], f["param1"],
                                             f["param2"], f["param3"], f["param4"], f["x"],
                                             f["y"], f["z"], 0)

    g.send(g.mav.mission_count_encode(1, 1, 1, 0))
    b.pump(2)
    g.send(item())
    b.pump(2)
    assert [m.type for m in replies(b, "MISSION_ACK")] == [M.MAV_MISSION_ACCEPTED]
    old = b.fc.mission.items
    g.send(g.mav.mission_count_encode(1, 1, 2, 0))
    b.pump(2)
    g.send(item())
    b.pump(2)
    g.send(item(seq=1, **{field: value}))
    b.pump(2)
    msgs = replies(b)
    assert [m.type for m in msgs if m.get_type() == "MISSION_ACK"] == [code]
    assert any(m.get_type() == "STATUSTEXT" and "refused" in m.text for m in msgs)
    assert b.fc.mission.items is old  # not replaced (NaN param4: == would be False)
    next_command_answered(b)


def test_setpoints_with_nan_never_reach_the_vehicle(bench):
    b = bench
    g = b.gcs
    g.send(g.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x9F8, NAN, 0, -5, 0, 0, 0,
                                                      0, 0, 0, 0, 0))
    g.send(g.mav.set_attitude_target_encode(0, 1, 1, 7, [NAN, 0, 0, 0], 0, 0, 0, 0.5))
    g.send(g.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, INF))
    b.pump(3)
    assert b.fc.setpoints == []
    assert any("Offboard refused" in m.text for m in replies(b, "STATUSTEXT"))
    assert b.ep.offboard.refused == 3
    next_command_answered(b)


def test_valid_arm_with_nan_in_unused_params_is_accepted(bench):
    """MAVSDK's form: NaN in every unused slot is not an error."""
    b = bench
    b.gcs.send(arm_msg(b.gcs))
    b.pump(2)
    assert [a.result for a in replies(b, "COMMAND_ACK")] == [M.MAV_RESULT_ACCEPTED]
    assert b.fc.armed
