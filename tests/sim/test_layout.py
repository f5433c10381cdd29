"""The packed-vector layouts (sim/layout.py): built from widths, and agreeing where they meet.

Every kernel reads its arrays through a layout; these tests check the layouts against the
code that fills the arrays (``make_state``, ``pack_params``, the controllers' constructors)
and against each other where one module's array is read by another.
"""

from __future__ import annotations

import numpy as np
import pytest

from fc.control import lqr, quaternion, setpoint
from fc.control.base import rotor_thrust_n
from fc.estimator import ekf
from sim import quadrotor, sensors
from sim.airframe import load_airframe
from sim.layout import ENV, IMU, STATE, STATE_SLICES, fields, layout, span, width
from sim.quadrotor import Quadrotor, make_state, pack_params

ALL = {
    "state": STATE,
    "plant params": quadrotor._P,
    "reference": setpoint.REF,
    "lqr params": lqr.PARAMS,
    "lqr target": lqr.TARGET,
    "lqr model x": lqr.X,
    "lqr model u": lqr.U,
    "quat gains": quaternion.GAINS,
    "quat target": quaternion.TARGET,
    "env": ENV,
    "imu": IMU,
    "imu config": sensors._CFG,
    "ekf nominal": ekf.NOM,
    "ekf error state": ekf.ERR,
    "ekf predict accumulators": ekf.ACC,
    "ekf gps history": ekf.HIST,
}


@pytest.mark.parametrize("name", sorted(ALL))
def test_offsets_are_contiguous_and_size_is_the_sum(name):
    lay = ALL[name]
    at = 0
    for f in fields(lay):
        assert getattr(lay, f) == at, (name, f)
        at += width(lay, f)
    assert lay.size == at == sum(type(lay).widths.values())


def test_layout_refuses_bad_declarations():
    with pytest.raises(ValueError, match="size"):
        layout("Bad", size=3)
    with pytest.raises(ValueError, match="width"):
        layout("Bad", a=0)
    with pytest.raises(ValueError, match="width"):
        layout("Bad", a=1.5)
    assert layout("L", a=2, b=3) == (0, 2, 5)
    assert span(layout("L", a=2, b=3), "b") == slice(2, 5)


def test_state_is_where_make_state_puts_each_field():
    x = make_state(pos_ned_m=(1, 2, 3), vel_ned_m_s=(4, 5, 6), quat=(1, 0, 0, 0),
                   rate_frd_rad_s=(7, 8, 9), rotor_rad_s=(10, 11, 12, 13))
    assert x.shape == (STATE.size,) == (17,)
    np.testing.assert_array_equal(x[STATE_SLICES.pos_ned_m], [1, 2, 3])
    np.testing.assert_array_equal(x[STATE_SLICES.vel_ned_m_s], [4, 5, 6])
    np.testing.assert_array_equal(x[STATE_SLICES.q_frd_to_ned], [1, 0, 0, 0])
    np.testing.assert_array_equal(x[STATE_SLICES.rate_frd_rad_s], [7, 8, 9])
    np.testing.assert_array_equal(x[STATE_SLICES.rotor_rad_s], [10, 11, 12, 13])
    # the plant's exported slices are the layout's
    assert (quadrotor.POS, quadrotor.VEL, quadrotor.QUAT, quadrotor.RATE, quadrotor.ROTOR) \
        == tuple(STATE_SLICES)
    # RK4 integrates the rigid body, which precedes the rotors
    assert quadrotor.N_RIGID == STATE.rotor_rad_s == STATE.size - width(STATE, "rotor_rad_s")


def test_plant_params_hold_the_airframe_where_the_layout_says():
    af = load_airframe("x500")
    p = pack_params(af)
    P = quadrotor._P
    assert p.shape == (P.size,)
    assert p[P.mass_kg] == af.mass_kg and p[P.gravity_m_s2] == af.gravity_m_s2
    np.testing.assert_array_equal(p[span(P, "allocation")], af.allocation_matrix.ravel())
    np.testing.assert_array_equal(p[span(P, "inertia_kg_m2")], af.inertia_kg_m2.ravel())


