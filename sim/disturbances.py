"""Disturbances of one vehicle: wind, impulses, payload and motor changes, model error.

Two parts:

* :class:`Schedule` — what happens in a headless run, as data (a dict from YAML, JSON or
  TOML). :func:`parse_schedule` checks every field before anything flies and names the one
  it refuses (``disturbances.gusts[1].duration_s: must be > 0, got -1``).
* :class:`Disturbances` — the world's side while flying: it fills the plant's environment
  vector (sim/quadrotor.py ``ENV_*``: wind, external force and torque) once per base tick
  and says when the plant itself changes (payload, motor efficiency).

The wind's parameters are ArduPilot's ``SIM_WIND_*`` (sim/wind.py), declared in the one
parameter table (fc/params.py) with ArduPilot's ``SIM_SHOVE_*`` / ``SIM_TWIST_*``
(an acceleration pulse on the body, libraries/SITL/SIM_Aircraft.cpp ``add_shove_forces`` /
``add_twist_forces``) and ``SIM_ENGINE_MUL`` / ``SIM_ENGINE_FAIL`` (thrust of the masked
motors multiplied): a ground station sets them like any parameter, a schedule sets them in
its ``params`` table, and both are refused the same way when out of range or NaN.

Schedule fields (all optional; times [s] from the start of the run; vectors are 3 numbers)::

    seed = 0                      # turbulence noise (numpy PCG64)
    [params]                      # any SIM_* parameter, set before the flight
    SIM_WIND_SPD = 5.0
    [[gusts]]                     # 1−cos gust, sim/wind.py
    t_s = 10.0
    duration_s = 2.0
    amplitude_ned_m_s = [0.0, 5.0, 0.0]
    hold = false                  # true: the ramp form, rising to the amplitude and staying
    [[impulses]]                  # rectangular force/torque pulse on the body
    t_s = 20.0
    duration_s = 0.05
    force_ned_n = [0.0, 0.0, 0.0]
    torque_frd_nm = [0.5, 0.0, 0.0]
    [[payload]]                   # mass/inertia added at the centre of mass (negative: dropped)
    t_s = 30.0
    mass_kg = 0.4
    inertia_kg_m2 = [0.002, 0.002, 0.003]   # 3 moments or a 3x3 matrix; default 0
    [[motors]]                    # a motor's thrust and drag torque scaled (1 = healthy)
    t_s = 40.0
    motor = 1                     # 1..4, the airframe's motor order
    efficiency = 0.8
    [model_error]                 # the controller's model off from the plant's, by a factor
    mass = 1.2                    # the flight controller believes m = 1.2 m_true
    inertia = 0.7
    k_thrust = 1.0

Timing: wind is sampled every :data:`WIND_INTERVAL_S` (100 Hz; the turbulence has its energy
below a few rad/s, a gust lasts ≥ 0.1 s) and held; pulses, payload and motor events switch at
the first base tick at or after their time and last a whole number of ticks (at least one).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from sim import quat
from sim.airframe import Airframe, AirframeError
from sim.layout import STATE, STATE_SLICES
from sim.quadrotor import ENV_FORCE, ENV_SIZE, ENV_TORQUE, ENV_WIND, Quadrotor
from sim.wind import (
    DrydenTurbulence,
    Gust,
    dryden_low_altitude_floats,
    profile_factor,
    steady_wind_ned,
)

#: wind sample interval [s] (held between samples)
WIND_INTERVAL_S = 0.01

#: the SIM_* parameters :class:`Disturbances` reads (declared in fc/params.py)
WIND_PARAMS = ("SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_DIR_Z", "SIM_WIND_TURB",
               "SIM_WIND_TC", "SIM_WIND_T", "SIM_WIND_T_ALT", "SIM_WIND_T_COEF")
PULSE_PARAMS = ("SIM_SHOVE_X", "SIM_SHOVE_Y", "SIM_SHOVE_Z", "SIM_SHOVE_TIME",
                "SIM_TWIST_X", "SIM_TWIST_Y", "SIM_TWIST_Z", "SIM_TWIST_TIME")
MOTOR_PARAMS = ("SIM_ENGINE_MUL", "SIM_ENGINE_FAIL")
PARAMS = WIND_PARAMS + PULSE_PARAMS + MOTOR_PARAMS


class ScheduleError(ValueError):
    """A disturbance schedule that cannot be flown; the message names the field."""


# ------------------------------------------------------------------------------ schedule


@dataclass(frozen=True)
class Impulse:
    """A rectangular pulse of ``force_ned_n`` and ``torque_frd_nm`` from ``t_s`` on."""

    t_s: float
    duration_s: float
    force_ned_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_frd_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PayloadChange:
    """Mass [kg] and inertia [kg m²] (3x3, about the centre of mass) added at ``t_s``."""

    t_s: float
    mass_kg: float
    inertia_kg_m2: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@dataclass(frozen=True)
class MotorChange:
    """Motor ``motor`` (1-based) produces ``efficiency`` of its thrust and torque from ``t_s``."""

    t_s: float
    motor: int
    efficiency: float


@dataclass(frozen=True)
class ModelError:
    """Factors on the mass, inertia and thrust constant the flight controller is given."""

    mass: float = 1.0
    inertia: float = 1.0
    k_thrust: float = 1.0

    def apply(self, airframe: Airframe) -> Airframe:
        """The airframe as the flight controller believes it (the plant keeps the true one)."""
        if (self.mass, self.inertia, self.k_thrust) == (1.0, 1.0, 1.0):
            return airframe
        return dataclasses.replace(
            airframe, mass_kg=airframe.mass_kg * self.mass,
            inertia_kg_m2=np.asarray(airframe.inertia_kg_m2) * self.inertia,
            k_thrust=airframe.k_thrust * self.k_thrust)


@dataclass(frozen=True)
class Schedule:
    """A parsed disturbance schedule (module docstring); ``Schedule()`` is still air."""

    seed: int = 0
    params: Mapping[str, float] = field(default_factory=dict)
    gusts: tuple[Gust, ...] = ()
    impulses: tuple[Impulse, ...] = ()
    payload: tuple[PayloadChange, ...] = ()
    motors: tuple[MotorChange, ...] = ()
    model_error: ModelError = ModelError()

    def check_airframe(self, airframe: Airframe, where: str = "disturbances") -> None:
        """Refuse payload changes that leave the plant unphysical (mass <= 0 ...)."""
        af = airframe
        for i, change in enumerate(sorted(self.payload, key=lambda c: c.t_s)):
            try:
                af = add_payload(af, change)
            except AirframeError as exc:
                raise ScheduleError(f"{where}.payload[{i}]: {exc}") from None
        try:
            self.model_error.apply(airframe)
        except AirframeError as exc:
            raise ScheduleError(f"{where}.model_error: {exc}") from None


def add_payload(airframe: Airframe, change: PayloadChange) -> Airframe:
    """The airframe with ``change``'s mass and inertia added (AirframeError if unphysical)."""
    return dataclasses.replace(
        airframe, mass_kg=airframe.mass_kg + change.mass_kg,
        inertia_kg_m2=np.asarray(airframe.inertia_kg_m2) + np.asarray(change.inertia_kg_m2))


