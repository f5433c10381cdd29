"""``timing``: the loop-timing test, measured from the ground.

Over a window it measures

* **stream jitter**: one stream (default ATTITUDE, at ``--rate`` Hz through
  SET_MESSAGE_INTERVAL, restored afterwards) — the gap between consecutive messages
  against the requested interval, both in the vehicle's clock (``time_boot_ms``: did the
  scheduler send it on time?) and in arrival time (did it reach the ground on time? the
  expected gap is the interval divided by the vehicle's measured clock speed, so a
  ``--speedup 4`` emulator is judged against interval/4); plus the phase jitter of arrival
  against a linear fit of arrival time on vehicle time, messages lost and the rate;
* **the vehicle's own task timing**: SYS_STATUS.load and the NAMED_VALUE_FLOAT report
  (``T_LOAD``, ``T_SLIPS``, ``T_OVERRUNS``, ``T_TICK_P99``, ``T_TICK_MAX``,
  ``T_LATE_P99``, ``T_LATE_MAX``, ``T_ATT_P99``, ``T_POS_P99`` [µs]; counters are also
  reported as their increase during the window);
* **command round trip**: COMMAND_LONG (GET_MESSAGE_INTERVAL) -> COMMAND_ACK.

The stream's interval is the vehicle's answer to GET_MESSAGE_INTERVAL (PX4 sends it after the
ACK, ArduPilot before it: both are taken); a vehicle whose answer does not come gets the
interval measured: the median gap in its own clock (``interval_source: measured`` in the JSON).

It prints a table, writes JSON (``--json FILE``, ``-`` = stdout) and exits 1 when a given
threshold is not met, e.g. ``--max-slips 0 --p99-jitter-us 500``.

In pytest (see docs/GCS_TOOLS.md)::

    from gcs_tools.link import Vehicle
    from gcs_tools.timing import Thresholds, measure

    def test_loop_timing(vehicle_url):
        with Vehicle.connect(vehicle_url, timeout_s=10) as v:
            report = measure(v, stream="ATTITUDE", rate_hz=50, duration_s=5)
        assert report.failures(Thresholds(max_slips=0, p99_jitter_us=500)) == []
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from gcs_tools.errors import CheckFailed, Exit, FileFormatError, Timeout
from gcs_tools.link import Vehicle, mavlink, param_name

#: the vehicle's timing report: NAMED_VALUE_FLOAT names without the prefix
TIMING_PREFIXES = ("T_", "TIMING_")
COUNTERS = ("SLIPS", "OVERRUNS")


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100); NaN for no values."""
    if not values:
        return math.nan
    s = sorted(values)
    k = min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))
    return s[k]


def stats(values: list[float]) -> dict:
    if not values:
        return {"n": 0, "mean": math.nan, "p50": math.nan, "p99": math.nan, "max": math.nan}
    return {"n": len(values), "mean": sum(values) / len(values), "p50": percentile(values, 50),
            "p99": percentile(values, 99), "max": max(values)}


def linear_fit(x: list[float], y: list[float]) -> tuple[float, float]:
    """Least squares y = a + b x; returns (a, b)."""
    n = len(x)
    mx, my = sum(x) / n, sum(y) / n
    sxx = sum((xi - mx) ** 2 for xi in x)
    sxy = sum((xi - mx) * (yi - my) for xi, yi in zip(x, y, strict=True))
    b = sxy / sxx if sxx > 0 else 0.0
    return my - b * mx, b


@dataclass
class Thresholds:
    """Limits for :meth:`TimingReport.failures`; None = not checked. Units in the names."""

    max_slips: float | None = None  # slipped ticks during the window
    max_overruns: float | None = None  # task overruns during the window
    p99_jitter_us: float | None = None  # arrival-time gap jitter, p99
    p99_boot_jitter_us: float | None = None  # vehicle-clock gap jitter, p99
    max_load_pct: float | None = None  # SYS_STATUS.load, max over the window
    max_late_p99_us: float | None = None  # the vehicle's T_LATE_P99 at the end
    max_rtt_ms: float | None = None  # command round trip, p99
    min_rate_ratio: float | None = None  # messages received / expected (vehicle clock)


