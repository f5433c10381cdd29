"""``python -m fc``: the emulator, and its headless runs.

    python -m fc                      start the emulator (real time, MAVLink on UDP)
    python -m fc run ...              fly a trajectory headless in lockstep, write a log
    python -m fc compare ...          fly it with both controllers, write a report
    python -m fc params-doc           print the parameter reference (docs/PARAMETERS.md)
    python -m fc airframes            list the airframe presets
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
from pathlib import Path

from fc import single_threaded_blas
from fc.clock import DEFAULT_TICKS_PER_WAKE  # stdlib only: --help stays quick

single_threaded_blas()  # before anything loads numpy

DEFAULT_AIRFRAME = "x500"


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError("expected lat,lon,alt (degrees, degrees, m AMSL)"
                                         ) from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"home {text!r} out of range")
    return lat, lon, alt


def _udp_out(text: str) -> tuple[str, int]:
    """``udp:HOST:PORT`` or ``HOST:PORT`` (MAVProxy's --out form)."""
    body = text.removeprefix("udp:").removeprefix("udpout:")
    host, _, port = body.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"expected udp:HOST:PORT, got {text!r}")
    return host, int(port)


def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return int(text)


def _add_vehicle_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airframe", default=DEFAULT_AIRFRAME,
                   help="airframe preset name or TOML path (default %(default)s; "
                        "`python -m fc airframes` lists them)")
    p.add_argument("--controller", default=None,
                   help="quat or lqr (default: the CTRL_TYPE parameter, quat)")
    p.add_argument("--rate", type=int, default=1000, help="base (physics) rate [Hz]")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m fc", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_vehicle_args(parser)
    parser.add_argument("--speedup", type=_positive, default=1.0,
                        help="simulated time per wall time (default 1 = real time)")
    parser.add_argument("--ticks-per-wake", type=_positive_int, default=DEFAULT_TICKS_PER_WAKE,
                        metavar="N",
                        help="paced runs: wake every N ticks and run them back to back "
                             "(default %(default)s: 100 wake-ups/s at 1 kHz, ~3.5 %% of a core "
                             "instead of ~8 %% with 1; ticks up to N-1 periods early, telemetry "
                             "in bursts; datagrams are still answered between wake-ups)")
    parser.add_argument("--lockstep", action="store_true",
                        help="run ticks back to back, as fast as the CPU allows")
    parser.add_argument("--home", type=_home, default=None,
                        help="home as lat,lon,alt_amsl (default PX4 SITL's, Zurich)")
    parser.add_argument("--instance", "-I", type=int, default=0,
                        help="vehicle instance N (0..9): sysid 1+N, MAVSDK port 14540+N, own ports "
                             "18570+N/14580+N, as PX4's multi-vehicle SITL")
    parser.add_argument("--out", type=_udp_out, action="append", default=None,
                        help="MAVLink output udp:HOST:PORT (repeatable; default "
                             "127.0.0.1:14550 and 127.0.0.1:14540)")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="where parameters and the mission persist "
                             "(default ./quadfc-data/vehicle<N>)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="where the ULog flight logs go, one per arming "
                             "(default <data-dir>/logs)")
    parser.add_argument("--no-log", action="store_true", help="write no flight log")
    parser.add_argument("--duration", type=_positive, default=None,
                        help="stop after this many simulated seconds")
    parser.add_argument("--quiet", action="store_true", help="no timing summary on exit")
    parser.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                        help="what the vehicle says it is to the ground (default %(default)s): "
                             "ardupilot is ArduCopter's HEARTBEAT, modes, parameter names, "
                             "C-cast parameter encoding, home as mission item 0, and streams "
                             "off until requested (README, 'ArduCopter identity')")
    parser.add_argument("--signing-key-file", type=Path, default=None, metavar="PATH",
                        help="MAVLink 2 signing: accept only frames signed with this key "
                             "and sign what is sent (file mode 0600; `python -m gcs_tools "
                             "signing setup` writes one; docs/SECURITY.md)")
    sub = parser.add_subparsers(dest="command")

    run = sub.add_parser("run", help="fly a trajectory headless in lockstep")
    _add_vehicle_args(run)
    run.add_argument("--trajectory", default="step", help="trajectory name")
    run.add_argument("--duration", type=_positive, default=None,
                     help="simulated seconds (default: the trajectory's)")
    run.add_argument("--out", type=Path, default=Path("runs/latest"), help="output directory")

    cmp_ = sub.add_parser(
        "compare", help="fly a trajectory with both controllers, write a report",
        description="Fly one trajectory with the quaternion and the Euler-LQR controller "
                    "through the same lockstep flight controller as `run` and write "
                    "OUT/report.md (metrics table, thesis-style figures). Either "
                    "--trajectory on --airframe, or --case: a case of the thesis "
                    "comparison (fc.analysis.COMPARISON_CASES: spiral_thesis, "
                    "spiral_thesis_noff, spiral_x500, pitch90_x500, flip_x500, "
                    "yaw180_x500), which fixes airframe and trajectory; --case all flies "
                    "every case into OUT/<case>/.")
    cmp_.add_argument("--airframe", default=None,
                      help=f"airframe preset name or TOML path (default {DEFAULT_AIRFRAME}, "
                           "as for run; the thesis' own spiral comparison is on --airframe "
                           "thesis, i.e. --case spiral_thesis)")
    cmp_.add_argument("--rate", type=int, default=1000, help="base (physics) rate [Hz]")
    cmp_.add_argument("--trajectory", default=None,
                      help="trajectory name (default spiral: the thesis' eq. 3.1 in full, "
                           "40 s climb + 400 s)")
    cmp_.add_argument("--case", default=None,
                      help="a thesis-comparison case name instead of --trajectory/--airframe, "
                           "or 'all'")
    cmp_.add_argument("--duration", type=_positive, default=None,
                      help="simulated seconds (default: the trajectory's full duration)")
    cmp_.add_argument("--out", type=Path, default=Path("runs/compare"), help="output directory")

    sub.add_parser("params-doc", help="print the parameter reference as Markdown")
    sub.add_parser("airframes", help="list airframe presets")
    return parser


