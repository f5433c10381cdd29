"""One vehicle under measurement, in its own process: ``python benchmarks/bench_vehicle.py CFG``.

The vehicle is built exactly as ``python -m fc --out udp:127.0.0.1:PORT`` builds it
(:class:`fc.emulator.Emulator`: Simulation + MAVLink endpoint + storage, explicit output
sent from an ephemeral port), paced by :class:`fc.clock.LockstepClock` (free-running for
lockstep, speed-up 1 for real time). The benchmark's client listens on PORT and drains
everything the vehicle sends, so every telemetry message is encoded, framed and handed to
a kernel socket that a client really reads.

Flight setup goes through the flight controller's own command entry points (the ones the
MAVLink command handler calls): arm, NAV_TAKEOFF to MIS_TAKEOFF_ALT, and for the mission
scenario a 40 m square at 5 m above home looped forever by DO_JUMP, started with
MISSION_START. Setup (boot, take-off, the first seconds of the mission) runs free; only
the measurement windows are paced by the configured clock. Streams are changed with the
same ``StreamScheduler.set_interval`` that SET_MESSAGE_INTERVAL calls.

Each measurement window reports deltas of the scheduler's own counters (run counts,
total run time and histograms per task and per tick, lateness, slipped ticks), the wall
and CPU time of the window, and link counters. CFG is a JSON object (see ``DEFAULTS``);
the result is one line ``BENCH_RESULT {json}`` on stdout.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from bench_procs import machine_jiffies  # noqa: E402

from fc import single_threaded_blas  # noqa: E402

single_threaded_blas()  # as python -m fc does, before numpy loads

DEFAULTS = {
    "controller": "quat",
    "airframe": "x500",
    "port": None,               # the client's UDP port (required)
    "instance": 0,
    "clock": "lockstep",        # or "realtime"
    "ticks_per_wake": None,     # realtime: None = python -m fc's default
    "takeoff_s": 6.0,           # simulated seconds from NAV_TAKEOFF to the first window
    "mission_settle_s": 3.0,    # after MISSION_START, before a mission window
    "streams": None,            # {"all": interval_us} or {"<msg id>": interval_us}
    "windows": [{"name": "hover", "scenario": "hover", "sim_s": 10.0}],
    "wait_go": False,           # print READY and wait for a line on stdin before windows
    "profile": None,            # path: cProfile the windows into this file
    "params": None,             # {name: value} booted with (e.g. {"FC_EST_TYPE": 1})
}


def _copy(h):
    """A snapshot of one of the scheduler's histograms (its own ``copy`` when it has one)."""
    if hasattr(h, "copy"):
        return h.copy()
    import copy  # noqa: PLC0415

    return copy.deepcopy(h)


def _since(later, earlier) -> dict:
    """n, total, mean, p50, p99 of what a histogram got between two snapshots.

    Uses the scheduler's ``Histogram.since`` (percentiles are its bins' upper edges); if
    the product lacks it, only counts and totals are given."""
    n = later.n - earlier.n
    total_ns = later.total_ns - earlier.total_ns
    out = {"n": n, "total_us": total_ns / 1e3, "mean_us": total_ns / 1e3 / n if n else None,
           "p50_us": None, "p99_us": None}
    if n and hasattr(later, "since"):
        summ = later.since(earlier).summary_us()
        out["p50_us"], out["p99_us"] = summ["p50_us"], summ["p99_us"]
    return out


class Snapshot:
    """The scheduler's cumulative counters at one instant."""

    def __init__(self, emu, plant_timer, task_timers):
        s = emu.sim.scheduler
        self.wall = time.perf_counter()
        self.mono = time.monotonic()
        self.cpu = time.process_time()
        self.tick = s.tick
        self.tick_hist = _copy(s.tick_hist)
        self.late_hist = _copy(s.late_hist)
        self.slips = s.slipped_ticks
        self.tasks = {t.spec.name: (t.runs, t.overruns, _copy(t.hist)) for t in s.tasks}
        self.fn_ns = {name: tt.ns for name, tt in task_timers.items()}
        st = emu.link.stats
        self.tx_msgs, self.tx_bytes, self.tx_errors = st.tx_msgs, st.tx_bytes, st.tx_errors
        self.rx_msgs = st.rx_msgs
        self.handler_errors = st.handler_errors
        self.plant_ns = plant_timer.ns if plant_timer else 0
        self.plant_n = plant_timer.n if plant_timer else 0


