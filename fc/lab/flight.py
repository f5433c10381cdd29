"""The headless flight: a reference trajectory flown in lockstep through the real vehicle.

:func:`fly_trajectory` builds the emulator's own :class:`fc.runner.Simulation` (plant,
battery, the FlightController on the task table of fc/tasks.py) and attaches two things
to rows of its table from outside: a :class:`ReferenceSource`, an in-process offboard
program that sends the trajectory's setpoint at FC_POS_RATE through the flight controller's
offboard entry point (as a MAVLink client's SET_POSITION_TARGET would), and a
:class:`FlightRecorder` on the flight_log row. The flight controller has no path of its own
for these flights: it is armed, switched to offboard and flown like any vehicle, with the
link timeouts on the simulated clock (lockstep: wall time means nothing).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fc import modes
from fc.control import CONTROLLERS, controller_index
from fc.control.setpoint import Setpoint
from fc.estimator import EKF
from fc.lab.log import ROW_LAYOUT, ROW_WIDTH, FlightLog
from fc.modes import Result
from fc.params import ParamError, ParamStore, build_specs, gain_param
from fc.runner import Simulation, Touchdown
from fc.scheduler import RateError, ticks_per_run
from sim._jit import njit
from sim.airframe import Airframe, load_airframe
from sim.disturbances import Schedule
from sim.layout import STATE
from sim.quadrotor import PlantDiverged, Quadrotor, make_state

#: parameters ``fly_trajectory(rates=...)`` may set (the loop rates of fc/tasks.py)
RATE_PARAMS = ("FC_ATT_RATE", "FC_POS_RATE", "FC_NAV_RATE")

#: parameters an offline flight starts with unless ``params`` says otherwise. The battery
#: only feeds telemetry and the failsafes, not the plant, and a flight that compares laws
#: should not end in a battery RTL (the thesis airframe reaches BAT_LOW_THR at 437 s of
#: the 440 s spiral): it is kept full. The position-error integral the vehicle adds on
#: the EKF (fc/hold_integral.py) is off: a lab flight compares the laws as written, on
#: either estimator (``params={"FC_XY_POS_I": 2.0}`` flies it)
LAB_PARAMS = {"SIM_BAT_MIN_PCT": 100.0, "FC_XY_POS_I": 0.0}

DOWN = STATE.pos_ned_m + 2  # the state's height axis (NED down)

#: above this height [m] a flight counts as airborne; touching the ground after is a crash
AIRBORNE_M = 0.3

#: longest estimator boot [s of simulated time] before a flight gives up (the EKF is
#: armable after 1.4 s: docs/SENSORS.md)
BOOT_MAX_S = 30.0


NAN = math.nan


class ReferenceRefused(ValueError):
    """The flight controller refused a setpoint of the reference (a trajectory bug)."""


_R = ROW_LAYOUT
_ROTOR = STATE.rotor_rad_s


@njit
def _write_row(block, i, t_s, state, sp_pos, sp_vel, sp_acc, sp_yaw, q_target, thrust_cmd,
               torque_cmd, allocation, rotor_cmd, saturated, singular):
    """Row ``i`` of ``block``, a recorder row (layout :data:`fc.lab.log.ROW_LAYOUT`); the
    rotors' wrench as ``Quadrotor.forces_torques``: ``A Ω²`` with the plant's allocation
    (efficiencies in). (The block and index, not the row: a view made in Python costs
    ~0.15 µs, at 100 Hz.)"""
    row = block[i]
    row[_R.t_s] = t_s
    for i in range(STATE.size):
        row[_R.state + i] = state[i]
    for i in range(3):
        row[_R.sp_pos_ned_m + i] = sp_pos[i]
        row[_R.sp_vel_ned_m_s + i] = sp_vel[i]
        row[_R.sp_acc_ned_m_s2 + i] = sp_acc[i]
        row[_R.torque_cmd_frd_nm + i] = torque_cmd[i]
    row[_R.sp_yaw_rad] = sp_yaw
    for i in range(4):
        row[_R.q_target + i] = q_target[i]
        row[_R.rotor_cmd_rad_s + i] = rotor_cmd[i]
    row[_R.thrust_cmd_n] = thrust_cmd
    for r in range(4):
        s = 0.0
        for j in range(4):
            w = state[_ROTOR + j]
            s += allocation[r, j] * (w * w)
        if r == 0:
            row[_R.thrust_act_n] = s
        else:
            row[_R.torque_act_frd_nm + r - 1] = s
    row[_R.saturated] = 1.0 if saturated else 0.0
    row[_R.singular] = 1.0 if singular else 0.0


class FlightRecorder:
    """Keeps a row of the flight's signals (laid out by :data:`fc.lab.log.ROW`) per run of
    the flight_log task, in preallocated blocks, and turns them into a FlightLog."""

    BLOCK = 4096

    def __init__(self, sim: Simulation, t0_us: int = 0):
        self.sim = sim
        self.t0_us = t0_us  # the reference clock's zero (after an estimator boot)
        self.n = 0
        self._blocks: list[np.ndarray] = []
        self._block: np.ndarray | None = None  # the block being written (the last)

    def task_flight_log(self) -> None:
        i = self.n % self.BLOCK
        if i == 0:
            self._block = np.empty((self.BLOCK, ROW_WIDTH))
            self._blocks.append(self._block)
        sim = self.sim
        fc = sim.fc
        sp, out = fc.setpoint, fc.output
        # one kernel call instead of a dozen numpy slice assignments (100 Hz)
        _write_row(self._block, i, (fc.time_us - self.t0_us) * 1e-6, sim.state,
                   sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, float(sp.yaw_rad),
                   out.q_target, float(out.thrust_n), out.torque_frd_nm,
                   sim.plant._allocation, fc.rotor_cmd_rad_s, bool(fc.saturated),
                   bool(out.singular))
        self.n += 1

    def array(self) -> np.ndarray:
        if not self._blocks:
            return np.empty((0, ROW_WIDTH))
        # the rows written only: the last block's unwritten part is never touched (copying
        # whole blocks cost ~0.5 ms of a 10 s flight's ~35: a block is ~2 MB of fresh pages)
        filled = self.n - (len(self._blocks) - 1) * self.BLOCK
        return np.concatenate([*self._blocks[:-1], self._blocks[-1][:filled]])

    def flight_log(self, meta: dict | None = None) -> FlightLog:
        """The rows so far as a :class:`fc.lab.log.FlightLog` (``meta`` attached)."""
        return FlightLog.from_rows(self.array(), meta)


def _floats_of(trajectory):
    """``trajectory.sample_floats`` when it gives what ``trajectory.sample`` gives: both
    from the class that defines the ``sample`` in use (a subclass or an instance that
    overrides ``sample`` alone flies its own ``sample``); else None."""
    if "sample" in getattr(trajectory, "__dict__", {}):
        return None
    for klass in type(trajectory).__mro__:
        if "sample" in vars(klass):
            return trajectory.sample_floats if "sample_floats" in vars(klass) else None
    return None


class ReferenceSource:
    """An in-process offboard program: on the setpoint_source row (FC_POS_RATE, just before
    the position task) it sends ``trajectory.sample(t)`` at the flight controller's current
    time through :meth:`FlightController.set_position_target`."""

    def __init__(self, sim: Simulation, trajectory, t0_us: int = 0):
        self.sim = sim
        self.trajectory = trajectory
        self.t0_us = t0_us
        #: what the reference raised: the scheduler keeps a vehicle flying through a
        #: faulting task, but an experiment whose reference failed is over (re-raised)
        self.error: BaseException | None = None
        #: a trajectory that gives its setpoint as floats (``sample_floats``) is sent in
        #: one of two setpoints rewritten in place, never one the flight controller holds
        #: (``offboard_sp``, ``setpoint``): a new one per position step cost ~1.3 µs
        self._floats = _floats_of(trajectory)
        self._buffers = tuple(Setpoint.of_floats((NAN,) * 3, (NAN,) * 3, (NAN,) * 3, NAN, NAN)
                              for _ in range(2))

    def setpoint(self, t_s: float):
        return self.trajectory.sample(t_s)

    def _setpoint_to_send(self, t_s: float):
        """``trajectory.sample(t_s)``'s values, in a buffer the vehicle does not hold."""
        if self._floats is None:
            return self.setpoint(t_s)
        fc = self.sim.fc
        h0, h1 = fc.offboard_sp, fc.setpoint
        a, b = self._buffers  # (by identity: a dataclass's == compares its arrays)
        sp = a if a is not h0 and a is not h1 else b if b is not h0 and b is not h1 else None
        pos, vel, acc, yaw, yaw_rate = self._floats(t_s)
        if sp is None:  # (both held: cannot happen with one vehicle and one source)
            return Setpoint.of_floats(pos, vel, acc, yaw, yaw_rate)
        # Setpoint.of_floats' fields in place (q_att, thrust, body rates stay NaN)
        p, v, c = sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2
        p[0], p[1], p[2] = pos
        v[0], v[1], v[2] = vel
        c[0], c[1], c[2] = acc
        sp.yaw_rad, sp.yaw_rate_rad_s = float(yaw), float(yaw_rate)
        return sp

    def send(self, t_s: float) -> None:
        ok, why = self.sim.fc.set_position_target(self._setpoint_to_send(t_s))
        if not ok:
            raise ReferenceRefused(f"t = {t_s:.3f} s: {why}")

    def task_setpoint_source(self) -> None:
        try:
            self.send((self.sim.fc.time_us - self.t0_us) * 1e-6)
        except Exception as exc:  # noqa: BLE001 - handed to fly_trajectory, which re-raises
            self.error = exc
            self.sim.stop_requested = True


