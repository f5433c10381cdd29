"""A simulated battery: charge drawn by the rotors, voltage from the state of charge.

Kept deliberately simple (this is a failsafe test bench, not a battery model): the current
is what the rotors' mechanical power ``P = Σ k_Q Ω³`` draws at an assumed 70 % drive
efficiency (plus a small avionics load), the open-circuit voltage is linear in the state
of charge between the cells' empty and full voltages, and a fixed internal resistance
sags it under load. ``drain_s`` > 0 replaces the physics with PX4's ``SIM_BAT_DRAIN``
behaviour: full to empty in that many seconds while armed.
"""

from __future__ import annotations

from dataclasses import dataclass

from sim._jit import njit
from sim.layout import STATE

_W = STATE.rotor_rad_s


@njit
def rotor_power_w(state, k_drag):
    """Mechanical power the rotors draw, ``P = k_Q Σ Ω³`` [W] (state layout sim.layout)."""
    w0, w1, w2, w3 = state[_W], state[_W + 1], state[_W + 2], state[_W + 3]
    return k_drag * (w0 ** 3 + w1 ** 3 + w2 ** 3 + w3 ** 3)


@njit
def drain(rotor_power_w, armed, dt_s, cells, cell_full_v, cell_empty_v, efficiency,
          avionics_a, drain_s, capacity_mah, min_remaining, remaining):
    """:meth:`Battery.update` as a kernel (the flight loop's compiled segment calls it
    too, fc/segment.py): returns ``(current_a, remaining)``."""
    nominal_v = cells * 0.5 * (cell_full_v + cell_empty_v)
    current_a = (rotor_power_w / efficiency / nominal_v + avionics_a) if armed else avionics_a
    if drain_s > 0.0:
        used = dt_s / drain_s if armed else 0.0
    else:
        used = current_a * dt_s / 3600.0 / (capacity_mah / 1000.0)
    return current_a, max(min_remaining, remaining - used)


@dataclass
class Battery:
    cells: int = 4
    capacity_mah: float = 5000.0
    cell_full_v: float = 4.2
    cell_empty_v: float = 3.5
    internal_resistance_ohm: float = 0.02
    avionics_a: float = 0.3
    efficiency: float = 0.7
    remaining: float = 1.0  # state of charge, 0..1
    current_a: float = 0.0
    drain_s: float = 0.0  # >0: linear drain while armed (PX4 SIM_BAT_DRAIN)
    min_remaining: float = 0.0  # never drain below (PX4 SIM_BAT_MIN_PCT / 100)

    @classmethod
    def from_airframe(cls, airframe) -> Battery:
        b = airframe.battery or {}
        return cls(cells=int(b.get("cells", 4)), capacity_mah=float(b.get("capacity_mah", 5000)),
                   cell_full_v=float(b.get("cell_voltage_full_v", 4.2)),
                   cell_empty_v=float(b.get("cell_voltage_empty_v", 3.5)))

    @property
    def voltage_v(self) -> float:
        per_cell = self.cell_empty_v + (self.cell_full_v - self.cell_empty_v) * self.remaining
        return max(0.0, self.cells * per_cell - self.current_a * self.internal_resistance_ohm)

    def update(self, rotor_power_w: float, armed: bool, dt_s: float) -> None:
        """Draw charge for ``dt_s`` seconds at the given rotor mechanical power [W]."""
        self.current_a, self.remaining = drain(
            float(rotor_power_w), bool(armed), float(dt_s), int(self.cells),
            *self.constants(), float(self.remaining))

    def constants(self) -> tuple[float, ...]:
        """The :func:`drain` arguments after ``cells`` up to ``remaining``, as floats."""
        return (float(self.cell_full_v), float(self.cell_empty_v), float(self.efficiency),
                float(self.avionics_a), float(self.drain_s), float(self.capacity_mah),
                float(self.min_remaining))

    def reading(self) -> tuple[float, float, float]:
        """(voltage [V], current [A], remaining 0..1), as the FC's power module reads it."""
        return self.voltage_v, self.current_a, self.remaining
