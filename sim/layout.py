"""One definition of every packed ``float64`` vector: the plant state, packed parameters,
held targets and resolved references.

The kernels pass flat arrays (one argument, no per-call allocation, numba-friendly), so
each array needs a layout. A layout is declared once, as field widths in order, with
:func:`layout`; the offsets are computed from the widths, never kept by hand. The result
is a named tuple of offsets whose last field, ``size``, is the total length::

    >>> REF = layout("Ref", pos=3, yaw=1, q=4)
    >>> REF
    Ref(pos=0, yaw=3, q=4, size=8)
    >>> REF.q, width(REF, "q"), span(REF, "q")
    (4, 4, slice(4, 8, None))

numba freezes a global named tuple of integers into constants, so ``x[REF.q + 1]`` in a
kernel compiles to the same fixed offset as a literal (``benchmarks/bench_micro.py``
measures the kernels). In plain Python, :func:`slices` gives the fields as slices.

The layouts shared between modules live here: :data:`STATE` (the plant's state, which
is also the estimator's output and what the controllers read), :data:`ENV` and
:data:`IMU` (a sample of the simulated IMU, read by the estimator). A layout private to one
module (a controller's packed gains, its held target) is declared in that module with the
same :func:`layout`. ``tests/sim/test_layout.py`` checks that the layouts agree where they
meet.
"""

from __future__ import annotations

from collections import namedtuple
from typing import Any


def layout(typename: str, **widths: int) -> Any:
    """A named tuple of each field's offset (in declaration order), then ``size``.

    ``widths`` maps a field name to its number of ``float64`` elements (>= 1). The class
    keeps the widths (:func:`width`).
    """
    if "size" in widths:
        raise ValueError("'size' is the layout's total length, not a field name")
    offsets, at = [], 0
    for name, w in widths.items():
        if not (isinstance(w, int) and w >= 1):
            raise ValueError(f"{typename}.{name}: width must be an int >= 1, got {w!r}")
        offsets.append(at)
        at += w
    cls = namedtuple(typename, [*widths, "size"])
    cls.widths = dict(widths)
    return cls(*offsets, at)


def width(lay, name: str) -> int:
    """Number of elements of field ``name`` of the layout ``lay``."""
    return type(lay).widths[name]


def span(lay, name: str) -> slice:
    """The slice of field ``name`` of the layout ``lay``."""
    start = getattr(lay, name)
    return slice(start, start + width(lay, name))


def fields(lay) -> tuple[str, ...]:
    """The field names of ``lay`` in order (without ``size``)."""
    return tuple(type(lay).widths)


def slices(lay) -> Any:
    """A named tuple of each field's slice (for plain-Python code: ``x[S.pos_ned_m]``)."""
    names = fields(lay)
    cls = namedtuple(type(lay).__name__ + "Slices", names)
    return cls(*(span(lay, n) for n in names))


# ------------------------------------------------------------------------ the plant state
STATE = layout(
    "State",
    pos_ned_m=3,  # position NED [m], origin at home (z = 0 is the ground)
    vel_ned_m_s=3,  # velocity NED [m/s]
    q_frd_to_ned=4,  # attitude [w, x, y, z], rotates body FRD vectors into NED
    rate_frd_rad_s=3,  # body rates FRD [rad/s]
    rotor_rad_s=4,  # rotor speeds [rad/s], motor order of the airframe's frame
)
"""The plant state (``sim.quadrotor``), the estimate (``fc.vehicle``'s ``est``), and what
the controllers read: ``State(pos_ned_m=0, vel_ned_m_s=3, q_frd_to_ned=6,
rate_frd_rad_s=10, rotor_rad_s=13, size=17)``. The rigid body is the first
``STATE.rotor_rad_s`` (13) elements; the rotors follow."""

STATE_SLICES = slices(STATE)
""":data:`STATE`'s fields as slices."""

# ------------------------------------------------------------------ the plant environment
ENV = layout(
    "Env",
    wind_ned_m_s=3,  # wind: velocity of the air over the ground, NED [m/s]
    force_ned_n=3,  # external force on the centre of mass, NED [N]
    torque_frd_nm=3,  # external torque, body FRD [N m]
)
"""What the world does to the plant besides its rotors, held over a step like the rotor
command: filled by ``sim.disturbances``, read by ``sim.quadrotor``'s kernel; zeros are
still air and no external load."""

ENV_SLICES = slices(ENV)
""":data:`ENV`'s fields as slices."""

# ------------------------------------------------------------------ the IMU sample
IMU = layout(
    "Imu",
    gyro_frd_rad_s=3,  # body rate FRD [rad/s]
    accel_frd_m_s2=3,  # specific force FRD [m/s^2] (reads -g up at rest)
)
"""One IMU sample: written by ``sim.sensors`` (its turn-on/drifting bias has the same
layout), read by ``fc.estimator``."""

IMU_SLICES = slices(IMU)
""":data:`IMU`'s fields as slices."""
