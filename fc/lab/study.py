"""The disturbance study: both laws over cases × trajectories × seeds, with statistics.

``python -m fc.lab.study examples/study_disturbances.yaml --out docs/study`` flies the spec
on the lab's sweep engine (fc/lab/sweep.py: Ray tasks, resumable ``results.parquet`` in
``--cache``) and writes ``report.md`` (per case and trajectory: mean and 95 % confidence interval of
each metric per law, the paired difference and a verdict), ``runs.csv`` (one row of
metrics per flight: the numbers behind the report, not the logs) and the figures.

Spec (YAML)::

    airframe: x500
    controllers: [quat, lqr]
    seeds: 20                       # flights per random case, law and trajectory
    trajectories:
      spiral: {name: spiral, kw: {climb_s: 10}, duration_s: 70, window_s: [20, 60]}
    cases:
      wind_5:
        disturbances: {params: {SIM_WIND_SPD: 5, SIM_WIND_T: 1}}
        random: {params.SIM_WIND_DIR: [0, 360]}

``disturbances`` is a schedule of sim/disturbances.py, ``params`` any other parameters of
the flight (``FC_EST_TYPE: 1`` flies the EKF on the simulated sensors, whose noise,
``SIM_SEED``, is then the flight's seed); ``random`` draws fields per seed:
``[lo, hi]`` uniform, ``window`` uniform in the trajectory's ``window_s`` (event times),
``{direction_xy: m}`` a horizontal vector of length m in a uniform direction. A path is
dotted (``gusts.0.t_s``). A case without ``random`` and without turbulence is
deterministic and flown once (its 20 seeds would be the same flight). The draw of a seed
is the same for every law (numpy ``default_rng([seed, case index])``), so the laws are
compared on paired flights: the verdict is a paired t-test (two-sided, 5 %) on the
per-seed difference.

Metrics per flight (``fc.lab.analysis.metrics`` plus two): RMS and max 3-D position
error [m]; RMS attitude error [deg] against a reference common to both laws
(``fc.lab.analysis.reference_attitude``: the attitude the reference trajectory itself asks
for) and against each law's own target; RMS force error [N] (``fc.lab.analysis.force_vectors``:
asked for minus produced); time saturated [s]; rotor shaft energy
``∫ Σ k_Q Ω_i³ dt`` [J] (the aerodynamic power the motors deliver, what sim/battery.py
drains); crashed (0/1). All are ``fc.lab.analysis.metrics``' keys.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

METRICS = (  # key, label, unit, format
    ("rms_pos_err_m", "RMS position error", "m", "{:.4f}"),
    ("max_pos_err_m", "max position error", "m", "{:.4f}"),
    ("rms_att_ref_err_deg", "RMS attitude error, common reference", "deg", "{:.3f}"),
    ("rms_att_err_deg", "RMS attitude error, own target", "deg", "{:.3f}"),
    ("rms_force_err_n", "RMS force error |T_d − T|", "N", "{:.3f}"),
    ("saturated_s", "time saturated", "s", "{:.2f}"),
    ("energy_j", "rotor shaft energy", "J", "{:.1f}"),
    ("crashed", "crashed", "", "{:.2f}"),
)
#: the metrics with a verdict (table 1); the rest are reported in table 2
VERDICT_METRICS = ("rms_pos_err_m", "rms_att_ref_err_deg", "energy_j")


class StudyError(ValueError):
    """A study spec that cannot be flown; the message names the field."""


# ---------------------------------------------------------------------------- the spec


def load_spec(path) -> dict:
    import yaml  # noqa: PLC0415

    try:
        spec = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise StudyError(f"{path}: {exc}") from None
    return check_spec(spec, str(path))


def check_spec(spec, where: str = "spec") -> dict:
    """Check the spec's fields (and every case's schedule, with a seed drawn) up front."""
    from sim.disturbances import ScheduleError, parse_schedule  # noqa: PLC0415

    if not isinstance(spec, dict):
        raise StudyError(f"{where}: must be a mapping")
    unknown = set(spec) - {"airframe", "controllers", "seeds", "trajectories", "cases"}
    if unknown:
        raise StudyError(f"{where}: unknown field(s) {sorted(unknown)}")
    seeds = spec.get("seeds", 20)
    if not isinstance(seeds, int) or seeds < 2:
        raise StudyError(f"{where}.seeds: must be an integer >= 2, got {seeds!r}")
    for key in ("trajectories", "cases"):
        if not isinstance(spec.get(key), dict) or not spec[key]:
            raise StudyError(f"{where}.{key}: must be a non-empty mapping")
    for name, traj in spec["trajectories"].items():
        w = f"{where}.trajectories.{name}"
        if not isinstance(traj, dict) or "name" not in traj or "window_s" not in traj:
            raise StudyError(f"{w}: needs name and window_s")
    for i, (name, case) in enumerate(spec["cases"].items()):
        w = f"{where}.cases.{name}"
        if not isinstance(case, dict) or set(case) - {"disturbances", "random", "params"}:
            raise StudyError(f"{w}: only disturbances, params and random belong here")
        if not isinstance(case.get("params", {}), dict):
            raise StudyError(f"{w}.params: must be a mapping of parameter: value")
        for traj in spec["trajectories"].values():
            try:
                parse_schedule(draw(case, traj, 0, i), where=f"{w}.disturbances")
            except ScheduleError as exc:
                raise StudyError(str(exc)) from None
    return spec


def _set_path(d, path: str, value) -> None:
    """Set ``path`` (dotted; list indices as numbers) in ``d``: every field on the way must
    exist; the last one may be new in a table (a parameter not in the case yet)."""
    keys = path.split(".")
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    last = keys[-1]
    if isinstance(d, list):
        d[int(last)] = value
    elif isinstance(d, dict):
        d[last] = value
    else:
        raise TypeError(path)


def draw(case: dict, traj: dict, seed: int, case_index: int) -> dict:
    """The schedule of one flight: the case's disturbances with its random fields drawn."""
    sched = copy.deepcopy(case.get("disturbances") or {})
    rng = np.random.default_rng([seed, case_index])
    lo_w, hi_w = traj["window_s"]
    for path, how in (case.get("random") or {}).items():
        if how == "window":
            value = float(rng.uniform(lo_w, hi_w))
        elif isinstance(how, list) and len(how) == 2:
            value = float(rng.uniform(*how))
        elif isinstance(how, dict) and "direction_xy" in how:
            a = rng.uniform(0.0, 2.0 * math.pi)
            m = float(how["direction_xy"])
            value = [m * math.cos(a), m * math.sin(a), 0.0]
        else:
            raise StudyError(f"cases: random {path}: {how!r} is not [lo, hi], window or "
                             "{direction_xy: m}")
        try:
            _set_path(sched, path, value)
        except (KeyError, IndexError, ValueError, TypeError):
            raise StudyError(f"cases: random {path}: no such field in the schedule") from None
    sched["seed"] = int(seed)
    return sched


