"""``python -m fc``: the emulator, and its headless runs.

    python -m fc                      start the emulator (real time, MAVLink on UDP)
    python -m fc run ...              fly a trajectory headless in lockstep, write a log
    python -m fc compare ...          fly it with both controllers, write a report
                                      (the offline experiments: fc/lab/)
    python -m fc params-doc           print the parameter reference (docs/PARAMETERS.md)
    python -m fc airframes            list the airframe presets

Docs: README.md, docs/MAVLINK.md (what the vehicle does on the link), docs/CONVENTIONS.md.
Speed, CPU and timing figures (lockstep speed-up, CPU at real time, latencies): measured by
./dev bench, written in docs/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from pathlib import Path

from fc import DEFAULT_AIRFRAME, single_threaded_blas
from fc.clock import DEFAULT_TICKS_PER_WAKE  # stdlib only: --help stays quick

single_threaded_blas()  # before anything loads numpy

# The offline lab's commands (fc/lab/cli.py). Named here so that `--help` lists them while the
# emulator's process never imports the lab: fc.lab is imported only when one of them runs.
LAB_COMMANDS = {"run": "fly a trajectory headless in lockstep",
                "compare": "fly a trajectory with both controllers, write a report",
                "sweep": "fly a sweep / Monte Carlo spec on Ray"}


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


def build_parser(lab: bool = False) -> argparse.ArgumentParser:
    """The command line; with ``lab`` the lab's commands with their options (imports fc.lab),
    else only their names (their arguments are left to the second parse, in main)."""
    parser = argparse.ArgumentParser(prog="python -m fc", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_vehicle_args(parser)
    parser.add_argument("--speedup", type=_positive, default=1.0,
                        help="simulated time per wall time (default 1 = real time)")
    parser.add_argument("--ticks-per-wake", type=_positive_int, default=DEFAULT_TICKS_PER_WAKE,
                        metavar="N",
                        help="paced runs: wake at most every N ticks and run them back to "
                             "back, each wake-up at the first tick at least N - N/8 after the "
                             "last at which telemetry is due (default %(default)s: 25 "
                             "wake-ups/s at 1 kHz with the default streams, each datagram 2 "
                             "each of ATTITUDE, ATTITUDE_QUATERNION and LOCAL_POSITION_NED..., "
                             "a fraction of the CPU "
                             "of N = 1, docs/BENCHMARKS.md; ticks run up to N-1 periods early, "
                             "so a setpoint takes effect up to N-1 periods late; telemetry "
                             "leaves at most N - N/8 - 1 periods early, each message with its "
                             "own tick's time and values; datagrams are still answered "
                             "between wake-ups; 1 = a wake-up every tick)")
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

    if lab:
        from fc.lab.cli import add_lab_commands

        add_lab_commands(sub, _add_vehicle_args, _positive, LAB_COMMANDS)
    else:
        for name, help_ in LAB_COMMANDS.items():
            sub.add_parser(name, help=help_, add_help=False)
    sub.add_parser("params-doc", help="print the parameter reference as Markdown")
    sub.add_parser("airframes", help="list airframe presets")
    return parser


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
    parser = build_parser()
    args, unparsed = parser.parse_known_args(argv)
    if args.command in LAB_COMMANDS:  # the lazily imported front door of the lab
        from fc.lab import cli

        return cli.main(build_parser(lab=True).parse_args(argv))
    if unparsed:
        parser.error(f"unrecognized arguments: {' '.join(unparsed)}")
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
