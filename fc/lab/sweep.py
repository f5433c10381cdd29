"""Sweeps and Monte Carlo over any flight input, each run a Ray task (docs/LAB.md).

``python -m fc sweep SPEC.yaml --out DIR``. A spec is YAML::

    name: quick                     # optional
    base:                           # the flight every run starts from (fc.lab.Flight)
      airframe: x500
      trajectory: step
      duration_s: 2.0
    grid:                           # every combination of these
      controller: [quat, lqr]
      params.FC_POS_RATE: [50, 100]
    random:                         # n draws (the spec's own seed), each flown on the grid
      n: 4
      seed: 7
      inputs:
        disturbances.params.SIM_WIND_SPD: {uniform: [0.0, 4.0]}
        airframe.mass_kg: {normal: [2.0, 0.05]}
    seeds: [0, 1]                   # or {count: 10, start: 0}: each run flown per seed

An input is a :class:`fc.lab.experiment.Flight` field (``controller``, ``trajectory``,
``seed``, ``duration_s``, ``airframe``) or a dotted name into one (``gains.QC_KP_TRS``,
``airframe.mass_kg``, ``trajectory.radius_m``, ``disturbances.params.SIM_WIND_SPD``,
``params.MPC_XY_VEL_MAX``, ``rates.FC_POS_RATE``). Distributions: ``uniform: [lo, hi]``,
``loguniform: [lo, hi]``, ``normal: [mean, std]``, ``integers: [lo, hi]`` (both included),
``choice: [a, b, ...]``.

Every run is checked before any run starts (a spec error names its line and field). Runs
go to Ray (local with all cores unless ``--address`` or ``RAY_ADDRESS`` names a cluster);
each finished run becomes a row of ``DIR/results.parquet`` (inputs, seed, metrics, status,
wall time, error), written as the sweep goes, so an interrupted sweep resumes where it
stopped: a run whose ``run_id`` (a hash of its whole flight) is in the table with status
``ok`` is not flown again; a failed one is. ``DIR/report.md`` summarises with figures.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fc.lab.experiment import Flight, FlightInputError

#: exit codes of ``python -m fc sweep`` (docs/LAB.md)
EXIT_OK, EXIT_RUNS_FAILED, EXIT_SPEC, EXIT_RAY = 0, 1, 2, 3

#: the TCP probe of a ``HOST:PORT`` address before Ray is asked to join it [s]
RAY_PROBE_TIMEOUT_S = 5.0
#: the results table is rewritten at most this often while runs finish [s]
FLUSH_INTERVAL_S = 2.0

TOP_KEYS = ("name", "base", "grid", "random", "seeds")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")
#: metrics the report plots (fc/lab/analysis.py metrics)
REPORT_METRICS = ("rms_pos_err_m", "max_pos_err_m", "max_att_err_deg")


class SpecError(ValueError):
    """A sweep spec that cannot be run: where (line, 1-based; 0 unknown), which field."""

    def __init__(self, path: str, line: int, field: str, message: str):
        self.path, self.line, self.field = path, line, field
        where = f"{path}:{line}" if line else path
        super().__init__(f"{where}: {field}: {message}")


class RayUnreachable(RuntimeError):
    """Ray could not be started or joined."""


@dataclass
class Run:
    """One flight of a sweep: its index, the inputs the spec set, the whole flight."""

    index: int
    inputs: dict
    flight: Flight

    @property
    def run_id(self) -> str:
        text = json.dumps(self.flight.to_dict(), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class Spec:
    path: str
    name: str
    runs: list[Run]
    inputs: list[str]  # the swept inputs, in spec order


# ----------------------------------------------------------------------------- parsing
def _lines(node, prefix=(), out=None) -> dict[tuple, int]:
    """``{key path: 1-based line}`` of every mapping key in a composed YAML node."""
    import yaml  # noqa: PLC0415

    out = {} if out is None else out
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = prefix + (str(k.value),)
            out[key] = k.start_mark.line + 1
            _lines(v, key, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            out[prefix + (i,)] = v.start_mark.line + 1
            _lines(v, prefix + (i,), out)
    return out


def _draw(rng: np.random.Generator, dist: str, args):
    if dist == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if dist == "loguniform":
        return float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if dist == "normal":
        return float(rng.normal(args[0], args[1]))
    if dist == "integers":
        return int(rng.integers(args[0], args[1], endpoint=True))
    return args[int(rng.integers(len(args)))]  # choice: the value as written


def _check_dist(err, spec) -> tuple[str, list]:
    """``(name, args)`` of a distribution ``{name: [args]}``; ``err(message)`` refuses."""
    if not isinstance(spec, dict) or len(spec) != 1:
        err(f"a distribution is one of {{{', '.join(DISTRIBUTIONS)}: [...]}}")
    (dist, args), = spec.items()
    if dist not in DISTRIBUTIONS:
        err(f"unknown distribution {dist!r} (known: {', '.join(DISTRIBUTIONS)})")
    if not isinstance(args, list) or not args:
        err(f"{dist} takes a list")
    if dist != "choice":
        if len(args) != 2 or not all(isinstance(a, int | float) and not isinstance(a, bool)
                                     and math.isfinite(a) for a in args):
            err(f"{dist} takes two finite numbers, got {args!r}")
        lo, hi = args
        if dist in ("uniform", "integers", "loguniform") and not lo <= hi:
            err(f"{dist}: low {lo} above high {hi}")
        if dist == "loguniform" and lo <= 0:
            err("loguniform needs low > 0")
        if dist == "normal" and hi < 0:
            err("normal: standard deviation < 0")
        if dist == "integers" and not all(isinstance(a, int) for a in args):
            err("integers takes two integers")
    return dist, args


def load_spec(path: str | os.PathLike) -> Spec:
    """Parse and check a sweep spec, expanding it into runs; every run is checked
    (:meth:`Flight.check`) before this returns. Raises :class:`SpecError`."""
    import yaml  # noqa: PLC0415

    path = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SpecError(path, 0, "spec", f"cannot read: {exc.strerror or exc}") from None
    try:
        node = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 0
        raise SpecError(path, line, "spec", f"not valid YAML ({getattr(exc, 'problem', exc)})"
                        ) from None
    lines = _lines(node) if node is not None else {}

    def err(key: tuple, message: str):
        """Raise for the spec key ``key`` (a path of mapping keys), at its line or, when
        the key is not in the file, its nearest parent's."""
        name = ".".join(str(k) for k in key)
        line = 0
        while key and not line:
            line = lines.get(key, 0)
            key = key[:-1]
        raise SpecError(path, line, name, message)

    if not isinstance(data, dict):
        raise SpecError(path, 1, "spec", "a spec is a mapping with base, grid, random, seeds")
    for key in data:
        if key not in TOP_KEYS:
            err((str(key),), f"unknown section (known: {', '.join(TOP_KEYS)})")
    name = str(data.get("name", Path(path).stem))

    base_data = data.get("base") or {}
    if not isinstance(base_data, dict):
        err(("base",), "must be a mapping of flight inputs")
    try:
        base = Flight.from_dict(base_data)
    except FlightInputError as exc:
        err(("base", exc.field), str(exc).split(": ", 1)[1])
    except TypeError as exc:
        err(("base",), str(exc))

    grid = data.get("grid") or {}
    if not isinstance(grid, dict):
        err(("grid",), "must map inputs to lists of values")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            err(("grid", key), "must be a non-empty list of values")
        _check_name(err, ("grid", key), base, key, values[0])

    random = data.get("random") or {}
    draws: list[dict] = [{}]
    if random:
        if not isinstance(random, dict):
            err(("random",), "must be a mapping with n, seed, inputs")
        for key in random:
            if key not in ("n", "seed", "inputs"):
                err(("random", key), "unknown field (known: n, seed, inputs)")
        n, seed = random.get("n"), random.get("seed", 0)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            err(("random", "n"), f"must be an integer >= 1, got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            err(("random", "seed"), f"must be an integer >= 0, got {seed!r}")
        inputs = random.get("inputs")
        if not isinstance(inputs, dict) or not inputs:
            err(("random", "inputs"), "must map inputs to distributions")
        dists = {}
        for key, dist_spec in inputs.items():
            where = ("random", "inputs", key)
            dists[key] = _check_dist(lambda m, w=where: err(w, m), dist_spec)
            if key in grid:
                err(where, "also in grid: an input is swept once")
            _check_name(err, where, base, key, None)
        rng = np.random.default_rng(seed)
        draws = [{k: _draw(rng, d, a) for k, (d, a) in dists.items()} for _ in range(n)]

    seeds_spec = data.get("seeds", None)
    if seeds_spec is None:
        seeds = [base.seed]
    elif isinstance(seeds_spec, list) and seeds_spec and all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_spec):
        seeds = list(seeds_spec)
    elif isinstance(seeds_spec, dict) and set(seeds_spec) <= {"count", "start"} and \
            isinstance(seeds_spec.get("count"), int) and seeds_spec["count"] >= 1 and \
            isinstance(seeds_spec.get("start", 0), int) and seeds_spec.get("start", 0) >= 0:
        start = seeds_spec.get("start", 0)
        seeds = list(range(start, start + seeds_spec["count"]))
    else:
        err(("seeds",), "a list of integers >= 0, or {count: N, start: S}")
    if "seed" in grid or (random and "seed" in random.get("inputs", {})):
        if seeds_spec is not None:
            err(("seeds",), "the seed is swept in grid/random already")
        seeds = [None]

    swept = list(grid) + [k for k in draws[0]]
    runs: list[Run] = []
    checked: dict[str, None] = {}
    combos = list(itertools.product(*grid.values())) if grid else [()]
    for combo in combos:
        for draw in draws:
            for seed in seeds:
                inputs = dict(zip(grid, combo, strict=True)) | draw
                flight = base
                for key, value in inputs.items():
                    flight = flight.with_input(key, value)
                if seed is not None:
                    flight = flight.with_input("seed", seed)
                run = Run(len(runs), inputs, flight)
                probe = json.dumps(flight.with_input("seed", 0).to_dict(), sort_keys=True,
                                   default=str)
                if probe not in checked:
                    _check_run(err, lines, run)
                    checked[probe] = None
                runs.append(run)
    return Spec(path, name, runs, swept)


