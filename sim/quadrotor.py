"""The quadrotor plant: state layout, rigid-body dynamics, fixed-step RK4, ground contact.

State: a flat ``float64`` array in the layout :data:`sim.layout.STATE` (defined there once)::

    pos_ned_m       0:3    position NED [m], origin at home (z = 0 is the ground)
    vel_ned_m_s     3:6    velocity NED [m/s]
    q_frd_to_ned    6:10   attitude [w, x, y, z], rotates body FRD vectors into NED
    rate_frd_rad_s  10:13  body rates FRD [rad/s]
    rotor_rad_s     13:17  rotor speeds [rad/s], motor order of the airframe's frame

Equations (docs/CONVENTIONS.md, "The plant")::

    p' = v
    v' = g e3 + (1/m) (R(q) ([0, 0, −T] + f_drag(u)) + F_ext)
    u  = R(q)ᵀ (v − w)                                   air-relative velocity, body FRD
    f_drag,i = −(d_i + c_i |u_i|) u_i                    d = drag_n_s_m, c = drag_quad_n_s2_m2
    q' = ½ q ⊗ [0, ω]
    ω' = I⁻¹ (τ + τ_ext − ω × I ω)
    Ω' = (sat(Ω_cmd) − Ω) / τ_motor

with ``[T, τ] = A Ω²`` (the airframe's allocation matrix, each motor's column scaled by its
efficiency, 1 unless a failure is injected). The command is held over the step, and so is
the environment vector ``env`` (``sim.layout.ENV``): the wind ``w`` (NED, the air's
velocity over the ground), an external force ``F_ext`` (NED) and an external torque
``τ_ext`` (FRD). sim/disturbances.py fills it; with ``env`` all zeros every operation above
is the still-air one, so a flight without disturbances is bit for bit what it was before.

Numerics. The rotor equation does not depend on the rest of the state and its input is
constant over a step, so it is solved exactly, ``Ω(t) = Ω_c + (Ω_0 − Ω_c) e^{−t/τ}``, and the
rigid body is integrated by classic RK4 with the rotor speeds evaluated at the stage times.
This is exact for the lag at any step size (RK4 on ``Ω' = −Ω/τ`` would go unstable for
``dt > 2.78 τ``) and keeps RK4's fourth order for the rest. ``τ_motor = 0`` means ideal
motors: the rotor speed is the saturated command for the whole step. The quaternion is
renormalised after each step.

Ground contact (z = 0 NED is the ground at home altitude). After each RK4 step, if the
vehicle ends at or below the ground while not moving up (``z ≥ 0`` and ``v_z ≥ 0``), the
contact is inelastic with infinite friction: ``z = 0``, velocity and body rates are zeroed,
a vehicle that was already in contact at the start of the step keeps its horizontal
position (no creep from thrust tilted within the step), and the attitude is levelled
keeping the heading it had at the start of the step (roll and pitch removed by the
swing-twist split ``q → normalize(w, 0, 0, z)``; an already level attitude is kept bit for
bit, so a resting vehicle does not jitter). While the thrust is below the weight this holds
it exactly at rest; once thrust exceeds weight, the step ends above the ground moving up
and the vehicle lifts off with no clamp. A vehicle that falls onto the ground stops at
``z = 0`` in the step it touches (no bounce, no sinking). If the state begins below the
ground and is moving up, only ``z`` is set to 0.

Performance. The whole step (3 wrench evaluations, 4 derivatives, renormalisation, ground
contact, finiteness checks of inputs and result) is one numba kernel doing scalar
arithmetic on a packed parameter vector; ``Quadrotor.step`` only coerces its arguments and
turns the kernel's status code into a ``ValueError``. With ``QUADFC_NO_JIT=1`` the same
source runs as plain Python.
"""

from __future__ import annotations

import math

import numpy as np

from sim._jit import njit
from sim.airframe import Airframe
from sim.layout import ENV, ENV_SLICES, STATE, STATE_SLICES, layout, span

