"""What both controllers share: gain tables, the held target, the two-rate update.

A controller is a plain object with no I/O, no clock and no parameter store (PX4's
``AttitudeControl`` style): the module around it pushes gains in with :meth:`set_gains`.
Its state is the target it holds between position ticks (zero-order hold, as on a board)
and the heading it holds while the setpoint leaves the yaw unset.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from fc.control.setpoint import ControlOutput, Setpoint
from sim.layout import STATE_SLICES

GainSpec = tuple[str, float, float, float, str, str]
"""``(key, default, min, max, unit, description)``; ``fc.params`` turns each into a parameter."""


class ControllerBase:
    """Gain bookkeeping and the ``update`` convenience; subclasses supply the laws.

    Subclasses set ``name``, ``GAIN_SPECS`` and implement :meth:`_apply_gains`,
    :meth:`reset`, :meth:`update_position` and :meth:`update_attitude`.
    """

    name: ClassVar[str] = ""
    GAIN_SPECS: ClassVar[tuple[GainSpec, ...]] = ()

    def __init__(self, airframe, gains: dict | None = None):
        self.airframe = airframe
        self.status_text: str | None = None
        """Latest event for a STATUSTEXT (e.g. the Euler singularity); the consumer sends it
        and sets it back to None."""
        self._yaw_hold = np.full(1, math.nan)  # [rad]; NaN = not holding (kernel-owned)
        self._gains: dict[str, float] = {spec[0]: float(spec[1]) for spec in self.GAIN_SPECS}
        table = dict(getattr(airframe, "controller", {}).get(self.name, {}))
        self._check(table, f"airframe {getattr(airframe, 'name', '?')!r} [controller.{self.name}]")
        self._gains.update({k: float(v) for k, v in table.items()})
        if gains:
            self._check(gains, f"{self.name} gains")
            self._gains.update({k: float(v) for k, v in gains.items()})
        self._apply_gains()

    # -- gains ----------------------------------------------------------------------------
    @classmethod
    def _check(cls, gains: dict, where: str) -> None:
        specs = {s[0]: s for s in cls.GAIN_SPECS}
        for key, value in gains.items():
            if key not in specs:
                raise ValueError(f"{where}: unknown gain {key!r}; known: {sorted(specs)}")
            _, _, lo, hi, unit, _ = specs[key]
            v = float(value)
            if not (lo <= v <= hi):
                raise ValueError(f"{where}: {key} = {v} outside [{lo}, {hi}] {unit}")

    @property
    def gains(self) -> dict[str, float]:
        """The gains in force (a copy)."""
        return dict(self._gains)

    def set_gains(self, gains: dict) -> None:
        """Change some gains (keys of ``GAIN_SPECS``; range-checked, all or nothing)."""
        self._check(gains, f"{self.name} gains")
        old = dict(self._gains)
        self._gains.update({k: float(v) for k, v in gains.items()})
        try:
            self._apply_gains()
        except Exception:
            self._gains = old
            self._apply_gains()
            raise

    def _apply_gains(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- heading hold (for bumpless switching) -----------------------------------------------
    @property
    def yaw_hold_rad(self) -> float:
        """Heading held while the setpoint's yaw is unset [rad] (NaN: not holding)."""
        return float(self._yaw_hold[0])

    @yaw_hold_rad.setter
    def yaw_hold_rad(self, value: float) -> None:
        self._yaw_hold[0] = float(value)

    # -- the two loops ----------------------------------------------------------------------
    def reset(self, state) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def update_position(self, state, sp: Setpoint) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def update_attitude(self, state) -> ControlOutput:  # pragma: no cover - abstract
        raise NotImplementedError

    def update(self, state, sp: Setpoint) -> ControlOutput:
        """Position then attitude loop on the same state (both rates at once)."""
        self.update_position(state, sp)
        return self.update_attitude(state)


def rotor_thrust_n(airframe, state) -> float:
    """Collective thrust the state's rotor speeds produce [N] (for a bumpless reset)."""
    w = np.asarray(state, dtype=np.float64)[STATE_SLICES.rotor_rad_s]
    return float(airframe.k_thrust * np.dot(w, w))
