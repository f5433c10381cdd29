"""The flight log of an offline flight: its columns, named once, and the log itself.

:data:`COLUMNS` is the one definition of what a flight records (name, width, unit, what):
the recorder (fc/lab/flight.py) writes rows laid out by it, :class:`FlightLog` has one
array per column, and the file formats are derived from it.
"""

from __future__ import annotations

import ast
from collections import namedtuple
from dataclasses import dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np

from sim.layout import STATE, layout, span


class Column(NamedTuple):
    name: str
    width: int  # 1: a scalar per sample, else a vector of this many values
    unit: str
    what: str
    flag: bool = False  # stored as 0/1 in the recorder's rows, a bool in the log


#: what a flight records, in row order (one row per flight_log task run, 100 Hz)
COLUMNS: tuple[Column, ...] = (
    Column("t_s", 1, "s", "simulated time"),
    Column("state", STATE.size, "SI",
           "plant state (sim.quadrotor layout: pos NED [m], vel NED [m/s], quat w x y z, "
           "body rate FRD [rad/s], rotor speeds [rad/s])"),
    Column("sp_pos_ned_m", 3, "m", "position setpoint (NaN where not set)"),
    Column("sp_vel_ned_m_s", 3, "m/s", "velocity setpoint / feed-forward (NaN where not set)"),
    Column("sp_acc_ned_m_s2", 3, "m/s^2", "acceleration feed-forward (NaN where not set)"),
    Column("sp_yaw_rad", 1, "rad", "heading setpoint (NaN = hold)"),
    Column("q_target", 4, "", "attitude target the controller used (w x y z)"),
    Column("thrust_cmd_n", 1, "N", "collective thrust the controller asked for"),
    Column("torque_cmd_frd_nm", 3, "N m", "body torque the controller asked for"),
    Column("thrust_act_n", 1, "N", "thrust the rotors produce (motor lag, saturation)"),
    Column("torque_act_frd_nm", 3, "N m", "torque the rotors produce"),
    Column("rotor_cmd_rad_s", 4, "rad/s", "mixer output (rotor speed commands)"),
    Column("saturated", 1, "", "mixer saturated", True),
    Column("singular", 1, "", "Euler-LQR singularity flag", True),
)


#: the recorder row's layout (sim/layout.py: offsets from the widths, never by hand)
ROW_LAYOUT = layout("FlightLogRow", **{c.name: c.width for c in COLUMNS})
ROW_WIDTH = ROW_LAYOUT.size
#: where each column sits in a recorder row (an index for scalars, a slice for vectors)
ROW = namedtuple("FlightLogRowAt", [c.name for c in COLUMNS])(
    *(getattr(ROW_LAYOUT, c.name) if c.width == 1 else span(ROW_LAYOUT, c.name)
      for c in COLUMNS))


@dataclass
class FlightLog:
    """One flight sampled at a fixed rate: one numpy array per :data:`COLUMNS` entry
    (first axis = sample; shape ``(N,)`` or ``(N, width)``), plus ``meta``.

    ``meta`` describes the flight (fc.lab.flight.fly_trajectory fills: airframe,
    controller, trajectory, rates_hz, params set for the flight, statustext sent, and
    crashed / failsafe when they happened).
    """

    t_s: np.ndarray
    state: np.ndarray
    sp_pos_ned_m: np.ndarray
    sp_vel_ned_m_s: np.ndarray
    sp_acc_ned_m_s2: np.ndarray
    sp_yaw_rad: np.ndarray
    q_target: np.ndarray
    thrust_cmd_n: np.ndarray
    torque_cmd_frd_nm: np.ndarray
    thrust_act_n: np.ndarray
    torque_act_frd_nm: np.ndarray
    rotor_cmd_rad_s: np.ndarray
    saturated: np.ndarray
    singular: np.ndarray
    meta: dict | None = None

    _ARRAYS = tuple(c.name for c in COLUMNS)

    @classmethod
    def from_rows(cls, rows: np.ndarray, meta: dict | None = None) -> FlightLog:
        """A log from recorder rows laid out by :data:`ROW`."""
        kw = {}
        for c in COLUMNS:
            a = rows[:, getattr(ROW, c.name)]
            kw[c.name] = a > 0.5 if c.flag else a
        return cls(**kw, meta=dict(meta or {}))

    @classmethod
    def empty(cls, n: int, meta: dict | None = None) -> FlightLog:
        """Preallocated log of ``n`` samples (NaN-filled floats, False flags)."""
        return cls.from_rows(np.full((n, ROW_WIDTH), np.nan), meta)  # NaN > 0.5: False

    def __len__(self) -> int:
        return len(self.t_s)

    def truncated(self, n: int) -> FlightLog:
        """The first ``n`` samples."""
        return FlightLog(**{k: getattr(self, k)[:n] for k in self._ARRAYS}, meta=self.meta)

    def save_npz(self, path) -> Path:
        """Write to a compressed ``.npz``: one array per column, ``meta`` as a string."""
        path = Path(path)
        np.savez_compressed(
            path,
            **{k: getattr(self, k) for k in self._ARRAYS},
            meta=np.array(repr(self.meta or {})),
        )
        return path

    @classmethod
    def load_npz(cls, path) -> FlightLog:
        """Read a log written by :meth:`save_npz`."""
        with np.load(Path(path), allow_pickle=False) as z:
            kw = {k: z[k] for k in cls._ARRAYS}
            meta = ast.literal_eval(str(z["meta"])) if "meta" in z else {}
        return cls(**kw, meta=meta)


assert [f.name for f in fields(FlightLog)] == [*FlightLog._ARRAYS, "meta"]