class SimulatedClock:
    """The simulation's time [s] as the flight controller's link clock (set ``sim``)."""

    sim: Simulation | None = None

    def __call__(self) -> float:
        return 0.0 if self.sim is None else self.sim.time_s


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


def build_simulation(airframe: Airframe, controller: str | int | None, state: np.ndarray, *,
                     gains: dict | None = None, rates: dict | None = None,
                     params: dict | None = None, base_rate_hz: int = 1000,
                     disturbances: Schedule | dict | None = None
                     ) -> tuple[Simulation, dict[str, float | int]]:
    """The emulator's Simulation for an offline flight, its link clock simulated, and the
    parameters set for it (``{name: value}``: ``LAB_PARAMS``, rates, gains, ``params``).

    Parameters are set before the flight controller and scheduler are built from them:
    the controller starts with its gains and every task keeps its phase (due at tick 0).
    """
    table = ParamStore(build_specs(airframe))
    if controller is not None:
        table.set("CTRL_TYPE", controller_index(controller))
    flown = CONTROLLERS[int(table["CTRL_TYPE"])].name
    changed: dict[str, float | int] = {}
    for name, value in (rates or {}).items():
        if name not in RATE_PARAMS:
            raise ParamError(f"{name} is not a loop rate ({', '.join(RATE_PARAMS)})")
        changed[name] = table.set(name, value)
        try:  # the flight controller's check, before there is one: divides the base rate
            ticks_per_run(base_rate_hz, changed[name])
        except RateError as exc:
            raise ParamError(f"{name}: {exc}") from None
    for key, value in (gains or {}).items():
        name = gain_param_name(table, flown, key)
        changed[name] = table.set(name, value)
    for name, value in {**LAB_PARAMS, **(params or {})}.items():
        if name not in table:
            raise ParamError(f"no parameter {name}")
        changed[name] = table.set(name, value)
    clock = SimulatedClock()
    sim = Simulation(airframe, base_rate_hz=base_rate_hz, params=table, initial_state=state,
                     wall_clock=clock, disturbances=disturbances)
    clock.sim = sim
    return sim, changed