@dataclass
class TimingReport:
    stream: str
    interval_us: float
    window_wall_s: float
    window_vehicle_s: float
    vehicle_speed: float  # vehicle seconds per wall second (the emulator's speed-up)
    received: int
    expected: float
    lost: int  # gaps of more than 1.5 intervals, counted in missing messages
    rate_hz_vehicle: float
    boot_jitter_us: dict
    arrival_jitter_us: dict
    phase_jitter_us: dict
    rtt_ms: dict
    load_pct: dict
    vehicle: dict = field(default_factory=dict)  # last T_* values
    vehicle_window: dict = field(default_factory=dict)  # counter increases in the window
    #: where interval_us came from: the vehicle's MESSAGE_INTERVAL, or "measured" (the
    #: median gap in the vehicle's clock, when no MESSAGE_INTERVAL answer came)
    interval_source: str = "MESSAGE_INTERVAL"
    arrival_gaps_us: list[float] = field(default_factory=list, repr=False)

    def to_dict(self, with_gaps: bool = False) -> dict:
        d = asdict(self)
        if not with_gaps:
            d.pop("arrival_gaps_us")
        return d

    def measured(self) -> dict[str, float]:
        """The figures the thresholds compare against."""
        return {
            "max_slips": self.vehicle_window.get("SLIPS", math.nan),
            "max_overruns": self.vehicle_window.get("OVERRUNS", math.nan),
            "p99_jitter_us": self.arrival_jitter_us["p99"],
            "p99_boot_jitter_us": self.boot_jitter_us["p99"],
            "max_load_pct": self.load_pct["max"],
            "max_late_p99_us": self.vehicle.get("LATE_P99", math.nan),
            "max_rtt_ms": self.rtt_ms["p99"],
            "min_rate_ratio": self.received / self.expected if self.expected else math.nan,
        }

    def failures(self, limits: Thresholds) -> list[str]:
        """One line per threshold not met (a NaN measurement fails: it was not measured)."""
        out = []
        got = self.measured()
        for name, limit in asdict(limits).items():
            if limit is None:
                continue
            value = got[name]
            ok = value >= limit if name.startswith("min_") else value <= limit
            if not ok or math.isnan(value):
                op = ">=" if name.startswith("min_") else "<="
                out.append(f"{name}: measured {value:.6g}, required {op} {limit:g}")
        return out


def json_safe(obj):
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(val) for k, val in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(val) for val in obj]
    return obj


def _timing_key(name: str) -> str | None:
    for prefix in TIMING_PREFIXES:
        if name.startswith(prefix):
            return name[len(prefix):]
    return None


