"""``compare``: fly a trajectory with both controllers (quaternion and Euler-LQR), report.

This is a local batch job, not a ground-station function: it runs the vehicle side's own
``python -m fc compare --trajectory NAME --out DIR`` (or ``--case NAME``) as a subprocess
(the lockstep simulation, no MAVLink), which draws a tqdm progress bar per controller on
the terminal and prints the metrics; then it checks that ``DIR/report.md`` (metrics table,
figures beside it) was written.

Why a subprocess rather than importing ``fc.runner``: gcs_tools stays free of the vehicle's
code (it can be installed on a ground machine alone), the numba-compiled simulation runs
in its own process, and there is one implementation of the comparison, the vehicle's.
Exit code 0 when the report was written, 2 when ``fc compare`` refused the arguments
(e.g. an unknown trajectory), 1 when the job failed (its stderr is shown).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

from gcs_tools.errors import CheckFailed, Exit


def add_parser(sub, common) -> None:
    p = sub.add_parser("compare", help="compare the two controllers on a trajectory "
                       "(runs python -m fc compare)", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trajectory", default=None,
                   help="trajectory name (hover, step, circle, figure8, spiral, flip, pitch90, "
                        "yaw180, square ...; default: fc compare's, spiral)")
    p.add_argument("--case", default=None,
                   help="a case of the thesis comparison (fixes airframe and trajectory; "
                        "'all' flies every case into OUT/<case>/); see python -m fc compare -h")
    p.add_argument("--out", type=Path, default=Path("runs/compare"),
                   help="report directory (default %(default)s)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated seconds (default: the trajectory's)")
    p.add_argument("--airframe", default=None, help="airframe preset or TOML path")
    p.add_argument("--rate", type=int, default=None, help="base (physics) rate [Hz]")
    p.set_defaults(func=run)


def compare_command(args) -> list[str]:
    cmd = [sys.executable, "-m", "fc", "compare", "--out", str(args.out)]
    if args.trajectory is not None:
        cmd += ["--trajectory", args.trajectory]
    if args.case is not None:
        cmd += ["--case", args.case]
    if args.duration is not None:
        cmd += ["--duration", f"{args.duration:g}"]
    if args.airframe is not None:
        cmd += ["--airframe", args.airframe]
    if args.rate is not None:
        cmd += ["--rate", str(args.rate)]
    return cmd


def metrics_table(report: Path) -> list[str]:
    """The lines of the '## Metrics' section of a report.md."""
    text = report.read_text(encoding="utf-8")
    m = re.search(r"^## Metrics\s*\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    return [ln for ln in (m.group(1) if m else "").splitlines() if ln.strip()]


def run(args) -> int:
    cmd = compare_command(args)
    print("running: python " + " ".join(cmd[1:]), file=sys.stderr, flush=True)
    # stderr passes through (tqdm's bars on a terminal, errors); stdout is echoed and read
    # for the report path
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=dict(os.environ))
    sys.stdout.write(proc.stdout)
    if proc.returncode == 2:
        raise UsageError("python -m fc compare refused the arguments (exit 2)")
    if proc.returncode != 0:
        raise CheckFailed(f"python -m fc compare failed (exit {proc.returncode})")
    reports = [Path(m.strip()) for m in re.findall(r"^report: (.+)$", proc.stdout, re.M)]
    for report in reports or [args.out / "report.md"]:
        if not report.exists():
            raise CheckFailed(f"no report written ({report})")
        if not metrics_table(report):
            raise CheckFailed(f"{report} has no metrics table")
    return Exit.OK


class UsageError(CheckFailed):
    exit = Exit.USAGE
