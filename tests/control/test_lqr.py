"""Euler-LQR (thesis 3.2): K against python-control and closed forms, the exact split of
the law over the two loops, the Euler-Lagrange terms, and the pitch ±90° singularity."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from fc.control import LqrController, Setpoint
from fc.control.lqr import euler_lagrange_terms, lqr_gain, torque_limits_nm
from sim.quadrotor import make_state
from sim.quat import from_euler, to_euler


def documented_model(m, inertia, g):
    """A, B exactly as the module docstring writes them (built independently here)."""
    z3, i3 = np.zeros((3, 3)), np.eye(3)
    gmat = np.array([[0.0, -g, 0.0], [g, 0.0, 0.0], [0.0, 0.0, 0.0]])
    a = np.block([[z3, i3, z3, z3], [z3, z3, gmat, z3], [z3, z3, z3, i3], [z3, z3, z3, z3]])
    b = np.zeros((12, 4))
    b[3:6, 0] = -np.array([0.0, 0.0, 1.0]) / m
    b[9:12, 1:4] = np.linalg.inv(inertia)
    return a, b


@pytest.mark.parametrize("name", ["thesis", "x500"])
def test_gain_is_control_lqr_on_the_documented_model(request, name):
    af = request.getfixturevalue(name)
    c = LqrController(af)
    a, b = documented_model(af.mass_kg, np.asarray(af.inertia_kg_m2), af.gravity_m_s2)
    np.testing.assert_array_equal(c.A, a)
    np.testing.assert_array_equal(c.B, b)
    k, _, _ = control.lqr(a, b, c.Q, c.R)
    np.testing.assert_allclose(c.K, k, rtol=1e-10, atol=1e-12)
    eig = np.linalg.eigvals(a - b @ c.K)
    assert np.all(eig.real < -1e-3)


def test_scalar_case_is_sqrt_q_over_r():
    for q, r in ((1.0, 1.0), (4.0, 0.25), (10.0, 3.0)):
        k = lqr_gain(np.zeros((1, 1)), np.ones((1, 1)), np.array([[q]]), np.array([[r]]))
        assert k[0, 0] == pytest.approx(math.sqrt(q / r), rel=1e-12)


def test_vertical_and_yaw_channels_match_double_integrator_closed_form(x500):
    """z'' = −δT/m and ψ'' = u_ψ/I_zz are decoupled double integrators:
    K = sign(b) [√(q1/r), √(q2/r + 2√(q1/r)/|b|)]."""
    c = LqrController(x500)
    g = c.gains
    m, izz = x500.mass_kg, x500.inertia_kg_m2[2, 2]
    k = c.K
    kz = math.sqrt(g["q_z"] / g["r_thrust"])
    assert k[0, 2] == pytest.approx(-kz, rel=1e-9)
    assert k[0, 5] == pytest.approx(-math.sqrt(g["q_vz"] / g["r_thrust"] + 2 * m * kz), rel=1e-9)
    ky = math.sqrt(g["q_yaw"] / g["r_yaw"])
    assert k[3, 8] == pytest.approx(ky, rel=1e-9)
    assert k[3, 11] == pytest.approx(math.sqrt(g["q_yawrate"] / g["r_yaw"] + 2 * izz * ky),
                                     rel=1e-9)  # fmt: skip


def test_set_gains_recomputes_k(x500):
    c = LqrController(x500)
    k0 = c.K
    c.set_gains({"q_xy": 40.0, "r_tilt": 2.0})
    k, _, _ = control.lqr(c.A, c.B, c.Q, c.R)
    np.testing.assert_allclose(c.K, k, rtol=1e-10, atol=1e-12)
    assert not np.allclose(c.K, k0)
    with pytest.raises(ValueError, match="outside"):
        c.set_gains({"r_tilt": -1.0})
    with pytest.raises(ValueError, match="unknown gain"):
        c.set_gains({"q_pos": 1.0})


def _w(phi, th):
    return np.array([[1, 0, -math.sin(th)],
                     [0, math.cos(phi), math.sin(phi) * math.cos(th)],
                     [0, -math.sin(phi), math.cos(phi) * math.cos(th)]])  # fmt: skip


def _reference_output(c, af, x, sp):
    """The monolithic law u = u_ff − K (x − x_ref) and the Euler-Lagrange maps, in numpy,
    with the body torque in its rigid-body form I (W η'' + Ẇ η') + ω × I ω."""
    m, g = af.mass_kg, af.gravity_m_s2
    inertia = np.asarray(af.inertia_kg_m2)
    eta = np.asarray(to_euler(x[6:10]))
    phi, th, psi = eta
    rz = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
    ep, ev = x[0:3] - sp.pos_ned_m, x[3:6] - sp.vel_ned_m_s
    a = sp.acc_ned_m_s2
    ah = rz @ a[:2]
    fz = g - a[2]
    eta_ref = np.array([math.atan2(ah[1], math.hypot(ah[0], fz)), math.atan2(-ah[0], fz),
                        sp.yaw_rad])  # fmt: skip
    etad_ref = np.array([0.0, 0.0, sp.yaw_rate_rad_s])
    w = _w(phi, th)
    eta_d = np.linalg.solve(w, x[10:13])
    e_eta = (eta - eta_ref + math.pi) % (2 * math.pi) - math.pi
    err = np.concatenate([rz @ ep[:2], [ep[2]], rz @ ev[:2], [ev[2]], e_eta, eta_d - etad_ref])
    u = np.array([-m * a[2], 0, 0, 0]) - c.K @ err
    eta_dd = np.linalg.solve(inertia, u[1:])
    h = 1e-6
    wdot = _w(phi + h * eta_d[0], th + h * eta_d[1]) - _w(phi - h * eta_d[0], th - h * eta_d[1])
    wdot /= 2 * h
    om = x[10:13]
    tau = inertia @ (w @ eta_dd + wdot @ eta_d) + np.cross(om, inertia @ om)
    thrust = (m * g + u[0]) / max(math.cos(phi) * math.cos(th), 0.5)
    return thrust, tau


def test_split_over_two_loops_is_the_monolithic_law(x500):
    rng = np.random.default_rng(3)
    c = LqrController(x500, {"tilt_max": 170.0})  # the tilt limit is an output clamp, off here
    for _ in range(50):
        q = from_euler(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-math.pi, math.pi))
        x = make_state(pos_ned_m=rng.normal(size=3) + (0, 0, -5), vel_ned_m_s=rng.normal(size=3),
                       quat=q, rate_frd_rad_s=rng.normal(size=3) * 0.5)  # fmt: skip
        sp = Setpoint.position(rng.normal(size=3) + (0, 0, -5), rng.normal(size=3),
                               rng.normal(size=3), yaw_rad=rng.uniform(-math.pi, math.pi),
                               yaw_rate_rad_s=rng.normal())  # fmt: skip
        c.update_position(x, sp)  # position loop ...
        out = c.update_attitude(x)  # ... then attitude loop on the same state
        thrust, tau = _reference_output(c, x500, x, sp)
        lim = torque_limits_nm(x500)
        np.testing.assert_allclose(out.torque_frd_nm, np.clip(tau, -lim, lim), rtol=1e-6,
                                   atol=1e-7)  # fmt: skip
        assert out.thrust_n == pytest.approx(min(max(thrust, 0.0), x500.max_thrust_n), rel=1e-9)