def cmd_run(args) -> int:
    from fc.analysis import metrics
    from fc.runner import fly_trajectory
    from fc.trajectories import make_trajectory
    from sim.airframe import load_airframe

    af = load_airframe(args.airframe)
    try:
        traj = make_trajectory(args.trajectory, mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    log = fly_trajectory(af, args.controller or "quat", traj, args.duration,
                         base_rate_hz=args.rate)
    controller = log.meta["controller"]
    args.out.mkdir(parents=True, exist_ok=True)
    log.save_npz(args.out / f"{controller}.npz")
    summary = {"controller": controller, "trajectory": args.trajectory,
               "airframe": args.airframe, **metrics(log)}
    if log.meta.get("crashed"):
        summary["crash"] = log.meta["crashed"]
    (args.out / f"{controller}.json").write_text(json.dumps(summary, indent=1, default=float))
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float)
              else f"{key:<{width}}  {value}")
    print(f"log: {args.out / (controller + '.npz')}")
    return 0


def _print_comparison(title: str, rows: dict[str, dict]) -> None:
    keys = ("rms_pos_err_m", "max_pos_err_m", "max_att_err_deg", "saturated_s", "singular_s",
            "crashed")
    print(title)
    print("  " + " ".join(f"{k:>15}" for k in ("controller", *keys)))
    for name, m in rows.items():
        cells = [f"{m[k]:>15.4g}" if isinstance(m[k], float) else f"{m[k]!s:>15}" for k in keys]
        print(f"  {name:>15} " + " ".join(cells))


