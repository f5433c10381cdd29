"""The flight log of an offline flight: its columns, named once, and the log itself.

:data:`COLUMNS` is the one definition of what a flight records (name, width, unit, what):
the recorder (fc/lab/flight.py) writes rows laid out by it, :class:`FlightLog` has one
array per column, and the files are derived from it: a Parquet table with one flat column
per component (:func:`flat_names`; pandas and pyarrow read it, docs/LAB.md lists the
columns) and the ``meta`` dict as JSON in the file's metadata, or an ``.npz``.
"""

from __future__ import annotations

import ast
import json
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
    parts: tuple[str, ...] = ()  # the flat (file) column of each component, in order


#: component suffixes: NED world axes, FRD body axes, quaternion, rotors (airframe order)
NED, FRD, WXYZ, ROTORS = ("n", "e", "d"), ("x", "y", "z"), ("w", "x", "y", "z"), \
    ("1", "2", "3", "4")
_STATE_AXES = {"pos_ned_m": NED, "vel_ned_m_s": NED, "q_frd_to_ned": WXYZ,
               "rate_frd_rad_s": FRD, "rotor_rad_s": ROTORS}


def _flat(name: str, axes: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{name}_{a}" for a in axes)


#: the plant state's flat columns, from its layout (sim/layout.py STATE)
STATE_PARTS = tuple(part for field in STATE._fields[:-1]
                    for part in _flat(field, _STATE_AXES[field]))
assert len(STATE_PARTS) == STATE.size


#: what a flight records, in row order (one row per flight_log task run, 100 Hz)
COLUMNS: tuple[Column, ...] = (
    Column("t_s", 1, "s", "simulated time"),
    Column("state", STATE.size, "SI",
           "plant state (sim/layout.py STATE): position NED [m], velocity NED [m/s], "
           "attitude quaternion FRD to NED, body rate FRD [rad/s], rotor speeds [rad/s]",
           parts=STATE_PARTS),
    Column("sp_pos_ned_m", 3, "m", "position setpoint (NaN where not set)",
           parts=_flat("sp_pos_ned_m", NED)),
    Column("sp_vel_ned_m_s", 3, "m/s", "velocity setpoint / feed-forward (NaN where not set)",
           parts=_flat("sp_vel_ned_m_s", NED)),
    Column("sp_acc_ned_m_s2", 3, "m/s^2", "acceleration feed-forward (NaN where not set)",
           parts=_flat("sp_acc_ned_m_s2", NED)),
    Column("sp_yaw_rad", 1, "rad", "heading setpoint (NaN = hold)"),
    Column("q_target", 4, "", "attitude target the controller used (FRD to NED)",
           parts=_flat("q_target", WXYZ)),
    Column("thrust_cmd_n", 1, "N", "collective thrust the controller asked for"),
    Column("torque_cmd_frd_nm", 3, "N m", "body torque the controller asked for",
           parts=_flat("torque_cmd_frd_nm", FRD)),
    Column("thrust_act_n", 1, "N", "thrust the rotors produce (motor lag, saturation)"),
    Column("torque_act_frd_nm", 3, "N m", "torque the rotors produce",
           parts=_flat("torque_act_frd_nm", FRD)),
    Column("rotor_cmd_rad_s", 4, "rad/s", "mixer output (rotor speed commands)",
           parts=_flat("rotor_cmd_rad_s", ROTORS)),
    Column("saturated", 1, "", "mixer saturated", True),
    Column("singular", 1, "", "Euler-LQR singularity flag", True),
)


assert all(len(c.parts) == (0 if c.width == 1 else c.width) for c in COLUMNS)

#: version of the Parquet flight log (file metadata ``quadfc.format``); bumped when a
#: column changes meaning
FORMAT = "quadfc.flightlog/1"


def flat_names() -> list[str]:
    """The flat column names of the Parquet flight log, in order."""
    return [p for c in COLUMNS for p in (c.parts or (c.name,))]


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

    def to_pandas(self):
        """The samples as a :class:`pandas.DataFrame`, one flat column per component
        (:func:`flat_names`); ``meta`` in ``DataFrame.attrs["meta"]``."""
        import pandas as pd  # noqa: PLC0415 - the lab's flights do not need pandas

        data = {}
        for c in COLUMNS:
            a = getattr(self, c.name)
            if c.width == 1:
                data[c.name] = a
            else:
                data.update({p: a[:, i] for i, p in enumerate(c.parts)})
        df = pd.DataFrame(data)
        df.attrs["meta"] = dict(self.meta or {})
        return df

    def save_parquet(self, path) -> Path:
        """Write the Parquet flight log: the columns of :func:`flat_names` (float64; the
        flags bool), ``meta`` as JSON under the file metadata key ``quadfc.meta``, the
        format under ``quadfc.format``."""
        import pyarrow as pa  # noqa: PLC0415
        import pyarrow.parquet as pq  # noqa: PLC0415

        path = Path(path)
        arrays, names = [], []
        for c in COLUMNS:
            a = getattr(self, c.name)
            if c.width == 1:
                arrays.append(pa.array(a))
                names.append(c.name)
            else:
                arrays += [pa.array(np.ascontiguousarray(a[:, i])) for i in range(c.width)]
                names += list(c.parts)
        meta = {"quadfc.format": FORMAT,
                "quadfc.meta": json.dumps(self.meta or {}, default=_json_default)}
        table = pa.Table.from_arrays(arrays, names=names).replace_schema_metadata(meta)
        pq.write_table(table, path)
        return path

    @classmethod
    def load_parquet(cls, path) -> FlightLog:
        """Read a log written by :meth:`save_parquet`."""
        import pyarrow.parquet as pq  # noqa: PLC0415

        table = pq.read_table(Path(path))
        md = table.schema.metadata or {}
        if md.get(b"quadfc.format", b"").decode() != FORMAT:
            raise ValueError(f"{path}: not a {FORMAT} file")
        kw = {}
        for c in COLUMNS:
            if c.width == 1:
                kw[c.name] = table.column(c.name).to_numpy()
            else:
                kw[c.name] = np.column_stack([table.column(p).to_numpy() for p in c.parts])
        return cls(**kw, meta=json.loads(md[b"quadfc.meta"]))

    @classmethod
    def load_npz(cls, path) -> FlightLog:
        """Read a log written by :meth:`save_npz`."""
        with np.load(Path(path), allow_pickle=False) as z:
            kw = {k: z[k] for k in cls._ARRAYS}
            meta = ast.literal_eval(str(z["meta"])) if "meta" in z else {}
        return cls(**kw, meta=meta)


assert [f.name for f in fields(FlightLog)] == [*FlightLog._ARRAYS, "meta"]


def _json_default(value):
    """numpy scalars and arrays, tuples in meta -> JSON."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def columns_markdown() -> str:
    """The Parquet flight log's columns as a Markdown table (docs/LAB.md has it)."""
    lines = ["| column | unit | what |", "|---|---|---|"]
    for c in COLUMNS:
        if c.width == 1:
            kind = "bool" if c.flag else "float64"
            lines.append(f"| `{c.name}` | {c.unit or '-'} | {c.what} ({kind}) |")
        else:
            first, last = c.parts[0], c.parts[-1]
            lines.append(f"| `{first}` ... `{last}` ({c.width}) | {c.unit or '-'} | {c.what} |")
    return "\n".join(lines) + "\n"
