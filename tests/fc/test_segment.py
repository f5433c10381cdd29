"""The compiled segment (fc/segment.py) flies bit for bit the per-tick Python flight.

Each flight is flown twice, once with ``Simulation.compiled_segments`` (the ticks where only
kernels are due in one compiled call) and once forced through the per-tick Python path,
and everything the flight leaves is compared exactly: the flight log (state, setpoints,
commands, saturation), every row's run count and next tick, the final plant state, the
controller output, the battery, the status texts and how the flight ended.
"""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from fc.clock import LockstepClock
from fc.estimator import ALIGN_S
from fc.lab.flight import FlightRecorder, fly_trajectory
from fc.params import ParamStore, build_specs
from fc.runner import Simulation, Touchdown
from fc.scheduler import Scheduler
from fc.tasks import TASKS
from sim.airframe import load_airframe
from sim.sensors import _NOISE_BLOCK, AID_BLOCK, AIDN, MAG_RATE_HZ


def fly_both(controller, trajectory, duration_s, **kw):
    """The flight with and without compiled segments: [(log, sim), (log, sim)]."""
    out = []
    for compiled in (False, True):
        box = {}

        def on_sim(sim, compiled=compiled, box=box):
            sim.compiled_segments = compiled
            box["sim"] = sim

        log = fly_trajectory("x500", controller, trajectory, duration_s, on_sim=on_sim, **kw)
        out.append((log, box["sim"]))
    return out


def assert_same_flight(per_tick, compiled):
    (log_a, sim_a), (log_b, sim_b) = per_tick, compiled
    assert sim_a.scheduler.segment_summary()["calls"] == 0
    assert sim_b.scheduler.segment_summary()["ticks"] > 0  # the segments did fly
    for name in ("t_s", "state", "sp_pos_ned_m", "q_target", "thrust_cmd_n",
                 "torque_cmd_frd_nm", "thrust_act_n", "rotor_cmd_rad_s", "saturated",
                 "singular"):
        a, b = getattr(log_a, name), getattr(log_b, name)
        assert a.shape == b.shape and a.shape[0] > 0, name
        assert np.array_equal(a, b, equal_nan=True), name
    assert [(t.spec.name, t.runs, t.next_tick) for t in sim_a.scheduler.tasks] == \
        [(t.spec.name, t.runs, t.next_tick) for t in sim_b.scheduler.tasks]
    assert sim_a.scheduler.tick == sim_b.scheduler.tick
    assert np.array_equal(sim_a.state, sim_b.state)
    assert np.array_equal(sim_a.fc.est, sim_b.fc.est)
    assert np.array_equal(sim_a.fc.rotor_cmd_rad_s, sim_b.fc.rotor_cmd_rad_s)
    oa, ob = sim_a.fc.output, sim_b.fc.output
    assert (oa.thrust_n, oa.singular) == (ob.thrust_n, ob.singular)
    assert np.array_equal(oa.torque_frd_nm, ob.torque_frd_nm)
    assert np.array_equal(oa.q_target, ob.q_target)
    assert sim_a.fc.saturated == sim_b.fc.saturated
    assert sim_a.fc.time_us == sim_b.fc.time_us
    assert (sim_a.battery.current_a, sim_a.battery.remaining) == \
        (sim_b.battery.current_a, sim_b.battery.remaining)
    meta_a = {k: v for k, v in log_a.meta.items()}
    meta_b = {k: v for k, v in log_b.meta.items()}
    assert meta_a == meta_b  # status texts (with their times), crash, failsafe


@pytest.mark.parametrize("controller", ["quat", "lqr"])
@pytest.mark.parametrize("trajectory,duration_s", [("hover", 1.5), ("circle", 4.0)])
def test_compiled_segments_fly_the_per_tick_flight_bit_for_bit(controller, trajectory,
                                                              duration_s):
    assert_same_flight(*fly_both(controller, trajectory, duration_s))


def test_lqr_singularity_report_comes_from_the_python_tick_it_would_have():
    """Through 90° of pitch the LQR flags its singularity (a STATUSTEXT built in
    Python): the segment ends before the attitude run whose flag changes."""
    per_tick, compiled = fly_both("lqr", "pitch90", 3.0, stop_on_crash=False)
    texts = [text for _, _, text in compiled[0].meta["statustext"]]
    assert any("Euler singularity" in text for text in texts)
    assert_same_flight(per_tick, compiled)