def cmd_compare(args) -> int:
    from tqdm import tqdm

    from fc.analysis import (
        COMPARISON_CASES,
        CONTROLLER_NAMES,
        compare,
        comparison_case,
        metrics,
        thesis_comparison,
    )
    from fc.trajectories import make_trajectory
    from sim.airframe import load_airframe

    if args.case is not None:
        if args.trajectory or args.airframe or args.duration:
            print("error: --case fixes airframe, trajectory and duration", file=sys.stderr)
            return 2
        cases = tuple(COMPARISON_CASES) if args.case == "all" else (args.case,)
        try:
            flights = [comparison_case(c) for c in cases]
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        total = len(CONTROLLER_NAMES) * sum(t.duration_s for _, t in flights)
        with tqdm(total=total, desc="compare", unit="sim s", file=sys.stderr,
                  disable=None) as bar:
            results = thesis_comparison(args.out, cases, base_rate_hz=args.rate,
                                        progress=bar.update)
        for case, rows in results.items():
            _print_comparison(f"{case} ({COMPARISON_CASES[case][3]})", rows)
            print(f"report: {args.out / case / 'report.md'}")
        return 0

    af = load_airframe(args.airframe or DEFAULT_AIRFRAME)
    name = args.trajectory or "spiral"
    try:
        traj = make_trajectory(name, mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    duration = args.duration or traj.duration_s
    with tqdm(total=len(CONTROLLER_NAMES) * duration, desc=f"compare {name}", unit="sim s",
              file=sys.stderr, disable=None) as bar:
        logs = compare(af, traj, args.out, title=f"{name} on {af.name}: quaternion vs Euler-LQR",
                       duration_s=args.duration, base_rate_hz=args.rate, progress=bar.update)
    _print_comparison(f"{name} on {af.name}, {duration:g} s",
                      {c: metrics(lg) for c, lg in logs.items()})
    print(f"report: {args.out / 'report.md'}")
    return 0


def cmd_emulate(args, on_exit=None) -> int:
    """Run the emulator until --duration, Ctrl-C or SIGTERM; ``on_exit(emu)`` is called
    before it closes (test harnesses read its counters there)."""
    from fc.clock import LockstepClock
    from fc.emulator import Emulator

    try:
        emu = Emulator(airframe=args.airframe, controller=args.controller,
                       base_rate_hz=args.rate, home=args.home, instance=args.instance,
                       outputs=args.out, data_dir=args.data_dir, log_dir=args.log_dir,
                       log=not args.no_log, signing_key_file=args.signing_key_file,
                       autopilot=args.autopilot)
    except (OSError, ValueError) as exc:
        # a configuration the vehicle cannot start with (unknown airframe, a rate that does
        # not divide the base rate, a busy port, a bad key file): say it, no traceback
        what = "signing key: " if args.signing_key_file is not None and \
            "key" in str(exc).lower() else ""
        print(f"python -m fc: error: {what}{exc}", file=sys.stderr)
        return 2
    clock = LockstepClock(args.rate, None if args.lockstep else args.speedup,
                          ticks_per_wake=args.ticks_per_wake)

    def stop(_signum, _frame):
        emu.sim.stop_requested = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(emu.banner(clock), flush=True)
    try:
        emu.run(clock, args.duration)
    finally:
        if on_exit is not None:
            on_exit(emu)
        emu.close()
        if not args.quiet:
            print(emu.sim.scheduler.format_report(), flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "run":
        return cmd_run(args)
    if args.command == "compare":
        return cmd_compare(args)
    if args.command == "params-doc":
        from fc.params import ParamStore, build_specs
        from sim.airframe import load_airframe

        sys.stdout.write(ParamStore(build_specs(load_airframe(DEFAULT_AIRFRAME))).to_markdown())
        return 0
    if args.command == "airframes":
        from sim.airframe import list_airframes, load_airframe

        for name in list_airframes():
            af = load_airframe(name)
            print(f"{name:<12} {af.mass_kg:5.2f} kg  T/W {af.thrust_to_weight:.2f}  "
                  f"{af.description}")
        return 0
    return cmd_emulate(args)


if __name__ == "__main__":
    sys.exit(main())
