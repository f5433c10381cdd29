"""Identity and telemetry: every message, its scaling, its rate in simulated time."""

from __future__ import annotations

import math
import time
from collections import defaultdict

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.dialect import Px4
from fc.mavlink.streams import PHASE_GRID_US, STREAMS, StreamScheduler, timing_name

from .conftest import close_vehicle, make_vehicle

M = mavlink


def test_heartbeat_px4_identity_without_waiting_for_traffic(vehicle):
    """The vehicle sends to its output before anyone talks to it: PX4 quad, compid 1."""
    hb = vehicle.gcs.recv_match("HEARTBEAT", timeout=2.5)
    assert hb is not None
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
    assert hb.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER (HOLD)
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2


def test_heartbeat_armed_bit_and_mode(vehicle):
    v = vehicle
    v.loop.call(lambda: setattr(v.fc, "armed", True))
    v.loop.call(lambda: setattr(v.fc, "px4_mode", (6, 0)))
    hb = v.gcs.recv_match("HEARTBEAT", lambda m: m.base_mode & 128, timeout=2.5)
    assert hb.base_mode == M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == 6 << 16  # OFFBOARD
    assert hb.system_status == M.MAV_STATE_ACTIVE


@pytest.mark.parametrize("how", ["request_message", "capabilities"])
def test_autopilot_version(vehicle, how):
    g = vehicle.gcs
    if how == "request_message":
        g.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148, *[math.nan] * 6)
        command = M.MAV_CMD_REQUEST_MESSAGE
    else:
        g.command_long(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, *[math.nan] * 6)
        command = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    assert g.ack(command).result == M.MAV_RESULT_ACCEPTED
    av = g.recv_match("AUTOPILOT_VERSION")
    assert av is not None and av.capabilities == Px4.capabilities
    for cap in ("MISSION_INT", "MAVLINK2", "COMMAND_INT", "PARAM_ENCODE_BYTEWISE",
                "SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET", "MISSION_FENCE",
                "MISSION_RALLY"):
        assert av.capabilities & getattr(M, "MAV_PROTOCOL_CAPABILITY_" + cap), cap
    assert av.flight_sw_version == Px4.flight_sw_version
    major, minor, patch = av.flight_sw_version >> 24, (av.flight_sw_version >> 16) & 0xFF, \
        (av.flight_sw_version >> 8) & 0xFF
    assert (major, minor, patch) >= (1, 4, 1)  # QGC nags below
    assert av.uid != 0


def _set_state(fc):
    fc.pos_ned_m = np.array([10.0, -5.0, -20.0])
    fc.vel_ned_m_s = np.array([1.0, 2.0, -0.5])
    fc.quat = np.array([math.cos(0.25), 0.0, 0.0, math.sin(0.25)])  # yaw 0.5 rad
    fc.rate_frd_rad_s = np.array([0.1, -0.2, 0.3])
    fc.rotor_cmd_rad_s = np.array([250.0, 500.0, 750.0, 1000.0])  # outputs .25 .5 .75 1
    fc.armed = False  # keep the toy dynamics still (tick() sets rotors from armed)
    fc.battery = (15.6, 12.3, 0.42)
    fc.landed_state = 2
    fc.load_percent = 37.5


