"""Quaternion and rotation helpers.

Convention (MAVLink's, and the project's everywhere): ``q = [w, x, y, z]``, Hamilton product,
``q`` rotates body (FRD) vectors into the world (NED) frame: ``v_ned = q ⊗ v_body ⊗ q*``.
Euler angles are ZYX: yaw ψ about z (down), then pitch θ, then roll φ.

All functions take and return ``numpy.float64`` arrays and are numba-compiled; they do
scalar arithmetic on purpose (numpy's per-call overhead dominates 3- and 4-vectors). The
``*_t`` forms take components and return a tuple: the same arithmetic without an array
(a compiled loop calling them allocates nothing; each small array allocated in numba costs
~50-100 ns, more than the arithmetic), and the array forms are built on them, so each
equation has one source.
"""

from __future__ import annotations

import math

import numpy as np

from sim._jit import njit


@njit
def multiply_t(pw, px, py, pz, qw, qx, qy, qz):
    """Hamilton product ``p ⊗ q`` of components, as a tuple ``(w, x, y, z)``."""
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


@njit
def multiply(p, q):
    """Hamilton product ``p ⊗ q``."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = multiply_t(p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3])
    return out


@njit
def conjugate(q):
    """``q*``; the inverse rotation for a unit quaternion."""
    out = np.empty(4)
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


@njit
def normalize(q):
    """``q / |q|``."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = np.empty(4)
    out[0] = q[0] / n
    out[1] = q[1] / n
    out[2] = q[2] / n
    out[3] = q[3] / n
    return out


@njit
def to_dcm(q):
    """Rotation matrix R (3x3) with ``v_ned = R @ v_body``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - w * z)
    r[0, 2] = 2.0 * (x * z + w * y)
    r[1, 0] = 2.0 * (x * y + w * z)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - w * x)
    r[2, 0] = 2.0 * (x * z - w * y)
    r[2, 1] = 2.0 * (y * z + w * x)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


@njit
def rotate_t(w, x, y, z, vx, vy, vz):
    """:func:`rotate` of components, as a tuple ``(x, y, z)``."""
    # t = 2 (q_vec × v); v' = v + w t + q_vec × t  (the usual 15-flop form)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


@njit
def rotate(q, v):
    """``q ⊗ [0, v] ⊗ q*``: a body vector expressed in the world frame."""
    out = np.empty(3)
    out[0], out[1], out[2] = rotate_t(q[0], q[1], q[2], q[3], v[0], v[1], v[2])
    return out


@njit
def rotate_inverse(q, v):
    """``q* ⊗ [0, v] ⊗ q``: a world vector expressed in the body frame."""
    return rotate(conjugate(q), v)


@njit
def from_euler(roll_rad, pitch_rad, yaw_rad):
    """Quaternion of the ZYX Euler angles (yaw, then pitch, then roll)."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = from_euler_t(roll_rad, pitch_rad, yaw_rad)
    return out


@njit
def from_euler_t(roll_rad, pitch_rad, yaw_rad):
    """:func:`from_euler` as a tuple ``(w, x, y, z)``."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


@njit
def to_euler(q):
    """ZYX Euler angles ``[roll, pitch, yaw]`` [rad]; pitch clipped to ±π/2 at the poles."""
    out = np.empty(3)
    out[0], out[1], out[2] = to_euler_t(q[0], q[1], q[2], q[3])
    return out


@njit
def to_euler_t(w, x, y, z):
    """:func:`to_euler` of components, as a tuple ``(roll, pitch, yaw)``."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return roll, math.asin(s), heading_of_t(w, x, y, z)


@njit
def heading_of(q):
    """Heading (ZYX yaw) [rad] of the attitude ``q``: :func:`to_euler`'s third angle."""
    return heading_of_t(q[0], q[1], q[2], q[3])


@njit
def heading_of_t(w, x, y, z):
    """:func:`heading_of` of components."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@njit
def wrap_pi(a):
    """Angle [rad] wrapped to [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit
def from_axis_angle(axis, angle_rad):
    """Rotation of ``angle_rad`` about the unit vector ``axis``."""
    s = math.sin(0.5 * angle_rad)
    out = np.empty(4)
    out[0] = math.cos(0.5 * angle_rad)
    out[1] = axis[0] * s
    out[2] = axis[1] * s
    out[3] = axis[2] * s
    return out


@njit
def log_vector(q):
    """Rotation vector ``2 ln q`` [rad] (axis × angle) of a unit quaternion.

    Uses ``atan2(|v|, w)`` rather than ``acos(w)``: accurate near zero rotation, where
    ``acos`` loses half the significant digits. The angle is in [0, 2π]; callers that want
    the short way round flip ``q`` to ``w >= 0`` first.
    """
    out = np.empty(3)
    out[0], out[1], out[2] = log_vector_t(q[0], q[1], q[2], q[3])
    return out


@njit
def log_vector_t(w, vx, vy, vz):
    """:func:`log_vector` of components, as a tuple ``(x, y, z)``."""
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vn < 1e-12 and w > 0.0:
        # 2 ln q -> 2 v / w for tiny rotations: atan2(vn, w) / vn = 1/w to within 1e-24
        # (and no 0/0 when |v| underflows to zero)
        k = 2.0 / w
    elif vn == 0.0:
        # w <= 0 and v = 0: angle 2π (or a zero quaternion), the identity rotation
        k = 0.0
    else:
        # also for w < 0 with a tiny v: the angle is then near 2π, not near 0
        k = 2.0 * math.atan2(vn, w) / vn
    return k * vx, k * vy, k * vz


@njit
def exp_vector(rotvec):
    """Unit quaternion ``exp(rotvec / 2)``: inverse of :func:`log_vector`."""
    angle = math.sqrt(rotvec[0] ** 2 + rotvec[1] ** 2 + rotvec[2] ** 2)
    out = np.empty(4)
    if angle < 1e-12:
        out[0] = 1.0
        out[1] = 0.5 * rotvec[0]
        out[2] = 0.5 * rotvec[1]
        out[3] = 0.5 * rotvec[2]
        return normalize(out)
    s = math.sin(0.5 * angle) / angle
    out[0] = math.cos(0.5 * angle)
    out[1] = rotvec[0] * s
    out[2] = rotvec[1] * s
    out[3] = rotvec[2] * s
    return out


def identity() -> np.ndarray:
    """The identity rotation (level, nose north)."""
    return np.array([1.0, 0.0, 0.0, 0.0])
