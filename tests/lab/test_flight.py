"""The headless flight flies the vehicle as any client would: arm, offboard, setpoints from
outside; failsafes are the vehicle's own; a diverged plant is a typed exception."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fc import modes
from fc.lab.flight import fly_trajectory
from fc.lab.log import COLUMNS, ROW, ROW_WIDTH, FlightLog
from fc.lab.trajectories import Hover
from sim.airframe import load_airframe
from sim.quadrotor import PlantDiverged, Quadrotor


def test_geofence_acts_on_a_lab_flight_when_enabled():
    """No bypass: a fence set through the parameters fires and the vehicle lands."""
    seen = {}
    log = fly_trajectory("x500", "quat", Hover(altitude_m=3.0), 8.0,
                         params={"GF_MAX_VER_DIST": 1.5, "GF_ACTION": 5},  # PX4: Land
                         on_sim=lambda sim: seen.setdefault("sim", sim))
    assert log.meta["failsafe"] == "geofence"
    assert any("Failsafe: geofence breached" in m[2] for m in log.meta["statustext"])
    assert seen["sim"].fc.px4_mode == modes.LAND
    assert float(np.max(-log.state[:, 2])) < 3.0  # it never reached the reference's 3 m


def test_default_lab_flight_is_offboard_without_failsafe():
    seen = {}
    log = fly_trajectory("x500", "quat", Hover(altitude_m=2.0), 4.0,
                         on_sim=lambda sim: seen.setdefault("sim", sim))
    assert "failsafe" not in log.meta and not log.meta.get("crashed")
    fc = seen["sim"].fc
    assert fc.px4_mode == modes.OFFBOARD and fc.armed and fc.controller_active
    assert abs(log.state[-1, 2] + 2.0) < 0.05


def test_plant_divergence_is_typed_and_recorded():
    quad = Quadrotor(load_airframe("x500"))
    x = quad.hover_state((0.0, 0.0, -5.0))
    with pytest.raises(PlantDiverged) as err:
        quad.step(x, np.array([np.nan, 0.0, 0.0, 0.0]), 1e-3)
    assert "rotor command" in err.value.reason and isinstance(err.value, ValueError)
    with pytest.raises(ValueError) as bad_dt:
        quad.step(x, np.zeros(4), 0.0)
    assert not isinstance(bad_dt.value, PlantDiverged)

    def blow_up(sim):
        sim.state = sim.state.copy()
        sim.state[10] = math.inf

    log = fly_trajectory("x500", "quat", "step", 1.0, events={0.5: blow_up})
    assert log.meta["crashed"].startswith("plant diverged at t = 0.500 s")
    # the row of the tick whose plant step failed is kept: it shows the bad state
    assert abs(log.t_s[-1] - 0.5) < 1e-9 and log.state[-1, 10] == math.inf


def test_recorder_columns_are_the_log_fields():
    assert ROW_WIDTH == sum(c.width for c in COLUMNS)
    log = fly_trajectory("x500", "lqr", "step", 0.3)
    for c in COLUMNS:
        a = getattr(log, c.name)
        assert a.shape == ((len(log),) if c.width == 1 else (len(log), c.width)), c.name
        assert a.dtype == (bool if c.flag else np.float64), c.name
    # the row layout puts every column where the log reads it
    rows = np.arange(2 * ROW_WIDTH, dtype=float).reshape(2, ROW_WIDTH)
    back = FlightLog.from_rows(rows)
    assert back.t_s[1] == ROW_WIDTH + ROW.t_s
    assert back.state[0, 0] == ROW.state.start
    assert back.rotor_cmd_rad_s[0, -1] == ROW.rotor_cmd_rad_s.stop - 1


def test_recorder_rows_across_blocks_are_the_rows_written(monkeypatch):
    """FlightRecorder keeps its rows in preallocated blocks and hands back only the rows
    written, in order, across block boundaries (and a count that fills blocks exactly)."""
    from fc.lab.flight import FlightRecorder  # noqa: PLC0415

    monkeypatch.setattr(FlightRecorder, "BLOCK", 7)
    for n in (0, 1, 7, 14, 20):
        box = {}
        log = fly_trajectory("x500", "quat", "hover", n / 100.0,
                             on_sim=lambda sim, box=box: box.update(sim=sim))
        rec = box["sim"].scheduler.task("flight_log").fn.__self__
        assert rec.n == n == len(log) and len(rec._blocks) == -(-n // 7)
        rows = rec.array()
        assert rows.shape == (n, ROW_WIDTH)
        # 100 Hz, in order (the recorder's t_s: µs since the start x 1e-6)
        assert np.array_equal(rows[:, ROW.t_s], (np.arange(n) * 10_000) * 1e-6)
        assert np.array_equal(log.t_s, rows[:, ROW.t_s])


class _SampleOnly:
    """A trajectory's ``sample`` alone (no ``sample_floats``): the reference source then
    sends a new setpoint per position step."""

    def __init__(self, inner):
        self.inner = inner
        self.duration_s = inner.duration_s
        self.start_on_ground = inner.start_on_ground
        self.start_pos_ned_m, self.start_yaw_rad = inner.start_pos_ned_m, inner.start_yaw_rad

    def sample(self, t_s):
        return self.inner.sample(t_s)


@pytest.mark.parametrize("name", ["hover", "circle"])
def test_reference_sent_in_reused_setpoints_flies_the_same_flight(name):
    """A trajectory with ``sample_floats`` is sent in one of two setpoints rewritten in
    place (fc.lab.flight.ReferenceSource): the flight is the one a new setpoint per step
    flies, every log column bit for bit, and no setpoint the vehicle holds is ever
    rewritten (the source's buffer is neither ``offboard_sp`` nor ``setpoint``)."""
    from fc.lab.flight import ReferenceSource  # noqa: PLC0415
    from fc.lab.trajectories import make_trajectory  # noqa: PLC0415

    af = load_airframe("x500")
    traj = make_trajectory(name, mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2)
    checked = []
    original = ReferenceSource._setpoint_to_send

    def watched(self, t_s):
        held = (self.sim.fc.offboard_sp, self.sim.fc.setpoint)
        before = [sp.pos_ned_m.copy() for sp in held if sp is not None]
        sp = original(self, t_s)
        after = [h.pos_ned_m for h in held if h is not None]
        assert all(sp is not h for h in held)  # a buffer the vehicle does not hold
        assert all(np.array_equal(b, a, equal_nan=True) for b, a in zip(before, after, strict=True))
        checked.append(sp)
        return sp

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ReferenceSource, "_setpoint_to_send", watched)
        reused = fly_trajectory(af, "quat", traj, 2.0)
    assert len({id(sp) for sp in checked}) == 2 and len(checked) == 201  # t = 0, 200 steps
    fresh = fly_trajectory(af, "quat", _SampleOnly(traj), 2.0)
    for c in COLUMNS:
        np.testing.assert_array_equal(getattr(reused, c.name), getattr(fresh, c.name),
                                      err_msg=c.name)


def test_a_trajectory_that_overrides_sample_flies_its_own_sample():
    """A subclass (or an instance) that overrides ``sample`` but inherits
    ``sample_floats`` is sent what its ``sample`` gives, not the inherited floats."""
    from fc.lab.flight import _floats_of  # noqa: PLC0415
    from fc.lab.trajectories import Circle  # noqa: PLC0415

    class Raised(Circle):
        def sample(self, t_s):
            sp = super().sample(t_s)
            sp.pos_ned_m = sp.pos_ned_m + np.array([0.0, 0.0, -1.0])
            return sp

    plain, raised = Circle(duration_s=1.0), Raised(duration_s=1.0)
    assert _floats_of(plain) is not None and _floats_of(raised) is None
    patched = Circle(duration_s=1.0)
    patched.sample = raised.sample
    assert _floats_of(patched) is None
    log = fly_trajectory("x500", "quat", raised, 0.5)
    np.testing.assert_array_equal(log.sp_pos_ned_m[:, 2], -3.0)  # the centre's -2 m, raised