S = STATE  # offsets of the state's fields (numba folds them to constants)
STATE_SIZE = STATE.size
#: the rigid-body states (pos, vel, quat, rate) come first; RK4 integrates those
N_RIGID = STATE.rotor_rad_s
_STATE_SHAPE, _CMD_SHAPE = (STATE_SIZE,), (4,)
_NDARRAY, _F64 = np.ndarray, np.dtype(np.float64)  # Quadrotor.step's fast-path checks
# the state's fields as slices, for Python code (the names importers use)
POS, VEL, QUAT, RATE, ROTOR = STATE_SLICES
E = ENV  # offsets of the environment vector's fields
ENV_SIZE = ENV.size
ENV_WIND, ENV_FORCE, ENV_TORQUE = ENV_SLICES
_ENV_SHAPE = (ENV_SIZE,)
_NO_ENV = np.zeros(ENV_SIZE)  # still air, no load (Quadrotor.step's default)
_NO_ENV.setflags(write=False)

# ------------------------------------------------------------------- packed parameters
# Airframe constants as one float64 vector, so the kernel takes a single array argument.
_P = layout(
    "PlantParams",
    mass_kg=1,
    gravity_m_s2=1,
    rotor_min_rad_s=1,  # rotor speed limits
    rotor_max_rad_s=1,
    motor_tau_s=1,  # motor time constant
    drag_n_s_m=3,  # linear drag coefficients, body x y z
    inertia_kg_m2=9,  # row-major
    inertia_inv=9,  # inverse inertia, row-major
    allocation=16,  # allocation matrix, row-major: [T, tau] = A @ Omega^2
    drag_quad_n_s2_m2=3,  # quadratic drag coefficients, body x y z
)

# Kernel status codes and what Quadrotor.step says about them.
_OK = 0
_BAD_STATE = 1
_BAD_CMD = 2
_BAD_DT = 3
_BAD_QUAT = 4
_DIVERGED = 5
_BAD_ENV = 6
_MESSAGES = {
    _BAD_STATE: "state contains NaN or inf",
    _BAD_CMD: "rotor command contains NaN or inf",
    _BAD_DT: "dt_s must be finite and > 0",
    _BAD_QUAT: "state quaternion has zero norm",
    _DIVERGED: "integration produced NaN or inf (rates or speeds out of range?)",
    _BAD_ENV: "environment (wind, external force/torque) contains NaN or inf",
}


class PlantDiverged(ValueError):
    """The plant cannot take its step: its state, the rotor command or the environment is
    not finite, or integrating produced NaN/inf (a diverged flight). ``reason`` says which;
    the flight that hits it is over, as a crash is (fc/lab records it as one)."""

    def __init__(self, where: str, status: int):
        self.reason = _MESSAGES[status]
        super().__init__(f"{where}: {self.reason}")


def _raise(where: str, status: int):
    if status == _BAD_DT:
        raise ValueError(f"{where}: {_MESSAGES[status]}")
    raise PlantDiverged(where, status)


def allocation(airframe: Airframe, motor_efficiency=None) -> np.ndarray:
    """The plant's ``A``: the airframe's allocation matrix with motor ``i``'s column (its
    thrust and drag torque) scaled by ``motor_efficiency[i]`` (default all 1)."""
    a = np.array(airframe.allocation_matrix)
    if motor_efficiency is not None:
        eff = np.asarray(motor_efficiency, dtype=np.float64)
        if eff.shape != (4,) or not np.all(np.isfinite(eff)) or np.any(eff < 0.0):
            raise ValueError(f"motor_efficiency must be 4 finite values >= 0, got {eff!r}")
        a = a * eff
    return a


