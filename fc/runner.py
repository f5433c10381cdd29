"""Plant + flight controller + scheduler in one process, one base tick at a time.

:class:`Simulation` is the world (plant, battery) and the vehicle's flight controller wired
to the task table of fc/tasks.py. It has no sockets and no clock of its own: a MAVLink
endpoint is attached with :meth:`Simulation.attach_link`, anything else that owns a row of
the table (a flight log, an in-process setpoint source) with :meth:`Simulation.attach`, and
a clock (fc/clock.py) paces :meth:`Simulation.run`. The emulator (fc/emulator.py) and the
offline experiments (fc/lab/) fly this same object.

Order within a tick: the scheduler runs the FC tasks due at time t_n (they read the plant
state at t_n), then the plant integrates from t_n to t_n+1 with the rotor commands held —
a zero-order hold, as a real board's ESC output.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable

import numpy as np

from fc.control import controller_index
from fc.estimator import EKF, make_estimator
from fc.params import ParamStore, build_specs
from fc.scheduler import Scheduler
from fc.segment import CompiledSegment
from fc.tasks import TASKS
from fc.vehicle import DEFAULT_HOME, FlightController
from sim.airframe import Airframe, load_airframe
from sim.battery import Battery, rotor_power_w
from sim.disturbances import PARAMS as DISTURBANCE_PARAMS
from sim.disturbances import Disturbances, Schedule, parse_schedule
from sim.layout import STATE
from sim.quadrotor import Quadrotor, make_state
from sim.sensors import SENSOR_PARAM, Sensors

LINK_TASKS = ("receive", "telemetry", "heartbeat")

#: QUADFC_NO_SEGMENTS=1: every tick through the Python path (Simulation.compiled_segments)
SEGMENTS_DEFAULT = os.environ.get("QUADFC_NO_SEGMENTS", "0") != "1"


def _idle() -> None:
    """Placeholder for a task whose owner is not attached (no link, not recording)."""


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
    initial_state : ndarray (17,), optional
        Plant state at t = 0 (default: at rest on the ground at the origin). The flight
        controller reads it once before the first tick, so it boots knowing whether it is
        on the ground or in the air.
    wall_clock : callable() -> float
        The flight controller's clock for link timeouts [s] (a simulated one in lockstep
        experiments, where wall time means nothing).
    disturbances : Schedule or dict, optional
        Wind, impulses, payload and motor changes, model error (sim/disturbances.py). Its
        ``params`` are set in the parameter table here (refused values raise
        :class:`~sim.disturbances.ScheduleError` naming the field, before anything flies);
        its ``model_error`` gives the flight controller a wrong airframe. The SIM_WIND_*,
        SIM_SHOVE_*, SIM_TWIST_* and SIM_ENGINE_* parameters act with or without one.
    """

    def __init__(self, airframe: str | Airframe = "x500", controller: str | int | None = None,
                 base_rate_hz: int = 1000, home=DEFAULT_HOME, params: ParamStore | None = None,
                 initial_state: np.ndarray | None = None,
                 wall_clock: Callable[[], float] = time.monotonic,
                 timer_ns: Callable[[], int] = time.perf_counter_ns,
                 disturbances: Schedule | dict | None = None):
        self.airframe = load_airframe(airframe) if isinstance(airframe, str) else airframe
        self.plant = Quadrotor(self.airframe)
        self.base_rate_hz = int(base_rate_hz)
        self.dt_s = 1.0 / self.base_rate_hz
        self.state = make_state() if initial_state is None else np.array(initial_state, float)
        self.battery = Battery.from_airframe(self.airframe)
        params = params if params is not None else ParamStore(build_specs(self.airframe))
        schedule = parse_schedule(disturbances, check_param=params.check)
        schedule.check_airframe(self.airframe)
        for name, value in schedule.params.items():
            params.set(name, value)  # checked by parse_schedule already
        self.disturbances = Disturbances(self.airframe, self.base_rate_hz, schedule)
        for name in DISTURBANCE_PARAMS:
            self.disturbances.set_param(name, params[name])
        self.disturbances.start()
        self.disturbances.on_param_done = lambda name: params.set(name, 0)
        params.subscribe(DISTURBANCE_PARAMS, self.disturbances.set_param)
        if self.disturbances.plant_changed:
            self.plant = self.disturbances.make_plant()
        #: the plant's environment vector (wind, external force/torque), zeros = still air
        self.env = self.disturbances.env
        fc_airframe = schedule.model_error.apply(self.airframe)
        self.fc = FlightController(fc_airframe, params, home=home, wall_clock=wall_clock)
        self.fc.base_rate_hz = self.base_rate_hz
        if controller is not None:
            params.set("CTRL_TYPE", controller_index(controller))
        self.fc.sensor_source = self._sensor
        self.fc.truth_source = self._sensor  # the plant's state, whatever the sensors report
        self.sensors = self._make_sensors(params, home)
        self._prev_state: np.ndarray | None = None
        self.fc.estimator = make_estimator(int(params["FC_EST_TYPE"]), self._sensor,
                                           self.sensors, params, self.fc.geo, self.airframe,
                                           self.base_rate_hz)
        self.fc.battery_source = self.battery.reading
        self.fc.failure_sink = self._inject_failure
        self.fc.truth_accel_source = self._true_specific_force
        self.motor_failure = np.ones(4)  # injected thrust factors (fc/failures.py)
        # WIND_COV: the truth estimator knows the plant's wind; the EKF's estimate is from
        # the drag (fc/estimator/wind.py), fused while the land detector says in the air
        if int(params["FC_EST_TYPE"]) == EKF:
            wind = self.fc.estimator.wind
            wind.in_air = lambda: not self.fc.landed
            self.fc.wind_source = wind.estimate
        else:
            self.fc.wind_source = self._true_wind
        params.subscribe(("SIM_BAT_DRAIN", "SIM_BAT_MIN_PCT"), self._on_battery_param)
        self._on_battery_param("", 0)
        self.link = None
        bound = [(spec, getattr(self.fc, "task_" + spec.name, _idle)) for spec in TASKS]
        self.scheduler = Scheduler(self.base_rate_hz, bound, rate_of=params.get,
                                   timer_ns=timer_ns)
        self.fc.attach_scheduler(self.scheduler)
        self.fc.observe()  # boots knowing where it is (on the ground or, started so, in the air)
        self._k_drag = self.airframe.k_drag
        self.stop_requested = False
        #: free-running runs put the ticks where only kernels are due into one compiled
        #: call (fc/segment.py: bit for bit the per-tick flight); False: every tick in
        #: Python (the tests compare the two)
        self.compiled_segments = SEGMENTS_DEFAULT
        self._segment = CompiledSegment(self, _idle)

    def _sensor(self) -> np.ndarray:
        return self.state

    def _make_sensors(self, params: ParamStore, home) -> Sensors | None:
        """The simulated sensors when the EKF flies (the truth estimator needs none)."""
        if int(params["FC_EST_TYPE"]) != EKF:
            return None
        keys = {name: key for key, name in SENSOR_PARAM.items()}
        sensors = Sensors(self.airframe, {k: params[n] for n, k in keys.items()},
                          seed=int(params["SIM_SEED"]), base_rate_hz=self.base_rate_hz,
                          home=home, to_geodetic=self.fc.geo.to_geodetic)
        params.subscribe(tuple(keys), lambda name, value: sensors.set(keys[name], value))
        return sensors

    def _true_specific_force(self) -> np.ndarray:
        """The plant's true specific force (SIM_STATE: evaluation, not flight)."""
        return self.plant.specific_force_frd(self.state)

    def _inject_failure(self, unit: int, ftype: int, instance: int) -> None:
        """The world's side of MAV_CMD_INJECT_FAILURE (validated by fc/failures.py)."""
        from fc import failures  # noqa: PLC0415

        M = failures.M
        name = failures.UNITS[unit][0]
        if unit in failures.SENSOR_UNITS:
            self.sensors.fail(name, ftype)
        elif unit == M.FAILURE_UNIT_SYSTEM_MOTOR:
            factor = {M.FAILURE_TYPE_OK: 1.0, M.FAILURE_TYPE_OFF: 0.0,
                      M.FAILURE_TYPE_SLOW: failures.MOTOR_SLOW_FACTOR}[ftype]
            motors = range(4) if instance == 0 else (instance - 1,)
            for i in motors:
                self.motor_failure[i] = factor
            self.disturbances.injected_motor_factor = self.motor_failure.copy()
            self.plant = self.disturbances.make_plant()
        elif unit == M.FAILURE_UNIT_SYSTEM_BATTERY:
            reading = self.battery.reading
            self.fc.battery_source = reading if ftype == M.FAILURE_TYPE_OK else \
                (lambda: (reading()[0], reading()[1], 0.0))

    def _true_wind(self) -> tuple[np.ndarray, float, float]:
        """The wind at the vehicle (sim/disturbances.py), as a perfect estimate."""
        return self.disturbances.wind_ned_m_s, 0.0, 0.0

    def _on_battery_param(self, _name, _value) -> None:
        self.battery.drain_s = float(self.fc.params["SIM_BAT_DRAIN"])
        self.battery.min_remaining = float(self.fc.params["SIM_BAT_MIN_PCT"]) / 100.0

    def attach_link(self, link) -> None:
        """Bind a MAVLink endpoint's tasks (receive, telemetry, heartbeat) into the table."""
        self.link = link
        for name in LINK_TASKS:
            self.scheduler.task(name).fn = getattr(link, "task_" + name)

    def attach(self, owner) -> list[str]:
        """Bind ``owner.task_<name>`` into each row of the table that nothing runs yet
        (e.g. ``flight_log`` for a recorder, ``setpoint_source`` for an in-process offboard
        program); returns the rows bound. A row already bound is left alone."""
        bound = []
        for spec in TASKS:
            fn = getattr(owner, "task_" + spec.name, None)
            task = self.scheduler.task(spec.name)
            if fn is not None and task.fn is _idle:
                task.fn = fn
                bound.append(spec.name)
        return bound

    @property
    def time_s(self) -> float:
        return self.scheduler.tick * self.dt_s

    def tick(self, lateness_ns: int = 0, period_ns: int | None = None) -> None:
        """One base tick: FC tasks at t_n, then the plant from t_n to t_n+1."""
        self._rows(lateness_ns, period_ns)
        self._finish_tick()

    def _rows(self, lateness_ns: int = 0, period_ns: int | None = None,
              first_row: int = 0) -> None:
        """A tick's first part: the rows of the table due (from ``first_row``: the rows
        before it ran in a compiled segment, fc/segment.py), then the disturbances."""
        scheduler = self.scheduler
        if self.sensors is not None and not first_row:  # the sensors read the state at t_n
            self.sensors.sample(self.state, self.env, self.plant._params, self._prev_state)
        scheduler.run_tick(lateness_ns, period_ns, first_row)
        dist = self.disturbances
        if dist.active and scheduler.tick > dist.next_tick:  # tick n ran: the step from t_n
            dist.update(scheduler.tick - 1, self.state)
            if dist.plant_changed:
                self.plant = dist.make_plant()

    def _finish_tick(self) -> None:
        """A tick's second part: the plant from t_n to t_n+1, the battery every 10th."""
        self._prev_state = self.state  # the IMU's delta velocity over the step (pure step)
        self.state = self.plant.step(self.state, self.fc.rotor_cmd_rad_s, self.dt_s, self.env)
        if not self.scheduler.tick % 10:  # battery at 100 Hz: its dynamics are minutes
            self._battery_update()

    def _battery_update(self) -> None:
        # the kernels the compiled segment calls too (fc/segment.py)
        power_w = rotor_power_w(self.state, float(self._k_drag))
        self.battery.update(power_w, self.fc.armed, 10 * self.dt_s)

    def run(self, duration_s: float | None = None, clock=None,
            until: Callable[[], bool] | None = None) -> None:
        """Tick until ``duration_s`` of simulated time passed, ``until()`` or a stop request.

        ``clock`` paces the ticks (fc/clock.py); None (or a free-running clock) runs them
        back to back: the scheduler is then in its free-running mode (the receive task at
        the lower rate the task table declares; not with ``until``, which the offline
        lab passes) and telemetry fills datagrams across ticks. Free-running, the ticks
        where only kernels are due run as compiled segments (fc/segment.py, bit for bit
        the same flight) when ``until`` is None or has a compiled form: its ``watch``
        array (:class:`Touchdown`), the test the segment makes after each tick, and
        optionally ``after_rows()``, the part of the test only a Python row can change,
        called after each tick's Python rows (True: stop after that tick). ``until()``
        itself is called after each tick run in Python and each segment that stopped.
        """
        end_tick = math.inf if duration_s is None else \
            self.scheduler.tick + int(round(duration_s * self.base_rate_hz))
        period = clock.wall_period_ns if clock is not None and clock.paced else None
        scheduler, tick = self.scheduler, self.tick
        if period is None:  # free-running lockstep: the tight loop
            watch = getattr(until, "watch", None)
            # the part of ``until`` only the Python rows can change (e.g. a mission's
            # state, set by the navigation row): looked at after each tick's Python rows
            after_rows = getattr(until, "after_rows", None)
            segment = self._segment.run if self.compiled_segments and \
                (until is None or watch is not None) else None
            seg_end = 2 ** 62 if end_tick == math.inf else end_tick
            link = self.link
            free = until is None
            if free:
                scheduler.free_running = True
                if link is not None:
                    link.free_running(True)
            owed = False  # the last tick's rows ran, its plant step is still to do
            try:
                while scheduler.tick < end_tick and not self.stop_requested:
                    if segment is None:
                        tick()
                    else:
                        row = segment(seg_end, watch, owed)
                        if row is None:  # nothing compiled to run now
                            if owed:
                                self._finish_tick()
                            else:
                                tick()
                        elif row >= 0:  # a tick whose rows from `row` on are Python's
                            self._rows(first_row=row)
                            owed = True
                            if after_rows is not None and after_rows():
                                break  # (its end below)
                            continue  # the tick ends in the next segment
                        owed = False
                    if until is not None and until():
                        break
                if owed:  # the last tick's end, and its stop check (Touchdown keeps state)
                    self._finish_tick()
                    if until is not None:
                        until()
            finally:
                if free:
                    scheduler.free_running = False
                    if link is not None:
                        link.free_running(False)
            return
        # paced, several ticks per wake-up: the telemetry of a wake-up's ticks goes out in
        # one datagram per destination just before the loop sleeps (a send wakes the
        # client: tens of µs of CPU each on a VM)
        # wake-ups follow the telemetry: the first tick of each sends a batch at its deadline
        # (LockstepClock.wakes_at)
        bursts = period is not None and getattr(clock, "ticks_per_wake", 1) > 1 and \
            hasattr(clock, "wakes_at")
        link = self.link if bursts else None
        # the ticks of a wake-up run back to back, as compiled segments too (bit for bit
        # the same flight), up to the next wake-up: whole ticks where only kernels are
        # due, and of a tick with Python rows the rows before its first Python one (its
        # plant step then owed, as free-running), the wake-up's first tick included
        # (its Python rows read the sockets). Every wake-up waits before its first
        # tick's rows, with the last tick ended.
        segment = self._segment.run if bursts and self.compiled_segments and \
            until is None and hasattr(clock, "next_wake") else None
        if link is not None:
            link.hold_until_flush(True)
            sends_before = clock.sends_at
            rate = self.base_rate_hz
            clock.sends_at = lambda n: link.telemetry_sends_at_us(n * 1_000_000 // rate)
        owed = False  # as free-running: the last tick's rows ran, its plant step is owed
        try:
            while scheduler.tick < end_tick and not self.stop_requested:
                if clock is None:
                    lateness = 0
                else:
                    now_tick = scheduler.tick
                    wakes = clock.wakes_at(now_tick)
                    if wakes:
                        if owed:  # a wake-up's ticks are whole: the last one's end first
                            self._finish_tick()
                            owed = False
                        if link is not None:
                            link.flush()
                    lateness = clock.wait_tick(now_tick)
                    if segment is not None:
                        # a wake-up's first tick too (now): its rows before the first
                        # Python one, after the wait
                        row = segment(clock.next_wake(now_tick, end_tick), None, owed, True,
                                      lateness, period, now=wakes)
                        if row is not None:
                            if row >= 0:  # stopped in a tick before the next wake-up: its
                                # Python rows now (a later tick's lateness: not a wake-up's)
                                self._rows(lateness if scheduler.tick == now_tick else
                                           clock.wait_tick(scheduler.tick), period,
                                           first_row=row)
                                owed = True
                            else:
                                owed = False
                            continue
                        if owed:  # nothing compiled now: the owed end, then a Python tick
                            self._finish_tick()
                            owed = False
                tick(lateness, period)
                if until is not None and until():
                    break
            if owed:  # (a stop request)
                self._finish_tick()
        finally:
            if link is not None:
                link.hold_until_flush(False)
                clock.sends_at = sends_before


class Touchdown:
    """A stop condition for :meth:`Simulation.run` (``until``): the vehicle was above
    ``airborne_m`` and is on the ground (z >= 0) again, i.e. it crashed or landed. Its
    ``watch`` array is the same test for the compiled segment (fc/segment.py)."""

    def __init__(self, sim: Simulation, airborne_m: float):
        self.sim = sim
        #: [compiled test on, airborne so far (0/1), height that counts as airborne (NED z)]
        self.watch = np.array([1.0, 0.0, -float(airborne_m)])

    @property
    def airborne(self) -> bool:
        return bool(self.watch[1] > 0.5)

    def __call__(self) -> bool:
        z = self.sim.state[STATE.pos_ned_m + 2]
        if z < self.watch[2]:
            self.watch[1] = 1.0
        return self.watch[1] > 0.5 and z >= 0.0