def test_controllers_read_the_rotors_and_attitude_where_the_plant_writes_them():
    af = load_airframe("x500")
    quad = Quadrotor(af)
    x = make_state(quat=(0.9, 0.1, -0.2, 0.3), rotor_rad_s=(500.0, 520.0, 540.0, 560.0))
    assert rotor_thrust_n(af, x) == pytest.approx(quad.forces_torques(x)[0], rel=1e-12)
    for ctrl in (quaternion.QuaternionController(af), lqr.LqrController(af)):
        ctrl.reset(x)  # holds the current attitude as its target
        out = ctrl.update_attitude(x)
        np.testing.assert_allclose(out.q_target, x[STATE_SLICES.q_frd_to_ned], atol=1e-12)


def test_vectors_that_meet_have_the_same_widths():
    q = width(STATE, "q_frd_to_ned")
    assert q == width(setpoint.REF, "q_att") == width(quaternion.TARGET, "q_d") \
        == width(lqr.TARGET, "q_target") == 4
    assert width(STATE, "rate_frd_rad_s") == width(setpoint.REF, "rate_frd_rad_s") == 3
    # the LQR design state begins with the plant's position and velocity, same order
    assert fields(lqr.X)[:2] == ("pos", "vel") and fields(STATE)[:2] == ("pos_ned_m", "vel_ned_m_s")
    assert width(lqr.X, "pos") == width(STATE, "pos_ned_m")
    # the LQR's packed K_ηη blocks are the torque rows x Euler-angle columns of K
    assert width(lqr.PARAMS, "k_ee") == width(lqr.U, "torque") * width(lqr.X, "eta")
    a, b = lqr.hover_model(af_mass := 2.0, np.eye(3), 9.81)
    assert a.shape == (lqr.X.size, lqr.X.size) and b.shape == (lqr.X.size, lqr.U.size)
    assert b[lqr.X.vel + 2, lqr.U.thrust] == -1.0 / af_mass


def test_ekf_output_is_the_plant_state_and_its_nominal_state_maps_onto_it():
    """The EKF's estimate (what the controllers read) is in STATE's layout: each field of
    the nominal state that the plant has lands where STATE puts it, the body rate is the
    gyro less its bias, and the error state mirrors the nominal one (δθ for q)."""
    e = ekf.Ekf(None, (0.2, 0.0, 0.4))
    assert e.out.shape == (STATE.size,)
    assert e.out[STATE.q_frd_to_ned] == 1.0  # a unit quaternion before the first sample
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    e.nom[ekf.NS.q_frd_to_ned] = q / np.linalg.norm(q)
    e.nom[ekf.NS.vel_ned_m_s] = [1.0, 2.0, 3.0]
    e.nom[ekf.NS.pos_ned_m] = [4.0, 5.0, 6.0]
    e.nom[ekf.NS.gyro_bias_rad_s] = [0.01, 0.02, 0.03]
    gyro = np.array([0.1, 0.2, 0.3])
    e.predict(gyro, np.array([0.0, 0.0, -9.80665]), 1000)  # one sample, dt = 1 ms
    for f in ("pos_ned_m", "vel_ned_m_s", "q_frd_to_ned"):
        np.testing.assert_array_equal(e.out[STATE_SLICES[fields(STATE).index(f)]],
                                      e.nom[getattr(ekf.NS, f)], err_msg=f)
    np.testing.assert_allclose(e.out[STATE_SLICES.rate_frd_rad_s], gyro - [0.01, 0.02, 0.03],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(e.out[STATE_SLICES.rotor_rad_s], 0.0)
    assert fields(ekf.ERR)[1:] == fields(ekf.NOM)[1:]
    assert width(ekf.ERR, "rot_ned_rad") == width(ekf.NOM, "q_frd_to_ned") - 1
    assert fields(ekf.HIST) == ("vel_ned_m_s", "pos_ned_m")