def test_crash_check_and_battery_drain_inside_segments():
    """Motors cut in the air (an event at 3 s): the fall ends at the same tick, the
    crash check (fc.runner.Touchdown) compiled; a fast SIM_BAT_DRAIN drains as per tick."""
    def cut(sim):
        sim.fc._disarm("test: motors cut")

    per_tick, compiled = fly_both("quat", "hover", 5.0, events={3.0: cut},
                                  params={"SIM_BAT_DRAIN": 30.0, "SIM_BAT_MIN_PCT": 0.0})
    assert "hit the ground" in compiled[0].meta["crashed"]
    assert compiled[1].battery.remaining < 1.0
    assert_same_flight(per_tick, compiled)


def test_segments_stop_at_disturbance_updates():
    """Wind with turbulence changes the plant's environment on its own grid: segments end
    before each update and the flight stays the per-tick one."""
    wind = {"params": {"SIM_WIND_SPD": 4.0, "SIM_WIND_TURB": 2.0}}
    assert_same_flight(*fly_both("quat", "hover", 2.0, disturbances=wind))


def test_a_diverged_plant_stops_at_the_same_tick():
    """A non-finite environment from 0.5 s: PlantDiverged from the same step either way."""
    def poison(sim):
        sim.env[0] = math.nan

    per_tick, compiled = fly_both("quat", "hover", 2.0, events={0.5: poison})
    assert "plant diverged at t = 0.500 s" in compiled[0].meta["crashed"]
    assert_same_flight(per_tick, compiled)


def test_free_running_run_without_a_flight_log_counts_every_row_as_per_tick():
    """The emulator's tight loop (Simulation.run with no clock), armed on the ground and
    taking off: run counts, next ticks and the state as per tick."""
    sims = []
    for compiled in (False, True):
        sim = Simulation("x500", controller="lqr")
        sim.compiled_segments = compiled
        sim.run(0.5)
        sim.fc.cmd_arm(True)
        sim.fc.cmd_takeoff(math.nan)
        sim.run(3.0)
        sims.append(sim)
    a, b = sims
    assert b.scheduler.segment_summary()["ticks"] > 0
    assert -a.state[2] > 0.5  # it flew
    assert np.array_equal(a.state, b.state)
    assert [(t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.runs, t.next_tick) for t in b.scheduler.tasks]
    assert a.scheduler.report()["tasks"]["attitude"]["runs"] == 1750


class _OffGridRow:
    """A row's owner with work every 3333 µs of simulated time (off the 1 kHz grid, like
    a 30 Hz stream's), which says until when it has nothing to do (ROW_QUIET)."""

    PERIOD_US = 3333

    def __init__(self, fc):
        self.fc, self.due_us, self.calls_us = fc, self.PERIOD_US, []

    def task_telemetry(self) -> None:
        now = self.fc.time_us
        self.calls_us.append(now)
        if now >= self.due_us:
            self.due_us += self.PERIOD_US

    def telemetry_idle_until_us(self) -> int:
        return self.due_us