def test_every_stream_present_with_mavlink_scaling(vehicle):
    v = vehicle
    v.loop.call(lambda: _set_state(v.fc))
    v.fc.tick = lambda dt_us=1000: setattr(v.fc, "time_us", v.fc.time_us + dt_us)  # frozen
    v.gcs.drain()
    msgs = {}
    for m in v.gcs.collect(2.2):
        msgs[m.get_type()] = m
    for spec in STREAMS:
        if spec.rate_hz > 0:
            assert spec.name in msgs, spec.name
    lat, lon, alt = v.fc.geo.to_geodetic(v.fc.pos_ned_m)
    att = msgs["ATTITUDE"]
    assert (att.roll, att.pitch) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert att.yaw == pytest.approx(0.5, abs=1e-6)
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.1, -0.2, 0.3))
    q = msgs["ATTITUDE_QUATERNION"]
    assert (q.q1, q.q2, q.q3, q.q4) == pytest.approx(tuple(v.fc.quat), abs=1e-7)
    lp = msgs["LOCAL_POSITION_NED"]
    assert (lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz) == pytest.approx((10, -5, -20, 1, 2, -0.5))
    gp = msgs["GLOBAL_POSITION_INT"]
    assert (gp.lat, gp.lon) == (round(lat * 1e7), round(lon * 1e7))
    assert gp.alt == 508_000 and gp.relative_alt == 20_000  # mm AMSL, mm above home
    assert (gp.vx, gp.vy, gp.vz) == (100, 200, -50)  # cm/s
    assert gp.hdg == round(math.degrees(0.5) * 100)  # cdeg
    gps = msgs["GPS_RAW_INT"]
    assert gps.fix_type == M.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible >= 6
    assert (gps.lat, gps.lon, gps.alt) == (gp.lat, gp.lon, gp.alt)
    assert gps.vel == round(math.hypot(1, 2) * 100)
    assert gps.cog == round(math.degrees(math.atan2(2, 1)) * 100)
    home = msgs["HOME_POSITION"]
    assert (home.latitude, home.longitude, home.altitude) == (473_977_420, 85_455_940, 488_000)
    assert list(home.q) == [1, 0, 0, 0]
    ss = msgs["SYS_STATUS"]
    for bit in (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                M.MAV_SYS_STATUS_SENSOR_3D_MAG, M.MAV_SYS_STATUS_SENSOR_GPS,
                M.MAV_SYS_STATUS_PREARM_CHECK, M.MAV_SYS_STATUS_GEOFENCE):
        assert ss.onboard_control_sensors_present & bit
        assert ss.onboard_control_sensors_enabled & bit
        assert ss.onboard_control_sensors_health & bit
    assert (ss.voltage_battery, ss.current_battery, ss.battery_remaining) == (15600, 1230, 42)
    assert ss.load == 375  # d%
    assert msgs["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR
    bat = msgs["BATTERY_STATUS"]
    assert bat.voltages[0] == 15600 and bat.voltages[1] == 0xFFFF
    assert (bat.current_battery, bat.battery_remaining) == (1230, 42)
    hud = msgs["VFR_HUD"]
    assert hud.groundspeed == pytest.approx(math.hypot(1, 2))
    assert hud.heading == 28 and hud.alt == pytest.approx(508.0) and hud.climb == 0.5
    assert hud.throttle == round(62.5)
    servo = msgs["SERVO_OUTPUT_RAW"]
    assert (servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw) == \
        (1250, 1500, 1750, 2000)
    act = msgs["ACTUATOR_OUTPUT_STATUS"]
    assert act.active == 0b1111 and act.actuator[:5] == pytest.approx([.25, .5, .75, 1, 0])
    mc = msgs["MISSION_CURRENT"]
    assert mc.total == 0xFFFF and mc.mission_state == 1  # no mission


def test_timestamps_are_vehicle_time(vehicle):
    v = vehicle
    att = v.gcs.recv_match("ATTITUDE")
    gps = v.gcs.recv_match("GPS_RAW_INT")
    now_us = v.fc.time_us
    assert 0 < att.time_boot_ms <= now_us // 1000
    assert 0 < gps.time_usec <= now_us and gps.time_usec % 1000 == 0


def test_prearm_bit_follows_prearm_ok(vehicle):
    v = vehicle
    v.loop.call(lambda: setattr(v.fc, "prearm", (False, "battery low")))
    ss = v.gcs.recv_match("SYS_STATUS", lambda m: not m.onboard_control_sensors_health
                          & M.MAV_SYS_STATUS_PREARM_CHECK, timeout=2)
    assert ss is not None
    assert ss.onboard_control_sensors_present & M.MAV_SYS_STATUS_PREARM_CHECK


def _sim_rates(msgs) -> tuple[dict[str, int], float]:
    """Messages per type and the simulated time they span (from ATTITUDE stamps)."""
    counts: dict[str, int] = defaultdict(int)
    stamps = [m.time_boot_ms for m in msgs if m.get_type() == "ATTITUDE"]
    for m in msgs:
        counts[m.get_type()] += 1
    return counts, (stamps[-1] - stamps[0]) / 1000.0


def test_default_rates_in_simulated_time():
    v = make_vehicle(speed=4.0)  # 4x real time: rates are in simulated time anyway
    try:
        v.gcs.recv_match("ATTITUDE")
        msgs = v.gcs.collect(1.0)
        counts, span_s = _sim_rates(msgs)
        assert span_s > 3.0
        for spec in STREAMS:
            expected = spec.rate_hz * span_s
            assert abs(counts.get(spec.name, 0) - expected) <= 1.5 + 0.01 * expected, \
                (spec.name, counts.get(spec.name), expected)
        assert abs(counts["HEARTBEAT"] - span_s) <= 1.5  # 1 Hz, in simulated time too
    finally:
        close_vehicle(v)


def _deltas_ms(msgs) -> list[int]:
    t = [m.time_boot_ms for m in msgs]
    return [b - a for a, b in zip(t, t[1:], strict=False)]


def _set_interval(g, msg_id: int, interval_us: float) -> int:
    g.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us, *[math.nan] * 5)
    ack = g.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL)
    return ack.result