def pack_params(airframe: Airframe, motor_efficiency=None) -> np.ndarray:
    """The airframe's constants as the kernel's parameter vector (layout ``_P``)."""
    p = np.zeros(_P.size)
    p[_P.mass_kg] = airframe.mass_kg
    p[_P.gravity_m_s2] = airframe.gravity_m_s2
    p[_P.rotor_min_rad_s] = airframe.rotor_speed_min_rad_s
    p[_P.rotor_max_rad_s] = airframe.rotor_speed_max_rad_s
    p[_P.motor_tau_s] = airframe.motor_time_constant_s
    p[span(_P, "drag_n_s_m")] = airframe.drag_n_s_m
    p[span(_P, "inertia_kg_m2")] = airframe.inertia_kg_m2.ravel()
    p[span(_P, "inertia_inv")] = np.linalg.inv(airframe.inertia_kg_m2).ravel()
    p[span(_P, "allocation")] = allocation(airframe, motor_efficiency).ravel()
    p[span(_P, "drag_quad_n_s2_m2")] = airframe.drag_quad_n_s2_m2
    return p


# ---------------------------------------------------------------------------- kernels


@njit
def _wrench(w1, w2, w3, w4, p, out, k):
    """``out[k, :] = A @ Ω²``: total thrust [N] and body torque FRD [N m]."""
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    for r in range(4):
        a = _P.allocation + 4 * r
        out[k, r] = p[a] * s1 + p[a + 1] * s2 + p[a + 2] * s3 + p[a + 3] * s4


@njit
def _derivative(x, wrench, k, p, env, dx):
    """Rigid-body derivative of ``x[0:N_RIGID]`` (pos, vel, quat, rate) into ``dx``.

    ``wrench[k] = (T, τ_x, τ_y, τ_z)`` is the rotor wrench at this stage's time; ``env``
    the wind, external force and torque (layout ``ENV``).
    """
    vx, vy, vz = x[S.vel_ned_m_s], x[S.vel_ned_m_s + 1], x[S.vel_ned_m_s + 2]
    qw, qx = x[S.q_frd_to_ned], x[S.q_frd_to_ned + 1]
    qy, qz = x[S.q_frd_to_ned + 2], x[S.q_frd_to_ned + 3]
    wx, wy, wz = x[S.rate_frd_rad_s], x[S.rate_frd_rad_s + 1], x[S.rate_frd_rad_s + 2]
    thrust, tx, ty, tz = wrench[k, 0], wrench[k, 1], wrench[k, 2], wrench[k, 3]
    m = p[_P.mass_kg]

    # R(q), v_ned = R v_body
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

    # body force: thrust along −z, linear + quadratic drag against the body-frame velocity
    # relative to the air (v − w). With w = 0 and c = 0 these are the still-air operations
    # exactly (x − 0.0 = x, d + 0.0 = d).
    w = E.wind_ned_m_s
    ax, ay, az = vx - env[w], vy - env[w + 1], vz - env[w + 2]
    ubx = r00 * ax + r10 * ay + r20 * az
    uby = r01 * ax + r11 * ay + r21 * az
    ubz = r02 * ax + r12 * ay + r22 * az
    d, c = _P.drag_n_s_m, _P.drag_quad_n_s2_m2
    fbx = -(p[d] + p[c] * abs(ubx)) * ubx
    fby = -(p[d + 1] + p[c + 1] * abs(uby)) * uby
    fbz = -(p[d + 2] + p[c + 2] * abs(ubz)) * ubz - thrust
    f = E.force_ned_n

    dp, dv, dq, dw = S.pos_ned_m, S.vel_ned_m_s, S.q_frd_to_ned, S.rate_frd_rad_s
    dx[dp] = vx
    dx[dp + 1] = vy
    dx[dp + 2] = vz
    dx[dv] = (r00 * fbx + r01 * fby + r02 * fbz + env[f]) / m
    dx[dv + 1] = (r10 * fbx + r11 * fby + r12 * fbz + env[f + 1]) / m
    dx[dv + 2] = (r20 * fbx + r21 * fby + r22 * fbz + env[f + 2]) / m + p[_P.gravity_m_s2]

    # q' = ½ q ⊗ [0, ω]
    dx[dq] = -0.5 * (qx * wx + qy * wy + qz * wz)
    dx[dq + 1] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[dq + 2] = 0.5 * (qw * wy - qx * wz + qz * wx)
    dx[dq + 3] = 0.5 * (qw * wz + qx * wy - qy * wx)

    # ω' = I⁻¹ (τ − ω × I ω)  (Euler's equations, gyroscopic term of the airframe)
    i = _P.inertia_kg_m2
    hx = p[i] * wx + p[i + 1] * wy + p[i + 2] * wz
    hy = p[i + 3] * wx + p[i + 4] * wy + p[i + 5] * wz
    hz = p[i + 6] * wx + p[i + 7] * wy + p[i + 8] * wz
    t = E.torque_frd_nm
    mx = tx + env[t] - (wy * hz - wz * hy)
    my = ty + env[t + 1] - (wz * hx - wx * hz)
    mz = tz + env[t + 2] - (wx * hy - wy * hx)
    j = _P.inertia_inv
    dx[dw] = p[j] * mx + p[j + 1] * my + p[j + 2] * mz
    dx[dw + 1] = p[j + 3] * mx + p[j + 4] * my + p[j + 5] * mz
    dx[dw + 2] = p[j + 6] * mx + p[j + 7] * my + p[j + 8] * mz


