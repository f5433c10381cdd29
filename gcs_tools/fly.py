"""``fly SCRIPT``: a scripted flight — steps with a timeout each — from YAML or Python.

YAML::

    timeout: 300                 # the whole flight [s wall] (optional)
    steps:
      - arm
      - takeoff: 5               # [m above home]; or {alt: 5, timeout: 40}
      - goto: {north: 10, east: 0, up: 5, radius: 0.5, yaw: 90, timeout: 40}
      - offboard:                # position (or velocity) setpoints, streamed at `rate` Hz
          rate: 20
          setpoints:
            - {north: 10, east: 10, up: 5, yaw: 90, for: 4}
            - {velocity: [0, -1, 0], for: 3}        # vn, ve, vd [m/s]
      - attitude: {roll: 0, pitch: -5, yaw: 0, thrust: hover, for: 1.5}
      - mode: HOLD
      - wait: 2                  # [s vehicle time]
      - param: {MPC_XY_CRUISE: 3}
      - check: {up: 5, tol: 0.5} # fails the flight (exit 1) unless the vehicle is there
      - land                     # waits until landed and disarmed
      - disarm

Python: a file defining ``STEPS`` (the same list as in YAML) or a function
``fly(flight)`` that calls :class:`Flight`'s methods::

    def fly(flight):
        flight.arm()
        flight.takeoff(5.0, timeout_s=40)
        for north, east in [(10, 0), (10, 10), (0, 10), (0, 0)]:
            flight.goto(north, east, 5.0)
        flight.land()

Durations (``for``, ``wait``) are in vehicle time (time_boot_ms), so a script flies the
same at any emulator ``--speedup``; timeouts are wall-clock seconds. Every step has one
(default per step kind, ``timeout:`` overrides it), and the flight stops at the first step
that fails: exit 1 (refused or not reached in time), 3 (vehicle silent or lost).
"""

from __future__ import annotations

import json
import math
import runpy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from gcs_tools import dialect as dialects
from gcs_tools.errors import CheckFailed, Exit, FileFormatError, GcsError, NotReached
from gcs_tools.link import Vehicle, mavlink
from gcs_tools.missionfile import load_yaml_with_lines

# default step timeouts [s wall]
TIMEOUTS = {"arm": 5.0, "disarm": 5.0, "takeoff": 60.0, "goto": 60.0, "land": 120.0,
            "rtl": 180.0, "mode": 5.0, "param": 5.0, "check": 5.0}

# step kind -> (allowed keys, required keys, the key a scalar shorthand sets)
STEP_SCHEMA: dict[str, tuple[set[str], set[str], str | None]] = {
    "arm": ({"force", "timeout"}, set(), None),
    "disarm": ({"force", "timeout"}, set(), None),
    "takeoff": ({"alt", "timeout", "tol"}, set(), "alt"),
    "goto": ({"north", "east", "up", "yaw", "radius", "speed", "timeout"},
             {"north", "east", "up"}, None),
    "offboard": ({"setpoints", "rate", "timeout"}, {"setpoints"}, None),
    "attitude": ({"roll", "pitch", "yaw", "thrust", "for", "rate", "timeout"}, {"for"}, None),
    "wait": ({"seconds", "timeout"}, {"seconds"}, "seconds"),
    "mode": ({"mode", "timeout"}, {"mode"}, "mode"),
    "param": (None, set(), None),  # any NAME: value
    "check": ({"north", "east", "up", "tol", "armed", "mode", "landed"}, set(), None),
    "land": ({"timeout"}, set(), None),
    "rtl": ({"timeout"}, set(), None),
}
SETPOINT_KEYS = {"north", "east", "up", "yaw", "velocity", "for", "until_reached", "radius"}


@dataclass
class Step:
    kind: str
    args: dict = field(default_factory=dict)
    line: int | None = None

    def describe(self) -> str:
        if not self.args:
            return self.kind
        inner = ", ".join(f"{k}={v}" for k, v in self.args.items() if k != "setpoints")
        if "setpoints" in self.args:
            inner += (", " if inner else "") + f"{len(self.args['setpoints'])} setpoints"
        return f"{self.kind}({inner})"


