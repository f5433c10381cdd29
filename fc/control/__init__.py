"""The controller table (Crazyflie ``controller.c`` style), picked at run time by CTRL_TYPE.

=====  ======  ===============================================  ===========================
index  name    law                                              module
=====  ======  ===============================================  ===========================
0      quat    thesis sec. 3.3, quaternion state feedback       :mod:`fc.control.quaternion`
1      lqr     thesis sec. 3.2, Euler-angle LQR + Euler-Lagrange  :mod:`fc.control.lqr`
=====  ======  ===============================================  ===========================

Every controller has the same interface: ``name``, ``GAIN_SPECS``,
``__init__(airframe, gains=None)``, ``set_gains``, ``reset(state)``,
``update_position(state, sp)`` (position rate, holds its target),
``update_attitude(state) -> ControlOutput`` (attitude rate), ``update(state, sp)`` and
``status_text``.

Switching in flight (:func:`switch_controller`). Neither law has an integrator, so a law's
output is a function of (state, setpoint, held target, held heading). A switch is bumpless
in the sense that matters: the new law's first output is exactly what the new law asks for
at that state and setpoint (no stale target from an earlier activation, no default target
held until its next position tick) and it keeps holding the heading the old law held.
A difference between the two laws' demands at the switch remains (it is the laws'
difference, not a transient of the switch); no blending is added on top.
"""

from __future__ import annotations

from dataclasses import dataclass

from fc.control.base import ControllerBase
from fc.control.lqr import LqrController
from fc.control.quaternion import QuaternionController
from fc.control.setpoint import ControlOutput, Setpoint, SetpointError


@dataclass(frozen=True)
class ControllerEntry:
    """One row of the controller table."""

    name: str
    factory: type[ControllerBase]


CONTROLLERS: dict[int, ControllerEntry] = {
    0: ControllerEntry("quat", QuaternionController),
    1: ControllerEntry("lqr", LqrController),
}
"""Index (the CTRL_TYPE parameter value) -> entry."""


def controller_index(name_or_index: str | int) -> int:
    """The CTRL_TYPE index of ``"quat"``/``"lqr"``, ``0``/``1`` or ``"0"``/``"1"`` (as a
    command line gives it); ``ValueError`` naming the known ones otherwise."""
    if isinstance(name_or_index, str) and name_or_index.isdigit():
        name_or_index = int(name_or_index)
    if isinstance(name_or_index, int) and not isinstance(name_or_index, bool):
        if name_or_index in CONTROLLERS:
            return name_or_index
    else:
        for index, entry in CONTROLLERS.items():
            if entry.name == name_or_index:
                return index
    known = ", ".join(f"{i}={e.name}" for i, e in CONTROLLERS.items())
    raise ValueError(f"unknown controller {name_or_index!r}; known: {known}")


def controller_entry(name_or_index: str | int) -> ControllerEntry:
    """The table row of a controller (any form :func:`controller_index` takes)."""
    return CONTROLLERS[controller_index(name_or_index)]


def make_controller(name_or_index: str | int, airframe, gains: dict | None = None):
    """A new controller from the table (gains over ``airframe.controller[name]``)."""
    return controller_entry(name_or_index).factory(airframe, gains)


def switch_controller(old, new, state, sp: Setpoint | None = None):
    """Hand over from ``old`` to ``new`` in flight, bumplessly; returns ``new``.

    ``new.reset(state)``, then the heading ``old`` was holding is carried over, then (if a
    setpoint is given) one position update so ``new``'s held target is its own law's,
    computed now. Call it between ticks; the next ``update_attitude`` is the new law's.
    """
    new.reset(state)
    if old is not None and old.yaw_hold_rad == old.yaw_hold_rad:  # not NaN
        new.yaw_hold_rad = old.yaw_hold_rad
    if sp is not None:
        new.update_position(state, sp)
    return new


__all__ = [
    "CONTROLLERS",
    "ControlOutput",
    "ControllerEntry",
    "LqrController",
    "QuaternionController",
    "Setpoint",
    "SetpointError",
    "controller_entry",
    "controller_index",
    "make_controller",
    "switch_controller",
]
