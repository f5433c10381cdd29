"""The real-time session: ``python -m fc`` at speed-up 1, driven by a ground station.

One session is one vehicle process started exactly as a user starts it
(``python -m fc --out udp:127.0.0.1:PORT --data-dir TMP``), and a client on PORT that does
what a ground station does, in this order:

1. boot: process start -> first datagram -> first SYS_STATUS with the PREARM_CHECK health
   bit (MAVSDK's ``is_armable``), with the vehicle's ``time_boot_ms`` then;
2. arm (COMMAND_LONG 400) and NAV_TAKEOFF (22, NaN altitude = MIS_TAKEOFF_ALT), wait at
   altitude; **hover window**: the vehicle's CPU time (all threads, /proc schedstat) over
   the window's wall time;
3. upload a 40 m square looped by DO_JUMP, MISSION_START; **mission window**, the same;
   slipped ticks over both windows from the vehicle's NAMED_VALUE_FLOAT T_SLIPS report
   (sent every FC_TIMING_RPT = 1 s), T_LATE_P99 / T_LATE_MAX at the end (since boot);
4. DO_SET_MODE Hold, then the protocol figures, in flight: parameter list download,
   PARAM_REQUEST_READ round trips, COMMAND_LONG round trips, a 500-item mission upload,
   ATTITUDE_QUATERNION at requested rates;
5. SIGINT: the vehicle's exit timing table (whole session) is parsed.

Every step records its figure or the reason it has none; nothing raises out.
"""

from __future__ import annotations

import json
import math
import random
import re
import time

import bench_procs as procs
from bench_client import PREARM_BIT, Client, M

NVF = M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
AQ = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
HOME = (47.397742, 8.545594)  # PX4 SITL's default home (fc.vehicle.DEFAULT_HOME)


def _name(msg) -> str:
    n = msg.name
    if isinstance(n, bytes):
        n = n.decode("ascii", "replace")
    return n.split("\x00", 1)[0]


class Timing:
    """The vehicle's T_* NAMED_VALUE_FLOAT reports as they arrive."""

    def __init__(self, client: Client):
        self.reports: list[tuple[int, dict]] = []  # (time_boot_ms, {name: value})
        self._cur_ms = None
        self._cur: dict = {}
        client.watch.setdefault(NVF, []).append(self._on)

    def _on(self, _t, msg) -> None:
        name = _name(msg)
        if not name.startswith("T_"):
            return
        if msg.time_boot_ms != self._cur_ms:
            if self._cur:
                self.reports.append((self._cur_ms, self._cur))
            self._cur_ms, self._cur = msg.time_boot_ms, {}
        self._cur[name] = float(msg.value)

    @staticmethod
    def _complete(rep: dict) -> bool:
        return "T_SLIPS" in rep and "T_LATE_P99" in rep

    def latest(self) -> tuple[int, dict] | None:
        """The newest report that has the loop figures (one may be arriving right now)."""
        if self._complete(self._cur):
            return self._cur_ms, dict(self._cur)
        return next((r for r in reversed(self.reports) if self._complete(r[1])), None)

    def next_after(self, client: Client, ms: int, timeout_s: float = 3.0):
        """The first complete report stamped after ``ms`` (waits for it)."""
        deadline = time.perf_counter() + timeout_s
        while time.perf_counter() < deadline:
            for t_ms, rep in self.reports:
                if t_ms > ms and self._complete(rep):
                    return t_ms, rep
            client.poll(0.1)
            client.keepalive()
        return None


def command(client: Client, cmd: int, *params: float, timeout_s: float = 2.0):
    """COMMAND_LONG and its COMMAND_ACK: (result, rtt_s) or (None, None) on timeout."""
    t0 = time.perf_counter()
    client.command_long(cmd, *params)
    got = client.wait_for(M.MAVLINK_MSG_ID_COMMAND_ACK, lambda m: m.command == cmd, timeout_s)
    if got is None:
        return None, None
    return got[1].result, got[0] - t0


