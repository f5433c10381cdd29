"""The vehicle's ULog: one file per arming, read back with pyulog against the flight."""

import math

import numpy as np
import pytest
from pyulog import ULog

from fc.emulator import Emulator
from fc.ulog import TOPICS, ULogWriter


def test_writer_round_trip_through_pyulog(tmp_path):
    path = tmp_path / "t.ulg"
    w = ULogWriter(path, {"sys_name": "quadfc"}, {"MIS_TAKEOFF_ALT": 2.5, "CTRL_TYPE": 1})
    for i in range(250):
        w.write("vehicle_local_position", 10_000 * i, 0.1 * i, -0.2 * i, -1.0, 1, 2, 3, 0.5)
    w.log_string(5_000, 4, "a warning")
    w.close()
    log = ULog(str(path))
    assert log.msg_info_dict["sys_name"] == "quadfc"
    assert log.initial_parameters == {"MIS_TAKEOFF_ALT": 2.5, "CTRL_TYPE": 1}
    d = log.get_dataset("vehicle_local_position").data
    np.testing.assert_array_equal(d["timestamp"], 10_000 * np.arange(250))
    np.testing.assert_allclose(d["x"], 0.1 * np.arange(250), rtol=1e-6)
    assert [m.message for m in log.logged_messages] == ["a warning"]
    assert log.logged_messages[0].log_level_str() == "WARNING"
    assert set(TOPICS) >= {"vehicle_attitude", "vehicle_local_position", "rotor_speeds"}


def test_a_flight_is_logged_from_arming_to_disarming(tmp_path):
    emu = Emulator(data_dir=tmp_path, outputs=[("127.0.0.1", 9)])
    sim, fc = emu.sim, emu.sim.fc
    fc.params.set("MIS_TAKEOFF_ALT", 5.0)
    sim.run(1.0)
    assert emu.ulog.paths == []  # nothing logged while disarmed
    fc.cmd_takeoff(math.nan)
    fc.cmd_arm(True)
    sim.run(12.0)
    fc.cmd_land()
    sim.run(15.0, until=lambda: not fc.armed)
    assert not fc.armed
    sim.run(1.0)
    emu.close()
    (path,) = emu.ulog.paths
    log = ULog(str(path))
    pos = log.get_dataset("vehicle_local_position").data
    t_s = pos["timestamp"] * 1e-6
    assert t_s[0] == pytest.approx(1.0, abs=0.02)  # from arming
    assert np.all(np.diff(pos["timestamp"]) == 10_000)  # 100 Hz, vehicle clock
    hover = (t_s > 8.0) & (t_s < 13.0)
    assert np.abs(pos["z"][hover] + 5.0).max() < 0.05
    rotors = log.get_dataset("rotor_speeds").data
    assert rotors["speed_rad_s[0]"][hover].mean() == pytest.approx(
        fc.airframe.hover_rotor_speed_rad_s, rel=0.02)
    texts = [m.message for m in log.logged_messages]
    assert "Armed" in texts and "Landing detected" in texts
    status = log.get_dataset("controller_status").data
    assert set(status["main_mode"]) >= {4} and status["armed"].all()


def test_the_row_kernel_writes_the_bytes_struct_packs(tmp_path):
    """The recorder's 100 Hz row is written in place by a kernel (fc.ulog._row_kernel) into
    a buffer of ROWS_PER_WRITE rows: the file holds, in order, the same bytes as the row's
    Struct packing the same values (``ULogRecorder.row_bytes``) at each run, on a flight
    (a circle flown by the LQR, thrust and torques changing) and on a setpoint with unset
    (NaN) fields; the rows not yet written when the log closes are in it too."""
    from fc.control.setpoint import Setpoint
    from fc.lab.flight import fly_trajectory
    from fc.ulog import KERNEL_ROW, ULogRecorder
    from sim.quadrotor import QUAT

    if not KERNEL_ROW:
        pytest.skip("big-endian host: the rows are packed with struct")
    kept = {}
    fly_trajectory("x500", "lqr", "circle", 2.5, on_sim=lambda sim: kept.update(sim=sim))
    sim = kept["sim"]
    rec = ULogRecorder(sim, tmp_path)
    rows = []
    for i in range(47):  # 4 writes of 10 rows, 7 rows written at the close
        if i == 20:  # a velocity setpoint: NaN position and acceleration
            sim.fc.setpoint = Setpoint(vel_ned_m_s=(1.0, -0.5, 0.2), yaw_rate_rad_s=0.3)
        sim.tick()
        rec.task_flight_log()
        rows.append(rec.row_bytes(sim.fc.time_us))
    rec.close()
    data = rec.paths[0].read_bytes()
    at = 0
    for i, row in enumerate(rows):
        at = data.find(row, at)
        assert at >= 0, f"row {i}"
        at += len(row)
    log = ULog(str(rec.paths[0]))
    att = log.get_dataset("vehicle_attitude").data
    assert len(att["timestamp"]) == len(rows)
    q = sim.state[QUAT]
    np.testing.assert_allclose([att[f"q[{k}]"][-1] for k in range(4)], q, rtol=1e-6)