def _check_name(err, where, base: Flight, name: str, value) -> None:
    """The input name is one a flight has (its value is checked with the runs)."""
    try:
        base.with_input(name, value)
    except FlightInputError as exc:
        err(where, str(exc).split(": ", 1)[1])


def _check_run(err, lines, run: Run) -> None:
    """Check a run's flight; blame the spec key that set the failing input."""
    try:
        run.flight.check()
        return
    except FlightInputError as exc:
        bad, message = exc.field, str(exc).split(": ", 1)[1]
    keys = [k for k in lines if len(k) == 2 and k[0] == "grid"] + \
        [k for k in lines if len(k) == 3 and k[:2] == ("random", "inputs")]
    head = bad.split(".")[0].split("[")[0]
    for key in keys:
        name = str(key[-1])
        if name not in run.inputs:
            continue
        # the input set the failing field, or a part of it (airframe.mass_kg -> airframe)
        if name == bad or bad.startswith(name + ".") or name.startswith(bad + ".") or \
                (head in ("airframe", "trajectory") and name.split(".")[0] == head):
            value = run.inputs[name]
            err(key, f"{message} (value {value!r}, run {run.index})")
    err(("base", head) if ("base", head) in lines else ("base",), message)


# ----------------------------------------------------------------------------- running
def run_flight(flight_dict: dict) -> dict:
    """Fly one run (in a Ray worker or in-process): its metrics, status and wall time.
    Never raises for a flight that fails: the error is the row's."""
    t0 = time.perf_counter()
    try:
        result = Flight(**flight_dict).run()
        row = {"status": "ok", "error": "", **_plain(result.metrics),
               "crash": result.crashed or ""}
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, not a lost sweep
        row = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    row["wall_s"] = time.perf_counter() - t0
    return row