def test_a_quiet_row_runs_in_python_only_at_the_first_tick_of_each_due_time():
    """The only row without a compiled form is one run every tick (the telemetry's)
    whose owner says until when it is idle, at times off the tick grid: the segments
    stop exactly at the first tick at or after each (3333 µs -> 4, 7, 10 ms ...), never
    at the tick before it."""
    from fc.runner import _idle  # noqa: PLC0415

    sim = Simulation("x500", controller="quat")
    for name in ("setpoint_source", "position", "navigation", "receive", "telemetry",
                 "heartbeat", "flight_log"):
        sim.scheduler.task(name).fn = _idle
    owner = _OffGridRow(sim.fc)
    assert sim.attach(owner) == ["telemetry"]
    sim.run(1.0)  # ticks 0 .. 999 (0 .. 999 ms)
    due = range(_OffGridRow.PERIOD_US, 999_001, _OffGridRow.PERIOD_US)
    assert owner.calls_us == [-(-t // 1000) * 1000 for t in due]
    # every other tick whole in a segment (a call tick: its rows up to the quiet one)
    assert sim.scheduler.segment_summary()["ticks"] == 1000 - len(owner.calls_us)


def test_touchdown_condition():
    sim = Simulation("x500")
    touchdown = Touchdown(sim, 0.3)
    assert not touchdown() and not touchdown.airborne
    sim.state = sim.state.copy()
    sim.state[2] = -0.31
    assert not touchdown() and touchdown.airborne
    sim.state[2] = 0.0
    assert touchdown()


def _frames(data: bytes):
    """(msgid, payload) of each MAVLink 2 frame in a datagram (unsigned frames)."""
    i = 0
    while i + 12 <= len(data) and data[i] == 0xFD:
        n, incompat = data[i + 1], data[i + 2]
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        yield msgid, data[i + 10 : i + 10 + n]
        i += 12 + n + (13 if incompat & 1 else 0)


def test_lockstep_with_the_mavlink_link_attached_sends_the_per_tick_telemetry(tmp_path):
    """The emulator as ``python -m fc`` builds it (link, ULog recorder), free-running
    lockstep: the state, every row's runs, the telemetry a client receives (message by
    message; the vehicle's state messages byte for byte) and the ULog file (read with
    pyulog: every topic's every value, the segments' flight-log rows included, but the
    loop's measured timing) as per tick."""
    import socket

    from fc.emulator import Emulator

    runs = []
    for compiled in (False, True):
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        client.bind(("127.0.0.1", 0))
        client.setblocking(False)
        emu = Emulator(controller="quat", data_dir=tmp_path / str(compiled),
                       outputs=[client.getsockname()], bind_ports=[0])
        try:
            sim = emu.sim
            sim.compiled_segments = compiled
            clock = LockstepClock(sim.base_rate_hz, None)
            emu.run(clock, 0.5)
            sim.fc.cmd_arm(True)
            sim.fc.cmd_takeoff(math.nan)
            emu.run(clock, 2.5)
            frames, received = [], 0
            while True:
                try:
                    data = client.recv(65536)
                except BlockingIOError:
                    break
                received += len(data)
                frames += _frames(data)
            # nothing dropped: what was sent fits the receive buffer many times over
            assert received < client.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) // 4
            runs.append((sim, frames, emu))
        finally:
            emu.close()
            client.close()
    (a, fa, ea), (b, fb, eb) = runs
    assert b.scheduler.segment_summary()["calls"] > 0
    compiled = {t.spec.name: t.compiled_runs for t in b.scheduler.tasks}
    assert compiled["position"] > 150 and compiled["flight_log"] > 100
    (log_a,), (log_b,) = ea.ulog.paths, eb.ulog.paths
    ua, ub = _ulog_topics(log_a), _ulog_topics(log_b)
    assert ua.keys() == ub.keys() and len(ua["vehicle_local_position"]["timestamp"]) > 200
    for topic, fields in ua.items():
        assert fields.keys() == ub[topic].keys(), topic
        for name, values in fields.items():
            assert np.array_equal(values, ub[topic][name], equal_nan=True), (topic, name)
    # the 10 Hz battery message (the recorder's Python row) on the 100 ms grid, 1 Hz timing
    batt, timing = ua["battery_status"]["timestamp"], ua["loop_timing"]["timestamp"]
    assert len(batt) > 15 and set(np.diff(batt)) == {100_000} and batt[0] % 100_000 == 0
    # (the first with the first row, then on the grid)
    assert len(timing) >= 2 and set(np.diff(timing[1:])) <= {1_000_000}
    assert all(t % 1_000_000 == 0 for t in timing[1:]) and timing[0] == batt[0]
    assert -a.state[2] > 0.5
    assert np.array_equal(a.state, b.state)
    assert [(t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.runs, t.next_tick) for t in b.scheduler.tasks]
    assert [m for m, _ in fa] == [m for m, _ in fb] and len(fa) > 100
    state_msgs = (30, 31, 32, 33)  # ATTITUDE(_QUATERNION), LOCAL_POSITION_NED, GLOBAL_POSITION_INT
    assert [p for m, p in fa if m in state_msgs] == [p for m, p in fb if m in state_msgs]


def _ulog_topics(path) -> dict:
    """A ULog's data by topic and field (pyulog); loop_timing's timestamps only (its
    values are the loop's measured wall times)."""
    from pyulog import ULog

    out = {}
    for d in ULog(str(path)).data_list:
        data = d.data
        out[d.name] = {"timestamp": data["timestamp"]} if d.name == "loop_timing" else data
    return out


def test_a_mission_flown_by_the_navigator_free_running_as_per_tick():
    """Armed in MISSION mode (takeoff, waypoints, the navigator's setpoints at its own
    rate), the emulator's free-running loop, LQR and quaternion: state and run counts."""
    from fc.mission import MissionItem
    from fc.modes import MavCmd, MavFrame

    for controller in ("lqr", "quat"):
        sims = []
        for compiled in (False, True):
            sim = Simulation("x500", controller=controller)
            sim.compiled_segments = compiled
            sim.fc.mission.replace([
                MissionItem(seq=i, frame=MavFrame.LOCAL_NED, command=MavCmd.NAV_WAYPOINT,
                            x=round(n * 1e4), y=round(e * 1e4), z=-3.0)
                for i, (n, e) in enumerate(((0.0, 0.0), (6.0, 0.0), (6.0, 6.0)))])
            assert sim.fc.cmd_arm(True)[0] == 0 and sim.fc.cmd_mission_start()[0] == 0
            sim.run(6.0)
            sims.append(sim)
        a, b = sims
        assert b.scheduler.segment_summary()["ticks"] > 0
        assert a.state[0] > 0.5  # on its way to the second waypoint
        assert np.array_equal(a.state, b.state)
        assert a.fc.mission_seq_reached == b.fc.mission_seq_reached
        assert [(t.runs, t.next_tick) for t in a.scheduler.tasks] == \
            [(t.runs, t.next_tick) for t in b.scheduler.tasks]
        assert list(a.fc.events) == list(b.fc.events)


def test_an_ekf_flight_with_its_fusions_wind_filter_and_a_gps_failure_as_per_tick():
    """FC_EST_TYPE 1: the sensors row's IMU, baro, mag and GPS samples and deliveries, the
    EKF's prediction and fusions (baro height, mag heading, GPS velocity and position)
    and the wind filter run in the segments; the alignment, the first fix's reset and the
    ticks with a failure injected in Python. Booted, refused before the EKF converged,
    armed from its preflight, taken off into a steady wind (the wind filter fuses in the
    air), GPS off for 1 s and back: the flight log, the filters' states, status and
    counters and the sensors' as per tick."""
    sims = []
    for compiled in (False, True):
        p = ParamStore(build_specs(load_airframe("x500")))
        for name, value in {"FC_EST_TYPE": 1, "SIM_SEED": 3, "SYS_FAILURE_EN": 1,
                            "SIM_WIND_SPD": 3.0, "MIS_TAKEOFF_ALT": 3.0}.items():
            p.set(name, value)
        holder = {}
        sim = Simulation("x500", "quat", params=p, wall_clock=lambda h=holder: h["s"].time_s)
        holder["s"] = sim
        sim.compiled_segments = compiled
        sim.recorder = FlightRecorder(sim)
        sim.attach(sim.recorder)
        fc = sim.fc
        sim.run(0.2)
        assert fc.cmd_arm(True)[0] != 0  # not converged yet
        while not fc.prearm_ok()[0]:
            sim.run(0.05)
        assert fc.cmd_takeoff(math.nan)[0] == 0 and fc.cmd_arm(True)[0] == 0
        sim.run(3.0)
        gps = M.FAILURE_UNIT_SENSOR_GPS
        assert fc.cmd_inject_failure(gps, M.FAILURE_TYPE_OFF, 0)[0] == 0
        sim.run(1.0)
        assert fc.cmd_inject_failure(gps, M.FAILURE_TYPE_OK, 0)[0] == 0
        sim.run(1.5)
        sims.append(sim)
    a, b = sims
    assert b.scheduler.segment_summary()["ticks"] > 0.5 * b.scheduler.tick
    # the aiding ticks flew in the segments: beside the alignment's ticks (all Python),
    # of the ~86 baro, mag and GPS ticks a second (20 + 50 + 8 measured, 8 delivered)
    # fewer than 4 in 10 ran the sensors row in Python (those of the second with the GPS
    # failure, and where another row's Python tick coincides); all of them did before
    sensors_b = next(t for t in b.scheduler.tasks if t.spec.name == "sensors")
    python_runs = sensors_b.runs - sensors_b.compiled_runs - ALIGN_S * b.base_rate_hz
    seconds = b.scheduler.tick / b.base_rate_hz
    assert python_runs < 0.4 * 86 * seconds, (python_runs, seconds)
    assert b.sensors.gps_delivered > 8 * (seconds - 1.5)  # (before the failure, after)
    wa, wb = a.fc.estimator.wind, b.fc.estimator.wind
    assert wa.fused > 20  # the wind filter fused drag samples in the air
    ea, eb = a.fc.estimator.ekf, b.fc.estimator.ekf
    assert ea.rejected == eb.rejected and ea.gps_fused_since_us is not None
    assert ea.last_gps_fuse_us == eb.last_gps_fuse_us
    assert -a.state[2] > 2.0  # it flew
    rows_a, rows_b = a.recorder.array(), b.recorder.array()  # the flight log, every column
    assert rows_a.shape == rows_b.shape and rows_a.shape[0] > 500
    assert np.array_equal(rows_a, rows_b, equal_nan=True)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.fc.est, b.fc.est)
    for x, y in ((ea.nom, eb.nom), (ea.P, eb.P), (ea.count, eb.count), (ea.acc, eb.acc),
                 (ea._hist, eb._hist), (ea._hist_t, eb._hist_t), (wa.x, wb.x), (wa.P, wb.P),
                 (a.sensors.imu, b.sensors.imu), (a.sensors.imu_bias, b.sensors.imu_bias),
                 (ea.status, eb.status), (ea.rejected_n, eb.rejected_n), (ea.gps_t, eb.gps_t),
                 (a.sensors._aidn, b.sensors._aidn), (a.sensors._baro, b.sensors._baro),
                 (a.sensors.mag_frd_gauss, b.sensors.mag_frd_gauss),
                 (a.sensors._gm, b.sensors._gm), (a.sensors._gps_last, b.sensors._gps_last),
                 (a.fc.estimator.received, b.fc.estimator.received)):
        assert np.array_equal(x, y)
    ga, gb = a.fc.estimator.gps, b.fc.estimator.gps
    assert ga.time_us == gb.time_us and np.array_equal(ga.pos_ned_m, gb.pos_ned_m)
    assert (ga.lat_deg, ga.lon_deg, ga.alt_amsl_m) == (gb.lat_deg, gb.lon_deg, gb.alt_amsl_m)
    assert (a.sensors.new_baro, a.sensors.new_mag, a.sensors.new_gps) == \
        (b.sensors.new_baro, b.sensors.new_mag, b.sensors.new_gps)
    assert (ea.time_us, wa.accumulated(), a.sensors.tick, a.sensors._row, a.fc.time_us) == \
        (eb.time_us, wb.accumulated(), b.sensors.tick, b.sensors._row, b.fc.time_us)
    assert [(t.spec.name, t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.spec.name, t.runs, t.next_tick) for t in b.scheduler.tasks]
    assert list(a.fc.events) == list(b.fc.events)


