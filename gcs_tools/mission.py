"""``mission upload | download | clear | run | check``: missions from and to files.

``run FILE`` is a scripted mission in one command: upload, arm, take off, fly the mission,
wait for its end, land (unless the mission landed itself) and print a summary — vehicle
time, items reached, maximum cross-track error — then exit 0 only if every item was
reached (and the cross-track error stayed under ``--max-xtrack`` when given). Usable as a
CI step::

    python -m gcs_tools mission run square.yaml --max-xtrack 1.5 --json summary.json

Cross-track error is the distance from the vehicle to the planned path: the polyline
through the point where the mission started and every navigation item with a position,
in order (corner blending shows up as cross-track error at the corners).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from gcs_tools import missionfile as mf
from gcs_tools.errors import CheckFailed, Exit, FileFormatError, Timeout
from gcs_tools.link import Vehicle, _command_name, mavlink


def add_parser(sub, common) -> None:
    p = sub.add_parser("mission", help="upload, download, clear, run or check a mission",
                       description=__doc__, formatter_class=_raw())
    msub = p.add_subparsers(dest="mission_command", metavar="ACTION", required=True)

    def file_args(q):
        q.add_argument("file", type=Path, help="QGC WPL 110 (.waypoints/.txt), .plan, "
                       ".yaml or .csv")
        q.add_argument("--home-item", choices=("auto", "keep", "skip"), default="auto",
                       help="WPL line 0: auto = drop it when it is a home item (QGC), "
                            "keep = fly it (MAVProxy), skip = always drop it")

    q = msub.add_parser("upload", parents=[common], help="upload a mission file")
    file_args(q)
    q.add_argument("--verify", action="store_true",
                   help="download it again and compare item by item")
    q.set_defaults(func=cmd_upload)

    q = msub.add_parser("download", parents=[common],
                        help="download the mission to a file (.plan or QGC WPL 110; - = stdout)")
    q.add_argument("file", help="output file (.plan -> JSON, else QGC WPL 110; - for stdout)")
    q.set_defaults(func=cmd_download)

    q = msub.add_parser("clear", parents=[common], help="clear the vehicle's mission")
    q.set_defaults(func=cmd_clear)

    q = msub.add_parser("check", help="parse a mission file and print its items (no vehicle)")
    file_args(q)
    q.add_argument("--origin", default=None, metavar="LAT,LON[,ALT]",
                   help="origin for a YAML mission in frame 'relative' without one")
    q.set_defaults(func=cmd_check)

    q = msub.add_parser("run", parents=[common], description=__doc__,
                        formatter_class=_raw(),
                        help="upload, arm, take off, fly, land, print a summary")
    file_args(q)
    q.add_argument("--takeoff-alt", type=float, default=None, metavar="M",
                   help="takeoff altitude above home [m] (default: the first item's, else "
                        "the vehicle's MIS_TAKEOFF_ALT)")
    q.add_argument("--mission-timeout", type=float, default=600.0, metavar="S",
                   help="limit for the mission itself [s wall] (default %(default)g)")
    q.add_argument("--step-timeout", type=float, default=90.0, metavar="S",
                   help="limit for takeoff and for landing [s wall] (default %(default)g)")
    q.add_argument("--max-xtrack", type=float, default=None, metavar="M",
                   help="fail (exit 1) if the cross-track error exceeds M metres")
    q.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="also write the summary as JSON")
    q.add_argument("--quiet", "-q", action="store_true", help="summary only, no progress")
    q.set_defaults(func=cmd_run)


def _raw():
    import argparse

    return argparse.RawDescriptionHelpFormatter


# -- helpers -------------------------------------------------------------------------------
def load_for_vehicle(path: Path, home_item: str, v: Vehicle | None) -> mf.Mission:
    """Read a mission file; a YAML in frame 'relative' without origin uses the vehicle's home."""
    origin = None
    if v is not None and mf.needs_origin(path):
        origin = v.home()
    return mf.load(path, origin=origin, home_item=home_item)