# -- parsing -------------------------------------------------------------------------------
def _num(value, what, path, line, lo=-math.inf, hi=math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FileFormatError(f"{what} must be a finite number, got {value!r}", path, line)
    if not lo <= value <= hi:
        raise FileFormatError(f"{what} {value:g} outside [{lo:g}, {hi:g}]", path, line)
    return float(value)


def parse_steps(raw, path: str | None = None, line: int | None = None) -> list[Step]:
    """Validate a list of steps (YAML/Python ``STEPS``); errors carry the line."""
    if not isinstance(raw, list) or not raw:
        raise FileFormatError("'steps' must be a non-empty list", path, line)
    steps = []
    for k, entry in enumerate(raw):
        ln = getattr(entry, "line", None) or line
        if isinstance(entry, str):
            kind, args = entry, {}
        elif isinstance(entry, dict) and len(entry) == 1:
            kind, args = next(iter(entry.items()))
        else:
            raise FileFormatError(f"step {k}: expected a step name or a one-key mapping "
                                  "(e.g. '- takeoff: 5')", path, ln)
        ln = getattr(args, "line", None) or ln
        if kind not in STEP_SCHEMA:
            raise FileFormatError(f"step {k}: unknown step {kind!r} (known: "
                                  f"{', '.join(STEP_SCHEMA)})", path, ln)
        allowed, required, shorthand = STEP_SCHEMA[kind]
        if args is None:
            args = {}
        if not isinstance(args, dict):
            if shorthand is None:
                raise FileFormatError(f"step {k} ({kind}): expected a mapping of options",
                                      path, ln)
            args = {shorthand: args}
        args = dict(args)
        if allowed is not None:
            unknown = set(args) - allowed
            if unknown:
                raise FileFormatError(f"step {k} ({kind}): unknown option(s) "
                                      f"{', '.join(sorted(map(str, unknown)))} (allowed: "
                                      f"{', '.join(sorted(allowed))})", path, ln)
        missing = required - set(args)
        if missing:
            raise FileFormatError(f"step {k} ({kind}): missing {', '.join(sorted(missing))}",
                                  path, ln)
        _check_args(kind, args, f"step {k} ({kind})", path, ln)
        steps.append(Step(kind, args, ln))
    return steps


def _check_args(kind, args, what, path, ln) -> None:
    for key in ("north", "east", "for", "seconds", "tol", "radius", "timeout", "rate"):
        if key in args:
            lo = 0.0 if key in ("for", "seconds", "tol", "radius", "timeout", "rate") else -1e6
            args[key] = _num(args[key], f"{what}: {key}", path, ln, lo, 1e6)
    for key in ("up", "alt"):
        if key in args and args[key] is not None:
            args[key] = _num(args[key], f"{what}: {key}", path, ln, -100, 10000)
    for key in ("roll", "pitch", "yaw"):
        if key in args:
            args[key] = _num(args[key], f"{what}: {key}", path, ln, -360, 360)
    if kind == "attitude":
        thrust = args.get("thrust", "hover")
        if thrust != "hover":
            args["thrust"] = _num(thrust, f"{what}: thrust", path, ln, 0.0, 1.0)
    if kind == "mode":
        try:  # the autopilot is not known before connecting: a name of any
            dialects.parse_any_mode(str(args["mode"]))
        except ValueError as exc:
            raise FileFormatError(f"{what}: {exc}", path, ln) from None
    if kind == "param":
        if not args:
            raise FileFormatError(f"{what}: give NAME: value pairs", path, ln)
        for name, value in args.items():
            if not isinstance(name, str) or not 0 < len(name) <= 16:
                raise FileFormatError(f"{what}: bad parameter name {name!r}", path, ln)
            _num(value, f"{what}: {name}", path, ln)
    if kind == "offboard":
        sps = args["setpoints"]
        if not isinstance(sps, list) or not sps:
            raise FileFormatError(f"{what}: setpoints must be a non-empty list", path, ln)
        for i, sp in enumerate(sps):
            sln = getattr(sp, "line", ln)
            if not isinstance(sp, dict):
                raise FileFormatError(f"{what}: setpoint {i} must be a mapping", path, sln)
            unknown = set(sp) - SETPOINT_KEYS
            if unknown:
                raise FileFormatError(f"{what}: setpoint {i}: unknown key(s) "
                                      f"{', '.join(sorted(unknown))}", path, sln)
            has_pos = {"north", "east", "up"} <= set(sp)
            if has_pos == ("velocity" in sp):
                raise FileFormatError(f"{what}: setpoint {i} needs north, east, up or "
                                      "velocity: [vn, ve, vd] (one of the two)", path, sln)
            if "velocity" in sp:
                vel = sp["velocity"]
                if not isinstance(vel, list) or len(vel) != 3:
                    raise FileFormatError(f"{what}: setpoint {i}: velocity must be [vn, ve, vd]",
                                          path, sln)
                sp["velocity"] = [_num(c, f"{what}: setpoint {i}: velocity", path, sln, -20, 20)
                                  for c in vel]
            for key in ("north", "east", "up", "yaw", "radius"):
                if key in sp:
                    sp[key] = _num(sp[key], f"{what}: setpoint {i}: {key}", path, sln)
            if "for" not in sp and not sp.get("until_reached"):
                raise FileFormatError(f"{what}: setpoint {i} needs 'for' (seconds) or "
                                      "until_reached: true", path, sln)
            if "for" in sp:
                sp["for"] = _num(sp["for"], f"{what}: setpoint {i}: for", path, sln, 0, 3600)


def load_script(path: Path) -> tuple[list[Step] | Callable, float | None]:
    """Steps (or a ``fly(flight)`` function) and the whole-flight timeout from a file."""
    name = str(path)
    if path.suffix == ".py":
        try:
            ns = runpy.run_path(name)
        except SyntaxError as exc:
            raise FileFormatError(f"Python syntax error: {exc.msg}", name, exc.lineno) from None
        except FileNotFoundError:
            raise FileFormatError("no such file", name) from None
        timeout = ns.get("TIMEOUT")
        if callable(ns.get("fly")):
            return ns["fly"], timeout
        if "STEPS" in ns:
            return parse_steps(ns["STEPS"], name), timeout
        raise FileFormatError("a Python flight script must define STEPS or fly(flight)", name)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror}", name) from None
    doc = load_yaml_with_lines(text, name)
    if isinstance(doc, list):
        return parse_steps(doc, name, 1), None
    if not isinstance(doc, dict) or "steps" not in doc:
        raise FileFormatError("expected a mapping with 'steps' (or a list of steps)", name, 1)
    unknown = set(doc) - {"steps", "timeout", "name"}
    if unknown:
        raise FileFormatError(f"unknown key(s) {', '.join(sorted(unknown))}", name, doc.line)
    timeout = doc.get("timeout")
    if timeout is not None:
        timeout = _num(timeout, "timeout", name, doc.line, 0.1, 1e6)
    return parse_steps(doc["steps"], name, doc.line), timeout


