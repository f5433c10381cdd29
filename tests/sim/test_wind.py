"""Wind and disturbance models (sim/wind.py, sim/disturbances.py) against closed forms:
Dryden spectra against the MIL-F-8785C transfer functions (scipy.signal.freqs), intensity
by altitude, the 1−cos gust, linear + quadratic drag, ArduPilot's wind vector and profile,
pulses, payload and motor changes, and the schedule's refusals."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from sim.disturbances import (
    WIND_INTERVAL_S,
    Disturbances,
    ModelError,
    Schedule,
    ScheduleError,
    parse_schedule,
)
from sim.quadrotor import ENV_SIZE, Quadrotor, make_state
from sim.wind import (
    FT,
    PROFILE_LINEAR,
    PROFILE_NONE,
    PROFILE_SQRT,
    W20_MODERATE_M_S,
    DrydenTurbulence,
    Gust,
    dryden_low_altitude,
    dryden_psd,
    profile_factor,
    steady_wind_ned,
)

# ------------------------------------------------------------------------------ Dryden


def _mil_tf(axis: str, sigma: float, scale: float, v: float):
    """MIL-F-8785C Dryden shaping filters as polynomials in s (written out independently)."""
    tau = scale / v
    if axis == "u":
        return [sigma * math.sqrt(2 * scale / (math.pi * v))], [tau, 1.0]
    k = sigma * math.sqrt(scale / (math.pi * v))
    return [k * math.sqrt(3) * tau, k], [tau * tau, 2 * tau, 1.0]


@pytest.mark.parametrize("axis", ["u", "v", "w"])
def test_dryden_psd_is_the_transfer_function_squared(axis):
    sigma, scale, v = 1.7, 40.0, 6.0
    w = np.logspace(-3, 2, 200)
    _, h = signal.freqs(*_mil_tf(axis, sigma, scale, v), worN=w)
    np.testing.assert_allclose(dryden_psd(w, sigma, scale, v, axis), np.abs(h) ** 2, rtol=1e-12)
    # and the one-sided PSD integrates to sigma^2 (the standard's normalisation)
    x = np.logspace(-6, 6, 200001)
    total = np.trapezoid(dryden_psd(x, sigma, scale, v, axis), x)
    assert total == pytest.approx(sigma**2, rel=2e-3)


def test_generated_turbulence_has_the_dryden_spectra():
    """2^18 samples at 100 Hz (L/V = 1 s for u, 0.5 s for v, 0.8 s for w): Welch's PSD in
    8 log bands 0.1..5 Hz within 15 % of |H(jω)|² (127 segments of 4096 averaged over the
    band's bins: the lowest band's 3 bins give ~5 % standard error, 3 sigma), the variance
    within 5 % of σ² (about 2600 time constants of data)."""
    dt, n, v = WIND_INTERVAL_S, 2**18, 5.0
    sigma, scale = np.array([1.2, 0.9, 0.6]), np.array([5.0, 2.5, 4.0])
    turb = DrydenTurbulence(dt, seed=11)
    x = np.array([turb.step(sigma, scale, v) for _ in range(n)])
    for i, axis in enumerate("uvw"):
        f, pxx = signal.welch(x[:, i], fs=1 / dt, nperseg=4096)
        _, h = signal.freqs(*_mil_tf(axis, sigma[i], scale[i], v), worN=2 * np.pi * f)
        expect = np.abs(h) ** 2 * 2 * np.pi  # Φ per rad/s -> per Hz (one-sided)
        edges = np.logspace(np.log10(0.1), np.log10(5.0), 9)
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = (f >= lo) & (f < hi)
            ratio = pxx[sel].mean() / expect[sel].mean()
            assert ratio == pytest.approx(1.0, abs=0.15), (axis, lo, hi, ratio)
        assert x[:, i].var() == pytest.approx(sigma[i] ** 2, rel=0.05)


def test_turbulence_is_seeded():
    a = DrydenTurbulence(0.01, seed=3)
    b = DrydenTurbulence(0.01, seed=3)
    c = DrydenTurbulence(0.01, seed=4)
    s, L = np.ones(3), np.full(3, 10.0)
    ra = [a.step(s, L, 5.0) for _ in range(3000)]
    assert ra == [b.step(s, L, 5.0) for _ in range(3000)]
    assert ra != [c.step(s, L, 5.0) for _ in range(3000)]


def test_low_altitude_intensity_and_scales():
    """MIL-F-8785C §3.7.2.3: σ_w = 0.1 W20, σ_u/σ_w = (0.177 + 0.000823 h)^-0.4,
    L_w = h, L_u = h (0.177 + 0.000823 h)^-1.2 (h in ft); at 1000 ft it is isotropic."""
    sigma, scale = dryden_low_altitude(1000 * FT, W20_MODERATE_M_S)
    np.testing.assert_allclose(sigma, 0.1 * W20_MODERATE_M_S, rtol=1e-12)
    np.testing.assert_allclose(scale, 1000 * FT, rtol=1e-12)
    sigma, scale = dryden_low_altitude(50 * FT, 10.0)
    k = 0.177 + 0.000823 * 50
    assert sigma[2] == pytest.approx(1.0)
    assert sigma[0] == sigma[1] == pytest.approx(1.0 / k**0.4)
    assert scale[2] == pytest.approx(50 * FT)
    assert scale[0] == scale[1] == pytest.approx(50 * FT / k**1.2)
    # below 10 ft the model's lower limit holds
    np.testing.assert_array_equal(dryden_low_altitude(0.5, 10.0)[1],
                                  dryden_low_altitude(10 * FT, 10.0)[1])


# -------------------------------------------------------------------------- steady, gust


def test_steady_wind_is_ardupilots_vector():
    """SIM_WIND_DIR is where the wind comes from: 270 (west) moves the air east; 180 (the
    default) north; SIM_WIND_DIR_Z = 90 is an updraft (−z NED)."""
    np.testing.assert_allclose(steady_wind_ned(4.0, 270.0, 0.0), [0, 4, 0], atol=1e-12)
    np.testing.assert_allclose(steady_wind_ned(4.0, 180.0, 0.0), [4, 0, 0], atol=1e-12)
    np.testing.assert_allclose(steady_wind_ned(4.0, 0.0, 90.0), [0, 0, -4], atol=1e-12)


def test_wind_profile():
    assert profile_factor(PROFILE_SQRT, 15.0, 60.0, 0.01, 5.0) == pytest.approx(0.5)
    assert profile_factor(PROFILE_SQRT, 80.0, 60.0, 0.01, 5.0) == 1.0
    assert profile_factor(PROFILE_SQRT, -1.0, 60.0, 0.01, 5.0) == 0.0
    assert profile_factor(PROFILE_NONE, 1.0, 60.0, 0.01, 5.0) == 1.0
    assert profile_factor(PROFILE_LINEAR, 160.0, 60.0, 0.01, 5.0) == pytest.approx(6.0 / 5.0)
    assert profile_factor(PROFILE_LINEAR, 0.0, 60.0, 0.1, 5.0) == 0.0  # never negative


def test_one_minus_cos_gust_shape():
    g = Gust(2.0, 1.5, (0.0, 3.0, 0.0))
    t = np.linspace(0.0, 5.0, 5001)
    f = np.array([g.factor(x) for x in t])
    assert f[t <= 2.0].max() == 0.0 and f[t >= 3.5].max() == 0.0
    assert f.max() == pytest.approx(1.0, abs=1e-6)
    assert t[f.argmax()] == pytest.approx(2.75, abs=1e-3)  # peak at t0 + T/2
    inside = (t > 2.0) & (t < 3.5)
    np.testing.assert_allclose(f[inside], 0.5 * (1 - np.cos(2 * np.pi * (t[inside] - 2.0) / 1.5)))
    # zero slope at both ends: the wind is continuous with its derivative
    assert abs(g.factor(2.001) / 0.001) < 0.02 and abs(g.factor(3.499) / 0.001) < 0.02
    ramp = Gust(2.0, 1.5, (1.0, 0.0, 0.0), hold=True)
    assert ramp.factor(2.75) == pytest.approx(0.5) and ramp.factor(10.0) == 1.0


def test_gust_reaches_the_plant_at_the_wind_rate():
    sched = parse_schedule({"gusts": [{"t_s": 0.1, "duration_s": 0.5,
                                       "amplitude_ned_m_s": [0.0, 0.0, -2.0]}]})
    from sim.airframe import load_airframe

    d = Disturbances(load_airframe("x500"), 1000, sched)
    x = make_state((0.0, 0.0, -10.0))
    seen = []
    for tick in range(1000):
        d.update(tick, x)
        seen.append(d.env[2])
    seen = np.array(seen)
    every = round(WIND_INTERVAL_S * 1000)
    for tick in range(0, 1000, every):  # sampled at 100 Hz, held in between
        want = -2.0 * sched.gusts[0].factor(tick / 1000)
        np.testing.assert_allclose(seen[tick:tick + every], want, atol=1e-12)
    assert seen.min() == pytest.approx(-2.0, abs=1e-3)
    assert not d.active and seen[-1] == 0.0  # the gust ended: still air, not stepped further


# --------------------------------------------------------------------------------- drag


def _drag_airframe(x500, lin=(0.3, 0.2, 0.1), quad=(0.05, 0.04, 0.08)):
    return dataclasses.replace(x500, drag_n_s_m=np.array(lin), drag_quad_n_s2_m2=np.array(quad))


def test_drag_force_is_linear_plus_quadratic_in_the_air_relative_velocity(x500):
    """Accelerometer (specific force) of a tilted body moving through wind, rotors off:
    −R diag(d + c|u|) u / m with u = Rᵀ(v − w) the body-frame airspeed."""
    from sim import quat

    af = _drag_airframe(x500)
    quad = Quadrotor(af)
    q = quat.from_euler(0.3, -0.2, 1.1)
    v, w = np.array([2.0, -1.0, 0.5]), np.array([-3.0, 4.0, 1.0])
    x = make_state((0.0, 0.0, -20.0), v, q)
    env = np.zeros(ENV_SIZE)
    env[0:3] = w
    r = quat.to_dcm(q)
    u = r.T @ (v - w)
    f_body = -(af.drag_n_s_m + af.drag_quad_n_s2_m2 * np.abs(u)) * u
    np.testing.assert_allclose(quad.specific_force_frd(x, np.zeros(4), env),
                               f_body / af.mass_kg, rtol=1e-12, atol=1e-14)


def test_drag_relaxes_to_the_wind_as_the_closed_form(x500):
    """Level body, rotors off, in a 6 m/s wind along x: m u' = −(d + c|u|) u with
    u = v − w, solved: u(t) = d u0 e^{−dt/m} / (d + c u0 (1 − e^{−dt/m}))."""
    af = _drag_airframe(x500)
    quad = Quadrotor(af)
    env = np.zeros(ENV_SIZE)
    env[0] = 6.0
    x = make_state((0.0, 0.0, -1000.0))
    d, c, m = af.drag_n_s_m[0], af.drag_quad_n_s2_m2[0], af.mass_kg
    u0 = -6.0
    for t in (1.0, 3.0, 8.0):
        y = quad.step_n(x, np.zeros(4), 0.001, round(t * 1000), env)
        e = math.exp(-d * t / m)
        # u0 < 0: |u| = −u, so the quadratic term flips sign in the closed form
        u = d * u0 * e / (d - c * u0 * (1 - e))
        assert y[3] - 6.0 == pytest.approx(u, rel=1e-7)


def test_terminal_velocity_with_quadratic_drag(x500):
    """Falling level with rotors off: m g = d v + c v², v = (−d + √(d² + 4 c m g)) / 2c."""
    af = _drag_airframe(x500)
    quad = Quadrotor(af)
    x = quad.step_n(make_state((0.0, 0.0, -5000.0)), np.zeros(4), 0.002, 60_000)
    d, c, mg = af.drag_n_s_m[2], af.drag_quad_n_s2_m2[2], af.mass_kg * af.gravity_m_s2
    assert x[5] == pytest.approx((-d + math.sqrt(d * d + 4 * c * mg)) / (2 * c), rel=1e-6)


def test_external_torque_impulse_gives_its_angular_momentum(x500):
    quad = Quadrotor(x500)
    env = np.zeros(ENV_SIZE)
    env[7] = -0.01  # about a principal axis: no gyroscopic coupling, I ω = τ T exactly
    x = quad.step_n(make_state((0.0, 0.0, -100.0)), np.zeros(4), 0.001, 50, env)
    np.testing.assert_allclose(x[10:13], [0.0, -0.01 * 0.05 / x500.inertia_kg_m2[1, 1], 0.0],
                               rtol=1e-12, atol=1e-15)


def test_bad_env_is_refused(x500):
    env = np.zeros(ENV_SIZE)
    env[1] = math.nan
    with pytest.raises(ValueError, match="environment"):
        Quadrotor(x500).step(make_state(), np.zeros(4), 0.001, env)
    with pytest.raises(ValueError, match="env must have shape"):
        Quadrotor(x500).step(make_state(), np.zeros(4), 0.001, np.zeros(3))


def test_motor_efficiency_scales_that_motors_thrust_and_torque(x500):
    x = make_state(rotor_rad_s=(600.0,) * 4)
    t_full, _ = Quadrotor(x500).forces_torques(x)
    t_half, tau = Quadrotor(x500, motor_efficiency=(0.5, 1, 1, 1)).forces_torques(x)
    k = x500.k_thrust * 600.0**2
    assert t_half == pytest.approx(t_full - 0.5 * k)
    # motor 1 is front-right: half its thrust gone rolls right (+x) and pitches down (−y)
    assert tau[0] == pytest.approx(0.5 * k * x500.rotor_pos_frd_m[0, 1])
    assert tau[1] == pytest.approx(-0.5 * k * x500.rotor_pos_frd_m[0, 0])


# ----------------------------------------------------------------------------- schedule


def test_schedule_round_trip():
    s = parse_schedule({
        "seed": 4, "params": {"SIM_WIND_SPD": 5},
        "gusts": [{"t_s": 1, "duration_s": 2, "amplitude_ned_m_s": [0, 1, 0]}],
        "impulses": [{"t_s": 3, "duration_s": 0.1, "torque_frd_nm": [0.1, 0, 0]}],
        "payload": [{"t_s": 4, "mass_kg": 0.4, "inertia_kg_m2": [0.001, 0.001, 0.002]}],
        "motors": [{"t_s": 5, "motor": 2, "efficiency": 0.7}],
        "model_error": {"mass": 1.2}})
    assert s.seed == 4 and s.params == {"SIM_WIND_SPD": 5.0}
    assert s.gusts[0].amplitude_ned_m_s == (0.0, 1.0, 0.0)
    assert s.impulses[0].force_ned_n == (0.0, 0.0, 0.0)
    assert s.payload[0].inertia_kg_m2[2][2] == 0.002
    assert s.motors[0].motor == 2 and s.model_error == ModelError(mass=1.2)
    assert parse_schedule(None) == Schedule() and parse_schedule(s) is s


@pytest.mark.parametrize("data, field", [
    ({"gust": []}, "disturbances: unknown field(s) ['gust']"),
    ({"seed": -1}, "disturbances.seed"),
    ({"seed": 1.5}, "disturbances.seed"),
    ({"gusts": [{"t_s": 1, "duration_s": -1, "amplitude_ned_m_s": [0, 0, 0]}]},
     "disturbances.gusts[0].duration_s: must be > 0"),
    ({"gusts": [{}, {"t_s": 1}]}, "disturbances.gusts[0]: missing field(s)"),
    ({"gusts": [{"t_s": 1, "duration_s": 1, "amplitude_ned_m_s": [0, 0]}]},
     "disturbances.gusts[0].amplitude_ned_m_s: must be 3 numbers"),
    ({"gusts": [{"t_s": 1, "duration_s": 1, "amplitude_ned_m_s": [0, "x", 0]}]},
     "disturbances.gusts[0].amplitude_ned_m_s[1]: must be a number"),
    ({"impulses": [{"t_s": float("nan"), "duration_s": 1, "force_ned_n": [0, 0, 0]}]},
     "disturbances.impulses[0].t_s: must be finite"),
    ({"impulses": [{"t_s": 1, "duration_s": 1}]}, "disturbances.impulses[0]: needs"),
    ({"motors": [{"t_s": 1, "motor": 5, "efficiency": 0.5}]}, "disturbances.motors[0].motor"),
    ({"motors": [{"t_s": 1, "motor": 1, "efficiency": 1.5}]},
     "disturbances.motors[0].efficiency: must be in [0, 1]"),
    ({"model_error": {"mass": 0}}, "disturbances.model_error.mass: must be > 0"),
    ({"model_error": {"k_t": 1}}, "disturbances.model_error: unknown field(s) ['k_t']"),
    ({"params": {"MPC_XY_CRUISE": 3}}, "disturbances.params.MPC_XY_CRUISE: only simulator"),
    ({"params": {"SIM_WIND_SPD": float("inf")}},
     "disturbances.params.SIM_WIND_SPD: must be finite"),
    ({"payload": [{"t_s": 1, "mass_kg": 1, "inertia_kg_m2": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}]},
     "disturbances.payload[0].inertia_kg_m2: must be symmetric"),
    ("wind", "disturbances: must be a table"),
])
def test_schedule_errors_name_the_field(data, field):
    with pytest.raises(ScheduleError) as exc:
        parse_schedule(data)
    assert field in str(exc.value)


def test_schedule_params_are_checked_by_the_parameter_table():
    from fc.params import BASE_PARAMS, ParamStore

    store = ParamStore(BASE_PARAMS)
    with pytest.raises(ScheduleError, match=r"params\.SIM_WIND_SPD: .*outside"):
        parse_schedule({"params": {"SIM_WIND_SPD": 80}}, check_param=store.check)
    with pytest.raises(ScheduleError, match=r"params\.SIM_NOPE: unknown parameter"):
        parse_schedule({"params": {"SIM_NOPE": 1}}, check_param=store.check)


def test_payload_that_leaves_no_mass_is_refused(x500):
    s = parse_schedule({"payload": [{"t_s": 1, "mass_kg": -3.0}]})
    with pytest.raises(ScheduleError, match=r"disturbances.payload\[0\]: .*mass_kg must be > 0"):
        s.check_airframe(x500)


def test_pulses_switch_on_whole_ticks(x500):
    s = parse_schedule({"impulses": [{"t_s": 0.0104, "duration_s": 0.0052,
                                      "force_ned_n": [1, 2, 3]}]})
    d = Disturbances(x500, 1000, s)
    x = make_state((0.0, 0.0, -10.0))
    on = []
    for tick in range(30):
        d.update(tick, x)
        on.append(d.env[3:6].copy())
    on = np.array(on)
    assert [t for t in range(30) if on[t].any()] == list(range(11, 16))  # ceil, 5 ticks
    np.testing.assert_array_equal(on[11], [1, 2, 3])


def test_shove_param_is_a_body_acceleration_then_resets(x500):
    from sim import quat

    d = Disturbances(x500, 1000)
    reset = []
    d.on_param_done = reset.append
    for name, v in (("SIM_SHOVE_X", 2.0), ("SIM_SHOVE_TIME", 20)):
        d.set_param(name, v)
    q = quat.from_euler(0.0, 0.0, math.pi / 2)  # nose east: body x is east
    x = make_state((0.0, 0.0, -10.0), quat=q)
    forces = []
    for tick in range(25):
        d.update(tick, x)
        forces.append(d.env[3:6].copy())
    np.testing.assert_allclose(forces[0], [0.0, 2.0 * x500.mass_kg, 0.0], atol=1e-12)
    assert sum(f.any() for f in forces) == 20 and reset == ["SIM_SHOVE_TIME"]


def test_engine_fail_mask(x500):
    d = Disturbances(x500, 1000)
    d.set_param("SIM_ENGINE_MUL", 0.6)
    np.testing.assert_array_equal(d.motor_efficiency, 1.0)
    d.set_param("SIM_ENGINE_FAIL", 0b0101)
    np.testing.assert_array_equal(d.motor_efficiency, [0.6, 1, 0.6, 1])
    assert d.plant_changed
    np.testing.assert_array_equal(d.make_plant().motor_efficiency, [0.6, 1, 0.6, 1])
