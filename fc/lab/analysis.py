"""Metrics and the comparison report of flight logs.

A :class:`fc.lab.log.FlightLog` is what a flight records; :func:`fc.lab.flight.fly_trajectory`
(the one closed-loop flight: plant + the real flight controller on its task table) returns
one. :func:`metrics` turns a log into numbers; :func:`write_report` writes ``report.md`` with a
metrics table and figures modelled on the thesis' Figures 10-18; :func:`compare` flies one
trajectory with both controllers and writes the report; :func:`thesis_comparison` does
that for the thesis' cases (:data:`COMPARISON_CASES`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fc.lab.log import FlightLog
from fc.lab.trajectories import make_trajectory
from sim.quadrotor import POS, QUAT, ROTOR


# ------------------------------------------------------------------------------- metrics
def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else math.nan


def _max(a) -> float:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.max(a)) if a.size else math.nan


def attitude_error_rad(q, q_target) -> np.ndarray:
    """Rotation angle between attitudes (short way), per sample [rad]."""
    dot = np.abs(np.sum(np.asarray(q) * np.asarray(q_target), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def step_response(t, y, y_final: float, t_step: float, band: float) -> tuple[float, float]:
    """Overshoot past ``y_final`` (in the step's direction) and settling time into ``band``.

    Returns ``(overshoot, settling_s)``: overshoot in y's units (>= 0), settling measured
    from ``t_step`` to the last exit from ``|y − y_final| <= band`` (NaN if never settled).
    """
    t, y = np.asarray(t), np.asarray(y)
    after = t >= t_step
    y0 = y[np.argmax(after) - 1] if np.any(after) and np.argmax(after) > 0 else y[0]
    sign = 1.0 if y_final >= y0 else -1.0
    overshoot = max(0.0, float(np.max(sign * (y[after] - y_final)))) if np.any(after) else math.nan
    outside = after & (np.abs(y - y_final) > band)
    if not np.any(after):
        return overshoot, math.nan
    if not np.any(outside):
        return overshoot, 0.0
    last = np.nonzero(outside)[0][-1]
    if last == len(t) - 1:
        return overshoot, math.nan
    return overshoot, float(t[last + 1] - t_step)


def cross_track_m(pos_ned_m, waypoints_ned_m) -> np.ndarray:
    """Distance from each position to the polyline through the waypoints [m]."""
    p = np.asarray(pos_ned_m, dtype=float)
    wp = np.asarray(waypoints_ned_m, dtype=float)
    best = np.full(len(p), np.inf)
    for a, b in zip(wp[:-1], wp[1:], strict=True):
        ab = b - a
        s = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(p - (a + s[:, None] * ab), axis=1)
        best = np.minimum(best, d)
    return best


def corner_overshoot_m(pos_ned_m, waypoints_ned_m, radius_m: float) -> np.ndarray:
    """Per waypoint after the first: how far the track went past it along the incoming leg.

    For waypoint k reached along unit direction u, the maximum of ``(p − W_k) · u`` over the
    samples within ``radius_m`` of ``W_k`` (0 if it never went past). At a corner this is
    overshooting the corner outward; at the last waypoint, overshooting the stop.
    """
    p = np.asarray(pos_ned_m, dtype=float)
    wp = np.asarray(waypoints_ned_m, dtype=float)
    out = []
    for k in range(1, len(wp)):
        u = wp[k] - wp[k - 1]
        u = u / np.linalg.norm(u)
        near = np.linalg.norm(p - wp[k], axis=1) <= radius_m
        out.append(max(0.0, float(np.max((p[near] - wp[k]) @ u))) if np.any(near) else math.nan)
    return np.array(out)


def _thrust_axis_ned(q) -> np.ndarray:
    """−z body in NED (the thrust direction) of each quaternion [w, x, y, z] (n, 4)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return -np.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x),
                      1.0 - 2.0 * (x * x + y * y)], axis=1)


