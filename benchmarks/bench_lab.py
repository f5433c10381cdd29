"""The lab's figures: headless speed, and sweep throughput serial vs Ray.

    .venv/bin/python benchmarks/bench_lab.py [--quick] [--json out.json]

- **headless speed**: ``fc.lab.flight.fly_trajectory`` (the emulator's Simulation and task
  table, no link, ideal estimator: the plant's state), hovering and on a circle, and
  ``fly_mission`` (a 20 m square through the vehicle's navigator), each controller:
  simulated seconds per CPU-second of this process (``time.process_time``) and per wall
  second. Setup (parameter table, LQR gain) is outside the timed window:
  the flight is built once, then timed. One BLAS thread, as ``python -m fc`` runs.
- **sweep throughput**: the same runs (``RUN_SPEC``: a step, both controllers) flown
  serially in this process (``run_sweep(serial=True)``) and as Ray tasks on a local Ray
  with 1 and 2 worker CPUs: runs per minute of wall time, Ray's start-up excluded (timed
  apart), each configuration in a fresh output directory (nothing resumed), repeated and
  interleaved, medians.
- **per-task overhead**: (wall time of the runs on 1 Ray worker − serial wall time) / runs,
  and the round trip of an empty Ray task.

`benchmarks/run.py --only lab` runs this and prints the figures with the others.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import textwrap
import time
from pathlib import Path

RUN_SPEC = """\
name: bench
base:
  trajectory: step
  duration_s: {duration_s}
grid:
  controller: [quat, lqr]