def test_coriolis_matches_the_lagrangian(x500):
    """C(η, η')η' = 𝕀'η' − ½ ∂_η(η'ᵀ 𝕀 η') (eq. 2.9), by finite differences of 𝕀 = WᵀIW."""
    inertia = np.diag([0.02, 0.03, 0.05]) + 0.002 * (np.ones((3, 3)) - np.eye(3))
    rng = np.random.default_rng(5)

    def jmat(e):
        w = _w(e[0], e[1])
        return w.T @ inertia @ w

    for _ in range(20):
        eta = rng.uniform(-1.2, 1.2, 3)
        eta_d = rng.normal(size=3)
        _, _, j, c = euler_lagrange_terms(eta, eta_d, inertia, 0.01)
        np.testing.assert_allclose(j, jmat(eta), rtol=1e-12)
        h = 1e-6
        jdot = (jmat(eta + h * eta_d) - jmat(eta - h * eta_d)) / (2 * h)
        grad = np.array([(eta_d @ jmat(eta + h * ei) @ eta_d - eta_d @ jmat(eta - h * ei) @ eta_d)
                         / (2 * h) for ei in np.eye(3)])  # fmt: skip
        np.testing.assert_allclose(c @ eta_d, jdot @ eta_d - 0.5 * grad, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("pitch_deg", [85.0, 89.9, 90.0, -90.0, 95.0])
def test_pitch_90_reports_singularity_and_stays_finite(x500, pitch_deg):
    c = LqrController(x500)
    level = make_state(pos_ned_m=(0, 0, -10))
    c.reset(level)
    sp = Setpoint.position((0.0, 0.0, -10.0), yaw_rad=0.0)
    assert not c.update(level, sp).singular
    q = from_euler(0.3, math.radians(pitch_deg), -0.4)
    x = make_state(pos_ned_m=(0, 0, -10), quat=q, rate_frd_rad_s=(2.0, -3.0, 1.5))
    for target in (sp, Setpoint.attitude(q, 15.0, (0.0, 2.0, 0.0))):
        out = c.update(x, target)
        assert out.singular
        assert np.all(np.isfinite(out.torque_frd_nm)) and math.isfinite(out.thrust_n)
        assert np.all(np.abs(out.torque_frd_nm) <= torque_limits_nm(x500) + 1e-12)
    assert c.status_text is not None and "singularity" in c.status_text
    c.status_text = None
    out = c.update(level, sp)
    assert not out.singular and "cleared" in c.status_text


def test_tilt_limit_bounds_the_position_loop_attitude(x500):
    c = LqrController(x500)
    x = make_state(pos_ned_m=(0.0, 0.0, -10.0))
    out = c.update(x, Setpoint.position((40.0, -30.0, -10.0), yaw_rad=0.0))
    qt = out.q_target
    tilt = math.degrees(math.acos(1.0 - 2.0 * (qt[1] ** 2 + qt[2] ** 2)))
    assert 45.0 < tilt <= 60.0 + 1e-9  # |(φ, θ)| scaled to 60°; the tilt acos(cφ cθ) is below
    free = LqrController(x500, {"tilt_max": 170.0}).update(
        x, Setpoint.position((40.0, -30.0, -10.0), yaw_rad=0.0)
    )
    assert np.abs(free.torque_frd_nm).max() >= np.abs(out.torque_frd_nm).max()
