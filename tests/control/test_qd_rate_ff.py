"""The quaternion law's q_d rate feed-forward, thesis eq. 3.25 as written
(``λ̇_e = Ω − 2 d/dt ln q_d``; QC_QD_RATE_FF = 1), against the default (yaw rate only)."""

from __future__ import annotations

import numpy as np
import pytest

from fc.control import QuaternionController, Setpoint
from fc.control.quaternion import TARGET
from fc.lab.analysis import metrics
from fc.lab.flight import fly_trajectory
from sim.layout import span


def test_feed_forward_is_the_rate_of_q_d_over_the_position_period(x500):
    """Two position runs 10 ms apart whose thrust axis turns: the held ω_d is
    2 ln(q_d1* q_d2) / dt; with the default 0 it is the yaw rate only."""
    from sim.quadrotor import make_state
    from sim.quat import conjugate, log_vector, multiply

    x = make_state((0.0, 0.0, -10.0), rotor_rad_s=(x500.hover_rotor_speed_rad_s,) * 4)
    for ff in (0.0, 1.0):
        c = QuaternionController(x500, {**x500.controller["quat"], "qd_rate_ff": ff})
        c.position_period_s = 0.01
        c.reset(x)
        c.update_position(x, Setpoint(pos_ned_m=[0.0, 0.0, -10.0], acc_ned_m_s2=[1.0, 0, 0],
                                      yaw_rad=0.0, yaw_rate_rad_s=0.2))
        q1 = c.update_attitude(x).q_target.copy()
        c.update_position(x, Setpoint(pos_ned_m=[0.0, 0.0, -10.0], acc_ned_m_s2=[1.0, 0.1, 0],
                                      yaw_rad=0.002, yaw_rate_rad_s=0.2))
        q2 = c.update_attitude(x).q_target.copy()
        dq = multiply(conjugate(q1), q2)
        want = log_vector(dq) / 0.01 if ff else np.array([0.0, 0.0, 0.2])
        got = c._tgt[span(TARGET, "rate_d_rad_s")]
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_feed_forward_makes_the_attitude_follow_its_target(x500):
    """x500 on the circle: with q_d's rate fed forward the law's attitude error against
    its own target falls from 1.8° to 0.18° RMS (measured; bound: 5x)."""
    off = metrics(fly_trajectory(x500, "quat", "circle", 10.0))
    on = metrics(fly_trajectory(x500, "quat", "circle", 10.0, gains={"qd_rate_ff": 1.0}))
    assert on["rms_att_err_deg"] < off["rms_att_err_deg"] / 5.0
    assert on["max_att_err_deg"] < off["max_att_err_deg"] / 2.0
    assert not on["crashed"]


@pytest.mark.parametrize("ff", [0.0, 1.0])
def test_position_rate_reaches_the_law(x500, ff):
    """The flight controller tells the law its position period (FC_POS_RATE)."""
    from fc.lab.flight import fly_trajectory as fly

    seen = []
    fly(x500, "quat", "hover", 0.05, rates={"FC_POS_RATE": 50}, gains={"qd_rate_ff": ff},
        on_sim=lambda sim: seen.append(sim.fc.controller.position_period_s))
    assert seen == [pytest.approx(0.02)]