_TOP = {"seed", "params", "gusts", "impulses", "payload", "motors", "model_error"}


def _number(value, where: str, *, lo: float = -math.inf, hi: float = math.inf,
            lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScheduleError(f"{where}: must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ScheduleError(f"{where}: must be finite, got {v}")
    if v < lo or (lo_open and v == lo) or v > hi:
        bound = f"> {lo:g}" if lo_open else f">= {lo:g}"
        rng = bound if hi == math.inf else f"in [{lo:g}, {hi:g}]"
        raise ScheduleError(f"{where}: must be {rng}, got {v:g}")
    return v


def _vector(value, where: str) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ScheduleError(f"{where}: must be 3 numbers, got {value!r}")
    return tuple(_number(x, f"{where}[{i}]") for i, x in enumerate(value))


def _inertia(value, where: str) -> tuple:
    if isinstance(value, (list, tuple)) and len(value) == 3 and \
            all(isinstance(r, (list, tuple)) for r in value):
        rows = tuple(_vector(r, f"{where}[{i}]") for i, r in enumerate(value))
    else:
        d = _vector(value, where)
        rows = ((d[0], 0.0, 0.0), (0.0, d[1], 0.0), (0.0, 0.0, d[2]))
    m = np.array(rows)
    if not np.allclose(m, m.T):
        raise ScheduleError(f"{where}: must be symmetric")
    return rows


def _table(value, where: str, allowed: set[str], required: set[str]) -> dict:
    if not isinstance(value, Mapping):
        raise ScheduleError(f"{where}: must be a table, got {type(value).__name__}")
    unknown = set(value) - allowed
    if unknown:
        raise ScheduleError(f"{where}: unknown field(s) {sorted(unknown)} "
                            f"(known: {sorted(allowed)})")
    missing = required - set(value)
    if missing:
        raise ScheduleError(f"{where}: missing field(s) {sorted(missing)}")
    return dict(value)


def _items(data: Mapping, key: str, where: str) -> list:
    items = data.get(key, [])
    if not isinstance(items, (list, tuple)):
        raise ScheduleError(f"{where}.{key}: must be a list of tables")
    return list(items)


def parse_schedule(data: Mapping | Schedule | None, where: str = "disturbances",
                   check_param: Callable[[str, float], object] | None = None) -> Schedule:
    """A :class:`Schedule` from its dict form, every field checked (ScheduleError naming it).

    ``check_param(name, value)`` validates each ``params`` entry (the flight controller's
    parameter table: unknown names, NaN and out-of-range values are refused there, the
    same way as from a ground station); it raises ``ValueError`` with the reason.
    """
    if data is None:
        return Schedule()
    if isinstance(data, Schedule):
        return data
    d = _table(data, where, _TOP, set())
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScheduleError(f"{where}.seed: must be an integer >= 0, got {seed!r}")

    params: dict[str, float] = {}
    raw = d.get("params", {})
    if not isinstance(raw, Mapping):
        raise ScheduleError(f"{where}.params: must be a table of parameter = value")
    for name, value in raw.items():
        w = f"{where}.params.{name}"
        if not str(name).startswith("SIM_"):
            raise ScheduleError(f"{w}: only simulator (SIM_*) parameters belong here")
        v = _number(value, w)
        if check_param is not None:
            try:
                check_param(str(name), v)
            except ValueError as exc:
                raise ScheduleError(f"{w}: {exc}") from None
        params[str(name)] = v

    gusts = []
    for i, g in enumerate(_items(d, "gusts", where)):
        w = f"{where}.gusts[{i}]"
        g = _table(g, w, {"t_s", "duration_s", "amplitude_ned_m_s", "hold"},
                   {"t_s", "duration_s", "amplitude_ned_m_s"})
        hold = g.get("hold", False)
        if not isinstance(hold, bool):
            raise ScheduleError(f"{w}.hold: must be true or false, got {hold!r}")
        gusts.append(Gust(_number(g["t_s"], f"{w}.t_s", lo=0.0),
                          _number(g["duration_s"], f"{w}.duration_s", lo=0.0, lo_open=True),
                          _vector(g["amplitude_ned_m_s"], f"{w}.amplitude_ned_m_s"), hold))

    impulses = []
    for i, p in enumerate(_items(d, "impulses", where)):
        w = f"{where}.impulses[{i}]"
        p = _table(p, w, {"t_s", "duration_s", "force_ned_n", "torque_frd_nm"},
                   {"t_s", "duration_s"})
        if "force_ned_n" not in p and "torque_frd_nm" not in p:
            raise ScheduleError(f"{w}: needs force_ned_n or torque_frd_nm")
        impulses.append(Impulse(
            _number(p["t_s"], f"{w}.t_s", lo=0.0),
            _number(p["duration_s"], f"{w}.duration_s", lo=0.0, lo_open=True),
            _vector(p.get("force_ned_n", [0, 0, 0]), f"{w}.force_ned_n"),
            _vector(p.get("torque_frd_nm", [0, 0, 0]), f"{w}.torque_frd_nm")))

    payload = []
    for i, p in enumerate(_items(d, "payload", where)):
        w = f"{where}.payload[{i}]"
        p = _table(p, w, {"t_s", "mass_kg", "inertia_kg_m2"}, {"t_s", "mass_kg"})
        payload.append(PayloadChange(
            _number(p["t_s"], f"{w}.t_s", lo=0.0), _number(p["mass_kg"], f"{w}.mass_kg"),
            _inertia(p.get("inertia_kg_m2", [0, 0, 0]), f"{w}.inertia_kg_m2")))

    motors = []
    for i, p in enumerate(_items(d, "motors", where)):
        w = f"{where}.motors[{i}]"
        p = _table(p, w, {"t_s", "motor", "efficiency"}, {"t_s", "motor", "efficiency"})
        motor = p["motor"]
        if isinstance(motor, bool) or not isinstance(motor, int) or not 1 <= motor <= 4:
            raise ScheduleError(f"{w}.motor: must be an integer 1..4, got {motor!r}")
        motors.append(MotorChange(_number(p["t_s"], f"{w}.t_s", lo=0.0), motor,
                                  _number(p["efficiency"], f"{w}.efficiency", lo=0.0, hi=1.0)))

    me = _table(d.get("model_error", {}), f"{where}.model_error",
                {"mass", "inertia", "k_thrust"}, set())
    model_error = ModelError(**{k: _number(v, f"{where}.model_error.{k}", lo=0.0, lo_open=True)
                                for k, v in me.items()})
    return Schedule(seed, params, tuple(gusts), tuple(impulses), tuple(payload), tuple(motors),
                    model_error)


# ------------------------------------------------------------------------------- runtime


def _tick_at(t_s: float, rate_hz: int) -> int:
    """The first base tick at or after ``t_s`` (as fly_trajectory's events)."""
    return max(0, math.ceil(t_s * rate_hz - 1e-6))


@dataclass
class _Pulse:
    """A pulse in ticks ``[start, end)``: force NED, torque FRD, or (ArduPilot's shove) an
    acceleration in the body frame; ``param`` is the SIM_*_TIME that started it, if any."""

    start: int | None  # None: starts at the next tick (a parameter set between ticks)
    end: int  # while start is None: the length in ticks
    force_ned_n: np.ndarray
    torque_frd_nm: np.ndarray
    accel_frd_m_s2: np.ndarray | None = None
    param: str | None = None


class Disturbances:
    """The disturbances acting on one plant, stepped once per base tick.

    Parameters
    ----------
    airframe : Airframe
        The true plant (mass and inertia turn ArduPilot's shove/twist accelerations into
        force and torque; payload changes add to it).
    base_rate_hz : int
        Ticks per second (the plant's step).
    schedule : Schedule, optional
        Gusts, impulses, payload and motor events (its ``params`` are set by the owner
        through the parameter table, which then calls :meth:`set_param`).

    Attributes
    ----------
    env : ndarray (ENV_SIZE,)
        The plant's environment vector, updated in place by :meth:`update`.
    wind_ned_m_s : ndarray (3,)
        The true wind at the vehicle (steady + turbulence + gusts) at the last sample.
    """

    def __init__(self, airframe: Airframe, base_rate_hz: int, schedule: Schedule | None = None):
        self.schedule = schedule if schedule is not None else Schedule()
        self.airframe = airframe
        self.rate_hz = int(base_rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.env = np.zeros(ENV_SIZE)
        self.wind_ned_m_s = np.zeros(3)
        self.turbulence = DrydenTurbulence(WIND_INTERVAL_S, seed=self.schedule.seed)
        self._wind_every = max(1, round(WIND_INTERVAL_S * self.rate_hz))
        # the parameters in force; the owner sets every one from the parameter table, these
        # are its (ArduPilot's) defaults for a Disturbances used on its own
        self._p: dict[str, float] = {"SIM_WIND_DIR": 180.0, "SIM_WIND_TC": 5.0,
                                     "SIM_WIND_T_ALT": 60.0, "SIM_WIND_T_COEF": 0.01,
                                     "SIM_ENGINE_MUL": 1.0}
        self._steady = np.zeros(3)  # lagged steady wind before the height profile
        self._steady_started = False
        self._next_wind_tick = 0
        #: the owner calls :meth:`update` only from this tick on (nothing changes before)
        self.next_tick = 0
        self._pulses = [_Pulse(_tick_at(p.t_s, self.rate_hz), _tick_at(p.t_s, self.rate_hz)
                               + max(1, round(p.duration_s * self.rate_hz)),
                               np.array(p.force_ned_n), np.array(p.torque_frd_nm))
                        for p in self.schedule.impulses]
        self._plant_events = sorted(
            [(_tick_at(c.t_s, self.rate_hz), i, c) for i, c in
             enumerate(self.schedule.payload + self.schedule.motors)], key=lambda e: e[:2])
        self._payload_af = airframe
        self._efficiency = np.ones(4)
        #: motor factors of failure injection (MAV_CMD_INJECT_FAILURE), on top of the rest
        self.injected_motor_factor = np.ones(4)
        self.on_param_done: Callable[[str], None] | None = None  # SIM_*_TIME back to 0
        self.plant_changed = False  # the owner rebuilds the plant when this is set
        self._refresh()

    # -- parameters ---------------------------------------------------------------------
    def set_param(self, name: str, value: float) -> None:
        """A SIM_* parameter changed (the owner subscribes this to the parameter table)."""
        self._p[name] = float(value)
        if name in ("SIM_SHOVE_TIME", "SIM_TWIST_TIME") and value > 0:
            self._start_param_pulse(name)
        if name in MOTOR_PARAMS:
            self.plant_changed = True
        self._refresh()

    def _start_param_pulse(self, name: str) -> None:
        """ArduPilot's shove/twist: the acceleration for SIM_*_TIME ms from now, then the
        time parameter goes back to 0 (it is a trigger, not a state)."""
        p = self._p
        start, end = None, max(1, round(p[name] * 1e-3 * self.rate_hz))
        if name == "SIM_SHOVE_TIME":
            accel = np.array([p.get("SIM_SHOVE_X", 0.0), p.get("SIM_SHOVE_Y", 0.0),
                              p.get("SIM_SHOVE_Z", 0.0)])
            self._pulses.append(_Pulse(start, end, np.zeros(3), np.zeros(3), accel, name))
        else:
            alpha = np.array([p.get("SIM_TWIST_X", 0.0), p.get("SIM_TWIST_Y", 0.0),
                              p.get("SIM_TWIST_Z", 0.0)])
            torque = np.asarray(self._payload_af.inertia_kg_m2) @ alpha
            self._pulses.append(_Pulse(start, end, np.zeros(3), torque, None, name))

    @property
    def motor_efficiency(self) -> np.ndarray:
        """Each motor's factor: schedule events times SIM_ENGINE_MUL on SIM_ENGINE_FAIL's."""
        eff = self._efficiency * self.injected_motor_factor
        mask = int(self._p.get("SIM_ENGINE_FAIL", 0))
        for i in range(4):
            if mask >> i & 1:
                eff[i] *= self._p["SIM_ENGINE_MUL"]
        return eff

    def _refresh(self) -> None:
        """Recompute what is active (so a still-air tick costs one attribute test)."""
        p = self._p
        self._wind_on = p.get("SIM_WIND_SPD", 0.0) > 0.0 or p.get("SIM_WIND_TURB", 0.0) > 0.0 \
            or bool(self.schedule.gusts) or bool(np.any(self._steady))
        self.active = self._wind_on or bool(self._pulses) or bool(self._plant_events)
        self.next_tick = 0  # look again at the next tick
        self._target = tuple(steady_wind_ned(p.get("SIM_WIND_SPD", 0.0), p["SIM_WIND_DIR"],
                                             p.get("SIM_WIND_DIR_Z", 0.0)).tolist())

    def start(self) -> None:
        """The parameters in force now are the wind the flight starts in (no lag from
        still air); later changes go through SIM_WIND_TC."""
        p = self._p
        self._steady[:] = steady_wind_ned(p.get("SIM_WIND_SPD", 0.0), p["SIM_WIND_DIR"],
                                          p.get("SIM_WIND_DIR_Z", 0.0))
        self._steady_started = True
        self._refresh()

    # -- the plant ------------------------------------------------------------------------
    def make_plant(self) -> Quadrotor:
        """The plant as it is now: payload added, motor efficiencies applied."""
        self.plant_changed = False
        return Quadrotor(self._payload_af, motor_efficiency=self.motor_efficiency)

    # -- per tick -------------------------------------------------------------------------
    def update(self, tick: int, state: np.ndarray) -> None:
        """Fill :attr:`env` for the step from ``tick`` to ``tick + 1`` (state at ``tick``),
        and set :attr:`next_tick`, the next tick at which anything changes (the owner need
        not call before it: the env is held)."""
        events = self._plant_events
        while events and events[0][0] <= tick:
            self._apply_plant_event(events.pop(0)[2])
        nxt = events[0][0] if events else math.inf
        if self._wind_on:
            if tick >= self._next_wind_tick:
                self._update_wind(tick * self.dt_s, state)
                self._next_wind_tick = (tick // self._wind_every + 1) * self._wind_every
            if self._wind_on:
                nxt = min(nxt, self._next_wind_tick)
        if self._pulses:
            nxt = min(nxt, self._update_pulses(tick, state))
        if nxt == math.inf:
            self.active = False
        else:
            self.next_tick = int(nxt)

    def _apply_plant_event(self, change) -> None:
        if isinstance(change, PayloadChange):
            self._payload_af = add_payload(self._payload_af, change)
        else:
            self._efficiency[change.motor - 1] = change.efficiency
        self.plant_changed = True

    def _update_wind(self, t_s: float, state: np.ndarray) -> None:
        # plain floats: this runs at 100 Hz in the flight loop (numpy's small-array calls
        # would cost more than the arithmetic)
        p = self._p
        tx, ty, tz = self._target
        sx, sy, sz = self._steady.tolist()
        tc = p["SIM_WIND_TC"]
        if not self._steady_started or tc <= 0.0:
            sx, sy, sz = tx, ty, tz
            self._steady_started = True
        else:
            k = 1.0 - math.exp(-WIND_INTERVAL_S / tc)
            sx, sy, sz = sx + (tx - sx) * k, sy + (ty - sy) * k, sz + (tz - sz) * k
            if tx == ty == tz == 0.0 and max(abs(sx), abs(sy), abs(sz)) < 1e-6:
                sx = sy = sz = 0.0  # the lag has died out: still air again
        self._steady[0], self._steady[1], self._steady[2] = sx, sy, sz
        height_m = -float(state[STATE.pos_ned_m + 2])
        f = profile_factor(int(p.get("SIM_WIND_T", 0)), height_m, p["SIM_WIND_T_ALT"],
                           p["SIM_WIND_T_COEF"], math.sqrt(sx * sx + sy * sy + sz * sz))
        wx, wy, wz = sx * f, sy * f, sz * f
        w20 = p.get("SIM_WIND_TURB", 0.0)
        if w20 > 0.0:
            sigma, scale = dryden_low_altitude_floats(height_m, w20)
            v = STATE.vel_ned_m_s
            airspeed = math.hypot(state[v] - wx, state[v + 1] - wy, state[v + 2] - wz)
            tu, tv, tw = self.turbulence.step(sigma, scale, airspeed)
            h = math.hypot(wx, wy)
            cx, cy = (wx / h, wy / h) if h > 1e-9 else (1.0, 0.0)
            wx, wy, wz = wx + (cx * tu - cy * tv), wy + (cy * tu + cx * tv), wz + tw
        gusts_left = False
        for g in self.schedule.gusts:
            gf = g.factor(t_s)
            if gf:
                ax, ay, az = g.amplitude_ned_m_s
                wx, wy, wz = wx + gf * ax, wy + gf * ay, wz + gf * az
            gusts_left = gusts_left or g.ends_s() > t_s
        self.wind_ned_m_s = np.array((wx, wy, wz))
        env = self.env
        env[ENV_WIND.start], env[ENV_WIND.start + 1], env[ENV_WIND.start + 2] = wx, wy, wz
        # the wind stays on while a parameter or a gust still asks for it
        if not (p.get("SIM_WIND_SPD", 0.0) > 0.0 or w20 > 0.0 or gusts_left) and \
                sx == sy == sz == 0.0 and wx == wy == wz == 0.0:
            self._wind_on = False

    def _update_pulses(self, tick: int, state: np.ndarray) -> float:
        """The pulses' force and torque into env; returns the next tick one starts or ends
        (the next tick while a body-frame shove turns with the vehicle)."""
        force = np.zeros(3)
        torque = np.zeros(3)
        done = []
        nxt = math.inf
        for pulse in self._pulses:
            if pulse.start is None:
                pulse.start, pulse.end = tick, tick + pulse.end
            if tick >= pulse.end:
                done.append(pulse)
                continue
            nxt = min(nxt, pulse.start if tick < pulse.start else pulse.end)
            if tick >= pulse.start:
                force += pulse.force_ned_n
                torque += pulse.torque_frd_nm
                if pulse.accel_frd_m_s2 is not None:  # ArduPilot's shove: m a, body frame
                    force += quat.rotate(state[STATE_SLICES.q_frd_to_ned],
                                         self._payload_af.mass_kg * pulse.accel_frd_m_s2)
                    nxt = tick + 1
        for pulse in done:
            self._pulses.remove(pulse)
            if pulse.param is not None and self.on_param_done is not None:
                self.on_param_done(pulse.param)
        self.env[ENV_FORCE] = force
        self.env[ENV_TORQUE] = torque
        return nxt
