"""Setpoint rules: every combination of unset fields is accepted or refused, clearly.

PX4 PositionControlTest style: walk all 2^15 combinations of which fields are set
(pos x/y/z, vel x/y/z, acc x/y/z, yaw, yaw rate, q_att, thrust, body rate) and compare
the verdict with an oracle written from the spec table in fc/control/setpoint.py. Every
accepted combination must also give both controllers a finite output; every refused one
must raise SetpointError naming a field.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fc.control import LqrController, QuaternionController, Setpoint, SetpointError
from sim.quadrotor import Quadrotor
from sim.quat import from_euler

FIELDS = ("px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yaw_rate", "q", "thrust",
          "rate")  # fmt: skip
VALUES = {"p": (1.0, -2.0, -3.0), "v": (0.5, -0.3, 0.2), "a": (0.2, 0.1, -0.1)}


def make(setf: set[str]) -> Setpoint:
    vec = {}
    for k in "pva":
        vec[k] = [VALUES[k][i] if f"{k}{c}" in setf else math.nan for i, c in enumerate("xyz")]
    return Setpoint(
        pos_ned_m=vec["p"],
        vel_ned_m_s=vec["v"],
        acc_ned_m_s2=vec["a"],
        yaw_rad=0.3 if "yaw" in setf else math.nan,
        yaw_rate_rad_s=0.1 if "yaw_rate" in setf else math.nan,
        q_att=from_euler(0.1, -0.2, 0.3) if "q" in setf else np.full(4, math.nan),
        thrust_n=12.0 if "thrust" in setf else math.nan,
        rate_frd_rad_s=(0.5, 0.0, 0.0) if "rate" in setf else np.full(3, math.nan),
    )


def oracle(s: set[str]) -> bool:
    """The spec table, restated independently of the implementation."""
    trans = {f for f in s if f[0] in "pva" and f[1] in "xyz"}
    if s & {"q", "thrust", "rate"}:  # attitude (q + thrust) or body rates (rate + thrust)
        return ({"q", "thrust"} <= s or {"rate", "thrust"} <= s) and not trans and \
            not (s & {"yaw", "yaw_rate"})
    for k in "pva":
        if (f"{k}x" in s) != (f"{k}y" in s):
            return False
    for axis in "xz":  # x stands for the xy group (y equal, checked above)
        if not any(f"{k}{axis}" in s for k in "pva"):
            return False
    return True


@pytest.fixture(scope="module")
def controllers(x500):
    return [QuaternionController(x500), LqrController(x500)]


def test_every_combination_of_unset_fields(controllers, x500):
    state = Quadrotor(x500).hover_state((0.0, 0.0, -3.0))
    accepted = refused = 0
    for bits in itertools.product((False, True), repeat=len(FIELDS)):
        s = {f for f, b in zip(FIELDS, bits, strict=True) if b}
        sp = make(s)
        if oracle(s):
            sp.validate()  # must not raise
            for c in controllers:
                c.reset(state)
                out = c.update(state, sp)
                assert math.isfinite(out.thrust_n) and np.all(np.isfinite(out.torque_frd_nm)), s
            accepted += 1
        else:
            with pytest.raises(SetpointError) as err:
                sp.validate()
            msg = str(err.value)
            assert any(w in msg for w in ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2", "q_att",
                                          "thrust_n", "rate_frd_rad_s", "group")), msg  # fmt: skip
            for c in controllers:  # the controllers refuse it too, with the same message
                with pytest.raises(SetpointError, match=msg[:20].replace("(", r"\(")):
                    c.update_position(state, sp)
            refused += 1
    # xy group: 4 ways of 3 kinds both-or-none minus none = 7; z: 7; yaw 4 -> 196 translation
    # combinations; attitude: q + thrust with or without rate = 2; body rates + thrust = 1.
    assert accepted == 7 * 7 * 4 + 2 + 1
    assert accepted + refused == 2 ** len(FIELDS)


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"q_att": (1.0, 0.0, math.nan, 0.0), "thrust_n": 10.0}, "q_att"),
        ({"q_att": (1.0, 0.1, 0.0, 0.0), "thrust_n": 10.0}, "unit"),
        ({"q_att": (1.0, 0.0, 0.0, 0.0), "thrust_n": -1.0}, ">= 0"),
        ({"q_att": (1, 0, 0, 0), "thrust_n": 1.0, "rate_frd_rad_s": (1, math.nan, 0)}, "rate"),
        ({"pos_ned_m": (0.0, math.inf, 0.0)}, "infinite"),
    ],
)
def test_partial_and_bad_values_refused(kw, word):
    with pytest.raises(SetpointError, match=word):
        Setpoint(**kw).validate()


def test_wrong_shape_is_refused_at_construction():
    with pytest.raises(SetpointError, match="3 components"):
        Setpoint(pos_ned_m=(1.0, 2.0))


def test_yaw_unset_holds_heading_captured_when_it_became_unset(x500):
    quad = Quadrotor(x500)
    c = QuaternionController(x500)
    x = quad.hover_state((0, 0, -3), yaw_rad=0.7)
    c.update_position(x, Setpoint.position((0, 0, -3), yaw_rad=0.2))
    assert math.isnan(c.yaw_hold_rad)
    c.update_position(x, Setpoint.position((0, 0, -3)))
    assert c.yaw_hold_rad == pytest.approx(0.7)
    x2 = quad.hover_state((0, 0, -3), yaw_rad=1.5)  # vehicle turns: the hold stays
    c.update_position(x2, Setpoint.position((0, 0, -3)))
    assert c.yaw_hold_rad == pytest.approx(0.7)
    assert c.update_attitude(x2).torque_frd_nm[2] < 0.0  # turns back, nose left (yaw −)


def test_of_floats_is_the_constructor_without_its_checks():
    """Setpoint.of_floats (the trajectories' fast path) sets every field as the
    constructor does, with arrays of its own: a field added to Setpoint and not to
    of_floats fails here."""
    import dataclasses

    pos, vel, acc = [1.0, -2.0, -10.0], [0.5, 0.0, -0.25], [0.0, 0.1, 0.0]
    for yaw, yaw_rate in ((0.3, 0.0), (math.nan, math.nan)):
        fast = Setpoint.of_floats(pos, vel, acc, yaw, yaw_rate)
        ref = Setpoint(pos_ned_m=pos, vel_ned_m_s=vel, acc_ned_m_s2=acc, yaw_rad=yaw,
                       yaw_rate_rad_s=yaw_rate)
        assert set(vars(fast)) == {f.name for f in dataclasses.fields(Setpoint)}
        for f in dataclasses.fields(Setpoint):
            a, b = getattr(fast, f.name), getattr(ref, f.name)
            assert type(a) is type(b)
            np.testing.assert_array_equal(a, b)  # NaN == NaN here
            if isinstance(a, np.ndarray):
                assert a.dtype == np.float64 and a.flags.writeable
        fast.q_att[0] = 1.0  # its own arrays: the shared NaN defaults stay NaN
        assert math.isnan(Setpoint.of_floats(pos, vel, acc, yaw, yaw_rate).q_att[0])
    pos[0] = 99.0
    assert fast.pos_ned_m[0] == 1.0  # copied, not a view of the list's values
