"""The flight controller: task functions, arming, flight modes, failsafes, commands.

A plain object with no I/O. The runner (fc/runner.py) gives it a ``sensor_source`` (the
plant's state, i.e. a perfect state estimate, as PX4 SITL with a ground-truth estimator) and
binds its ``task_*`` methods into the scheduler (fc/tasks.py); the MAVLink endpoint calls the
``cmd_*`` methods and reads the telemetry attributes. Everything it decides is in simulated
time (``time_us``) except the link-freshness timeouts (offboard stream, ground-station
heartbeat), which concern a remote program and so are measured on the wall clock.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from fc import failures, modes
from fc.control import CONTROLLERS, make_controller, switch_controller
from fc.control.setpoint import ControlOutput, Setpoint, SetpointError
from fc.estimator import Estimator
from fc.fence import areas_from_items, inside_fence
from fc.geo import LocalFrame
from fc.hold_integral import XYIntegral
from fc.manual import Sticks
from fc.mission import MissionStore
from fc.mixer import Mixer
from fc.modes import Failsafe, Landed, Result, Severity
from fc.navigator import Navigator
from fc.params import GAIN_PREFIX, ParamError, ParamStore, build_specs, gain_param
from sim import quat
from sim.layout import STATE
from sim.quadrotor import POS, QUAT, RATE, ROTOR, VEL, make_state

#: PX4 SITL's default home (Zurich, the PX4 team's field), as lat, lon, alt AMSL
DEFAULT_HOME = (47.397742, 8.545594, 488.0)

#: a setpoint younger than this is "fresh" when entering offboard [s wall] (PX4: 0.5 s)
OFFBOARD_FRESH_S = 0.5

#: idle rotor speed when armed on the ground, as a fraction of hover speed (~12 % of the
#: hover thrust: the props turn visibly, the vehicle stays put)
IDLE_FRACTION_OF_HOVER = 0.35

#: land detector (PX4's land_detector in spirit): on the ground means below this height
#: [m] and slower than this [m/s] on every axis, with the law asking less than this
#: fraction of the weight (so a vehicle about to lift off is not "landed")
LANDED_ALT_M, LANDED_SPEED_M_S, LANDED_THRUST_FRACTION = 0.05, 0.3, 0.9
#: height above which a landed vehicle counts as in the air again [m]
AIRBORNE_ALT_M = 0.1

#: failsafe actions that are not a mode: a warning only, and motors off in the air (PX4's
#: Terminate and Disarm are the same for a multicopter without a parachute)
WARN, TERMINATE = "warn", "terminate"
#: parameter value -> action, as PX4's commander/failsafe/failsafe.cpp reads them
#: (COM_OBL_RC_ACT 0..2 are Position/Altitude/Stabilized, which need stick input: without
#: it PX4 falls back to Hold; with live sticks they fly the stick mode, _check_failsafes)
OFFBOARD_LOSS_ACTIONS = {0: modes.HOLD, 1: modes.HOLD, 2: modes.HOLD, 3: modes.RTL,
                         4: modes.LAND, 5: modes.HOLD, 6: TERMINATE, 7: TERMINATE}
LINK_LOSS_ACTIONS = {1: modes.HOLD, 2: modes.RTL, 3: modes.LAND, 5: TERMINATE, 6: TERMINATE}
#: NAV_RCL_ACT 1-6 mean what NAV_DLL_ACT's do; its 7 "Hold mode (no failsafe)" is Hold as a
#: plain mode change, in the stick modes only (_check_failsafes)
MANUAL_LOSS_ACTIONS = LINK_LOSS_ACTIONS
#: PX4 commander: Position/Altitude refuse to arm with the throttle above centre (stick
#: 2 z - 1 > 0.2); the climb-rate modes would otherwise climb at once
THROTTLE_ABOVE_CENTRE = 0.2
#: PX4 commander: the modes where the throttle is the thrust (Manual, Stabilized, Acro)
#: arm only with the throttle low (stick 2 z - 1 < -0.8, ``_is_throttle_low``)
THROTTLE_LOW = -0.8
#: COM_RCL_EXCEPT bits and the modes each exempts from the manual control loss failsafe
RCL_EXCEPT_MODES = ((1, (modes.MISSION,)),
                    (2, (modes.HOLD, modes.TAKEOFF, modes.LAND, modes.RTL)),
                    (4, (modes.OFFBOARD,)))
GEOFENCE_ACTIONS = {1: WARN, 2: modes.HOLD, 3: modes.RTL, 4: TERMINATE, 5: modes.LAND}

#: sticks at rest (throttle centred): what the manual modes fly without input
CENTRED = Sticks()

#: the estimate's height (NED down) and velocity, what the land detector reads
_Z_TO_VEL = slice(STATE.pos_ned_m + 2, STATE.vel_ned_m_s + 3)


def _zero_output() -> ControlOutput:
    return ControlOutput(0.0, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))


class FlightController:
    """The autopilot of one vehicle.

    Parameters
    ----------
    airframe : sim.airframe.Airframe
        What the controller and mixer are tuned for (mass, inertia, rotor geometry).
    params : ParamStore, optional
        The parameter table in force (default: the declared defaults for this airframe).
    home : (lat_deg, lon_deg, alt_amsl_m)
        Geodetic origin of the local NED frame.
    base_rate_hz : int
        The base tick rate; set by the runner with :meth:`attach_scheduler`.
    wall_clock : callable() -> float
        Monotonic wall clock [s] for link timeouts.
    """

    def __init__(self, airframe, params: ParamStore | None = None, home=DEFAULT_HOME,
                 wall_clock: Callable[[], float] = time.monotonic):
        self.airframe = airframe
        self.params = params if params is not None else ParamStore(build_specs(airframe))
        self.params.add_validator(self._validate_param)
        self.wall_clock = wall_clock
        self.sysid = int(self.params["MAV_SYS_ID"])
        self.compid = int(self.params["MAV_COMP_ID"])
        self.geo = LocalFrame(*home)
        self.home = self.geo.home
        self.mission = MissionStore()
        # geofence areas and rally points (mission types 1, 2), verbatim, and the fence
        # areas in local NED, rebuilt on each upload (fc/fence.py)
        self.fence = MissionStore()
        self.rally = MissionStore()
        self.fence_areas: tuple = ()
        self.fence.listeners.append(self._on_fence)
        self.events: deque = deque(maxlen=512)
        self.text_listeners: list[Callable[[int, str], None]] = []  # e.g. the flight log
        self.sensor_source: Callable[[], np.ndarray] | None = None
        #: the plant's true state (SIMSTATE, simulators' "truth"); None: the estimate
        self.truth_source: Callable[[], np.ndarray] | None = None
        # the state the laws fly on (the runner sets it; None: the plant's state is set
        # directly)
        self.estimator: Estimator | None = None
        #: the world's side of failure injection (runner): (unit, type, instance) -> None
        self.failure_sink: Callable[[int, int, int], None] | None = None
        self.link_blocked = False  # MAVLink signal failure injected (fc/failures.py)
        #: the plant's true specific force FRD [m/s^2] for SIM_STATE (runner)
        self.truth_accel_source: Callable[[], np.ndarray] | None = None
        self.battery_source: Callable[[], tuple[float, float, float]] | None = None
        #: the estimator's wind, NED [m/s] and its horizontal/vertical variance [m²/s²];
        #: the runner gives the plant's true wind (variance 0), as the truth estimator
        self.wind_source: Callable[[], tuple[np.ndarray, float, float]] | None = None
        self.scheduler = None
        self.base_rate_hz = 1000
        self.time_us = 0

        self.est = make_state()
        self.armed = False
        self.px4_mode: modes.Mode = modes.HOLD
        #: the ground identity's own number for the current mode (ArduCopter's GUIDED and
        #: BRAKE both fly HOLD), set with the mode by whoever asked for it and cleared when
        #: the flight controller changes mode by itself; None: the identity's default name
        #: for ``px4_mode`` (fc/mavlink/dialect.py)
        self.mode_label: int | None = None
        #: say "Mode HOLD" on each change (PX4 does; ArduCopter's ground shows the mode
        #: from HEARTBEAT, and PX4's names would be wrong there)
        self.announce_modes = True
        self.landed = True
        self.landed_state = Landed.ON_GROUND
        self.controller_active = False  # the control laws fly the vehicle (else idle/off)
        self.arm_time_us = 0
        self.land_time_us: int | None = None
        self.failsafe: Failsafe | None = None

        self._controllers: dict[int, object] = {}
        self.controller = self._get_controller(int(self.params["CTRL_TYPE"]))
        self.mixer = Mixer(airframe)
        self.setpoint = Setpoint()
        #: horizontal position-error integral on the EKF (fc/hold_integral.py)
        self.xy_integral = XYIntegral()
        self.output = _zero_output()
        self.rotor_cmd_rad_s = np.zeros(4)
        self.saturated = False
        #: since when the mixer has saturated without a break [µs]; None: not saturated
        self.saturated_since_us: int | None = None
        self.saturation_reported = False  # the STATUSTEXT of this saturation went out
        self._last_ctrl_text: str | None = None
        self.idle_rad_s = max(airframe.rotor_speed_min_rad_s,
                              IDLE_FRACTION_OF_HOVER * airframe.hover_rotor_speed_rad_s)
        self.max_thrust_n = airframe.max_thrust_n

        self.offboard_sp: Setpoint | None = None
        self.offboard_wall_s = -math.inf
        #: the latest offboard rotor command [rad/s] (set_rotor_command); it and
        #: ``offboard_sp`` are never both set: the latest offboard input wins
        self.offboard_rotor_cmd: np.ndarray | None = None
        #: rotor speeds [rad/s] the motors task applies as they are, bypassing the laws
        #: and the mixer (offboard rotor commands); None whenever it is not in use, so
        #: ``direct_rotor_cmd is not None`` tells that the control laws are not flying
        self.direct_rotor_cmd: np.ndarray | None = None
        #: the latest MANUAL_CONTROL (fc.manual.Sticks) and when it came [s wall]
        self.sticks: Sticks | None = None
        self.sticks_wall_s = -math.inf
        #: the loss of the sticks was acted on (NAV_RCL_ACT), until they come back
        self.sticks_loss_handled = False
        self.gcs_seen_wall_s: float | None = None
        self.navigator = Navigator(self)
        self.params.subscribe(None, self._on_param)

    # -- wiring ------------------------------------------------------------------------
    def attach_scheduler(self, scheduler) -> None:
        self.scheduler = scheduler
        self.base_rate_hz = scheduler.base_rate_hz

    def _get_controller(self, index: int):
        if index not in self._controllers:
            entry = CONTROLLERS[index]
            gains = {key: float(self.params[gain_param(entry.name, key)])
                     for key, *_ in entry.factory.GAIN_SPECS}
            self._controllers[index] = make_controller(index, self.airframe, gains)
            self._set_position_period(self._controllers[index])
        return self._controllers[index]

    def _set_position_period(self, controller) -> None:
        """A law that differences its position targets (the quaternion law's q_d rate
        feed-forward) is told the position loop's period."""
        if hasattr(controller, "position_period_s"):
            controller.position_period_s = 1.0 / float(self.params["FC_POS_RATE"])

    def _validate_param(self, name: str, value) -> str | None:
        if name in ("FC_ATT_RATE", "FC_POS_RATE", "FC_NAV_RATE"):
            if self.base_rate_hz % int(value):
                return f"{value} Hz does not divide the base rate {self.base_rate_hz} Hz"
        return None

    def _on_param(self, name: str, value) -> None:
        """Push a changed parameter into the module that uses it (PX4's pattern)."""
        if name == "CTRL_TYPE":
            self.select_controller(int(value))
        elif name.startswith(tuple(GAIN_PREFIX.values())):
            for index, entry in CONTROLLERS.items():
                prefix = GAIN_PREFIX[entry.name]
                if name.startswith(prefix) and index in self._controllers:
                    self._controllers[index].set_gains({name[len(prefix):].lower(): value})
        elif self.scheduler is not None:
            if name == "FC_POS_RATE":
                for controller in self._controllers.values():
                    self._set_position_period(controller)
            task = {"FC_ATT_RATE": ("attitude", "motors"),
                    "FC_POS_RATE": ("setpoint_source", "position"),
                    "FC_NAV_RATE": ("navigation",)}.get(name, ())
            for t in task:
                self.scheduler.set_rate(t, float(value))

    def warm_up(self) -> None:
        """Load the compiled kernels of the selected law and the mixer now, on scratch
        instances, so the first takeoff does not stall a tick for ~10 ms loading them."""
        index = int(self.params["CTRL_TYPE"])
        scratch = make_controller(index, self.airframe, self.controller.gains)
        hover = make_state(pos_ned_m=(0.0, 0.0, -5.0),
                           rotor_rad_s=(self.airframe.hover_rotor_speed_rad_s,) * 4)
        out = scratch.update(hover, Setpoint(pos_ned_m=np.array([0.0, 0.0, -5.0]),
                                             yaw_rad=0.0))
        Mixer(self.airframe).mix(out.thrust_n, out.torque_frd_nm)

    def select_controller(self, index: int) -> None:
        """Switch the control law, in flight too: the new one starts from the current state."""
        new = self._get_controller(index)
        if new is self.controller:
            return
        self.controller = switch_controller(self.controller, new, self.est,
                                            self.setpoint if self.controller_active else None)
        self.statustext(Severity.INFO, f"Controller: {new.name}")

    # -- telemetry views ---------------------------------------------------------------
    @property
    def pos_ned_m(self) -> np.ndarray:
        return self.est[POS]

    @property
    def vel_ned_m_s(self) -> np.ndarray:
        return self.est[VEL]

    @property
    def quat(self) -> np.ndarray:
        return self.est[QUAT]

    @property
    def rate_frd_rad_s(self) -> np.ndarray:
        return self.est[RATE]

    @property
    def rotor_rad_s(self) -> np.ndarray:
        return self.est[ROTOR]

    @property
    def euler_rad(self) -> np.ndarray:
        return quat.to_euler(self.est[QUAT])

    @property
    def accel_frd_m_s2(self) -> np.ndarray:
        """Specific force as an accelerometer reads it (thrust only; on the ground: -g)."""
        if self.landed:
            return quat.rotate_inverse(self.est[QUAT],
                                       np.array([0.0, 0.0, -self.airframe.gravity_m_s2]))
        return np.array([0.0, 0.0, -self.output.thrust_n / self.airframe.mass_kg])

    @property
    def battery_capacity_mah(self) -> float:
        return float((self.airframe.battery or {}).get("capacity_mah", 5000.0))

    def truth(self) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
        """The plant's attitude, body rates and geodetic position (SIMSTATE's truth)."""
        state = self.truth_source() if self.truth_source is not None else self.est
        return state[QUAT], state[RATE], self.geo.to_geodetic(state[POS])

    def sim_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The plant's state and true specific force (SIM_STATE; evaluation, not flight)."""
        if self.truth_source is None or self.truth_accel_source is None:
            return self.est, self.accel_frd_m_s2
        return self.truth_source(), self.truth_accel_source()

    def geodetic_of(self, pos_ned_m) -> tuple[float, float, float]:
        return self.geo.to_geodetic(np.asarray(pos_ned_m, float))

    def geodetic(self) -> tuple[float, float, float]:
        return self.geo.to_geodetic(self.est[POS])

    @property
    def wind_estimate(self) -> tuple[np.ndarray, float, float]:
        """Wind NED [m/s] (the air's velocity), horizontal and vertical variance [m²/s²]
        for WIND_COV; no source: zero wind of unknown (NaN) variance."""
        if self.wind_source is None:
            return np.zeros(3), math.nan, math.nan
        return self.wind_source()

    @property
    def battery(self) -> tuple[float, float, float]:
        if self.battery_source is None:
            return (16.8, 0.0, 1.0)
        return self.battery_source()

    def actuator_outputs(self) -> np.ndarray:
        """Rotor commands normalised to 0..1 of the maximum rotor speed."""
        return self.rotor_cmd_rad_s / self.airframe.rotor_speed_max_rad_s

    def thrust_from_normalized(self, thrust01: float) -> float:
        """Offboard/attitude thrust 0..1 (MAVLink) -> collective thrust [N], linear in thrust."""
        return float(min(max(thrust01, 0.0), 1.0)) * self.max_thrust_n

    @property
    def system_status(self) -> int:
        if self.failsafe is not None and self.armed:
            return modes.State.CRITICAL
        return modes.State.ACTIVE if self.armed else modes.State.STANDBY

    @property
    def mission_state(self) -> int:
        return self.navigator.mission_state

    def mission_status_inputs(self) -> tuple:
        """What MISSION_CURRENT's fields are computed from (the mission's current item and
        size, the navigator's progress flags, the mode and the mode's label, which the
        ArduCopter identity reports), as a tuple cheap to compare: the link's 20 ms change
        check computes the fields only when this changed."""
        nav, mission = self.navigator, self.mission
        return (mission.current_seq, len(mission.items), nav._mission_complete,
                nav._mission_started, self.px4_mode, self.mode_label)

    @property
    def mission_seq_reached(self) -> int:
        return self.navigator.seq_reached

    @property
    def load_percent(self) -> float:
        return self.scheduler.load_percent if self.scheduler is not None else 0.0

    def timing_report(self) -> dict[str, float]:
        """Loop timing for the ground (NAMED_VALUE_FLOAT T_*): load, lateness and run-time
        percentiles of the window since the previous report; slips and overruns counted
        since boot (the ground differences them over its own window)."""
        if self.scheduler is None:
            return {}
        w = self.scheduler.window(tasks=("attitude", "position"))
        out = {"load_pct": w["load_pct"], "slips": float(w["slipped_ticks"]),
               "overruns": float(w["overruns"]), "late_p99_us": w["lateness"]["p99_us"],
               "late_max_us": w["lateness"]["max_us"], "tick_p99_us": w["tick"]["p99_us"],
               "tick_max_us": w["tick"]["max_us"]}
        for name in ("attitude", "position"):
            if name in w["tasks"]:
                out[f"{name[:3]}_p99_us"] = w["tasks"][name]["p99_us"]
        return out

    def statustext(self, severity: int, text: str) -> None:
        self.events.append(("statustext", int(severity), text))
        for fn in self.text_listeners:
            fn(int(severity), text)

    # -- tasks (bound into the scheduler by fc/tasks.py) ----------------------------------
    def task_sensors(self) -> None:
        if self.scheduler is not None:
            self.time_us = self.scheduler.time_us
        if self.estimator is not None:
            self.est = self.estimator.update(self.time_us)
        elif self.sensor_source is not None:
            # the plant's step is pure (a new array each tick), so the estimate can be the
            # state itself, read-only here, without a copy
            self.est = self.sensor_source()

    def task_attitude(self) -> None:
        if self.controller_active:
            self.output = self.controller.update_attitude(self.est)

    def task_motors(self) -> None:
        if not self.armed:
            self.rotor_cmd_rad_s[:] = 0.0
            self.saturated = False
        elif self.direct_rotor_cmd is not None:
            # the commanded rotor speeds as they are; the output is what they produce
            # (A Ω², for telemetry and the land detector)
            self.rotor_cmd_rad_s[:] = self.direct_rotor_cmd
            self.saturated = False
            wrench = self.airframe.allocation_matrix @ (self.direct_rotor_cmd ** 2)
            self.output = ControlOutput(float(wrench[0]), wrench[1:4], self.est[QUAT].copy())
        elif not self.controller_active:
            self.rotor_cmd_rad_s[:] = self.idle_rad_s
            self.saturated = False
        else:
            out = self.output
            self.saturated = self.mixer.mix_into(out.thrust_n, out.torque_frd_nm,
                                                 self.rotor_cmd_rad_s)

    def _update_direct_rotor_cmd(self) -> None:
        """Offboard rotor commands take the motors from the laws while they are the latest
        offboard input, in OFFBOARD, armed; stale ones keep flying until the offboard loss
        failsafe (COM_OF_LOSS_T) leaves OFFBOARD, but on the ground they stop at once (the
        failsafes act in the air only). Handing back engages the laws at once, bumpless
        (from the rotors' thrust and the attitude now)."""
        cmd = self.offboard_rotor_cmd if self.armed and self.px4_mode == modes.OFFBOARD \
            else None
        if cmd is not None and self.landed and \
                self.wall_clock() - self.offboard_wall_s > self.params["COM_OF_LOSS_T"]:
            cmd = None
        if cmd is not None:
            self.controller_active = False
        elif self.direct_rotor_cmd is not None and not self.landed and self.armed:
            self.engage()
        self.direct_rotor_cmd = cmd

    def task_position(self) -> None:
        if self.offboard_rotor_cmd is not None or self.direct_rotor_cmd is not None:
            self._update_direct_rotor_cmd()  # (a no-op without rotor commands)
        if self.px4_mode == modes.OFFBOARD and self.offboard_sp is not None:
            # the latest offboard setpoint, at the position rate (PX4's mc_pos_control
            # takes trajectory_setpoint each step; the navigator only starts the law)
            self.setpoint = self.offboard_sp
        if self.controller_active:
            sp = self.setpoint
            if self.estimator is not None and self.estimator.ekf is not None:
                # the EKF's tilt/accel-bias ambiguity: a setpoint correction, off on truth
                sp = self.xy_integral.apply(sp, self.est[POS], self.params["FC_XY_POS_I"],
                                            1.0 / self.params["FC_POS_RATE"], self.saturated)
            try:
                self.controller.update_position(self.est, sp)
            except SetpointError as exc:
                # cannot happen with validated inputs; if it does, hold here rather than
                # fly a stale target, and say why
                self.statustext(Severity.ERROR, f"Setpoint refused: {exc}"[:50])
                self.setpoint = Setpoint(pos_ned_m=self.est[POS].copy(), vel_ned_m_s=np.zeros(3),
                                         yaw_rad=float(self.euler_rad[2]))
                self._set_mode(modes.HOLD)

    def observe(self) -> None:
        """Read the sensors and run the land detector once, outside the table: before the
        first tick, so the vehicle knows whether it starts on the ground or in the air."""
        self.task_sensors()
        self._detect_landing()

    def engage(self) -> None:
        """Let the control laws fly the vehicle; bumpless: a law that was not flying starts
        from the current state (attitude, rotor thrust, heading held until its setpoint)."""
        if not self.controller_active:
            self.controller.reset(self.est)
            self.xy_integral.reset()
            self.controller_active = True

    def task_navigation(self) -> None:
        self._detect_landing()
        self._check_failsafes()
        self.navigator.update()
        self._report_control_health()
        self._auto_disarm()

    #: saturation lasting this long is reported to the ground [µs]
    SATURATION_REPORT_US = 500_000

    def _report_control_health(self) -> None:
        """STATUSTEXT when the controller reports a condition (Euler singularity) or the
        motors stay saturated: once at onset, once when it clears."""
        text = self.controller.status_text
        if text and text != self._last_ctrl_text:
            self.statustext(Severity.WARNING, text)
        self._last_ctrl_text = text
        if self.saturated:
            if self.saturated_since_us is None:
                self.saturated_since_us = self.time_us
            elif not self.saturation_reported and \
                    self.time_us - self.saturated_since_us >= self.SATURATION_REPORT_US:
                self.statustext(Severity.WARNING, "Motors saturated: thrust/torque limited")
                self.saturation_reported = True  # wait for it to clear
        elif self.saturated_since_us is not None:
            if self.saturation_reported:
                self.statustext(Severity.INFO, "Motor saturation cleared")
            self.saturated_since_us = None
            self.saturation_reported = False

    # -- land detector, auto-disarm ------------------------------------------------------
    def _detect_landing(self) -> None:
        z, vx, vy, vz = self.est[_Z_TO_VEL].tolist()
        alt_m = -z
        est = self.estimator
        # an estimated height is only known to its uncertainty (3 sigma; 0 on truth)
        alt_tol_m = LANDED_ALT_M + 3.0 * (0.0 if est is None else est.height_sd_m)
        on_ground = alt_m < alt_tol_m
        if on_ground:  # (the speed only near the ground: in the air the height decides)
            if est is not None and not est.gps_ok(self.time_us):
                # no horizontal velocity reference (GPS lost): judge by the vertical speed
                # only, as PX4's land detector when v_xy is not valid
                speed = abs(vz)
            else:
                speed = max(abs(vx), abs(vy), abs(vz))
            on_ground = speed < LANDED_SPEED_M_S
        if (self.controller_active or self.direct_rotor_cmd is not None) and on_ground:
            # touching the ground counts as landed only when the law is not trying to climb
            on_ground = self.output.thrust_n < LANDED_THRUST_FRACTION * self.airframe.mass_kg * \
                self.airframe.gravity_m_s2 and self.navigator.wants_ground()
        if on_ground and not self.landed:
            self.landed = True
            self.land_time_us = self.time_us
            self.controller_active = False
            self.statustext(Severity.INFO, "Landing detected")
            self.navigator.on_landed()
        elif not on_ground and self.landed and alt_m > AIRBORNE_ALT_M:
            self.landed = False
            self.land_time_us = None
        if self.landed:
            self.landed_state = Landed.ON_GROUND
        elif self.navigator.landing:
            self.landed_state = Landed.LANDING
        elif self.px4_mode == modes.TAKEOFF:
            self.landed_state = Landed.TAKEOFF
        else:
            self.landed_state = Landed.IN_AIR

    def _auto_disarm(self) -> None:
        if not self.armed or not self.landed or self.controller_active or \
                self.direct_rotor_cmd is not None:
            return
        since_land = self.params["COM_DISARM_LAND"]
        preflight = self.params["COM_DISARM_PRFLT"]
        t = self.time_us
        if self.land_time_us is not None and since_land >= 0 and \
                t - self.land_time_us >= since_land * 1e6:
            self._disarm("auto-disarm after landing")
        elif self.land_time_us is None and preflight >= 0 and \
                t - self.arm_time_us >= preflight * 1e6:
            self._disarm("auto-disarm: no takeoff")

    # -- failsafes -----------------------------------------------------------------------
    def _check_failsafes(self) -> None:
        if not self.armed or self.landed:
            return
        now = self.wall_clock()
        mode = self.px4_mode
        p = self.params.values
        # offboard stream lost (COM_OBL_RC_ACT); PX4 falls back Position -> Altitude ->
        # Stabilized -> Hold when a manual mode cannot run: the stick modes run with live
        # sticks
        if mode == modes.OFFBOARD and now - self.offboard_wall_s > p["COM_OF_LOSS_T"]:
            act = int(p["COM_OBL_RC_ACT"])
            action = (modes.POSITION, modes.ALTITUDE, modes.STABILIZED)[act] \
                if act in (0, 1, 2) and self.sticks_live(now) else OFFBOARD_LOSS_ACTIONS[act]
            self._failsafe_action("offboard setpoints lost", Failsafe.OFFBOARD_LOSS, action)
        # ground-station link lost (only once a ground station was seen)
        if self.gcs_seen_wall_s is not None and now - self.gcs_seen_wall_s > p["COM_DL_LOSS_T"]:
            action = LINK_LOSS_ACTIONS.get(int(p["NAV_DLL_ACT"]))
            if action is not None and self.failsafe is not Failsafe.LINK_LOSS:
                self._failsafe_action("ground-station link lost", Failsafe.LINK_LOSS, action)
        # manual control lost (only once sticks were seen), except in the modes
        # COM_RCL_EXCEPT names (checked each tick: leaving such a mode acts then)
        if self.sticks is not None and not self.sticks_live(now) and \
                not self.sticks_loss_handled and mode not in (modes.RTL, modes.LAND) and \
                not self._rcl_exempt(mode):
            self.sticks_loss_handled = True  # once per loss
            act = int(p["NAV_RCL_ACT"])
            if act == 7:
                if mode in modes.STICK_MODES:
                    self.statustext(Severity.WARNING, "Manual control lost, switching to Hold")
                    self._set_mode(modes.HOLD)
            else:
                self._failsafe_action("manual control lost", Failsafe.MANUAL_LOSS,
                                      MANUAL_LOSS_ACTIONS[act])
        # battery: a warning at BAT_LOW_THR; COM_LOW_BAT_ACT acts at critical and emergency
        # (the source called directly: the ``battery`` property's default is for no source)
        remaining = self.battery_source()[2] if self.battery_source is not None else 1.0
        if remaining <= p["BAT_EMERGEN_THR"]:
            if self.failsafe is not Failsafe.BATTERY_EMERGENCY:
                act = int(p["COM_LOW_BAT_ACT"])
                self._failsafe_action("battery emergency", Failsafe.BATTERY_EMERGENCY,
                                      modes.LAND if act in (2, 3) else WARN)
        elif remaining <= p["BAT_CRIT_THR"]:
            if self.failsafe not in (Failsafe.BATTERY_CRITICAL, Failsafe.BATTERY_EMERGENCY):
                act = int(p["COM_LOW_BAT_ACT"])
                self._failsafe_action("battery critical", Failsafe.BATTERY_CRITICAL,
                                      {2: modes.LAND, 3: modes.RTL}.get(act, WARN))
        elif remaining <= p["BAT_LOW_THR"] and self.failsafe is None:
            self._failsafe_action("battery low", Failsafe.BATTERY_LOW, WARN)
        # geofence (nothing to check without a limit or a fence: the default)
        hor, ver = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
        if hor > 0 or ver > 0 or self.fence_areas:
            x, y, z = self.est[POS].tolist()
            breach = (hor > 0 and math.hypot(x, y) > hor) or (ver > 0 and -z > ver) or \
                (self.fence_areas and not inside_fence(self.fence_areas, x, y))
            if breach and self.failsafe is not Failsafe.GEOFENCE \
                    and mode not in (modes.RTL, modes.LAND):
                action = GEOFENCE_ACTIONS.get(int(p["GF_ACTION"]))
                if action is not None:
                    self._failsafe_action("geofence breached", Failsafe.GEOFENCE, action)
        self._check_estimator_failsafes()

    def _rcl_exempt(self, mode) -> bool:
        """Whether COM_RCL_EXCEPT exempts ``mode`` from the manual-control-loss failsafe."""
        except_bits = int(self.params["COM_RCL_EXCEPT"])
        return any(except_bits & bit and mode in names for bit, names in RCL_EXCEPT_MODES)

    def _on_fence(self, items) -> None:
        self.fence_areas = areas_from_items(items, self.geo)

    def _failsafe_action(self, why: str, kind: Failsafe, action) -> None:
        """Do a failsafe action: WARN, TERMINATE (motors off, in the air too) or a mode."""
        self.failsafe = kind
        if action == WARN:
            self.statustext(Severity.WARNING, why[0].upper() + why[1:])
        elif action == TERMINATE:
            self.statustext(Severity.EMERGENCY, f"Failsafe: {why}, flight termination")
            self._disarm(f"flight termination: {why}")
        else:
            self._enter_failsafe(why, action, kind)

    def _check_estimator_failsafes(self) -> None:
        """GPS lost -> Land on dead reckoning; the EKF diverged (uncertainty beyond use) ->
        Land; the estimate lost (GPS and baro both far from it, or not finite) -> flight
        termination, since flying on it is a fly-away (PX4: navigation failure; there is
        no pilot to take over in an altitude mode)."""
        est = self.estimator
        if est is None:
            return
        if est.diverged:
            if est.lost or not np.isfinite(self.est).all():  # flying on it would fly away
                self.statustext(Severity.EMERGENCY, "Failsafe: estimate lost, terminating")
                self._disarm("flight termination: estimate lost")
            elif self.failsafe is not Failsafe.ESTIMATOR:
                self._enter_failsafe("estimator diverged", modes.LAND, Failsafe.ESTIMATOR)
        elif not est.gps_ok(self.time_us) and self.failsafe not in (Failsafe.GPS_LOSS,
                                                                    Failsafe.ESTIMATOR):
            self._enter_failsafe("GPS lost", modes.LAND, Failsafe.GPS_LOSS)

    def cmd_inject_failure(self, unit: float, ftype: float, instance: float
                           ) -> tuple[int, str]:
        """MAV_CMD_INJECT_FAILURE (fc/failures.py): validated, then applied to the world."""
        have_sensors = self.estimator is not None and self.estimator.sensors is not None
        result, reason, what = failures.check(unit, ftype, instance,
                                              bool(self.params["SYS_FAILURE_EN"]), have_sensors)
        if what is None:
            return result, reason
        u, t, i = what
        if u == failures.M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL:
            self.link_blocked = t != failures.M.FAILURE_TYPE_OK
        elif self.failure_sink is None:
            return Result.UNSUPPORTED, "INJECT_FAILURE: no simulated world to break"
        else:
            self.failure_sink(u, t, i)
        self.statustext(Severity.WARNING if t else Severity.INFO, failures.describe(u, t, i))
        return Result.ACCEPTED, ""

    def _enter_failsafe(self, why: str, mode: modes.Mode, kind: Failsafe) -> None:
        self.failsafe = kind
        self.statustext(Severity.CRITICAL, f"Failsafe: {why}, {modes.mode_name(mode)}")
        self._set_mode(mode)

    def on_gcs_heartbeat(self, sysid: int, compid: int) -> None:
        self.gcs_seen_wall_s = self.wall_clock()
        if self.failsafe is Failsafe.LINK_LOSS:
            self.failsafe = None
            self.statustext(Severity.INFO, "Ground-station link regained")

    # -- arming ----------------------------------------------------------------------------
    def prearm_ok(self) -> tuple[bool, str]:
        if not np.isfinite(self.est).all():
            return False, "state estimate not finite"
        why = self.estimator.preflight() if self.estimator is not None else None
        if why is not None:
            return False, f"Preflight Fail: {why}"
        if not self.landed:
            return False, "not landed"
        _, _, remaining = self.battery
        if remaining <= self.params["BAT_CRIT_THR"]:
            return False, "battery critical"
        if self.px4_mode[0] in modes.NEEDS_MANUAL_CONTROL:
            if not self.sticks_live():
                return False, "mode needs manual control input"
            if 2.0 * self.sticks.z - 1.0 >= THROTTLE_LOW:
                return False, "high throttle"  # PX4's words
        if self.px4_mode == modes.MISSION and len(self.mission) == 0:
            return False, "no mission"
        if self.px4_mode in (modes.POSITION, modes.ALTITUDE) and \
                2.0 * self.current_sticks().z - 1.0 > THROTTLE_ABOVE_CENTRE:
            return False, "throttle above center"  # PX4's words
        x, y = self.est[0], self.est[1]
        if self.fence_areas and int(self.params["GF_ACTION"]) != 0 and \
                not inside_fence(self.fence_areas, float(x), float(y)):
            return False, "vehicle outside geofence"  # PX4's arming check
        return True, ""

    def cmd_arm(self, arm: bool, force: bool = False) -> tuple[int, str]:
        if arm:
            if self.armed:
                return Result.ACCEPTED, ""
            ok, why = self.prearm_ok()
            if not ok and not force:
                # PX4 words an estimator/sensor refusal "Preflight Fail: ..."
                return Result.DENIED, why if why.startswith("Preflight") else \
                    f"Arming denied: {why}"
            if not self.landed and not force:
                return Result.DENIED, "Arming denied: in air"
            self.armed = True
            self.arm_time_us = self.time_us
            self.land_time_us = None
            self.failsafe = None
            self.statustext(Severity.INFO, "Armed")
            self.navigator.on_armed()
            return Result.ACCEPTED, ""
        if not self.armed:
            return Result.ACCEPTED, ""
        if not self.landed and not force:
            return Result.DENIED, "Disarming denied: in air (use force)"
        self._disarm("disarmed by command")
        return Result.ACCEPTED, ""

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.controller_active = False
        self.direct_rotor_cmd = None
        self.rotor_cmd_rad_s[:] = 0.0
        self.output = _zero_output()
        self.statustext(Severity.INFO, f"Disarmed ({why})")
        self.navigator.on_disarmed()

    # -- modes -----------------------------------------------------------------------------
    def _set_mode(self, mode: modes.Mode, label: int | None = None) -> None:
        old = self.px4_mode
        self.px4_mode = (int(mode[0]), int(mode[1]))
        self.mode_label = label
        if self.px4_mode != modes.OFFBOARD:
            self.direct_rotor_cmd = None  # the new mode's script engages the laws
        if old != self.px4_mode:
            if self.announce_modes:
                self.statustext(Severity.INFO, f"Mode {modes.mode_name(self.px4_mode)}")
        self.navigator.on_mode(self.px4_mode)

    def cmd_set_mode(self, main: int, sub: int, label: int | None = None) -> tuple[int, str]:
        """Enter PX4 mode (main, sub); ``label``: the ground identity's name for it."""
        main, sub = int(main), int(sub)
        if main != modes.Main.AUTO:
            sub = 0
        if main in modes.NEEDS_MANUAL_CONTROL and not self.sticks_live():
            return Result.DENIED, f"{modes.mode_name((main, 0))} needs an RC/manual input"
        if main == modes.Main.AUTO and sub in (modes.Auto.NONE, modes.Auto.READY):
            sub = modes.Auto.LOITER
        mode = (main, sub)
        if mode not in modes.NAMES or main == modes.Main.AUTO and sub == modes.Auto.FOLLOW:
            return Result.DENIED, f"mode {main}/{sub} not supported"
        if mode == modes.MISSION and len(self.mission) == 0:
            return Result.DENIED, "Mission mode denied: no mission"
        if mode == modes.OFFBOARD and self.wall_clock() - self.offboard_wall_s > OFFBOARD_FRESH_S:
            return Result.DENIED, "Offboard denied: no recent setpoint"
        if mode == self.px4_mode and label == self.mode_label:
            return Result.ACCEPTED, ""
        if self.failsafe in (Failsafe.BATTERY_CRITICAL, Failsafe.BATTERY_EMERGENCY) and \
                self.px4_mode == modes.LAND and mode != modes.LAND:
            return Result.DENIED, "Mode change denied: battery failsafe, landing"
        if self.failsafe in (Failsafe.GEOFENCE, Failsafe.LINK_LOSS):
            self.failsafe = None  # the pilot took over
        self._set_mode(mode, label)
        return Result.ACCEPTED, ""

    # -- commands --------------------------------------------------------------------------
    def cmd_takeoff(self, alt_amsl_m: float = math.nan,
                    then: tuple[modes.Mode, int | None] = (modes.HOLD, None)
                    ) -> tuple[int, str]:
        """Climb to ``alt_amsl_m`` (NaN: MIS_TAKEOFF_ALT above home), then enter mode
        ``then`` = (mode, label): PX4 holds, ArduCopter stays in the mode it took off in."""
        home_alt = self.home[2]
        if math.isnan(alt_amsl_m):
            alt_rel = float(self.params["MIS_TAKEOFF_ALT"])
        elif not math.isfinite(alt_amsl_m):
            return Result.DENIED, "Takeoff denied: altitude not finite"
        else:
            alt_rel = alt_amsl_m - home_alt
        if not 0.5 <= alt_rel <= 1000.0:
            return Result.DENIED, f"Takeoff denied: altitude {alt_rel:.1f} m above home"
        if self.failsafe in (Failsafe.BATTERY_CRITICAL, Failsafe.BATTERY_EMERGENCY):
            return Result.DENIED, "Takeoff denied: battery critical"
        self.navigator.takeoff_alt_m = alt_rel
        self.navigator.after_takeoff = then
        self._set_mode(modes.TAKEOFF, then[1])
        return Result.ACCEPTED, ""

    def cmd_land(self) -> tuple[int, str]:
        self._set_mode(modes.LAND)
        return Result.ACCEPTED, ""

    def cmd_rtl(self) -> tuple[int, str]:
        if self.landed and not self.armed:
            return Result.DENIED, "RTL denied: landed and disarmed"
        self._set_mode(modes.RTL)
        return Result.ACCEPTED, ""

    def cmd_hold(self) -> tuple[int, str]:
        self._set_mode(modes.HOLD)
        return Result.ACCEPTED, ""

    def cmd_mission_start(self, first_seq: int | None = None) -> tuple[int, str]:
        if len(self.mission) == 0:
            return Result.DENIED, "Mission start denied: no mission"
        if first_seq is not None:
            if not self.mission.set_current(first_seq):
                return Result.DENIED, f"Mission start denied: no item {first_seq}"
            self.navigator.restart_mission()
        if self.px4_mode == modes.MISSION:
            return Result.ACCEPTED, ""
        self._set_mode(modes.MISSION)
        return Result.ACCEPTED, ""

    def cmd_set_mission_current(self, seq: int) -> tuple[int, str]:
        if not self.mission.set_current(seq):
            return Result.DENIED, f"no mission item {seq}"
        self.navigator.restart_mission()
        self.events.append(("mission_current",))
        return Result.ACCEPTED, ""

    def cmd_reposition(self, lat_deg: float, lon_deg: float, alt_amsl_m: float,
                       yaw_rad: float = math.nan, ground_speed_m_s: float = math.nan
                       ) -> tuple[int, str]:
        if not self.armed or self.landed:
            return Result.DENIED, "Reposition denied: not flying"
        target = self.est[POS].copy()
        if not (math.isnan(lat_deg) or math.isnan(lon_deg)):
            if not (-90 <= lat_deg <= 90 and -180 <= lon_deg <= 180):
                return Result.DENIED, "Reposition denied: latitude/longitude out of range"
            ned = self.geo.to_ned(lat_deg, lon_deg, self.geodetic()[2])
            target[0], target[1] = ned[0], ned[1]
        if not math.isnan(alt_amsl_m):
            target[2] = -(alt_amsl_m - self.home[2])
        if -target[2] < 0.5:
            return Result.DENIED, "Reposition denied: target below 0.5 m above home"
        here = self.est[POS]
        if math.hypot(target[0] - here[0], target[1] - here[1]) > 100_000:
            return Result.DENIED, "Reposition denied: target more than 100 km away"
        speed = ground_speed_m_s if ground_speed_m_s > 0 else math.nan
        self._set_mode(modes.HOLD)
        self.navigator.goto(target, yaw_rad, speed)
        return Result.ACCEPTED, ""

    def cmd_change_speed(self, speed_m_s: float) -> tuple[int, str]:
        vmax = self.params["MPC_XY_VEL_MAX"]
        if not (math.isfinite(speed_m_s) and 0 < speed_m_s <= vmax):
            if speed_m_s == -1:  # "no change" in MAV_CMD_DO_CHANGE_SPEED
                return Result.ACCEPTED, ""
            return Result.DENIED, f"Speed {speed_m_s} m/s outside (0, {vmax:g}]"
        self.navigator.set_cruise_speed(speed_m_s)
        return Result.ACCEPTED, ""

    # -- offboard --------------------------------------------------------------------------
    def set_position_target(self, sp: Setpoint) -> tuple[bool, str]:
        """Accept an offboard setpoint (position/velocity/acceleration/yaw or attitude)."""
        try:
            sp.validate()
        except SetpointError as exc:
            return False, f"Offboard setpoint refused: {exc}"
        self.offboard_sp = sp
        self.offboard_rotor_cmd = None
        self.offboard_wall_s = self.wall_clock()
        return True, ""

    def set_rotor_command(self, cmd, normalized: bool = True) -> tuple[bool, str]:
        """Accept an offboard rotor command: four rotor speeds, motor order of the frame,
        as fractions 0..1 of the maximum rotor speed (``actuator_outputs``' scale) or in
        rad/s (``normalized=False``). In OFFBOARD, armed, the motors task applies them as
        they are (``direct_rotor_cmd``), bypassing the laws and the mixer; a speed below
        the airframe's minimum is raised to it. Arming, the failsafes and the offboard
        timeout (COM_OF_LOSS_T) apply as to any offboard setpoint."""
        try:
            a = np.array(cmd, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return False, "Rotor command refused: not 4 numbers"
        if a.shape != (4,) or not np.isfinite(a).all():
            return False, "Rotor command refused: need 4 finite values"
        top = 1.0 if normalized else self.airframe.rotor_speed_max_rad_s
        if (a < 0.0).any() or (a > top).any():
            unit = "0..1" if normalized else f"0..{top:g} rad/s"
            return False, f"Rotor command refused: outside {unit}"
        speed = a * self.airframe.rotor_speed_max_rad_s if normalized else a
        self.offboard_rotor_cmd = np.maximum(speed, self.airframe.rotor_speed_min_rad_s)
        self.offboard_sp = None
        self.offboard_wall_s = self.wall_clock()
        return True, ""

    def set_manual_control(self, sticks: Sticks) -> None:
        """MANUAL_CONTROL as PX4's virtual RC (ignored with COM_RC_IN_MODE 4, as PX4)."""
        if int(self.params["COM_RC_IN_MODE"]) == 4:
            return
        self.sticks = sticks
        self.sticks_wall_s = self.wall_clock()
        if self.sticks_loss_handled:
            self.sticks_loss_handled = False
            if self.failsafe is Failsafe.MANUAL_LOSS:
                self.failsafe = None
            self.statustext(Severity.INFO, "Manual control regained")

    def sticks_live(self, now_s: float | None = None) -> bool:
        """MANUAL_CONTROL came within COM_RC_LOSS_T of ``now_s`` (wall clock, default now;
        PX4: a valid manual control signal)."""
        now_s = self.wall_clock() if now_s is None else now_s
        return self.sticks is not None and \
            now_s - self.sticks_wall_s <= self.params["COM_RC_LOSS_T"]

    def current_sticks(self) -> Sticks:
        """The sticks in force: centred when none came for COM_RC_LOSS_T."""
        return self.sticks if self.sticks_live() else CENTRED

    def set_param(self, name: str, value: float):
        """PARAM_SET entry point: returns the value in force; raises ParamError."""
        return self.params.set(name, value)


__all__ = ["FlightController", "DEFAULT_HOME", "ParamError"]