def test_500_hz_is_exactly_2_ms(vehicle):
    g = vehicle.gcs
    assert _set_interval(g, M.MAVLINK_MSG_ID_ATTITUDE, 2000) == M.MAV_RESULT_ACCEPTED
    mi = g.recv_match("MESSAGE_INTERVAL")
    assert (mi.message_id, mi.interval_us) == (M.MAVLINK_MSG_ID_ATTITUDE, 2000)
    g.recv_match("ATTITUDE")
    deltas = _deltas_ms(g.collect(0.6, "ATTITUDE"))
    assert len(deltas) > 200
    assert set(deltas) == {2}


def test_400_hz_on_a_1_khz_tick_is_exact_on_average(vehicle):
    """2500 us cannot be hit on whole 1 ms ticks: gaps alternate 3, 2 ms (deadline
    accumulation), 400 messages per simulated second, never a drift."""
    g = vehicle.gcs
    assert _set_interval(g, M.MAVLINK_MSG_ID_ATTITUDE, 2500) == M.MAV_RESULT_ACCEPTED
    g.recv_match("ATTITUDE")
    deltas = _deltas_ms(g.collect(1.3, "ATTITUDE"))
    assert len(deltas) >= 400
    assert set(deltas) <= {2, 3}
    assert sum(deltas[:400]) == 1000  # 400 intervals = exactly 1 s of simulated time


def test_interval_off_default_clamp_and_absurd(vehicle):
    g = vehicle.gcs
    gp = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert _set_interval(g, gp, -1) == M.MAV_RESULT_ACCEPTED  # off
    g.drain()
    assert g.collect(0.4, "GLOBAL_POSITION_INT") == []
    assert _set_interval(g, gp, 0) == M.MAV_RESULT_ACCEPTED  # default again: 10 Hz
    assert len(g.collect(0.5, "GLOBAL_POSITION_INT")) >= 3
    # faster than one message per attitude tick (FC_ATT_RATE 500 Hz): clamped to 2000 us
    assert _set_interval(g, gp, 100) == M.MAV_RESULT_ACCEPTED
    assert g.recv_match("MESSAGE_INTERVAL").interval_us == 2000
    for bad in (math.nan, math.inf, -5.0, 1e12):
        assert _set_interval(g, gp, bad) == M.MAV_RESULT_DENIED, bad
    assert _set_interval(g, math.nan, 1000) == M.MAV_RESULT_DENIED
    assert _set_interval(g, 0, 500_000) == M.MAV_RESULT_DENIED  # HEARTBEAT stays 1 Hz
    assert _set_interval(g, M.MAVLINK_MSG_ID_RC_CHANNELS, 100_000) == M.MAV_RESULT_UNSUPPORTED


def test_get_message_interval(vehicle):
    g = vehicle.gcs
    for msg_id, expected in ((M.MAVLINK_MSG_ID_ATTITUDE, 20_000), (0, 1_000_000),
                             (M.MAVLINK_MSG_ID_HIGHRES_IMU, -1),  # off until requested
                             (M.MAVLINK_MSG_ID_RC_CHANNELS, 0)):  # not available
        g.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, msg_id, *[math.nan] * 6)
        assert g.ack(M.MAV_CMD_GET_MESSAGE_INTERVAL).result == M.MAV_RESULT_ACCEPTED
        mi = g.recv_match("MESSAGE_INTERVAL", lambda m, i=msg_id: m.message_id == i)
        assert mi.interval_us == expected, msg_id


@pytest.mark.parametrize("spec", STREAMS, ids=lambda s: s.name)
def test_request_message_any_stream(vehicle, spec):
    g = vehicle.gcs
    g.command_long(M.MAV_CMD_REQUEST_MESSAGE, spec.msg_id, *[math.nan] * 6)
    assert g.ack(M.MAV_CMD_REQUEST_MESSAGE).result == M.MAV_RESULT_ACCEPTED
    assert g.recv_match(spec.name, timeout=1.0) is not None