def _plain(d: dict) -> dict:
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()}


def _row(run: Run, outcome: dict) -> dict:
    f = run.flight
    row = {"run_id": run.run_id, "run": run.index, "status": outcome["status"],
           "error": outcome.get("error", ""), "wall_s": outcome["wall_s"], "seed": f.seed,
           "controller": f.controller, "trajectory": f.trajectory, "airframe": f.airframe}
    for key, value in run.inputs.items():  # a table (a disturbance case) as JSON text
        row[key] = value if isinstance(value, int | float | str) else \
            json.dumps(value, sort_keys=True)
    row.update({k: v for k, v in outcome.items() if k not in row})
    row["flight"] = json.dumps(f.to_dict(), sort_keys=True, default=str)
    return row


class Results:
    """The results table on disk (``results.parquet``), one row per run, rewritten whole
    (to a temporary file, then renamed) as rows arrive."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / "results.parquet"
        self.rows: dict[str, dict] = {}
        if self.path.exists():
            import pandas as pd  # noqa: PLC0415

            for row in pd.read_parquet(self.path).to_dict("records"):
                self.rows[row["run_id"]] = row
        self._dirty = False
        self._last_flush = time.monotonic()

    def done(self, run_id: str) -> bool:
        row = self.rows.get(run_id)
        return row is not None and row["status"] == "ok"

    def add(self, row: dict) -> None:
        self.rows[row["run_id"]] = row
        self._dirty = True
        if time.monotonic() - self._last_flush >= FLUSH_INTERVAL_S:
            self.flush()

    def frame(self):
        import pandas as pd  # noqa: PLC0415

        df = pd.DataFrame(list(self.rows.values()))
        return df.sort_values("run").reset_index(drop=True) if len(df) else df

    def flush(self) -> None:
        if not self._dirty:
            return
        df = self.frame()
        for col in df.columns:
            if df[col].dtype != object:
                continue
            values = df[col].dropna()
            if len(values) and values.map(lambda v: isinstance(v, bool | np.bool_)).all():
                df[col] = df[col].astype("boolean")  # a flag, missing for failed runs
            elif values.map(type).nunique() > 1:  # strings in one run, numbers in another
                df[col] = df[col].map(lambda v: v if isinstance(v, str) else json.dumps(v))
        tmp = self.path.with_suffix(".parquet.tmp")
        df.to_parquet(tmp, index=False)
        os.replace(tmp, self.path)
        self._dirty = False
        self._last_flush = time.monotonic()


def _probe(address: str) -> None:
    """Refuse quickly when a ``HOST:PORT`` (or ``ray://HOST:PORT``) address does not answer."""
    body = address.removeprefix("ray://")
    host, _, port = body.rpartition(":")
    if not host or not port.isdigit():
        return  # "auto", "local" or a form Ray resolves itself
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_PROBE_TIMEOUT_S):
            pass
    except OSError as exc:
        raise RayUnreachable(f"Ray not reachable at {address} ({exc.strerror or exc})") from None


