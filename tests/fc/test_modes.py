"""fc/modes.py's MAVLink and PX4 numbers against pymavlink (an independent source: its
dialect is generated from MAVLink's common.xml, its PX4 table from px4_custom_mode.h)."""

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from fc import modes

ENUMS = [
    (modes.MavCmd, "MAV_CMD_"),
    (modes.MavFrame, "MAV_FRAME_"),
    (modes.MissionState, "MISSION_STATE_"),
    (modes.Result, "MAV_RESULT_"),
    (modes.State, "MAV_STATE_"),
    (modes.Landed, "MAV_LANDED_STATE_"),
    (modes.Severity, "MAV_SEVERITY_"),
]


@pytest.mark.parametrize(("enum", "prefix"), ENUMS, ids=[e.__name__ for e, _ in ENUMS])
def test_mavlink_enums_have_pymavlinks_values(enum, prefix):
    for member in enum:
        assert getattr(mavlink, prefix + member.name) == member.value, member


def test_px4_main_and_auto_sub_modes_have_pymavlinks_values():
    for member in modes.Main:
        assert getattr(mavutil, "PX4_CUSTOM_MAIN_MODE_" + member.name) == member.value
    for member in modes.Auto:
        if member is not modes.Auto.NONE:  # 0: no sub-mode, not in the table
            name = "FOLLOW_TARGET" if member is modes.Auto.FOLLOW else member.name
            assert getattr(mavutil, "PX4_CUSTOM_SUB_MODE_AUTO_" + name) == member.value


#: pymavlink names HOLD by its PX4 sub-mode (LOITER); READY is not in its table
PYMAVLINK_NAME = {"HOLD": "LOITER", "READY": "UNKNOWN"}


def test_custom_mode_round_trips_and_pymavlink_reads_the_same_mode():
    for mode, name in modes.NAMES.items():
        custom = modes.encode_custom_mode(mode)
        assert modes.decode_custom_mode(custom) == mode
        # pymavlink's reading of the same HEARTBEAT.custom_mode (base_mode is not used)
        assert mavutil.interpret_px4_mode(0, custom) == PYMAVLINK_NAME.get(name, name)
