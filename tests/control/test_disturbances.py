"""Both laws under disturbances, through fc.lab.flight.fly_trajectory: a hover in steady wind
settles with the bounded error the law's structure predicts (neither law has an integrator:
the error is the disturbance force over the position stiffness), a payload and a mass
mismatch give the closed-form height errors, a torque impulse is rejected, and still air
is bit for bit the flight without a disturbance schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fc.control import LqrController
from fc.control.lqr import hover_model
from fc.lab.flight import fly_trajectory as fly
from fc.lab.trajectories import Hover
from fc.params import ParamError
from sim.disturbances import ScheduleError

HOVER = Hover(altitude_m=10.0, start_on_ground=False, duration_s=12.0)
WIND = {"SIM_WIND_SPD": 5.0, "SIM_WIND_DIR": 180.0, "SIM_WIND_T": 1}  # air moves north


def settled_error(log, t0_s: float = 8.0) -> np.ndarray:
    """Mean position error over the last seconds, and check it has settled (< 1 mm spread)."""
    sel = log.t_s >= t0_s
    e = log.state[sel, 0:3] - log.sp_pos_ned_m[sel]
    assert np.ptp(e, axis=0).max() < 1e-3, "not settled"
    return e.mean(axis=0)


def test_quaternion_law_in_steady_wind_settles_at_drag_over_kp(x500):
    """Quaternion law: horizontal force = K_p,trs e, so e = d W / K_p,trs (0.25 N s/m × 5 m/s
    / 18 N/m = 69 mm); the tilt of ~4° moves a little of the body's z drag into x (<0.5 %)."""
    log = fly(x500, "quat", HOVER, disturbances={"params": WIND})
    e = settled_error(log)
    kp = x500.controller["quat"]["kp_trs"]
    assert e[0] == pytest.approx(x500.drag_n_s_m[0] * 5.0 / kp, rel=0.01)
    assert abs(e[1]) < 1e-4 and abs(e[2]) < 5e-3


def test_lqr_in_steady_wind_settles_at_its_linear_models_equilibrium(x500):
    """Euler-LQR: the hover model with a constant force F on v_x settles at
    x = −(A − BK)⁻¹ E F/m; its x component is the error flown."""
    log = fly(x500, "lqr", HOVER, disturbances={"params": WIND})
    e = settled_error(log)
    ctrl = LqrController(x500, x500.controller["lqr"])
    a, b = hover_model(x500.mass_kg, x500.inertia_kg_m2, x500.gravity_m_s2)
    dist = np.zeros(12)
    dist[3] = x500.drag_n_s_m[0] * 5.0 / x500.mass_kg
    x_ss = -np.linalg.solve(a - b @ ctrl.K, dist)
    assert e[0] == pytest.approx(x_ss[0], rel=0.02)
    assert abs(e[1]) < 1e-4


def test_wind_change_from_the_parameter_table_reaches_the_vehicle_through_sim_wind_tc(x500):
    """SIM_WIND_SPD set mid-flight (as a ground station does) acts through the first-order
    lag of SIM_WIND_TC = 5 s: after one time constant the wind is 63 % there."""
    seen = {}

    def set_wind(sim):
        sim.fc.params.set("SIM_WIND_T", 1)
        sim.fc.params.set("SIM_WIND_SPD", 4.0)

    def look(sim):
        seen[round(sim.time_s, 3)] = sim.disturbances.wind_ned_m_s[0]

    fly(x500, "quat", HOVER, 7.1, events={1.0: set_wind, 6.02: look})
    assert seen[6.02] == pytest.approx(4.0 * (1 - math.exp(-5.0 / 5.0)), rel=0.01)


def test_payload_step_sags_by_weight_over_kp_z(x500):
    """+20 % mass at 2 s: the law's thrust lacks 0.2 m g, so it settles 0.2 m g / K_p,z low."""
    log = fly(x500, "quat", HOVER, disturbances={"payload": [{"t_s": 2.0, "mass_kg": 0.4}]})
    e = settled_error(log, 9.0)
    kpz = x500.controller["quat"]["kp_trs_z"]
    assert e[2] == pytest.approx(0.4 * x500.gravity_m_s2 / kpz, rel=0.01)  # +z NED: below


def test_model_error_in_mass_climbs_by_the_feed_forward_excess(x500):
    """The controller believes m = 1.2 m: its feed-forward m g is 0.2 m g too much, so it
    hovers 0.2 m g / K_p,z above the target."""
    log = fly(x500, "quat", HOVER, disturbances={"model_error": {"mass": 1.2}})
    e = settled_error(log)
    kpz = x500.controller["quat"]["kp_trs_z"]
    assert e[2] == pytest.approx(-0.2 * x500.mass_kg * x500.gravity_m_s2 / kpz, rel=0.01)


@pytest.mark.parametrize("ctrl", ["quat", "lqr"])
def test_torque_impulse_is_rejected(x500, ctrl):
    log = fly(x500, ctrl, HOVER, 8.0, disturbances={
        "impulses": [{"t_s": 2.0, "duration_s": 0.1, "torque_frd_nm": [0.3, 0.0, 0.0]}]})
    after = log.t_s > 2.0
    q = log.state[after, 6:10]
    roll = np.degrees(np.arctan2(2 * (q[:, 0] * q[:, 1] + q[:, 2] * q[:, 3]),
                                 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2)))
    assert roll.max() > 2.0  # it was hit (0.3 N m for 0.1 s: 2.6-4 degrees)
    assert abs(roll[-1]) < 0.1 and "crashed" not in log.meta  # and recovered
    e = log.state[-1, 0:3] - log.sp_pos_ned_m[-1]
    assert np.linalg.norm(e) < 0.05


def test_still_air_is_the_flight_without_a_schedule(x500):
    base = fly(x500, "quat", "square", 6.0)
    for sched in ({}, {"params": {"SIM_WIND_SPD": 0.0, "SIM_WIND_TURB": 0.0}},
                  {"model_error": {"mass": 1.0}}):
        log = fly(x500, "quat", "square", 6.0, disturbances=sched)
        assert np.array_equal(log.state, base.state), sched


def test_bad_schedule_is_refused_before_anything_flies(x500):
    flown = []
    with pytest.raises(ScheduleError, match=r"disturbances.params.SIM_WIND_SPD: .*outside"):
        fly(x500, "quat", HOVER, disturbances={"params": {"SIM_WIND_SPD": 500.0}},
            progress=flown.append)
    with pytest.raises(ScheduleError, match=r"disturbances.gusts\[0\].t_s: must be a number"):
        fly(x500, "quat", HOVER, disturbances={"gusts": [
            {"t_s": "soon", "duration_s": 1, "amplitude_ned_m_s": [0, 0, 0]}]},
            progress=flown.append)
    assert flown == []


def test_wind_parameters_are_refused_like_any_parameter(x500):
    from fc.params import ParamStore, build_specs

    store = ParamStore(build_specs(x500))
    for name, value in (("SIM_WIND_SPD", math.nan), ("SIM_WIND_DIR", 400.0),
                        ("SIM_WIND_T", 1.5), ("SIM_ENGINE_MUL", -0.1)):
        with pytest.raises(ParamError):
            store.set(name, value)
        assert store[name] == store.spec(name).default