def _latlon(n_m: float, e_m: float) -> tuple[int, int]:
    lat = HOME[0] + math.degrees(n_m / 6378137.0)
    lon = HOME[1] + math.degrees(e_m / (6378137.0 * math.cos(math.radians(HOME[0]))))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def square_items(side_m: float = 40.0, alt_m: float = 5.0) -> list[tuple]:
    """(frame, command, p1, p2, p3, p4, x, y, z) rows: 4 waypoints + DO_JUMP 0 forever."""
    rows = []
    for n, e in ((side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)):
        x, y = _latlon(n, e)
        rows.append((M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                     0.0, 0.0, 0.0, math.nan, x, y, alt_m))
    rows.append((M.MAV_FRAME_MISSION, M.MAV_CMD_DO_JUMP, 0.0, -1.0, 0.0, 0.0, 0, 0, 0.0))
    return rows


def grid_items(n: int, alt_m: float = 10.0) -> list[tuple]:
    """``n`` waypoints on a 10 m grid near home."""
    rows = []
    for i in range(n):
        x, y = _latlon(10.0 * (i % 20), 10.0 * (i // 20))
        rows.append((M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                     0.0, 2.0, 0.0, math.nan, x, y, alt_m))
    return rows


def upload_mission(client: Client, rows: list[tuple], timeout_s: float = 20.0) -> dict:
    """The mission protocol as a GCS runs it: COUNT, answer each REQUEST(_INT), until ACK."""
    mav = client.mav
    ids = (M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_REQUEST,
           M.MAVLINK_MSG_ID_MISSION_ACK)
    client.poll(0.0)  # drop what is waiting
    t0 = time.perf_counter()
    client.send(mav.mission_count_encode(1, 1, len(rows), 0))
    deadline = t0 + timeout_s
    requests = 0
    while time.perf_counter() < deadline:
        for t, msg in client.poll(0.2, ids):
            mid = msg.get_msgId()
            if mid == M.MAVLINK_MSG_ID_MISSION_ACK:
                return {"items": len(rows), "s": t - t0, "result": int(msg.type),
                        "requests": requests}
            seq = int(msg.seq)
            if not 0 <= seq < len(rows):
                continue
            requests += 1
            frame, cmd, p1, p2, p3, p4, x, y, z = rows[seq]
            if mid == M.MAVLINK_MSG_ID_MISSION_REQUEST_INT:
                client.send(mav.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, p1, p2,
                                                        p3, p4, x, y, z, 0))
            else:
                client.send(mav.mission_item_encode(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3,
                                                    p4, x * 1e-7, y * 1e-7, z, 0))
        client.keepalive()
    return {"items": len(rows), "s": None, "result": None, "requests": requests,
            "error": f"no MISSION_ACK within {timeout_s} s ({requests} requests answered)"}


def param_list(client: Client, timeout_s: float = 10.0) -> dict:
    """PARAM_REQUEST_LIST -> every PARAM_VALUE; missing indices re-read by index."""
    mav = client.mav
    pv = M.MAVLINK_MSG_ID_PARAM_VALUE
    client.poll(0.0)
    names: dict[int, str] = {}
    count = None
    t0 = time.perf_counter()
    t_last = t0
    client.send(mav.param_request_list_encode(1, 1))
    deadline = t0 + timeout_s
    rereads = 0
    quiet_since = time.perf_counter()
    while time.perf_counter() < deadline:
        got = client.poll(0.05, (pv,))
        for t, msg in got:
            count = int(msg.param_count)
            idx = int(msg.param_index)
            if 0 <= idx < count and idx not in names:
                names[idx] = msg.param_id if isinstance(msg.param_id, str) else \
                    msg.param_id.decode()
                t_last = t
        if count is not None and len(names) >= count:
            break
        if got:
            quiet_since = time.perf_counter()
        elif count is not None and time.perf_counter() - quiet_since > 0.2:
            for idx in range(count):
                if idx not in names:
                    client.send(mav.param_request_read_encode(1, 1, b"", idx))
                    rereads += 1
            quiet_since = time.perf_counter()
        client.keepalive()
    if count is None or len(names) < count:
        return {"count": count, "received": len(names), "s": None, "rate": None,
                "rereads": rereads, "names": list(names.values()),
                "error": f"{len(names)}/{count} parameters within {timeout_s} s"}
    s = t_last - t0
    return {"count": count, "received": len(names), "s": s, "rate": count / s if s else None,
            "rereads": rereads, "names": [names[i] for i in range(count)]}


#: gap before each timed request [s], drawn uniformly: requests then arrive at random
#: phases of the vehicle's 1 ms tick, as a user's do. Sent back to back instead, the next
#: request can arrive while the vehicle's receive task is still draining the socket and be
#: answered in the same pass: that measures the client's turnaround, not the vehicle.
GAP_S = (0.001, 0.003)


def _gap(client: Client, rng: random.Random) -> None:
    client.pump(rng.uniform(*GAP_S))


def param_reads(client: Client, names: list[str], n: int, seed: int = 1) -> dict:
    mav = client.mav
    pv = M.MAVLINK_MSG_ID_PARAM_VALUE
    rng = random.Random(seed)
    out, lost = [], 0
    for i in range(n):
        name = names[i % len(names)]
        _gap(client, rng)
        t0 = time.perf_counter()
        client.send(mav.param_request_read_encode(1, 1, name.encode(), -1))

        def match(m, name=name):
            pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            return pid.split("\x00", 1)[0] == name

        got = client.wait_for(pv, match, 1.0)
        if got is None:
            lost += 1
        else:
            out.append((got[0] - t0) * 1e3)
    return {"ms": out, "lost": lost}


def command_rtts(client: Client, n: int, seed: int = 2) -> dict:
    """DO_CHANGE_SPEED(type 1, speed -1 = no change, p3 varied): ACCEPTED, no side effect,
    never a retry (the parameters differ each time)."""
    rng = random.Random(seed)
    out, lost, results = [], 0, set()
    for i in range(n):
        _gap(client, rng)
        result, rtt = command(client, M.MAV_CMD_DO_CHANGE_SPEED, 1.0, -1.0, float(i + 1),
                              timeout_s=1.0)
        if rtt is None:
            lost += 1
            client.pump(0.1)
        else:
            out.append(rtt * 1e3)
            results.add(int(result))
        client.keepalive()
    return {"ms": out, "lost": lost, "results": sorted(results)}


def aq_rates(client: Client, rates_hz: list[float], seconds: float) -> dict:
    out = {}
    for hz in rates_hz:
        interval = int(round(1e6 / hz))
        client.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(AQ), float(interval))
        res = set_to = None
        deadline = time.perf_counter() + 2.0
        while time.perf_counter() < deadline and (res is None or set_to is None):
            for t, m in client.poll(0.1, (M.MAVLINK_MSG_ID_COMMAND_ACK,
                                          M.MAVLINK_MSG_ID_MESSAGE_INTERVAL)):
                if m.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_ACK and \
                        m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
                    res = m.result
                elif m.get_msgId() == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL and \
                        m.message_id == AQ:
                    set_to = (t, m)
        client.pump(0.3)
        got = [(t, m) for t, m in client.pump(seconds, (AQ,)) if m.get_msgId() == AQ]
        entry = {"requested_hz": hz, "ack": res,
                 "interval_set_us": set_to[1].interval_us if set_to else None, "n": len(got)}
        if len(got) >= 3:
            ms = [m.time_boot_ms for _, m in got]
            span_ms = ms[-1] - ms[0]
            entry["sim_hz"] = (len(got) - 1) / (span_ms / 1e3) if span_ms > 0 else None
            entry["arrival_hz"] = (len(got) - 1) / (got[-1][0] - got[0][0])
            expect = set_to[1].interval_us / 1e3 if set_to and set_to[1].interval_us > 0 \
                else 1e3 / hz
            entry["gaps_over_1.5x"] = sum(1 for a, b in zip(ms, ms[1:], strict=False)
                                          if b - a > 1.5 * expect + 1)
        out[str(int(hz))] = entry
    command(client, M.MAV_CMD_SET_MESSAGE_INTERVAL, float(AQ), 0.0)  # back to the default
    return out