def boot_estimator(sim: Simulation) -> int:
    """Power the vehicle on and wait until its estimator is armable, as a ground station
    user waits for "ready to arm"; returns the base ticks that took (0 with the truth
    estimator, FC_EST_TYPE = 0: nothing runs, the flight is the one it always was).

    With the EKF the vehicle boots where the flight starts, in whole seconds of simulated
    time (every loop keeps its phase to the reference clock that starts after): on the
    ground it sits there, motors off; started in the air, the plant is held at its
    initial state (the sensors read a vehicle at rest there: hover thrust, still) while
    the filter aligns and fuses GPS. Armable: the estimator's preflight passes (and, on
    the ground, the whole pre-arm check). Raises RuntimeError after :data:`BOOT_MAX_S`.
    """
    fc = sim.fc
    if int(fc.params["FC_EST_TYPE"]) != EKF:
        return 0
    start = sim.scheduler.tick
    # in the air: started above the ground (the landed flag is not set before a tick)
    held = sim.state.copy() if sim.state[DOWN] < 0.0 else None

    def armable() -> tuple[bool, str]:
        why = fc.estimator.preflight()
        if why is not None:
            return False, why
        return fc.prearm_ok() if held is None else (True, "")

    while not (ok_why := armable())[0]:
        if sim.scheduler.tick - start >= BOOT_MAX_S * sim.base_rate_hz:
            raise RuntimeError(f"the estimator was not armable after {BOOT_MAX_S:g} s of "
                               f"boot: {ok_why[1]}")
        for _ in range(sim.base_rate_hz):
            sim.tick()
            if held is not None:
                sim.state = held.copy()
    return sim.scheduler.tick - start