def force_vectors(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    """The force the law asks for and the force the rotors produce, NED [N] (n, 3).

    Desired: the law's collective thrust along its own target attitude's thrust axis (the
    quaternion law's F_d of eq. 3.22 on its axis; the LQR's thrust on its η_ref). Produced:
    the thrust of the rotor speeds the plant has (after motor lag and mixer saturation)
    along the attitude the vehicle has. Their difference is the thesis' T_e: it holds the
    attitude loop's lag as well as the motors', unlike a difference of scalar commands
    (~1e-7 N on ideal motors)."""
    desired = log.thrust_cmd_n[:, None] * _thrust_axis_ned(log.q_target)
    produced = log.thrust_act_n[:, None] * _thrust_axis_ned(log.state[:, QUAT])
    return desired, produced


def reference_attitude(acc_ned_m_s2, yaw_rad, gravity_m_s2: float) -> np.ndarray:
    """The attitude (rotation matrices (n, 3, 3), body -> NED) that flies the reference
    with no error, the same for every law: thrust (−z body) along ``a_ref − g e3`` (eq. 2.8
    inverted), heading ``ψ_ref`` (x body in the vertical plane of ``(cos ψ, sin ψ, 0)``).
    NaN feed-forward counts as 0, a NaN heading as north."""
    a = np.nan_to_num(np.asarray(acc_ned_m_s2, float))
    psi = np.nan_to_num(np.asarray(yaw_rad, float))
    f = a - np.array([0.0, 0.0, gravity_m_s2])
    zb = -f / np.linalg.norm(f, axis=1, keepdims=True)
    xc = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=1)
    yb = np.cross(zb, xc)
    yb /= np.linalg.norm(yb, axis=1, keepdims=True)
    xb = np.cross(yb, zb)
    return np.stack([xb, yb, zb], axis=2)