_LOOP_RE = re.compile(r"loop: (\d+) ticks at (\d+) Hz, load ([\d.]+) %, slipped (\d+), "
                      r"overruns (\d+), lateness p99 (\d+) us max (\d+) us")


def parse_exit_report(text: str) -> dict | None:
    m = _LOOP_RE.search(text)
    if not m:
        return None
    ticks, rate, load, slipped, overruns, p99, mx = m.groups()
    rep = {"ticks": int(ticks), "base_rate_hz": int(rate), "load_pct": float(load),
           "slipped": int(slipped), "overruns": int(overruns), "late_p99_us": float(p99),
           "late_max_us": float(mx), "tasks": {}}
    for line in text[m.end():].splitlines():
        parts = line.split()
        if len(parts) == 9 and parts[1].replace(".", "").isdigit():
            try:
                name, hz, runs, mean, p50, p99_, mx_, budget, over = parts
                rep["tasks"][name] = {"rate_hz": float(hz), "runs": int(runs),
                                      "mean_us": float(mean), "p50_us": float(p50),
                                      "p99_us": float(p99_), "max_us": float(mx_),
                                      "overruns": int(over)}
            except ValueError:
                continue
    return rep


def _cpu_window(client: Client, pid: int, seconds: float, timing: Timing) -> dict:
    before = timing.latest()
    m0 = procs.machine_jiffies()
    c0, w0 = procs.cpu_seconds(pid), time.perf_counter()
    p0 = time.process_time()
    client.pump(seconds)
    c1, w1 = procs.cpu_seconds(pid), time.perf_counter()
    p1 = time.process_time()
    m1 = procs.machine_jiffies()
    out = {"wall_s": w1 - w0, "client_cpu_s": p1 - p0}
    if m0 and m1 and m1[1] > m0[1]:
        out["machine_busy_cores"] = (m1[0] - m0[0]) / (m1[1] - m0[1]) * m1[2]
    if c0 is None or c1 is None:
        out["error"] = "cannot read the vehicle's CPU time from /proc"
    else:
        out["cpu_s"] = c1 - c0
        out["cpu_pct"] = 100.0 * (c1 - c0) / (w1 - w0)
    end_ms = timing.latest()[0] if timing.latest() else None
    after = timing.next_after(client, end_ms) if end_ms is not None else None
    if before and after:
        out["slips"] = after[1]["T_SLIPS"] - before[1]["T_SLIPS"]
        out["slip_span_s"] = (after[0] - before[0]) / 1e3
        out["timing_end"] = after[1]
        # the reports' percentiles are of the second before each (since a0edf41)
        out["reports"] = [(ms, rep) for ms, rep in timing.reports
                          if before[0] < ms <= after[0] and timing._complete(rep)]
    else:
        out["slips_error"] = "no T_SLIPS reports around the window (NAMED_VALUE_FLOAT)"
    return out