def is_random(case: dict) -> bool:
    """Whether the seed changes the flight: random draws, turbulence, or sensor noise."""
    params = (case.get("disturbances") or {}).get("params", {})
    return bool(case.get("random")) or params.get("SIM_WIND_TURB", 0) > 0 or \
        int((case.get("params") or {}).get("FC_EST_TYPE", 0)) != 0


# ------------------------------------------------------------------------------- flying


def flights(spec: dict) -> list:
    """The study's runs for the lab's sweep engine (fc/lab/sweep.py): one
    :class:`fc.lab.experiment.Flight` per case, trajectory, seed and law, its inputs
    ``case`` and ``traj`` naming where it belongs."""
    from fc.lab.experiment import Flight  # noqa: PLC0415
    from fc.lab.sweep import Run  # noqa: PLC0415

    runs = []
    for i, (case, cdef) in enumerate(spec["cases"].items()):
        n = spec.get("seeds", 20) if is_random(cdef) else 1
        for traj_name, traj in spec["trajectories"].items():
            for seed in range(n):
                sched = draw(cdef, traj, seed, i)
                del sched["seed"]  # the flight's seed is Flight.seed
                for ctrl in spec.get("controllers", ["quat", "lqr"]):
                    flight = Flight(airframe=spec.get("airframe", "x500"), controller=ctrl,
                                    trajectory=traj["name"],
                                    trajectory_args=dict(traj.get("kw", {})),
                                    duration_s=traj.get("duration_s"), disturbances=sched,
                                    seed=seed, params=_flight_params(cdef, seed))
                    runs.append(Run(len(runs), {"case": case, "traj": traj_name}, flight))
    return runs


def _flight_params(case: dict, seed: int) -> dict:
    """The case's parameters; the sensor noise seeded by the flight's seed when the EKF
    flies on the simulated sensors (the truth estimator has no sensors to seed)."""
    params = dict(case.get("params") or {})
    if int(params.get("FC_EST_TYPE", 0)) != 0:
        params["SIM_SEED"] = seed
    return params


def _number(value) -> float:
    """A metric as a float: the results table stores a column of mixed types (a failed
    run's empty cell beside booleans) as JSON text ("false")."""
    if isinstance(value, str):
        value = json.loads(value)
    return float(value)