def start_offboard(sim: Simulation, source: ReferenceSource) -> None:
    """Arm and switch to offboard as a ground station would (force-arming when the flight
    starts in the air, as MAVLink's force flag allows), the source's first setpoint sent.

    On the ground the vehicle would start its law only once the setpoint asks it up
    (PX4's takeoff trigger, fc/navigator.py); a reference that starts on
    the ground would then be tracked from that moment with a lag. The experiment is on the
    laws from t = 0, so the law is engaged now (``FlightController.engage``, as the
    trigger does), bumpless from the landed state."""
    fc = sim.fc
    source.send(0.0)
    result, why = fc.cmd_arm(True, force=not fc.landed)
    if result != Result.ACCEPTED:
        raise RuntimeError(f"the vehicle did not arm: {why}")
    result, why = fc.cmd_set_mode(modes.Main.OFFBOARD, 0)
    if result != Result.ACCEPTED:
        raise RuntimeError(f"the vehicle did not enter offboard: {why}")
    fc.engage()


def fly_trajectory(airframe: str | Airframe, controller: str | int | None, trajectory,
                   duration_s: float | None = None, *, gains: dict | None = None,
                   base_rate_hz: int = 1000, rates: dict | None = None,
                   params: dict | None = None,
                   state0: np.ndarray | None = None, stop_on_crash: bool = True,
                   events: dict | None = None,
                   progress: Callable[[float], None] | None = None,
                   disturbances: Schedule | dict | None = None,
                   on_sim: Callable[[Simulation], None] | None = None) -> FlightLog:
    """Fly a reference trajectory in lockstep through the full flight controller.

    The one closed-loop flight of the offline experiments: ``python -m fc run/compare/
    sweep``, :func:`fc.lab.analysis.thesis_comparison`, :class:`fc.lab.Flight` and the
    closed-loop tests all fly through it (module docstring: how the reference reaches
    the vehicle). Failsafes act as on any flight; with the default parameters none
    triggers (the setpoint stream never stops, no fence, :data:`LAB_PARAMS` keeps the
    battery full), and ``params`` can turn any on.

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
    params : dict, optional
        Any other parameters (``{"GF_MAX_HOR_DIST": 50}``), set before the vehicle boots,
        over :data:`LAB_PARAMS`.
    state0 : ndarray (17,), optional
        Initial plant state; default :func:`initial_state` of the trajectory.
    stop_on_crash : bool
        Stop when the vehicle, once above 0.3 m, touches the ground again. A plant that
        diverges (:class:`sim.quadrotor.PlantDiverged`) always stops the flight. Either
        way ``log.meta["crashed"]`` says why and when.
    events : dict, optional
        ``{time_s: callable(sim) -> None}``, each run once before the first tick at or
        after ``time_s`` (e.g. ``lambda sim: sim.fc.params.set("CTRL_TYPE", 1)``, an
        in-flight controller switch). The tick at that time already sees the change.
    progress : callable(float), optional
        Called with each chunk of simulated seconds flown (e.g. ``tqdm.update``).
    disturbances : Schedule or dict, optional
        Wind, gusts, impulses, payload and motor changes, model error
        (sim/disturbances.py); a schedule that does not parse raises
        :class:`~sim.disturbances.ScheduleError` naming the field before anything flies.
    on_sim : callable(Simulation), optional
        Called with the built simulation before the first tick (to look at it, or attach
        more on a free row).

    Returns
    -------
    fc.lab.log.FlightLog
        With ``meta``: airframe, controller, trajectory, rates_hz, params (set here),
        statustext (``(t_s, severity, text)`` the flight controller sent), and
        ``crashed`` / ``failsafe`` / ``task_errors`` (runs of a vehicle task that raised)
        when they happened.

    Raises
    ------
    Exception
        What the reference trajectory raised, if it did (the flight stops there).
    """
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    if isinstance(trajectory, str):
        from fc.lab.trajectories import make_trajectory  # noqa: PLC0415

        trajectory = make_trajectory(trajectory, mass_kg=af.mass_kg,
                                     gravity_m_s2=af.gravity_m_s2)
    state = initial_state(Quadrotor(af), trajectory) if state0 is None else \
        np.array(state0, float)
    sim, changed = build_simulation(af, controller, state, gains=gains, rates=rates,
                                    params=params, base_rate_hz=base_rate_hz,
                                    disturbances=disturbances)
    table = sim.fc.params
    fc = sim.fc
    boot = boot_estimator(sim)
    t0_us = sim.scheduler.time_us  # the next tick's time: the reference's t = 0
    recorder = FlightRecorder(sim, t0_us)
    source = ReferenceSource(sim, trajectory, t0_us)
    sim.attach(recorder)
    sim.attach(source)
    messages: list[tuple[float, int, str]] = []
    fc.text_listeners.append(
        lambda sev, text: messages.append(((sim.scheduler.time_us - t0_us) * 1e-6, sev, text)))
    if on_sim is not None:
        on_sim(sim)
    start_offboard(sim, source)
    meta = {"airframe": af.name, "controller": fc.controller.name,
            "trajectory": type(trajectory).__name__,
            "rates_hz": {"base": sim.base_rate_hz,
                         **{n: int(table[n]) for n in RATE_PARAMS},
                         "flight_log": sim.scheduler.rate_hz("flight_log")},
            "params": changed, "boot_s": boot / sim.base_rate_hz,
            # what metrics need of the plant: rotor shaft power k_Q Ω³ and gravity
            "rotor_k_drag": af.k_drag, "gravity_m_s2": af.gravity_m_s2}

    duration = trajectory.duration_s if duration_s is None else float(duration_s)
    _fly(sim, meta, duration, events=events, progress=progress, stop_on_crash=stop_on_crash,
         source=source)
    meta["statustext"] = messages
    return recorder.flight_log(meta)