def measure(v: Vehicle, stream: str = "ATTITUDE", rate_hz: float | None = None,
            duration_s: float = 10.0, rtt_count: int = 20, settle_s: float = 0.5) -> TimingReport:
    """Measure stream jitter, the vehicle's timing report and command RTT (module doc).

    ``rate_hz`` None keeps the stream's current interval (asked with GET_MESSAGE_INTERVAL);
    otherwise it is set for the test and restored to the vehicle's default afterwards.
    """
    stream = stream.upper()
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{stream}", None)
    if msg_id is None:
        raise FileFormatError(f"unknown MAVLink message {stream!r}", "<command line>")
    if rate_hz is not None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise FileFormatError(f"rate {rate_hz} must be positive", "<command line>")
        v.set_message_interval(msg_id, 1e6 / rate_hz)
    try:
        try:
            interval_us = float(v.get_message_interval(msg_id))
        except Timeout:
            interval_us = None  # no MESSAGE_INTERVAL either side of the ACK: measured below
        if interval_us is not None and interval_us <= 0:
            raise CheckFailed(f"{stream} is not streamed (interval {interval_us:g}); give --rate")
        v.pump(settle_s)
        arrivals, boots, loads = [], [], []
        first_t: dict[str, float] = {}
        last_t: dict[str, float] = {}
        end = time.monotonic() + duration_s
        while (left := end - time.monotonic()) > 0:
            msg = v.recv(None, left)
            if msg is None:
                break
            t_ns = time.monotonic_ns()
            kind = msg.get_type()
            if kind == stream:
                boot = getattr(msg, "time_boot_ms", None)
                if boot is None:
                    usec = getattr(msg, "time_usec", None)
                    boot = None if usec is None else usec / 1000.0
                if boot is not None:
                    arrivals.append(t_ns / 1e3)  # µs
                    boots.append(float(boot) * 1000.0)  # µs
            elif kind == "SYS_STATUS":
                loads.append(msg.load / 10.0)
            elif kind == "NAMED_VALUE_FLOAT":
                key = _timing_key(param_name(msg.name))
                if key is not None:
                    first_t.setdefault(key, float(msg.value))
                    last_t[key] = float(msg.value)
        v.check_link()
        if len(arrivals) < 3:
            raise Timeout(f"only {len(arrivals)} {stream} messages in {duration_s:g} s")
        rtts = []
        for i in range(rtt_count):
            t0 = time.perf_counter_ns()
            v.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, param1=msg_id, param7=float(i),
                      retries=0, timeout_s=1.0, name="RTT probe")
            rtts.append((time.perf_counter_ns() - t0) / 1e6)
    finally:
        if rate_hz is not None:
            try:
                v.set_message_interval(msg_id, 0)
            except Exception:  # noqa: BLE001 - best effort; the test result stands
                pass
    gaps_boot = [b - a for a, b in zip(boots[:-1], boots[1:], strict=True)]
    source = "MESSAGE_INTERVAL"
    if interval_us is None:
        # the vehicle did not say: its interval is the median gap in its own clock (robust
        # to the few late or lost messages the jitter figures are about)
        interval_us, source = percentile(gaps_boot, 50), "measured"
        if not interval_us > 0:
            raise CheckFailed(f"{stream}: no interval measurable from {len(boots)} messages")
    gaps_arr = [b - a for a, b in zip(arrivals[:-1], arrivals[1:], strict=True)]
    window_vehicle_us = boots[-1] - boots[0]
    window_wall_us = arrivals[-1] - arrivals[0]
    a0, speed = linear_fit([b - boots[0] for b in boots], [a - arrivals[0] for a in arrivals])
    speed = 1.0 / speed if speed > 0 else math.nan  # vehicle us per wall us
    residual = [abs((a - arrivals[0]) - (a0 + (b - boots[0]) / speed))
                for a, b in zip(arrivals, boots, strict=True)]
    expected_wall_gap = interval_us / speed
    lost = sum(max(0, round(g / interval_us) - 1) for g in gaps_boot if g > 1.5 * interval_us)
    expected = window_vehicle_us / interval_us + 1
    vehicle_window = {k: last_t[k] - first_t[k] for k in COUNTERS if k in last_t}
    return TimingReport(
        stream=stream, interval_us=interval_us, window_wall_s=window_wall_us / 1e6,
        window_vehicle_s=window_vehicle_us / 1e6, vehicle_speed=speed,
        received=len(arrivals), expected=expected, lost=int(lost),
        rate_hz_vehicle=(len(arrivals) - 1) / (window_vehicle_us / 1e6)
        if window_vehicle_us > 0 else math.nan,
        boot_jitter_us=stats([abs(g - interval_us) for g in gaps_boot]),
        arrival_jitter_us=stats([abs(g - expected_wall_gap) for g in gaps_arr]),
        phase_jitter_us=stats(residual),
        rtt_ms=stats(rtts), load_pct=stats(loads), vehicle=dict(sorted(last_t.items())),
        vehicle_window=vehicle_window, arrival_gaps_us=gaps_arr, interval_source=source)


