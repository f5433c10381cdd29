#!/usr/bin/env python3
"""The machine's own slipped ticks: the vehicle's pacing with no work in the ticks.

    python benchmarks/bench_probe.py SECONDS     prints one JSON line, also on SIGINT

It paces a 1 kHz loop exactly as ``python -m fc`` does (``fc.clock.LockstepClock`` at
speed-up 1 with the CLI's ``--ticks-per-wake``, the pacing thread tuned by
``tune_pacing_thread``) and ticks its scheduler, with no task in the table: the slipped
ticks (two base periods late or more) are counted by the same code as the vehicle's.
The real-time session runs it beside the vehicle over the same windows: a stall of the
machine (the hypervisor taking the CPU away for tens of ms) shows up in both, a slow
tick only in the vehicle's count.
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
from fc.scheduler import Histogram, Scheduler  # noqa: E402

BASE_RATE_HZ = 1000


def main() -> int:
    duration_s = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    tune_pacing_thread()
    clock = LockstepClock(BASE_RATE_HZ, 1.0, ticks_per_wake=DEFAULT_TICKS_PER_WAKE)
    # the vehicle's scheduler with an empty task table counts the slipped ticks as the
    # vehicle's does; its binning kernel is loaded first, not in the first flush's tick
    warm = Histogram()
    warm.add(1)
    warm.flush()
    sched = Scheduler(BASE_RATE_HZ, [])
    t0 = time.monotonic()
    try:
        while sched.tick < duration_s * BASE_RATE_HZ:
            sched.run_tick(clock.wait_tick(sched.tick), clock.wall_period_ns)
    except KeyboardInterrupt:
        pass
    late = sched.late_hist.summary_us()
    print(json.dumps({"ticks": sched.tick, "seconds": time.monotonic() - t0,
                      "slips": sched.slipped_ticks, "worst_late_us": late["max_us"]}),
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