@njit
def _check_inputs(x, cmd, dt, env):
    for i in range(S.size):
        if not math.isfinite(x[i]):
            return _BAD_STATE
    for i in range(4):
        if not math.isfinite(cmd[i]):
            return _BAD_CMD
    for i in range(E.size):
        if not math.isfinite(env[i]):
            return _BAD_ENV
    if not (math.isfinite(dt) and dt > 0.0):
        return _BAD_DT
    q = S.q_frd_to_ned
    if x[q] == 0.0 and x[q + 1] == 0.0 and x[q + 2] == 0.0 and x[q + 3] == 0.0:
        return _BAD_QUAT
    return _OK


@njit
def _rk4(x, cmd, dt, p, env, out, work):
    """One step from ``x`` into ``out`` (must not alias ``x``); ``work`` is scratch
    (8, N_RIGID).

    Returns a status code (``_OK`` or ``_DIVERGED``).
    """
    # Rotor speeds: exact solution of the first-order lag under a held, saturated command.
    wmin, wmax, tau = p[_P.rotor_min_rad_s], p[_P.rotor_max_rad_s], p[_P.motor_tau_s]
    wrench = work[4:7, :4]
    for r in range(4):
        c = min(max(cmd[r], wmin), wmax)
        if tau > 0.0:
            decay_half = math.exp(-0.5 * dt / tau)
            w0 = x[S.rotor_rad_s + r]
            w_half = c + (w0 - c) * decay_half
            w_end = c + (w0 - c) * decay_half * decay_half
        else:  # ideal motors: speed = command over the whole step
            w0 = c
            w_half = c
            w_end = c
        work[7, r] = w0
        work[7, 4 + r] = w_half
        work[7, 8 + r] = w_end
        out[S.rotor_rad_s + r] = w_end
    for k in range(3):
        _wrench(work[7, 4 * k], work[7, 4 * k + 1], work[7, 4 * k + 2], work[7, 4 * k + 3],
                p, wrench, k)  # fmt: skip

    # Classic RK4 on the N_RIGID rigid-body states. work rows 0-3: k1..k4, rows 4-6: the wrench
    # at t, t + dt/2, t + dt, row 7: the rotor speeds at those times.
    k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
    stage = out  # out[0:N_RIGID] is free scratch until the final combination
    _derivative(x, wrench, 0, p, env, k1)
    for i in range(N_RIGID):
        stage[i] = x[i] + 0.5 * dt * k1[i]
    _derivative(stage, wrench, 1, p, env, k2)
    for i in range(N_RIGID):
        stage[i] = x[i] + 0.5 * dt * k2[i]
    _derivative(stage, wrench, 1, p, env, k3)
    for i in range(N_RIGID):
        stage[i] = x[i] + dt * k3[i]
    _derivative(stage, wrench, 2, p, env, k4)
    h6 = dt / 6.0
    for i in range(N_RIGID):
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])

    q, z, vz = S.q_frd_to_ned, S.pos_ned_m + 2, S.vel_ned_m_s + 2
    n = math.sqrt(out[q] * out[q] + out[q + 1] * out[q + 1] + out[q + 2] * out[q + 2]
                  + out[q + 3] * out[q + 3])
    for i in range(q, q + 4):
        out[i] /= n

    # Ground contact (module docstring).
    if out[z] >= 0.0:
        if out[vz] >= 0.0:
            out[z] = 0.0
            if x[z] >= 0.0:  # was resting already: static friction, no creep sideways
                out[S.pos_ned_m] = x[S.pos_ned_m]
                out[S.pos_ned_m + 1] = x[S.pos_ned_m + 1]
            for i in range(3):
                out[S.vel_ned_m_s + i] = 0.0
                out[S.rate_frd_rad_s + i] = 0.0
            # heading of the start of the step; an already level attitude is kept exactly
            qw, qz = x[q], x[q + 3]
            if x[q + 1] != 0.0 or x[q + 2] != 0.0:
                nq = math.sqrt(qw * qw + qz * qz)
                if nq == 0.0:  # upside down: the heading is undefined, pick north
                    qw, qz, nq = 1.0, 0.0, 1.0
                qw, qz = qw / nq, qz / nq
            out[q] = qw
            out[q + 1] = 0.0
            out[q + 2] = 0.0
            out[q + 3] = qz
        else:
            out[z] = 0.0

    for i in range(S.size):
        if not math.isfinite(out[i]):
            return _DIVERGED
    return _OK


