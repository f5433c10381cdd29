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
import sys


def report(emu) -> None:
    """The RESULT line: what the tests check from inside the vehicle."""
    sched = emu.sim.scheduler
    out = {"ticks": sched.tick, "base_rate_hz": sched.base_rate_hz,
           "tasks": {t.spec.name: {"runs": t.runs, "interval_ticks": t.interval_ticks}
                     for t in sched.tasks},
           "slipped": sched.report().get("slipped_ticks"),
           "stats": dataclasses.asdict(emu.link.stats),
           "armed": bool(emu.sim.fc.armed)}
    print("RESULT " + json.dumps(out), flush=True)


def main(argv: list[str] | None = None) -> int:
    from fc.__main__ import build_parser, cmd_emulate  # noqa: PLC0415

    args = build_parser().parse_args(argv)
    if args.duration is None or args.duration > 600:
        print("error: --duration (<= 600 s) is required", file=sys.stderr)
        return 2
    return cmd_emulate(args, on_exit=report)


if __name__ == "__main__":
    sys.exit(main())
