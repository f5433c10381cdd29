"""Airframe presets, TOML loading, user directories, geometry and allocation matrix."""

from __future__ import annotations

import dataclasses
import math
import os
import textwrap

import numpy as np
import pytest

from sim.airframe import Airframe, AirframeError, list_airframes, load_airframe

USER_TOML = """
name = "tiny"
description = "a user's 250 g quad"
source = "test"
[body]
mass_kg = 0.25
inertia_kg_m2 = [1e-4, 1.2e-4, 2e-4]
[rotor]
k_thrust = 1.0e-7
k_drag = 2.0e-9
speed_max_rad_s = 3000.0
time_constant_s = 0.02
[geometry]
frame = "quad-plus"
arm_length_m = 0.08
[controller.quat]
kp_rot = 0.1
"""


# ------------------------------------------------------------------------------- presets


def test_presets_are_listed():
    assert {"thesis", "x500"} <= set(list_airframes())


def test_thesis_is_table_1(thesis):
    assert thesis.mass_kg == 1.0
    np.testing.assert_array_equal(thesis.inertia_kg_m2, np.diag([0.2, 0.2, 0.4]))
    assert thesis.gravity_m_s2 == 9.81
    # eqs. 2.1-2.2 with A = π r²: k_T = C_T ρ π r⁴, k_Q = (C_T / 11.36) ρ π r⁵
    r, rho, c_t = 2.2e-2, 1.225, 6.6e-2
    assert thesis.k_thrust == pytest.approx(c_t * rho * math.pi * r**4, rel=1e-14)
    assert thesis.k_drag == pytest.approx(c_t / 11.36 * rho * math.pi * r**5, rel=1e-14)
    # docs/CONVENTIONS.md (the thesis preset): hover about 1022 rev/s = 6420 rad/s
    assert thesis.hover_rotor_speed_rad_s == pytest.approx(6420.0, abs=1.0)
    assert thesis.hover_rotor_speed_rad_s / (2 * math.pi) == pytest.approx(1022.0, abs=0.5)
    assert thesis.frame == "quad-x"
    assert thesis.arm_length_m == 0.2
    assert thesis.controller["quat"] == {"kp_trs": 10, "kd_trs": 2, "kp_rot": 30, "kd_rot": 5}
    assert thesis.battery["cells"] > 0
    # the thesis' initial rotor speed 1200 rev/s must be reachable
    assert thesis.rotor_speed_max_rad_s > 1200 * 2 * math.pi


def test_x500_is_a_realistic_small_quad(x500):
    assert 1.0 <= x500.mass_kg <= 2.0
    assert np.all(np.diag(x500.inertia_kg_m2) >= 1e-2)
    assert np.all(np.diag(x500.inertia_kg_m2) <= 5e-2)
    assert 0.02 <= x500.motor_time_constant_s <= 0.05
    assert x500.thrust_to_weight >= 2.0
    assert x500.max_thrust_n == pytest.approx(4 * x500.k_thrust * x500.rotor_speed_max_rad_s**2)
    assert x500.max_thrust_n / (x500.mass_kg * x500.gravity_m_s2) >= 2.0
    assert x500.hover_rotor_speed_rad_s < 0.75 * x500.rotor_speed_max_rad_s
    assert x500.battery == {
        "cells": 4,
        "capacity_mah": 5000,
        "cell_voltage_full_v": 4.2,
        "cell_voltage_empty_v": 3.5,
    }
    assert set(x500.controller) == {"quat", "lqr"}


def test_hover_speed_carries_the_weight(airframe):
    w = airframe.hover_rotor_speed_rad_s
    thrust = airframe.allocation_matrix @ np.full(4, w * w)
    assert thrust[0] == pytest.approx(airframe.mass_kg * airframe.gravity_m_s2, rel=1e-15)
    np.testing.assert_array_equal(thrust[1:], 0.0)  # symmetric: cancels to the last bit