def window_delta(a: Snapshot, b: Snapshot, base_rate_hz: int) -> dict:
    sim_s = (b.tick - a.tick) / base_rate_hz
    wall = b.wall - a.wall
    tasks = {}
    for name, (runs1, over1, h1) in b.tasks.items():
        runs0, over0, h0 = a.tasks[name]
        d = _since(h1, h0)
        tasks[name] = {"runs": runs1 - runs0, "total_us": d["total_us"],
                       "mean_us": d["mean_us"], "p99_us": d["p99_us"],
                       "overruns": over1 - over0}
        if name in b.fn_ns:
            tasks[name]["fn_total_us"] = (b.fn_ns[name] - a.fn_ns.get(name, 0)) / 1e3
    tick = _since(b.tick_hist, a.tick_hist)
    late = _since(b.late_hist, a.late_hist)
    return {
        "sim_s": sim_s, "wall_s": wall, "cpu_s": b.cpu - a.cpu,
        "speed": sim_s / wall if wall > 0 else None,
        "ticks": b.tick - a.tick,
        "tick_total_us": tick["total_us"], "tick_p99_us": tick["p99_us"],
        "late_p50_us": late["p50_us"], "late_p99_us": late["p99_us"],
        "slips": b.slips - a.slips,
        "tasks": tasks,
        "tx_msgs": b.tx_msgs - a.tx_msgs, "tx_bytes": b.tx_bytes - a.tx_bytes,
        "tx_errors": b.tx_errors - a.tx_errors, "rx_msgs": b.rx_msgs - a.rx_msgs,
        "handler_errors": b.handler_errors - a.handler_errors,
        "plant_total_us": (b.plant_ns - a.plant_ns) / 1e3, "plant_steps": b.plant_n - a.plant_n,
    }


class TaskTimer:
    """Wraps one task's function to time the function alone (the scheduler's own figure
    for a task also holds some of its bookkeeping). Two perf_counter_ns reads per run."""

    def __init__(self, task):
        self.ns = 0
        fn = task.fn
        timer = time.perf_counter_ns

        def timed():
            t0 = timer()
            try:
                fn()
            finally:
                self.ns += timer() - t0

        task.fn = timed


class PlantTimer:
    """Wraps ``Quadrotor.step`` of one simulation to time it (the plant runs outside the
    scheduler, in Simulation.tick). Costs two perf_counter_ns calls per step."""

    def __init__(self, plant):
        self.ns = 0
        self.n = 0
        self._step = plant.step
        timer = time.perf_counter_ns

        def step(state, cmd, dt, env=None):
            t0 = timer()
            out = self._step(state, cmd, dt, env)
            self.ns += timer() - t0
            self.n += 1
            return out

        plant.step = step


def square_mission(fc, side_m: float = 40.0, alt_m: float = 5.0):
    """A 40 m square at 5 m above home, flown for ever (DO_JUMP to item 0, repeat -1)."""
    from pymavlink.dialects.v20 import common as m  # noqa: PLC0415

    from fc.mission import MissionItem  # noqa: PLC0415

    items = []
    for seq, (n, e) in enumerate(((side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0))):
        lat, lon, _ = fc.geo.to_geodetic((n, e, 0.0))
        items.append(MissionItem(seq=seq, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 command=m.MAV_CMD_NAV_WAYPOINT, param4=math.nan,
                                 x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=alt_m))
    items.append(MissionItem(seq=4, frame=m.MAV_FRAME_MISSION, command=m.MAV_CMD_DO_JUMP,
                             param1=0.0, param2=-1.0))
    return items


def apply_streams(emu, streams: dict) -> None:
    ep = emu.link
    now = int(emu.sim.fc.time_us)
    floor = ep.min_stream_interval_us()
    from fc.mavlink.streams import STREAMS  # noqa: PLC0415

    if "all" in streams:
        for spec in STREAMS:
            ep.streams.set_interval(spec.msg_id, int(streams["all"]), now, floor)
    for key, interval in streams.items():
        if key != "all":
            ep.streams.set_interval(int(key), int(interval), now, floor)


def state_of(emu) -> dict:
    fc = emu.sim.fc
    return {"armed": bool(fc.armed), "mode": list(fc.px4_mode), "landed": bool(fc.landed),
            "alt_m": -float(fc.est[2]), "controller": fc.controller.name,
            "controller_active": bool(fc.controller_active),
            "mission_seq": int(fc.mission.current_seq)}