@njit
def _step_kernel(x, cmd, dt, p, env, out):
    status = _check_inputs(x, cmd, dt, env)
    if status != _OK:
        return status
    work = np.empty((8, N_RIGID))
    return _rk4(x, cmd, dt, p, env, out, work)


@njit
def _step_n_kernel(x, cmd, dt, n, p, env, out):
    """``n`` steps with the command (and environment) held; ``out`` gets the last state."""
    status = _check_inputs(x, cmd, dt, env)
    if status != _OK:
        return status
    work = np.empty((8, N_RIGID))
    a = x.copy()
    for _ in range(n):
        status = _rk4(a, cmd, dt, p, env, out, work)
        if status != _OK:
            return status
        for i in range(S.size):
            a[i] = out[i]
    for i in range(S.size):
        out[i] = a[i]
    return _OK


@njit
def _specific_force_kernel(x, w1, w2, w3, w4, p, env, out):
    """Accelerometer reading (non-gravitational acceleration) in FRD [m/s²] into ``out``."""
    wrench = np.empty((1, 4))
    _wrench(w1, w2, w3, w4, p, wrench, 0)
    dx = np.empty(N_RIGID)
    _derivative(x, wrench, 0, p, env, dx)
    q, v = S.q_frd_to_ned, S.vel_ned_m_s
    qw, qx, qy, qz = x[q], x[q + 1], x[q + 2], x[q + 3]
    # a − g e3 in NED; on the ground and not lifting off, the ground holds it: a = 0
    ax, ay, az = dx[v], dx[v + 1], dx[v + 2]
    if x[S.pos_ned_m + 2] >= 0.0 and az >= 0.0 and x[v + 2] >= 0.0:
        ax, ay, az = 0.0, 0.0, 0.0
    fx, fy, fz = ax, ay, az - p[_P.gravity_m_s2]
    # rotate into the body: R(q)ᵀ f
    out[0] = (1.0 - 2.0 * (qy * qy + qz * qz)) * fx + 2.0 * (qx * qy + qw * qz) * fy \
        + 2.0 * (qx * qz - qw * qy) * fz  # fmt: skip
    out[1] = 2.0 * (qx * qy - qw * qz) * fx + (1.0 - 2.0 * (qx * qx + qz * qz)) * fy \
        + 2.0 * (qy * qz + qw * qx) * fz  # fmt: skip
    out[2] = 2.0 * (qx * qz + qw * qy) * fx + 2.0 * (qy * qz - qw * qx) * fy \
        + (1.0 - 2.0 * (qx * qx + qy * qy)) * fz  # fmt: skip


# ------------------------------------------------------------------------- Python API


