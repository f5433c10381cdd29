"""Plant + flight controller + scheduler in one process, one base tick at a time.

:class:`Simulation` is the world (plant, battery) and the vehicle's flight controller wired
to the task table of fc/tasks.py. It has no sockets and no clock of its own: a MAVLink
endpoint is attached with :meth:`Simulation.attach_link` and a clock (fc/clock.py) paces
:meth:`Simulation.run`. :func:`fly_trajectory` is the headless lockstep flight behind
``python -m fc run`` and ``python -m fc compare``.

Order within a tick: the scheduler runs the FC tasks due at time t_n (they read the plant
state at t_n), then the plant integrates from t_n to t_n+1 with the rotor commands held —
a zero-order hold, as a real board's ESC output.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from fc.params import ParamStore, build_specs
from fc.scheduler import Scheduler
from fc.tasks import TASKS
from fc.vehicle import DEFAULT_HOME, FlightController
from sim.airframe import Airframe, load_airframe
from sim.battery import Battery
from sim.quadrotor import STATE_SIZE, Quadrotor, make_state

LINK_TASKS = ("receive", "telemetry", "heartbeat")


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

    def flight_log(self):
        from fc.analysis import FlightLog  # noqa: PLC0415 - matplotlib-free import path

        a = self.array()
        k = 1 + STATE_SIZE
        return FlightLog(
            t_s=a[:, 0], state=a[:, 1:k], sp_pos_ned_m=a[:, k:k + 3],
            sp_vel_ned_m_s=a[:, k + 3:k + 6], sp_acc_ned_m_s2=a[:, k + 6:k + 9],
            sp_yaw_rad=a[:, k + 9], q_target=a[:, k + 10:k + 14], thrust_cmd_n=a[:, k + 14],
            torque_cmd_frd_nm=a[:, k + 15:k + 18], thrust_act_n=a[:, k + 18],
            torque_act_frd_nm=a[:, k + 19:k + 22], rotor_cmd_rad_s=a[:, k + 22:k + 26],
            saturated=a[:, k + 26] > 0.5, singular=a[:, k + 27] > 0.5)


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
        self.scheduler.run_tick(lateness_ns, period_ns)
        self.state = self.plant.step(self.state, self.fc.rotor_cmd_rad_s, self.dt_s)
        if self.scheduler.tick % 10 == 0:  # battery at 100 Hz: its dynamics are minutes
            w = self.state[13:17]
            power_w = self._k_drag * float(w[0] ** 3 + w[1] ** 3 + w[2] ** 3 + w[3] ** 3)
            self.battery.update(power_w, self.fc.armed, 10 * self.dt_s)

    def run(self, duration_s: float | None = None, clock=None,
            until: Callable[[], bool] | None = None) -> None:
        """Tick until ``duration_s`` of simulated time passed, ``until()`` or a stop request.

        ``clock`` paces the ticks (fc/clock.py); None runs them back to back (lockstep).
        """
        end_tick = math.inf if duration_s is None else \
            self.scheduler.tick + int(round(duration_s * self.base_rate_hz))
        period = clock.wall_period_ns if clock is not None and clock.paced else None
        while self.scheduler.tick < end_tick and not self.stop_requested:
            lateness = clock.wait_tick(self.scheduler.tick) if clock is not None else 0
            self.tick(lateness, period)
            if until is not None and until():
                break


def controller_index(controller: str | int) -> int:
    """CTRL_TYPE index of a controller name ("quat", "lqr") or index."""
    from fc.control import CONTROLLERS  # noqa: PLC0415

    if isinstance(controller, int) or str(controller).isdigit():
        index = int(controller)
        if index not in CONTROLLERS:
            raise ValueError(f"no controller with index {index}")
        return index
    for index, entry in CONTROLLERS.items():
        if entry.name == controller:
            return index
    names = ", ".join(e.name for e in CONTROLLERS.values())
    raise ValueError(f"unknown controller {controller!r} (known: {names})")


def fly_trajectory(airframe: str | Airframe, controller: str | int, trajectory,
                   duration_s: float | None = None, base_rate_hz: int = 1000,
                   progress: Callable[[float], None] | None = None):
    """Fly a reference trajectory in lockstep through the full flight controller.

    The vehicle starts at the trajectory's first point: hovering there when it is in the
    air, on the ground otherwise. Returns the flight's :class:`fc.analysis.FlightLog`.
    """
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    sp0 = trajectory.sample(0.0)
    pos0 = np.nan_to_num(sp0.pos_ned_m)
    plant = Quadrotor(af)
    state = plant.hover_state(pos0) if pos0[2] < -0.05 else make_state(pos_ned_m=(pos0[0],
                                                                                   pos0[1], 0))
    sim = Simulation(af, controller, base_rate_hz=base_rate_hz, record=True,
                     initial_state=state)
    sim.fc.follow_reference(trajectory, airborne=pos0[2] < -0.05)
    duration = trajectory.duration_s if duration_s is None else duration_s
    if progress is None:
        sim.run(duration)
    else:
        step = max(1.0, duration / 100.0)
        t = 0.0
        while t < duration:
            chunk = min(step, duration - t)
            sim.run(chunk)
            t += chunk
            progress(chunk)
    return sim.recorder.flight_log()