class WaitTimer:
    """Wraps ``LockstepClock.wait_tick`` to measure the wall and CPU time the loop spends
    waiting for the next tick (idle, then the clock's ``spin_ns`` spin, if any). Costs two
    clock reads of each kind per tick."""

    def __init__(self, clock):
        self.wall_ns = 0
        self.cpu_ns = 0
        self.n = 0
        self.spin_cpu_ns = 0  # inside clock.sleep(0): the spin of the last spin_ns
        self.spins = 0
        wait = clock.wait_tick
        wall, cpu = time.perf_counter_ns, time.thread_time_ns
        sleep = clock.sleep

        def timed_sleep(seconds):
            c0 = cpu()
            sleep(seconds)
            if seconds == 0:
                self.spin_cpu_ns += cpu() - c0
                self.spins += 1

        clock.sleep = timed_sleep
        if getattr(clock, "idle", None) is sleep:
            clock.idle = timed_sleep  # no idle handler: sleeping is the idle

        def wait_tick(tick):
            w0, c0 = wall(), cpu()
            late = wait(tick)
            self.cpu_ns += cpu() - c0
            self.wall_ns += wall() - w0
            self.n += 1
            return late

        clock.wait_tick = wait_tick


class GcTimer:
    """Python's cyclic garbage collections (gc.callbacks): count, total and longest pause."""

    def __init__(self):
        import gc  # noqa: PLC0415

        self.n = 0
        self.total_ns = 0
        self.max_ns = 0
        self.by_gen = [0, 0, 0]
        self._t0 = 0
        gc.callbacks.append(self._cb)

    def _cb(self, phase, info):
        if phase == "start":
            self._t0 = time.perf_counter_ns()
        else:
            dt = time.perf_counter_ns() - self._t0
            self.n += 1
            self.total_ns += dt
            self.max_ns = max(self.max_ns, dt)
            self.by_gen[info.get("generation", 0)] += 1

    def snapshot(self):
        return (self.n, self.total_ns, list(self.by_gen))

    def since(self, snap, max_reset=True) -> dict:
        n0, t0, g0 = snap
        out = {"n": self.n - n0, "total_us": (self.total_ns - t0) / 1e3,
               "max_us": self.max_ns / 1e3,
               "by_generation": [a - b for a, b in zip(self.by_gen, g0, strict=True)]}
        if max_reset:
            self.max_ns = 0
        return out


