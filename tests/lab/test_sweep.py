"""Sweeps: spec checking (line and field, before any run), serial and Ray runs agree,
resume, failed runs recorded, an unreachable cluster refused. Ray in local mode, 2 CPUs."""

from __future__ import annotations

import textwrap

import numpy as np
import pandas as pd
import pytest

from fc.lab import Flight
from fc.lab import sweep as sw
from fc.lab.cli import main as lab_main

# 2 controllers x 2 turbulence seeds, 0.6 s each: the seeds must matter
SPEC = """\
name: t
base:
  trajectory: step
  duration_s: 0.6
  trajectory_args: {t_step_s: 0.2}
  disturbances:
    params: {SIM_WIND_SPD: 4.0, SIM_WIND_TURB: 2.0}
grid:
  controller: [quat, lqr]
seeds: [1, 2]
"""


def write(tmp_path, text, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture(scope="module")
def ray_local():
    ray = sw.start_ray(None, 2)
    yield ray
    ray.shutdown()


@pytest.mark.parametrize("text, line, field", [
    ("base:\n  trajectroy: step\n", 2, "base.trajectroy"),
    ("base:\n  trajectory: step\ngrid:\n  controler: [quat]\n", 4, "grid.controler"),
    ("grid:\n  controller: quat\n", 2, "grid.controller"),
    ("grid:\n  controller: [quat, lqr]\n  gains.kp_trs: [5.0]\n", 3, "grid.gains.kp_trs"),
    ("grid:\n  controller: [quat]\n  params.SIM_WIND_SPD: [1.0, 99.0]\n", 3,
     "grid.params.SIM_WIND_SPD"),
    ("random:\n  n: 2\n  inputs:\n    airframe.mass_kg: {gauss: [1, 2]}\n", 4,
     "random.inputs.airframe.mass_kg"),
    ("random:\n  n: 0\n  inputs:\n    seed: {integers: [0, 9]}\n", 2, "random.n"),
    ("base:\n  trajectory: step\nseeds: [1, -2]\n", 3, "seeds"),
    ("base:\n  trajectory: [step\n", 3, "spec"),
    ("sweep:\n  x: 1\n", 1, "sweep"),
])
def test_spec_errors_name_line_and_field(tmp_path, text, line, field):
    with pytest.raises(sw.SpecError) as err:
        sw.load_spec(write(tmp_path, text))
    assert (err.value.line, err.value.field) == (line, field), str(err.value)


def test_spec_expands_grid_draws_and_seeds(tmp_path):
    spec = sw.load_spec(write(tmp_path, """\
        grid:
          controller: [quat, lqr]
        random:
          n: 3
          seed: 5
          inputs:
            airframe.mass_kg: {uniform: [1.8, 2.2]}
        seeds: {count: 2, start: 10}
        """))
    assert len(spec.runs) == 2 * 3 * 2
    masses = sorted({r.flight.airframe_values["mass_kg"] for r in spec.runs})
    assert len(masses) == 3 and all(1.8 <= m <= 2.2 for m in masses)
    assert {r.flight.seed for r in spec.runs} == {10, 11}
    assert len({r.run_id for r in spec.runs}) == 12
    # the draws are the spec's seed's: the same spec gives the same runs
    again = sw.load_spec(spec.path)
    assert [r.run_id for r in again.runs] == [r.run_id for r in spec.runs]


def test_serial_sweep_matches_single_flights(tmp_path):
    spec = sw.load_spec(write(tmp_path, SPEC))
    results = sw.run_sweep(spec, tmp_path / "out", serial=True, progress=False)
    df = results.frame()
    assert list(df["status"]) == ["ok"] * 4
    assert list(df["seed"]) == [1, 2, 1, 2] and list(df["controller"]) == ["quat"] * 2 + ["lqr"] * 2
    direct = Flight(controller="lqr", trajectory="step", duration_s=0.6, seed=2,
                    trajectory_args={"t_step_s": 0.2},
                    disturbances={"params": {"SIM_WIND_SPD": 4.0, "SIM_WIND_TURB": 2.0}}).run()
    assert df.loc[3, "rms_pos_err_m"] == direct.metrics["rms_pos_err_m"]
    assert df.loc[0, "rms_pos_err_m"] != df.loc[1, "rms_pos_err_m"]  # the seed mattered
    assert (tmp_path / "out" / "report.md").exists()


def test_ray_sweep_equals_serial_and_resumes(tmp_path, ray_local):
    spec = sw.load_spec(write(tmp_path, SPEC))
    serial = sw.run_sweep(spec, tmp_path / "serial", serial=True, progress=False,
                          report=False).frame()
    par = sw.run_sweep(spec, tmp_path / "ray", progress=False).frame()
    assert list(par["status"]) == ["ok"] * 4
    metric_cols = ["rms_pos_err_m", "max_pos_err_m", "max_att_err_deg", "effort_rotor"]
    assert np.array_equal(par[metric_cols].to_numpy(), serial[metric_cols].to_numpy())
    assert list(par["run_id"]) == list(serial["run_id"])
    report = (tmp_path / "ray" / "report.md").read_text()
    assert "4 runs, 4 ok, 0 failed" in report and (tmp_path / "ray" / "figures").is_dir()

    # resume: drop one finished run from the table; only that one is flown again
    table = tmp_path / "ray" / "results.parquet"
    pd.read_parquet(table).drop(index=2).to_parquet(table, index=False)
    again = sw.run_sweep(spec, tmp_path / "ray", progress=False).frame()
    assert len(again) == 4
    keep = [0, 1, 3]
    assert np.array_equal(again.loc[keep, "wall_s"].to_numpy(),
                          par.loc[keep, "wall_s"].to_numpy())  # not flown again
    assert again.loc[2, "rms_pos_err_m"] == par.loc[2, "rms_pos_err_m"]


def test_failed_run_is_recorded_not_a_lost_sweep(tmp_path, ray_local):
    path = write(tmp_path, """\
        base:
          trajectory: step
          duration_s: 0.5
          trajectory_args: {t_step_s: 0.2}
        grid:
          trajectory.axis: [0, 3]     # axis 3 does not exist: the reference raises at 0.2 s
        """)
    code = lab_main(_args(path, tmp_path / "out"))
    assert code == sw.EXIT_RUNS_FAILED
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert list(df["status"]) == ["ok", "failed"]
    assert df.loc[1, "error"].startswith("IndexError") and np.isnan(df.loc[1, "rms_pos_err_m"])
    assert df.loc[1, "wall_s"] > 0
    assert df["crashed"].dtype == "boolean" and not df.loc[0, "crashed"]
    assert pd.isna(df.loc[1, "crashed"])  # a flag, not the text "NaN", for a failed run
    assert "IndexError" in (tmp_path / "out" / "report.md").read_text()


def test_unreachable_cluster_is_a_clear_error(tmp_path, capsys):
    path = write(tmp_path, SPEC)
    code = lab_main(_args(path, tmp_path / "out", address="127.0.0.1:1"))
    assert code == sw.EXIT_RAY
    assert "Ray not reachable at 127.0.0.1:1" in capsys.readouterr().err
    assert not (tmp_path / "out" / "results.parquet").exists()


def test_spec_error_exit_code_before_any_run(tmp_path, capsys):
    path = write(tmp_path, "grid:\n  controller: [quat, pid]\n")
    assert lab_main(_args(path, tmp_path / "out")) == sw.EXIT_SPEC
    assert "spec.yaml:2: grid.controller: unknown controller 'pid'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def _args(spec, out, address=None):
    from fc.__main__ import build_parser

    argv = ["sweep", str(spec), "--out", str(out), "--no-progress"]
    if address:
        argv += ["--address", address]
    return build_parser(lab=True).parse_args(argv)