def _ekf_sim(compiled: bool, **params) -> Simulation:
    """An EKF vehicle (FC_EST_TYPE 1, and ``params``), flown per tick or in segments."""
    p = ParamStore(build_specs(load_airframe("x500")))
    for name, value in {"FC_EST_TYPE": 1, **params}.items():
        p.set(name, value)
    sim = Simulation("x500", "quat", params=p)
    sim.compiled_segments = compiled
    return sim


def test_an_ekf_flight_losing_and_regaining_its_fix_as_per_tick():
    """SIM_GPS_NSAT 3 for 0.6 s (no fix: the EKF drops it), then 10 again: the first good
    fix after it resets the horizontal state (receive_gps_kernel), in the segments as in
    Python; the estimator's state, status and GPS solution as per tick."""
    sims = []
    for compiled in (False, True):
        sim = _ekf_sim(compiled)
        sim.run(1.0)
        assert sim.fc.estimator.have_fix
        sim.fc.params.set("SIM_GPS_NSAT", 3)
        sim.run(0.6)
        assert not sim.fc.estimator.have_fix and sim.fc.estimator.gps.fix_type == 0
        sim.fc.params.set("SIM_GPS_NSAT", 10)
        sim.run(0.6)
        sims.append(sim)
    a, b = sims
    assert b.scheduler.segment_summary()["ticks"] > 0.5 * b.scheduler.tick
    ea, eb = a.fc.estimator, b.fc.estimator
    assert ea.have_fix and eb.have_fix
    for x, y in ((ea.ekf.nom, eb.ekf.nom), (ea.ekf.P, eb.ekf.P), (ea.ekf.status, eb.ekf.status),
                 (ea.ekf.gps_t, eb.ekf.gps_t), (ea.ekf._hist_t, eb.ekf._hist_t),
                 (ea.received, eb.received), (a.state, b.state)):
        assert np.array_equal(x, y)
    ga, gb = ea.gps, eb.gps
    assert (ga.time_us, ga.lat_deg, ga.lon_deg, ga.fix_type) == \
        (gb.time_us, gb.lat_deg, gb.lon_deg, gb.fix_type) and ga.fix_type == 3
    assert [(t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.runs, t.next_tick) for t in b.scheduler.tasks]


