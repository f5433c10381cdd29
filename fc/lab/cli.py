"""The offline experiments' commands of ``python -m fc``: ``run``, ``compare``, ``sweep``.

Imports only the standard library at module level (``python -m fc --help`` stays quick);
each command imports what it flies with.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from fc import DEFAULT_AIRFRAME

SWEEP_HELP = """\
Fly every run of a sweep spec (YAML: base flight, grid, random draws, seeds; docs/LAB.md)
as Ray tasks and write OUT/results.parquet (one row per run: inputs, seed, metrics,
status, wall time, error) and OUT/report.md. The spec and every run are checked before
the first run starts. Rerunning resumes: runs already in the table with status ok are not
flown again.

Ray: started locally with all cores (--workers N: N), unless --address or RAY_ADDRESS
names a cluster: `ray start --head` on one machine (it prints the address, HOST:6379),
`ray start --address HOST:6379` on the others, then `python -m fc sweep ... --address
HOST:6379` anywhere on the cluster.

exit codes: 0 every run ok; 1 some runs failed (recorded in the table); 2 the spec or an
option is wrong (nothing ran); 3 Ray could not be started or reached (nothing ran).
"""


def add_lab_commands(sub, _add_vehicle_args, _positive, helps: dict[str, str]) -> None:
    """Add the lab's subcommands to ``python -m fc``'s subparsers (its vehicle options, number
    type and the commands' one-line helps passed in, so both rooms parse them alike)."""
    run = sub.add_parser("run", help=helps["run"])
    _add_vehicle_args(run)
    run.add_argument("--trajectory", default="step", help="trajectory name")
    run.add_argument("--duration", type=_positive, default=None,
                     help="simulated seconds (default: the trajectory's)")
    run.add_argument("--out", type=Path, default=Path("runs/latest"), help="output directory")

    sweep = sub.add_parser("sweep", help=helps["sweep"],
                           description=SWEEP_HELP,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("spec", type=Path, help="the sweep spec (YAML)")
    sweep.add_argument("--out", type=Path, required=True, help="output directory")
    sweep.add_argument("--address", default=None,
                       help="a Ray cluster to join, HOST:PORT (default: $RAY_ADDRESS, else "
                            "Ray starts locally)")
    sweep.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local Ray: CPUs to use (default: all cores)")
    sweep.add_argument("--serial", action="store_true",
                       help="fly the runs one after another in this process, without Ray")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")

    cmp_ = sub.add_parser(
        "compare", help=helps["compare"],
        description="Fly one trajectory with the quaternion and the Euler-LQR controller "
                    "through the same lockstep flight controller as `run` and write "
                    "OUT/report.md (metrics table, thesis-style figures). Either "
                    "--trajectory on --airframe, or --case: a case of the thesis "
                    "comparison (fc.lab.analysis.COMPARISON_CASES: spiral_thesis, "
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



def cmd_run(args) -> int:
    from fc.lab.analysis import metrics
    from fc.lab.flight import fly_trajectory
    from fc.lab.trajectories import make_trajectory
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
    log.save_parquet(args.out / f"{controller}.parquet")
    summary = {"controller": controller, "trajectory": args.trajectory,
               "airframe": args.airframe, **metrics(log)}
    if log.meta.get("crashed"):
        summary["crash"] = log.meta["crashed"]
    (args.out / f"{controller}.json").write_text(json.dumps(summary, indent=1, default=float))
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float)
              else f"{key:<{width}}  {value}")
    print(f"log: {args.out / (controller + '.parquet')} (columns: docs/LAB.md)")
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

    from fc.lab.analysis import (
        COMPARISON_CASES,
        CONTROLLER_NAMES,
        compare,
        comparison_case,
        metrics,
        thesis_comparison,
    )
    from fc.lab.trajectories import make_trajectory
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


def cmd_sweep(args) -> int:
    from fc.lab import sweep as sw

    if args.workers is not None and args.workers < 1:
        print("python -m fc sweep: error: --workers must be >= 1", file=sys.stderr)
        return sw.EXIT_SPEC
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    if address and args.workers is not None:
        print("python -m fc sweep: error: --workers sizes a local Ray; a cluster at "
              f"{address} has its own", file=sys.stderr)
        return sw.EXIT_SPEC
    try:
        spec = sw.load_spec(args.spec)
    except sw.SpecError as exc:
        print(f"python -m fc sweep: error: {exc}", file=sys.stderr)
        return sw.EXIT_SPEC
    try:
        results = sw.run_sweep(spec, args.out, serial=args.serial, address=address,
                               workers=args.workers,
                               progress=False if args.no_progress else None)
    except sw.RayUnreachable as exc:
        print(f"python -m fc sweep: error: {exc}", file=sys.stderr)
        return sw.EXIT_RAY
    rows = [results.rows[r.run_id] for r in spec.runs if r.run_id in results.rows]
    failed = [r for r in rows if r["status"] != "ok"]
    print(f"{spec.name}: {len(rows) - len(failed)} of {len(spec.runs)} runs ok, "
          f"{len(failed)} failed; results: {results.path}; report: {args.out / 'report.md'}")
    return sw.EXIT_RUNS_FAILED if failed else sw.EXIT_OK


def main(args) -> int:
    """Run the lab command ``args.command`` (parsed by ``python -m fc``)."""
    return {"run": cmd_run, "compare": cmd_compare, "sweep": cmd_sweep}[args.command](args)
