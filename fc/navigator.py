"""Navigation: what each flight mode asks of the position controller, tick by tick.

Each mode is a small script written as a Python generator that yields one
:class:`~fc.control.setpoint.Setpoint` per navigation tick: takeoff is "follow a vertical
path, then hold", RTL is "climb, fly home, descend, wait, land", a mission walks its items.
A mode change replaces the script; nothing else keeps mode state. References come from
:class:`fc.waypoints.WaypointPath` (speed- and acceleration-limited, smooth corners), so
the controllers get consistent position, velocity and acceleration feed-forward.

Mission items are read, never modified (fc/mission.py keeps them verbatim). Supported:
NAV_WAYPOINT (hold time, acceptance radius, yaw), NAV_LOITER_UNLIM, NAV_LOITER_TIME,
NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED and DO_JUMP. Yaw: a waypoint's
param4 (deg) when finite, else the heading is kept (PX4 MIS_YAWMODE "none").
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from fc import manual, modes
from fc import mission as ms
from fc.control.setpoint import Setpoint
from fc.fence import closest_return_point
from fc.modes import MavCmd, MavFrame, MissionState, Severity
from fc.waypoints import WaypointPath
from sim import quat
from sim.layout import STATE
from sim.quadrotor import POS, QUAT, VEL

#: navigation commands: those that move the vehicle (a takeoff from the ground climbs to
#: the first of them that has a position)
NAV_COMMANDS = frozenset({MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_UNLIM, MavCmd.NAV_LOITER_TIME,
                          MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF, MavCmd.NAV_RETURN_TO_LAUNCH})
#: frames whose x, y are latitude, longitude (1e7 deg)
GLOBAL_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_INT, MavFrame.GLOBAL_RELATIVE_ALT,
                           MavFrame.GLOBAL_RELATIVE_ALT_INT})

#: a target is given up on this long after the reference reached its end [s], so a mission
#: never stalls on a point the vehicle cannot get within its radius of
REACH_GRACE_S = 5.0
#: acceptance radius of the vertical legs of takeoffs [m]
TAKEOFF_RADIUS_M = 0.3


class Navigator:
    """Runs the current mode's script at the navigation rate and sets ``fc.setpoint``."""

    def __init__(self, fc):
        self.fc = fc
        self.takeoff_alt_m: float | None = None
        #: (mode, label) entered when a takeoff reached its altitude (fc.cmd_takeoff)
        self.after_takeoff: tuple[modes.Mode, int | None] = (modes.HOLD, None)
        self.cruise_override_m_s: float | None = None
        self.landing = False
        self.seq_reached = -1
        self._mission_started = False
        self._mission_complete = False
        self._mission_version = fc.mission.version
        self._script: Iterator[Setpoint] | None = None
        self._hold_pos = np.zeros(3)
        self._hold_yaw = 0.0
        #: a manual mode's throttle asks to go down (touching the ground is landing)
        self._manual_descending = False

    # -- public state ----------------------------------------------------------------------
    @property
    def mission_state(self) -> int:
        if len(self.fc.mission) == 0:
            return MissionState.NO_MISSION
        if self._mission_complete:
            return MissionState.COMPLETE
        if not self._mission_started:
            return MissionState.NOT_STARTED
        return MissionState.ACTIVE if self.fc.px4_mode == modes.MISSION \
            else MissionState.PAUSED

    @property
    def mission_complete(self) -> bool:
        """``mission_state == COMPLETE``, without the rest of the state (a headless
        mission's end test looks at it after every tick's Python rows)."""
        return self._mission_complete and len(self.fc.mission) > 0

    def wants_ground(self) -> bool:
        """True when touching the ground means 'landed' (landing, or idling on the ground)."""
        return self.landing or self._script is None or self._manual_descending

    @property
    def now_s(self) -> float:
        return self.fc.time_us * 1e-6

    def cruise_m_s(self) -> float:
        p = self.fc.params
        v = self.cruise_override_m_s or p["MPC_XY_CRUISE"]
        return min(v, p["MPC_XY_VEL_MAX"])

    def set_cruise_speed(self, speed_m_s: float) -> None:
        self.cruise_override_m_s = speed_m_s
        self._restart_current()

    # -- events from the flight controller -------------------------------------------------
    def on_mode(self, mode: modes.Mode) -> None:
        self.landing = False
        self._manual_descending = False
        if mode == modes.MISSION and self.fc.mission.version != self._mission_version:
            self._reset_mission_progress()
        self._start(mode)

    def on_armed(self) -> None:
        self._start(self.fc.px4_mode)

    def on_disarmed(self) -> None:
        self._script = None
        self.landing = False

    def on_landed(self) -> None:
        self.landing = False  # the land script notices fc.landed and finishes

    def restart_mission(self) -> None:
        self._mission_complete = False
        if self.fc.px4_mode == modes.MISSION:
            self._start(modes.MISSION)

    def goto(self, target_ned_m, yaw_rad: float, speed_m_s: float) -> None:
        """Fly to a point and hold there (DO_REPOSITION, in HOLD mode)."""
        yaw = self._current_yaw() if math.isnan(yaw_rad) else yaw_rad
        self._script = self._goto_then_hold(np.asarray(target_ned_m, float), yaw, speed_m_s)
        self.fc.engage()

    # -- the tick --------------------------------------------------------------------------
    def update(self) -> None:
        fc = self.fc
        if fc.mission.version != self._mission_version and fc.px4_mode != modes.MISSION:
            self._reset_mission_progress()
        if fc.px4_mode == modes.OFFBOARD and fc.armed:
            self._engage_offboard()
            return
        if self._script is None:
            return
        try:
            fc.setpoint = next(self._script)
        except StopIteration:
            self._script = None
            self._after_script()

    def _engage_offboard(self) -> None:
        """Offboard flies the latest setpoint (the position task takes it): the law starts
        in the air at once, on the ground when the setpoint asks to go up."""
        fc = self.fc
        sp = fc.offboard_sp
        if sp is not None and not fc.controller_active and \
                (not fc.landed or self._offboard_wants_up(sp)):
            fc.engage()

    def _offboard_wants_up(self, sp: Setpoint) -> bool:
        if not math.isnan(sp.thrust_n):
            return sp.thrust_n > 0.5 * self.fc.airframe.mass_kg * self.fc.airframe.gravity_m_s2
        if not math.isnan(sp.pos_ned_m[2]):
            return sp.pos_ned_m[2] < -0.2
        return not math.isnan(sp.vel_ned_m_s[2]) and sp.vel_ned_m_s[2] < -0.05

    def _after_script(self) -> None:
        fc = self.fc
        if fc.px4_mode == modes.TAKEOFF:
            fc._set_mode(*self.after_takeoff)  # PX4: takeoff ends in Hold
        elif not fc.landed:
            self._script = self._hold_here()

    # -- script selection ------------------------------------------------------------------
    def _start(self, mode: modes.Mode) -> None:
        fc = self.fc
        if not fc.armed:
            self._script = None
            return
        if mode == modes.OFFBOARD:
            self._script = None
            self._engage_offboard()
            return
        if mode == modes.TAKEOFF:
            alt = self.takeoff_alt_m or fc.params["MIS_TAKEOFF_ALT"]
            self._script = self._takeoff(alt)
        elif mode == modes.LAND:
            self._script = None if fc.landed else self._land()
        elif mode == modes.RTL:
            self._script = None if fc.landed else self._rtl()
        elif mode == modes.MISSION:
            self._script = self._mission()
        elif mode in modes.STICK_MODES:
            # the sticks fly (fc/manual.py); the script engages the law itself, on the
            # ground only when the throttle asks to climb
            thrust_modes = (modes.STABILIZED, modes.MANUAL, modes.ACRO)
            self._script = self._stick_thrust(mode) if mode in thrust_modes \
                else self._manual(mode)
            self.fc.setpoint = next(self._script)
            return
        else:  # HOLD: hold where we are (idle on the ground)
            self._script = None if fc.landed else self._hold_here()
        if self._script is not None:
            fc.engage()
            self.fc.setpoint = next(self._script)

    def _restart_current(self) -> None:
        if self.fc.px4_mode == modes.MISSION and self.fc.armed:
            self._script = self._mission()

    def _reset_mission_progress(self) -> None:
        self._mission_version = self.fc.mission.version
        self._mission_started = False
        self._mission_complete = False
        self.seq_reached = -1

    # -- building blocks -------------------------------------------------------------------
    def _current_yaw(self) -> float:
        return float(quat.heading_of(self.fc.est[QUAT]))

    def _hold_setpoint(self, pos, yaw) -> Setpoint:
        # a fresh setpoint each navigator tick, built from floats (what the constructor
        # would make of these arguments, without its coercion: this runs at 50 Hz)
        # (an array's floats by tolist: iterating it makes a numpy scalar per component)
        xyz = pos.tolist() if type(pos) is np.ndarray else [float(c) for c in pos]
        return Setpoint.of_floats(xyz, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], yaw, math.nan)

    def _stopping_point(self) -> np.ndarray:
        """Where the vehicle can stop from its current velocity at the acceleration limit."""
        pos = self.fc.est[POS].copy()
        vel = self.fc.est[VEL]
        acc = self.fc.params["MPC_ACC_HOR"]
        speed = float(np.linalg.norm(vel))
        if speed > 0.05:
            pos += vel * (speed / (2.0 * acc))
        return pos

    def _hold_here(self) -> Iterator[Setpoint]:
        pos = self._stopping_point()
        yaw = self._current_yaw()
        self._hold_pos, self._hold_yaw = pos, yaw
        while True:
            yield self._hold_setpoint(pos, yaw)

    def _path(self, points_ned_m, speed_m_s: float, acceptance_radius_m: float) -> WaypointPath:
        p = self.fc.params
        points = np.asarray(points_ned_m, float)
        # one speed for the whole path, low enough for the steepest leg's climb/descent limit
        speed = speed_m_s
        for a, b in zip(points[:-1], points[1:], strict=True):
            d = b - a
            n = float(np.linalg.norm(d))
            if n > 1e-6:
                vz_max = p["MPC_Z_VEL_MAX_UP"] if d[2] < 0 else p["MPC_Z_VEL_MAX_DN"]
                if abs(d[2]) > 1e-6:
                    speed = min(speed, vz_max * n / abs(d[2]))
        return WaypointPath(points, cruise_m_s=speed, acceptance_m=acceptance_radius_m,
                            accel_m_s2=min(p["MPC_ACC_HOR"], p["MPC_ACC_UP_MAX"],
                                           p["MPC_ACC_DOWN_MAX"]))

    def _follow(self, path: WaypointPath, yaw: float, targets=(), on_reached=None
                ) -> Iterator[Setpoint]:
        """Yield the path's references; report each of ``targets`` (pos, radius) when reached.

        A target counts as reached when the vehicle comes within its radius, or, so a
        mission never stalls on a corner the smoothed path cuts, when the reference has
        passed it and the vehicle is within twice the radius.
        """
        t0 = self.now_s
        # each target also as plain floats: the distance is taken every navigator tick
        pending = [(target, [float(c) for c in target], radius, passed_t)
                   for target, radius, passed_t in targets]
        while True:
            t = self.now_s - t0
            sp = path.sample(min(t, path.duration_s))
            sp.yaw_rad = yaw
            pos = self.fc.est[POS].tolist()
            while pending:
                target, target_f, radius, passed_t = pending[0]
                dist = math.dist(pos, target_f)
                if dist <= radius or (t >= passed_t and dist <= 2.0 * radius) or \
                        t >= path.duration_s + REACH_GRACE_S:
                    pending.pop(0)
                    if on_reached is not None:
                        on_reached(target)
                else:
                    break
            if t >= path.duration_s and not pending:
                return
            yield sp

    def _goto_then_hold(self, target, yaw, speed_m_s) -> Iterator[Setpoint]:
        speed = speed_m_s if speed_m_s and not math.isnan(speed_m_s) else self.cruise_m_s()
        start = self.fc.est[POS].copy()
        path = self._path([start, target], speed, self.fc.params["NAV_ACC_RAD"])
        yield from self._follow(path, yaw)
        while True:
            yield self._hold_setpoint(target, yaw)

    def _fly_to(self, target, yaw, speed_m_s=None, radius_m=None) -> Iterator[Setpoint]:
        start = self.fc.est[POS].copy()
        if np.linalg.norm(target - start) < 1e-3:
            return
        path = self._path([start, target], speed_m_s or self.cruise_m_s(),
                          radius_m or self.fc.params["NAV_ACC_RAD"])
        yield from self._follow(path, yaw)

    def _takeoff(self, alt_rel_m: float) -> Iterator[Setpoint]:
        fc = self.fc
        yaw = self._current_yaw()
        start = fc.est[POS].copy()
        start[2] = min(start[2], 0.0)
        target = np.array([start[0], start[1], -alt_rel_m])
        if abs(target[2] - start[2]) > 1e-3:
            path = self._path([start, target], fc.params["MPC_TKO_SPEED"], TAKEOFF_RADIUS_M)
            yield from self._follow(path, yaw)

    def _land(self, yaw: float | None = None) -> Iterator[Setpoint]:
        """Descend at the current horizontal position until the land detector fires."""
        fc = self.fc
        self.landing = True
        x, y = float(fc.est[STATE.pos_ned_m]), float(fc.est[STATE.pos_ned_m + 1])
        yaw = self._current_yaw() if yaw is None else yaw
        p = fc.params
        while not fc.landed:
            alt = -float(fc.est[STATE.pos_ned_m + 2])
            vz = p["MPC_Z_VEL_MAX_DN"] if alt > p["MPC_LAND_ALT2"] else p["MPC_LAND_SPEED"]
            yield Setpoint(pos_ned_m=np.array([x, y, math.nan]),
                           vel_ned_m_s=np.array([0.0, 0.0, vz]), acc_ned_m_s2=np.zeros(3),
                           yaw_rad=yaw)
        self.landing = False

    def _rtl(self) -> Iterator[Setpoint]:
        """Climb, fly to the closest of home and the rally points (PX4's RTL_TYPE 0),
        descend, wait, land. The simulated ground is flat at home's altitude: a rally
        point's altitude is not used, the vehicle lands where it touches down."""
        fc = self.fc
        p = fc.params
        yaw = self._current_yaw()
        pos = fc.est[POS].copy()
        rally = [self.item_position(it) for it in fc.rally.items]
        n, e = closest_return_point([(r[0], r[1]) for r in rally if r is not None],
                                    float(pos[0]), float(pos[1]))
        return_alt = max(-pos[2], p["RTL_RETURN_ALT"])
        if -pos[2] < return_alt - 0.5:
            yield from self._fly_to(np.array([pos[0], pos[1], -return_alt]), yaw)
        yield from self._fly_to(np.array([n, e, -return_alt]), yaw)
        descend = min(return_alt, p["RTL_DESCEND_ALT"])
        yield from self._fly_to(np.array([n, e, -descend]), yaw)
        delay = p["RTL_LAND_DELAY"]
        t0 = self.now_s
        while delay < 0 or self.now_s - t0 < delay:
            yield self._hold_setpoint([n, e, -descend], yaw)
        yield from self._land(yaw)

    # -- manual modes ----------------------------------------------------------------------
    def _manual(self, mode: modes.Mode) -> Iterator[Setpoint]:
        """Position / Altitude mode: the sticks as velocity (or tilt) and climb-rate demands;
        a centred axis holds (position at the stopping point, altitude, heading)."""
        fc = self.fc
        p = fc.params
        g = fc.airframe.gravity_m_s2
        nan = math.nan
        vel_sp = fc.est[VEL].copy() if fc.controller_active else np.zeros(3)
        hold_xy: np.ndarray | None = None
        hold_z: float | None = None
        hold_yaw: float | None = self._current_yaw()
        t_prev = self.now_s
        self._manual_descending = False
        while True:
            t = self.now_s
            dt = max(t - t_prev, 0.0)
            t_prev = t
            d = manual.shape(fc.current_sticks(), p)
            yaw = self._current_yaw()
            vz_target = manual.climb_rate_down_m_s(d, p)
            self._manual_descending = vz_target > 0.0 or (d.climb == 0.0 and fc.landed)
            if not fc.controller_active:
                if fc.landed and vz_target < 0.0:
                    fc.engage()  # throttle up on the ground: take off
                    vel_sp[:] = 0.0
                    hold_xy, hold_z, hold_yaw = None, None, yaw
                else:
                    yield self._hold_setpoint(fc.est[POS], yaw)
                    continue
            pos = np.full(3, nan)
            acc = np.full(3, nan)
            # vertical: climb rate, slewed at the vertical acceleration limits
            up = vz_target < vel_sp[2]
            vel_sp[2] = manual.slew(vel_sp[2], vz_target,
                                    p["MPC_ACC_UP_MAX"] if up else p["MPC_ACC_DOWN_MAX"], dt)
            if d.climb == 0.0 and abs(vel_sp[2]) < 1e-6:
                if hold_z is None:
                    hold_z = float(fc.est[STATE.pos_ned_m + 2])
                pos[2] = hold_z
            else:
                hold_z = None
            # horizontal
            if mode == modes.POSITION:
                vn, ve = manual.heading_to_ned(d.forward * p["MPC_VEL_MANUAL"],
                                               d.right * p["MPC_VEL_MANUAL"], yaw)
                for i, target in ((0, vn), (1, ve)):
                    vel_sp[i] = manual.slew(vel_sp[i], target, p["MPC_ACC_HOR"], dt)
                if d.forward == 0.0 and d.right == 0.0 and not vel_sp[:2].any():
                    if hold_xy is None:
                        hold_xy = self._stopping_point()[:2]
                    pos[:2] = hold_xy
                else:
                    hold_xy = None
                vel = vel_sp.copy()
            else:  # ALTCTL: tilt -> horizontal acceleration, no position hold
                an, ae = manual.tilt_acc_ned_m_s2(d, p, yaw, g)
                acc[:2] = an, ae
                vel = np.array([nan, nan, vel_sp[2]])
            # heading: yaw rate, or held where the stick was released
            rate = manual.yaw_rate_rad_s(d, p)
            if rate != 0.0:
                hold_yaw = None
                yield Setpoint(pos_ned_m=pos, vel_ned_m_s=vel, acc_ned_m_s2=acc,
                               yaw_rate_rad_s=rate)
            else:
                if hold_yaw is None:
                    hold_yaw = yaw
                yield Setpoint(pos_ned_m=pos, vel_ned_m_s=vel, acc_ned_m_s2=acc,
                               yaw_rad=hold_yaw)

    def _stick_thrust(self, mode: modes.Mode) -> Iterator[Setpoint]:
        """Stabilized / Manual (attitude + thrust) and Acro (body rates + thrust): the
        throttle is the collective thrust (fc/manual.py). On the ground the law engages
        when the throttle asks for the land detector's airborne thrust, and a throttle
        below it makes touching the ground a landing."""
        from fc.vehicle import LANDED_THRUST_FRACTION  # noqa: PLC0415 - fc.vehicle imports us

        fc = self.fc
        p = fc.params
        weight_n = fc.airframe.mass_kg * fc.airframe.gravity_m_s2
        engage_n = LANDED_THRUST_FRACTION * weight_n
        # PX4 rescales the centre to its hover thrust estimate; the estimate it converges
        # to is the airframe's true hover thrust
        hover01 = weight_n / fc.max_thrust_n
        hold_yaw: float | None = None
        while True:
            s = fc.current_sticks()
            if mode == modes.ACRO:
                thrust_n = fc.thrust_from_normalized(manual.acro_thrust01(s))
                sp = Setpoint.rates(manual.acro_rates_rad_s(s, p), thrust_n)
            else:
                thrust_n = fc.thrust_from_normalized(
                    manual.throttle_curve(s.z, p, fc.landed, hover01))
                rate = manual.expo_deadzone(s.r, p["MPC_YAW_EXPO"], p["MPC_HOLD_DZ"]) * \
                    math.radians(p["MPC_MAN_Y_MAX"])
                yaw = self._current_yaw()
                if rate != 0.0 or fc.landed:
                    hold_yaw = None  # turning (or on the ground): no heading to return to
                    yaw_sp = yaw
                else:
                    if hold_yaw is None:
                        hold_yaw = yaw
                    yaw_sp = hold_yaw
                q = manual.tilt_quaternion(*manual.stabilized_tilt(s, p), yaw_sp)
                # the yaw rate about NED down, as a feed-forward in the desired body frame
                ff = quat.rotate_inverse(q, np.array([0.0, 0.0, rate]))
                sp = Setpoint.attitude(q, thrust_n, ff)
            self._manual_descending = thrust_n < engage_n
            if not fc.controller_active and (not fc.landed or thrust_n >= engage_n):
                fc.engage()
            yield sp

    # -- missions --------------------------------------------------------------------------
    def item_position(self, item: ms.MissionItem) -> np.ndarray | None:
        """NED position of a mission item, or None when it has none (NaN parts = keep)."""
        fc = self.fc
        cur = fc.est[POS]
        if item.frame in GLOBAL_FRAMES:
            if item.x == 0 and item.y == 0:
                lat, lon = math.nan, math.nan
            else:
                lat, lon = item.x * 1e-7, item.y * 1e-7
            alt = item.z if item.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT) \
                else fc.home[2] + item.z
            if math.isnan(lat):
                ned = np.array([cur[0], cur[1], -(alt - fc.home[2])]) if not math.isnan(alt) \
                    else cur.copy()
                return ned
            ned = fc.geo.to_ned(lat, lon, fc.home[2] if math.isnan(alt) else alt)
            if math.isnan(alt):
                ned[2] = cur[2]
            return ned
        if item.frame == MavFrame.LOCAL_NED:
            z = cur[2] if math.isnan(item.z) else item.z
            return np.array([item.x * 1e-4, item.y * 1e-4, z])
        return None

    def _radius(self, item: ms.MissionItem) -> float:
        r = item.param2
        return r if math.isfinite(r) and r > 0 else self.fc.params["NAV_ACC_RAD"]

    def _yaw(self, item: ms.MissionItem, default: float) -> float:
        return math.radians(item.param4) if math.isfinite(item.param4) else default

    def _reached(self, seq: int) -> None:
        self.seq_reached = seq
        self.fc.events.append(("mission_item_reached", seq))

    def _set_current(self, seq: int) -> None:
        if self.fc.mission.current_seq != seq or not self._mission_started:
            self.fc.mission.current_seq = seq
            self.fc.events.append(("mission_current",))
        self._mission_started = True

    def _mission(self) -> Iterator[Setpoint]:
        fc = self.fc
        items = fc.mission.items
        self._mission_version = fc.mission.version
        self._mission_complete = False
        yaw = self._current_yaw()
        seq = fc.mission.current_seq
        self._set_current(seq)
        if fc.landed:
            first = next((self.item_position(it) for it in items[seq:]
                          if it.command in NAV_COMMANDS and self.item_position(it) is not None),
                         None)
            alt = fc.params["MIS_TAKEOFF_ALT"]
            if items[seq].command == MavCmd.NAV_TAKEOFF and first is not None:
                alt = max(alt, -first[2])
            yield from self._takeoff(alt)
        jumps: dict[int, int] = {}
        while seq < len(items):
            item = items[seq]
            self._set_current(seq)
            cmd = item.command
            if cmd == MavCmd.NAV_WAYPOINT:
                chain = [seq]
                while item.param1 <= 0 and chain[-1] + 1 < len(items) and \
                        items[chain[-1] + 1].command == MavCmd.NAV_WAYPOINT and \
                        items[chain[-1]].param1 <= 0:
                    chain.append(chain[-1] + 1)
                targets = [self.item_position(items[s]) for s in chain]
                radii = [self._radius(items[s]) for s in chain]
                start = fc.est[POS].copy()
                path = self._path([start] + targets, self.cruise_m_s(), min(radii))
                passed = path.pass_times_s[1:]  # the targets follow the start point
                queue = list(chain)

                def reached(_target, queue=queue):
                    s = queue.pop(0)
                    self._reached(s)
                    if queue:
                        self._set_current(queue[0])

                yaw = self._yaw(items[chain[-1]], yaw)
                yield from self._follow(path, yaw, list(zip(targets, radii, passed, strict=True)),
                                        reached)
                last = items[chain[-1]]
                hold_s = last.param1 if math.isfinite(last.param1) else 0.0
                t0 = self.now_s
                while self.now_s - t0 < hold_s:
                    yield self._hold_setpoint(targets[-1], yaw)
                seq = chain[-1] + 1
                continue
            if cmd == MavCmd.NAV_TAKEOFF:
                target = self.item_position(item)
                alt = -target[2] if target is not None else fc.params["MIS_TAKEOFF_ALT"]
                pos = fc.est[POS].copy()
                yield from self._fly_to(np.array([pos[0], pos[1], -alt]), yaw,
                                        radius_m=TAKEOFF_RADIUS_M)
                self._reached(seq)
            elif cmd in (MavCmd.NAV_LOITER_TIME, MavCmd.NAV_LOITER_UNLIM):
                target = self.item_position(item)
                if target is not None:
                    yield from self._fly_to(target, yaw, radius_m=self._radius(item))
                else:
                    target = fc.est[POS].copy()
                self._reached(seq)
                t0 = self.now_s
                timed = cmd == MavCmd.NAV_LOITER_TIME and math.isfinite(item.param1)
                hold = item.param1 if timed else math.inf
                while self.now_s - t0 < hold:
                    yield self._hold_setpoint(target, yaw)
            elif cmd == MavCmd.NAV_LAND:
                target = self.item_position(item)
                if target is not None and (item.frame == MavFrame.LOCAL_NED or item.x or item.y):
                    pos = fc.est[POS]
                    yield from self._fly_to(np.array([target[0], target[1], pos[2]]), yaw)
                yield from self._land(yaw)
                self._reached(seq)
                self._finish_mission()
                return
            elif cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
                yield from self._rtl()
                self._reached(seq)
                self._finish_mission()
                return
            elif cmd == MavCmd.DO_CHANGE_SPEED:
                if math.isfinite(item.param2) and item.param2 > 0:
                    self.cruise_override_m_s = min(item.param2, fc.params["MPC_XY_VEL_MAX"])
                self._reached(seq)
            elif cmd == MavCmd.DO_JUMP:
                target, repeat = int(item.param1), int(item.param2)
                done = jumps.get(seq, 0)
                self._reached(seq)
                if 0 <= target < len(items) and (repeat < 0 or done < repeat):
                    jumps[seq] = done + 1
                    seq = target
                    continue
            else:
                fc.statustext(Severity.WARNING, f"Mission item {seq}: command {cmd} ignored")
            seq += 1
        self._finish_mission()
        hold = fc.est[POS].copy()
        while True:
            yield self._hold_setpoint(hold, yaw)

    def _finish_mission(self) -> None:
        self._mission_complete = True
        self.fc.events.append(("mission_current",))
        self.fc.statustext(Severity.INFO, "Mission finished")