def test_request_message_unsupported_fast(vehicle):
    g = vehicle.gcs
    for msg_id in (397, 395, 435, 300, 12345):  # COMPONENT_METADATA/INFORMATION ...
        g.command_long(M.MAV_CMD_REQUEST_MESSAGE, msg_id, 1, *[math.nan] * 5)
        ack = g.ack(M.MAV_CMD_REQUEST_MESSAGE, timeout=0.5)
        assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED


def test_highres_imu_on_request(vehicle):
    g = vehicle.gcs
    assert _set_interval(g, M.MAVLINK_MSG_ID_HIGHRES_IMU, 20_000) == M.MAV_RESULT_ACCEPTED
    imu = g.recv_match("HIGHRES_IMU")
    assert imu.zacc == pytest.approx(-9.81)


def test_events_statustext_reached_and_mission_current(vehicle):
    v = vehicle
    long_text = "x" * 120
    v.loop.call(lambda: v.fc.events.extend([("statustext", 4, "Battery low"),
                                            ("statustext", 6, long_text),
                                            ("mission_item_reached", 3)]))
    st = v.gcs.recv_match("STATUSTEXT", lambda m: m.text == "Battery low")
    assert st.severity == 4
    chunks = [v.gcs.recv_match("STATUSTEXT", lambda m: m.id != 0) for _ in range(3)]
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]
    assert "".join(c.text for c in chunks) == long_text
    assert v.gcs.recv_match("MISSION_ITEM_REACHED").seq == 3


def test_timing_report_named_values(vehicle):
    g = vehicle.gcs
    names = {m.name: m.value for m in g.collect(1.2, "NAMED_VALUE_FLOAT")}  # FC_TIMING_RPT 1 s
    assert names == {"T_LOAD": 12.5, "T_ATT_P99": 41.0, "T_SLIPS": 0.0, "T_OVERRUNS": 2.0}
    assert timing_name("late_max_us") == "T_LATE_MAX"
    assert all(len(timing_name(k)) <= 10 for k in ("tick_p99_us", "overruns", "load_pct"))


def test_next_due_is_the_earliest_deadline_even_beyond_a_second():
    """next_due_us (what lets idle ticks return at once) is the earliest stream deadline,
    also when that is more than a second away; with every stream off, a second from now."""
    s = StreamScheduler()
    s.interval_us[:] = [0] * len(s.interval_us)
    s.interval_us[0] = 2_500_000
    assert s.due(0) == [] and s.next_due_us == 0  # the first tick starts the stream
    assert [spec.name for spec in s.due(0)] == [STREAMS[0].name]
    assert s.next_due_us == 2_500_000
    assert s.due(1_000_000) == [] and s.next_due_us == 2_500_000
    s.interval_us[0] = 0
    s.next_due_us = -1
    assert s.due(3_000_000) == [] and s.next_due_us == 4_000_000


def _wind_cov(sim):
    """The WIND_COV a simulated vehicle sends now, decoded by pymavlink's own parser."""
    from fc.mavlink.codec import frame
    from fc.mavlink.streams import P, Telemetry

    spec = P["WIND_COV"]
    msg = mavlink.MAVLink(None).parse_char(
        frame(spec.msg_id, spec.crc_extra, Telemetry(sim.fc).wind_cov(), 0, 1, 1))
    assert msg.get_type() == "WIND_COV"
    return msg


def test_wind_cov_reports_the_true_wind_of_the_simulation():
    """WIND_COV from a simulated vehicle in a 6 m/s wind from the west (SIM_WIND_DIR 270,
    no profile): north 0, east +6 (the air moves east), variance 0 (the truth estimator);
    decoded by pymavlink's own parser."""
    from fc.runner import Simulation

    sim = Simulation("x500", initial_state=None, disturbances={
        "params": {"SIM_WIND_SPD": 6.0, "SIM_WIND_DIR": 270.0, "SIM_WIND_T": 1}})
    sim.state[2] = -20.0
    sim.run(0.05)
    msg = _wind_cov(sim)
    assert (msg.wind_x, msg.wind_y, msg.wind_z) == pytest.approx((0.0, 6.0, 0.0), abs=1e-5)
    assert (msg.var_horiz, msg.var_vert) == (0.0, 0.0)
    assert msg.wind_alt == pytest.approx(488.0 + 20.0, abs=0.05)  # falls 12 mm in 0.05 s
    assert msg.time_usec == sim.fc.time_us


