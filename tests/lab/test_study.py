"""The disturbance study (fc/lab/study.py): its statistics against scipy, the paired draw,
the common attitude reference, spec refusals, and a two-seed study end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from fc.lab import study
from sim import quat


def test_mean_ci_is_students_t_interval():
    x = np.array([1.0, 2.0, 4.0, 7.0, 11.0])
    m, h = study.mean_ci(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert m == pytest.approx(x.mean()) and h == pytest.approx((hi - lo) / 2)
    assert study.mean_ci([3.0]) == (3.0, 0.0)


def test_ci_covers_the_mean_95_percent_of_the_time():
    """Coverage of the interval on 2000 samples of 20 normals: 95 % ± 1.5 % (3 sigma)."""
    rng = np.random.default_rng(5)
    hits = 0
    for _ in range(2000):
        m, h = study.mean_ci(rng.normal(1.0, 2.0, 20))
        hits += abs(m - 1.0) <= h
    assert hits / 2000 == pytest.approx(0.95, abs=0.015)


def test_verdicts():
    a = [{"k": v} for v in (1.0, 1.1, 0.9, 1.05, 0.95)]
    b = [{"k": v} for v in (1.5, 1.7, 1.3, 1.5, 1.5)]
    assert study.verdict(a, b, "k", "quat", "lqr").startswith("quat better")
    assert study.verdict(b, a, "k", "quat", "lqr").startswith("lqr better")
    rng = np.random.default_rng(1)
    c = [{"k": v} for v in rng.normal(0, 1, 20)]
    d = [{"k": v} for v in rng.normal(0, 1, 20)]
    assert study.verdict(c, d, "k", "quat", "lqr").startswith("no significant")
    assert study.verdict([{"k": 1.0}], [{"k": 1.0}], "k", "quat", "lqr").startswith("equal")
    assert study.verdict([{"k": 1.0}], [{"k": 1.2}], "k", "quat", "lqr") == \
        "quat better (Δ -16.7 %, deterministic)"
    # inside the 1 % band a difference is no verdict, however consistent
    e = [{"k": 100.0 + 0.001 * i} for i in range(5)]
    f = [{"k": 100.2 + 0.001 * i + 1e-4 * (i % 2)} for i in range(5)]
    assert study.verdict(e, f, "k", "quat", "lqr").startswith("equal within 1 %")


def test_draw_is_paired_and_seeded():
    case = {"disturbances": {"params": {}, "gusts": [{"t_s": 0, "duration_s": 1,
                                                      "amplitude_ned_m_s": [0, 0, 0]}]},
            "random": {"gusts.0.t_s": "window", "gusts.0.amplitude_ned_m_s": {"direction_xy": 4},
                       "params.SIM_WIND_DIR": [0, 360]}}
    traj = {"window_s": [10, 20]}
    s1, s2, s3 = study.draw(case, traj, 3, 0), study.draw(case, traj, 3, 0), \
        study.draw(case, traj, 4, 0)
    assert s1 == s2 and s1 != s3 and s1["seed"] == 3
    g = s1["gusts"][0]
    assert 10 <= g["t_s"] <= 20 and math.hypot(*g["amplitude_ned_m_s"][:2]) == pytest.approx(4)
    assert 0 <= s1["params"]["SIM_WIND_DIR"] <= 360
    assert case["disturbances"]["gusts"][0]["t_s"] == 0  # the spec is not modified


def test_reference_attitude_of_a_level_hover_and_a_tilted_acceleration():
    from fc.lab.analysis import attitude_error_to_reference_deg, reference_attitude

    rot = reference_attitude([[0, 0, 0], [2.0, 0, 0]], [0.5, 0.0], 9.81)
    q = quat.from_euler(0.0, 0.0, 0.5)
    assert attitude_error_to_reference_deg([q], rot[:1])[0] == pytest.approx(0, abs=1e-6)
    # accelerating north at 2 m/s^2 asks for a nose-down pitch of atan(2 / 9.81)
    q = quat.from_euler(0.0, -math.atan2(2.0, 9.81), 0.0)
    assert attitude_error_to_reference_deg([q], rot[1:])[0] == pytest.approx(0, abs=1e-6)
    q = quat.from_euler(0.3, 0.0, 0.5)  # and a roll of 0.3 rad off a level hover is 0.3 rad
    assert attitude_error_to_reference_deg([q], rot[:1])[0] == pytest.approx(
        math.degrees(0.3), rel=1e-9)


@pytest.mark.parametrize("spec, msg", [
    ({"cases": {"a": {}}}, "spec.trajectories: must be a non-empty mapping"),
    ({"trajectories": {"t": {"name": "hover", "window_s": [1, 2]}}, "cases": {"a": {"x": 1}}},
     "spec.cases.a: only disturbances, params and random"),
    ({"trajectories": {"t": {"name": "hover", "window_s": [1, 2]}},
      "cases": {"a": {"disturbances": {"gusts": [{"t_s": 1}]}}}},
     "spec.cases.a.disturbances.gusts[0]: missing field(s)"),
    ({"trajectories": {"t": {"name": "hover", "window_s": [1, 2]}}, "seeds": 1,
      "cases": {"a": {}}}, "spec.seeds"),
    ({"trajectories": {"t": {"name": "hover"}}, "cases": {"a": {}}}, "needs name and window_s"),
])
def test_bad_spec_is_refused_naming_the_field(spec, msg):
    with pytest.raises((study.StudyError, ValueError)) as exc:
        study.check_spec(spec)
    assert msg in str(exc.value)


def test_random_path_that_does_not_exist_is_refused():
    spec = {"trajectories": {"t": {"name": "hover", "window_s": [1, 2]}},
            "cases": {"a": {"disturbances": {}, "random": {"gusts.0.t_s": "window"}}}}
    with pytest.raises(study.StudyError, match="random gusts.0.t_s: no such field"):
        study.check_spec(spec)


def test_a_small_study_end_to_end(tmp_path):
    """Two seeds of a 5 m/s wind on a short hover: every flight in runs.csv, the report's
    verdict says the quaternion law's 69 mm beat the LQR's 130 mm (tests/control/
    test_disturbances.py has the closed forms)."""
    spec = study.check_spec({
        "airframe": "x500", "seeds": 2,
        "trajectories": {"hover": {"name": "hover", "kw": {"altitude_m": 10.0,
                                                            "start_on_ground": False},
                                   "duration_s": 8.0, "window_s": [1, 2]}},
        "cases": {"wind": {"disturbances": {"params": {"SIM_WIND_SPD": 5, "SIM_WIND_T": 1}},
                           "random": {"params.SIM_WIND_DIR": [0, 360]}}}})
    rows = study.run(spec, tmp_path / "cache", serial=True)
    assert len(rows) == 4 and {r["controller"] for r in rows} == {"quat", "lqr"}
    report = study.write_report(spec, rows, tmp_path, "python -m fc.lab.study x.yaml")
    text = report.read_text()
    assert "quat better" in text and (tmp_path / "hover_errors.png").stat().st_size > 0
    assert (tmp_path / "runs.csv").read_text().count("\n") == 5
    # a second run flies nothing (the sweep's results table has every flight)
    assert study.run(spec, tmp_path / "cache", serial=True) == rows
