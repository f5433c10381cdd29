"""Setpoints (NaN = not set) and controller outputs.

A :class:`Setpoint` is the one input struct of both controllers, as PX4's
``trajectory_setpoint`` / ``PositionControl`` input and MAVLink's
``SET_POSITION_TARGET_LOCAL_NED`` / ``SET_ATTITUDE_TARGET``: every component is a float and
NaN means "not set" (the ``type_mask`` idea). All vectors are NED [m, m/s, m/s²], the
attitude is a quaternion ``[w, x, y, z]`` rotating body FRD into NED.

Accepted combinations
---------------------
Three families, never mixed:

**Translation** (``q_att``, ``thrust_n`` and ``rate_frd_rad_s`` all unset). Each axis group,
``xy`` (north, east) and ``z`` (down), is controlled independently, by the first of:

==================  =============================  =====================================
group has           the group is controlled in     feed-forward used
==================  =============================  =====================================
position set        position                       velocity and acceleration if set
velocity set        velocity (position error 0)    acceleration if set
acceleration set    acceleration (open loop)       --
nothing set         refused
==================  =============================  =====================================

A vector field of the xy group must have x and y both set or both NaN. So e.g. xy position
with z velocity (a climb at fixed horizontal position) is accepted.

Heading: ``yaw_rad`` set -> track it (``yaw_rate_rad_s`` is its feed-forward, 0 if unset);
only ``yaw_rate_rad_s`` set -> rate control (the yaw error is taken as zero, the rate is
tracked); neither -> hold the heading the vehicle had when the heading became unset.

**Attitude** (``q_att`` with all 4 components and ``thrust_n`` >= 0 both set): direct
attitude control as ``SET_ATTITUDE_TARGET``. Position, velocity, acceleration, yaw and
yaw rate must all be unset; ``rate_frd_rad_s`` is an optional body-rate feed-forward
(desired body frame, all 3 components, 0 if unset). ``q_att`` must be a unit quaternion
within 1e-3 (it is renormalised); a 360-degree flip is a sequence of valid setpoints.

**Body rates** (``rate_frd_rad_s`` with all 3 components and ``thrust_n`` >= 0 set,
``q_att`` unset): the attitude loop tracks the body rates (FRD) with no attitude error
(PX4's Acro mode and ``SET_ATTITUDE_TARGET`` with the attitude ignored); translation fields,
yaw and yaw rate must be unset.

Everything else is refused with a :class:`SetpointError` naming the field: partial
vectors, translation fields mixed with an attitude or rate target, ``q_att`` without
thrust, thrust with neither ``q_att`` nor body rates, body rates without thrust,
infinities, negative thrust.

Both controllers call the same compiled :func:`resolve_setpoint`, so there is one source for
these rules; :meth:`Setpoint.validate` reports its verdict in words.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim._jit import njit
from sim.layout import layout
from sim.quat import heading_of

NAN = math.nan

# ------------------------------------------------------------------ resolved reference
# Layout of the array resolve_setpoint() fills (read by both controllers' kernels).
REF = layout(
    "Reference",
    pos_ned_m=3,  # position reference [m] (0 where unused)
    vel_ned_m_s=3,  # velocity reference [m/s] (0 where unused)
    acc_ned_m_s2=3,  # acceleration feed-forward [m/s^2] (0 where unused)
    mask_pos=3,  # 1 where the position error is fed back, else 0
    mask_vel=3,  # 1 where the velocity error is fed back, else 0
    yaw_rad=1,  # heading reference
    yaw_rate_rad_s=1,  # heading rate feed-forward
    yaw_hold_rad=1,  # heading held while yaw is unset, NaN when not holding
    q_att=4,  # attitude target (attitude mode), normalised
    thrust_n=1,  # collective thrust (attitude mode)
    rate_frd_rad_s=3,  # body-rate feed-forward (attitude mode), the body rates (rate mode)
)

MODE_TRANSLATION = 0
MODE_ATTITUDE = 1
#: body-rate mode: the controllers' held target has ``mode`` = 2 (both laws' TARGET layouts)
MODE_RATE = 2

# Refusal codes (negative) and their messages.
E_NONFINITE = -1
E_XY_POS = -2
E_XY_VEL = -3
E_XY_ACC = -4
E_NO_XY = -5
E_NO_Z = -6
E_ATT_MIXED = -7
E_ATT_YAW = -8
E_ATT_NO_THRUST = -9
E_THRUST_NO_ATT = -10
E_ATT_PARTIAL = -11
E_ATT_NORM = -12
E_RATE_NO_ATT = -13
E_RATE_PARTIAL = -14
E_THRUST_NEG = -15

MESSAGES = {
    E_NONFINITE: "a setpoint component is infinite (use NaN for 'not set')",
    E_XY_POS: "pos_ned_m: x and y must be both set or both NaN (xy group)",
    E_XY_VEL: "vel_ned_m_s: x and y must be both set or both NaN (xy group)",
    E_XY_ACC: "acc_ned_m_s2: x and y must be both set or both NaN (xy group)",
    E_NO_XY: "xy group: none of pos_ned_m, vel_ned_m_s, acc_ned_m_s2 is set",
    E_NO_Z: "z group: none of pos_ned_m, vel_ned_m_s, acc_ned_m_s2 is set",
    E_ATT_MIXED: "q_att or rate_frd_rad_s (attitude/rate mode) excludes pos_ned_m, "
                 "vel_ned_m_s and acc_ned_m_s2",
    E_ATT_YAW: "q_att or rate_frd_rad_s (attitude/rate mode) excludes yaw_rad and "
               "yaw_rate_rad_s",
    E_ATT_NO_THRUST: "q_att is set but thrust_n is not (attitude mode needs both)",
    E_THRUST_NO_ATT: "thrust_n is set but neither q_att (attitude mode) nor rate_frd_rad_s "
                     "(rate mode) is",
    E_ATT_PARTIAL: "q_att: all 4 components must be set, or none",
    E_ATT_NORM: "q_att must be a unit quaternion (|q| within 1e-3 of 1)",
    E_RATE_NO_ATT: "rate_frd_rad_s is set but thrust_n is not (rate mode needs both)",
    E_RATE_PARTIAL: "rate_frd_rad_s: all 3 components must be set, or none",
    E_THRUST_NEG: "thrust_n must be >= 0",
}


@njit
def _count_set(v, n):
    c = 0
    for i in range(n):
        if not math.isnan(v[i]):
            c += 1
    return c


@njit
def _any_inf(v, n):
    for i in range(n):
        if math.isinf(v[i]):
            return True
    return False


@njit
def resolve_setpoint(pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate, cur_yaw, yaw_hold, ref):
    """Classify a setpoint and fill the reference array ``ref`` (layout :data:`REF`).

    ``cur_yaw`` is the vehicle's heading now and ``yaw_hold`` the heading held so far (NaN
    if none); ``ref[REF.yaw_hold_rad]`` returns the hold to keep. Returns ``MODE_TRANSLATION``,
    ``MODE_ATTITUDE`` or a negative refusal code (``E_*``, module docstring).
    """
    if (
        _any_inf(pos, 3)
        or _any_inf(vel, 3)
        or _any_inf(acc, 3)
        or math.isinf(yaw)
        or math.isinf(yaw_rate)
        or _any_inf(q_att, 4)
        or math.isinf(thrust)
        or _any_inf(rate, 3)
    ):
        return E_NONFINITE
    for i in range(REF.size):
        ref[i] = 0.0
    ref[REF.yaw_hold_rad] = NAN
    n_q = _count_set(q_att, 4)
    n_rate = _count_set(rate, 3)
    has_thrust = not math.isnan(thrust)
    n_trans = _count_set(pos, 3) + _count_set(vel, 3) + _count_set(acc, 3)

    if n_q == 0 and (has_thrust or n_rate > 0):  # ------------------------- body rates
        if not has_thrust:
            return E_RATE_NO_ATT
        if n_rate == 0:
            return E_THRUST_NO_ATT
        if n_trans > 0:
            return E_ATT_MIXED
        if not (math.isnan(yaw) and math.isnan(yaw_rate)):
            return E_ATT_YAW
        if n_rate != 3:
            return E_RATE_PARTIAL
        if thrust < 0.0:
            return E_THRUST_NEG
        ref[REF.thrust_n] = thrust
        for i in range(3):
            ref[REF.rate_frd_rad_s + i] = rate[i]
        ref[REF.yaw_rad] = cur_yaw
        return MODE_RATE
    if n_q > 0:  # ------------------------------------------------------------ attitude
        if n_q != 4:
            return E_ATT_PARTIAL
        if not has_thrust:
            return E_ATT_NO_THRUST
        if n_trans > 0:
            return E_ATT_MIXED
        if not (math.isnan(yaw) and math.isnan(yaw_rate)):
            return E_ATT_YAW
        if n_rate != 0 and n_rate != 3:
            return E_RATE_PARTIAL
        if thrust < 0.0:
            return E_THRUST_NEG
        nq = math.sqrt(q_att[0] ** 2 + q_att[1] ** 2 + q_att[2] ** 2 + q_att[3] ** 2)
        if abs(nq - 1.0) > 1e-3:
            return E_ATT_NORM
        for i in range(4):
            ref[REF.q_att + i] = q_att[i] / nq
        ref[REF.thrust_n] = thrust
        if n_rate == 3:
            for i in range(3):
                ref[REF.rate_frd_rad_s + i] = rate[i]
        ref[REF.yaw_rad] = heading_of(ref[REF.q_att : REF.q_att + 4])
        return MODE_ATTITUDE

    # ------------------------------------------------------------------- translation
    for v, code in ((pos, E_XY_POS), (vel, E_XY_VEL), (acc, E_XY_ACC)):
        if math.isnan(v[0]) != math.isnan(v[1]):
            return code
    for axis in range(3):
        if not math.isnan(pos[axis]):
            ref[REF.pos_ned_m + axis] = pos[axis]
            ref[REF.mask_pos + axis] = 1.0
            ref[REF.mask_vel + axis] = 1.0
            if not math.isnan(vel[axis]):
                ref[REF.vel_ned_m_s + axis] = vel[axis]
        elif not math.isnan(vel[axis]):
            ref[REF.vel_ned_m_s + axis] = vel[axis]
            ref[REF.mask_vel + axis] = 1.0
        elif math.isnan(acc[axis]):
            return E_NO_XY if axis < 2 else E_NO_Z
        if not math.isnan(acc[axis]):
            ref[REF.acc_ned_m_s2 + axis] = acc[axis]

    if not math.isnan(yaw):
        ref[REF.yaw_rad] = yaw
        ref[REF.yaw_rate_rad_s] = 0.0 if math.isnan(yaw_rate) else yaw_rate
    elif not math.isnan(yaw_rate):
        ref[REF.yaw_rad] = cur_yaw  # rate control: no heading error, the rate is tracked
        ref[REF.yaw_rate_rad_s] = yaw_rate
    else:
        hold = cur_yaw if math.isnan(yaw_hold) else yaw_hold
        ref[REF.yaw_rad] = hold
        ref[REF.yaw_hold_rad] = hold
    return MODE_TRANSLATION


@njit
def _classify(pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate):
    """:func:`resolve_setpoint`'s verdict alone (its reference array made here: a numpy
    array made in Python and passed in cost ~0.2 µs of a ~0.9 µs check)."""
    return resolve_setpoint(pos, vel, acc, yaw, yaw_rate, q_att, thrust, rate, 0.0, NAN,
                            np.empty(REF.size))


class SetpointError(ValueError):
    """A setpoint combination the controllers refuse; the message names the field."""


_F64 = np.dtype(np.float64)
_NAN3, _NAN4 = np.full(3, NAN), np.full(4, NAN)
_NAN3.setflags(write=False)
_NAN4.setflags(write=False)


def _vec(value, n: int, name: str) -> np.ndarray:
    # a float vector or a list of the right length, the common inputs, skips the reshape
    # and the shape check
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,):
        return value.copy()
    if type(value) is list and len(value) == n:
        a = np.array(value, dtype=np.float64)
        if a.ndim == 1:
            return a
    a = np.array(value, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise SetpointError(f"{name} must have {n} components, got shape {np.shape(value)}")
    return a


def _nan3() -> np.ndarray:
    return _NAN3.copy()  # np.full costs ten times more


@dataclass
class Setpoint:
    """What the vehicle should do now (NED, SI; NaN = not set). See the module docstring.

    Attributes
    ----------
    pos_ned_m : ndarray (3,)
        Position [m].
    vel_ned_m_s : ndarray (3,)
        Velocity [m/s] (reference in velocity mode, feed-forward in position mode).
    acc_ned_m_s2 : ndarray (3,)
        Acceleration [m/s²] (feed-forward, or the reference in acceleration mode).
    yaw_rad : float
        Heading [rad].
    yaw_rate_rad_s : float
        Heading rate [rad/s].
    q_att : ndarray (4,)
        Direct attitude target ``[w, x, y, z]`` body->NED (attitude mode).
    thrust_n : float
        Collective thrust [N] with ``q_att``.
    rate_frd_rad_s : ndarray (3,)
        Body-rate feed-forward [rad/s] with ``q_att`` (flips); without ``q_att``, the body
        rates to track (rate mode, with ``thrust_n``).

    Examples
    --------
    >>> sp = Setpoint.position((0.0, 0.0, -2.0), yaw_rad=0.0)
    >>> sp.validate()
    """

    pos_ned_m: np.ndarray = field(default_factory=_nan3)
    vel_ned_m_s: np.ndarray = field(default_factory=_nan3)
    acc_ned_m_s2: np.ndarray = field(default_factory=_nan3)
    yaw_rad: float = NAN
    yaw_rate_rad_s: float = NAN
    q_att: np.ndarray = field(default_factory=_NAN4.copy)
    thrust_n: float = NAN
    rate_frd_rad_s: np.ndarray = field(default_factory=_nan3)

    def __post_init__(self) -> None:
        # Coerced once here, so the controllers can hand the arrays to their kernels as is.
        self.pos_ned_m = _vec(self.pos_ned_m, 3, "pos_ned_m")
        self.vel_ned_m_s = _vec(self.vel_ned_m_s, 3, "vel_ned_m_s")
        self.acc_ned_m_s2 = _vec(self.acc_ned_m_s2, 3, "acc_ned_m_s2")
        self.q_att = _vec(self.q_att, 4, "q_att")
        self.rate_frd_rad_s = _vec(self.rate_frd_rad_s, 3, "rate_frd_rad_s")
        self.yaw_rad = float(self.yaw_rad)
        self.yaw_rate_rad_s = float(self.yaw_rate_rad_s)
        self.thrust_n = float(self.thrust_n)

    def kernel_fields(self) -> tuple:
        """The fields in the order the controllers' position kernels take them (after
        the state): pos, vel, acc, yaw, yaw rate, q_att, thrust, body-rate feed-forward."""
        return (self.pos_ned_m, self.vel_ned_m_s, self.acc_ned_m_s2, self.yaw_rad,
                self.yaw_rate_rad_s, self.q_att, self.thrust_n, self.rate_frd_rad_s)

    # -- constructors for the common cases -------------------------------------------------
    @classmethod
    def position(
        cls, pos_ned_m, vel_ned_m_s=None, acc_ned_m_s2=None, yaw_rad=NAN, yaw_rate_rad_s=NAN
    ) -> Setpoint:
        """Position with optional velocity/acceleration feed-forward."""
        return cls(
            pos_ned_m=pos_ned_m,
            vel_ned_m_s=_nan3() if vel_ned_m_s is None else vel_ned_m_s,
            acc_ned_m_s2=_nan3() if acc_ned_m_s2 is None else acc_ned_m_s2,
            yaw_rad=yaw_rad,
            yaw_rate_rad_s=yaw_rate_rad_s,
        )

    @classmethod
    def of_floats(cls, pos_ned_m, vel_ned_m_s, acc_ned_m_s2,
                  yaw_rad: float, yaw_rate_rad_s: float) -> Setpoint:
        """A position setpoint from three sequences (lists, tuples) of 3 floats and two
        floats, as a trajectory computes them at the navigator rate: the arrays are built
        directly, without the coercion and checks of the constructor (a third of a
        navigator tick). Sets every field (test_setpoint.py checks it against the
        constructor)."""
        sp = cls.__new__(cls)
        # each an empty array filled item by item: ~0.25 µs against ~0.35 for np.array of
        # the list (and a list of the wrong length raises here)
        sp.pos_ned_m = p = np.empty(3)
        p[0], p[1], p[2] = pos_ned_m
        sp.vel_ned_m_s = v = np.empty(3)
        v[0], v[1], v[2] = vel_ned_m_s
        sp.acc_ned_m_s2 = a = np.empty(3)
        a[0], a[1], a[2] = acc_ned_m_s2
        sp.yaw_rad = float(yaw_rad)
        sp.yaw_rate_rad_s = float(yaw_rate_rad_s)
        sp.q_att = _NAN4.copy()
        sp.thrust_n = NAN
        sp.rate_frd_rad_s = _NAN3.copy()
        return sp

    @classmethod
    def attitude(cls, q_att, thrust_n, rate_frd_rad_s=None) -> Setpoint:
        """Direct attitude target with collective thrust and optional body-rate feed-forward."""
        return cls(
            q_att=q_att,
            thrust_n=thrust_n,
            rate_frd_rad_s=_nan3() if rate_frd_rad_s is None else rate_frd_rad_s,
        )

    @classmethod
    def rates(cls, rate_frd_rad_s, thrust_n) -> Setpoint:
        """Body rates FRD [rad/s] with collective thrust [N] (rate mode, PX4's Acro)."""
        return cls(rate_frd_rad_s=rate_frd_rad_s, thrust_n=thrust_n)

    # -- checks ---------------------------------------------------------------------------
    def classify(self) -> int:
        """``MODE_TRANSLATION``, ``MODE_ATTITUDE``, ``MODE_RATE`` or a negative refusal
        code."""
        return _classify(self.pos_ned_m, self.vel_ned_m_s, self.acc_ned_m_s2, self.yaw_rad,
                         self.yaw_rate_rad_s, self.q_att, self.thrust_n, self.rate_frd_rad_s)

    def validate(self) -> None:
        """Raise :class:`SetpointError` if the combination of set fields is refused."""
        # (classify's call inlined: this is every offboard setpoint's entry check)
        code = _classify(self.pos_ned_m, self.vel_ned_m_s, self.acc_ned_m_s2, self.yaw_rad,
                         self.yaw_rate_rad_s, self.q_att, self.thrust_n, self.rate_frd_rad_s)
        if code < 0:
            raise SetpointError(MESSAGES[code])

    @property
    def is_attitude(self) -> bool:
        """True for an attitude-mode setpoint (``q_att`` + ``thrust_n``)."""
        return not math.isnan(self.q_att[0])

    @property
    def is_rate(self) -> bool:
        """True for a body-rate setpoint (``rate_frd_rad_s`` + ``thrust_n``, no ``q_att``)."""
        return math.isnan(self.q_att[0]) and not math.isnan(self.thrust_n)


def refusal(code: int) -> SetpointError:
    """The exception for a refusal code returned by a controller kernel."""
    return SetpointError(MESSAGES.get(code, f"setpoint refused (code {code})"))


@dataclass
class ControlOutput:
    """What a controller commands now.

    Attributes
    ----------
    thrust_n : float
        Collective thrust [N] along body −z, >= 0.
    torque_frd_nm : ndarray (3,)
        Body torque FRD [N m].
    q_target : ndarray (4,)
        Attitude target actually used [w, x, y, z] body->NED (logs and telemetry).
    singular : bool
        The Euler-LQR is near its pitch ±90° singularity (always False for the quaternion
        controller).
    """

    thrust_n: float
    torque_frd_nm: np.ndarray
    q_target: np.ndarray
    singular: bool = False
