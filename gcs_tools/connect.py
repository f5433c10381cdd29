"""``connect`` / ``status``: wait for a heartbeat, show the vehicle; ``--monitor`` live view.

The monitor redraws in place with ANSI escapes (cursor home + clear) when stdout is a
terminal, and prints one block per refresh otherwise (``--plain`` forces that), so it also
works in a CI log. It shows identity, mode, armed, landed state, battery, position, the
mission, the vehicle's TIMING_* report, recent STATUSTEXT, and the rate of every stream.
"""

from __future__ import annotations

import json
import math
import sys
import time

from gcs_tools import px4
from gcs_tools.errors import Exit, NotReached, NoVehicle, Timeout
from gcs_tools.link import Vehicle, VehicleState, mavlink

_CAPABILITIES = {bit: e.name.removeprefix("MAV_PROTOCOL_CAPABILITY_")
                 for bit, e in mavlink.enums["MAV_PROTOCOL_CAPABILITY"].items()
                 if not e.name.endswith("ENUM_END")}
_AUTOPILOTS = {mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot", mavlink.MAV_AUTOPILOT_PX4: "PX4",
               mavlink.MAV_AUTOPILOT_GENERIC: "generic"}
_TYPES = {mavlink.MAV_TYPE_QUADROTOR: "quadrotor", mavlink.MAV_TYPE_HEXAROTOR: "hexarotor",
          mavlink.MAV_TYPE_OCTOROTOR: "octorotor", mavlink.MAV_TYPE_FIXED_WING: "fixed wing"}


def add_parser(sub, common) -> None:
    for name, helptext in (("connect", "wait for a heartbeat and show the vehicle"),
                           ("status", "one-shot vehicle status (as connect)")):
        p = sub.add_parser(name, parents=[common], help=helptext, description=__doc__)
        p.add_argument("--monitor", action="store_true",
                       help="live view, refreshed in place, until Ctrl-C or --duration")
        p.add_argument("--interval", type=float, default=0.5, metavar="S",
                       help="monitor refresh interval [s] (default %(default)g)")
        p.add_argument("--duration", type=float, default=None, metavar="S",
                       help="stop the monitor after S seconds")
        p.add_argument("--plain", action="store_true",
                       help="monitor without ANSI redraw (one block per refresh)")
        p.add_argument("--json", action="store_true", help="print the status as JSON")
        p.set_defaults(func=run)


def _version_text(msg) -> str:
    if msg is None:
        return "?"
    v = int(msg.flight_sw_version)
    custom = bytes(msg.flight_custom_version).split(b"\x00", 1)[0].decode("ascii", "replace")
    caps = [name for bit, name in _CAPABILITIES.items() if msg.capabilities & bit]
    return f"{custom or 'firmware'} {v >> 24}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}, " \
           f"capabilities {' '.join(caps)}"


def status_dict(v: Vehicle, version=None) -> dict:
    """The vehicle's status as plain data (the JSON of ``status --json``)."""
    s = v.state
    d = {
        "sysid": s.sysid, "compid": s.compid,
        "autopilot": _AUTOPILOTS.get(s.autopilot, str(s.autopilot)),
        "type": _TYPES.get(s.mav_type, str(s.mav_type)),
        "mode": s.mode_name, "custom_mode": list(s.mode) if isinstance(s.mode, tuple)
        else s.mode, "armed": s.armed,
        "system_status": px4.SYSTEM_STATES.get(s.system_status, str(s.system_status)),
        "landed_state": px4.LANDED_STATES.get(s.landed_state, None), "landed": s.landed,
        "battery_v": s.battery_v, "battery_pct": s.battery_pct, "load_pct": s.load_pct,
        "position_ned_m": list(s.pos_ned_m) if s.pos_ned_m else None,
        "velocity_ned_m_s": list(s.vel_ned_m_s) if s.vel_ned_m_s else None,
        "attitude_deg": [math.degrees(a) for a in s.attitude_rad] if s.attitude_rad else None,
        "global": dict(zip(("lat_deg", "lon_deg", "alt_amsl_m", "alt_rel_m"), s.global_pos,
                           strict=True)) if s.global_pos else None,
        "home": dict(zip(("lat_deg", "lon_deg", "alt_amsl_m"), s.home, strict=True))
        if s.home else None,
        "mission": {"seq": s.mission_seq, "total": s.mission_total,
                    "state": px4.MISSION_STATES.get(s.mission_state, s.mission_state)},
        "timing": dict(sorted(s.named.items())),
        "rates_hz": {k: round(r, 2) for k, r in v.rates.rates().items()},
        "vehicle_clock_speed": v.vehicle_clock_speed,
        "streams_requested": dict(v.streams),
    }
    if version is not None:
        d["version"] = _version_text(version)
    return d