def test_airframe_is_frozen(thesis):
    with pytest.raises(dataclasses.FrozenInstanceError):
        thesis.mass_kg = 2.0
    with pytest.raises(ValueError, match="read-only"):
        thesis.inertia_kg_m2[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        thesis.allocation_matrix[0, 0] = 1.0


def test_replace_regenerates_geometry(thesis):
    plus = dataclasses.replace(thesis, frame="quad-plus", arm_length_m=0.3)
    np.testing.assert_allclose(plus.rotor_pos_frd_m[2], [0.3, 0.0, 0.0])  # motor 3 front
    assert thesis.rotor_pos_frd_m[0, 0] == pytest.approx(0.2 / math.sqrt(2))


# -------------------------------------------------------------------- geometry, allocation


def test_quad_x_geometry_is_px4_numbering(thesis):
    d = thesis.arm_length_m / math.sqrt(2)
    expected = [[d, d, 0], [-d, -d, 0], [d, -d, 0], [-d, d, 0]]  # FR, RL, FL, RR
    np.testing.assert_allclose(thesis.rotor_pos_frd_m, expected, rtol=1e-15)
    np.testing.assert_array_equal(thesis.rotor_spin, [1, 1, -1, -1])  # CCW, CCW, CW, CW


def test_allocation_matrix_by_hand_quad_x(x500):
    kt, kq, l = x500.k_thrust, x500.k_drag, x500.arm_length_m
    a = kt * l * math.sqrt(0.5)
    expected = np.array(
        [
            [kt, kt, kt, kt],
            [-a, a, a, -a],  # roll: −y T (right-side motors 1, 4 roll left)
            [a, -a, a, -a],  # pitch: x T (front motors 1, 3 pitch up)
            [kq, kq, -kq, -kq],  # yaw: CCW motors 1, 2 yaw right
        ]
    )
    np.testing.assert_allclose(x500.allocation_matrix, expected, rtol=1e-15, atol=0)


def test_allocation_matrix_is_seed_000_eq_23_for_quad_plus(thesis):
    plus = dataclasses.replace(thesis, frame="quad-plus")
    rho, kappa, l = plus.k_thrust, plus.k_drag, plus.arm_length_m
    eq23 = np.array(
        [
            [rho, rho, rho, rho],
            [0, -l * rho, 0, l * rho],
            [-l * rho, 0, l * rho, 0],
            [kappa, -kappa, kappa, -kappa],
        ]
    )
    np.testing.assert_allclose(plus.allocation_matrix, eq23, rtol=1e-15, atol=0)


@pytest.mark.parametrize("frame", ["quad-x", "quad-plus"])
def test_allocation_matrix_vs_cross_products(x500, frame):
    """Independent: τ = Σ r_i × (0, 0, −T_i) + s_i Q_i e3 with np.cross."""
    af = dataclasses.replace(x500, frame=frame)
    omega_sq = np.array([1.1e5, 3.3e5, 5.0e5, 7.7e5])
    torque = np.zeros(3)
    for r, s, w2 in zip(af.rotor_pos_frd_m, af.rotor_spin, omega_sq, strict=True):
        thrust = af.k_thrust * w2
        torque += np.cross(r, [0.0, 0.0, -thrust]) + s * af.k_drag * w2 * np.array([0, 0, 1.0])
    wrench = af.allocation_matrix @ omega_sq
    assert wrench[0] == pytest.approx(af.k_thrust * omega_sq.sum(), rel=1e-15)
    np.testing.assert_allclose(wrench[1:], torque, rtol=1e-13, atol=1e-18)


@pytest.mark.parametrize("frame", ["quad-x", "quad-plus"])
def test_allocation_inverse_round_trip(x500, frame):
    """A mixer's inverse: the wrench asked for is the wrench the rotor speeds give."""
    af = dataclasses.replace(x500, frame=frame)
    want = np.array([1.1 * af.mass_kg * af.gravity_m_s2, 0.05, -0.08, 0.01])
    omega_sq = np.linalg.solve(af.allocation_matrix, want)
    assert np.all(omega_sq > 0)
    omega = np.sqrt(omega_sq)
    np.testing.assert_allclose(af.allocation_matrix @ omega**2, want, rtol=1e-12)


# ------------------------------------------------------------------------- user airframes


def test_user_toml_by_path(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(USER_TOML)
    af = load_airframe(str(f))
    assert isinstance(af, Airframe)
    assert af.name == "tiny"
    assert af.mass_kg == 0.25
    np.testing.assert_array_equal(af.inertia_kg_m2, np.diag([1e-4, 1.2e-4, 2e-4]))
    assert af.frame == "quad-plus"
    assert af.gravity_m_s2 == 9.80665  # default: standard gravity
    np.testing.assert_array_equal(af.drag_n_s_m, 0.0)  # default: no drag
    assert af.controller == {"quat": {"kp_rot": 0.1}}
    assert af.battery == {}
    assert load_airframe(f).name == "tiny"  # a Path works too


def test_user_toml_via_env_path(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (b / "tiny.toml").write_text(USER_TOML)
    # an override of a preset name in the first directory wins over the bundled preset
    (a / "x500.toml").write_text(USER_TOML.replace('name = "tiny"', 'name = "my-x500"'))
    monkeypatch.setenv("QUADFC_AIRFRAME_PATH", f"{a}{os.pathsep}{b}")
    assert load_airframe("tiny").mass_kg == 0.25
    assert load_airframe("x500").name == "my-x500"
    assert {"tiny", "thesis", "x500"} <= set(list_airframes())
    monkeypatch.delenv("QUADFC_AIRFRAME_PATH")
    assert load_airframe("x500").name == "x500"
    with pytest.raises(AirframeError, match="unknown airframe 'tiny'"):
        load_airframe("tiny")


BAD_FILES = {
    "not toml": ("mass_kg = = 1", "not valid TOML"),
    "no body": ("[rotor]\nk_thrust = 1e-6\nk_drag = 1e-8\nspeed_max_rad_s = 100.0", r"\[body\]"),
    "no mass": (USER_TOML.replace("mass_kg = 0.25", ""), "mass_kg"),
    "typo key": (USER_TOML.replace("mass_kg", "mass_kgs"), "mass_kgs"),
    "typo table": (USER_TOML + "\n[bodyy]\nx = 1\n", "bodyy"),
    "bad frame": (USER_TOML.replace("quad-plus", "hexa-x"), "hexa-x"),
    "negative mass": (USER_TOML.replace("mass_kg = 0.25", "mass_kg = -0.25"), "mass_kg"),
    "mass is text": (USER_TOML.replace("mass_kg = 0.25", 'mass_kg = "heavy"'), "mass_kg"),
    "bad inertia": (
        USER_TOML.replace("[1e-4, 1.2e-4, 2e-4]", "[[1, 2, 0], [0, 1, 0], [0, 0, 1]]"),
        "symmetric",
    ),
    "inertia not pd": (USER_TOML.replace("[1e-4, 1.2e-4, 2e-4]", "[1e-4, 0, 2e-4]"), "definite"),
    "limits": (USER_TOML.replace("speed_max_rad_s = 3000.0", "speed_max_rad_s = -1.0"), "speed"),
    "half k": (USER_TOML.replace("k_drag = 2.0e-9", ""), "k_drag"),
    "no rotor model": (
        USER_TOML.replace("k_thrust = 1.0e-7", "").replace("k_drag = 2.0e-9", ""),
        "thrust_coefficient",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_gives_clear_error(tmp_path, case):
    text, message = BAD_FILES[case]
    f = tmp_path / "bad.toml"
    f.write_text(textwrap.dedent(text))
    with pytest.raises(AirframeError, match=message) as info:
        load_airframe(str(f))
    assert "bad.toml" in str(info.value)  # the message names the file
    assert isinstance(info.value, ValueError)


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(AirframeError, match="not found"):
        load_airframe(str(tmp_path / "nope.toml"))
    with pytest.raises(AirframeError, match="available: .*thesis.*x500"):
        load_airframe("no-such-preset")