def test_a_used_up_noise_block_is_drawn_for_the_segment_that_needs_it():
    """The IMU draws its next block of noise every 2048 samples, the magnetometer every
    1024 of its own (20.48 s at 50 Hz): the segment's caller draws it
    (Sensors.draw_used_blocks), the same numbers the sample would, and the next segment
    flies through it. On the ground after the alignment, over ten IMU blocks and the first
    magnetometer block, no sample that needs a block is Python's (the wind filter's
    20 Hz steps on the ground are); every number as per tick."""
    sims = []
    for compiled in (False, True):
        sim = _ekf_sim(compiled)
        sim.run(ALIGN_S + 0.1)
        sensors, ticks = sim.sensors, []
        sample = sensors.sample
        sensors.sample = lambda *a, s=sensors, f=sample, t=ticks, **k: (
            t.append((s.tick, s._row, s._aidn[AIDN.mag_row])), f(*a, **k))
        sim.run(21.0 - ALIGN_S)
        sims.append((sim, ticks))
    (a, ta), (b, tb) = sims
    assert len(ta) == 1000 * (21.0 - ALIGN_S) and len(tb) < 0.03 * len(ta)
    mag_every = a.base_rate_hz // MAG_RATE_HZ

    def needs_a_block(tick, row, mag_row):
        return row == _NOISE_BLOCK or (mag_row == AID_BLOCK and tick % mag_every == 0)
    # per tick every one: the IMU's at 2048 k (k = 1..10), the magnetometer's with the
    # tenth (its 1025th sample, tick 20480)
    assert sum(needs_a_block(*sample) for sample in ta) == 10
    assert not any(needs_a_block(*sample) for sample in tb)
    assert b.sensors.tick > 20480 and a.sensors._aidn[AIDN.mag_row] < 100  # a new mag block
    ea, eb = a.fc.estimator.ekf, b.fc.estimator.ekf
    for x, y in ((a.sensors._noise, b.sensors._noise), (a.sensors._noise_m, b.sensors._noise_m),
                 (a.sensors.imu, b.sensors.imu), (a.sensors.mag_frd_gauss, b.sensors.mag_frd_gauss),
                 (a.sensors._aidn, b.sensors._aidn), (ea.nom, eb.nom), (ea.P, eb.P),
                 (a.state, b.state)):
        assert np.array_equal(x, y)
    assert a.sensors._row == b.sensors._row