def _probe_result(probe) -> dict:
    """Stop bench_probe.py; its count of slipped ticks (or why there is none)."""
    out, err = procs.stop(probe)
    try:
        return json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"error": f"no result from bench_probe.py: {err.strip()[-200:]}"}


def _start(client: Client, *extra: str) -> tuple:
    data_dir = procs.scratch_dir()
    t0 = time.perf_counter()
    proc = procs.spawn(["-m", "fc", "--out", f"udp:127.0.0.1:{client.port}",
                        "--data-dir", str(data_dir), "--speedup", "1", *extra])
    return proc, t0


def _boot(client: Client, proc, t0: float) -> dict:
    """Wait for the first SYS_STATUS with the PREARM_CHECK health bit; the boot figures."""
    first = None
    deadline = t0 + 30.0
    while time.perf_counter() < deadline and proc.poll() is None:
        got = client.poll(0.2, (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_HEARTBEAT))
        if first is None and client.n_datagrams:
            first = time.perf_counter() - t0
            client.heartbeat()
        armable = [(t, m) for t, m in got if m.get_msgId() == M.MAVLINK_MSG_ID_SYS_STATUS
                   and m.onboard_control_sensors_health & PREARM_BIT]
        if armable:
            boot = {"first_datagram_s": first, "armable_s": armable[0][0] - t0,
                    "armable_time_boot_ms": None}
            # SYS_STATUS has no timestamp: the vehicle clock from the next ATTITUDE
            att = client.wait_for(M.MAVLINK_MSG_ID_ATTITUDE, None, 1.0)
            if att:
                boot["armable_time_boot_ms"] = att[1].time_boot_ms - \
                    (att[0] - armable[0][0]) * 1e3
            return boot
    why = "exited" if proc.poll() is not None else "no armable SYS_STATUS in 30 s"
    raise RuntimeError(f"boot: vehicle {why}")


