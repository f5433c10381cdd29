"""Commands: one COMMAND_ACK each, addressed to the sender, parameters checked before use."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.modes import FORCE_ARM_MAGIC

from .gcs import Gcs

M = mavlink
NAN = math.nan
N6 = [NAN] * 6


def test_ack_addressed_to_sender_and_command_echoed(vehicle):
    g = vehicle.gcs  # 255/190
    g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, *N6)
    ack = g.ack(M.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    assert vehicle.fc.calls[-1] == ("arm", True, False)  # NaN p2 is not "force"


def test_second_client_gets_its_own_ack(vehicle):
    """A MAVSDK-like client (245/190) talking to the bound port gets ACKs for itself."""
    mavsdk = Gcs(245, 190, vehicle=vehicle.ep.local_addresses[0])
    try:
        mavsdk.command_long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, *[NAN] * 7)
        ack = mavsdk.ack(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        assert (ack.target_system, ack.target_component) == (245, 190)
        assert ack.result == M.MAV_RESULT_DENIED  # disarmed: the fake refuses RTL
        # the reply was unicast: the other ground station did not get this ACK
        assert vehicle.gcs.recv_match("COMMAND_ACK", timeout=0.3) is None
        # and the new client now gets telemetry too
        assert mavsdk.recv_match("ATTITUDE", timeout=1) is not None
    finally:
        mavsdk.close()


@pytest.mark.parametrize("p1", [NAN, 2.0, -1.0, 0.5, math.inf])
def test_arm_param1_must_be_0_or_1(vehicle, p1):
    g = vehicle.gcs
    g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, p1, *N6)
    assert g.ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_DENIED
    st = g.recv_match("STATUSTEXT")
    assert st.severity == M.MAV_SEVERITY_WARNING and "param1" in st.text
    assert vehicle.fc.calls == []


@pytest.mark.parametrize("magic", FORCE_ARM_MAGIC)
def test_force_arm(vehicle, magic):
    v = vehicle
    v.loop.call(lambda: setattr(v.fc, "prearm", (False, "sensors")))
    v.gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN, *[NAN] * 5)
    assert v.gcs.ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_DENIED
    st = v.gcs.recv_match("STATUSTEXT")
    assert st.text == "Arming denied: sensors"  # the FC's reason, verbatim
    v.gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, magic, *[NAN] * 5)
    assert v.gcs.ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    assert v.fc.calls[-1] == ("arm", True, True)
    assert v.gcs.recv_match("HEARTBEAT", lambda m: m.base_mode & 128, timeout=2.5)


def test_takeoff_nan_amsl_relative_and_bad(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    g.command_long(M.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7)  # MAVSDK: MIS_TAKEOFF_ALT
    assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    assert math.isnan(fc.calls[-1][1])
    g.command_long(M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, 498.0)  # QGC: AMSL
    assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("takeoff", 498.0)
    g.command_int(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, NAN, NAN, NAN,
                  NAN, 0, 0, 7.0)
    assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("takeoff", 495.0)  # 7 m above home at 488 m
    n = len(fc.calls)
    for alt in (math.inf, -math.inf, 1e9):
        g.command_long(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, alt)
        assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_DENIED, alt
    g.command_int(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_LOCAL_NED, z=5.0)
    assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_DENIED
    assert len(fc.calls) == n  # none of those reached the vehicle
    g.command_long(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, 488.1)  # 0.1 m: FC says no
    assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_DENIED
    assert "Takeoff denied" in g.recv_match("STATUSTEXT").text


def test_land_rtl(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    vehicle.loop.call(lambda: setattr(fc, "armed", True))
    g.command_long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, *[NAN] * 7)
    assert g.ack(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_ACCEPTED
    assert g.recv_match("HEARTBEAT", lambda m: m.custom_mode == (4 << 16) | (5 << 24),
                        timeout=2.5)
    g.command_long(M.MAV_CMD_NAV_LAND, *[NAN] * 7)
    assert g.ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("land",)


def test_do_set_mode(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    g.command_long(M.MAV_CMD_DO_SET_MODE, 1, 4, 6, *[NAN] * 4)  # MAVSDK: AUTO.LAND
    assert g.ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("set_mode", 4, 6)
    g.command_long(M.MAV_CMD_DO_SET_MODE, 81, 2, 0)  # pymavlink set_mode_px4, manual modes
    assert g.ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("set_mode", 2, 0)
    g.command_long(M.MAV_CMD_DO_SET_MODE, 129, 3, NAN)  # sub NaN -> 0
    assert g.ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("set_mode", 3, 0)
    n = len(fc.calls)
    for p1, p2, p3 in ((0, 4, 3), (NAN, 4, 3), (1, NAN, 3), (1, 4.5, 3), (1, 4, math.inf),
                       (1, 300, 0)):
        g.command_long(M.MAV_CMD_DO_SET_MODE, p1, p2, p3, *[NAN] * 4)
        assert g.ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_DENIED, (p1, p2, p3)
    assert len(fc.calls) == n
    g.command_long(M.MAV_CMD_DO_SET_MODE, 1, 1, 0)  # MANUAL: the FC refuses, says why
    assert g.ack(M.MAV_CMD_DO_SET_MODE).result == M.MAV_RESULT_DENIED
    assert "manual" in g.recv_match("STATUSTEXT", lambda m: "manual" in m.text).text


def test_set_mode_message_qgc(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    g.send(g.mav.set_mode_encode(1, 1, (4 << 16) | (6 << 24)))  # QGC: full custom_mode
    assert g.recv_match("HEARTBEAT", lambda m: m.custom_mode == (4 << 16) | (6 << 24),
                        timeout=2.5)
    assert fc.calls[-1] == ("set_mode", 4, 6)
    assert g.recv_match("COMMAND_ACK", timeout=0.3) is None  # no ACK for SET_MODE
    g.send(g.mav.set_mode_encode(1, 0, 3 << 16))  # no custom-mode flag: refused
    assert "CUSTOM_MODE" in g.recv_match("STATUSTEXT").text
    g.send(g.mav.set_mode_encode(7, 1, 3 << 16))  # another system: ignored
    g.send(g.mav.set_mode_encode(1, 1, 3 << 16))
    assert g.recv_match("HEARTBEAT", lambda m: m.custom_mode == 3 << 16, timeout=2.5)
    assert [c for c in fc.calls if c[0] == "set_mode"][-2:] == [("set_mode", 4, 6),
                                                                 ("set_mode", 3, 0)]


def test_mission_start(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    g.command_long(M.MAV_CMD_MISSION_START, NAN, NAN)
    assert g.ack(M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_DENIED  # no mission
    assert fc.calls[-1] == ("mission_start", None)
    g.command_long(M.MAV_CMD_MISSION_START, 0, 0)  # MAVProxy "long MISSION_START"
    g.ack(M.MAV_CMD_MISSION_START)
    assert fc.calls[-1] == ("mission_start", 0)
    g.command_long(M.MAV_CMD_MISSION_START, 1.5, 0)
    assert g.ack(M.MAV_CMD_MISSION_START).result == M.MAV_RESULT_DENIED
    assert fc.calls[-1] == ("mission_start", 0)


def test_reposition_long_int_and_hold(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    vehicle.loop.call(lambda: setattr(fc, "armed", True))
    g.command_long(M.MAV_CMD_DO_REPOSITION, -1, 1, NAN, NAN, NAN, NAN, NAN)  # QGC pause
    assert g.ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_ACCEPTED
    _, lat, lon, alt, yaw, speed = fc.calls[-1]
    assert all(math.isnan(x) for x in (lat, lon, alt, yaw, speed))
    g.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, 3.0, 1, 0, 90.0,
                  473_987_654, 85_461_234, 510.0)
    assert g.ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_ACCEPTED
    _, lat, lon, alt, yaw, speed = fc.calls[-1]
    assert (lat, lon) == (pytest.approx(47.3987654, abs=1e-9), pytest.approx(8.5461234,
                                                                            abs=1e-9))
    assert (alt, yaw, speed) == (510.0, pytest.approx(math.pi / 2), 3.0)
    g.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1, 1, 0, NAN,
                  473_987_654, 85_461_234, 12.0)
    assert g.ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1][3] == 500.0  # 12 m above home at 488
    n = len(fc.calls)
    for frame, x, y in ((M.MAV_FRAME_GLOBAL_INT, 950_000_000, 0),
                        (M.MAV_FRAME_GLOBAL_INT, 0, 1_900_000_000),
                        (M.MAV_FRAME_LOCAL_NED, 10, 10)):
        g.command_int(M.MAV_CMD_DO_REPOSITION, frame, -1, 1, 0, NAN, x, y, 20.0)
        assert g.ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_DENIED
    g.command_long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.4, NAN, 500.0)  # lat only
    assert g.ack(M.MAV_CMD_DO_REPOSITION).result == M.MAV_RESULT_DENIED
    assert len(fc.calls) == n


def test_change_speed(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    g.command_long(M.MAV_CMD_DO_CHANGE_SPEED, 1, 7.5, -1, *[NAN] * 4)
    assert g.ack(M.MAV_CMD_DO_CHANGE_SPEED).result == M.MAV_RESULT_ACCEPTED
    assert fc.calls[-1] == ("change_speed", 7.5)
    g.command_long(M.MAV_CMD_DO_CHANGE_SPEED, 1, -2, -1)  # back to MPC_XY_CRUISE
    g.ack(M.MAV_CMD_DO_CHANGE_SPEED)
    assert fc.calls[-1] == ("change_speed", 5.0)
    n = len(fc.calls)
    g.command_long(M.MAV_CMD_DO_CHANGE_SPEED, 1, -1, -1)  # no change
    assert g.ack(M.MAV_CMD_DO_CHANGE_SPEED).result == M.MAV_RESULT_ACCEPTED
    for p1, p2 in ((1, NAN), (1, math.inf), (1, -3), (2, 1.0), (9, 1.0)):
        g.command_long(M.MAV_CMD_DO_CHANGE_SPEED, p1, p2, -1)
        assert g.ack(M.MAV_CMD_DO_CHANGE_SPEED).result == M.MAV_RESULT_DENIED
    assert len(fc.calls) == n
    g.command_long(M.MAV_CMD_DO_CHANGE_SPEED, 1, 50.0, -1)  # the FC's limit
    assert g.ack(M.MAV_CMD_DO_CHANGE_SPEED).result == M.MAV_RESULT_DENIED


def test_get_home_position_with_target_component_0(vehicle):
    """MAVProxy asks with target_component 0 every 2 s until it sees HOME_POSITION."""
    g = vehicle.gcs
    g.command_long(M.MAV_CMD_GET_HOME_POSITION, *[0.0] * 7, target_component=0)
    assert g.ack(M.MAV_CMD_GET_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
    assert g.recv_match("HOME_POSITION", timeout=0.5).altitude == 488_000


def test_unknown_command_unsupported_at_once(vehicle):
    g = vehicle.gcs
    for command in (M.MAV_CMD_PREFLIGHT_CALIBRATION, M.MAV_CMD_DO_SET_SERVO, 31337):
        g.command_long(command, *[NAN] * 7)
        ack = g.ack(command, timeout=0.5)
        assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED


def test_other_targets_ignored(vehicle):
    g = vehicle.gcs
    g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, *N6, target_system=2)
    g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, *N6, target_component=154)
    assert g.recv_match("COMMAND_ACK", timeout=0.4) is None
    g.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, *N6, target_system=0, target_component=0)
    assert g.ack(M.MAV_CMD_COMPONENT_ARM_DISARM).result == M.MAV_RESULT_ACCEPTED
    assert vehicle.fc.calls == [("arm", True, False)]


def test_retries_reacked_without_second_execution(vehicle):
    """MAVSDK/QGC retries (confirmation 1, 2): the same ACK, the command runs once."""
    g, fc = vehicle.gcs, vehicle.fc
    for confirmation in (0, 1, 2):
        g.command_long(M.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7, confirmation=confirmation)
        assert g.ack(M.MAV_CMD_NAV_TAKEOFF).result == M.MAV_RESULT_ACCEPTED
    assert [c[0] for c in fc.calls] == ["takeoff"]
    g.command_long(M.MAV_CMD_NAV_TAKEOFF, *[NAN] * 6, 500.0)  # other parameters: new command
    g.ack(M.MAV_CMD_NAV_TAKEOFF)
    assert [c[0] for c in fc.calls] == ["takeoff", "takeoff"]
    # a refused command is not cached: its retry is judged afresh
    g.command_long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, *[NAN] * 7)
    g.command_long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, *[NAN] * 7, confirmation=1)
    assert g.ack(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_DENIED
    assert g.ack(M.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == M.MAV_RESULT_DENIED
    assert [c[0] for c in fc.calls].count("rtl") == 2


def test_a_repeated_command_with_confirmation_0_is_a_new_command(vehicle):
    """OFFBOARD, HOLD, OFFBOARD within a second are three commands, and so is the same
    command sent twice with confirmation 0, or a retry once another command came between."""
    g, fc = vehicle.gcs, vehicle.fc
    for main, sub in ((4, 3), (3, 0), (4, 3)):
        g.command_long(M.MAV_CMD_DO_SET_MODE, 1, main, sub, *[NAN] * 4)
        g.ack(M.MAV_CMD_DO_SET_MODE)
    g.command_long(M.MAV_CMD_DO_SET_MODE, 1, 4, 3, *[NAN] * 4, confirmation=1)  # not the last
    g.ack(M.MAV_CMD_DO_SET_MODE)
    for _ in range(2):
        g.command_long(M.MAV_CMD_NAV_TAKEOFF, *[NAN] * 7)
        g.ack(M.MAV_CMD_NAV_TAKEOFF)
    calls = [c for c in fc.calls if c[0] in ("set_mode", "takeoff")]
    assert [c[0] for c in calls] == ["set_mode"] * 3 + ["takeoff"] * 2


def test_retried_request_message_sends_the_message_again(vehicle):
    g = vehicle.gcs
    for confirmation in (0, 1):
        g.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148, *N6, confirmation=confirmation)
        assert g.ack(M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
        assert g.recv_match("AUTOPILOT_VERSION") is not None


def test_set_mission_current_command(vehicle):
    g, fc = vehicle.gcs, vehicle.fc
    g.command_long(M.MAV_CMD_DO_SET_MISSION_CURRENT, 3, *N6)
    assert g.ack(M.MAV_CMD_DO_SET_MISSION_CURRENT).result == M.MAV_RESULT_DENIED  # empty
    g.command_long(M.MAV_CMD_DO_SET_MISSION_CURRENT, NAN, *N6)
    assert g.ack(M.MAV_CMD_DO_SET_MISSION_CURRENT).result == M.MAV_RESULT_DENIED
    assert fc.calls == [("set_mission_current", 3)]


def test_fuzzed_parameters_always_one_ack(vehicle):
    """Every handled command with NaN/inf/huge/negative parameters: exactly one ACK each,
    nothing raises inside the endpoint (checked by the fixture at teardown)."""
    rnd = random.Random(7)
    values = [NAN, math.inf, -math.inf, 1e38, -1e38, -1.0, 0.0, 1.0, 0.5, 2**31, 21196.0]
    commands = [400, 22, 21, 20, 176, 300, 192, 178, 224, 512, 511, 510, 410, 520]
    g = vehicle.gcs
    vehicle.loop.call(lambda: setattr(vehicle.fc, "armed", True))
    sent = []
    for i in range(60):
        command = commands[i % len(commands)]
        params = [rnd.choice(values) for _ in range(7)]
        if i % 2:
            g.command_long(command, *params)
        else:
            g.command_int(command, rnd.choice([0, 1, 3, 5, 6, 11]), *params[:4],
                          rnd.randint(-2**31, 2**31 - 1), rnd.randint(-2**31, 2**31 - 1),
                          params[6])
        sent.append(command)
        ack = g.ack(command, timeout=1.0)
        assert ack is not None, (command, params)
        assert ack.result in (0, 2, 3, 4), ack
    assert g.recv_match("COMMAND_ACK", timeout=0.3) is None  # no extra ACKs