def make_state(
    pos_ned_m=(0.0, 0.0, 0.0),
    vel_ned_m_s=(0.0, 0.0, 0.0),
    quat=(1.0, 0.0, 0.0, 0.0),
    rate_frd_rad_s=(0.0, 0.0, 0.0),
    rotor_rad_s=(0.0, 0.0, 0.0, 0.0),
) -> np.ndarray:
    """A plant state vector; the defaults are landed at home, level, nose north, motors off.

    The quaternion is normalised (it must not be zero).
    """
    x = np.zeros(STATE_SIZE)
    x[POS] = pos_ned_m
    x[VEL] = vel_ned_m_s
    q = np.asarray(quat, dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"quat must be a finite non-zero 4-vector, got {quat!r}")
    x[QUAT] = q / n
    x[RATE] = rate_frd_rad_s
    x[ROTOR] = rotor_rad_s
    return x


class Quadrotor:
    """The simulated vehicle: an :class:`~sim.airframe.Airframe` plus its dynamics.

    The object holds no state of its own (the state is the array you pass), so one instance
    can step any number of vehicles of the same airframe.

    Parameters
    ----------
    airframe : Airframe
        Physical constants; packed once into the kernel's parameter vector.
    motor_efficiency : array_like (4,), optional
        Per-motor factor on thrust and drag torque (a failing motor: < 1); default 1.

    Examples
    --------
    >>> from sim.airframe import load_airframe
    >>> quad = Quadrotor(load_airframe("x500"))
    >>> x = quad.hover_state((0.0, 0.0, -10.0))
    >>> cmd = x[ROTOR].copy()
    >>> x = quad.step(x, cmd, 0.001)
    """

    def __init__(self, airframe: Airframe, motor_efficiency=None):
        self.airframe = airframe
        self.motor_efficiency = np.ones(4) if motor_efficiency is None else \
            np.array(motor_efficiency, dtype=np.float64)
        self._params = pack_params(airframe, self.motor_efficiency)
        self._params.setflags(write=False)
        self._allocation = allocation(airframe, self.motor_efficiency)
        self._hover_rad_s = airframe.hover_rotor_speed_rad_s

    # -- the hot path -------------------------------------------------------------------
    def step(self, state, rotor_cmd_rad_s, dt_s, env=None) -> np.ndarray:
        """Advance the plant by ``dt_s`` with the rotor command held over the step.

        Parameters
        ----------
        state : array_like (17,)
            Current state (not modified).
        rotor_cmd_rad_s : array_like (4,)
            Rotor speed commands [rad/s], saturated to the airframe's limits.
        dt_s : float
            Step [s], > 0.
        env : array_like (ENV_SIZE,), optional
            Wind, external force and torque held over the step (``sim.layout.ENV``);
            default: still air, no load.

        Returns
        -------
        ndarray (17,)
            The new state.

        Raises
        ------
        PlantDiverged
            On NaN/inf in the state, command or env, or a non-finite result (a ValueError).
        ValueError
            On a wrong shape or ``dt_s <= 0``.
        """
        x, cmd = state, rotor_cmd_rad_s
        # every tick passes the arrays the plant and the FC made: hand those to the kernel
        # as they are (np.asarray twice and the shape tuples cost a fifth of a step)
        if not (type(x) is _NDARRAY and type(cmd) is _NDARRAY and x.dtype is _F64
                and cmd.dtype is _F64 and x.shape == _STATE_SHAPE and cmd.shape == _CMD_SHAPE):
            x, cmd = self._coerce(state, rotor_cmd_rad_s)
        if env is None:
            env = _NO_ENV
        elif not (type(env) is _NDARRAY and env.dtype is _F64 and env.shape == _ENV_SHAPE):
            env = self._coerce_env(env)
        out = np.empty(STATE_SIZE)
        status = _step_kernel(x, cmd, float(dt_s), self._params, env, out)
        if status:
            _raise("Quadrotor.step", status)
        return out

    def step_n(self, state, rotor_cmd_rad_s, dt_s, n: int, env=None) -> np.ndarray:
        """``n`` calls of :meth:`step` with the same command and env, in one kernel call."""
        x, cmd = self._coerce(state, rotor_cmd_rad_s)
        env = _NO_ENV if env is None else self._coerce_env(env)
        n = int(n)
        if n < 0:
            raise ValueError(f"Quadrotor.step_n: n must be >= 0, got {n}")
        out = np.empty(STATE_SIZE)
        status = _step_n_kernel(x, cmd, float(dt_s), n, self._params, env, out)
        if status:
            _raise("Quadrotor.step_n", status)
        return out

    @staticmethod
    def _coerce(state, rotor_cmd_rad_s) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(state, dtype=np.float64)
        cmd = np.asarray(rotor_cmd_rad_s, dtype=np.float64)
        if x.shape != _STATE_SHAPE or cmd.shape != _CMD_SHAPE:
            raise ValueError(
                f"Quadrotor: state must have shape ({STATE_SIZE},) and rotor command (4,), "
                f"got {x.shape} and {cmd.shape}"
            )
        return x, cmd

    @staticmethod
    def _coerce_env(env) -> np.ndarray:
        e = np.asarray(env, dtype=np.float64)
        if e.shape != _ENV_SHAPE:
            raise ValueError(f"Quadrotor: env must have shape ({ENV_SIZE},), got {e.shape}")
        return e

    # -- helpers ------------------------------------------------------------------------
    def hover_state(self, pos_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> np.ndarray:
        """Level, at rest at ``pos_ned_m`` with every rotor at the analytic hover speed."""
        half = 0.5 * yaw_rad
        return make_state(
            pos_ned_m=pos_ned_m,
            quat=(math.cos(half), 0.0, 0.0, math.sin(half)),
            rotor_rad_s=(self._hover_rad_s,) * 4,
        )

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """The airframe's analytic hover speed [rad/s]."""
        return self._hover_rad_s

    def on_ground(self, state) -> bool:
        """Contact flag: the vehicle touches the ground (``z >= 0`` NED).

        After a step that ends in contact the plant puts ``z`` at exactly 0; the first step
        of a lift-off ends above it. This is the plant's truth, not a land detector.
        """
        return bool(state[S.pos_ned_m + 2] >= 0.0)

    def forces_torques(self, state) -> tuple[float, np.ndarray]:
        """Rotor wrench realised by the state's rotor speeds.

        Returns
        -------
        thrust_n : float
            Total thrust [N], along −z body.
        torque_frd_nm : ndarray (3,)
            Body torque [N m] (rotor thrust moments and drag torques; no gyroscopic term).

        Motor efficiencies below 1 (an injected failure) are included: this is what the
        rotors produce, not what the mixer asked for.
        """
        w = np.asarray(state, dtype=np.float64)[ROTOR]
        wrench = self._allocation @ (w * w)
        return float(wrench[0]), wrench[1:].copy()

    def specific_force_frd(self, state, rotor_cmd_rad_s=None, env=None) -> np.ndarray:
        """Accelerometer reading in FRD [m/s²]: ``Rᵀ (a − g e3)``, ground reaction included.

        The rotor speeds are the state's, except with ideal motors
        (``motor_time_constant_s == 0``) and a command given, where the (saturated) command
        is what acts. At rest on the ground it reads ``Rᵀ [0, 0, −g]``.
        """
        x = np.asarray(state, dtype=np.float64)
        if x.shape != (STATE_SIZE,):
            raise ValueError(f"state must have shape ({STATE_SIZE},), got {x.shape}")
        w = x[ROTOR]
        if rotor_cmd_rad_s is not None and self.airframe.motor_time_constant_s == 0.0:
            af = self.airframe
            w = np.clip(
                np.asarray(rotor_cmd_rad_s, dtype=np.float64),
                af.rotor_speed_min_rad_s,
                af.rotor_speed_max_rad_s,
            )
        out = np.empty(3)
        env = _NO_ENV if env is None else self._coerce_env(env)
        _specific_force_kernel(x, w[0], w[1], w[2], w[3], self._params, env, out)
        return out