def run(spec: dict, cache_dir, *, workers: int | None = None, serial: bool = False,
        address: str | None = None) -> list[dict]:
    """Fly the study on the lab's sweep engine (Ray tasks, or serially) into
    ``cache_dir/results.parquet`` (a flight already there is not flown again) and return
    one row of metrics per flight."""
    from fc.lab.experiment import FlightInputError  # noqa: PLC0415
    from fc.lab.sweep import Spec, run_sweep  # noqa: PLC0415

    runs = flights(spec)
    for r in runs:
        try:
            r.flight.check()
        except FlightInputError as exc:
            raise StudyError(f"cases.{r.inputs['case']}: {exc}") from None
    sweep = Spec("study", "study", runs, ["case", "traj"])
    results = run_sweep(sweep, cache_dir, serial=serial, address=address, workers=workers,
                        report=False)
    by_id = {r.run_id: r for r in runs}
    rows = []
    for row in results.rows.values():
        r = by_id.get(row["run_id"])
        if r is None:
            continue  # a flight of an earlier version of the spec
        if row["status"] != "ok":
            raise StudyError(f"flight {r.index} ({r.inputs}) failed: {row['error']}")
        out = {"case": r.inputs["case"], "trajectory": r.inputs["traj"],
               "controller": r.flight.controller, "seed": r.flight.seed}
        out.update({k: _number(row[k]) for k, *_ in METRICS})
        rows.append(out)
    return sorted(rows, key=lambda x: (list(spec["cases"]).index(x["case"]), x["trajectory"],
                                       x["seed"], x["controller"]))


# ----------------------------------------------------------------------------- statistics


def mean_ci(x) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (Student t; 0 for one value)."""
    from scipy import stats  # noqa: PLC0415

    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return float(x.mean()), 0.0
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x))
    return float(x.mean()), float(half)


def paired(a, b) -> tuple[float, float, float]:
    """Mean of ``a − b``, its 95 % CI half-width, and the paired t-test's p (1 if equal)."""
    from scipy import stats  # noqa: PLC0415

    d = np.asarray(a, float) - np.asarray(b, float)
    mean, half = mean_ci(d)
    if len(d) < 2:
        return mean, 0.0, math.nan
    if np.all(d == d[0]):
        return mean, 0.0, 0.0 if d[0] != 0 else 1.0
    return mean, half, float(stats.ttest_rel(a, b).pvalue)


#: differences smaller than this fraction of the mean are called equal whatever their p
#: (a 0.01 % energy difference can be "significant" on 20 paired flights and mean nothing)
EQUIVALENCE = 0.01


def verdict(rows_a, rows_b, key: str, name_a: str, name_b: str) -> str:
    """Which law has the lower mean of ``key``: the paired t-test at 5 %, the relative
    difference Δ = (a − b)/b, and "equal" inside ±:data:`EQUIVALENCE`."""
    a = [r[key] for r in rows_a]
    b = [r[key] for r in rows_b]
    d, half, p = paired(a, b)
    scale = abs(float(np.mean(b))) or abs(float(np.mean(a))) or 1.0
    rel = f"Δ {100 * d / scale:+.1f} %"
    if abs(d) <= EQUIVALENCE * scale:
        return f"equal within {100 * EQUIVALENCE:g} % ({rel})"
    if len(a) < 2:  # deterministic case: one flight each, the difference is exact
        return f"{name_a if d < 0 else name_b} better ({rel}, deterministic)"
    if p < 0.05:
        return f"{name_a if d < 0 else name_b} better ({rel}, p = {p:.1g})"
    return f"no significant difference ({rel}, p = {p:.2f})"


# --------------------------------------------------------------------------------- report
_FMT = {k: f for k, _, _, f in METRICS}


def _cell(rows: list[dict], key: str) -> str:
    """``mean ± CI half-width`` of ``key`` over ``rows`` (the mean alone for one flight)."""
    m, h = mean_ci([r[key] for r in rows])
    f = _FMT[key]
    return f.format(m) + (" ± " + f.format(h) if len(rows) > 1 else "")



