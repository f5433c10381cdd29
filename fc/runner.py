"""Plant + flight controller + scheduler in one process, one base tick at a time.

:class:`Simulation` is the world (plant, battery) and the vehicle's flight controller wired
to the task table of fc/tasks.py. It has no sockets and no clock of its own: a MAVLink
endpoint is attached with :meth:`Simulation.attach_link` and a clock (fc/clock.py) paces
:meth:`Simulation.run`. :func:`fly_trajectory` is the one headless lockstep flight: behind
``python -m fc run`` and ``compare``, :func:`fc.analysis.thesis_comparison` and the
closed-loop tests.

Order within a tick: the scheduler runs the FC tasks due at time t_n (they read the plant
state at t_n), then the plant integrates from t_n to t_n+1 with the rotor commands held —
a zero-order hold, as a real board's ESC output.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from fc.control import CONTROLLERS, controller_index
from fc.params import ParamError, ParamStore, build_specs, gain_param
from fc.scheduler import RateError, Scheduler, ticks_per_run
from fc.tasks import TASKS
from fc.vehicle import DEFAULT_HOME, FlightController
from sim.airframe import Airframe, load_airframe
from sim.battery import Battery
from sim.quadrotor import STATE_SIZE, Quadrotor, make_state

LINK_TASKS = ("receive", "telemetry", "heartbeat")
#: free-running lockstep runs the receive task once every this many ticks (Simulation.run)
FREE_RUNNING_RECEIVE_TICKS = 5


def _idle() -> None:
    """Placeholder for a task whose owner is not attached (no link, not recording)."""


class FlightRecorder:
    """Keeps a row of the flight's signals per call, in preallocated blocks (no per-row
    allocation beyond the block), and turns them into a :class:`fc.analysis.FlightLog`."""

    BLOCK = 4096

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.n = 0
        self._blocks: list[np.ndarray] = []
        self._width = 1 + STATE_SIZE + 3 + 3 + 3 + 1 + 4 + 1 + 3 + 1 + 3 + 4 + 1 + 1

    def task_flight_log(self) -> None:
        i = self.n % self.BLOCK
        if i == 0:
            self._blocks.append(np.empty((self.BLOCK, self._width)))
        row = self._blocks[-1][i]
        sim, fc = self.sim, self.sim.fc
        sp, out = fc.setpoint, fc.output
        thrust_act, torque_act = sim.plant.forces_torques(sim.state)
        row[0] = fc.time_us * 1e-6
        k = 1 + STATE_SIZE
        row[1:k] = sim.state
        row[k:k + 3] = sp.pos_ned_m
        row[k + 3:k + 6] = sp.vel_ned_m_s
        row[k + 6:k + 9] = sp.acc_ned_m_s2
        row[k + 9] = sp.yaw_rad
        row[k + 10:k + 14] = out.q_target
        row[k + 14] = out.thrust_n
        row[k + 15:k + 18] = out.torque_frd_nm
        row[k + 18] = thrust_act
        row[k + 19:k + 22] = torque_act
        row[k + 22:k + 26] = fc.rotor_cmd_rad_s
        row[k + 26] = fc.saturated
        row[k + 27] = out.singular
        self.n += 1

    def array(self) -> np.ndarray:
        if not self._blocks:
            return np.empty((0, self._width))
        return np.concatenate(self._blocks)[: self.n]

    def flight_log(self, meta: dict | None = None):
        """The rows so far as a :class:`fc.analysis.FlightLog` (``meta`` attached)."""
        from fc.analysis import FlightLog  # noqa: PLC0415 - matplotlib-free import path

        a = self.array()
        k = 1 + STATE_SIZE
        return FlightLog(
            t_s=a[:, 0], state=a[:, 1:k], sp_pos_ned_m=a[:, k:k + 3],
            sp_vel_ned_m_s=a[:, k + 3:k + 6], sp_acc_ned_m_s2=a[:, k + 6:k + 9],
            sp_yaw_rad=a[:, k + 9], q_target=a[:, k + 10:k + 14], thrust_cmd_n=a[:, k + 14],
            torque_cmd_frd_nm=a[:, k + 15:k + 18], thrust_act_n=a[:, k + 18],
            torque_act_frd_nm=a[:, k + 19:k + 22], rotor_cmd_rad_s=a[:, k + 22:k + 26],
            saturated=a[:, k + 26] > 0.5, singular=a[:, k + 27] > 0.5, meta=dict(meta or {}))


class Simulation:
    """One vehicle: plant, battery and flight controller stepped in lockstep.

    Parameters
    ----------
    airframe : str or Airframe
        Preset name, TOML path, or a loaded airframe.
    controller : str or int, optional
        ``"quat"`` / ``"lqr"`` (or the CTRL_TYPE index); default: the parameter's.
    base_rate_hz : int
        Physics and scheduler base rate.
    home : (lat_deg, lon_deg, alt_amsl_m)
    params : ParamStore, optional
        A parameter table to use (e.g. loaded from a file); default: declared defaults.
    record : bool
        Keep a :class:`FlightRecorder` at the flight_log task's rate.
    """

    def __init__(self, airframe: str | Airframe = "x500", controller: str | int | None = None,
                 base_rate_hz: int = 1000, home=DEFAULT_HOME, params: ParamStore | None = None,
                 record: bool = False, initial_state: np.ndarray | None = None,
                 wall_clock: Callable[[], float] = time.monotonic,
                 timer_ns: Callable[[], int] = time.perf_counter_ns):
        self.airframe = load_airframe(airframe) if isinstance(airframe, str) else airframe
        self.plant = Quadrotor(self.airframe)
        self.base_rate_hz = int(base_rate_hz)
        self.dt_s = 1.0 / self.base_rate_hz
        self.state = make_state() if initial_state is None else np.array(initial_state, float)
        self.battery = Battery.from_airframe(self.airframe)
        params = params if params is not None else ParamStore(build_specs(self.airframe))
        self.fc = FlightController(self.airframe, params, home=home, wall_clock=wall_clock)
        self.fc.base_rate_hz = self.base_rate_hz
        if controller is not None:
            params.set("CTRL_TYPE", controller_index(controller))
        self.fc.sensor_source = self._sensor
        self.fc.battery_source = self.battery.reading
        params.subscribe(("SIM_BAT_DRAIN", "SIM_BAT_MIN_PCT"), self._on_battery_param)
        self._on_battery_param("", 0)
        self.recorder = FlightRecorder(self) if record else None
        self.link = None
        owners = [self.fc] + ([self.recorder] if self.recorder else [])
        bound = []
        for spec in TASKS:
            fn = next((getattr(o, "task_" + spec.name) for o in owners
                       if hasattr(o, "task_" + spec.name)), _idle)
            bound.append((spec, fn))
        self.scheduler = Scheduler(self.base_rate_hz, bound, rate_of=params.get,
                                   timer_ns=timer_ns)
        self.fc.attach_scheduler(self.scheduler)
        self._k_drag = self.airframe.k_drag
        self.stop_requested = False

    def _sensor(self) -> np.ndarray:
        return self.state

    def _on_battery_param(self, _name, _value) -> None:
        self.battery.drain_s = float(self.fc.params["SIM_BAT_DRAIN"])
        self.battery.min_remaining = float(self.fc.params["SIM_BAT_MIN_PCT"]) / 100.0

    def attach_link(self, link) -> None:
        """Bind a MAVLink endpoint's tasks (receive, telemetry, heartbeat) into the table."""
        self.link = link
        for name in LINK_TASKS:
            self.scheduler.task(name).fn = getattr(link, "task_" + name)

    @property
    def time_s(self) -> float:
        return self.scheduler.tick * self.dt_s

    def tick(self, lateness_ns: int = 0, period_ns: int | None = None) -> None:
        """One base tick: FC tasks at t_n, then the plant from t_n to t_n+1."""
        scheduler = self.scheduler
        scheduler.run_tick(lateness_ns, period_ns)
        self.state = self.plant.step(self.state, self.fc.rotor_cmd_rad_s, self.dt_s)
        if not scheduler.tick % 10:  # battery at 100 Hz: its dynamics are minutes
            self._battery_update()

    def _battery_update(self) -> None:
        w0, w1, w2, w3 = self.state[13:17].tolist()
        power_w = self._k_drag * (w0 ** 3 + w1 ** 3 + w2 ** 3 + w3 ** 3)
        self.battery.update(power_w, self.fc.armed, 10 * self.dt_s)

    def run(self, duration_s: float | None = None, clock=None,
            until: Callable[[], bool] | None = None) -> None:
        """Tick until ``duration_s`` of simulated time passed, ``until()`` or a stop request.

        ``clock`` paces the ticks (fc/clock.py); None runs them back to back (lockstep).
        """
        end_tick = math.inf if duration_s is None else \
            self.scheduler.tick + int(round(duration_s * self.base_rate_hz))
        period = clock.wall_period_ns if clock is not None and clock.paced else None
        scheduler, tick = self.scheduler, self.tick
        if period is None and until is None:  # lockstep, free-running: the tight loop
            link = self.link
            if link is not None:
                # ticks ~10 µs apart: telemetry fills datagrams across ticks, and the
                # sockets are looked at every FREE_RUNNING_RECEIVE_TICKS ticks (~50 µs of
                # wall time) instead of a poll syscall per tick; when a datagram comes in
                # wall time is arbitrary in this mode, so nothing is lost by the grid
                link.free_running(True)
                receive_hz = scheduler.rate_hz("receive")
                scheduler.set_rate("receive", receive_hz / FREE_RUNNING_RECEIVE_TICKS)
            try:
                while scheduler.tick < end_tick and not self.stop_requested:
                    tick()
            finally:
                if link is not None:
                    scheduler.set_rate("receive", receive_hz)
                    link.free_running(False)
            return
        while scheduler.tick < end_tick and not self.stop_requested:
            lateness = clock.wait_tick(scheduler.tick) if clock is not None else 0
            tick(lateness, period)
            if until is not None and until():
                break