def test_wind_cov_with_the_ekf_reports_its_drag_estimate_over_udp():
    """FC_EST_TYPE 1: on the ground zero wind of unknown (NaN) variance (the drag model
    holds in the air only); hovering at 10 m in 6 m/s from the west, WIND_COV read by
    pymavlink over UDP on 127.0.0.1 (MAV_CMD_REQUEST_MESSAGE) carries the drag estimate
    (fc/estimator/wind.py) as PX4 sends it: north/east within 0.1 m/s of (0, 6) (an
    accelerometer without bias, tests/fc/test_wind_estimate.py CLEAN), wind_z 0,
    var_horiz = var_north + var_east of the filter, var_vert 0."""
    from pymavlink.dialects.v20 import common as M

    from fc.mavlink import MavlinkEndpoint
    from tests.fc.test_ekf_flight import ekf_sim, fly_up
    from tests.fc.test_wind_estimate import CLEAN
    from tests.mavlink.gcs import Gcs

    sim = ekf_sim(SIM_WIND_SPD=6.0, SIM_WIND_DIR=270.0, SIM_WIND_T=1, **CLEAN)
    sim.run(0.5)
    msg = _wind_cov(sim)
    assert (msg.wind_x, msg.wind_y, msg.wind_z) == (0.0, 0.0, 0.0)
    assert math.isnan(msg.var_horiz) and math.isnan(msg.var_vert)
    fly_up(sim, 10.0)
    sim.run(10.0)
    gcs = Gcs(255, 190)
    ep = MavlinkEndpoint(sim.fc, outputs=[("127.0.0.1", gcs.port)], bind_ports=[0])
    sim.attach_link(ep)
    gcs.vehicle = ep.local_addresses[0]
    try:
        gcs.command_long(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_WIND_COV, 0, 0, 0, 0, 0,
                         0)
        msg = None
        for _ in range(50):
            time.sleep(0.002)
            sim.run(0.002)
            msg = gcs.recv_match("WIND_COV", timeout=0.01)
            if msg is not None:
                break
        assert msg is not None
        w = sim.fc.estimator.wind
        assert (msg.wind_x, msg.wind_y) == pytest.approx((0.0, 6.0), abs=0.1)
        assert (msg.wind_x, msg.wind_y) == pytest.approx(tuple(w.x[0:2]), abs=1e-3)
        assert msg.wind_z == 0.0 and msg.var_vert == 0.0
        assert msg.var_horiz == pytest.approx(w.P[0, 0] + w.P[1, 1], rel=1e-3)
        assert 0.0 < msg.var_horiz < 2.0
        assert msg.wind_alt == pytest.approx(488.0 + 10.0, abs=0.5)
    finally:
        ep.close()
        gcs.close()