# -- the runner ----------------------------------------------------------------------------
def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
    """ZYX Euler angles -> quaternion [w, x, y, z] (body -> NED), as MAVLink ATTITUDE."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


_M = mavlink
_IGNORE_VEL = (_M.POSITION_TARGET_TYPEMASK_VX_IGNORE | _M.POSITION_TARGET_TYPEMASK_VY_IGNORE
               | _M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_IGNORE_POS = (_M.POSITION_TARGET_TYPEMASK_X_IGNORE | _M.POSITION_TARGET_TYPEMASK_Y_IGNORE
               | _M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_IGNORE_ACC = (_M.POSITION_TARGET_TYPEMASK_AX_IGNORE | _M.POSITION_TARGET_TYPEMASK_AY_IGNORE
               | _M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
IGNORE_YAW = _M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
# use x, y, z, yaw (MAVSDK's position mask, 0x9F8) / vx, vy, vz, yaw (0x9C7)
MASK_POSITION_YAW = _IGNORE_VEL | _IGNORE_ACC | _M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
MASK_VELOCITY_YAW = _IGNORE_POS | _IGNORE_ACC | _M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
# SET_ATTITUDE_TARGET: q + thrust, body rates ignored (0x07)
MASK_ATTITUDE = (_M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                 | _M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                 | _M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)


class SetpointStream:
    """Sends the current offboard setpoint at ``rate_hz`` whenever the link waits."""

    def __init__(self, v: Vehicle, rate_hz: float = 20.0):
        self.v, self.period_s = v, 1.0 / rate_hz
        self.send: Callable[[], None] | None = None
        self._next = 0.0
        self.sent = 0

    def __call__(self, now: float) -> None:
        if self.send is not None and now >= self._next:
            self._next = now + self.period_s
            self.send()
            self.sent += 1

    def position(self, north: float, east: float, down: float, yaw_rad: float) -> None:
        v = self.v
        mask = MASK_POSITION_YAW if math.isfinite(yaw_rad) else MASK_POSITION_YAW | IGNORE_YAW
        yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
        self.send = lambda: v.mav.set_position_target_local_ned_send(
            0, v.target_system, v.target_component, mavlink.MAV_FRAME_LOCAL_NED, mask,
            north, east, down, 0, 0, 0, 0, 0, 0, yaw, 0)
        self._next = 0.0

    def velocity(self, vn: float, ve: float, vd: float, yaw_rad: float) -> None:
        v = self.v
        mask = MASK_VELOCITY_YAW if math.isfinite(yaw_rad) else MASK_VELOCITY_YAW | IGNORE_YAW
        yaw = yaw_rad if math.isfinite(yaw_rad) else 0.0
        self.send = lambda: v.mav.set_position_target_local_ned_send(
            0, v.target_system, v.target_component, mavlink.MAV_FRAME_LOCAL_NED, mask,
            0, 0, 0, vn, ve, vd, 0, 0, 0, yaw, 0)
        self._next = 0.0

    def attitude(self, q: list[float], thrust: float) -> None:
        v = self.v
        self.send = lambda: v.mav.set_attitude_target_send(
            0, v.target_system, v.target_component, MASK_ATTITUDE, q, 0, 0, 0, thrust)
        self._next = 0.0


class Flight:
    """The steps of a scripted flight on a connected :class:`Vehicle`; each has a timeout.

    Methods raise :class:`~gcs_tools.errors.GcsError` subclasses on failure (exit codes
    as the CLI's). ``log`` gets one line per event.
    """

    def __init__(self, vehicle: Vehicle, log: Callable[[str], None] = print,
                 deadline: float = math.inf):
        self.v = vehicle
        self.log = log
        self.deadline = deadline  # monotonic; the whole flight's limit

    def _timeout(self, kind: str, given: float | None) -> float:
        t = TIMEOUTS.get(kind, 60.0) if given is None else given
        remaining = self.deadline - time.monotonic()
        if remaining <= 0:
            raise NotReached("flight timeout reached")
        return min(t, remaining)

    # vehicle time -----------------------------------------------------------------------
    def _boot_s(self) -> float | None:
        ms = self.v.state.time_boot_ms
        return None if ms is None else ms / 1000.0

    def wait(self, seconds: float, timeout_s: float | None = None) -> None:
        """Let ``seconds`` of vehicle time pass (wall time if the vehicle's is unknown)."""
        timeout = self._timeout("wait", timeout_s if timeout_s is not None else 3 * seconds + 30)
        t0 = self._boot_s()
        if t0 is None:
            self.v.pump(seconds)
            return
        self.v.wait_until(lambda s: s.time_boot_ms is not None and
                          ((s.time_boot_ms / 1000.0) - t0) % 4294967.296 >= seconds,
                          timeout, f"wait {seconds:g} s")

    # steps ------------------------------------------------------------------------------
    def arm(self, force: bool = False, timeout_s: float | None = None) -> None:
        self.v.arm(force=force, timeout_s=min(1.0, self._timeout("arm", timeout_s)))

    def disarm(self, force: bool = False, timeout_s: float | None = None) -> None:
        self.v.disarm(force=force, timeout_s=min(1.0, self._timeout("disarm", timeout_s)))

    def takeoff(self, alt_m: float | None = None, timeout_s: float | None = None,
                tol_m: float | None = None) -> None:
        """Take off to ``alt_m`` above home and wait until there (PX4: and in HOLD)."""
        timeout = self._timeout("takeoff", timeout_s)
        t0 = time.monotonic()
        if alt_m is None:
            alt_m = self.v.default_takeoff_alt_m()
        self.v.takeoff(alt_m)
        tol = tol_m if tol_m is not None else max(0.3, 0.05 * alt_m)
        self.v.wait_takeoff_done(alt_m, tol_m=tol,
                                 timeout_s=max(0.1, timeout - (time.monotonic() - t0)),
                                 limit_s=timeout)

    def goto(self, north: float, east: float, up: float, yaw: float = math.nan,
             radius: float = 0.5, speed: float = -1.0, timeout_s: float | None = None) -> None:
        """Fly to (north, east, up) [m from home] (DO_REPOSITION); wait within ``radius``."""
        timeout = self._timeout("goto", timeout_s)
        t0 = time.monotonic()
        self.v.goto(north, east, up, yaw_deg=yaw, speed_m_s=speed)
        self.v.wait_position(north, east, up, radius_m=radius,
                             timeout_s=max(0.1, timeout - (time.monotonic() - t0)),
                             limit_s=timeout)

    def offboard(self, setpoints: list[dict], rate: float = 20.0,
                 timeout_s: float | None = None) -> None:
        """Stream position/velocity setpoints in OFFBOARD, each for its ``for`` seconds
        (vehicle time) or ``until_reached``; then switch to HOLD (MAVSDK's offboard.stop)."""
        total = sum(sp.get("for", 10.0) for sp in setpoints)
        timeout = self._timeout("offboard", timeout_s if timeout_s is not None
                                else 3 * total + 30)
        deadline = time.monotonic() + timeout
        stream = SetpointStream(self.v, rate)
        self._load(stream, setpoints[0])
        self.v.periodic.append(stream)
        try:
            self.v.pump(0.3)  # a fresh setpoint before the switch (PX4 requires it)
            self.v.set_mode(self.v.mode_for("offboard"))
            for sp in setpoints:
                self._load(stream, sp)
                left = deadline - time.monotonic()
                if sp.get("until_reached"):
                    r = float(sp.get("radius", 0.5))
                    self.v.wait_position(sp["north"], sp["east"], sp["up"], radius_m=r,
                                         timeout_s=max(0.1, left), limit_s=timeout)
                if "for" in sp:
                    self.wait(sp["for"], timeout_s=max(0.1, deadline - time.monotonic()))
                if not self.v.in_mode("offboard"):
                    offboard = self.v.dialect.mode_name(self.v.mode_for("offboard"))
                    raise NotReached(f"vehicle left {offboard} ({self.v.state.mode_name})")
            self._hold()
        finally:
            self.v.periodic.remove(stream)

    def _hold(self) -> None:
        """Hold where it is after setpoints (PX4: HOLD; ArduCopter: GUIDED holds already)."""
        if not self.v.in_mode("hold"):
            self.v.set_mode(self.v.mode_for("hold"))

    @staticmethod
    def _load(stream: SetpointStream, sp: dict) -> None:
        yaw = math.radians(sp["yaw"]) if "yaw" in sp else math.nan
        if "velocity" in sp:
            stream.velocity(*sp["velocity"], yaw)
        else:
            stream.position(sp["north"], sp["east"], -sp["up"], yaw)

    def hover_thrust(self, timeout_s: float = 3.0) -> float:
        """Collective thrust that holds the vehicle up, 0..1, from its rotor outputs.

        ACTUATOR_OUTPUT_STATUS carries each rotor's speed as a fraction u of its maximum;
        rotor thrust goes with speed squared, so the collective thrust as a fraction of the
        maximum (SET_ATTITUDE_TARGET's thrust) is mean(u^2). Valid while hovering.
        """
        msg = self.v.wait("ACTUATOR_OUTPUT_STATUS", timeout_s, what="ACTUATOR_OUTPUT_STATUS")
        outputs = [u for i, u in enumerate(msg.actuator) if msg.active & (1 << i)]
        if not outputs:
            raise NotReached("no active actuator outputs to estimate the hover thrust")
        return sum(u * u for u in outputs) / len(outputs)

    def attitude(self, roll: float = 0.0, pitch: float = 0.0, yaw: float | None = None,
                 thrust: float | str = "hover", seconds: float = 1.0, rate: float = 50.0,
                 timeout_s: float | None = None) -> None:
        """Hold an attitude (deg) with a collective thrust (0..1 or "hover") for ``seconds``
        of vehicle time in OFFBOARD, then switch to HOLD."""
        timeout = self._timeout("attitude", timeout_s if timeout_s is not None
                                else 3 * seconds + 30)
        if yaw is None:
            att = self.v.state.attitude_rad
            yaw = math.degrees(att[2]) if att else 0.0
        if thrust == "hover":
            thrust = self.hover_thrust()
            self.log(f"    hover thrust estimate {thrust:.3f}")
        q = euler_to_quat(math.radians(roll), math.radians(pitch), math.radians(yaw))
        stream = SetpointStream(self.v, rate)
        stream.attitude(q, float(thrust))
        self.v.periodic.append(stream)
        try:
            self.v.pump(0.2)
            self.v.set_mode(self.v.mode_for("offboard"))
            self.wait(seconds, timeout_s=timeout)
            self._hold()
        finally:
            self.v.periodic.remove(stream)

    def mode(self, mode: str, timeout_s: float | None = None) -> None:
        self.v.set_mode(str(mode), wait_heartbeat_s=self._timeout("mode", timeout_s))

    def param(self, **values) -> None:
        for name, value in values.items():
            cur = self.v.param_get(name)
            self.v.param_set(name, value, ptype=cur.type)

    def check(self, north: float | None = None, east: float | None = None,
              up: float | None = None, tol: float = 0.5, armed: bool | None = None,
              mode: str | None = None, landed: bool | None = None) -> None:
        """Fail (CheckFailed) unless the vehicle is where/how the script says."""
        s = self.v.state
        self.v.pump(0.1)
        problems = []
        if any(c is not None for c in (north, east, up)):
            if s.pos_ned_m is None:
                problems.append("no position yet")
            else:
                n, e, d = s.pos_ned_m
                for name, want, got in (("north", north, n), ("east", east, e), ("up", up, -d)):
                    if want is not None and abs(got - want) > tol:
                        problems.append(f"{name} {got:.2f} m, expected {want:g} ± {tol:g}")
        if armed is not None and s.armed != bool(armed):
            problems.append(f"armed is {s.armed}, expected {bool(armed)}")
        if mode is not None and s.mode != self.v.dialect.parse_mode(str(mode)):
            problems.append(f"mode {s.mode_name}, expected {mode}")
        if landed is not None and bool(s.landed) != bool(landed):
            problems.append(f"{'landed' if s.landed else 'not landed'}, "
                            f"expected {'landed' if landed else 'in the air'}")
        if problems:
            raise CheckFailed("check: " + "; ".join(problems))

    def land(self, timeout_s: float | None = None) -> None:
        """Land where it is; wait until landed and disarmed."""
        timeout = self._timeout("land", timeout_s)
        self.v.land()
        self.v.wait_landed(disarmed=True, timeout_s=timeout)

    def rtl(self, timeout_s: float | None = None) -> None:
        timeout = self._timeout("rtl", timeout_s)
        self.v.rtl()
        self.v.wait_landed(disarmed=True, timeout_s=timeout)

    # the YAML/STEPS interpreter ---------------------------------------------------------
    def run_step(self, step: Step) -> None:
        a = dict(step.args)
        t = a.pop("timeout", None)
        k = step.kind
        if k in ("arm", "disarm"):
            getattr(self, k)(force=bool(a.get("force", False)), timeout_s=t)
        elif k == "takeoff":
            self.takeoff(a.get("alt"), timeout_s=t, tol_m=a.get("tol"))
        elif k == "goto":
            self.goto(a["north"], a["east"], a["up"], yaw=a.get("yaw", math.nan),
                      radius=a.get("radius", 0.5), speed=a.get("speed", -1.0), timeout_s=t)
        elif k == "offboard":
            self.offboard(a["setpoints"], rate=a.get("rate", 20.0), timeout_s=t)
        elif k == "attitude":
            self.attitude(a.get("roll", 0.0), a.get("pitch", 0.0), a.get("yaw"),
                          a.get("thrust", "hover"), a["for"], a.get("rate", 50.0), timeout_s=t)
        elif k == "wait":
            self.wait(a["seconds"], timeout_s=t)
        elif k == "mode":
            self.mode(a["mode"], timeout_s=t)
        elif k == "param":
            self.param(**a)
        elif k == "check":
            self.check(**a)
        elif k in ("land", "rtl"):
            getattr(self, k)(timeout_s=t)
        else:  # pragma: no cover - parse_steps refuses unknown kinds
            raise FileFormatError(f"unknown step {k}")


def run_steps(v: Vehicle, steps: list[Step], timeout_s: float | None = None,
              log: Callable[[str], None] = print) -> list[dict]:
    """Run parsed steps; returns one record per step run (raises on the first failure)."""
    flight = Flight(v, log, time.monotonic() + timeout_s if timeout_s else math.inf)
    records = []
    for i, step in enumerate(steps):
        t0, b0 = time.monotonic(), v.state.time_boot_ms
        log(f"step {i}: {step.describe()}")
        try:
            flight.run_step(step)
        except GcsError as exc:
            where = f" (line {step.line})" if step.line else ""
            records.append({"step": i, "kind": step.kind, "ok": False, "error": str(exc)})
            exc.args = (f"step {i} {step.kind}{where}: {exc}",)
            exc.records = records
            raise
        b1 = v.state.time_boot_ms
        rec = {"step": i, "kind": step.kind, "ok": True,
               "wall_s": round(time.monotonic() - t0, 3),
               "vehicle_s": round((b1 - b0) / 1000.0, 3) if b0 is not None and b1 is not None
               else None}
        records.append(rec)
    return records


# -- CLI -----------------------------------------------------------------------------------
def add_parser(sub, common) -> None:
    import argparse

    p = sub.add_parser("fly", parents=[common], help="run a scripted flight (YAML or Python)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("script", type=Path, help="flight script: .yaml/.yml or .py")
    p.add_argument("--check-only", action="store_true",
                   help="parse the script and list its steps; do not connect")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="write the step records as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    program, timeout = load_script(args.script)  # a bad script fails before connecting
    if args.check_only:
        if callable(program):
            print(f"{args.script}: Python fly(flight) function")
        else:
            for i, step in enumerate(program):
                print(f"{i:>3}  {step.describe()}" + (f"  (line {step.line})" if step.line else ""))
        return Exit.OK

    def log(text: str) -> None:
        print(text, flush=True)

    records: list[dict] = []
    t0 = time.monotonic()
    try:
        with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
            v.on_statustext = lambda sev, text: log(f"    [{sev}] {text}")
            try:
                if callable(program):
                    flight = Flight(v, log, time.monotonic() + timeout if timeout else math.inf)
                    program(flight)
                else:
                    records = run_steps(v, program, timeout, log)
            finally:
                for text in v.warnings:
                    log(f"warning: {text}")
    except GcsError as exc:
        records = getattr(exc, "records", records)
        if args.json:
            args.json.write_text(json.dumps({"ok": False, "error": str(exc),
                                             "steps": records}, indent=1) + "\n")
        raise
    print(f"flight OK: {len(records) or 'script'} steps in {time.monotonic() - t0:.1f} s wall")
    if args.json:
        args.json.write_text(json.dumps({"ok": True, "steps": records}, indent=1) + "\n")
    return Exit.OK