#: parameters ``fly_trajectory(rates=...)`` may set (the loop rates of fc/tasks.py)
RATE_PARAMS = ("FC_ATT_RATE", "FC_POS_RATE", "FC_NAV_RATE")

#: above this height [m] a flight counts as airborne; touching the ground after is a crash
AIRBORNE_M = 0.3


def initial_state(plant: Quadrotor, trajectory) -> np.ndarray:
    """Where a trajectory starts: landed with motors stopped (``start_on_ground``) or
    hovering, at ``trajectory.start_pos_ned_m`` with heading ``start_yaw_rad``."""
    pos = trajectory.start_pos_ned_m
    yaw = trajectory.start_yaw_rad
    if trajectory.start_on_ground:
        h = 0.5 * yaw
        return make_state(pos_ned_m=pos, quat=(math.cos(h), 0.0, 0.0, math.sin(h)))
    return plant.hover_state(pos, yaw_rad=yaw)


def gain_param_name(params: ParamStore, controller_name: str, key: str) -> str:
    """The parameter holding a gain: ``key`` is a full name (``QC_KP_TRS``) or a gain key
    of ``controller_name``'s ``GAIN_SPECS`` (``kp_trs`` -> ``QC_KP_TRS``)."""
    if key in params:
        return key
    name = gain_param(controller_name, key)
    if name not in params:
        raise ParamError(f"{controller_name} has no gain {key!r} (no parameter {name})")
    return name


