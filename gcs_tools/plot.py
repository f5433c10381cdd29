"""``plot LOG``: PNG figures of a flight, from the vehicle's ULog or a ground .tlog.

Figures (matplotlib, Agg backend, no display needed):

=================  ========================================  ==================================
file               from a ULog (fc/ulog.py topics)            from a .tlog
=================  ========================================  ==================================
position.png       vehicle_local_position vs _setpoint,       LOCAL_POSITION_NED (no setpoint:
                   north/east/up and a top view               the vehicle does not stream it)
attitude.png       roll/pitch/yaw of vehicle_attitude vs      ATTITUDE
                   vehicle_attitude_setpoint.q_d
thrust_torque.png  vehicle_thrust_setpoint, _torque_setpoint  (not in the telemetry)
rotors.png         rotor_speeds: command and speed [rad/s]    ACTUATOR_OUTPUT_STATUS [0..1]
timing.png         loop_timing: load, tick/lateness p99,      histogram of ATTITUDE arrival
                   slips over time, histogram of tick p99     gaps; T_* reports over time
=================  ========================================  ==================================

Time axes are vehicle time [s] from the first sample.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gcs_tools.errors import CheckFailed, Exit, FileFormatError


def quat_to_euler_deg(w, x, y, z):
    """Quaternion arrays [w, x, y, z] (body -> NED) -> roll, pitch, yaw [deg] (ZYX)."""
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.degrees(roll), np.degrees(pitch), np.degrees(yaw)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, out: Path, name: str, written: list[Path]) -> None:
    fig.tight_layout()
    path = out / name
    fig.savefig(path, dpi=90)
    plt.close(fig)
    written.append(path)


# -- ULog ----------------------------------------------------------------------------------
def load_ulog(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """``{topic: {field: array}}`` with ``t`` [s] from the log's first timestamp."""
    from pyulog import ULog

    try:
        ulog = ULog(str(path))
    except Exception as exc:  # noqa: BLE001 - pyulog raises bare exceptions
        raise FileFormatError(f"not a readable ULog: {exc}", str(path)) from None
    t0 = ulog.start_timestamp
    out = {}
    for d in ulog.data_list:
        fields = dict(d.data)
        fields["t"] = (fields["timestamp"].astype(np.int64) - t0) / 1e6
        out[d.name] = fields
    return out


