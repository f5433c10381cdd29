"""The notebook API (fc.lab.Flight) and the Parquet flight log."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from fc.lab import Flight
from fc.lab.experiment import FlightInputError
from fc.lab.flight import fly_trajectory
from fc.lab.log import COLUMNS, FORMAT, FlightLog, flat_names


def test_three_lines_fly_and_measure():
    result = Flight(controller="lqr", trajectory="step", duration_s=2.0).run()
    assert result.log.meta["controller"] == "lqr" and len(result.log) == 200
    # the 1 m step north at t = 1 s: the error starts at 1 m and shrinks
    err = np.linalg.norm(result.log.state[:, :3] - result.log.sp_pos_ned_m, axis=1)
    assert err[99] < 1e-3 and 0.99 < err[100] <= 1.0 and err[-1] < 0.6
    assert result.metrics["max_pos_err_m"] == pytest.approx(float(err.max()))
    assert result.wall_s > 0


def test_flight_inputs_reach_the_flight():
    f = Flight(trajectory="step", duration_s=0.9).with_input("airframe.mass_kg", 2.5) \
        .with_input("gains.kp_trs", 7.0).with_input("params.MPC_XY_VEL_MAX", 8.0) \
        .with_input("disturbances.params.SIM_WIND_SPD", 2.0).with_input("seed", 3)
    assert f.airframe_values == {"mass_kg": 2.5} and f.gains == {"kp_trs": 7.0}
    assert f.disturbances == {"params": {"SIM_WIND_SPD": 2.0}}
    assert f.schedule()["seed"] == 3
    log = f.run().log
    assert log.meta["params"]["QC_KP_TRS"] == 7.0
    assert log.meta["params"]["MPC_XY_VEL_MAX"] == 8.0
    # hover thrust of the 2.5 kg airframe (hovering before the step at 1 s)
    assert np.median(log.thrust_cmd_n[-20:]) == pytest.approx(2.5 * 9.80665, rel=0.02)


@pytest.mark.parametrize("kw, field", [
    ({"gains": {"kp_trz": 1.0}}, "gains.kp_trz"),
    ({"trajectory": "nope"}, "trajectory"),
    ({"trajectory_args": {"radius": 2}}, "trajectory.radius"),
    ({"airframe_values": {"mass_kg": -1.0}}, "airframe"),
    ({"airframe_values": {"wingspan_m": 1.0}}, "airframe.wingspan_m"),
    ({"params": {"SIM_WIND_SPD": float("nan")}}, "params.SIM_WIND_SPD"),
    ({"params": {"NO_SUCH": 1}}, "params.NO_SUCH"),
    ({"disturbances": {"gusts": [{"t_s": 1, "duration_s": -1,
                                  "amplitude_ned_m_s": [0, 1, 0]}]}},
     "disturbances.gusts[0].duration_s"),
    ({"disturbances": {"seed": 2}}, "disturbances.seed"),
    ({"seed": -1}, "seed"),
    ({"controller": "pid"}, "controller"),
    ({"duration_s": 0}, "duration_s"),
])
def test_bad_inputs_are_refused_naming_the_field(kw, field):
    with pytest.raises(FlightInputError) as err:
        Flight(**kw).check()
    assert err.value.field == field


def test_unknown_input_names():
    with pytest.raises(FlightInputError):
        Flight().with_input("controler", "lqr")
    with pytest.raises(FlightInputError):
        Flight().with_input("gain.kp_trs", 1.0)
    with pytest.raises(FlightInputError):
        Flight.from_dict({"trajectroy": "step"})


def test_seed_makes_turbulence_repeatable():
    turb = {"params": {"SIM_WIND_SPD": 3.0, "SIM_WIND_TURB": 2.0}}
    a, b, c = (Flight(trajectory="hover", duration_s=3.0, disturbances=turb, seed=s).run()
               for s in (1, 1, 2))
    assert np.array_equal(a.log.state, b.log.state)
    assert not np.array_equal(a.log.state, c.log.state)


def test_parquet_log_round_trip_and_pandas(tmp_path):
    log = fly_trajectory("x500", "quat", "circle", 1.0)
    path = log.save_parquet(tmp_path / "f.parquet")
    back = FlightLog.load_parquet(path)
    for c in COLUMNS:
        assert np.array_equal(getattr(back, c.name), getattr(log, c.name), equal_nan=True), c
    assert back.meta["controller"] == "quat"
    assert back.meta["statustext"] == json.loads(json.dumps(log.meta["statustext"]))
    # what pandas and pyarrow see: the documented flat columns
    df = pd.read_parquet(path)
    assert list(df.columns) == flat_names() and len(df) == len(log)
    assert np.array_equal(df["pos_ned_m_d"].to_numpy(), log.state[:, 2])
    assert np.array_equal(df["rotor_cmd_rad_s_4"].to_numpy(), log.rotor_cmd_rad_s[:, 3])
    assert df["saturated"].dtype == bool
    md = pq.read_schema(path).metadata
    assert md[b"quadfc.format"].decode() == FORMAT
    assert list(log.to_pandas().columns) == flat_names()


def test_a_parquet_file_not_a_flight_log_is_refused(tmp_path):
    pd.DataFrame({"a": [1.0]}).to_parquet(tmp_path / "x.parquet")
    with pytest.raises(ValueError, match="not a quadfc.flightlog"):
        FlightLog.load_parquet(tmp_path / "x.parquet")


def test_docs_list_the_log_columns():
    from pathlib import Path

    from fc.lab.log import columns_markdown

    doc = (Path(__file__).parents[2] / "docs" / "LAB.md").read_text()
    assert columns_markdown() in doc


def test_a_mission_is_flown_by_the_navigator():
    square = [[0.0, 0.0, -4.0], [8.0, 0.0, -4.0], [8.0, 8.0, -4.0]]
    result = Flight(controller="quat", mission=square, duration_s=60.0).run()
    meta = result.log.meta
    assert meta["trajectory"] == "mission" and "Mission finished" in \
        [m[2] for m in meta["statustext"]]
    assert 0.0 < meta["mission_complete_s"] < 60.0
    # a second after completion, near the last waypoint (acceptance radius NAV_ACC_RAD)
    assert result.log.t_s[-1] == pytest.approx(meta["mission_complete_s"] + 1.0, abs=0.02)
    assert np.linalg.norm(result.log.state[-1, :3] - square[-1]) < 2.0
    assert not result.crashed
    with pytest.raises(FlightInputError) as err:
        Flight(mission=[[0.0, 0.0]]).check()
    assert err.value.field == "mission"
