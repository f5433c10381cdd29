"""One flight as data: build it, run it, get the log and the metrics.

The notebook API (docs/LAB.md)::

    from fc.lab import Flight
    result = Flight(controller="lqr", trajectory="circle", seed=1,
                    disturbances={"params": {"SIM_WIND_SPD": 3.0, "SIM_WIND_TURB": 1.0}}).run()
    result.metrics["rms_pos_err_m"], result.log.to_pandas()

A :class:`Flight` holds every input of a headless flight (airframe and changes to its
values, controller, gains, trajectory and its arguments, disturbances, seed, duration,
loop rates, other parameters) as plain data, so a sweep (fc/lab/sweep.py) can address any
of them by a dotted name (``gains.kp_trs``, ``airframe.mass_kg``,
``disturbances.params.SIM_WIND_SPD``; :meth:`Flight.with_input`) and ship them to another
process. :meth:`Flight.check` builds everything a flight needs without flying, so a bad
input is refused, naming its field, before any run starts.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import time
from dataclasses import dataclass, field
from typing import Any

from fc.control import CONTROLLERS, controller_index
from fc.params import ParamError, ParamStore, build_specs

#: Flight fields a dotted input name may start with, and what follows the dot
NESTED = {"airframe": "a value of the airframe (sim/airframe.py Airframe field)",
          "gains": "a gain key of the controller or a full gain parameter name",
          "trajectory": "a keyword of the trajectory's constructor",
          "disturbances": "a field of the disturbance schedule (sim/disturbances.py)",
          "rates": "a loop-rate parameter (FC_ATT_RATE, FC_POS_RATE, FC_NAV_RATE)",
          "params": "a parameter name (docs/PARAMETERS.md)"}
#: Flight fields that take a whole value
SCALAR = ("airframe", "controller", "trajectory", "mission", "seed", "duration_s",
          "base_rate_hz")
#: Flight fields that are tables, also settable whole (a grid over disturbance cases)
WHOLE = ("airframe_values", "gains", "trajectory_args", "disturbances", "rates", "params")


class FlightInputError(ValueError):
    """A flight input that cannot be flown; ``field`` is its dotted name."""

    def __init__(self, field_name: str, message: str):
        self.field = field_name
        super().__init__(f"{field_name}: {message}")


@dataclass
class FlightResult:
    """What :meth:`Flight.run` returns."""

    flight: Flight
    log: Any  # fc.lab.log.FlightLog
    metrics: dict
    wall_s: float

    @property
    def crashed(self) -> str | None:
        return (self.log.meta or {}).get("crashed")


@dataclass
class Flight:
    """Every input of one headless flight (fc.lab.flight.fly_trajectory flies it).

    Parameters
    ----------
    airframe : str
        Preset name or TOML path.
    airframe_values : dict
        Changes to the airframe's values (``{"mass_kg": 2.2}``): plant and controller
        both get the changed airframe (a wrong controller model is ``disturbances``'
        ``model_error``).
    controller : str
        ``"quat"`` or ``"lqr"``.
    gains : dict
        Gain keys of the controller (``kp_trs``) or full gain parameter names.
    trajectory : str
        A name of fc.lab.trajectories.TRAJECTORIES.
    trajectory_args : dict
        Keywords of that trajectory (``{"radius_m": 3}``).
    mission : list of (north, east, down), optional
        Instead of a trajectory: waypoints [m] flown by the vehicle's own navigator in
        MISSION mode from the ground (fc.lab.flight.fly_mission); ends a second after the
        mission completes, or at ``duration_s`` (default 120 s).
    disturbances : dict
        A disturbance schedule (sim/disturbances.py: params, gusts, impulses, payload,
        motors, model_error); its seed is :attr:`seed`.
    seed : int
        Seeds the flight's randomness (the turbulence).
    duration_s : float, optional
        Simulated time; default the trajectory's.
    rates, params : dict
        Loop rates and any other parameters, set before the vehicle boots.
    base_rate_hz : int
        Physics and scheduler rate.
    """

    airframe: str = "x500"
    airframe_values: dict = field(default_factory=dict)
    controller: str = "quat"
    gains: dict = field(default_factory=dict)
    trajectory: str = "hover"
    trajectory_args: dict = field(default_factory=dict)
    mission: list | None = None
    disturbances: dict = field(default_factory=dict)
    seed: int = 0
    duration_s: float | None = None
    rates: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    base_rate_hz: int = 1000

    # -- as data -----------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict) -> Flight:
        """A flight from plain data (the ``base`` of a sweep spec); unknown keys refused."""
        names = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key not in names:
                raise FlightInputError(key, f"unknown flight input (known: "
                                            f"{', '.join(sorted(names))})")
        return cls(**copy.deepcopy(dict(data)))

    def to_dict(self) -> dict:
        return copy.deepcopy(dataclasses.asdict(self))

    def with_input(self, name: str, value) -> Flight:
        """A copy with the input ``name`` (dotted: ``gains.kp_trs``, ``airframe.mass_kg``,
        ``disturbances.params.SIM_WIND_SPD``, or a whole field: ``controller``) set."""
        head, _, rest = name.partition(".")
        new = self.to_dict()
        if not rest:
            if head not in SCALAR and head not in WHOLE:
                known = ", ".join([*SCALAR, *WHOLE, *(f"{k}.*" for k in NESTED)])
                raise FlightInputError(name, f"unknown input (known: {known})")
            if head in WHOLE and not isinstance(value, dict):
                raise FlightInputError(name, f"a whole {head} is a mapping, got {value!r}")
            new[head] = copy.deepcopy(value)
            return Flight(**new)
        if head not in NESTED:
            raise FlightInputError(name, f"unknown input (dotted names start with one of "
                                         f"{', '.join(NESTED)})")
        target_key = {"airframe": "airframe_values",
                      "trajectory": "trajectory_args"}.get(head, head)
        node = new[target_key]
        parts = rest.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise FlightInputError(name, f"{p} is not a table")
        node[parts[-1]] = value
        return Flight(**new)

    # -- building ----------------------------------------------------------------------
    def build_airframe(self):
        from sim.airframe import AirframeError, load_airframe  # noqa: PLC0415

        try:
            af = load_airframe(self.airframe)
        except (AirframeError, OSError, ValueError) as exc:
            raise FlightInputError("airframe", str(exc)) from None
        if self.airframe_values:
            names = {f.name for f in dataclasses.fields(af) if f.init}
            for key in self.airframe_values:
                if key not in names or key in ("name", "description", "source"):
                    raise FlightInputError(f"airframe.{key}", "not an airframe value")
            try:
                af = dataclasses.replace(af, **self.airframe_values)
            except (AirframeError, TypeError, ValueError) as exc:
                raise FlightInputError("airframe", str(exc)) from None
        return af

    def build_trajectory(self, af):
        from fc.lab.trajectories import TRAJECTORIES, make_trajectory  # noqa: PLC0415

        if self.trajectory not in TRAJECTORIES:
            raise FlightInputError("trajectory", f"unknown trajectory {self.trajectory!r} "
                                                 f"(known: {', '.join(TRAJECTORIES)})")
        sig = inspect.signature(TRAJECTORIES[self.trajectory]).parameters
        for key in self.trajectory_args:
            if key not in sig:
                raise FlightInputError(f"trajectory.{key}",
                                       f"{self.trajectory} takes no {key!r} (it takes "
                                       f"{', '.join(sig)})")
        try:
            return make_trajectory(self.trajectory, **{"mass_kg": af.mass_kg,
                                                       "gravity_m_s2": af.gravity_m_s2,
                                                       **self.trajectory_args})
        except (TypeError, ValueError) as exc:
            raise FlightInputError("trajectory", str(exc)) from None

    def schedule(self) -> dict:
        """The disturbance schedule with the flight's seed."""
        d = copy.deepcopy(self.disturbances)
        if "seed" in d:
            raise FlightInputError("disturbances.seed", "give the seed as the flight's "
                                                        "`seed`, not in the schedule")
        d["seed"] = self.seed
        return d

    def check(self) -> None:
        """Build everything the flight needs without flying; raise FlightInputError (or
        ScheduleError, naming the field) for the first input that cannot be flown."""
        from fc.lab.flight import RATE_PARAMS, gain_param_name  # noqa: PLC0415
        from sim.disturbances import ScheduleError, parse_schedule  # noqa: PLC0415

        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise FlightInputError("seed", f"must be an integer >= 0, got {self.seed!r}")
        if self.duration_s is not None and not (
                isinstance(self.duration_s, int | float) and math.isfinite(self.duration_s)
                and self.duration_s > 0):
            raise FlightInputError("duration_s", f"must be > 0, got {self.duration_s!r}")
        af = self.build_airframe()
        if self.mission is None:
            self.build_trajectory(af)
        else:
            try:
                pts = [[float(c) for c in p] for p in self.mission]
                ok = len(pts) >= 1 and all(len(p) == 3 and all(map(math.isfinite, p))
                                           for p in pts)
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise FlightInputError("mission", "a list of finite [north, east, down] "
                                                  "points [m]")
        table = ParamStore(build_specs(af))
        try:
            index = controller_index(self.controller)
        except ValueError as exc:
            raise FlightInputError("controller", str(exc)) from None
        table.set("CTRL_TYPE", index)
        for key, value in self.gains.items():
            try:
                table.check(gain_param_name(table, CONTROLLERS[index].name, key), value)
            except ParamError as exc:
                raise FlightInputError(f"gains.{key}", str(exc)) from None
        for group, names in (("rates", self.rates), ("params", self.params)):
            for key, value in names.items():
                if group == "rates" and key not in RATE_PARAMS:
                    raise FlightInputError(f"rates.{key}", f"not a loop rate "
                                                           f"({', '.join(RATE_PARAMS)})")
                if key not in table:
                    raise FlightInputError(f"{group}.{key}", "no such parameter")
                try:
                    table.check(key, value)
                except ParamError as exc:
                    raise FlightInputError(f"{group}.{key}", str(exc)) from None
        try:
            parse_schedule(self.schedule(), check_param=table.check).check_airframe(af)
        except ScheduleError as exc:
            raise FlightInputError(str(exc).split(":", 1)[0], str(exc).split(":", 1)[-1]
                                   .strip()) from None

    # -- flying ------------------------------------------------------------------------
    def run(self, progress=None) -> FlightResult:
        """Fly it (lockstep, headless) and return the log and its metrics."""
        from fc.lab.analysis import metrics  # noqa: PLC0415
        from fc.lab.flight import fly_mission, fly_trajectory  # noqa: PLC0415

        self.check()
        t0 = time.perf_counter()
        af = self.build_airframe()
        kw = {"gains": self.gains, "base_rate_hz": self.base_rate_hz, "rates": self.rates,
              "params": self.params, "disturbances": self.schedule(), "progress": progress}
        if self.mission is not None:
            log = fly_mission(af, self.controller, self.mission, self.duration_s or 120.0,
                              **kw)
        else:
            log = fly_trajectory(af, self.controller, self.build_trajectory(af),
                                 self.duration_s, **kw)
        log.meta["flight"] = self.to_dict()
        wall = time.perf_counter() - t0
        return FlightResult(self, log, metrics(log), wall)
