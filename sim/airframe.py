"""Airframes as data: the vehicle's physical constants, loaded from TOML files.

An airframe is mass, inertia, rotor model, motor limits and frame geometry. Presets live in
``sim/airframes/*.toml``; a user adds one by dropping a TOML file into a directory listed in
``$QUADFC_AIRFRAME_PATH`` (``os.pathsep``-separated, searched before the presets) or by
passing its path. Nothing here is typed twice: rotor positions and spin directions are
generated from the frame name and arm length, and the allocation matrix from those.

Frames (body FRD, x forward, y right, z down; motor numbering of PX4 and ArduPilot):

``quad-x`` (default), arms at ±45° from the nose::

        3 (CW)   1 (CCW)            motor 1 front-right CCW   motor 2 rear-left  CCW
             \\   /                   motor 3 front-left  CW    motor 4 rear-right CW
              \\ /     x (forward)
              / \\
             /   \\
        2 (CCW)  4 (CW)

``quad-plus``: eq. 23 of the quadrotor-dynamics notes "Dinâmica — Modelo dinâmico de um
quadricóptero" (in Portuguese), taken literally in our NED/FRD sign convention. That matrix
is ``roll = l ρ (w4 − w2)``, ``pitch = l ρ (w3 − w1)``, ``yaw = κ (w1 − w2 + w3 − w4)``;
with ``τ_x = −y T`` and ``τ_y = x T`` (below) it places motor 1 rear CCW, motor 2 right CW,
motor 3 front CCW, motor 4 left CW. We keep the notes' numbering (not PX4's quad_+ order,
1 right / 2 left / 3 front / 4 rear) so that the allocation matrix this module generates is
eq. 23 exactly, with ρ = k_thrust and κ = k_drag; the notes' eq. 22 disagrees with eq. 23 in
sign (a slip in the notes) and is not used.

Torques: motor i at ``(x_i, y_i, 0)`` with thrust ``−T_i e3`` and spin ``s_i`` (+1 CCW seen
from above) gives ``τ = Σ (−y_i T_i, x_i T_i, s_i Q_i)``. A CCW propeller's reaction yaws the
body clockwise seen from above, which is positive yaw about z-down.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

PRESET_DIR = Path(__file__).resolve().parent / "airframes"
"""Directory of the bundled presets."""

ENV_PATH = "QUADFC_AIRFRAME_PATH"
"""Environment variable: extra airframe directories, ``os.pathsep``-separated."""

_H = math.sqrt(0.5)  # the same ±√½ on every diagonal arm, so hover sums cancel exactly

# Frames as data (ArduPilot's quad_x_motors[] idea): per motor, in motor order, the unit
# direction of its arm in FRD (x forward, y right) and its spin, +1 = CCW seen from above.
_FRAMES = {
    "quad-x": (
        ((+_H, +_H), +1.0),  # 1 front-right CCW
        ((-_H, -_H), +1.0),  # 2 rear-left   CCW
        ((+_H, -_H), -1.0),  # 3 front-left  CW
        ((-_H, +_H), -1.0),  # 4 rear-right  CW
    ),
    "quad-plus": (  # the dynamics notes' eq. 23 read in NED/FRD (module docstring)
        ((-1.0, 0.0), +1.0),  # 1 rear  CCW
        ((0.0, +1.0), -1.0),  # 2 right CW
        ((+1.0, 0.0), +1.0),  # 3 front CCW
        ((0.0, -1.0), -1.0),  # 4 left  CW
    ),
}
FRAMES = tuple(_FRAMES)


class AirframeError(ValueError):
    """An airframe file or preset that cannot be used (missing, malformed, unphysical)."""


def _rotor_geometry(frame: str, arm_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotor positions (4, 3) [m] in FRD (rotor plane through the centre of mass) and spins."""
    positions = np.zeros((4, 3))
    spin = np.zeros(4)
    for i, ((dx, dy), s) in enumerate(_FRAMES[frame]):
        positions[i, 0] = arm_length_m * dx
        positions[i, 1] = arm_length_m * dy
        spin[i] = s
    return positions, spin


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Airframe:
    """Physical constants of one quadrotor (SI units, body FRD).

    ``eq=False``: airframes compare and hash by identity (they hold arrays). Array fields
    are read-only. ``rotor_pos_frd_m`` and ``rotor_spin`` are not constructor arguments:
    they are generated from ``frame`` and ``arm_length_m``, so ``dataclasses.replace``
    stays consistent.

    Attributes
    ----------
    name, description, source : str
        Preset name, one-line description, where the numbers come from.
    mass_kg : float
        Total mass [kg].
    inertia_kg_m2 : ndarray (3, 3)
        Inertia about the centre of mass, body FRD [kg m²].
    gravity_m_s2 : float
        Gravitational acceleration [m/s²] (acts along +z NED).
    k_thrust : float
        Rotor thrust constant, ``T_i = k_thrust Ω_i²`` [N/(rad/s)²].
    k_drag : float
        Rotor drag-torque constant, ``Q_i = k_drag Ω_i²`` [N m/(rad/s)²].
    rotor_speed_min_rad_s, rotor_speed_max_rad_s : float
        Saturation of the rotor speed command [rad/s].
    motor_time_constant_s : float
        First-order motor lag [s]; 0 means ideal motors (speed = command).
    drag_n_s_m : ndarray (3,)
        Linear drag coefficients along body x, y, z [N s/m].
    drag_quad_n_s2_m2 : ndarray (3,)
        Quadratic drag coefficients along body x, y, z [N s²/m²] (½ ρ C_d A of each axis);
        with ``u`` the body-frame velocity relative to the air, axis ``i`` feels
        ``F_i = −(d_i + c_i |u_i|) u_i``.
    frame : str
        ``"quad-x"`` or ``"quad-plus"``.
    arm_length_m : float
        Distance from the centre of mass to each rotor axis [m].
    controller : dict
        Default controller gains, ``{"quat": {...}, "lqr": {...}}``, carried through.
    battery : dict
        Battery description (``cells``, ``capacity_mah``, ...), carried through.
    sensors : dict
        Sensor-model overrides (keys of ``sim.sensors.SENSOR_PARAM``): numbers checked on
        load, their ranges when the parameter table is built (fc/params.py).
    rotor_pos_frd_m : ndarray (4, 3)
        Rotor positions [m], motor order of the frame (generated).
    rotor_spin : ndarray (4,)
        +1 for CCW seen from above, −1 for CW (generated).
    """

    name: str
    description: str
    source: str
    mass_kg: float
    inertia_kg_m2: np.ndarray
    gravity_m_s2: float
    k_thrust: float
    k_drag: float
    rotor_speed_min_rad_s: float
    rotor_speed_max_rad_s: float
    motor_time_constant_s: float
    drag_n_s_m: np.ndarray
    frame: str = "quad-x"
    arm_length_m: float = 0.2
    controller: dict = field(default_factory=dict)
    battery: dict = field(default_factory=dict)
    drag_quad_n_s2_m2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sensors: dict = field(default_factory=dict)
    rotor_pos_frd_m: np.ndarray = field(init=False, repr=False)
    rotor_spin: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        for name in (
            "mass_kg",
            "gravity_m_s2",
            "k_thrust",
            "k_drag",
            "rotor_speed_min_rad_s",
            "rotor_speed_max_rad_s",
            "motor_time_constant_s",
            "arm_length_m",
        ):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                msg = f"airframe {self.name!r}: {name} = {value!r} is not a number"
                raise AirframeError(msg) from None
            if not math.isfinite(value):
                raise AirframeError(f"airframe {self.name!r}: {name} = {value} is not finite")
            put(name, value)

        inertia = np.array(self.inertia_kg_m2, dtype=np.float64)
        if inertia.shape == (3,):  # principal moments given
            inertia = np.diag(inertia)
        drag = self._three("drag_n_s_m")
        drag_quad = self._three("drag_quad_n_s2_m2")
        self._check(inertia, drag)
        self._check_drag("drag_quad_n_s2_m2", drag_quad)
        put("inertia_kg_m2", _readonly(inertia))
        put("drag_n_s_m", _readonly(drag))
        put("drag_quad_n_s2_m2", _readonly(drag_quad))
        put("controller", {k: dict(v) for k, v in self.controller.items()})
        put("battery", dict(self.battery))
        from sim.sensors import check_overrides  # noqa: PLC0415 - sensors imports this module

        try:
            put("sensors", check_overrides(dict(self.sensors), f"airframe {self.name!r}"))
        except ValueError as e:
            raise AirframeError(str(e)) from None
        positions, spin = _rotor_geometry(self.frame, self.arm_length_m)
        put("rotor_pos_frd_m", _readonly(positions))
        put("rotor_spin", _readonly(spin))

    def _three(self, name: str) -> np.ndarray:
        """A per-axis coefficient as 3 floats (one number means the same on every axis)."""
        try:
            a = np.array(getattr(self, name), dtype=np.float64)
        except (TypeError, ValueError):
            raise AirframeError(f"airframe {self.name!r}: {name} must be numbers") from None
        return np.full(3, float(a)) if a.shape == () else a

    def _check_drag(self, name: str, drag: np.ndarray) -> None:
        if drag.shape != (3,) or not np.all(np.isfinite(drag)) or np.any(drag < 0.0):
            raise AirframeError(f"airframe {self.name!r}: {name} must be 3 finite values >= 0")

    def _check(self, inertia: np.ndarray, drag: np.ndarray) -> None:
        """Reject unphysical constants with a message that names the field."""
        where = f"airframe {self.name!r}"
        positive = ("mass_kg", "gravity_m_s2", "k_thrust", "k_drag", "arm_length_m")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise AirframeError(f"{where}: {name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.rotor_speed_min_rad_s < self.rotor_speed_max_rad_s:
            raise AirframeError(
                f"{where}: need 0 <= rotor_speed_min_rad_s < rotor_speed_max_rad_s, got "
                f"{self.rotor_speed_min_rad_s} and {self.rotor_speed_max_rad_s}"
            )
        if self.motor_time_constant_s < 0.0:
            raise AirframeError(f"{where}: motor_time_constant_s must be >= 0")
        if self.frame not in FRAMES:
            raise AirframeError(f"{where}: frame {self.frame!r} is not one of {FRAMES}")
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
            raise AirframeError(f"{where}: inertia_kg_m2 must be a finite 3x3 matrix or 3 moments")
        if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * np.abs(inertia).max()):
            raise AirframeError(f"{where}: inertia_kg_m2 must be symmetric")
        if np.linalg.eigvalsh(inertia).min() <= 0.0:
            raise AirframeError(f"{where}: inertia_kg_m2 must be positive definite")
        self._check_drag("drag_n_s_m", drag)
        if not isinstance(self.controller, dict) or not all(
            isinstance(v, dict) for v in self.controller.values()
        ):
            raise AirframeError(f"{where}: controller must be a table of tables")
        if not isinstance(self.battery, dict):
            raise AirframeError(f"{where}: battery must be a table")

    @cached_property
    def allocation_matrix(self) -> np.ndarray:
        """``A`` (4, 4) with ``[T_total, τ_x, τ_y, τ_z] = A @ Ω²`` [N, N m].

        Built from the rotor positions and spins: column i is
        ``k_T (1, −y_i, x_i, 0) + k_Q (0, 0, 0, s_i)``.
        """
        x = self.rotor_pos_frd_m[:, 0]
        y = self.rotor_pos_frd_m[:, 1]
        a = np.vstack(
            [
                np.full(4, self.k_thrust),
                -y * self.k_thrust,
                x * self.k_thrust,
                self.rotor_spin * self.k_drag,
            ]
        )
        return _readonly(a)

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which four equal rotors carry the weight, ``√(m g / 4 k_T)``."""
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.k_thrust))

    @property
    def max_thrust_n(self) -> float:
        """Total thrust with all rotors at ``rotor_speed_max_rad_s`` [N]."""
        return 4.0 * self.k_thrust * self.rotor_speed_max_rad_s**2

    @property
    def thrust_to_weight(self) -> float:
        """``max_thrust_n / (m g)``."""
        return self.max_thrust_n / (self.mass_kg * self.gravity_m_s2)


# ---------------------------------------------------------------------------- TOML loading

# Keys accepted in each table; anything else is a typo and is reported.
_TOP_KEYS = {"name", "description", "source", "body", "rotor", "geometry", "controller",
             "battery", "sensors"}  # fmt: skip
_BODY_KEYS = {"mass_kg", "inertia_kg_m2", "gravity_m_s2", "drag_n_s_m", "drag_quad_n_s2_m2"}
_ROTOR_KEYS = {
    "k_thrust",
    "k_drag",
    "thrust_coefficient",
    "torque_coefficient",
    "thrust_to_torque_ratio",
    "air_density_kg_m3",
    "radius_m",
    "speed_min_rad_s",
    "speed_max_rad_s",
    "time_constant_s",
}
_GEOMETRY_KEYS = {"frame", "arm_length_m"}


def _rotor_constants(rotor: dict, where: str) -> tuple[float, float]:
    """``(k_thrust, k_drag)`` from the [rotor] table.

    Either given directly (``k_thrust``, ``k_drag``), or from the blade-element coefficients
    of the thesis, eqs. 2.1–2.2: ``T = C_T ρ A r² Ω²``, ``Q = C_Q ρ A r³ Ω²``, ``A = π r²``,
    so ``k_T = C_T ρ π r⁴`` and ``k_Q = C_Q ρ π r⁵``. ``C_Q`` may be given as
    ``thrust_to_torque_ratio = C_T / C_Q``.
    """
    if "k_thrust" in rotor or "k_drag" in rotor:
        try:
            return float(rotor["k_thrust"]), float(rotor["k_drag"])
        except KeyError as e:
            msg = f"{where}: [rotor] gives one of k_thrust/k_drag but not {e}"
            raise AirframeError(msg) from None
    try:
        c_t = float(rotor["thrust_coefficient"])
        rho = float(rotor["air_density_kg_m3"])
        r = float(rotor["radius_m"])
    except KeyError as e:
        raise AirframeError(
            f"{where}: [rotor] needs k_thrust and k_drag, or thrust_coefficient, "
            f"air_density_kg_m3 and radius_m (missing {e})"
        ) from None
    if "torque_coefficient" in rotor:
        c_q = float(rotor["torque_coefficient"])
    elif "thrust_to_torque_ratio" in rotor:
        c_q = c_t / float(rotor["thrust_to_torque_ratio"])
    else:
        raise AirframeError(f"{where}: [rotor] needs torque_coefficient or thrust_to_torque_ratio")
    return c_t * rho * math.pi * r**4, c_q * rho * math.pi * r**5


def airframe_from_dict(data: dict, name: str = "", where: str = "<dict>") -> Airframe:
    """Build an :class:`Airframe` from the parsed TOML structure (see the presets)."""

    def table(key: str, allowed: set[str], required: bool = True) -> dict:
        t = data.get(key, {})
        if required and key not in data:
            raise AirframeError(f"{where}: missing table [{key}]")
        if not isinstance(t, dict):
            raise AirframeError(f"{where}: {key} must be a table")
        unknown = set(t) - allowed if allowed else set()
        if unknown:
            raise AirframeError(f"{where}: unknown key(s) in [{key}]: {sorted(unknown)}")
        return t

    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise AirframeError(f"{where}: unknown top-level key(s): {sorted(unknown)}")
    body = table("body", _BODY_KEYS)
    rotor = table("rotor", _ROTOR_KEYS)
    geometry = table("geometry", _GEOMETRY_KEYS, required=False)
    k_thrust, k_drag = _rotor_constants(rotor, where)
    try:
        return Airframe(
            name=str(data.get("name", name)),
            description=str(data.get("description", "")),
            source=str(data.get("source", "")),
            mass_kg=body["mass_kg"],
            inertia_kg_m2=body["inertia_kg_m2"],
            gravity_m_s2=body.get("gravity_m_s2", 9.80665),
            k_thrust=k_thrust,
            k_drag=k_drag,
            rotor_speed_min_rad_s=rotor.get("speed_min_rad_s", 0.0),
            rotor_speed_max_rad_s=rotor["speed_max_rad_s"],
            motor_time_constant_s=rotor.get("time_constant_s", 0.0),
            drag_n_s_m=body.get("drag_n_s_m", [0.0, 0.0, 0.0]),
            drag_quad_n_s2_m2=body.get("drag_quad_n_s2_m2", [0.0, 0.0, 0.0]),
            frame=geometry.get("frame", "quad-x"),
            arm_length_m=geometry.get("arm_length_m", 0.2),
            controller=data.get("controller", {}),
            battery=data.get("battery", {}),
            sensors=table("sensors", set(), required=False),
        )
    except KeyError as e:
        raise AirframeError(f"{where}: missing key {e}") from None
    except AirframeError as e:
        raise AirframeError(f"{where}: {e}") from None
    except (TypeError, ValueError) as e:
        raise AirframeError(f"{where}: {e}") from None


def _search_dirs() -> list[Path]:
    """User directories from ``$QUADFC_AIRFRAME_PATH`` first, then the presets."""
    dirs = [Path(p) for p in os.environ.get(ENV_PATH, "").split(os.pathsep) if p]
    return [*dirs, PRESET_DIR]


def _load_file(path: Path) -> Airframe:
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as e:
        raise AirframeError(f"cannot read airframe file {path}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise AirframeError(f"{path}: not valid TOML: {e}") from None
    return airframe_from_dict(data, name=path.stem, where=str(path))


def load_airframe(name_or_path: str | os.PathLike) -> Airframe:
    """Load an airframe by preset name (``"thesis"``, ``"x500"``) or from a TOML file.

    Parameters
    ----------
    name_or_path : str or path-like
        A path to a ``.toml`` file, or a name looked up as ``<name>.toml`` in the
        directories of ``$QUADFC_AIRFRAME_PATH`` (in order), then in the bundled presets.

    Returns
    -------
    Airframe

    Raises
    ------
    AirframeError
        (a ``ValueError``) if the file is missing, not TOML, or has missing, unknown or
        unphysical values; the message names the file and the key.
    """
    text = os.fspath(name_or_path)
    path = Path(text)
    looks_like_path = text.endswith(".toml") or os.sep in text or (os.altsep or "\0") in text
    if looks_like_path:
        if not path.is_file():
            raise AirframeError(f"airframe file not found: {path}")
        return _load_file(path)
    for d in _search_dirs():
        candidate = d / f"{text}.toml"
        if candidate.is_file():
            return _load_file(candidate)
    raise AirframeError(
        f"unknown airframe {text!r}; available: {', '.join(list_airframes()) or '(none)'} "
        f"(searched ${ENV_PATH} and {PRESET_DIR})"
    )


def list_airframes() -> list[str]:
    """Names of the airframes found in ``$QUADFC_AIRFRAME_PATH`` and the presets, sorted."""
    names: set[str] = set()
    for d in _search_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.toml"))
    return sorted(names)