def _stop(proc, r: dict, key: str) -> None:
    out, err = procs.stop(proc)
    r[key] = parse_exit_report(out)
    if r[key] is None:
        part = "flight" if key == "exit_report" else "protocol"
        last = (err.strip().splitlines() or [""])[-1]
        r["errors"].append(f"{part}: no exit timing table from the vehicle (rc "
                           f"{proc.returncode}) {last[-200:]}".rstrip())
        r.setdefault("stderr_tail", {})[key] = err.strip()[-1500:]
    elif err.strip():
        r.setdefault("stderr_tail", {})[key] = err.strip()[-500:]


def realtime_session(window_s: float, n_rtt: int, n_reads: int, aq_seconds: float,
                     aq_rates_hz=(1000.0, 500.0, 400.0), mission_items: int = 500,
                     log=print) -> dict:
    """Two vehicle processes: the flight (default controller; boot, hover, mission; its
    exit table is the loop timing of that flight alone) and the protocol figures (on the
    ground, ``--controller lqr``, so its boot is the other controller's)."""
    r: dict = {"errors": [], "phase_s": {}}
    t_phase = [time.perf_counter()]

    def phase(name: str) -> None:
        now = time.perf_counter()
        r["phase_s"][name] = now - t_phase[0]
        t_phase[0] = now

    # -- the flight ------------------------------------------------------------------------
    client = Client()
    timing = Timing(client)
    proc, t0 = _start(client)
    probe = None
    try:
        r["boot"] = _boot(client, proc, t0)
        log(f"    boot to armable {r['boot']['armable_s']:.2f} s")
        phase("boot")
        res, _ = command(client, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        res2, _ = command(client, M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7))
        r["arm_takeoff"] = [res, res2]
        if res != 0 or res2 != 0:
            r["errors"].append(f"flight: arm/takeoff refused: ACK results {res}, {res2}")
        got = client.wait_for(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                              lambda m: m.relative_alt > 2300, 20.0)
        if got is None:
            r["errors"].append("flight: take-off not at 2.3 m within 20 s")
        client.pump(0.5)
        phase("takeoff")
        # the machine's own stalls over the same windows: the pacing without the work
        probe = procs.spawn([str(procs.REPO / "benchmarks" / "bench_probe.py"),
                             str(2 * window_s + 60)])
        r["hover"] = _cpu_window(client, proc.pid, window_s, timing)
        log(f"    hover: {r['hover'].get('cpu_pct', float('nan')):.2f} % of a core")
        up = upload_mission(client, square_items())
        res, _ = command(client, M.MAV_CMD_MISSION_START, 0.0, 0.0)
        r["mission_start"] = {"upload": up, "ack": res}
        if up.get("result") != 0 or res != 0:
            r["errors"].append(f"flight: mission upload {up}, MISSION_START ACK {res}")
        client.pump(1.5)
        r["mission"] = _cpu_window(client, proc.pid, window_s, timing)
        log(f"    mission: {r['mission'].get('cpu_pct', float('nan')):.2f} % of a core")
        r["probe"] = _probe_result(probe)
        r["flight_link"] = {"datagrams": client.n_datagrams, "bytes": client.n_bytes}
    except Exception as exc:  # noqa: BLE001 - a figure missing, not a crash
        r["errors"].append(f"flight: {type(exc).__name__}: {exc}")
    finally:
        if probe is not None and "probe" not in r:
            procs.stop(probe)
        _stop(proc, r, "exit_report")
        client.close()
        phase("flight")

    # -- the protocol figures, on the ground (this vehicle boots the other controller) ------
    client = Client()
    proc, t0 = _start(client, "--controller", "lqr")
    try:
        r["boot_protocol"] = _boot(client, proc, t0)
        client.pump(0.2)
        r["param_list"] = param_list(client)
        names = r["param_list"].get("names") or ["MIS_TAKEOFF_ALT", "MPC_XY_CRUISE"]
        r["param_read"] = param_reads(client, names, n_reads)
        r["rtt"] = command_rtts(client, n_rtt)
        r["mission_upload"] = upload_mission(client, grid_items(mission_items))
        r["aq"] = aq_rates(client, list(aq_rates_hz), aq_seconds)
        r["protocol_link"] = {"datagrams": client.n_datagrams, "bytes": client.n_bytes}
    except Exception as exc:  # noqa: BLE001
        r["errors"].append(f"protocol: {type(exc).__name__}: {exc}")
    finally:
        _stop(proc, r, "exit_report_protocol")
        client.close()
        phase("protocol")
    return r