def test_a_paced_loop_runs_the_ticks_after_each_wake_up_as_segments_bit_for_bit():
    """Paced (25x real time, 20 ticks per wake-up, an EKF vehicle): the ticks of a
    wake-up after its first run as compiled segments, never past the next wake-up; the
    flight, every row's runs and the number of wake-ups as per tick."""
    runs = []
    for compiled in (False, True):
        sim = _ekf_sim(compiled)
        clock = LockstepClock(sim.base_rate_hz, 25.0, ticks_per_wake=20)
        wakes = []

        def wait_tick(tick, clock=clock, wait=clock.wait_tick, wakes=wakes):
            if clock.wakes_at(tick):
                wakes.append(tick)
            return wait(tick)

        clock.wait_tick = wait_tick
        sim.run(0.3, clock=clock)  # before the EKF converged: Python ticks only
        while not sim.fc.prearm_ok()[0]:
            sim.run(0.05, clock=clock)
        assert sim.fc.cmd_takeoff(math.nan)[0] == 0 and sim.fc.cmd_arm(True)[0] == 0
        sim.run(2.0, clock=clock)
        runs.append((sim, wakes))
    (a, wa), (b, wb) = runs
    assert b.scheduler.segment_summary()["ticks"] > 0.3 * b.scheduler.tick
    assert -a.state[2] > 1.0
    assert np.array_equal(a.state, b.state) and np.array_equal(a.fc.est, b.fc.est)
    assert [(t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.runs, t.next_tick) for t in b.scheduler.tasks]
    assert wa == wb and all(t % 20 == 0 for t in wa)  # every 20th tick, as per tick