class _MissionEnd:
    """:func:`fly_mission`'s end: ``hold_s`` after the navigator reports the mission
    complete (``complete_s``, on the flight's clock: ``boot_s`` after the simulation's).

    A headless flight's mission completes in a Python row (the navigation row), so
    :meth:`completed` is looked at after each tick's Python rows (``after_rows``: the
    ticks between run as compiled segments) and, once the completion is known, the
    flight's last tick is known too (:meth:`end_tick`). Called (``end()``), it is the
    test after every tick that a loop without segments makes: the same ticks."""

    def __init__(self, sim: Simulation, boot_s: float, hold_s: float):
        self.sim, self.boot_s, self.hold_s = sim, boot_s, hold_s
        self.complete_s: float | None = None

    def _t_s(self, tick: int) -> float:
        return tick * self.sim.dt_s - self.boot_s  # (Simulation.time_s at ``tick``)

    def completed(self) -> bool:
        """True once, when the navigator first reports the mission complete."""
        if self.complete_s is None and self.sim.fc.navigator.mission_complete:
            self.complete_s = self._t_s(self.sim.scheduler.tick)
            return True
        return False

    def __call__(self) -> bool:
        self.completed()
        return self.complete_s is not None and \
            self._t_s(self.sim.scheduler.tick) >= self.complete_s + self.hold_s

    def end_tick(self, limit: int) -> int:
        """The first tick (from now, at most ``limit``) after which the flight ends."""
        tick = self.sim.scheduler.tick
        if self.complete_s is None:
            return limit
        while tick < limit and self._t_s(tick) < self.complete_s + self.hold_s:
            tick += 1  # (the test's own arithmetic: the tick it would stop at, exactly)
        return tick