seeds: {{count: {seeds}, start: 0}}
"""

#: the headless mission: a 20 m square at 5 m above home (NED [m]), as issue 13's mission
MISSION_SQUARE_NED_M = [(0.0, 0.0, -5.0), (20.0, 0.0, -5.0), (20.0, 20.0, -5.0),
                        (0.0, 20.0, -5.0), (0.0, 0.0, -5.0)]

PLANS = {"quick": {"speed_s": 10.0, "repeat": 2, "sweep_seeds": 4, "sweep_s": 3.0},
         "full": {"speed_s": 30.0, "repeat": 3, "sweep_seeds": 8, "sweep_s": 5.0}}


def _speed(fly, repeat: int) -> dict:
    """× real time of ``repeat`` flights per CPU-second and per wall second: ``fly(on_sim)``
    flies one, calling ``on_sim(sim)`` once it is built (the timed window starts there)."""
    cpu, wall = [], []
    for _ in range(repeat):
        built = {}

        def start(sim, built=built):
            built["sim"], built["t0_s"] = sim, sim.time_s
            built["cpu"], built["wall"] = time.process_time(), time.perf_counter()

        fly(start)
        flown_s = built["sim"].time_s - built["t0_s"]  # (a mission's length is its own)
        cpu.append(flown_s / (time.process_time() - built["cpu"]))
        wall.append(flown_s / (time.perf_counter() - built["wall"]))
    return {"per_cpu_s": cpu, "per_wall_s": wall}


def headless_speed(sim_s: float, repeat: int) -> dict:
    """× real time of a headless flight per CPU-second and per wall second: the
    trajectories (``sim_s`` long), and a mission through the vehicle's navigator
    (fly_mission: MISSION_SQUARE_NED_M from the ground, ending a second after the
    navigator reports it complete, ~35 s)."""
    from fc.lab.flight import fly_mission, fly_trajectory

    out = {}
    for controller in ("quat", "lqr"):
        fly_trajectory("x500", controller, "circle", 1.0)  # kernels loaded
        for traj in ("hover", "circle"):
            out[f"{controller}_{traj}"] = _speed(
                lambda on_sim, c=controller, t=traj: fly_trajectory("x500", c, t, sim_s,
                                                                     on_sim=on_sim), repeat)
        out[f"{controller}_mission"] = _speed(
            lambda on_sim, c=controller: fly_mission("x500", c, MISSION_SQUARE_NED_M, 120.0,
                                                     on_sim=on_sim), repeat)
    return out


def sweep_throughput(seeds: int, duration_s: float, repeat: int) -> dict:
    """Runs per minute of the same sweep: serial, Ray with 1 worker, Ray with 2; each
    configuration ``repeat`` times, interleaved (the machine's load drifts), medians."""
    import ray

    from fc.lab import sweep as sw

    tmp = Path(tempfile.mkdtemp(prefix="bench-lab-"))
    spec_path = tmp / "spec.yaml"
    spec_path.write_text(RUN_SPEC.format(duration_s=duration_s, seeds=seeds))
    spec = sw.load_spec(spec_path)
    n = len(spec.runs)
    out = {"runs": n, "flight_s": duration_s, "serial_s": [], "ray1_s": [], "ray2_s": [],
           "ray1_startup_s": [], "ray2_startup_s": [], "empty_task_rtt_ms": []}
    sw.run_sweep(spec, tmp / "warm", serial=True, progress=False, report=False)  # kernels
    k = 0
    for _ in range(repeat):
        t = time.perf_counter()
        sw.run_sweep(spec, tmp / f"s{k}", serial=True, progress=False, report=False)
        out["serial_s"].append(time.perf_counter() - t)
        for workers in (1, 2):
            t = time.perf_counter()
            sw.start_ray(None, workers)
            out[f"ray{workers}_startup_s"].append(time.perf_counter() - t)
            # warm the workers (imports, kernels), as a long sweep amortises them
            sw.run_sweep(spec, tmp / f"w{k}", progress=False, report=False)
            t = time.perf_counter()
            sw.run_sweep(spec, tmp / f"r{k}", progress=False, report=False)
            out[f"ray{workers}_s"].append(time.perf_counter() - t)
            k += 1
            if workers == 1:
                empty = ray.remote(num_cpus=1)(lambda: None)
                ray.get(empty.remote())
                t = time.perf_counter()
                for _ in range(50):
                    ray.get(empty.remote())
                out["empty_task_rtt_ms"].append((time.perf_counter() - t) / 50 * 1e3)
            ray.shutdown()
    med = {key: statistics.median(v) for key, v in out.items() if isinstance(v, list)}
    for key in ("serial", "ray1", "ray2"):
        out[f"{key}_runs_per_min"] = 60.0 * n / med[f"{key}_s"]
    out["ray2_over_serial"] = out["ray2_runs_per_min"] / out["serial_runs_per_min"]
    out["ray2_over_ray1"] = out["ray2_runs_per_min"] / out["ray1_runs_per_min"]
    out["overhead_per_task_ms"] = (med["ray1_s"] - med["serial_s"]) / n * 1e3
    out["medians"] = med
    return out


def text(res: dict) -> str:
    lines = ["headless flight (fly_trajectory, fly_mission; ideal estimator), × real time "
             "[median of repeats]:",
             "  controller/trajectory   per CPU-s   per wall-s"]
    for key, v in res["speed"].items():
        lines.append(f"  {key:<22} {statistics.median(v['per_cpu_s']):9.0f}× "
                     f"{statistics.median(v['per_wall_s']):11.0f}×")
    s = res["sweep"]
    m = s["medians"]
    lines += [f"sweep of {s['runs']} runs ({s['flight_s']:g} s flights): serial "
              f"{s['serial_runs_per_min']:.0f} runs/min, Ray 1 worker "
              f"{s['ray1_runs_per_min']:.0f}, Ray 2 workers {s['ray2_runs_per_min']:.0f} "
              f"({s['ray2_over_serial']:.2f}× serial, {s['ray2_over_ray1']:.2f}× 1 worker)",
              f"Ray start-up {m['ray1_startup_s']:.1f} s (1 CPU) / {m['ray2_startup_s']:.1f} s "
              f"(2 CPUs), excluded; overhead per task {s['overhead_per_task_ms']:.0f} ms "
              f"(1 worker vs serial), empty-task round trip {m['empty_task_rtt_ms']:.1f} ms",
              f"load average {res['loadavg_start'][0]:.1f} at start, "
              f"{res['loadavg_end'][0]:.1f} at end (2 cores: other work competes)"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=textwrap.dedent(__doc__),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    plan = PLANS["quick" if args.quick else "full"]
    res = {"plan": plan, "cpus": os.cpu_count(), "loadavg_start": os.getloadavg()}
    res["sweep"] = sweep_throughput(plan["sweep_seeds"], plan["sweep_s"], plan["repeat"])
    res["speed"] = headless_speed(plan["speed_s"], plan["repeat"])
    res["loadavg_end"] = os.getloadavg()
    print(text(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from fc import single_threaded_blas

    # as `python -m fc run/compare/sweep` does before numpy loads: otherwise the BLAS
    # threads that the LQR's gain solve woke spin ~0.1 s on another core after it, and
    # this process's CPU time (the figure's denominator) counts them (it halved the LQR
    # figure before 2026-12)
    single_threaded_blas()
    sys.exit(main())