def attitude_error_to_reference_deg(quat_wxyz, rot_ref) -> np.ndarray:
    """Angle of ``R_refᵀ R(q)`` per sample [deg]."""
    q = np.asarray(quat_wxyz, float)
    r = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy's order is [x, y, z, w]
    c = (np.einsum("nij,nij->n", rot_ref, r) - 1.0) / 2.0  # trace(R_refᵀ R) = 1 + 2 cos
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def metrics(log: FlightLog) -> dict:
    """Tracking and effort figures of one flight.

    Keys: ``duration_s``; ``rms_pos_err_m``, ``max_pos_err_m`` (3-D, where a position
    setpoint is set), ``rms_pos_err_xy_m``, ``rms_pos_err_z_m``; ``rms_att_err_deg``,
    ``max_att_err_deg`` (vs the controller's own target); ``rms_att_ref_err_deg`` (vs
    :func:`reference_attitude`, the same for every law); ``rms_force_err_n`` (the force
    vector asked for minus the one produced, :func:`force_vectors`: the thesis' T_e);
    ``rms_thrust_err_n``, ``rms_torque_err_nm`` (commanded minus produced by the rotors,
    after motor lag and saturation: the thesis' τ_e);
    ``overshoot_m``, ``settling_s`` (for a single position step, else NaN; 5 % band, at
    least 2 cm); ``rms_torque_nm``, ``mean_thrust_n``, ``effort_rotor`` (mean Σ Ω² over
    4 Ω_hover², 1 = hover); ``saturated_s``, ``singular_s``; ``max_tilt_deg``;
    ``energy_j`` (rotor shaft energy ``∫ Σ k_Q Ω_i³ dt``, what sim/battery.py drains; NaN
    without ``meta["rotor_k_drag"]``); ``crashed`` (bool).
    """
    t = log.t_s
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    pos = log.state[:, POS]
    err = pos - log.sp_pos_ned_m
    e3 = np.linalg.norm(err, axis=1)
    q = log.state[:, QUAT]
    att = np.degrees(attitude_error_rad(q, log.q_target))
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))
    w2 = np.sum(log.state[:, ROTOR] ** 2, axis=1)
    hover_w2 = np.nanmedian(w2[len(w2) // 2 :]) if len(w2) else math.nan
    m = {
        "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
        "rms_pos_err_m": _rms(e3),
        "max_pos_err_m": _max(e3),
        "rms_pos_err_xy_m": _rms(np.linalg.norm(err[:, :2], axis=1)),
        "rms_pos_err_z_m": _rms(err[:, 2]),
        "rms_att_err_deg": _rms(att),
        "max_att_err_deg": _max(att),
        "rms_force_err_n": _rms(np.linalg.norm(np.subtract(*force_vectors(log)), axis=1)),
        "rms_thrust_err_n": _rms(log.thrust_cmd_n - log.thrust_act_n),
        "rms_torque_err_nm": _rms(
            np.linalg.norm(log.torque_cmd_frd_nm - log.torque_act_frd_nm, axis=1)
        ),
        "rms_torque_nm": _rms(np.linalg.norm(log.torque_cmd_frd_nm, axis=1)),
        "mean_thrust_n": float(np.mean(log.thrust_cmd_n)) if len(t) else math.nan,
        "effort_rotor": float(np.mean(w2) / hover_w2) if hover_w2 > 0 else math.nan,
        "saturated_s": float(np.sum(log.saturated) * dt),
        "singular_s": float(np.sum(log.singular) * dt),
        "max_tilt_deg": _max(tilt),
        "crashed": bool((log.meta or {}).get("crashed")),
    }
    meta = log.meta or {}
    k_q = meta.get("rotor_k_drag", math.nan)
    m["energy_j"] = float(np.sum(k_q * np.sum(log.state[:, ROTOR] ** 3, axis=1)) * dt) \
        if len(t) else math.nan
    g = meta.get("gravity_m_s2", math.nan)
    m["rms_att_ref_err_deg"] = _rms(attitude_error_to_reference_deg(
        q, reference_attitude(log.sp_acc_ned_m_s2, log.sp_yaw_rad, g))) \
        if len(t) and math.isfinite(g) else math.nan
    m["overshoot_m"], m["settling_s"] = math.nan, math.nan
    sp = log.sp_pos_ned_m
    if len(t) > 2 and np.all(np.isfinite(sp)):
        jumps = np.linalg.norm(np.diff(sp, axis=0), axis=1)
        big = np.nonzero(jumps > 0.2)[0]
        if len(big) == 1:  # a single step: project on its direction
            j = big[0]
            d = sp[j + 1] - sp[j]
            size = float(np.linalg.norm(d))
            u = d / size
            y = (pos - sp[j]) @ u
            band = max(0.05 * size, 0.02)
            m["overshoot_m"], m["settling_s"] = step_response(t, y, size, t[j + 1], band)
    return m


# -------------------------------------------------------------------------------- report
_FMT = {"crashed": "{}", "duration_s": "{:.1f}"}


def _table(rows: dict[str, dict]) -> str:
    keys = list(next(iter(rows.values())).keys())
    head = "| metric | " + " | ".join(rows) + " |\n|---|" + "---|" * len(rows) + "\n"
    lines = []
    for k in keys:
        cells = []
        for r in rows.values():
            v = r.get(k)
            cells.append(_FMT.get(k, "{:.4g}").format(v) if v is not None else "")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def write_report(
    logs: dict[str, FlightLog], out_dir, title: str = "Flight comparison", notes: str = ""
) -> Path:
    """Write ``out_dir/report.md`` with a metrics table and PNG figures; return its path.

    Figures (one column per log, like the thesis' Figures 10-18): ``force.png`` (vertical
    force asked for vs produced and the norm of the vector error, :func:`force_vectors`,
    Fig. 10-11), ``torque_error.png`` (commanded minus produced by the rotors, Fig. 12-13),
    ``track3d.png`` (3-D track and
    reference, Fig. 14/16), ``views.png`` (top and side views, Fig. 15/17),
    ``quaternion.png`` (q and its target, Fig. 18), ``position_error.png``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = list(logs)
    ncol = len(names)
    figs = []

    def save(fig, name, caption):
        fig.tight_layout()
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        figs.append((name, caption))

    fig, axes = plt.subplots(2, ncol, figsize=(5 * ncol, 6), squeeze=False, sharex="col")
    for c, n in enumerate(names):
        lg = logs[n]
        desired, produced = force_vectors(lg)
        axes[0, c].plot(lg.t_s, -desired[:, 2], label="T_d (up), asked for")
        axes[0, c].plot(lg.t_s, -produced[:, 2], label="T (up), produced", lw=0.8)
        axes[0, c].set_title(n)
        axes[0, c].set_ylabel("vertical force [N]")
        axes[0, c].legend(fontsize=7)
        axes[1, c].plot(lg.t_s, np.linalg.norm(desired - produced, axis=1), color="C2")
        axes[1, c].set_ylabel("|T_d − T| [N]")
        axes[1, c].set_xlabel("t [s]")
    save(fig, "force.png", "Force the law asks for (its thrust on its target attitude) and the "
                           "force the rotors produce on the attitude flown, and the norm of "
                           "the difference (thesis Fig. 10-11)")

    fig, axes = plt.subplots(1, ncol, figsize=(5 * ncol, 3.2), squeeze=False)
    for c, n in enumerate(names):
        lg = logs[n]
        e = lg.torque_cmd_frd_nm - lg.torque_act_frd_nm
        for i, ax_name in enumerate("xyz"):
            axes[0, c].plot(lg.t_s, e[:, i], label=f"τ_{ax_name} error", lw=0.8)
        axes[0, c].set_title(n)
        axes[0, c].set_xlabel("t [s]")
        axes[0, c].set_ylabel("N m")
        axes[0, c].legend(fontsize=7)
    save(fig, "torque_error.png", "Torque commanded minus produced (thesis Fig. 12-13)")

    fig = plt.figure(figsize=(5 * ncol, 4.5))
    for c, n in enumerate(names):
        lg = logs[n]
        ax = fig.add_subplot(1, ncol, c + 1, projection="3d")
        p, r = lg.state[:, POS], lg.sp_pos_ned_m
        ax.plot(r[:, 0], r[:, 1], -r[:, 2], "k--", lw=0.8, label="reference")
        ax.plot(p[:, 0], p[:, 1], -p[:, 2], lw=1.0, label="flown")
        ax.set_xlabel("north [m]")
        ax.set_ylabel("east [m]")
        ax.set_zlabel("up [m]")
        ax.set_title(n)
        ax.legend(fontsize=7)
    save(fig, "track3d.png", "3-D track and reference (thesis Fig. 14, 16)")

    fig, axes = plt.subplots(2, ncol, figsize=(5 * ncol, 7), squeeze=False)
    for c, n in enumerate(names):
        lg = logs[n]
        p, r = lg.state[:, POS], lg.sp_pos_ned_m
        axes[0, c].plot(r[:, 1], r[:, 0], "k--", lw=0.8)
        axes[0, c].plot(p[:, 1], p[:, 0], lw=0.9)
        axes[0, c].set_xlabel("east [m]")
        axes[0, c].set_ylabel("north [m]")
        axes[0, c].set_title(f"{n}: top view")
        axes[0, c].set_aspect("equal", adjustable="datalim")
        axes[1, c].plot(r[:, 0], -r[:, 2], "k--", lw=0.8)
        axes[1, c].plot(p[:, 0], -p[:, 2], lw=0.9)
        axes[1, c].set_xlabel("north [m]")
        axes[1, c].set_ylabel("up [m]")
        axes[1, c].set_title(f"{n}: side view")
    save(fig, "views.png", "Top and side views, reference dashed (thesis Fig. 15, 17)")

    fig, axes = plt.subplots(4, ncol, figsize=(5 * ncol, 7), squeeze=False, sharex="col")
    for c, n in enumerate(names):
        lg = logs[n]
        q, qt = lg.state[:, QUAT], lg.q_target.copy()
        flip = np.sum(q * qt, axis=1) < 0  # show the target on q's hemisphere
        qt[flip] *= -1.0
        for i, comp in enumerate("wxyz"):
            axes[i, c].plot(lg.t_s, qt[:, i], "k--", lw=0.8, label="target")
            axes[i, c].plot(lg.t_s, q[:, i], lw=0.9, label="q")
            axes[i, c].set_ylabel(f"q_{comp}")
        axes[0, c].set_title(n)
        axes[0, c].legend(fontsize=7)
        axes[3, c].set_xlabel("t [s]")
    save(fig, "quaternion.png", "Attitude quaternion and its target (thesis Fig. 18)")

    fig, ax = plt.subplots(figsize=(8, 3.2))
    for n in names:
        lg = logs[n]
        ax.plot(lg.t_s, np.linalg.norm(lg.state[:, POS] - lg.sp_pos_ned_m, axis=1), label=n)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|p − p_ref| [m]")
    ax.set_yscale("log")
    ax.legend()
    save(fig, "position_error.png", "Position error norm (log scale)")

    rows = {n: metrics(lg) for n, lg in logs.items()}
    md = [f"# {title}", ""]
    if notes:
        md += [notes.strip(), ""]
    md += ["## Metrics", "", _table(rows), "## Figures", ""]
    for name, caption in figs:
        md += [f"**{caption}**", "", f"![{caption}]({name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path


# ---------------------------------------------------------------------- the comparison
CONTROLLER_NAMES = ("quat", "lqr")

#: the thesis comparison: case -> (airframe preset, trajectory name, acceleration
#: feed-forward kept?, what it shows)
COMPARISON_CASES: dict[str, tuple[str, str, bool, str]] = {
    "spiral_thesis": ("thesis", "spiral", True, "eq. 3.1, 40 s climb + 400 s"),
    "spiral_thesis_noff": ("thesis", "spiral", False,
                           "same, position + velocity references only (the thesis' type-0 "
                           "laws)"),
    "spiral_x500": ("x500", "spiral", True, "eq. 3.1 on the x500"),
    "pitch90_x500": ("x500", "pitch90", True, "pitch through 90°, where Euler angles break"),
    "flip_x500": ("x500", "flip", True, "360° roll"),
    "yaw180_x500": ("x500", "yaw180", True, "heading through ±180°"),
}


def comparison_case(case: str):
    """``(airframe, trajectory)`` of a :data:`COMPARISON_CASES` entry."""
    from fc.lab.trajectories import WithoutAcceleration
    from sim.airframe import load_airframe

    try:
        af_name, traj_name, feed_forward, _ = COMPARISON_CASES[case]
    except KeyError:
        raise ValueError(f"unknown case {case!r}; known: {', '.join(COMPARISON_CASES)}") from None
    af = load_airframe(af_name)
    traj = make_trajectory(traj_name, mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2)
    return af, traj if feed_forward else WithoutAcceleration(traj)


def _rates_note(log: FlightLog) -> str:
    r = (log.meta or {}).get("rates_hz", {})
    if not r:
        return ""
    return (f"Flown with `fc.lab.flight.fly_trajectory` (plant and flight controller in lockstep): "
            f"base {r['base']:g} Hz, attitude + mixer {r['FC_ATT_RATE']:g} Hz, position "
            f"(reference sampled) {r['FC_POS_RATE']:g} Hz, navigation {r['FC_NAV_RATE']:g} Hz, "
            f"log {r['flight_log']:g} Hz.")


def compare(airframe, trajectory, out_dir, *, title: str | None = None,
            duration_s: float | None = None, base_rate_hz: int = 1000,
            controllers: tuple[str, ...] = CONTROLLER_NAMES,
            progress=None) -> dict[str, FlightLog]:
    """Fly ``trajectory`` with each controller through :func:`fc.lab.flight.fly_trajectory`
    (same airframe, parameters as its defaults) and write ``out_dir/report.md``.

    ``progress(simulated_s)`` is called as the flights advance. Returns the logs.
    """
    from fc.lab.flight import fly_trajectory
    from sim.airframe import load_airframe

    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    if isinstance(trajectory, str):
        trajectory = make_trajectory(trajectory, mass_kg=af.mass_kg, gravity_m_s2=af.gravity_m_s2)
    logs = {c: fly_trajectory(af, c, trajectory, duration_s, base_rate_hz=base_rate_hz,
                              progress=progress) for c in controllers}
    notes = [_rates_note(next(iter(logs.values())))]
    for c, lg in logs.items():
        if (lg.meta or {}).get("crashed"):
            notes.append(f"**{c}: crashed** ({lg.meta['crashed']}).")
        if (lg.meta or {}).get("failsafe"):
            notes.append(f"**{c}: failsafe {lg.meta['failsafe']}** (setpoints after it are "
                         "the failsafe's).")
    name = type(trajectory).__name__
    write_report(logs, out_dir, title or f"{name}: quaternion vs Euler-LQR on {af.name}",
                 notes="\n\n".join(n for n in notes if n))
    return logs


def thesis_comparison(out_dir, cases: tuple[str, ...] | None = None, *,
                      base_rate_hz: int = 1000, progress=None) -> dict[str, dict]:
    """Fly the thesis' comparison with both controllers; one report per case.

    Cases (:data:`COMPARISON_CASES`): ``spiral_thesis`` (eq. 3.1, 40 s climb + 400 s, on
    the thesis airframe), ``spiral_thesis_noff`` (same, position + velocity references
    only, like the thesis' type-0 laws), ``spiral_x500``, ``pitch90_x500`` (through 90°,
    where Euler breaks), ``flip_x500`` (360° roll), ``yaw180_x500`` (heading through
    ±180°). Every flight goes through :func:`fc.lab.flight.fly_trajectory`, the loop a user
    runs. Returns ``{case: {controller: metrics}}`` and writes ``out_dir/<case>/report.md``.
    """
    results = {}
    for case in cases or tuple(COMPARISON_CASES):
        af, traj = comparison_case(case)
        logs = compare(af, traj, Path(out_dir) / case,
                       title=f"{case}: quaternion vs Euler-LQR on {af.name}",
                       base_rate_hz=base_rate_hz, progress=progress)
        results[case] = {c: metrics(lg) for c, lg in logs.items()}
    return results