def start_ray(address: str | None, workers: int | None):
    """Join the cluster at ``address`` or start Ray locally with ``workers`` CPUs (default
    all cores; bound to 127.0.0.1). Raises :class:`RayUnreachable` instead of hanging: a
    ``HOST:PORT`` that does not answer a TCP connection within RAY_PROBE_TIMEOUT_S is
    refused before Ray is asked to join it."""
    import ray  # noqa: PLC0415

    if address:
        _probe(address)
    if ray.is_initialized():  # e.g. a notebook that started Ray itself
        return ray
    kw = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
    if address:
        kw["address"] = address
    else:
        kw["num_cpus"] = workers or os.cpu_count() or 1
        kw["address"] = "local"  # never join RAY_ADDRESS implicitly
        kw["_node_ip_address"] = "127.0.0.1"  # a local sweep talks to this machine only
    try:
        ray.init(**kw)
    except Exception as exc:  # noqa: BLE001 - ConnectionError, RuntimeError, ValueError...
        raise RayUnreachable(f"Ray could not start or join {address or 'a local cluster'}: "
                             f"{exc}") from None
    return ray


def run_sweep(spec: Spec, out_dir: str | os.PathLike, *, serial: bool = False,
              address: str | None = None, workers: int | None = None,
              progress: bool | None = None, report: bool = True) -> Results:
    """Fly the runs not yet in ``out_dir/results.parquet`` (serially, or as Ray tasks) and
    record every one; write the summary report. Returns the results."""
    from tqdm import tqdm  # noqa: PLC0415

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = Results(out)
    todo = [r for r in spec.runs if not results.done(r.run_id)]
    bar = tqdm(total=len(spec.runs), initial=len(spec.runs) - len(todo), desc=spec.name,
               unit="run", file=sys.stderr, disable=(None if progress is None else not progress))
    try:
        if serial:
            for run in todo:
                results.add(_row(run, run_flight(run.flight.to_dict())))
                bar.update()
        elif todo:
            ray = start_ray(address, workers)
            remote = ray.remote(num_cpus=1, max_retries=0)(run_flight)
            pending = {remote.remote(r.flight.to_dict()): r for r in todo}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                for ref in done:
                    run = pending.pop(ref)
                    try:
                        outcome = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - a lost worker is a failed run
                        outcome = {"status": "failed", "wall_s": math.nan,
                                   "error": f"{type(exc).__name__}: {exc}"[:2000]}
                    results.add(_row(run, outcome))
                    bar.update()
    finally:
        bar.close()
        results.flush()
    if report:
        write_sweep_report(spec, results, out)
    return results