@pytest.mark.parametrize("zeros", [False, True])
def test_the_fast_stream_payloads_are_pymavlinks_encoding(zeros):
    """ATTITUDE, ATTITUDE_QUATERNION and LOCAL_POSITION_NED are packed without
    Packer.payload (their 50 Hz cost): each payload is pymavlink's own v2 encoding of
    the same values (its frame's payload: trailing zero bytes trimmed), over random states
    and a state of zeros (the trim at its longest)."""
    from fc.mavlink.streams import Telemetry

    from .fake_fc import FakeFC

    fc = FakeFC()
    tel = Telemetry(fc)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rng = np.random.default_rng(7)
    for k in range(50):
        fc.time_us = int(rng.integers(0, 2**40))
        q = rng.normal(size=4)
        fc.quat = np.array([1.0, 0.0, 0.0, 0.0]) if zeros else q / np.linalg.norm(q)
        fc.rate_frd_rad_s = np.zeros(3) if zeros else rng.normal(size=3)
        fc.pos_ned_m = np.zeros(3) if zeros else rng.normal(size=3) * 100.0
        fc.vel_ned_m_s = np.zeros(3) if zeros and k % 2 else rng.normal(size=3)
        ms = (fc.time_us // 1000) & 0xFFFFFFFF
        w, x, y, z = fc.quat.tolist()
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        rates = fc.rate_frd_rad_s.tolist()
        expected = {
            "attitude": M.MAVLink_attitude_message(ms, roll, pitch, yaw, *rates),
            "attitude_quaternion": M.MAVLink_attitude_quaternion_message(
                ms, w, x, y, z, *rates, [0.0] * 4),
            "local_position_ned": M.MAVLink_local_position_ned_message(
                ms, *fc.pos_ned_m.tolist(), *fc.vel_ned_m_s.tolist()),
        }
        for name, msg in expected.items():
            wire = msg.pack(mav)
            assert getattr(tel, name)() == wire[10:-2], (name, k)


def _due_by_the_table(intervals, nxt, now_us):
    """StreamScheduler.due's rule, stream by stream over the whole table (the reference
    for its heap): the due indices; ``nxt`` advanced in place; the next due time."""
    out, soonest = [], math.inf
    for i, interval in enumerate(intervals):
        if interval <= 0:
            continue
        t = nxt[i]
        if t is None:
            nxt[i] = t = now_us
        elif now_us >= t:
            out.append(i)
            t += interval
            if t <= now_us:
                t = now_us + interval
            nxt[i] = t
        soonest = min(soonest, t)
    return out, (soonest if soonest != math.inf else now_us + 1_000_000)


def test_the_due_heap_sends_what_the_stream_table_rule_sends():
    """StreamScheduler.due keeps a heap of groups of streams (same interval and deadline);
    over random intervals (shared, coprime, off), stalls of several intervals, changes by
    set_interval and by editing interval_us in place, it sends exactly the streams, in
    table order, at exactly the ticks the rule applied to every stream of the table does,
    and reports the same next due time."""
    rng = np.random.default_rng(3)
    s = StreamScheduler(1000)
    ref_next: list = [None] * len(STREAMS)
    ref_due_us = -1
    now = 0
    for step in range(20_000):
        now += int(rng.choice([1000, 1000, 1000, 2000, 37_000]))  # ticks, some stalls
        if step % 997 == 0:  # SET_MESSAGE_INTERVAL
            k = int(rng.integers(len(STREAMS)))
            v = s.set_interval(STREAMS[k].msg_id, int(rng.choice([-1, 0, 2500, 7000, 20_000])),
                               now)
            grid = min(v, PHASE_GRID_US) if v > 0 else 1  # (its first on the stream grid)
            ref_next[k] = -(-now // grid) * grid
            ref_due_us = -1
            assert v == s.interval_us[k]
        if step % 1511 == 0:  # the table edited in place (tests and tools do)
            k = int(rng.integers(len(STREAMS)))
            s.interval_us[k] = int(rng.choice([0, 3000, 20_000, 33_333]))
            s.next_due_us = ref_due_us = -1
        got = [spec.name for spec in s.due(now)]
        if now < ref_due_us:
            want = []
        else:
            idx, ref_due_us = _due_by_the_table(s.interval_us, ref_next, now)
            want = [STREAMS[i].name for i in idx]
        assert got == want, (step, now)
        assert s.next_due_us == ref_due_us, (step, now)


def test_a_re_rated_stream_starts_on_the_20_ms_grid_and_shares_the_other_streams_ticks():
    """SET_MESSAGE_INTERVAL at an arbitrary tick: ATTITUDE_QUATERNION set to 50 Hz (its
    default) at 6.013 s goes out from 6.020 s on, at ATTITUDE's ticks (the default
    streams' grid); a 400 Hz one starts on its own 2.5 ms grid; off is off."""
    s = StreamScheduler(1000)
    att, attq = M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    sent = {att: [], attq: []}
    for now in range(0, 8_000_001, 1000):
        if now == 6_013_000:
            assert s.set_interval(attq, 20_000, now) == 20_000
        for spec in s.due(now):
            if spec.msg_id in sent:
                sent[spec.msg_id].append(now)
    after = [t for t in sent[attq] if t > 6_013_000]
    assert after[0] == 6_020_000 and after == [t for t in sent[att] if t >= 6_020_000]
    assert len(after) == 100
    s2 = StreamScheduler(1000)
    assert s2.set_interval(att, 2500, 1_234_000) == 2500
    times = [now for now in range(1_234_000, 1_300_000, 500) if any(
        spec.msg_id == att for spec in s2.due(now))]
    assert times[:3] == [1_235_000, 1_237_500, 1_240_000]
    assert s2.set_interval(att, -1, 1_300_000) == 0
    assert not [spec for now in range(1_300_000, 1_400_000, 1000) for spec in s2.due(now)
                if spec.msg_id == att]