def run_one(cfg: dict) -> dict:
    from fc.clock import DEFAULT_TICKS_PER_WAKE, LockstepClock  # noqa: PLC0415
    from fc.emulator import Emulator  # noqa: PLC0415
    t0 = time.perf_counter()
    data_dir = Path(tempfile.mkdtemp(prefix="quadfc-bench-vehicle-"))
    if cfg.get("params"):  # booted with them, as a saved parameter file
        from fc.params import ParamStore, build_specs  # noqa: PLC0415
        from sim.airframe import load_airframe  # noqa: PLC0415

        saved = ParamStore(build_specs(load_airframe(cfg["airframe"])))
        for name, value in cfg["params"].items():
            saved.set(name, value)
        saved.save(data_dir / "params.json")
    emu = Emulator(airframe=cfg["airframe"], controller=cfg["controller"],
                   instance=int(cfg["instance"]), outputs=[("127.0.0.1", int(cfg["port"]))],
                   data_dir=data_dir)
    sim, fc = emu.sim, emu.sim.fc
    realtime = cfg["clock"] == "realtime"
    # setup (boot, take-off, mission start) always free-running; the windows at cfg's pace
    setup = LockstepClock(sim.base_rate_hz, None)
    # real time as the CLI paces it (its --ticks-per-wake default), lockstep free-running
    clock = LockstepClock(sim.base_rate_hz, 1.0, ticks_per_wake=int(
        cfg["ticks_per_wake"] or DEFAULT_TICKS_PER_WAKE)) if realtime else \
        LockstepClock(sim.base_rate_hz, None)
    waits = WaitTimer(clock) if realtime else None
    gc_timer = GcTimer()
    t_built = time.perf_counter()
    result = {"cfg": cfg, "build_s": t_built - t0, "windows": []}
    try:
        emu.run(setup, 0.001)  # boot: the first (unpaced) tick compiles/loads the kernels
        result["first_tick_s"] = time.perf_counter() - t_built
        emu.run(setup, 0.099)
        for _ in range(100):  # the EKF converges first (truth: armable at once)
            if fc.prearm_ok()[0]:
                break
            emu.run(setup, 0.1)
        res, why = fc.cmd_arm(True)
        res2, why2 = fc.cmd_takeoff(math.nan)
        result["arm"] = [int(res), why, int(res2), why2]  # MAV_RESULT: 0 = accepted
        emu.run(setup, float(cfg["takeoff_s"]))
        if cfg["streams"]:
            apply_streams(emu, cfg["streams"])
        mission_started = False
        plant_timer = None
        task_timers: dict = {}
        if cfg["wait_go"]:
            print("READY", flush=True)
            sys.stdin.readline()
        profiler = None
        if cfg["profile"]:
            import cProfile  # noqa: PLC0415

            profiler = cProfile.Profile()
        for w in cfg["windows"]:
            if w.get("scenario") == "mission" and not mission_started:
                fc.mission.replace(square_mission(fc))
                result["mission_start"] = list(fc.cmd_mission_start(None))
                emu.run(setup, float(cfg["mission_settle_s"]))
                mission_started = True
            if w.get("streams"):
                apply_streams(emu, w["streams"])
            if w.get("plant_timer") and plant_timer is None:
                plant_timer = PlantTimer(sim.plant)
                task_timers = {t.spec.name: TaskTimer(t) for t in sim.scheduler.tasks}
            clock.restart()
            gc0 = gc_timer.snapshot()
            gc_timer.max_ns = 0
            m0 = machine_jiffies()
            wait0 = (waits.wall_ns, waits.cpu_ns, waits.n, waits.spin_cpu_ns, waits.spins) \
                if waits else None
            a = Snapshot(emu, plant_timer, task_timers)
            if profiler is not None:
                profiler.enable()
            emu.run(clock, float(w["sim_s"]))  # as the CLI: Emulator.run
            if profiler is not None:
                profiler.disable()
            b = Snapshot(emu, plant_timer, task_timers)
            m1 = machine_jiffies()
            d = window_delta(a, b, sim.base_rate_hz)
            d["name"] = w["name"]
            d["t_start"], d["t_end"] = a.mono, b.mono
            if m0 and m1 and m1[1] > m0[1]:
                d["machine_busy_cores"] = (m1[0] - m0[0]) / (m1[1] - m0[1]) * m1[2]
            if waits:
                d["wait_wall_us"] = (waits.wall_ns - wait0[0]) / 1e3
                d["wait_cpu_us"] = (waits.cpu_ns - wait0[1]) / 1e3
                d["waits"] = waits.n - wait0[2]
                d["spin_cpu_us"] = (waits.spin_cpu_ns - wait0[3]) / 1e3
                d["spins"] = waits.spins - wait0[4]
            d["gc"] = gc_timer.since(gc0)
            d["state"] = state_of(emu)
            result["windows"].append(d)
        if profiler is not None:
            profiler.dump_stats(cfg["profile"])
        result["report"] = sim.scheduler.report()
        result["link"] = vars(emu.link.stats)
    finally:
        emu.close()
        shutil.rmtree(data_dir, ignore_errors=True)
    return result


def main() -> int:
    """CFG is one run's configuration, or {"runs": [cfg, ...], ...shared keys}: several
    vehicles built and flown one after the other in this process (imports paid once)."""
    top = json.loads(sys.argv[1])
    runs = top.pop("runs", None) or [{}]
    t_start = time.perf_counter()
    import fc.emulator  # noqa: F401, PLC0415 - the import cost, measured once

    out = {"import_s": time.perf_counter() - t_start, "runs": []}
    for i, run in enumerate(runs):
        cfg = dict(DEFAULTS)
        cfg.update(top)
        cfg.update(run)
        cfg["wait_go"] = bool(cfg["wait_go"]) and i == 0
        try:
            out["runs"].append(run_one(cfg))
        except Exception as exc:  # noqa: BLE001 - reported, the next run still goes
            import traceback  # noqa: PLC0415

            out["runs"].append({"cfg": cfg, "error": f"{type(exc).__name__}: {exc}",
                                "traceback": traceback.format_exc()[-1500:]})
    print("BENCH_RESULT " + json.dumps(out, default=float), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
