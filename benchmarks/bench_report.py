"""Statistics, the figure table (targets and ArduPilot's numbers) and text formatting."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


def percentile(xs, q: float) -> float | None:
    """Linear-interpolated percentile (numpy's default), ``q`` in [0, 100]."""
    xs = sorted(x for x in xs if x is not None and math.isfinite(x))
    if not xs:
        return None
    k = (len(xs) - 1) * q / 100.0
    lo = math.floor(k)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def median(xs) -> float | None:
    return percentile(xs, 50.0)


def spread(xs) -> dict:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    if not xs:
        return {"n": 0, "median": None, "min": None, "max": None}
    return {"n": len(xs), "median": median(xs), "min": min(xs), "max": max(xs)}


@dataclass
class Figure:
    key: str
    label: str
    unit: str
    op: str  # ">=" or "<="
    target: float
    ardupilot: str
    fmt: str = "{:.1f}"
    samples: list = field(default_factory=list)
    reason: str | None = None  # why there is no figure
    note: str = ""

    def stats(self) -> dict:
        return spread(self.samples)

    def met(self, value: float) -> bool:
        return value >= self.target if self.op == ">=" else value <= self.target

    def status(self) -> str:
        s = self.stats()
        if s["median"] is None:
            return "n/a"
        n_ok = sum(self.met(x) for x in self.samples if x is not None and math.isfinite(x))
        verdict = "met" if self.met(s["median"]) else "NOT met"
        return f"{verdict} ({n_ok}/{s['n']})"

    def value_text(self) -> str:
        s = self.stats()
        if s["median"] is None:
            return f"n/a ({self.reason or 'not measured'})"
        f = self.fmt
        text = f.format(s["median"]) + " " + self.unit
        if s["n"] > 1:
            text += f" [{f.format(s['min'])}–{f.format(s['max'])}]"
        return text

    def target_text(self) -> str:
        return f"{'≥' if self.op == '>=' else '≤'} {self.target:g} {self.unit}".rstrip()

    def to_json(self) -> dict:
        return {"key": self.key, "label": self.label, "unit": self.unit, "target": self.target,
                "op": self.op, "ardupilot_sitl": self.ardupilot, "samples": self.samples,
                **self.stats(), "status": self.status(), "reason": self.reason,
                "note": self.note}


def figure_table() -> dict[str, Figure]:
    """The figure table: every figure, its target and ArduPilot SITL's number here
    (ArduCopter SITL 4.7.0-dev, measured by hand on 2026-12-17: docs/BENCHMARKS.md)."""
    rows = [
        Figure("lockstep_quat_hover", "lockstep speed, quat, hovering", "×", ">=", 100,
               "69–80× (96× landed)", "{:.1f}"),
        Figure("lockstep_quat_mission", "lockstep speed, quat, mission", "×", ">=", 100,
               "69–80× (96× landed)", "{:.1f}"),
        Figure("lockstep_lqr_hover", "lockstep speed, lqr, hovering", "×", ">=", 100,
               "69–80× (96× landed)", "{:.1f}"),
        Figure("lockstep_lqr_mission", "lockstep speed, lqr, mission", "×", ">=", 100,
               "69–80× (96× landed)", "{:.1f}"),
        Figure("ekf_lockstep_quat_hover", "lockstep speed, quat, hovering, sensors+EKF", "×",
               ">=", 100, "69–80× (96× landed)", "{:.1f}"),
        Figure("ekf_lockstep_quat_mission", "lockstep speed, quat, mission, sensors+EKF", "×",
               ">=", 100, "69–80× (96× landed)", "{:.1f}"),
        Figure("ekf_lockstep_lqr_hover", "lockstep speed, lqr, hovering, sensors+EKF", "×",
               ">=", 100, "69–80× (96× landed)", "{:.1f}"),
        Figure("ekf_lockstep_lqr_mission", "lockstep speed, lqr, mission, sensors+EKF", "×",
               ">=", 100, "69–80× (96× landed)", "{:.1f}"),
        # issue 15: a headless flight (fc.lab.fly_trajectory, ideal estimator) per
        # CPU-second of the process, benchmarks/bench_lab.py (the lab section)
        Figure("headless_quat_hover", "headless flight, quat, hovering, per CPU-s", "×",
               ">=", 300, "—", "{:.0f}"),
        Figure("headless_quat_circle", "headless flight, quat, circle, per CPU-s", "×",
               ">=", 300, "—", "{:.0f}"),
        Figure("headless_lqr_hover", "headless flight, lqr, hovering, per CPU-s", "×",
               ">=", 300, "—", "{:.0f}"),
        Figure("headless_lqr_circle", "headless flight, lqr, circle, per CPU-s", "×",
               ">=", 300, "—", "{:.0f}"),
        Figure("headless_quat_mission", "headless flight, quat, 20 m mission, per CPU-s",
               "×", ">=", 300, "—", "{:.0f}"),
        Figure("headless_lqr_mission", "headless flight, lqr, 20 m mission, per CPU-s", "×",
               ">=", 300, "—", "{:.0f}"),
        Figure("ekf_cpu_rt_hover", "CPU at real time, hovering, sensors+EKF (in-process)",
               "% core", "<=", 5.0, "8.3 % (7.1 streams off)", "{:.2f}"),
        Figure("cpu_rt_hover", "CPU at real time, hovering", "% core", "<=", 4.0,
               "8.3 % (7.1 streams off)", "{:.2f}"),
        Figure("cpu_rt_mission", "CPU at real time, mission", "% core", "<=", 4.0,
               "8.3 % (hovering)", "{:.2f}"),
        Figure("rt_slips_60s", "real-time loop: slipped ticks / 60 s", "", "<=", 0,
               "5 overruns / 10 s", "{:.0f}"),
        Figure("rt_late_p99", "real-time loop: p99 tick lateness", "µs", "<=", 200,
               "max loop 3.3 ms", "{:.0f}"),
        Figure("cmd_rtt_p50", "COMMAND_LONG→ACK round trip p50", "ms", "<=", 1.0,
               "3.66 ms", "{:.2f}"),
        Figure("cmd_rtt_p99", "COMMAND_LONG→ACK round trip p99", "ms", "<=", 2.0,
               "14.8 ms (4.96 streams off)", "{:.2f}"),
        Figure("param_read_p50", "PARAM_REQUEST_READ→PARAM_VALUE p50", "ms", "<=", 2.0,
               "99 ms", "{:.2f}"),
        Figure("mission_upload_500", "mission upload, 500 items", "s", "<=", 0.5,
               "2.53 s", "{:.3f}"),
        Figure("param_list_rate", "full parameter list download", "params/s", ">=", 2000,
               "1354 in 0.83 s = 1631/s", "{:.0f}"),
        Figure("boot_to_armable", "boot to armable (wall), quat (default)", "s", "<=", 1.0,
               "23.6 s", "{:.2f}"),
        Figure("boot_to_armable_lqr", "boot to armable (wall), --controller lqr", "s", "<=",
               1.0, "23.6 s", "{:.2f}"),
        Figure("aq_max_rate", "ATTITUDE_QUATERNION highest rate", "Hz", ">=", 400,
               "333 Hz", "{:.0f}"),
        Figure("plant_step", "one plant RK4 step", "µs", "<=", 40, "—", "{:.2f}"),
        Figure("quat_update", "one controller update, quat", "µs", "<=", 40, "—", "{:.2f}"),
        Figure("lqr_update", "one controller update, lqr", "µs", "<=", 40, "—", "{:.2f}"),
    ]
    return {f.key: f for f in rows}


def table(headers: list[str], rows: list[list[str]], align: str | None = None) -> str:
    """A plain fixed-width table; ``align`` is a string of 'l'/'r' per column."""
    align = align or "l" + "r" * (len(headers) - 1)
    widths = [max(len(str(r[i])) for r in [headers, *rows]) for i in range(len(headers))]

    def line(cells):
        out = []
        for i, c in enumerate(cells):
            c = str(c)
            out.append(c.ljust(widths[i]) if align[i] == "l" else c.rjust(widths[i]))
        return "  ".join(out).rstrip()

    sep = "  ".join("-" * w for w in widths)
    return "\n".join([line(headers), sep, *(line(r) for r in rows)])


def fmt(x, f: str = "{:.1f}", na: str = "n/a") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return na
    return f.format(x)


def fmt_spread(xs, f: str = "{:.1f}") -> str:
    s = spread(xs)
    if s["median"] is None:
        return "n/a"
    if s["n"] == 1:
        return f.format(s["median"])
    return f"{f.format(s['median'])} [{f.format(s['min'])}–{f.format(s['max'])}]"