def test_a_paced_segment_counts_each_ticks_lateness_from_its_deadline():
    """Scheduler.account_segment: tick k of a paced segment is late by the first tick's
    lateness less k times (period - its share of the segment's time), at least 0."""

    rates = {"FC_ATT_RATE": 500, "FC_POS_RATE": 100, "FC_NAV_RATE": 50}
    sch = Scheduler(1000, [(spec, lambda: None) for spec in TASKS], rate_of=rates.get)
    sch.tick = 1  # (tick 0 bins the samples: Scheduler.FLUSH_TICKS)
    sch.account_segment(4, 40_000, lateness_ns=2_500_000, period_ns=1_000_000)
    share = 10_000
    assert list(sch._late_samples)[-4:] == [max(0, 2_500_000 - k * (1_000_000 - share))
                                            for k in range(4)] == [2_500_000, 1_510_000,
                                                                   520_000, 0]
    sch.account_segment(3, 30_000)  # free-running: no deadline
    assert sch.late_hist.zeros == 3 and len(sch._late_samples) == 4  # 0 ns each, counted
    sch.late_hist.flush()
    assert sch.late_hist.n == 7 and sch.late_hist.counts[0] == 4  # (the paced one's last)
    assert sch.tick == 8


def test_the_position_row_refusing_a_setpoint_and_under_offboard_as_per_tick():
    """The position row in the segments (ROW_POSITION): a setpoint its law refuses
    (set behind the validation's back: E_XY_POS) is Python's from that row on, whose
    STATUSTEXT and hold follow at the same tick as per tick; an offboard position stream
    (OFFBOARD, the row's Python takes the offboard setpoint) then runs the row in Python;
    the EKF's horizontal integral as per tick. State, estimate, integral, runs, events."""
    from fc.control.setpoint import Setpoint
    from fc.modes import HOLD, OFFBOARD

    sims = []
    for compiled in (False, True):
        holder = {}
        p = ParamStore(build_specs(load_airframe("x500")))
        p.set("FC_EST_TYPE", 1)
        sim = Simulation("x500", "quat", params=p, wall_clock=lambda h=holder: h["s"].time_s)
        holder["s"] = sim
        sim.compiled_segments = compiled
        fc = sim.fc
        while not fc.prearm_ok()[0]:
            sim.run(0.1)
        assert fc.cmd_takeoff(math.nan)[0] == 0 and fc.cmd_arm(True)[0] == 0
        sim.run(3.0)
        position = next(t for t in sim.scheduler.tasks if t.spec.name == "position")
        compiled_before = position.compiled_runs
        fc.setpoint = Setpoint(pos_ned_m=np.array([1.0, math.nan, -2.5]))  # x without y
        sim.run(0.3)
        assert fc.px4_mode == HOLD
        assert any("Setpoint refused" in e[2] for e in fc.events if e[0] == "statustext")
        sim.run(1.0)
        held = position.compiled_runs
        ok, _ = fc.set_position_target(Setpoint(pos_ned_m=np.array([2.0, 1.0, -3.0]),
                                                yaw_rad=0.0))
        assert ok and fc.cmd_set_mode(*OFFBOARD)[0] == 0
        for _ in range(20):
            fc.set_position_target(Setpoint(pos_ned_m=np.array([2.0, 1.0, -3.0]),
                                            yaw_rad=0.0))
            sim.run(0.05)
        assert fc.px4_mode == OFFBOARD
        sims.append((sim, compiled_before, held, position.compiled_runs))
    (a, *_), (b, before_b, held_b, end_b) = sims
    assert before_b > 0 and held_b > before_b + 50  # in the segments, hold included
    assert end_b == held_b  # OFFBOARD: the row's Python
    assert np.array_equal(a.state, b.state) and np.array_equal(a.fc.est, b.fc.est)
    assert np.array_equal(a.fc.xy_integral._state, b.fc.xy_integral._state)
    assert a.fc.xy_integral._held and b.fc.xy_integral._held
    assert np.linalg.norm(a.state[:2] - [2.0, 1.0]) < 1.5  # on its way there
    assert [(t.spec.name, t.runs, t.next_tick) for t in a.scheduler.tasks] == \
        [(t.spec.name, t.runs, t.next_tick) for t in b.scheduler.tasks]
    assert list(a.fc.events) == list(b.fc.events)
