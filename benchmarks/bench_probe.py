#!/usr/bin/env python3
"""The machine's own slipped ticks: the vehicle's pacing with no work in the ticks.

    python benchmarks/bench_probe.py SECONDS     prints one JSON line, also on SIGINT

It paces a 1 kHz loop exactly as ``python -m fc`` does (``fc.clock.LockstepClock`` at
speed-up 1 with the CLI's ``--ticks-per-wake``, the pacing thread tuned by
``tune_pacing_thread``) but runs nothing in the ticks, and counts the ticks that start two
base periods late or more, as the vehicle's scheduler counts slipped ticks. The real-time
session runs it beside the vehicle over the same windows: a stall of the machine (the
hypervisor taking the CPU away for tens of ms) shows up in both, a slow tick only in the
vehicle's count.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from fc.clock import DEFAULT_TICKS_PER_WAKE, LockstepClock, tune_pacing_thread  # noqa: E402

BASE_RATE_HZ = 1000


def main() -> int:
    duration_s = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    tune_pacing_thread()
    clock = LockstepClock(BASE_RATE_HZ, 1.0, ticks_per_wake=DEFAULT_TICKS_PER_WAKE)
    slip_ns = 2 * clock.wall_period_ns  # the scheduler's definition of a slipped tick
    tick = slips = worst_ns = 0
    t0 = time.monotonic()
    try:
        while tick < duration_s * BASE_RATE_HZ:
            late_ns = clock.wait_tick(tick)
            if late_ns >= slip_ns:
                slips += 1
            worst_ns = max(worst_ns, late_ns)
            tick += 1
    except KeyboardInterrupt:
        pass
    print(json.dumps({"ticks": tick, "seconds": time.monotonic() - t0, "slips": slips,
                      "worst_late_us": worst_ns / 1e3}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
