"""``python -m tests.hardening.run_emulator``: the emulator as ``python -m fc`` runs it,
plus a JSON line at the end with what the tests check from the inside: ticks, every
task's run count and rate, slipped ticks and the endpoint's link statistics.

    python -m tests.hardening.run_emulator --out udp:127.0.0.1:PORT ... --speedup 4 \\
        --duration 40

Same arguments as ``python -m fc`` (its parser); prints the banner first, then runs for
``--duration`` simulated seconds (required: the run must end by itself) or until SIGTERM.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import sys


def main(argv: list[str] | None = None) -> int:
    from fc.__main__ import build_parser  # noqa: PLC0415
    from fc.clock import LockstepClock  # noqa: PLC0415
    from fc.emulator import Emulator  # noqa: PLC0415

    args = build_parser().parse_args(argv)
    if args.duration is None or args.duration > 600:
        print("error: --duration (<= 600 s) is required", file=sys.stderr)
        return 2
    emu = Emulator(airframe=args.airframe, base_rate_hz=args.rate, outputs=args.out,
                   data_dir=args.data_dir, log_dir=args.log_dir, log=not args.no_log,
                   signing_key_file=args.signing_key_file)
    clock = LockstepClock(args.rate, None if args.lockstep else args.speedup)

    def stop(_signum, _frame):
        emu.sim.stop_requested = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(emu.banner(clock), flush=True)
    try:
        emu.run(clock, args.duration)
    finally:
        sched = emu.sim.scheduler
        report = sched.report()
        out = {"ticks": sched.tick, "base_rate_hz": sched.base_rate_hz,
               "tasks": {t.spec.name: {"runs": t.runs, "interval_ticks": t.interval_ticks}
                         for t in sched.tasks},
               "slipped": report.get("slipped_ticks"),
               "stats": dataclasses.asdict(emu.link.stats),
               "armed": bool(emu.sim.fc.armed)}
        emu.close()
        print("RESULT " + json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