def format_report(r: TimingReport, limits: Thresholds | None = None) -> list[str]:
    failures = {line.split(":", 1)[0] for line in (r.failures(limits) if limits else [])}
    checked = {k for k, val in asdict(limits).items() if val is not None} if limits else set()

    def verdict(key: str) -> str:
        if key not in checked:
            return ""
        limit = getattr(limits, key)
        op = ">=" if key.startswith("min_") else "<="
        return f"  {'FAIL' if key in failures else 'pass'} ({op} {limit:g})"

    def row(label, d, unit, key=None):
        return (f"{label:<28}{d['p50']:>11.1f}{d['p99']:>11.1f}{d['max']:>11.1f}  {unit}"
                + (verdict(key) if key else ""))

    lines = [
        f"stream {r.stream}: interval {r.interval_us:.0f} us ({1e6 / r.interval_us:.1f} Hz"
        + (", measured" if r.interval_source == "measured" else "") + "), "
        f"{r.received} received of {r.expected:.0f} expected, {r.lost} lost"
        + verdict("min_rate_ratio"),
        f"window {r.window_vehicle_s:.2f} s vehicle time = {r.window_wall_s:.2f} s wall "
        f"(vehicle clock x{r.vehicle_speed:.3f}); rate {r.rate_hz_vehicle:.2f} Hz vehicle time",
        f"{'':<28}{'p50':>11}{'p99':>11}{'max':>11}",
        row("gap jitter, vehicle clock", r.boot_jitter_us, "us", "p99_boot_jitter_us"),
        row("gap jitter, arrival", r.arrival_jitter_us, "us", "p99_jitter_us"),
        row("phase jitter, arrival", r.phase_jitter_us, "us"),
        row("command RTT", r.rtt_ms, "ms", "max_rtt_ms"),
        row("load (SYS_STATUS)", r.load_pct, "%", "max_load_pct"),
        "vehicle report (NAMED_VALUE_FLOAT T_*), last values:",
    ]
    for key, value in r.vehicle.items():
        extra = ""
        if key in r.vehicle_window:
            extra = f"  (+{r.vehicle_window[key]:g} in the window)"
            extra += verdict("max_slips" if key == "SLIPS" else "max_overruns")
        elif key == "LATE_P99":
            extra = verdict("max_late_p99_us")
        lines.append(f"  {key:<14}{value:>14.1f}{extra}")
    if not r.vehicle:
        lines.append("  (none received)")
    return lines


def add_parser(sub, common) -> None:
    import argparse

    p = sub.add_parser("timing", parents=[common], help="the loop-timing test",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--stream", default="ATTITUDE", help="message to time (default %(default)s)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="request this rate for the test (default: keep the current one)")
    p.add_argument("--duration", type=float, default=10.0, metavar="S",
                   help="measurement window [s wall] (default %(default)g)")
    p.add_argument("--rtt-count", type=int, default=20, metavar="N",
                   help="command round trips to time (default %(default)s)")
    p.add_argument("--json", default=None, metavar="FILE", help="write JSON (- = stdout)")
    g = p.add_argument_group("thresholds (exit 1 when not met)")
    for name, helptext in (
            ("max-slips", "slipped ticks during the window"),
            ("max-overruns", "task overruns during the window"),
            ("p99-jitter-us", "p99 gap jitter in arrival time [us]"),
            ("p99-boot-jitter-us", "p99 gap jitter in the vehicle clock [us]"),
            ("max-load-pct", "max SYS_STATUS load [%%]"),
            ("max-late-p99-us", "the vehicle's tick lateness p99 [us]"),
            ("max-rtt-ms", "p99 command round trip [ms]"),
            ("min-rate-ratio", "messages received / expected")):
        g.add_argument(f"--{name}", type=float, default=None, help=helptext)
    p.set_defaults(func=run)


def run(args) -> int:
    if args.duration <= 0 or args.rtt_count < 1:
        raise FileFormatError("--duration must be > 0 and --rtt-count >= 1", "<command line>")
    limits = Thresholds(args.max_slips, args.max_overruns, args.p99_jitter_us,
                        args.p99_boot_jitter_us, args.max_load_pct, args.max_late_p99_us,
                        args.max_rtt_ms, args.min_rate_ratio)
    with Vehicle.connect(args.url, timeout_s=args.timeout, sysid=args.sysid) as v:
        report = measure(v, args.stream, args.rate, args.duration, args.rtt_count)
    failures = report.failures(limits)
    doc = json_safe(report.to_dict())
    doc["thresholds"] = {k: val for k, val in asdict(limits).items() if val is not None}
    doc["failures"] = failures
    doc["ok"] = not failures
    if args.json == "-":
        print(json.dumps(doc, indent=1))
    else:
        print("\n".join(format_report(report, limits)))
        if args.json:
            Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    if failures:
        for line in failures:
            print(f"FAIL {line}", file=sys.stderr)
        raise CheckFailed(f"{len(failures)} timing threshold(s) not met")
    return Exit.OK
