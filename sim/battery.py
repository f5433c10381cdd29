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
        nominal_v = self.cells * 0.5 * (self.cell_full_v + self.cell_empty_v)
        self.current_a = (rotor_power_w / self.efficiency / nominal_v + self.avionics_a) \
            if armed else self.avionics_a
        if self.drain_s > 0.0:
            used = dt_s / self.drain_s if armed else 0.0
        else:
            used = self.current_a * dt_s / 3600.0 / (self.capacity_mah / 1000.0)
        self.remaining = max(self.min_remaining, self.remaining - used)

    def reading(self) -> tuple[float, float, float]:
        """(voltage [V], current [A], remaining 0..1), as the FC's power module reads it."""
        return self.voltage_v, self.current_a, self.remaining