def format_items(items: list[mf.MissionItem]) -> list[str]:
    lines = [f"{'seq':>4} {'frame':>5} {'command':<22} {'p1':>8} {'p2':>8} {'p3':>8} {'p4':>8} "
             f"{'x':>12} {'y':>12} {'z':>9}"]
    for it in items:
        x, y = mf.from_int_xy(it.x, it.frame), mf.from_int_xy(it.y, it.frame)
        lines.append(f"{it.seq:>4} {it.frame:>5} {_command_name(it.command)[:22]:<22} "
                     f"{it.param1:>8.3g} {it.param2:>8.3g} {it.param3:>8.3g} {it.param4:>8.3g} "
                     f"{x:>12.7g} {y:>12.7g} {it.z:>9.3f}")
    return lines


def _progress(label: str, quiet: bool = False):
    if quiet or not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        sys.stderr.write(f"\r{label} {done}/{total}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


# -- subcommands ---------------------------------------------------------------------------
def cmd_check(args) -> int:
    origin = None
    if args.origin:
        try:
            origin = tuple(float(t) for t in args.origin.split(","))
        except ValueError:
            origin = ()
        if len(origin) not in (2, 3):
            raise FileFormatError(f"--origin {args.origin!r}: expected LAT,LON[,ALT]")
    m = mf.load(args.file, origin=origin, home_item=args.home_item)
    print(f"{args.file}: {m.source}, {len(m)} items"
          + (f", planned home {m.home[0]:.7f} {m.home[1]:.7f} {m.home[2]:.1f} m" if m.home else ""))
    print("\n".join(format_items(m.items)))
    return Exit.OK


def cmd_upload(args) -> int:
    # parse before connecting: a bad file never reaches the vehicle
    if not mf.needs_origin(args.file):
        mission = mf.load(args.file, home_item=args.home_item)
    else:
        mission = None
    with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
        if mission is None:
            mission = load_for_vehicle(args.file, args.home_item, v)
        t0 = time.monotonic()
        v.mission_upload(mission.items, progress=_progress("upload"))
        print(f"uploaded {len(mission)} items from {args.file} in "
              f"{time.monotonic() - t0:.2f} s")
        if args.verify:
            back = v.mission_download()
            sent = v.uploaded_items  # the file's items as this vehicle takes them
            bad = [i for i, (a, b) in enumerate(zip(sent, back, strict=False))
                   if not a.same_as(b)]
            if len(back) != len(mission) or bad:
                raise CheckFailed(f"verify: downloaded {len(back)} items, differing at "
                                  f"{bad or 'the end'}")
            print(f"verified: {len(back)} items match")
    return Exit.OK


def cmd_download(args) -> int:
    with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
        items = v.mission_download(progress=_progress("download"))
        try:
            home = v.home(timeout_s=2.0)
        except Timeout:
            home = v.mission_home  # ArduPilot's item 0, if it sent one
    mission = mf.Mission(items, home)
    if args.file == "-":
        sys.stdout.write(mf.write_wpl(mission))
        return Exit.OK
    kind = mf.save(args.file, mission)
    fmt = ".plan" if kind == "plan" else "QGC WPL 110"
    print(f"downloaded {len(items)} items to {args.file} ({fmt})")
    return Exit.OK


def cmd_clear(args) -> int:
    with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
        v.mission_clear()
    print("mission cleared")
    return Exit.OK


# -- run -----------------------------------------------------------------------------------
def _segment_distance(p, a, b) -> float:
    ab = [b[i] - a[i] for i in range(3)]
    ap = [p[i] - a[i] for i in range(3)]
    denom = sum(c * c for c in ab)
    t = 0.0 if denom < 1e-12 else max(0.0, min(1.0, sum(ap[i] * ab[i] for i in range(3)) / denom))
    return math.dist(p, [a[i] + t * ab[i] for i in range(3)])


def cross_track_m(p, path) -> float:
    """Distance from point ``p`` to the polyline ``path`` (NED, m)."""
    if len(path) == 1:
        return math.dist(p, path[0])
    return min(_segment_distance(p, a, b) for a, b in zip(path[:-1], path[1:], strict=True))


def planned_path(items, home, start_ned) -> list[tuple[float, float, float]]:
    """The polyline the mission should follow, from ``start_ned`` (NED, m).

    Navigation items with a position in order; a takeoff climbs straight up; a landing
    goes to its point (or stays where it is) and descends to the ground (z = 0). Stops at
    an RTL item (its path depends on RTL_RETURN_ALT; not judged).
    """
    path = [tuple(start_ned)]
    for it in items:
        if it.command == mf.NAV_RETURN_TO_LAUNCH:
            break
        pos = mf.item_ned(it, home)
        last = path[-1]
        if it.command == mf.NAV_LAND:
            has_xy = pos is not None and not any(math.isnan(c) for c in pos[:2])
            x, y = (pos[0], pos[1]) if has_xy else (last[0], last[1])
            path += [(x, y, last[2]), (x, y, 0.0)]
            break
        if pos is None or any(math.isnan(c) for c in pos):
            # a global item at x = y = 0 means "here": a climb or descent where it is
            if it.command in mf.NAV_POSITION_COMMANDS and it.frame in mf.GLOBAL_FRAMES and \
                    it.x == 0 and it.y == 0 and math.isfinite(it.z):
                relative = it.frame not in (mf.FRAME_GLOBAL, mf.FRAME_GLOBAL_INT)
                if relative or home is not None:
                    path.append((last[0], last[1], -(it.z if relative else it.z - home[2])))
            continue
        if it.command == mf.NAV_TAKEOFF:
            pos = (last[0], last[1], pos[2])  # straight up from where it is
        path.append(pos)
    return path


def judged_until(items) -> int:
    """Items before this seq are judged for cross-track (the first RTL ends it)."""
    return next((it.seq for it in items if it.command == mf.NAV_RETURN_TO_LAUNCH), len(items))


def _takeoff_alt(items, home, default) -> float:
    for it in items:
        pos = mf.item_ned(it, home)
        if it.command == mf.NAV_TAKEOFF:
            if pos is not None and math.isfinite(pos[2]):
                return -pos[2]
            if it.frame in mf.GLOBAL_FRAMES and math.isfinite(it.z):
                return it.z if it.frame in mf.RELATIVE_FRAMES else it.z - home[2]
        if pos is not None and math.isfinite(pos[2]) and it.command == mf.NAV_WAYPOINT:
            return -pos[2]
    return default


def run_mission(v: Vehicle, mission: mf.Mission, *, takeoff_alt_m: float | None = None,
                mission_timeout_s: float = 600.0, step_timeout_s: float = 90.0,
                log=print) -> dict:
    """Upload, arm, take off, fly ``mission``, land; return the summary (see module doc).

    Raises CommandRejected/MissionRejected/Timeout/NoVehicle on the way; the summary's
    ``completed`` says whether every item was reached.
    """
    items = mission.items
    if not items:
        raise FileFormatError("the mission has no items")
    home = v.home()
    v.mission_upload(items)
    log(f"uploaded {len(items)} items")
    s = v.state
    wall0 = time.monotonic()
    boot0 = s.time_boot_ms
    if not s.armed or s.landed in (True, None):
        if takeoff_alt_m is None:
            takeoff_alt_m = _takeoff_alt(items, home, v.default_takeoff_alt_m())
        takeoff_alt_m = max(takeoff_alt_m, 1.0)
        v.takeoff(takeoff_alt_m)  # arms first (ArduCopter: in GUIDED)
        log(f"taking off to {takeoff_alt_m:.1f} m")
        v.wait_takeoff_done(takeoff_alt_m, tol_m=max(0.3, 0.05 * takeoff_alt_m),
                            timeout_s=step_timeout_s)
    start = s.pos_ned_m
    path = planned_path(items, home, start)
    judge_end = judged_until(items)
    offset = v.mission_seq_offset  # vehicle seq of the file's item 0 (ArduPilot: home is 0)
    s.reached.clear()
    s.mission_state = None
    mission_boot0 = s.time_boot_ms
    v.mission_start(0)
    log("mission started")
    deadline = time.monotonic() + mission_timeout_s
    max_xt, seen_active, last_seq = 0.0, False, None
    max_alt = -math.inf
    n_samples = 0
    outcome = "timeout"
    active, complete = mavlink.MISSION_STATE_ACTIVE, mavlink.MISSION_STATE_COMPLETE
    while time.monotonic() < deadline:
        msg = v.recv(("LOCAL_POSITION_NED", "MISSION_CURRENT", "HEARTBEAT"), 0.5)
        v.check_link()
        if msg is None:
            continue
        if s.mission_state == active:
            seen_active = True
        in_mission = v.in_mode("mission")
        if msg.get_type() == "LOCAL_POSITION_NED" and seen_active and in_mission and \
                (s.mission_seq is None or s.mission_seq - offset < judge_end):
            p = (msg.x, msg.y, msg.z)
            max_xt = max(max_xt, cross_track_m(p, path))
            max_alt = max(max_alt, -msg.z)
            n_samples += 1
        if s.mission_seq != last_seq and s.mission_seq is not None and seen_active:
            last_seq = s.mission_seq
            log(f"item {last_seq - offset}, reached {sorted(r - offset for r in s.reached)}")
        if seen_active and s.mission_state == complete:
            outcome = "complete"
            break
        if seen_active and not in_mission and not s.armed:
            outcome = "disarmed"
            break
        if seen_active and not in_mission and s.mission_state != active:
            outcome = f"left {v.dialect.mode_name(v.mode_for('mission'))} mode ({s.mode_name})"
            break
    mission_boot1 = s.time_boot_ms
    mission_wall = time.monotonic() - wall0
    if outcome == "timeout":
        log(f"mission not finished within {mission_timeout_s:g} s")
    landed_by_mission = bool(s.landed)
    if not landed_by_mission and s.armed:
        log("landing")
        v.land()
    v.wait_landed(disarmed=True, timeout_s=step_timeout_s)
    log("landed and disarmed")
    reached = sorted(r - offset for r in s.reached if r >= offset)
    nav_seqs = [it.seq for it in items]
    summary = {
        "file_items": len(items),
        "items_reached": len(set(reached) & set(nav_seqs)),
        "reached": reached,
        "outcome": outcome,
        "completed": outcome == "complete" and set(nav_seqs) <= set(reached),
        "mission_duration_s": _dt_s(mission_boot0, mission_boot1),
        "total_duration_s": _dt_s(boot0, s.time_boot_ms),
        "wall_duration_s": round(time.monotonic() - wall0, 2),
        "mission_wall_s": round(mission_wall, 2),
        "max_cross_track_m": round(max_xt, 3),
        "max_alt_m": round(max_alt, 2) if n_samples else None,
        "takeoff_alt_m": takeoff_alt_m,
        "final_position_ned_m": [round(c, 2) for c in s.pos_ned_m] if s.pos_ned_m else None,
        "path_points": len(path),
        "samples": n_samples,
    }
    return summary


def _dt_s(ms0, ms1) -> float | None:
    if ms0 is None or ms1 is None:
        return None
    return round(((ms1 - ms0) & 0xFFFFFFFF) / 1000.0, 2)


def format_summary(sm: dict) -> list[str]:
    return [
        f"mission   {'COMPLETED' if sm['completed'] else 'NOT COMPLETED'} ({sm['outcome']})",
        f"items     {sm['items_reached']} of {sm['file_items']} reached {sm['reached']}",
        f"duration  mission {sm['mission_duration_s']} s, takeoff to landed "
        f"{sm['total_duration_s']} s (vehicle time); wall {sm['wall_duration_s']} s",
        f"track     max cross-track error {sm['max_cross_track_m']:.3f} m over "
        f"{sm['samples']} samples; max altitude {sm['max_alt_m']} m",
        f"final     position NED {sm['final_position_ned_m']} m",
    ]


def cmd_run(args) -> int:
    mission = None if mf.needs_origin(args.file) else mf.load(args.file,
                                                              home_item=args.home_item)
    log = (lambda _t: None) if args.quiet else (lambda t: print(f"  {t}", flush=True))
    with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
        if mission is None:
            mission = load_for_vehicle(args.file, args.home_item, v)
        v.on_statustext = None if args.quiet else \
            (lambda sev, text: print(f"  [{sev}] {text}", flush=True))
        summary = run_mission(v, mission, takeoff_alt_m=args.takeoff_alt,
                              mission_timeout_s=args.mission_timeout,
                              step_timeout_s=args.step_timeout, log=log)
    summary["file"] = str(args.file)
    failures = []
    if not summary["completed"]:
        failures.append(f"mission not completed ({summary['outcome']})")
    if args.max_xtrack is not None and summary["max_cross_track_m"] > args.max_xtrack:
        failures.append(f"cross-track {summary['max_cross_track_m']:.3f} m > "
                        f"{args.max_xtrack:g} m")
    summary["failures"] = failures
    print("\n".join(format_summary(summary)))
    if args.json is not None:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
    if failures:
        raise CheckFailed("; ".join(failures))
    return Exit.OK


__all__ = ["run_mission", "cross_track_m", "planned_path"]