def format_status(v: Vehicle, version=None, lost_s: float | None = None) -> list[str]:
    s: VehicleState = v.state
    lines = []
    ident = f"sysid {s.sysid} compid {s.compid}, {_AUTOPILOTS.get(s.autopilot, s.autopilot)} " \
            f"{_TYPES.get(s.mav_type, s.mav_type)}"
    if version is not None:
        ident += f", {_version_text(version)}"
    lines.append(f"vehicle   {ident}")
    if lost_s is not None:
        lines.append(f"LINK LOST  no HEARTBEAT for {lost_s:.1f} s")
    landed = px4.LANDED_STATES.get(s.landed_state) if v.expects("EXTENDED_SYS_STATE") else \
        None
    if landed is None:
        landed = {True: "landed", False: "in the air", None: "?"}[s.landed]
    status = px4.SYSTEM_STATES.get(s.system_status, "?")
    lines.append(f"mode      {s.mode_name:<9} {'ARMED' if s.armed else 'disarmed':<9} "
                 f"{status:<9} {landed}")
    bat = f"{s.battery_v:.2f} V" if s.battery_v is not None else "? V"
    pct = f"{s.battery_pct} %" if s.battery_pct is not None else "? %"
    load = f"{s.load_pct:.1f} %" if s.load_pct is not None else "?"
    lines.append(f"battery   {bat} {pct}   load {load}")
    if s.pos_ned_m is not None:
        n, e, d = s.pos_ned_m
        vn, ve, vd = s.vel_ned_m_s
        lines.append(f"position  N {n:8.2f} E {e:8.2f} D {d:8.2f} m  (alt {-d:.2f} m)  "
                     f"v {math.hypot(vn, ve):.2f} m/s horiz {-vd:+.2f} m/s up")
    if s.attitude_rad is not None:
        r, p, y = (math.degrees(a) for a in s.attitude_rad)
        lines.append(f"attitude  roll {r:7.2f}  pitch {p:7.2f}  yaw {y:7.2f} deg")
    if s.global_pos is not None:
        lat, lon, amsl, rel = s.global_pos
        lines.append(f"global    {lat:.7f} {lon:.7f}  {amsl:.2f} m AMSL  {rel:.2f} m rel")
    if s.home is not None:
        lines.append(f"home      {s.home[0]:.7f} {s.home[1]:.7f}  {s.home[2]:.2f} m AMSL")
    if s.mission_total is not None:
        total = s.mission_total if s.mission_total != 0xFFFF else 0
        lines.append(f"mission   item {s.mission_seq} of {total}, "
                     f"{px4.MISSION_STATES.get(s.mission_state, '?')}, "
                     f"reached {sorted(s.reached) if s.reached else '-'}")
    if s.named:
        lines.append("timing    " + "  ".join(f"{k} {val:g}" for k, val in sorted(s.named.items())))
    speed = v.vehicle_clock_speed
    if speed is not None and s.time_boot_ms is not None:
        lines.append(f"clock     vehicle time {s.time_boot_ms / 1000:.1f} s, running x{speed:.2f} "
                     "of wall time")
    return lines


def format_rates(v: Vehicle, columns: int = 3) -> list[str]:
    rates = v.rates.rates()
    cells = [f"{name[:24]:<24} {hz:6.1f} Hz" for name, hz in rates.items()]
    rows = ["streams   (arrival rate over the last 3 s, wall time)"]
    for i in range(0, len(cells), columns):
        rows.append("  " + "   ".join(cells[i:i + columns]))
    return rows


def _gather(v: Vehicle, timeout_s: float = 2.0) -> None:
    """Wait (softly) until the periodic messages a status needs have all been heard."""
    need = [n for n in ("SYS_STATUS", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
                        "EXTENDED_SYS_STATE", "ATTITUDE") if v.expects(n)]
    try:
        v.wait_until(lambda s: all(n in v.last for n in need) and
                     v.vehicle_clock_speed is not None, timeout_s, "telemetry")
    except NotReached:
        pass


def run(args) -> int:
    v = Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid)
    with v:
        _gather(v)
        try:
            version = v.autopilot_version(timeout_s=0.5)
        except (Timeout, Exception):  # noqa: BLE001 - the status is useful without it
            version = None
        try:
            v.home(timeout_s=1.0)
        except Timeout:
            pass
        if not args.monitor:
            if args.json:
                print(json.dumps(status_dict(v, version), indent=1))
            else:
                print("\n".join(format_status(v, version)))
            return Exit.OK
        return monitor(v, version, args.interval, args.duration,
                       plain=args.plain or not sys.stdout.isatty())


def monitor(v: Vehicle, version, interval_s: float, duration_s: float | None,
            plain: bool) -> int:
    end = math.inf if duration_s is None else time.monotonic() + duration_s
    texts: list[str] = []
    v.on_statustext = lambda sev, text: texts.append(f"[{sev}] {text}")
    out = sys.stdout
    if not plain:
        out.write("\x1b[?25l")  # hide the cursor
    try:
        while time.monotonic() < end:
            v.pump(min(interval_s, max(0.0, end - time.monotonic())))
            last = v.state.last_heartbeat_s
            lost = time.monotonic() - last if last is not None else None
            lines = format_status(v, version, lost if lost and lost > 3.0 else None)
            lines += format_rates(v)
            if texts:
                lines.append("messages")
                lines += [f"  {t}" for t in texts[-5:]]
            if plain:
                out.write("\n".join(lines) + "\n\n")
            else:
                out.write("\x1b[H\x1b[J" + "\n".join(lines) + "\n")
            out.flush()
    except KeyboardInterrupt:
        pass
    finally:
        if not plain:
            out.write("\x1b[?25h")
            out.flush()
    if v.state.last_heartbeat_s is None:
        raise NoVehicle("vehicle lost")
    return Exit.OK
