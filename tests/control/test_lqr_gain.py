"""lqr_gain (scipy's Riccati solver, so a boot does not import python-control) against
python-control's ``control.lqr``, the reference, on every airframe preset and several
weight sets; and against the Riccati equation itself.

Without slycot installed ``control.lqr`` solves the Riccati equation with the same scipy
routine, so the comparison checks what ``lqr_gain`` does around it (which matrices, R⁻¹ Bᵀ P
not its transpose); the residual, P > 0 and the closed-loop eigenvalues check the solution
whichever solver produced it.
"""

from __future__ import annotations

import subprocess
import sys

import control
import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from fc.control import LqrController
from fc.control.lqr import lqr_gain
from sim.airframe import PRESET_DIR, load_airframe

AIRFRAMES = sorted(p.stem for p in PRESET_DIR.glob("*.toml"))
RTOL = 1e-9  # per entry |K − K_ref| ≤ RTOL (|K_ref| + max|K_ref|): zeros of K need the 2nd

# gain overrides on top of the airframe's [controller.lqr] table; "bounds" sets are at the
# ends of the GAIN_SPECS ranges
DEFAULTS = {key: default for key, default, *_ in LqrController.GAIN_SPECS}
WEIGHT_SETS = {
    "airframe": {},
    "gain_specs_defaults": DEFAULTS,
    "stiff_position_cheap_torque": {"q_xy": 1e3, "q_z": 50.0, "r_tilt": 1e-3, "r_yaw": 1e-2},
    "no_rate_weights": {"q_vxy": 0.0, "q_vz": 0.0, "q_tiltrate": 0.0, "q_yawrate": 0.0},
    "slow_bounds": {
        k: 1e-6 if k.startswith("q_") else 1e6
        for k in ("q_xy", "q_z", "q_tilt", "q_yaw", "r_thrust", "r_tilt", "r_yaw")
    },
    "stiff_bounds": {k: 1e6 for k in DEFAULTS if k.startswith("q_")},
    "cheap_bounds": {"r_thrust": 1e-9, "r_tilt": 1e-9, "r_yaw": 1e-9},
}


def design(name, weights):
    """(A, B, Q, R) of the controller on airframe ``name`` with the weight set applied."""
    c = LqrController(load_airframe(name))
    c.set_gains(weights)
    return c.A, c.B, c.Q, c.R


@pytest.mark.parametrize("weights", WEIGHT_SETS.values(), ids=WEIGHT_SETS.keys())
@pytest.mark.parametrize("name", AIRFRAMES)
def test_gain_matches_control_lqr(name, weights):
    a, b, q, r = design(name, weights)
    k = lqr_gain(a, b, q, r)
    k_ref, _, _ = control.lqr(a, b, q, r)
    assert k.shape == (4, 12)
    np.testing.assert_allclose(k, k_ref, rtol=RTOL, atol=RTOL * np.abs(k_ref).max())
    eig = np.linalg.eigvals(a - b @ k)
    assert np.all(eig.real < 0.0), eig


@pytest.mark.parametrize(
    "weights",
    [w for n, w in WEIGHT_SETS.items() if n != "cheap_bounds"],
    ids=[n for n in WEIGHT_SETS if n != "cheap_bounds"],
)
@pytest.mark.parametrize("name", AIRFRAMES)
def test_gain_solves_the_riccati_equation(name, weights):
    """K = R⁻¹ Bᵀ P with P symmetric positive definite, Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q = 0
    (relative to its terms) and A − B K Hurwitz: the stabilising solution, hence the LQR gain.
    ("cheap_bounds", R = 1e-9, leaves P with condition ~1e8; its residual is ~1e-8.)"""
    a, b, q, r = design(name, weights)
    k = lqr_gain(a, b, q, r)
    p = solve_continuous_are(a, b, q, r)
    np.testing.assert_allclose(
        k, np.linalg.solve(r, b.T @ p), rtol=RTOL, atol=RTOL * np.abs(k).max()
    )
    np.testing.assert_allclose(p, p.T, rtol=0, atol=1e-12 * np.abs(p).max())
    assert np.linalg.eigvalsh(0.5 * (p + p.T)).min() > 0.0
    pbk = p @ b @ k  # P B R⁻¹ Bᵀ P
    residual = a.T @ p + p @ a - pbk + q
    scale = 2 * np.linalg.norm(a.T @ p) + np.linalg.norm(pbk) + np.linalg.norm(q)
    assert np.linalg.norm(residual) <= 1e-10 * scale
    assert np.linalg.eigvals(a - b @ k).real.max() < 0.0


def test_controller_construction_does_not_import_python_control():
    """The point of lqr_gain: python-control (scipy.signal, matplotlib) costs ~0.9 s of boot."""
    code = (
        "import sys\n"
        "from fc.control import LqrController\n"
        "from sim.airframe import load_airframe\n"
        "LqrController(load_airframe('x500')).set_gains({'q_xy': 2.0})\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'control', 'matplotlib'}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_riccati_solve_runs_on_one_blas_thread_and_restores_the_pool(monkeypatch):
    """lqr_gain limits numpy's and scipy's BLAS to one thread for the solve (woken
    workers spin ~0.1 s of another core after it: more than a headless flight's CPU) and
    gives the pools their sizes back after it."""
    import scipy.linalg  # noqa: PLC0415
    from threadpoolctl import threadpool_info  # noqa: PLC0415

    def blas_threads():
        return sorted(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")

    a, b = np.zeros((2, 2)), np.eye(2)
    a[0, 1] = 1.0
    reference = control.lqr(a, b, np.eye(2), np.eye(2))[0]
    before = blas_threads()
    seen = []
    real = scipy.linalg.solve_continuous_are

    def watched(*args):
        seen.append(blas_threads())
        return real(*args)

    monkeypatch.setattr(scipy.linalg, "solve_continuous_are", watched)
    k = lqr_gain(a, b, np.eye(2), np.eye(2))
    assert np.allclose(k, reference, rtol=1e-9)
    assert before and seen == [[1] * len(before)]
    assert blas_threads() == before