def write_report(spec: dict, rows: list[dict], out_dir, command: str) -> Path:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    ctrls = spec.get("controllers", ["quat", "lqr"])
    a, b = ctrls[0], ctrls[1]
    cases = list(spec["cases"])
    lines = [f"# Disturbance study: {a} vs {b} on {spec.get('airframe', 'x500')}", "",
             f"Regenerate: `{command}` (spec: the YAML named there).", "",
             "Each cell: mean ± half-width of the 95 % confidence interval over the seeds "
             "(n flights per law; deterministic cases are one flight). Δ = "
             f"{a} − {b} on the same seeds (paired, relative to {b}); verdict from the paired "
             f"t-test at 5 % on that metric, and 'equal' when |Δ| < {100 * EQUIVALENCE:g} %.",
             ""]
    for traj in spec["trajectories"]:
        tdef = spec["trajectories"][traj]
        lines += [f"## {traj} ({tdef['name']}, {tdef.get('duration_s', 'full')} s)", ""]
        cols = [k for k, *_ in METRICS]
        vcols = [c for c in cols if c in VERDICT_METRICS]
        ocols = [c for c in cols if c not in VERDICT_METRICS]
        label = {k: f"{lab} [{u}]" if u else lab for k, lab, u, _ in METRICS}
        head1 = "| case | n | " + " | ".join(
            f"{label[k]}: {a} / {b} / verdict" for k in vcols) + " |"
        head2 = "| case | n | " + " | ".join(f"{label[k]}: {a} / {b}" for k in ocols) + " |"
        t1, t2 = [head1, "|---" * (2 + len(vcols)) + "|"], [head2, "|---" * (2 + len(ocols)) + "|"]

        for case in cases:
            ra = [r for r in rows if r["case"] == case and r["trajectory"] == traj
                  and r["controller"] == a]
            rb = [r for r in rows if r["case"] == case and r["trajectory"] == traj
                  and r["controller"] == b]
            t1.append(f"| {case} | {len(ra)} | " + " | ".join(
                f"{_cell(ra, k)} / {_cell(rb, k)} / {verdict(ra, rb, k, a, b)}" for k in vcols)
                + " |")
            t2.append(f"| {case} | {len(ra)} | " + " | ".join(
                f"{_cell(ra, k)} / {_cell(rb, k)}" for k in ocols) + " |")
        lines += t1 + [""] + t2
        lines.append("")
        # figure: per case, RMS position and attitude error with CI, both laws
        fig, axes = plt.subplots(1, 2, figsize=(12, 4))
        x = np.arange(len(cases))
        for ax, key, ylabel in ((axes[0], "rms_pos_err_m", "RMS position error [m]"),
                                (axes[1], "rms_att_ref_err_deg",
                                 "RMS attitude error vs common ref. [deg]")):
            for j, c in enumerate((a, b)):
                stats_ = [mean_ci([r[key] for r in rows if r["case"] == case
                                   and r["trajectory"] == traj and r["controller"] == c])
                          for case in cases]
                ax.bar(x + (j - 0.5) * 0.38, [s[0] for s in stats_], 0.38,
                       yerr=[s[1] for s in stats_], capsize=3, label=c)
            ax.set_xticks(x, cases, rotation=35, ha="right")
            ax.set_ylabel(ylabel)
            ax.set_yscale("log")
            ax.legend()
            ax.grid(True, axis="y", alpha=0.3)
        fig.suptitle(f"{traj}: mean and 95 % CI over seeds")
        fig.tight_layout()
        name = f"{traj}_errors.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        lines += [f"![{traj}]({name})", ""]
    lines += ["## Cases", ""]
    for case, cdef in spec["cases"].items():
        lines.append(f"- **{case}**: `{cdef.get('disturbances') or {}}`"
                     + (f", parameters `{cdef['params']}`" if cdef.get("params") else "")
                     + (f", drawn per seed: `{cdef['random']}`" if cdef.get("random") else ""))
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fc.lab.study", description=__doc__.split(
        "\n\n")[0])
    parser.add_argument("spec", type=Path, help="study spec (YAML)")
    parser.add_argument("--out", type=Path, default=Path("runs/study"),
                        help="where report.md, runs.csv and the figures go")
    parser.add_argument("--cache", type=Path, default=None,
                        help="where the sweep keeps results.parquet (default runs/<OUT "
                             "name>-runs; a flight already there is not flown again)")
    parser.add_argument("--workers", type=int, default=None, help="Ray workers (default: cores)")
    parser.add_argument("--serial", action="store_true", help="fly in this process, no Ray")
    parser.add_argument("--address", default=None, help="a Ray cluster to join")
    parser.add_argument("--seeds", type=int, default=None, help="override the spec's seeds")
    args = parser.parse_args(argv)
    try:
        spec = load_spec(args.spec)
        if args.seeds is not None:
            spec["seeds"] = args.seeds
        cache = args.cache or Path("runs") / f"{args.out.name}-runs"
        rows = run(spec, cache, workers=args.workers, serial=args.serial, address=args.address)
    except StudyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    command = f"python -m fc.lab.study {args.spec} --out {args.out}"
    print(write_report(spec, rows, args.out, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
