"""Body-rate mode (Setpoint.rates): both laws' rate loop against its closed form.

The rigid body is integrated here (I ω' = τ − ω × I ω, RK4, the law's torque held over each
1 ms step as a 1 kHz attitude loop would), independent of the plant. The laws cancel the
gyroscopic term and feed back the rate error with their own rate gain K, so each axis of
the (diagonal) inertia is first order: ω_i(t) = ω_d,i (1 − exp(−t K_i / I_ii)), with
K = K_d,rot for the quaternion law and K = K_LQR[1:4, 9:12] for the LQR (docs/CONTROL.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fc.control import LqrController, QuaternionController, Setpoint, SetpointError
from fc.control.lqr import torque_limits_nm
from fc.control.setpoint import MODE_RATE
from sim.quadrotor import make_state
from sim.quat import from_euler
from tests.control.test_quaternion import _rigid_rk4

DT_S = 0.001


def rate_gains(ctrl) -> np.ndarray:
    """The per-axis rate gain K_i [N m s/rad] the law documents for rate mode."""
    if isinstance(ctrl, QuaternionController):
        g = ctrl.gains
        return np.array([g["kd_rot"], g["kd_rot"], g["kd_rot_z"]])
    k_w = ctrl.K[1:4, 9:12]
    off = k_w - np.diag(np.diag(k_w))
    assert np.abs(off).max() <= 1e-9 * np.abs(k_w).max()  # decoupled axes: diagonal
    return np.diag(k_w).copy()


@pytest.mark.parametrize("law", [QuaternionController, LqrController])
@pytest.mark.parametrize("frame", ["x500", "thesis"])
def test_rate_step_is_first_order_with_time_constant_i_over_k(law, frame, request):
    af = request.getfixturevalue(frame)
    ctrl = law(af)
    inertia = np.asarray(af.inertia_kg_m2, float)
    k = rate_gains(ctrl)
    tau_s = np.diag(inertia) / k
    # small enough that the LQR's torque clip (the rotors' authority) is not reached
    w_d = np.array([0.6, -0.4, 0.3])
    w_d = np.sign(w_d) * np.minimum(np.abs(w_d), 0.5 * torque_limits_nm(af) / k)
    q = np.asarray(from_euler(0.3, -0.2, 1.0))  # any attitude: no attitude error in rate mode
    w = np.zeros(3)
    sp = Setpoint.rates(w_d, af.mass_kg * af.gravity_m_s2)
    state = make_state(pos_ned_m=(0, 0, -5), quat=q, rate_frd_rad_s=w)
    ctrl.reset(state)
    ctrl.update_position(state, sp)
    t_end = 4.0 * tau_s.max()
    n = round(t_end / DT_S)
    worst = 0.0
    for i in range(1, n + 1):
        state = make_state(pos_ned_m=(0, 0, -5), quat=q, rate_frd_rad_s=w)
        out = ctrl.update_attitude(state)
        assert out.thrust_n == pytest.approx(af.mass_kg * af.gravity_m_s2)
        np.testing.assert_allclose(out.q_target, q)  # the attitude now: nothing to track
        q, w = _rigid_rk4(q, w, np.asarray(out.torque_frd_nm, float), inertia, DT_S)
        expected = w_d * (1.0 - np.exp(-i * DT_S / tau_s))
        worst = max(worst, float(np.abs(w - expected).max()))
    # ZOH of a first-order loop at dt << tau: error ~ |w_d| dt / (2 tau) at most
    assert worst < 0.6 * float(np.abs(w_d).max()) * DT_S / tau_s.min() + 1e-6
    np.testing.assert_allclose(w, w_d * (1.0 - np.exp(-n * DT_S / tau_s)), atol=2e-3)


@pytest.mark.parametrize("law", [QuaternionController, LqrController])
def test_rate_mode_torque_is_gyroscopic_only_at_the_demanded_rate(law, x500):
    """ω = ω_d: no rate error, no attitude term, whatever the attitude (a flip's 90° pitch
    too): the torque is exactly ω × I ω, and the LQR reports no Euler singularity."""
    ctrl = law(x500)
    inertia = np.asarray(x500.inertia_kg_m2, float)
    w = np.array([2.0, -1.0, 0.5])
    for pitch in (0.0, 0.7, math.pi / 2, 2.5):
        x = make_state(quat=from_euler(0.4, pitch, -1.0), rate_frd_rad_s=w)
        ctrl.reset(x)
        ctrl.update_position(x, Setpoint.rates(w, 5.0))
        out = ctrl.update_attitude(x)
        np.testing.assert_allclose(out.torque_frd_nm, np.cross(w, inertia @ w), atol=1e-12)
        assert out.thrust_n == 5.0 and not out.singular


def test_rate_setpoint_rules():
    sp = Setpoint.rates((0.1, 0.2, 0.3), 4.0)
    assert sp.classify() == MODE_RATE and sp.is_rate and not sp.is_attitude
    for kw, word in (
        (dict(rate_frd_rad_s=(0.1, 0.2, 0.3)), "thrust_n"),  # rates without thrust
        (dict(thrust_n=4.0), "rate_frd_rad_s"),  # thrust alone
        (dict(rate_frd_rad_s=(0.1, math.nan, 0.3), thrust_n=4.0), "all 3"),
        (dict(rate_frd_rad_s=(0.1, 0.2, 0.3), thrust_n=-1.0), ">= 0"),
        (dict(rate_frd_rad_s=(0.1, 0.2, 0.3), thrust_n=4.0, yaw_rad=0.0), "yaw_rad"),
        (dict(rate_frd_rad_s=(0.1, 0.2, 0.3), thrust_n=4.0, vel_ned_m_s=(0, 0, 0)), "vel_ned"),
    ):
        with pytest.raises(SetpointError, match=word):
            Setpoint(**kw).validate()