class _Until:
    """:func:`_fly`'s stop test for :meth:`Simulation.run`: the crash (``touchdown``, a
    :class:`Touchdown`, or None) or the flight's end (``end``, a :class:`_MissionEnd`, or
    None), with the compiled parts the segments take (``watch``: the crash test, off
    without one; ``after_rows``: the mission's completion)."""

    def __init__(self, touchdown: Touchdown | None, end: _MissionEnd | None):
        self.touchdown, self.end = touchdown, end
        self.watch = touchdown.watch if touchdown is not None else np.zeros(3)  # (test off)
        self.after_rows = end.completed if end is not None else None

    def __call__(self) -> bool:
        return (self.touchdown is not None and self.touchdown()) or \
            (self.end is not None and self.end())


def _fly(sim: Simulation, meta: dict, duration_s: float, *, events: dict | None,
         progress: Callable[[float], None] | None, stop_on_crash: bool,
         source: ReferenceSource | None = None, end: _MissionEnd | None = None) -> None:
    """Tick ``sim`` for ``duration_s`` (events run on time, progress reported), stopping
    at a crash (``meta["crashed"]``) or at ``end``; the vehicle's failsafe and task
    faults go into ``meta``. Re-raises what ``source`` raised."""
    rate = sim.base_rate_hz
    t0 = sim.scheduler.tick  # the reference clock's zero (after an estimator boot)
    end_tick = t0 + int(round(duration_s * rate))
    pending = sorted(((t0 + max(0, math.ceil(t * rate - 1e-6)), i, fn)
                      for i, (t, fn) in enumerate((events or {}).items())),
                     key=lambda e: (e[0], e[1]))
    chunk = max(1, int(round(max(1.0, duration_s / 100.0) * rate))) if progress else end_tick
    # the crash check after every tick, and the end; compiled too, so a flight keeps its
    # compiled segments (fc/segment.py)
    touched_down = Touchdown(sim, AIRBORNE_M)
    until = _Until(touched_down if stop_on_crash else None, end) \
        if stop_on_crash or end is not None else None
    while sim.scheduler.tick < end_tick:
        tick = sim.scheduler.tick
        while pending and pending[0][0] <= tick:
            pending.pop(0)[2](sim)
        stop = min(end_tick, (tick // chunk + 1) * chunk, *(e[0] for e in pending[:1]))
        if end is not None:
            stop = end.end_tick(stop)
        try:
            sim.run((stop - tick) / rate, until=until)
        except PlantDiverged as exc:
            t = (sim.scheduler.tick - 1 - t0) / rate
            meta["crashed"] = f"plant diverged at t = {t:.3f} s ({exc})"
            break
        finally:
            if progress is not None:
                progress((sim.scheduler.tick - tick) / rate)
        if source is not None and source.error is not None:
            raise source.error
        if sim.stop_requested:
            break
        if stop_on_crash and touched_down():
            t = (sim.scheduler.tick - 1 - t0) / rate
            meta["crashed"] = f"hit the ground at t = {t:.3f} s"
            break
        if end is not None and end():
            break
    faults = {t.spec.name: t.errors for t in sim.scheduler.tasks if t.errors}
    if faults:  # the vehicle flew on through a task that raised (logged): say which
        meta["task_errors"] = faults
    if sim.fc.failsafe is not None:
        meta["failsafe"] = str(sim.fc.failsafe)  # the plain name: meta stays literal


def fly_mission(airframe: str | Airframe, controller: str | int | None, waypoints_ned_m,
                duration_s: float = 120.0, *, hold_s: float = 1.0, **kw) -> FlightLog:
    """Fly a mission through the vehicle's own navigator: ``waypoints_ned_m`` (NED [m],
    z < 0 up) as MAV_FRAME_LOCAL_NED NAV_WAYPOINT items, from the ground at the origin;
    armed, then MISSION mode, as a ground station starts one (the navigator takes off to
    MIS_TAKEOFF_ALT or the first waypoint's height). The flight ends ``hold_s`` after the
    navigator reports the mission complete, or at ``duration_s``. ``kw``: gains, rates,
    params, base_rate_hz, disturbances, stop_on_crash, events, progress, on_sim as
    :func:`fly_trajectory`. ``log.meta["mission_complete_s"]`` is when it completed."""
    from fc.mission import MissionItem  # noqa: PLC0415
    from fc.modes import MavCmd, MavFrame  # noqa: PLC0415

    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    points = np.asarray(waypoints_ned_m, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 1 or \
            not np.all(np.isfinite(points)):
        raise ValueError("waypoints_ned_m: one or more finite (north, east, down) points")
    on_sim, events = kw.pop("on_sim", None), kw.pop("events", None)
    progress, stop_on_crash = kw.pop("progress", None), kw.pop("stop_on_crash", True)
    sim, changed = build_simulation(af, controller, make_state(), **kw)
    fc = sim.fc
    boot = boot_estimator(sim)
    t0_us = sim.scheduler.time_us  # the next tick's time: the reference's t = 0
    recorder = FlightRecorder(sim, t0_us)
    sim.attach(recorder)
    messages: list[tuple[float, int, str]] = []
    fc.text_listeners.append(
        lambda sev, text: messages.append(((sim.scheduler.time_us - t0_us) * 1e-6, sev, text)))
    fc.mission.replace([MissionItem(seq=i, frame=MavFrame.LOCAL_NED,
                                    command=MavCmd.NAV_WAYPOINT, x=round(n * 1e4),
                                    y=round(e * 1e4), z=float(d))
                        for i, (n, e, d) in enumerate(points)])
    if on_sim is not None:
        on_sim(sim)
    for result, why in (fc.cmd_arm(True), fc.cmd_mission_start()):
        if result != Result.ACCEPTED:
            raise RuntimeError(f"the vehicle refused the mission: {why}")
    meta = {"airframe": af.name, "controller": fc.controller.name, "trajectory": "mission",
            "waypoints_ned_m": points.tolist(),
            "rates_hz": {"base": sim.base_rate_hz,
                         **{n: int(fc.params[n]) for n in RATE_PARAMS},
                         "flight_log": sim.scheduler.rate_hz("flight_log")},
            "params": changed, "boot_s": boot / sim.base_rate_hz,
            "rotor_k_drag": af.k_drag, "gravity_m_s2": af.gravity_m_s2}
    end = _MissionEnd(sim, meta["boot_s"], hold_s)
    _fly(sim, meta, duration_s, events=events, progress=progress,
         stop_on_crash=stop_on_crash, end=end)
    if end.complete_s is not None:
        meta["mission_complete_s"] = end.complete_s
    meta["statustext"] = messages
    return recorder.flight_log(meta)
