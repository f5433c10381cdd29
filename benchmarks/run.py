#!/usr/bin/env python3
"""quadfc benchmarks: speed, CPU, loop timing and protocol latency, measured, not asserted.

    python benchmarks/run.py            full run (5 repeats, ~10 min)
    python benchmarks/run.py --quick    short run (3 repeats, ~2 min)
    ./dev bench [--quick] [...]         the same through the project's entry point

Prints the figure table (median [min–max] over repeats, target, ArduPilot SITL's number on
this kind of machine, verdict), the cost of a simulated second split by task, how the cost
grows with telemetry streams and with vehicles side by side, and the micro-benchmarks; and
writes everything, raw samples included, to ``--json`` (default ./bench-results.json).
What each figure measures and how: docs/BENCHMARKS.md.

Only 127.0.0.1 is used, on ports the kernel hands out (bind port 0), so a benchmark never
collides with a running emulator or ground station. Every child process is stopped on
exit, also on Ctrl-C.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import os
import platform
import selectors
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

try:
    import bench_procs as procs
    from bench_client import Client, Drain
    from bench_report import Figure, figure_table, fmt, fmt_spread, median, percentile
    from bench_report import table as text_table
    from bench_session import realtime_session
except ImportError as exc:  # pymavlink missing: not the project's venv
    sys.exit(f"benchmarks/run.py: {exc}; run it with the project's venv: ./dev bench "
             "(or .venv/bin/python benchmarks/run.py)")

PLANS = {
    "quick": {
        "repeat": 3, "lockstep_s": 10.0, "split_s": 5.0, "takeoff_s": 5.0,
        "rt_window_s": 5.0, "n_rtt": 200, "n_reads": 200, "aq_s": 0.5,
        "aq_rates": [1000.0, 400.0],
        "micro_number": 10000,
        "streams_s": 4.0, "streams_repeat": 1,
        "vehicles_lockstep": [1, 2, 4], "vehicles_lockstep_s": 4.0,
        "vehicles_rt": [1, 2], "vehicles_rt_s": 4.0, "vehicles_repeat": 1,
    },
    "full": {
        "repeat": 5, "lockstep_s": 20.0, "split_s": 10.0, "takeoff_s": 5.0,
        "rt_window_s": 30.0, "n_rtt": 200, "n_reads": 200, "aq_s": 2.0,
        "aq_rates": [1000.0, 500.0, 400.0],
        "micro_number": 50000,
        "streams_s": 10.0, "streams_repeat": 3,
        "vehicles_lockstep": [1, 2, 4], "vehicles_lockstep_s": 10.0,
        "vehicles_rt": [1, 2, 4], "vehicles_rt_s": 10.0, "vehicles_repeat": 2,
    },
}
SECTIONS = ("micro", "lockstep", "ekf", "lab", "streams", "vehicles", "realtime")
CONTROLLERS = ("quat", "lqr")
#: stream configurations of the telemetry scaling: name -> interval of every stream [µs]
#: (0 = the defaults; SET_MESSAGE_INTERVAL clamps to one attitude tick, 2000 µs)
STREAM_CONFIGS = [("default (13 streams)", 0), ("all 14 at 50 Hz", 20000),
                  ("all 14 at 100 Hz", 10000), ("all 14 at 250 Hz", 4000),
                  ("all 14 at 500 Hz", 2000)]


def log(*args) -> None:
    print(*args, file=sys.stderr, flush=True)


# -- machine -----------------------------------------------------------------------------
def _read(path: str) -> str:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return ""


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def machine() -> dict:
    cpuinfo = _read("/proc/cpuinfo")
    model = next((ln.split(":", 1)[1].strip() for ln in cpuinfo.splitlines()
                  if ln.startswith("model name")), platform.processor() or "unknown")
    mhz = next((ln.split(":", 1)[1].strip() for ln in cpuinfo.splitlines()
                if ln.startswith("cpu MHz")), None)
    mem = next((ln.split(":", 1)[1].strip() for ln in _read("/proc/meminfo").splitlines()
                if ln.startswith("MemTotal")), None)
    dirty = [ln[3:] for ln in _git("status", "--porcelain").splitlines()
             if ln[3:].startswith(("fc/", "sim/")) and not ln.startswith("??")]
    env_keys = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS", "QUADFC_NO_JIT", "PYTHONDONTWRITEBYTECODE")
    return {
        "cpu_model": model, "cpu_mhz": mhz, "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(), "mem_total": mem,
        "os": platform.platform(), "python": platform.python_version(),
        "python_executable": sys.executable,
        "packages": {d: _version(d) for d in ("numpy", "numba", "llvmlite", "pymavlink",
                                              "pyproj", "scipy")},
        "env": {k: os.environ.get(k, "unset") for k in env_keys},
        "loadavg_start": _read("/proc/loadavg").split()[:3],
        "git_commit": _git("rev-parse", "--short", "HEAD"),
        "product_trees": _git("rev-parse", "HEAD:fc", "HEAD:sim").split(),
        "git_uncommitted_product_files": dirty,
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }


def machine_text(m: dict) -> str:
    p, e = m["packages"], m["env"]
    lines = [
        f"machine: {m['cpu_model']} ({m['cpu_mhz']} MHz), {m['logical_cpus']} logical CPUs "
        f"({m['usable_cpus']} usable), {m['mem_total']}; {m['os']}",
        f"python {m['python']}  numpy {p['numpy']}  numba {p['numba']} (llvmlite "
        f"{p['llvmlite']})  pymavlink {p['pymavlink']}  pyproj {p['pyproj']}",
        "env: " + "  ".join(f"{k}={v}" for k, v in e.items()),
        f"load average at start: {' '.join(m['loadavg_start'])}"
        + (f", at end: {' '.join(m['loadavg_end'])}" if m.get("loadavg_end") else ""),
        f"code: git {m['git_commit']}" + (
            f" + uncommitted changes in {', '.join(m['git_uncommitted_product_files'])}"
            if m["git_uncommitted_product_files"] else " (clean fc/, sim/)"),
    ]
    if m.get("product_changed"):
        lines.append(f"fc/ OR sim/ CHANGED DURING THE RUN: at the end git {m['git_commit_end']}"
                     + (f" + uncommitted {', '.join(m['git_uncommitted_product_files_end'])}"
                        if m["git_uncommitted_product_files_end"] else ""))
    return "\n".join(lines)


# -- child processes ---------------------------------------------------------------------
def _result_of(out: str) -> dict | None:
    for line in reversed(out.splitlines()):
        if line.startswith("BENCH_RESULT "):
            return json.loads(line[len("BENCH_RESULT "):])
    return None


def run_micro(number: int, repeat: int) -> dict:
    m0 = procs.machine_jiffies()
    proc = procs.spawn([str(HERE / "bench_micro.py"),
                        json.dumps({"number": number, "repeat": repeat})])
    try:
        out, err = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        procs.stop(proc)
        raise RuntimeError("micro-benchmarks did not finish in 300 s") from None
    procs.stop(proc)
    m1 = procs.machine_jiffies()
    res = _result_of(out)
    if res is not None and m0 and m1 and m1[1] > m0[1]:
        res["machine_busy_cores"] = (m1[0] - m0[0]) / (m1[1] - m0[1]) * m1[2]
    if res is None:
        raise RuntimeError(f"micro-benchmarks failed (rc {proc.returncode}): "
                           f"{err.strip()[-400:]}")
    return res


def run_vehicles(cfgs: list[dict], timeout_s: float = 300.0) -> list[list[dict]]:
    """Run vehicle workers side by side, each with a draining client; start their
    measurement windows together (READY / go) when there are several. Returns, per worker,
    the list of its runs' results (one unless its cfg has "runs")."""
    clients = [Client() for _ in cfgs]
    drain = Drain(clients).start()
    together = len(cfgs) > 1
    children = []
    results: list[list[dict]] = []
    try:
        for cfg, c in zip(cfgs, clients, strict=True):
            cfg = dict(cfg, port=c.port, wait_go=together)
            children.append(procs.spawn([str(HERE / "bench_vehicle.py"), json.dumps(cfg)],
                                        stdin=subprocess.PIPE if together else
                                        subprocess.DEVNULL))
        if together:
            sel = selectors.DefaultSelector()
            for ch in children:
                sel.register(ch.stdout, selectors.EVENT_READ, ch)
            waiting = set(children)
            deadline = time.monotonic() + 120.0
            while waiting and time.monotonic() < deadline:
                for key, _ in sel.select(1.0):
                    line = key.data.stdout.readline()
                    if line.strip() == "READY" or not line:
                        waiting.discard(key.data)
                        sel.unregister(key.fileobj)
            sel.close()
            for ch in children:
                if ch.poll() is None:
                    ch.stdin.write("go\n")
                    ch.stdin.flush()
        t_end = time.monotonic() + timeout_s
        for ch, c in zip(children, clients, strict=True):
            try:
                out, err = ch.communicate(timeout=max(1.0, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                out, err = procs.stop(ch)
                err = "timed out; " + err
            procs.stop(ch)
            res = _result_of(out)
            if res is None:
                runs = [{"error": f"vehicle worker failed (rc {ch.returncode}): "
                                  f"{err.strip()[-400:]}"}]
            else:
                runs = res["runs"]
            for run in runs:
                run["import_s"] = (res or {}).get("import_s")
                run["client"] = {"datagrams": c.n_datagrams, "bytes": c.n_bytes}
                if "error" in run:
                    log(f"    vehicle worker: {run['error']}")
            results.append(runs)
    finally:
        for ch in children:
            procs.stop(ch)
        drain.stop()
        for c in clients:
            c.close()
    return results


def _window(res: dict, name: str) -> dict | None:
    return next((w for w in res.get("windows", []) if w["name"] == name), None)


# -- sections ----------------------------------------------------------------------------
def section_micro(plan, R, figs, out):
    res = run_micro(plan["micro_number"], R)
    out["micro"] = res
    us = res["us"]
    figs["plant_step"].samples = us["plant_step"]
    for c in CONTROLLERS:
        figs[f"{c}_update"].samples = us.get(f"{c}_update", [])
    busy = res.get("machine_busy_cores")
    for k in ("plant_step", "quat_update", "lqr_update"):
        figs[k].note = ("" if res.get("jit") else "numba JIT off; ") + \
            (f"machine busy {busy:.1f} cores" if busy is not None else "")


def section_lab(plan, R, figs, out):
    """Headless speed and sweep throughput (benchmarks/bench_lab.py, in a child process:
    it starts and stops Ray)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "lab.json"
        cmd = [sys.executable, str(Path(__file__).with_name("bench_lab.py")), "--json",
               str(path)] + (["--quick"] if plan["repeat"] < 5 else [])
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            raise RuntimeError(f"bench_lab.py: {proc.stderr.strip()[-500:]}")
        out["lab"] = json.loads(path.read_text())
        out["lab_text"] = proc.stdout.strip()
    for key, v in out["lab"]["speed"].items():  # every repeat of each flight a sample
        if f"headless_{key}" in figs:
            figs[f"headless_{key}"].samples = list(v["per_cpu_s"])
    log("    " + out["lab_text"].replace("\n", "\n    "))


def section_lockstep(plan, R, figs, out):
    runs = {c: [] for c in CONTROLLERS}
    for r in range(R):
        order = CONTROLLERS if r % 2 == 0 else CONTROLLERS[::-1]  # no order bias
        cfgs = [{"controller": c, "windows": [
            {"name": "hover", "scenario": "hover", "sim_s": plan["lockstep_s"]},
            {"name": "mission", "scenario": "mission", "sim_s": plan["lockstep_s"]},
            {"name": "split", "scenario": "mission", "sim_s": plan["split_s"],
             "plant_timer": True}]} for c in order]
        results = run_vehicles([{"clock": "lockstep", "takeoff_s": plan["takeoff_s"],
                                 "runs": cfgs}])[0]
        tx = sum((x.get("link") or {}).get("tx_bytes", 0) for x in results)
        for c, res in zip(order, results, strict=False):
            runs[c].append(res)
            if "error" in res:
                log(f"    lockstep {c} #{r + 1}: {res['error']}")
                out.setdefault("problems", []).append(f"lockstep {c} #{r + 1}: {res['error']}")
                for scen in ("hover", "mission"):
                    figs[f"lockstep_{c}_{scen}"].reason = short(res["error"])
                continue
            speeds = []
            for scen in ("hover", "mission"):
                w = _window(res, scen)
                ok = w and w["state"]["armed"] and not w["state"]["landed"] and \
                    w["state"]["controller"] == c
                if ok:
                    figs[f"lockstep_{c}_{scen}"].samples.append(w["speed"])
                    speeds.append(w["speed"])
                else:
                    figs[f"lockstep_{c}_{scen}"].reason = short(
                        f"vehicle not flying: {w and w['state']}")
            log(f"    lockstep {c} #{r + 1}: " + ", ".join(f"{s:.1f}×" for s in speeds))
        if results and "client" in results[0]:
            # bytes, not datagrams: the vehicle batches a tick's frames into one datagram
            log(f"    (client received {100 * results[0]['client']['bytes'] / max(1, tx):.1f}"
                " % of the bytes the vehicle sent)")
    out["lockstep"] = runs
    for c in CONTROLLERS:
        for scen in ("hover", "mission"):
            ws = [_window(r, scen) for r in runs[c] if "error" not in r]
            ws = [w for w in ws if w]
            per_cpu = median([w["sim_s"] / w["cpu_s"] for w in ws if w["cpu_s"] > 0])
            busy = median([w.get("machine_busy_cores") for w in ws])
            if per_cpu:
                figs[f"lockstep_{c}_{scen}"].note = \
                    f"{per_cpu:.1f}× per CPU-s; machine busy {fmt(busy, '{:.1f}')} cores"


def section_ekf(plan, R, figs, out):
    """The lockstep rows again with the simulated sensors and the EKF (FC_EST_TYPE = 1),
    and the real-time CPU of one such vehicle process (bench_vehicle's real-time clock)."""
    ekf = {"FC_EST_TYPE": 1}
    runs = {c: [] for c in CONTROLLERS}
    for r in range(R):
        order = CONTROLLERS if r % 2 == 0 else CONTROLLERS[::-1]
        cfgs = [{"controller": c, "params": ekf, "windows": [
            {"name": "hover", "scenario": "hover", "sim_s": plan["lockstep_s"]},
            {"name": "mission", "scenario": "mission", "sim_s": plan["lockstep_s"]}]}
            for c in order]
        results = run_vehicles([{"clock": "lockstep", "takeoff_s": plan["takeoff_s"],
                                 "runs": cfgs}])[0]
        for c, res in zip(order, results, strict=False):
            runs[c].append(res)
            for scen in ("hover", "mission"):
                key = f"ekf_lockstep_{c}_{scen}"
                w = _window(res, scen) if "error" not in res else None
                if w and w["state"]["armed"] and not w["state"]["landed"]:
                    figs[key].samples.append(w["speed"])
                else:
                    figs[key].reason = short(res.get("error") or f"vehicle not flying: "
                                             f"{w and w['state']}")
            log(f"    ekf lockstep {c} #{r + 1}: " + ", ".join(
                f"{w['speed']:.1f}×" for w in res.get("windows", []) if w.get("speed")))
    # R hover windows back to back in one vehicle process: one window's CPU moves by
    # +-20 % with the machine's load, a median of several is a figure
    res = run_vehicles([{"controller": "quat", "clock": "realtime", "params": ekf,
                         "takeoff_s": plan["takeoff_s"], "windows": [
                             {"name": f"hover {i + 1}", "scenario": "hover",
                              "sim_s": plan["rt_window_s"]} for i in range(R)]}])[0][0]
    for i in range(R):
        w = _window(res, f"hover {i + 1}") if "error" not in res else None
        if w and w["wall_s"] > 0:
            figs["ekf_cpu_rt_hover"].samples.append(100 * w["cpu_s"] / w["wall_s"])
            log(f"    ekf real time #{i + 1}: CPU {100 * w['cpu_s'] / w['wall_s']:.2f} % of "
                "a core")
        else:
            figs["ekf_cpu_rt_hover"].reason = short(res.get("error", "no window"))
    out["ekf"] = runs


SPLIT_ROWS = [
    ("plant step (Quadrotor.step, timed inline)", "plant"),
    ("controller (attitude + position tasks)", "controller"),
    ("mixer (motors task)", "mixer"),
    ("navigation task (modes, mission, failsafes)", "navigation"),
    ("sensors task", "sensors"),
    ("MAVLink send (telemetry + heartbeat tasks)", "send"),
    ("MAVLink receive (receive task)", "receive"),
    ("flight_log task (the ULog, when recording)", "flight_log"),
    ("scheduler inside the tick (tick total − task functions)", "sched"),
    ("clock wait: idle until the tick (RT; spin_ns before it, if set)", "idle"),
    ("clock wait: spin of the last spin_ns, sleep(0) loop (RT)", "spin"),
    ("outside the tick (Simulation.tick/run, battery, tick stats; RT: remainder)", "rest"),
]


def split_of(w: dict, use_cpu: bool = False) -> dict:
    """µs per simulated second of each part of a window (see SPLIT_ROWS).

    Task rows are the task functions alone (timed by wrappers in the split windows) when
    available, else the scheduler's figure for the task."""
    t = w["tasks"]
    sim_s = w["sim_s"]

    def task(*names):
        return sum(t[n].get("fn_total_us", t[n]["total_us"]) for n in names if n in t) / sim_s

    total = (w["cpu_s"] if use_cpu else w["wall_s"]) * 1e6 / sim_s
    tick = w["tick_total_us"] / sim_s
    plant = w["plant_total_us"] / sim_s if w.get("plant_steps") else None
    tasks_sum = task(*t.keys())
    d = {"plant": plant, "controller": task("attitude", "position"), "mixer": task("motors"),
         "navigation": task("navigation"), "sensors": task("sensors"),
         "send": task("telemetry", "heartbeat"), "receive": task("receive"),
         "flight_log": task("flight_log"), "sched": tick - tasks_sum}
    wait = w["wait_cpu_us"] / sim_s if use_cpu and "wait_cpu_us" in w else None
    spin = w["spin_cpu_us"] / sim_s if wait is not None and "spin_cpu_us" in w else None
    d.update(idle=None if wait is None else wait - (spin or 0.0), spin=spin,
             rest=total - tick - (plant or 0.0) - (wait or 0.0), total=total)
    return d


def section_streams(plan, R, figs, out):
    runs = []
    for r in range(plan["streams_repeat"]):
        windows = [{"name": name, "scenario": "hover", "sim_s": plan["streams_s"],
                    "streams": {"all": interval}} for name, interval in STREAM_CONFIGS]
        res = run_vehicles([{"controller": "quat", "clock": "lockstep",
                             "takeoff_s": plan["takeoff_s"], "windows": windows}])[0][0]
        runs.append(res)
        if "error" in res:
            log(f"    streams #{r + 1}: {res['error']}")
        else:
            log(f"    streams #{r + 1}: " + ", ".join(
                f"{w['tx_msgs'] / w['sim_s']:.0f} msg/s {w['speed']:.1f}×" for w in res["windows"]))
    out["streams"] = runs


def section_vehicles(plan, R, figs, out):
    lock, rt = {}, {}
    for rep in range(plan["vehicles_repeat"]):
        for n in plan["vehicles_lockstep"]:
            cfgs = [{"controller": "quat", "clock": "lockstep", "instance": i,
                     "takeoff_s": plan["takeoff_s"],
                     "windows": [{"name": "mission", "scenario": "mission",
                                  "sim_s": plan["vehicles_lockstep_s"]}]} for i in range(n)]
            res = [x[0] for x in run_vehicles(cfgs)]
            lock.setdefault(str(n), []).append(res)
            ws = [_window(x, "mission") for x in res]
            if all(ws):
                span = max(w["t_end"] for w in ws) - min(w["t_start"] for w in ws)
                agg = sum(w["sim_s"] for w in ws) / span
                log(f"    {n} vehicle(s) lockstep #{rep + 1}: per vehicle "
                    + ", ".join(f"{w['speed']:.1f}×" for w in ws) + f"; aggregate {agg:.1f}×")
            else:
                log(f"    {n} vehicle(s) lockstep #{rep + 1}: " + "; ".join(
                    x.get("error", "") for x in res))
        for n in plan["vehicles_rt"]:
            cfgs = [{"controller": "quat", "clock": "realtime", "instance": i,
                     "takeoff_s": plan["takeoff_s"],
                     "windows": [{"name": "hover", "scenario": "hover",
                                  "sim_s": plan["vehicles_rt_s"], "plant_timer": True}]}
                    for i in range(n)]
            res = [x[0] for x in run_vehicles(cfgs)]
            rt.setdefault(str(n), []).append(res)
            ws = [_window(x, "hover") for x in res]
            if all(ws):
                log(f"    {n} vehicle(s) real time #{rep + 1}: CPU per vehicle "
                    + ", ".join(f"{100 * w['cpu_s'] / w['wall_s']:.1f} %" for w in ws)
                    + "; slips " + ", ".join(str(w["slips"]) for w in ws))
            else:
                log(f"    {n} vehicle(s) real time #{rep + 1}: " + "; ".join(
                    x.get("error", "") for x in res))
    out["vehicles"] = {"lockstep": lock, "realtime": rt}


def section_realtime(plan, R, figs, out):
    sessions = []
    for r in range(R):
        log(f"  real-time session {r + 1}/{R}")
        s = realtime_session(plan["rt_window_s"], plan["n_rtt"], plan["n_reads"],
                             plan["aq_s"], plan["aq_rates"], log=log)
        sessions.append(s)
        for e in s["errors"]:
            log(f"    problem: {e}")
        _session_figures(s, figs)
    out["realtime"] = sessions
    for scen in ("hover", "mission"):
        busy = median([(s.get(scen) or {}).get("machine_busy_cores") for s in sessions])
        if busy is not None:
            figs[f"cpu_rt_{scen}"].note = f"machine busy {busy:.1f} cores (all processes)"
    probes = [s["probe"] for s in sessions if "slips" in (s.get("probe") or {})]
    if probes:  # the same pacing with no work in the ticks, over the same windows
        per_60 = [p["slips"] * 60.0 / max(p["seconds"], 1e-9) for p in probes]
        worst = max(p["worst_late_us"] for p in probes) / 1e3
        figs["rt_slips_60s"].note = (f"the bare pacing loop beside it: "
                                     f"{fmt_spread(per_60, '{:.0f}')} / 60 s, worst start "
                                     f"{worst:.1f} ms late (bench_probe.py)")
    groups = {"flight": ("cpu_rt_hover", "cpu_rt_mission", "rt_slips_60s", "rt_late_p99",
                         "boot_to_armable"),
              "protocol": ("cmd_rtt_p50", "cmd_rtt_p99", "param_read_p50",
                           "mission_upload_500", "param_list_rate", "aq_max_rate",
                           "boot_to_armable_lqr")}
    for part, keys in groups.items():
        errs = [e for s in sessions for e in s["errors"] if e.startswith(part)]
        for key in keys:
            f = figs[key]
            if not f.samples and not f.reason:
                f.reason = short(errs[0]) if errs else "no sample"
    out.setdefault("problems", []).extend(
        f"real-time session {i + 1}: {e}" for i, s in enumerate(sessions) for e in s["errors"])


def short(text: str, n: int = 70) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n - 1] + "…"


def _session_figures(s: dict, figs: dict) -> None:
    for scen in ("hover", "mission"):
        w = s.get(scen) or {}
        if "cpu_pct" in w:
            figs[f"cpu_rt_{scen}"].samples.append(w["cpu_pct"])
        elif w.get("error"):
            figs[f"cpu_rt_{scen}"].reason = w["error"]
    ws = [s.get("hover") or {}, s.get("mission") or {}]
    if all("slips" in w for w in ws):
        span = sum(w["slip_span_s"] for w in ws)
        figs["rt_slips_60s"].samples.append(sum(w["slips"] for w in ws) * 60.0 / span)
    else:
        figs["rt_slips_60s"].reason = next((w.get("slips_error") for w in ws
                                            if w.get("slips_error")), None)
    ex = s.get("exit_report") or {}
    if "late_p99_us" in ex:
        figs["rt_late_p99"].samples.append(ex["late_p99_us"])
    else:
        figs["rt_late_p99"].reason = "no exit timing table from the flight's vehicle"
    rtt = s.get("rtt") or {}
    if rtt.get("ms"):
        figs["cmd_rtt_p50"].samples.append(percentile(rtt["ms"], 50))
        figs["cmd_rtt_p99"].samples.append(percentile(rtt["ms"], 99))
        if rtt.get("lost"):
            figs["cmd_rtt_p99"].note = f"{rtt['lost']} ACKs missing"
    elif rtt:
        for k in ("cmd_rtt_p50", "cmd_rtt_p99"):
            figs[k].reason = f"no COMMAND_ACK to {rtt.get('lost')} DO_CHANGE_SPEED within 1 s"
    pr = s.get("param_read") or {}
    if pr.get("ms"):
        figs["param_read_p50"].samples.append(percentile(pr["ms"], 50))
        if pr.get("lost"):
            figs["param_read_p50"].note = f"{pr['lost']} PARAM_VALUEs missing"
    elif pr:
        figs["param_read_p50"].reason = f"no PARAM_VALUE to {pr.get('lost')} reads within 1 s"
    mu = s.get("mission_upload") or {}
    if mu.get("s") is not None and mu.get("result") == 0:
        figs["mission_upload_500"].samples.append(mu["s"])
    elif mu:
        figs["mission_upload_500"].reason = mu.get("error") or f"MISSION_ACK {mu.get('result')}"
    pl = s.get("param_list") or {}
    if pl.get("rate"):
        figs["param_list_rate"].samples.append(pl["rate"])
        figs["param_list_rate"].note = f"{pl['count']} params"
    elif pl:
        figs["param_list_rate"].reason = pl.get("error")
    b = s.get("boot") or {}
    if b.get("armable_s") is not None:
        figs["boot_to_armable"].samples.append(b["armable_s"])
    b = s.get("boot_protocol") or {}
    if b.get("armable_s") is not None:
        figs["boot_to_armable_lqr"].samples.append(b["armable_s"])
    aq = s.get("aq") or {}
    rates = [e.get("sim_hz") for e in aq.values() if e.get("sim_hz")]
    if rates:
        figs["aq_max_rate"].samples.append(max(rates))
    elif aq:
        figs["aq_max_rate"].reason = "no ATTITUDE_QUATERNION at the requested rates"


def section_profile(plan, out, prof_dir: Path) -> str:
    import pstats  # noqa: PLC0415

    text = []
    for c in CONTROLLERS:
        path = prof_dir / f"bench-profile-{c}.prof"
        res = run_vehicles([{"controller": c, "clock": "lockstep", "profile": str(path),
                             "takeoff_s": plan["takeoff_s"],
                             "windows": [{"name": "mission", "scenario": "mission",
                                          "sim_s": 10.0}]}])[0][0]
        if "error" in res or not path.exists():
            text.append(f"profile {c}: n/a ({res.get('error', 'no profile written')})")
            continue
        st = pstats.Stats(str(path))
        total = st.total_tt
        rows = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:25]
        text.append(f"cProfile, lockstep mission, {c}, 10 simulated s: {total:.3f} s profiled "
                    f"(cProfile inflates call-heavy code; compare shares, not absolutes); "
                    f"{path}")
        trs = []
        for (file, line, fn), (_cc, nc, tt, ct, _callers) in rows:
            where = file.replace(str(REPO) + "/", "")
            if "site-packages" in where:
                where = where.split("site-packages/", 1)[1]
            trs.append([f"{where}:{line}({fn})", f"{nc}", f"{tt * 1e3:.1f}",
                        f"{100 * tt / total:.1f}", f"{ct * 1e3:.1f}"])
        text.append(text_table(["function", "calls", "self ms", "self %", "cum ms"], trs,
                               "lrrrr"))
        out.setdefault("profile", {})[c] = {"path": str(path), "total_s": total,
                                            "top": [dict(zip(["function", "calls", "self_ms",
                                                              "self_pct", "cum_ms"], r,
                                                             strict=True)) for r in trs]}
    return "\n\n".join(text)


# -- output ------------------------------------------------------------------------------
def figures_text(figs: dict[str, Figure]) -> str:
    rows = []
    for f in figs.values():
        rows.append([f.label, f.value_text(), f.target_text(), f.ardupilot, f.status(),
                     f.note])
    return text_table(["figure", "measured: median [min–max]", "target", "ArduPilot SITL",
                       "verdict (runs met)", "note"], rows, "llllll")


def split_text(out: dict) -> tuple[str, dict]:
    cols = {}
    for c in CONTROLLERS:
        ws = [_window(r, "split") for r in out.get("lockstep", {}).get(c, []) if "error" not in r]
        ws = [w for w in ws if w]
        if ws:
            cols[f"lockstep {c}"] = [split_of(w) for w in ws]
    rt1 = [x for rep in out.get("vehicles", {}).get("realtime", {}).get("1", []) for x in rep]
    ws = [_window(x, "hover") for x in rt1 if "error" not in x]
    ws = [w for w in ws if w]
    if ws:
        cols["real time quat (hover)"] = [split_of(w, use_cpu=True) for w in ws]
    if not cols:
        return "cost split: n/a (no lockstep or real-time window measured)", {}
    med = {name: {k: median([s[k] for s in splits if s[k] is not None])
                  for k in splits[0]} for name, splits in cols.items()}
    headers = ["µs per simulated second"]
    for name in cols:
        headers += [name, "%"]
    rows = []
    for label, key in [*SPLIT_ROWS, ("total (wall; RT: process CPU)", "total")]:
        row = [label]
        for name in cols:
            v, tot = med[name][key], med[name]["total"]
            row += [fmt(v, "{:.0f}"), fmt(100 * v / tot if v is not None and tot else None,
                                          "{:.1f}")]
        rows.append(row)
    return text_table(headers, rows), med


def streams_text(out: dict) -> tuple[str, dict]:
    runs = [r for r in out.get("streams", []) if "error" not in r]
    if not runs:
        errs = "; ".join(r.get("error", "") for r in out.get("streams", []))
        return f"telemetry scaling: n/a ({errs or 'not measured'})", {}
    rows, summary = [], {}
    xs, ys = [], []
    for name, _ in STREAM_CONFIGS:
        ws = [_window(r, name) for r in runs]
        ws = [w for w in ws if w]
        msgs = [w["tx_msgs"] / w["sim_s"] for w in ws]
        tel = [(w["tasks"]["telemetry"]["total_us"] + w["tasks"]["heartbeat"]["total_us"])
               / w["sim_s"] for w in ws]
        wall = [w["wall_s"] * 1e6 / w["sim_s"] for w in ws]
        speed = [w["speed"] for w in ws]
        xs += msgs
        ys += tel
        summary[name] = {"msgs_per_sim_s": median(msgs), "send_us_per_sim_s": median(tel),
                         "wall_us_per_sim_s": median(wall), "speed": median(speed)}
        rows.append([name, fmt(median(msgs), "{:.0f}"), fmt_spread(tel, "{:.0f}"),
                     fmt_spread(wall, "{:.0f}"), fmt_spread(speed, "{:.1f}"),
                     fmt(median(wall) / 1e4 if median(wall) else None, "{:.2f}")])
    slope = None
    if len(set(xs)) > 1:
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / \
            sum((x - mx) ** 2 for x in xs)
    summary["us_per_message"] = slope
    text = text_table(["streams (lockstep, quat, hovering)", "msgs/sim s",
                       "send µs/sim s", "wall µs/sim s", "speed ×",
                       "≈ % core at 1×"], rows)
    text += (f"\nmarginal cost of one more message: {fmt(slope, '{:.1f}')} µs "
             "(least-squares slope of send time against messages per simulated second)")
    return text, summary


def vehicles_text(out: dict) -> tuple[str, dict]:
    v = out.get("vehicles") or {}
    parts, summary = [], {"lockstep": {}, "realtime": {}}
    rows = []
    for n, reps in (v.get("lockstep") or {}).items():
        per, agg, cpu = [], [], []
        for res in reps:
            ws = [_window(x, "mission") for x in res if "error" not in x]
            ws = [w for w in ws if w]
            if len(ws) != int(n):
                continue
            span = max(w["t_end"] for w in ws) - min(w["t_start"] for w in ws)
            agg.append(sum(w["sim_s"] for w in ws) / span)
            per += [w["speed"] for w in ws]
            cpu += [w["cpu_s"] / w["wall_s"] for w in ws]
        summary["lockstep"][n] = {"per_vehicle_speed": median(per), "aggregate_speed":
                                  median(agg), "cpu_per_wall": median(cpu)}
        rows.append([n, fmt_spread(per, "{:.1f}"), fmt_spread(agg, "{:.1f}"),
                     fmt_spread(cpu, "{:.2f}")])
    if rows:
        parts.append(text_table(["vehicles (lockstep, mission)", "speed per vehicle ×",
                                 "aggregate sim-s/wall-s", "CPU/wall per vehicle"], rows))
    rows = []
    for n, reps in (v.get("realtime") or {}).items():
        cpu, slips, p99, sums = [], [], [], []
        for res in reps:
            ws = [_window(x, "hover") for x in res if "error" not in x]
            ws = [w for w in ws if w]
            for w in ws:
                cpu.append(100 * w["cpu_s"] / w["wall_s"])
                slips.append(w["slips"] * 60.0 / w["sim_s"])
                p99.append(w["late_p99_us"])
            if len(ws) == int(n):
                sums.append(sum(100 * w["cpu_s"] / w["wall_s"] for w in ws))
        summary["realtime"][n] = {"cpu_pct_per_vehicle": median(cpu),
                                  "slips_per_60s": median(slips), "late_p99_us": median(p99)}
        summary["realtime"][n]["cpu_pct_all_vehicles"] = median(sums)
        rows.append([n, fmt_spread(cpu, "{:.1f}"), fmt_spread(sums, "{:.1f}"),
                     fmt_spread(slips, "{:.0f}"), fmt_spread(p99, "{:.0f}")])
    if rows:
        parts.append(text_table(["vehicles (real time, hovering)", "CPU % per vehicle",
                                 "CPU % all vehicles", "slips / 60 s", "p99 lateness µs"],
                                rows))
    return "\n\n".join(parts) or "vehicle scaling: n/a (not measured)", summary


def micro_text(out: dict) -> str:
    us = (out.get("micro") or {}).get("us")
    if not us:
        return "micro-benchmarks: n/a"
    rows = [[k, fmt_spread(v, "{:.2f}")] for k, v in us.items()]
    return text_table(["call (µs per call)", "median [min–max]"], rows, "lr")


def details_text(out: dict) -> str:
    lines = []
    for i, s in enumerate(out.get("realtime", [])):
        b = s.get("boot") or {}
        aq = s.get("aq") or {}
        h, m = s.get("hover") or {}, s.get("mission") or {}
        rtt = (s.get("rtt") or {}).get("ms") or []
        lines.append(
            f"session {i + 1}: boot first datagram {fmt(b.get('first_datagram_s'), '{:.2f}')} s,"
            f" armable {fmt(b.get('armable_s'), '{:.2f}')} s at vehicle time "
            f"{fmt(b.get('armable_time_boot_ms'), '{:.0f}')} ms; CPU hover "
            f"{fmt(h.get('cpu_pct'), '{:.2f}')} % mission {fmt(m.get('cpu_pct'), '{:.2f}')} %"
            f" (machine busy {fmt(h.get('machine_busy_cores'), '{:.2f}')} / "
            f"{fmt(m.get('machine_busy_cores'), '{:.2f}')} cores); slips "
            f"{h.get('slips', 'n/a')} + {m.get('slips', 'n/a')} in "
            f"{fmt((h.get('slip_span_s') or 0) + (m.get('slip_span_s') or 0), '{:.0f}')} s; "
            f"RTT max {fmt(max(rtt) if rtt else None, '{:.2f}')} ms; ATTITUDE_QUATERNION "
            + ", ".join(f"{k} Hz asked -> {fmt(e.get('sim_hz'), '{:.0f}')} Hz vehicle time / "
                        f"{fmt(e.get('arrival_hz'), '{:.0f}')} Hz arrival"
                        for k, e in aq.items()))
        pr = s.get("probe") or {}
        if "slips" in pr:
            lines.append(f"  bare pacing loop beside it (bench_probe.py, {pr['seconds']:.0f} s):"
                         f" slipped {pr['slips']}, worst start {pr['worst_late_us']:.0f} µs late")
        elif pr.get("error"):
            lines.append(f"  bare pacing loop: {pr['error']}")
        ex = s.get("exit_report")
        if ex:
            lines.append(f"  flight's exit table ({ex['ticks'] / 1000:.0f} s: take-off, hover,"
                         f" mission): load {ex['load_pct']} %, slipped {ex['slipped']}, "
                         f"overruns {ex['overruns']}, lateness p99 {ex['late_p99_us']:.0f} µs"
                         f" max {ex['late_max_us']:.0f} µs")
        per_s = [rep["T_LATE_P99"] for w in (h, m) for _, rep in w.get("reports", [])]
        if per_s:
            lines.append(f"  T_LATE_P99 of each second in the windows: median "
                         f"{median(per_s):.0f} µs, worst {max(per_s):.0f} µs "
                         f"({len(per_s)} reports)")
        bp = s.get("boot_protocol") or {}
        if bp:
            lines.append(f"  protocol vehicle (--controller lqr): first datagram "
                         f"{fmt(bp.get('first_datagram_s'), '{:.2f}')} s, armable "
                         f"{fmt(bp.get('armable_s'), '{:.2f}')} s")
    gcs = []
    for c in CONTROLLERS:
        for x in out.get("lockstep", {}).get(c, []):
            w = _window(x, "mission") if "error" not in x else None
            if w and w.get("gc"):
                gcs.append(("lockstep " + c, w))
    for n, reps in ((out.get("vehicles") or {}).get("realtime") or {}).items():
        for res in reps:
            for x in res:
                w = _window(x, "hover") if "error" not in x else None
                if w and w.get("gc"):
                    gcs.append((f"real time, {n} vehicle(s)", w))
    if gcs:
        per = {}
        for name, w in gcs:
            g = w["gc"]
            e = per.setdefault(name, {"n": 0, "sim_s": 0.0, "total_us": 0.0, "max_us": 0.0,
                                      "slips": 0})
            e["n"] += g["n"]
            e["sim_s"] += w["sim_s"]
            e["total_us"] += g["total_us"]
            e["max_us"] = max(e["max_us"], g["max_us"])
            e["slips"] += w["slips"]
        lines.append("Python GC in the windows: " + "; ".join(
            f"{k}: {e['n'] / e['sim_s']:.1f} collections per sim s, "
            f"{e['total_us'] / e['sim_s']:.0f} µs per sim s, longest {e['max_us']:.0f} µs"
            + (f" (slipped ticks {e['slips']})" if k.startswith("real") else "")
            for k, e in per.items()))
    imp = (out.get("micro") or {}).get("import_s") or {}
    if imp and "error" not in imp:
        lines.append("python -X importtime -c 'import fc.emulator' (cumulative s): " + ", ".join(
            f"{k} {v:.2f}" for k, v in imp.items()))
    ls = out.get("lockstep", {})
    imps = [x.get("import_s") for c in CONTROLLERS for x in ls.get(c, []) if "error" not in x]
    if imps:
        lines.append("vehicle start-up in the lockstep workers (median): import fc.emulator "
                     f"{fmt(median(imps), '{:.2f}')} s; " + "; ".join(
                         f"{c}: Emulator build "
                         f"{fmt(median([x.get('build_s') for x in ls.get(c, [])]), '{:.3f}')} s,"
                         f" first tick "
                         f"{fmt(median([x.get('first_tick_s') for x in ls.get(c, [])]), '{:.3f}')}"
                         " s" for c in CONTROLLERS))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/run.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short run (3 repeats, ~2 min)")
    ap.add_argument("--repeat", type=int, default=None,
                    help="repeats of each figure (default: quick 3, full 5)")
    ap.add_argument("--json", type=Path, default=Path("bench-results.json"),
                    help="where to write the results (default ./bench-results.json)")
    ap.add_argument("--only", default=None,
                    help=f"comma-separated sections to run ({', '.join(SECTIONS)})")
    ap.add_argument("--rt-seconds", type=float, default=None,
                    help="length of each real-time CPU window, hover and mission "
                         "(default: quick 5, full 30: 10 / 60 s of loop per session)")
    ap.add_argument("--profile", action="store_true",
                    help="also cProfile a lockstep mission per controller and print the top "
                         "functions (.prof files next to the JSON)")
    args = ap.parse_args(argv)
    plan = dict(PLANS["quick" if args.quick else "full"])
    if args.rt_seconds:
        plan["rt_window_s"] = args.rt_seconds
    R = args.repeat or plan["repeat"]
    plan["repeat"] = R
    only = SECTIONS if not args.only else tuple(s.strip() for s in args.only.split(","))
    unknown = set(only) - set(SECTIONS)
    if unknown:
        ap.error(f"unknown sections {sorted(unknown)}; known: {', '.join(SECTIONS)}")

    procs.install()
    t0 = time.perf_counter()
    m = machine()
    log(machine_text(m))
    figs = figure_table()
    out: dict = {"plan": plan, "mode": "quick" if args.quick else "full"}
    errors = []
    funcs = {"micro": section_micro, "lockstep": section_lockstep, "ekf": section_ekf,
             "lab": section_lab,
             "streams": section_streams,
             "vehicles": section_vehicles, "realtime": section_realtime}
    skipped = []
    try:
        for name in SECTIONS:
            if name not in only:
                skipped.append(name)
                continue
            ts = time.perf_counter()
            log(f"[{time.perf_counter() - t0:5.0f} s] {name} ...")
            try:
                funcs[name](plan, R, figs, out)
            except KeyboardInterrupt:
                raise
            except Exception as exc:  # noqa: BLE001 - one section lost, not the run
                msg = f"{name}: {type(exc).__name__}: {exc}"
                errors.append(msg)
                log("  " + msg)
                log(traceback.format_exc())
            out.setdefault("section_s", {})[name] = time.perf_counter() - ts
        profile = None
        if args.profile:
            log(f"[{time.perf_counter() - t0:5.0f} s] profile ...")
            try:
                profile = section_profile(plan, out, args.json.resolve().parent)
            except Exception as exc:  # noqa: BLE001
                errors.append(f"profile: {exc}")
    except KeyboardInterrupt:
        log("interrupted: stopping the children, printing what was measured")
        errors.append("interrupted")
        profile = None
    finally:
        procs.cleanup()
    sect_of = {"micro": ("plant_step", "quat_update", "lqr_update"),
               "lockstep": tuple(k for k in figs if k.startswith("lockstep_")),
               "ekf": tuple(k for k in figs if k.startswith("ekf_")),
               "lab": tuple(k for k in figs if k.startswith("headless_")),
               "realtime": ("cpu_rt_hover", "cpu_rt_mission", "rt_slips_60s", "rt_late_p99",
                            "cmd_rtt_p50", "cmd_rtt_p99", "param_read_p50",
                            "mission_upload_500", "param_list_rate", "boot_to_armable",
                            "boot_to_armable_lqr", "aq_max_rate")}
    for sect, keys in sect_of.items():
        for k in keys:
            if not figs[k].samples and not figs[k].reason:
                figs[k].reason = "section skipped" if sect in skipped else \
                    short(next((e for e in errors if e.startswith(sect)),
                               "interrupted" if "interrupted" in errors else "not measured"))
    m["loadavg_end"] = _read("/proc/loadavg").split()[:3]
    end = machine()
    m["git_commit_end"] = end["git_commit"]
    m["git_uncommitted_product_files_end"] = end["git_uncommitted_product_files"]
    m["product_changed"] = (end["product_trees"], end["git_uncommitted_product_files"]) != \
        (m["product_trees"], m["git_uncommitted_product_files"])
    if m["product_changed"]:
        errors.append(f"fc/ or sim/ changed during the run: git {m['git_commit']} -> "
                      f"{end['git_commit']} (uncommitted: "
                      f"{', '.join(end['git_uncommitted_product_files']) or 'none'}); "
                      "later sections measured newer code")
    duration = time.perf_counter() - t0
    split, split_summary = split_text(out)
    streams, streams_summary = streams_text(out)
    vehicles, vehicles_summary = vehicles_text(out)
    mode = "quick" if args.quick else "full"
    print(f"quadfc benchmarks ({mode}, {R} repeats, {duration:.0f} s)")
    print(machine_text(m))
    print()
    print(figures_text(figs))
    print("\ncost of one simulated second, by part (median over repeats; lockstep split "
          "window flies the mission)")
    print(split)
    if out.get("lab_text"):
        print("\nthe lab: headless flights and sweeps (benchmarks/bench_lab.py)")
        print(out["lab_text"])
    print("\ntelemetry streams")
    print(streams)
    print("\nvehicles side by side (--instance N, each with its own client)")
    print(vehicles)
    print("\nmicro-benchmarks")
    print(micro_text(out))
    det = details_text(out)
    if det:
        print("\ndetails")
        print(det)
    if profile:
        print("\nprofile")
        print(profile)
    problems = errors + out.get("problems", [])
    if problems:
        print("\nproblems")
        for e in problems:
            print("  " + e)
    result = {"machine": m, "duration_s": duration, "figures": [f.to_json() for f in
                                                                  figs.values()],
              "cost_split_us_per_sim_s": split_summary, "streams": streams_summary,
              "vehicles": vehicles_summary, "errors": problems, "raw": out}
    try:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1, default=str) + "\n")
        print(f"\nresults: {args.json}")
    except OSError as exc:
        print(f"\nresults not written: {exc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