def fly_trajectory(airframe: str | Airframe, controller: str | int | None, trajectory,
                   duration_s: float | None = None, *, gains: dict | None = None,
                   base_rate_hz: int = 1000, rates: dict | None = None,
                   state0: np.ndarray | None = None, stop_on_crash: bool = True,
                   events: dict | None = None,
                   progress: Callable[[float], None] | None = None):
    """Fly a reference trajectory in lockstep through the full flight controller.

    The one closed-loop flight of the project: ``python -m fc run/compare``,
    :func:`fc.analysis.thesis_comparison` and the closed-loop tests all fly through it.
    It is a :class:`Simulation` (plant, battery, the FlightController on the task table of
    fc/tasks.py) whose position task samples ``trajectory`` at FC_POS_RATE
    (:meth:`FlightController.follow_reference`), recorded at the flight_log task's rate.
    Failsafes do not act on a reference flight (there is no link or stream to lose, and
    it is an experiment on the control laws, not a flight a battery or fence protects).

    Parameters
    ----------
    airframe : str or Airframe
        Preset name, TOML path, or a loaded airframe.
    controller : str or int or None
        ``"quat"`` / ``"lqr"`` or the CTRL_TYPE index; None: the parameter's default.
    trajectory : Trajectory or str
        A trajectory, or a registry name (made with the airframe's mass and gravity).
    duration_s : float, optional
        Simulated time [s]; default ``trajectory.duration_s``.
    gains : dict, optional
        Controller gains set through the parameter table (validated as any parameter):
        gain keys of the flown controller (``{"kp_trs": 8}`` -> QC_KP_TRS) or full
        parameter names (``{"LQR_Q_XY": 2}``, e.g. for a law switched to in flight).
    base_rate_hz : int
        Physics and scheduler base rate.
    rates : dict, optional
        ``{"FC_ATT_RATE": ..., "FC_POS_RATE": ..., "FC_NAV_RATE": ...}`` [Hz] (parameters;
        each must divide the base rate).
    state0 : ndarray (17,), optional
        Initial plant state; default :func:`initial_state` of the trajectory.
    stop_on_crash : bool
        Stop when the vehicle, once above 0.3 m, touches the ground again. A plant that
        diverges (ValueError from sim.quadrotor) always stops the flight. Either way
        ``log.meta["crashed"]`` says why and when.
    events : dict, optional
        ``{time_s: callable(sim) -> None}``, each run once before the first tick at or
        after ``time_s`` (e.g. ``lambda sim: sim.fc.params.set("CTRL_TYPE", 1)``, an
        in-flight controller switch). The tick at that time already sees the change.
    progress : callable(float), optional
        Called with each chunk of simulated seconds flown (e.g. ``tqdm.update``).

    Returns
    -------
    fc.analysis.FlightLog
        With ``meta``: airframe, controller, trajectory, rates_hz, params (set here),
        statustext (``(t_s, severity, text)`` the flight controller sent), and
        ``crashed`` / ``failsafe`` when they happened.
    """
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    if isinstance(trajectory, str):
        from fc.trajectories import make_trajectory  # noqa: PLC0415

        trajectory = make_trajectory(trajectory, mass_kg=af.mass_kg,
                                     gravity_m_s2=af.gravity_m_s2)
    plant = Quadrotor(af)
    state = initial_state(plant, trajectory) if state0 is None else np.array(state0, float)
    # Parameters are set before the flight controller and scheduler are built from them:
    # the controller starts with its gains and every task keeps its phase (due at tick 0).
    params = ParamStore(build_specs(af))
    if controller is not None:
        params.set("CTRL_TYPE", controller_index(controller))
    flown = CONTROLLERS[int(params["CTRL_TYPE"])].name
    changed: dict[str, float | int] = {}
    for name, value in (rates or {}).items():
        if name not in RATE_PARAMS:
            raise ParamError(f"{name} is not a loop rate ({', '.join(RATE_PARAMS)})")
        changed[name] = params.set(name, value)
        try:  # the flight controller's check, before there is one: divides the base rate
            ticks_per_run(base_rate_hz, changed[name])
        except RateError as exc:
            raise ParamError(f"{name}: {exc}") from None
    for key, value in (gains or {}).items():
        name = gain_param_name(params, flown, key)
        changed[name] = params.set(name, value)
    sim = Simulation(af, base_rate_hz=base_rate_hz, params=params, record=True,
                     initial_state=state)
    fc = sim.fc
    messages: list[tuple[float, int, str]] = []
    fc.text_listeners.append(
        lambda sev, text: messages.append((sim.scheduler.time_us * 1e-6, sev, text)))
    fc.follow_reference(trajectory, airborne=bool(state[2] < -0.05))
    meta = {"airframe": af.name, "controller": fc.controller.name,
            "trajectory": type(trajectory).__name__,
            "rates_hz": {"base": sim.base_rate_hz,
                         **{n: int(params[n]) for n in RATE_PARAMS},
                         "flight_log": sim.scheduler.rate_hz("flight_log")},
            "params": changed}

    rate = sim.base_rate_hz
    duration = trajectory.duration_s if duration_s is None else float(duration_s)
    end_tick = int(round(duration * rate))
    pending = sorted(((max(0, math.ceil(t * rate - 1e-6)), i, fn)
                      for i, (t, fn) in enumerate((events or {}).items())),
                     key=lambda e: (e[0], e[1]))
    chunk = max(1, int(round(max(1.0, duration / 100.0) * rate))) if progress else end_tick
    airborne = [False]

    def touched_down() -> bool:
        z = sim.state[2]
        if z < -AIRBORNE_M:
            airborne[0] = True
        return airborne[0] and z >= 0.0

    until = touched_down if stop_on_crash else None
    while sim.scheduler.tick < end_tick:
        tick = sim.scheduler.tick
        while pending and pending[0][0] <= tick:
            pending.pop(0)[2](sim)
        stop = min(end_tick, (tick // chunk + 1) * chunk, *(e[0] for e in pending[:1]))
        try:
            sim.run((stop - tick) / rate, until=until)
        except ValueError as exc:
            if not str(exc).startswith("Quadrotor"):
                raise
            t = (sim.scheduler.tick - 1) / rate
            meta["crashed"] = f"plant diverged at t = {t:.3f} s ({exc})"
            break
        finally:
            if progress is not None:
                progress((sim.scheduler.tick - tick) / rate)
        if until is not None and touched_down():
            t = (sim.scheduler.tick - 1) / rate
            meta["crashed"] = f"hit the ground at t = {t:.3f} s"
            break
    meta["statustext"] = messages
    if fc.failsafe is not None:
        meta["failsafe"] = fc.failsafe
    return sim.recorder.flight_log(meta)