# ------------------------------------------------------------------------------ report
def write_sweep_report(spec: Spec, results: Results, out: Path) -> Path:
    """``out/report.md``: runs and failures, a table of the metrics per controller, each
    plotted metric against every numeric swept input, and its distribution per controller."""
    import matplotlib  # noqa: PLC0415
    import pandas as pd  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    df = results.frame()
    ids = {r.run_id for r in spec.runs}
    df = df[df["run_id"].isin(ids)] if len(df) else df
    ok = df[df["status"] == "ok"] if len(df) else df
    failed = df[df["status"] != "ok"] if len(df) else df
    md = [f"# Sweep {spec.name}", "",
          f"{len(spec.runs)} runs, {len(ok)} ok, {len(failed)} failed; spec `{spec.path}`; "
          f"results `results.parquet` (one row per run).", ""]
    metrics = [m for m in REPORT_METRICS if m in ok.columns]
    if len(ok) and metrics:
        # one row per value of every non-numeric swept input (a case), per controller
        cases = [k for k in spec.inputs if k != "controller" and k in ok.columns and
                 not pd.api.types.is_numeric_dtype(ok[k])]
        keys = [*cases, "controller"]
        md += ["## Metrics per " + " and ".join(keys), "",
               "| " + " | ".join(keys) + " | runs | crashed | " + " | ".join(
                   f"{m} mean / p50 / p95" for m in metrics) + " |",
               "|" + "---|" * (len(keys) + 2 + len(metrics))]
        for values, g in ok.groupby(keys, sort=False):
            values = values if isinstance(values, tuple) else (values,)
            cells = [f"{g[m].mean():.4g} / {g[m].median():.4g} / {g[m].quantile(0.95):.4g}"
                     for m in metrics]
            crashed = int(g["crashed"].astype(bool).sum()) if "crashed" in g else 0
            md.append("| " + " | ".join(f"`{v}`" for v in values) + f" | {len(g)} | "
                      f"{crashed} | " + " | ".join(cells) + " |")
        md.append("")
        figs = out / "figures"
        figs.mkdir(exist_ok=True)
        numeric = [k for k in spec.inputs if k in ok.columns and
                   pd.api.types.is_numeric_dtype(ok[k]) and not pd.api.types.is_bool_dtype(ok[k])]
        md += ["## Figures", ""]
        for key in numeric:
            fig, axes = plt.subplots(1, len(metrics), figsize=(4.5 * len(metrics), 3.5),
                                     squeeze=False)
            for ax, m in zip(axes[0], metrics, strict=True):
                for ctrl, g in ok.groupby("controller"):
                    ax.plot(g[key], g[m], "o", alpha=0.7, label=str(ctrl))
                ax.set_xlabel(key)
                ax.set_ylabel(m)
                ax.grid(alpha=0.3)
            axes[0][0].legend()
            fig.tight_layout()
            name = f"vs_{key.replace('.', '_')}.png"
            fig.savefig(figs / name, dpi=90)
            plt.close(fig)
            md += [f"**metrics vs {key}**", "", f"![metrics vs {key}](figures/{name})", ""]
        fig, axes = plt.subplots(1, len(metrics), figsize=(4.5 * len(metrics), 3.5),
                                 squeeze=False)
        for ax, m in zip(axes[0], metrics, strict=True):
            groups = [(str(c), g[m].dropna().to_numpy()) for c, g in ok.groupby("controller")]
            ax.boxplot([v for _, v in groups], tick_labels=[c for c, _ in groups])
            ax.set_ylabel(m)
            ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(figs / "distributions.png", dpi=90)
        plt.close(fig)
        md += ["**distribution per controller**", "",
               "![distribution per controller](figures/distributions.png)", ""]
    if len(failed):
        md += ["## Failed runs", "", "| run | error |", "|---|---|"]
        for _, r in failed.head(50).iterrows():
            md.append(f"| {r['run']} | {str(r['error'])[:300]} |")
        md.append("")
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path