def plot_ulog(path: Path, out: Path) -> list[Path]:
    plt = _plt()
    data = load_ulog(path)
    written: list[Path] = []
    pos = data.get("vehicle_local_position")
    sp = data.get("vehicle_local_position_setpoint")
    if pos is not None:
        fig, ax = plt.subplots(2, 2, figsize=(11, 7))
        for k, (key, label, sign) in enumerate((("x", "north [m]", 1), ("y", "east [m]", 1),
                                                ("z", "up [m]", -1))):
            a = ax.flat[k]
            a.plot(pos["t"], sign * pos[key], label="vehicle")
            if sp is not None:
                a.plot(sp["t"], sign * sp[key], "--", label="setpoint", lw=1)
            a.set_ylabel(label)
            a.set_xlabel("t [s]")
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
        a = ax.flat[3]
        a.plot(pos["y"], pos["x"], label="vehicle")
        if sp is not None:
            a.plot(sp["y"], sp["x"], "--", label="setpoint", lw=1)
        a.set_xlabel("east [m]")
        a.set_ylabel("north [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.set_title("top view")
        a.grid(alpha=0.3)
        fig.suptitle(f"position tracking — {path.name}")
        _save(plt, fig, out, "position.png", written)
    att = data.get("vehicle_attitude")
    att_sp = data.get("vehicle_attitude_setpoint")
    if att is not None:
        e = quat_to_euler_deg(*(att[f"q[{i}]"] for i in range(4)))
        e_sp = quat_to_euler_deg(*(att_sp[f"q_d[{i}]"] for i in range(4))) \
            if att_sp is not None else None
        fig, ax = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
        for k, name in enumerate(("roll", "pitch", "yaw")):
            ax[k].plot(att["t"], e[k], label="vehicle")
            if e_sp is not None:
                ax[k].plot(att_sp["t"], e_sp[k], "--", lw=1, label="setpoint")
            ax[k].set_ylabel(f"{name} [deg]")
            ax[k].grid(alpha=0.3)
            ax[k].legend(fontsize=7)
        ax[-1].set_xlabel("t [s]")
        fig.suptitle(f"attitude tracking — {path.name}")
        _save(plt, fig, out, "attitude.png", written)
    thr, tq = data.get("vehicle_thrust_setpoint"), data.get("vehicle_torque_setpoint")
    if thr is not None or tq is not None:
        fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
        if thr is not None:
            ax[0].plot(thr["t"], -thr["xyz[2]"], label="collective thrust")
        ax[0].set_ylabel("thrust [N]")
        ax[0].grid(alpha=0.3)
        if tq is not None:
            for i, axis in enumerate("xyz"):
                ax[1].plot(tq["t"], tq[f"xyz[{i}]"], label=f"torque {axis} (FRD)")
            ax[1].legend(fontsize=7)
        ax[1].set_ylabel("torque [N m]")
        ax[1].set_xlabel("t [s]")
        ax[1].grid(alpha=0.3)
        fig.suptitle(f"thrust and torque commands — {path.name}")
        _save(plt, fig, out, "thrust_torque.png", written)
    rot = data.get("rotor_speeds")
    if rot is not None:
        fig, ax = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
        for i in range(4):
            ax[i].plot(rot["t"], rot[f"command_rad_s[{i}]"], "--", lw=1, label="command")
            ax[i].plot(rot["t"], rot[f"speed_rad_s[{i}]"], label="speed")
            ax[i].set_ylabel(f"rotor {i + 1} [rad/s]")
            ax[i].grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        ax[-1].set_xlabel("t [s]")
        fig.suptitle(f"rotor speeds — {path.name}")
        _save(plt, fig, out, "rotors.png", written)
    lt = data.get("loop_timing")
    if lt is not None:
        fig, ax = plt.subplots(2, 2, figsize=(11, 7))
        ax[0, 0].plot(lt["t"], lt["load_pct"])
        ax[0, 0].set_ylabel("load [%]")
        ax[0, 1].plot(lt["t"], lt["tick_p99_us"], label="tick run time p99")
        ax[0, 1].plot(lt["t"], lt["late_p99_us"], label="tick lateness p99")
        ax[0, 1].set_ylabel("[us]")
        ax[0, 1].set_yscale("log")
        ax[0, 1].legend(fontsize=7)
        ax[1, 0].step(lt["t"], lt["slipped_ticks"], where="post", label="slipped ticks")
        ax[1, 0].step(lt["t"], lt["overruns"], where="post", label="overruns")
        ax[1, 0].set_ylabel("count (cumulative)")
        ax[1, 0].legend(fontsize=7)
        for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
            a.set_xlabel("t [s]")
            a.grid(alpha=0.3)
        for key, label in (("tick_p99_us", "tick run time p99"),
                           ("late_p99_us", "tick lateness p99")):
            vals = lt[key][np.isfinite(lt[key]) & (lt[key] > 0)]
            if len(vals):
                lo, hi = float(vals.min()), float(vals.max())
                bins = np.logspace(np.log10(lo), np.log10(hi * 1.01 + 1e-9), 40) \
                    if hi > lo else 10
                ax[1, 1].hist(vals, bins=bins, alpha=0.6, label=label)
        ax[1, 1].set_xscale("log")
        ax[1, 1].set_xlabel("[us] (10 Hz reports, log scale)")
        ax[1, 1].set_ylabel("reports")
        ax[1, 1].legend(fontsize=7)
        fig.suptitle(f"loop timing — {path.name}")
        _save(plt, fig, out, "timing.png", written)
    return written


# -- tlog ----------------------------------------------------------------------------------
def load_tlog(path: Path) -> dict[str, list]:
    """Per message type: list of (arrival_s, vehicle_s or None, message)."""
    from gcs_tools.log import read_tlog

    out: dict[str, list] = {}
    try:
        for t, msg in read_tlog(path):
            boot = getattr(msg, "time_boot_ms", None)
            out.setdefault(msg.get_type(), []).append(
                (t, boot / 1000.0 if boot is not None else None, msg))
    except (OSError, ValueError) as exc:
        raise FileFormatError(f"not a readable tlog: {exc}", str(path)) from None
    if not out:
        raise FileFormatError("no MAVLink messages (not a .tlog?)", str(path))
    return out


def plot_tlog(path: Path, out: Path) -> list[Path]:
    plt = _plt()
    data = load_tlog(path)
    written: list[Path] = []
    boots = [b for rows in data.values() for _t, b, _m in rows if b is not None]
    b0 = min(boots) if boots else 0.0
    arrivals = [t for rows in data.values() for t, _b, _m in rows]
    a0 = min(arrivals)

    def times(rows):
        return np.array([(b - b0) if b is not None else (t - a0) for t, b, _m in rows])

    pos = data.get("LOCAL_POSITION_NED")
    if pos:
        t = times(pos)
        x = np.array([m.x for *_r, m in pos])
        y = np.array([m.y for *_r, m in pos])
        z = np.array([m.z for *_r, m in pos])
        fig, ax = plt.subplots(2, 2, figsize=(11, 7))
        for a, vals, label in ((ax.flat[0], x, "north [m]"), (ax.flat[1], y, "east [m]"),
                               (ax.flat[2], -z, "up [m]")):
            a.plot(t, vals)
            a.set_ylabel(label)
            a.set_xlabel("t [s]")
            a.grid(alpha=0.3)
        ax.flat[3].plot(y, x)
        ax.flat[3].set_xlabel("east [m]")
        ax.flat[3].set_ylabel("north [m]")
        ax.flat[3].set_aspect("equal", adjustable="datalim")
        ax.flat[3].grid(alpha=0.3)
        fig.suptitle(f"position (LOCAL_POSITION_NED) — {path.name}")
        _save(plt, fig, out, "position.png", written)
    att = data.get("ATTITUDE")
    if att:
        t = times(att)
        fig, ax = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
        for k, name in enumerate(("roll", "pitch", "yaw")):
            ax[k].plot(t, [math.degrees(getattr(m, name)) for *_r, m in att])
            ax[k].set_ylabel(f"{name} [deg]")
            ax[k].grid(alpha=0.3)
        ax[-1].set_xlabel("t [s]")
        fig.suptitle(f"attitude (ATTITUDE) — {path.name}")
        _save(plt, fig, out, "attitude.png", written)
    act = data.get("ACTUATOR_OUTPUT_STATUS")
    if act:
        t = times(act)
        fig, ax = plt.subplots(1, 1, figsize=(10, 4))
        n = max(bin(m.active).count("1") for *_r, m in act) or 4
        for i in range(n):
            ax.plot(t, [m.actuator[i] for *_r, m in act], label=f"rotor {i + 1}")
        ax.set_ylabel("output [0..1 of max speed]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.suptitle(f"rotor outputs (ACTUATOR_OUTPUT_STATUS) — {path.name}")
        _save(plt, fig, out, "rotors.png", written)
    if att and len(att) > 2:
        gaps = np.diff([a for a, _b, _m in att]) * 1e3
        named = data.get("NAMED_VALUE_FLOAT", [])
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        ax[0].hist(gaps, bins=60)
        ax[0].set_xlabel("ATTITUDE arrival gap [ms]")
        ax[0].set_ylabel("messages")
        ax[0].set_yscale("log")
        series: dict[str, list] = {}
        for _t, b, m in named:
            name = m.name if isinstance(m.name, str) else m.name.decode()
            name = name.split("\x00", 1)[0]
            if name.endswith(("P99", "LOAD")):
                series.setdefault(name, []).append(((b or 0) - b0, m.value))
        for name, pts in series.items():
            ax[1].plot([p[0] for p in pts], [p[1] for p in pts], label=name)
        ax[1].set_xlabel("t [s]")
        ax[1].set_ylabel("vehicle timing report")
        ax[1].set_yscale("symlog")
        if series:
            ax[1].legend(fontsize=7)
        for a in ax:
            a.grid(alpha=0.3)
        fig.suptitle(f"timing — {path.name}")
        _save(plt, fig, out, "timing.png", written)
    return written


def plot(path: str | Path, out: str | Path | None = None) -> list[Path]:
    """Write the figures of a .ulg or .tlog into ``out`` (default ``<log>_plots``)."""
    path = Path(path)
    if not path.exists():
        raise FileFormatError("no such file", str(path))
    out = Path(out) if out is not None else path.with_name(path.stem + "_plots")
    out.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".ulg":
        return plot_ulog(path, out)
    with open(path, "rb") as f:
        head = f.read(7)
    if head.startswith(b"ULog"):
        return plot_ulog(path, out)
    return plot_tlog(path, out)


def add_parser(sub, common) -> None:
    import argparse

    p = sub.add_parser("plot", help="PNG figures from a vehicle ULog or a .tlog",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help=".ulg (vehicle) or .tlog (ground)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default <log>_plots)")
    p.set_defaults(func=run)


def run(args) -> int:
    written = plot(args.log, args.out)
    if not written:
        raise CheckFailed(f"{args.log}: none of the plotted signals is in this log")
    for path in written:
        print(path)
    return Exit.OK
