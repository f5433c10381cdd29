"""The flight loop's compiled segment: the ticks where only kernels are due, in one call.

The task table (fc/tasks.py) stays the one definition of what runs when; this module only
runs some of its ticks faster. Most base ticks of a flight run nothing but kernels: the
sensors row with the ideal estimator (the estimate *is* the plant's state) or the EKF's
IMU sample and prediction (and its aiding sensors' samples and fusions), the attitude law
(``_attitude_kernel`` of fc/control/quaternion.py or fc/control/lqr.py), the mixer
(``mix_kernel``, fc/mixer.py), the position law (its ``_position_kernel``, after the EKF's
horizontal integral, fc/hold_integral.py), the ULog recorder's row (``_row_kernel``,
fc/ulog.py, into its buffer), a row nothing owns (no link, not recording), then the
plant's RK4 step (``_step_kernel``, sim/quadrotor.py) and every 10th tick the battery
(``rotor_power_w`` and ``drain``, sim/battery.py). In Python each of those ticks costs ~10 µs
of calls around ~2 µs of arithmetic.

When the next tick at which a row *without* a compiled form is due (setpoint source,
navigation, the link's rows when they have work, the flight log's 10 Hz row with its
battery message, the position row under an offboard input, ...) lies ``k`` ticks ahead,
:meth:`CompiledSegment.run` runs the ``k`` ticks before it in one compiled call of
:func:`_segment_kernel`, which walks the same table (each row's ``next_tick`` and
interval, taken from the scheduler and written back) and calls the SAME kernels with the
same arguments the task methods pass, so the flight is bit for bit the per-tick one
(tests/fc/test_segment.py flies both and compares). The due tick then runs the ordinary
Python path (``Simulation.tick``).

What the segment reads is fixed for its length: everything that can change it (arming,
``controller_active``, the law, a setpoint, rates, an injected failure, the plant, the
disturbances' next event, a stop request) changes only in Python, at a Python tick or
between ticks, and each segment is set up anew from the objects as they are. A segment
ends early (before the tick) where the Python path would do something beyond its
kernels: the LQR's singularity flag changing (its STATUSTEXT is built in Python), and it
ends after a tick where the run's stop condition holds (:class:`fc.runner.Touchdown`, the
lab's crash check, evaluated in the kernel on the same comparison). A row whose function
is not the vehicle's own task (a wrapper, an attached owner, ``rates``' direct rotor
path) has no compiled form: its tick is a Python tick.

Timing statistics (fc/scheduler.py): each row's run count includes its compiled runs
(``Task.compiled_runs``) and its next_tick is the per-tick one; the per-run histograms of
a row hold only its Python runs; the segment's wall time (the whole call, plant step and
setup included) is attributed evenly to its ticks in the tick histogram, so the load figure
stays honest, and the report shows a ``segment`` line (calls, ticks, µs per tick).
"""

from __future__ import annotations

import inspect
from types import SimpleNamespace

import numpy as np

from fc.control import lqr, quaternion
from fc.control.setpoint import ControlOutput
from fc.estimator import EkfEstimator, fuse_aiding
from fc.estimator.ekf import predict_kernel
from fc.estimator.wind import accumulate, wind_step
from fc.hold_integral import _apply_kernel as _xy_apply
from fc.mixer import mix_kernel
from fc.modes import OFFBOARD
from fc.scheduler import Task, first_tick_at
from fc.ulog import _row_kernel as _ulog_row
from sim._jit import borrowed, bundle, njit, njit_inline
from sim.battery import drain, rotor_power_w
from sim.layout import IMU, STATE
from sim.quadrotor import N_RIGID, _check_inputs, _raise, _rk4
from sim.sensors import AIDN, _imu_kernel, aid_kernel

#: what a row of the table does inside a segment
ROW_PYTHON = -1  # no compiled form: the segment ends before it is due
ROW_NOOP = 0  # nothing (a row nobody owns): counted as a run, as the Python path does
ROW_TRUTH = 1  # sensors with the ideal estimator: the estimate is the state (no work)
ROW_ATTITUDE = 2  # the law's attitude kernel, if the laws fly
ROW_MOTORS = 3  # the mixer kernel (armed and flying), idle or stopped rotors
#: a row whose owner says until when it has nothing to do (``<row>_idle_until_us()``, e.g.
#: the MAVLink endpoint's ``telemetry_idle_until_us``): a no-op run up to then, a Python
#: row from then on
ROW_QUIET = 4
#: sensors with the EKF (fc/estimator): the IMU sample (``_imu_kernel``, sim/sensors.py),
#: the EKF's prediction (``predict_kernel``, fc/estimator/ekf.py) and the wind filter's
#: accumulation, as ``Sensors.sample`` and ``EkfEstimator.update`` on a tick with nothing
#: else; a Python row from the tick the sensors or the filters need more (``sens_until``)
ROW_EKF = 5
#: the position law's kernel (``position_kernel()`` of the law, on the setpoint, as
#: ``Vehicle.task_position`` runs it; with the EKF the horizontal integral's correction
#: first, fc/hold_integral.py), while no offboard input takes the row (``pos_on``)
ROW_POSITION = 6
#: the flight log's row (fc/ulog.py ``ULogRecorder``): its ``kernel_rows()`` next runs
#: (the row into the recorder's buffer with its ``_row_kernel``, or nothing while disarmed)
ROW_LOG = 7

#: why a segment ended (a positive status is the plant kernel's error code)
DONE, BEFORE_SINGULAR, WATCH, BEFORE_PYTHON, PYTHON_ROWS = 0, -1, -2, -3, -4
#: whether the attitude row ran in a segment (the kernel's ``att_ran``): not, or its last
#: run's output flags the singularity or not (ControlOutput.singular, read in the kernel)
ATT_NONE, ATT_RAN, ATT_SINGULAR = 0, 1, 2

_DOWN = STATE.pos_ned_m + 2
_N = STATE.size
_GYRO, _ACCEL = IMU.gyro_frd_rad_s, IMU.accel_frd_m_s2
#: sens_i of the kernel: the IMU's next noise row, the samples per wind step (when the
#: segment steps it; else beyond any segment), whether the aiding sensors sample and the
#: EKF fuses them here (1) or their ticks are Python's (0)
SENS_ROW, SENS_WIND_EVERY, SENS_AID = 0, 1, 2
_NEVER = 2 ** 62


#: the laws whose attitude kernels a segment calls (``attitude_kernel()`` of each law's
#: class names its kernel). A kernel is selected by which law's arguments are given (the
#: other law's are None, below), not passed as an argument:
#: numba can pass a dispatcher to a compiled function, but then cannot keep the compiled
#: function in its disk cache (the type holds a weak reference to the dispatcher: saving
#: a second law's version raises ReferenceError), so every process would recompile it
_quat_attitude = quaternion._attitude_kernel
_lqr_attitude = lqr._attitude_kernel
_quat_position = quaternion._position_kernel
_lqr_position = lqr._position_kernel
LAW_QUAT, LAW_LQR = 0, 1
LAWS = {_quat_attitude: LAW_QUAT, _lqr_attitude: LAW_LQR}
POSITION_LAWS = {_quat_position: LAW_QUAT, _lqr_position: LAW_LQR}
#: The law not flying gets None for its arguments: numba compiles a version of the
#: kernel per law (the branch of the other pruned), which does not unbox the other law's
#: arrays on every call (~0.1 µs each). Without a compiled attitude row the quaternion
#: law's version runs, on these (never read):
_IDLE_QUAT_ARGS = (np.zeros(quaternion.GAINS.size), np.zeros(quaternion.TARGET.size))
_IDLE_QUAT_POS = (np.zeros(quaternion.GAINS.size), np.zeros(1), np.zeros(quaternion.TARGET.size))
_IDLE_LQR_POS = (np.zeros((lqr.N_INPUT, lqr.N_STATE)), np.zeros(lqr.PARAMS.size), np.zeros(1),
                 np.zeros(lqr.TARGET.size))
#: the flight log's kernel arguments when no recorder's rows are compiled (never written)
_NO_LOG = (np.zeros(0, dtype=np.uint8), 0, 0, 0, 0.0, 0, 0, 0, 0, False)
#: ... while disarmed with no file open: any number of runs, none writes
_LOG_NOOP = (_NO_LOG[0], 0, -1, 0, 0.0, 0, 0, 0, 0, False)
_POS = STATE.pos_ned_m


@njit
def _finish(tick, a, b, prev, rotor_cmd, dt, plant_p, env, armed, k_drag, batt_every,
            batt_dt, cells, bconst, current_a, remaining, watch, work):
    """The end of tick ``tick`` as ``Simulation._finish_tick``: the plant step from ``a``
    into ``b`` (``prev`` gets ``a``), the battery every ``batt_every`` ticks, then the
    run's stop condition (fc.runner.Touchdown). Returns ``(status, current_a,
    remaining)``; status 0, a plant error code, or WATCH.

    The plant step is ``_step_kernel``'s: its input checks, then its RK4 step, on the
    segment's ``work`` scratch (fully written before it is read) instead of one
    allocated per step."""
    for i in range(_N):
        prev[i] = a[i]
    status = _check_inputs(a, rotor_cmd, dt, env)
    if status == 0:
        status = _rk4(a, rotor_cmd, dt, plant_p, env, b, work)
    if status != 0:
        return status, current_a, remaining
    if (tick + 1) % batt_every == 0:
        current_a, remaining = drain(rotor_power_w(b, k_drag), armed, batt_dt, cells,
                                     bconst[0], bconst[1], bconst[2], bconst[3],
                                     bconst[4], bconst[5], bconst[6], remaining)
    if watch[0] > 0.5:
        z = b[_DOWN]
        if z < watch[2]:
            watch[1] = 1.0
        if watch[1] > 0.5 and z >= 0.0:
            return WATCH, current_a, remaining
    return 0, current_a, remaining


#: the EKF row's arrays, the kernel's ``ekf`` tuple, by name and in order (the one
#: definition: the kernel takes them by these positions, CompiledSegment builds the tuple
#: from the owners' methods in this order and checks its length)
EKF_ARRAYS = (
    # Sensors.imu_kernel_arrays: _imu_kernel's configuration, noise block, bias, output
    "imu_cfg", "imu_noise", "imu_bias", "imu",
    # the EKF's: predict_kernel's nominal state, accumulators, estimate, covariance,
    # process noise, delayed-state history (times, rows)
    "nom", "acc", "est", "p_mat", "enoise", "hist_t", "hist",
    # WindEstimator.kernel_arrays: accumulate's sums, then wind_step's arrays
    "wsums", "wx", "wp", "bias_ref", "prm", "innov", "ratio", "counts",
    # Sensors.aid_kernel_arrays: aid_kernel's arrays after tick and x
    "acfg", "acnt", "field", "frame", "baro", "mag", "gm", "noise_b", "noise_m", "noise_g",
    "q_t", "q", "last",
    # fuse_aiding's: the error state, status, rejections, GPS fusion times, parameters,
    # the received solution, the estimator's geodesy frame, home's altitude
    "dx", "stat", "rejected", "gps_t", "fprm", "recv", "est_frame", "home_alt")
_E = {name: i for i, name in enumerate(EKF_ARRAYS)}
# (module constants: numba slices and indexes a tuple only by compile-time constants)
_E_EST, _E_WX, _E_ACFG, _E_DX = _E["est"], _E["wx"], _E["acfg"], _E["dx"]
_E_ACNT, _E_FIELD, _E_BARO, _E_MAG, _E_LAST = (_E[k] for k in ("acnt", "field", "baro",
                                                             "mag", "last"))
_E_END = len(EKF_ARRAYS)


@njit_inline
def _ekf_row(tick, rate, x, x_prev, plant_p, env, imu_dt, g, ekf, sens_i, count):
    """The sensors row with the EKF at ``tick``, on the true state ``x`` (``x_prev``: the
    state one tick earlier, or none): ``Sensors.sample``'s IMU sample and (with
    ``sens_i[SENS_AID]``) its baro, mag and GPS samples and deliveries (``aid_kernel``),
    then ``EkfEstimator.update``'s: ``Ekf.predict``, ``WindEstimator.sample`` (its
    ``accumulate`` and, every ``sens_i[SENS_WIND_EVERY]`` samples, ``wind_step`` on the
    mean, as ``WindEstimator.step`` runs it once started: the segment ends before a step
    that would do more) and the fusions of the tick's readings (``fuse_aiding``)."""
    # (each branch takes its arrays from the tuple: unpacking all ~40 at the top counted
    # every one's reference on every tick, ~0.3 µs)
    cfg, noise, bias, imu, nom, acc, est, p_mat, enoise, hist_t, hist, wsums = ekf[:_E_WX]
    row = sens_i[SENS_ROW]
    _imu_kernel(x, x_prev, plant_p, env, cfg, noise, row, bias, imu)
    sens_i[SENS_ROW] = row + 1
    flags = 0
    if sens_i[SENS_AID]:
        acfg, acnt, field, frame, baro, mag, gm, noise_b, noise_m, noise_g, q_t, q, \
            last = ekf[_E_ACFG:_E_DX]
        flags = aid_kernel(tick, x, acfg, acnt, field, frame, baro, mag, gm, noise_b,
                           noise_m, noise_g, q_t, q, last)
    now_us = tick * 1_000_000 // rate
    predict_kernel(nom, imu[_GYRO:_GYRO + 3], imu[_ACCEL:_ACCEL + 3], imu_dt, g, acc, est,
                   p_mat, enoise, hist_t, hist, count, now_us)
    n, ax, ay = accumulate(wsums, imu[_ACCEL], imu[_ACCEL + 1], sens_i[SENS_WIND_EVERY])
    if n:
        wx, wp, bias_ref, prm, innov, ratio, counts = ekf[_E_WX:_E_ACFG]
        wind_step(wx, wp, nom, p_mat, bias_ref, ax, ay, n * imu_dt, prm, innov, ratio,
                  counts)
    if flags:
        acnt, field, baro, mag, last = ekf[_E_ACNT], ekf[_E_FIELD], ekf[_E_BARO], \
            ekf[_E_MAG], ekf[_E_LAST]
        dx, stat, rejected, gps_t, fprm, recv, est_frame, home_alt = ekf[_E_DX:_E_END]
        fuse_aiding(flags, now_us, baro, mag, last, home_alt[0], est_frame, p_mat, dx, nom,
                    hist, hist_t, stat, rejected, gps_t, fprm, field, recv,
                    acnt[AIDN.delivered])


@njit
def _segment_kernel(n, tick0, owed, partial, next_ticks, x0, prev, out, plant_p, env,
                    att_out, thrust_n, torque_frd_nm, singular, active, armed, saturated,
                    bconst, current_a, remaining, watch, sens_until, prev_in, sp, pos_on,
                    xy_gain, pos_dt, q_target, log,
                    rowtab, runs, dt, quat_args, lqr_args, scratch, sing_at, idle_rad_s, mix_m,
                    mix_a, lo, hi, mix_out, rotor_cmd, k_drag, batt_every, batt_dt, cells,
                    sens_row, rate, imu_dt, g, ekf, sens_i, ekf_count, quat_pos, lqr_pos, xy, bufs):
    """``Simulation`` ticks from ``tick0`` (the scheduler's tick now), as
    ``Simulation.tick`` runs them:

    - ``owed``: first the end of tick ``tick0 - 1`` (whose rows ran in Python): the plant
      step, the battery, the stop condition;
    - ``n`` whole ticks: the rows of the table (``rowtab`` rows: kind, next_tick (from
      ``next_ticks``, the tasks' now, and left as the tasks' are to be), interval; each
      run counted in ``runs``, the scheduler's ``compiled_runs``), the plant step, the
      battery every ``batt_every`` ticks, the stop condition;
    - ``partial``: then the rows of tick ``tick0 + n`` before its first due Python row
      (the caller runs the rest, and owes its end).

    With the EKF, row ``sens_row`` is ROW_EKF (:func:`_ekf_row` on ``ekf``'s arrays (a
    ``bundle`` of EKF_ARRAYS, sim/_jit.py), ``sens_i`` and ``ekf_count``, on the state and
    the one before it: ``prev_in`` until the first plant step here; None without the EKF)
    up to tick ``sens_until``, Python's from there; the attitude law then flies on the
    EKF's estimate (``ekf``'s ``est``) instead of the state.

    The law flying is the one whose arguments are not None (``quat_args`` and
    ``quat_pos`` or ``lqr_args`` and ``lqr_pos``: a version of the kernel per law).

    The position row (ROW_POSITION, while ``pos_on``) flies the law's position kernel
    on ``sp`` (the setpoint's fields, Setpoint.kernel_fields' order) and the estimate,
    with the EKF first the horizontal integral (``xy``: XYIntegral's state and its
    setpoint's arrays; ``xy_gain`` > 0, a step of ``pos_dt``); a refused setpoint (the
    law's code < 0, the integral's step undone) is Python's from that row on (its
    STATUSTEXT and hold). The flight log's row (ROW_LOG) writes ``log``'s rows
    (``(buffer, byte offset, rows, row size, max thrust, CTRL_TYPE, main mode, sub mode,
    landed state, output singular)``: that many of its next runs write a row, Python's
    from the next; -1: none writes) with the output held (``q_target``: its attitude
    target until the attitude row runs here).

    ``bufs`` is the caller's scratch (two states, the plant step's work array, the
    integral's 4 values): the kernel allocates nothing. ``out`` gets the state reached,
    ``prev`` the state the last plant step started from,
    ``att_out`` the last attitude run's output. Returns ``(whole ticks done, status,
    first Python row of the partial tick or -1, attitude ran (ATT_*), saturated,
    current_a, remaining)``; status DONE, BEFORE_SINGULAR (stopped before an attitude run whose
    singularity flag changes: the Python path reports it), WATCH (the stop condition
    holds), PYTHON_ROWS (the partial tick's Python rows are due; also at a whole tick
    where the EKF row ran and the singularity flag changes: the rows from the attitude
    row on are Python's) or a plant error code.
    """
    # the arrays here are the caller's, alive beyond the call: none counted (borrowed;
    # the arguments numba prunes branches on, ``is None``, keep their names: sens_i and
    # ekf_count, None without the EKF, are only passed on in such a branch)
    x0, prev, out, plant_p, env, att_out, torque_frd_nm, watch, sp, q_target, log, \
        rowtab, runs, scratch, mix_m, mix_a, lo, hi, mix_out, rotor_cmd, sens_i, \
        ekf_count, xy, bufs = borrowed((
            x0, prev, out, plant_p, env, att_out, torque_frd_nm, watch, sp, q_target, log,
            rowtab, runs, scratch, mix_m, mix_a, lo, hi, mix_out, rotor_cmd, sens_i,
            ekf_count, xy, bufs))
    quat_args_b, lqr_args_b, quat_pos_b, lqr_pos_b = borrowed((
        quat_args, lqr_args, quat_pos, lqr_pos))
    rows = rowtab.shape[1]
    kinds, next_tick, interval = rowtab[0], rowtab[1], rowtab[2]
    for r in range(rows):
        next_tick[r] = next_ticks[r]
    att_out[0] = thrust_n
    for i in range(3):
        att_out[1 + i] = torque_frd_nm[i]
    for i in range(4):
        att_out[4 + i] = q_target[i]
    att_ran = 0
    log_buf, log_at, log_left, log_size, max_thrust_n, ctrl, main, sub, landed, \
        out_singular = log
    # the caller's scratch: the two states a tick steps between, the plant step's
    # (_finish) and the integral's state before a step (a refusal undoes it)
    a, b, work, xy_old = bufs
    a[:] = x0
    x_prev = borrowed(prev_in)  # the state one tick before a (the IMU's delta velocity)
    # ``ekf is None`` (an ideal-estimator flight) is decided when numba compiles: the
    # branches on it are pruned, and that flight's version of the kernel takes no EKF
    # bundle
    if ekf is None:
        est = x0  # (never read: no EKF row)
    else:  # (a bundle, sim/_jit.py: its arrays unboxed once, when it was made)
        ekf_b = borrowed(ekf.arrays)
        est = ekf_b[_E_EST]  # the EKF's estimate (when it flies)
    if owed:
        status, current_a, remaining = _finish(
            tick0 - 1, a, b, prev, rotor_cmd, dt, plant_p, env, armed, k_drag, batt_every,
            batt_dt, cells, bconst, current_a, remaining, watch, work)
        if status > 0:
            out[:] = a
            return 0, status, -1, att_ran, saturated, current_a, remaining
        a, b = b, a
        x_prev = prev
        if status == WATCH:
            out[:] = a
            return 0, status, -1, att_ran, saturated, current_a, remaining
    last = n + 1 if partial else n
    for k in range(last):
        tick = tick0 + k
        first_py = rows  # the first due Python row
        att_row = -1
        for r in range(rows):
            if tick >= next_tick[r]:
                # (a quiet row is Python's at the partial tick: its quiet time ends there)
                kind = kinds[r]
                if kind == ROW_PYTHON or (k == n and kind == ROW_QUIET) or \
                        (kind == ROW_EKF and tick >= sens_until) or \
                        (kind == ROW_POSITION and not pos_on) or \
                        (kind == ROW_LOG and log_left == 0):
                    first_py = r
                    break
                if kind == ROW_ATTITUDE and att_row < 0:
                    att_row = r
        if k < n and first_py < rows:  # cannot happen: the caller stops before it
            out[:] = a
            return k, BEFORE_PYTHON, -1, att_ran, saturated, current_a, remaining
        ekf_ran = 0 <= sens_row < first_py and tick >= next_tick[sens_row] and \
            kinds[sens_row] == ROW_EKF
        if ekf_ran and ekf is not None:  # the sensors row comes first (the law flies on
            # its estimate)
            _ekf_row(tick, rate, a, x_prev, plant_p, env, imu_dt, g, ekf_b, sens_i,
                     ekf_count)
        if att_row >= 0 and active:
            e = est if sens_row >= 0 and kinds[sens_row] == ROW_EKF else a
            # (one of the two is None: numba prunes its branch when it compiles, and a
            # branch on None only)
            if quat_args is not None:
                _quat_attitude(e, *quat_args_b, scratch)
            if lqr_args is not None:
                _lqr_attitude(e, *lqr_args_b, scratch)
            if sing_at >= 0 and (scratch[sing_at] > 0.5) != singular:
                # the Python path says so (a STATUSTEXT): from the attitude row on
                if not ekf_ran:
                    out[:] = a
                    return k, BEFORE_SINGULAR, -1, att_ran, saturated, current_a, remaining
                first_py = att_row  # (the EKF row ran: its run is counted below)
        for r in range(first_py):
            if tick >= next_tick[r]:
                kind = kinds[r]
                if kind == ROW_ATTITUDE:
                    if active:
                        for i in range(scratch.shape[0]):
                            att_out[i] = scratch[i]
                        att_ran = ATT_SINGULAR if sing_at >= 0 and scratch[sing_at] > 0.5 \
                            else ATT_RAN
                        out_singular = att_ran == ATT_SINGULAR
                elif kind == ROW_MOTORS:
                    if not armed:
                        for i in range(4):
                            rotor_cmd[i] = 0.0
                        saturated = False
                    elif not active:
                        for i in range(4):
                            rotor_cmd[i] = idle_rad_s
                        saturated = False
                    else:
                        saturated = mix_kernel(att_out[0], att_out[1], att_out[2], att_out[3],
                                               mix_m, mix_a, lo, hi, rotor_cmd, mix_out) != 0
                elif kind == ROW_POSITION:
                    if active:
                        e = est if sens_row >= 0 and kinds[sens_row] == ROW_EKF else a
                        p_pos, p_vel, p_acc, p_yaw, p_yaw_rate, p_q, p_thrust, p_rate = sp
                        xy_state, f_pos, f_vel, f_acc, f_q, f_rate = xy
                        if ekf is not None and xy_gain > 0.0:
                            for i in range(4):
                                xy_old[i] = xy_state[i]
                            if _xy_apply(p_pos, p_vel, p_acc, p_thrust, e[_POS:_POS + 3],
                                         xy_gain, pos_dt, saturated, xy_state, f_pos, f_vel,
                                         f_acc):  # (XYIntegral.apply's setpoint: its own)
                                p_pos, p_vel, p_acc, p_q, p_thrust, p_rate = \
                                    f_pos, f_vel, f_acc, f_q, np.nan, f_rate
                        code = 0  # (one of the two is None: as the attitude row's)
                        if quat_pos is not None:
                            code = _quat_position(e, p_pos, p_vel, p_acc, p_yaw, p_yaw_rate, p_q,
                                                  p_thrust, p_rate, *quat_pos_b)
                        if lqr_pos is not None:
                            code = _lqr_position(e, p_pos, p_vel, p_acc, p_yaw, p_yaw_rate, p_q,
                                                 p_thrust, p_rate, *lqr_pos_b)
                        if code < 0:  # refused: Python's from here (nothing changed)
                            if ekf is not None and xy_gain > 0.0:
                                for i in range(4):
                                    xy_state[i] = xy_old[i]
                            first_py = r
                            break
                elif kind == ROW_LOG:
                    if log_left > 0:
                        _ulog_row(log_buf, log_at, tick * 1_000_000 // rate, a, sp[0], sp[1],
                                  sp[2], sp[3], att_out[4:8], att_out[0], max_thrust_n,
                                  att_out[1:4], rotor_cmd, ctrl, int(out_singular),
                                  int(saturated), 1, main, sub, landed)
                        log_at += log_size
                        log_left -= 1
                runs[r] += 1
                next_tick[r] = tick + interval[r]
        if k == n or first_py < rows:  # the partial tick: its rows from first_py on are
            # Python's, except the due rows nobody owns: nothing runs in them, so running
            # them before the Python rows is the same tick, and the Python path skips
            # them (not due any more); ~1 µs of Python per call for the link's three rows
            # of a flight without a link (their calls, timer reads and samples)
            for r in range(first_py + 1, rows):
                if kinds[r] == ROW_NOOP and tick >= next_tick[r]:
                    runs[r] += 1
                    next_tick[r] = tick + interval[r]
            out[:] = a
            return k, PYTHON_ROWS, first_py, att_ran, saturated, current_a, remaining
        status, current_a, remaining = _finish(
            tick, a, b, prev, rotor_cmd, dt, plant_p, env, armed, k_drag, batt_every,
            batt_dt, cells, bconst, current_a, remaining, watch, work)
        if status > 0:
            out[:] = a
            return k + 1, status, -1, att_ran, saturated, current_a, remaining
        a, b = b, a
        x_prev = prev
        if status == WATCH:
            out[:] = a
            return k + 1, status, -1, att_ran, saturated, current_a, remaining
    out[:] = a
    return n, DONE, -1, att_ran, saturated, current_a, remaining


def _position_args(controller) -> tuple | None:
    """The arguments of the law's position kernel after the setpoint's fields, when the
    segment can call it: a known law's, whose attitude kernel is the same law's (the
    kernel's version per law calls both)."""
    att = getattr(controller, "attitude_kernel", None)
    pos = getattr(controller, "position_kernel", None)
    if att is None or pos is None:
        return None
    kernel, args = pos()
    law = POSITION_LAWS.get(kernel)
    return args if law is not None and law == LAWS.get(att()[0]) else None


_NO_WATCH = np.zeros(3)
_NO_FRAME = np.zeros(12)  # an estimator's geodesy without a frame array (no GPS fused here)
#: :func:`_segment_kernel`'s arguments by name, in its order: those :meth:`CompiledSegment.run`
#: passes on each call (up to ``prev_in``), then those that stay until the rows, the law or
#: the estimator change (from ``rowtab``: ``CompiledSegment._const``, built by
#: ``_refresh_kinds``, passed as ``*const``: no per-call slot writes)
ARGS = tuple(inspect.signature(getattr(_segment_kernel, "py_func", _segment_kernel)).parameters)
#: each argument's position, by name (``ARG.plant_p``)
ARG = SimpleNamespace(**{name: i for i, name in enumerate(ARGS)})
CONST_ARGS = ARGS[ARG.rowtab:]
#: the state one tick earlier for the EKF row's IMU before any (the ideal estimator's
#: version of the kernel gets None)
_NO_PREV = np.zeros(0)  # "no state one tick earlier": the IMU's specific force (sim/sensors.py)

#: the compiled kernel for each key of :meth:`CompiledSegment._call`, shared by every
#: segment of the process (looking it up through the dispatcher costs ~0.5 ms: per
#: flight, 1-2 % of a 10 s one)
_ENTRIES: dict = {}


class CompiledSegment:
    """Runs a Simulation's kernel-only ticks in one call (module docstring).

    ``sim`` is the :class:`fc.runner.Simulation`; the segment reads its objects afresh on
    every call (the rows' kinds are recomputed whenever a row's function, the estimator
    or the law changed), so nothing here must be told when they change.
    """

    #: the battery runs every this many ticks (Simulation.tick)
    BATTERY_EVERY = 10

    def __init__(self, sim, idle_fn):
        self.sim = sim
        self._idle = idle_fn
        rows = len(sim.scheduler.tasks)
        #: per row: kind, next_tick, interval (the runs: Scheduler.compiled_runs)
        self.rowtab = np.zeros((3, rows), dtype=np.int64)
        self._next_ticks = self.rowtab[1]  # (the view the write-back reads)
        self._intervals = -1  # Scheduler.intervals_version of rowtab[2]
        self._batt_key: tuple = ()
        self._batt_const: tuple = ()
        self.att_out = np.zeros(9)
        #: the kernel's scratch (``bufs``: its two states, the plant step's, the integral's)
        self._bufs = (np.zeros(_N), np.zeros(_N), np.zeros((8, N_RIGID)), np.zeros(4))
        self._scratch = {size: np.zeros(size) for size in range(1, 10)}
        self._k_drag = float(sim._k_drag)
        self._batt_dt = float(self.BATTERY_EVERY * sim.dt_s)
        self._cells = int(sim.battery.cells)
        self._kinds_key: tuple | None = None
        self._python_rows: list = []
        self._sens_row = -1  # the sensors row when it is compiled (ROW_TRUTH or ROW_EKF)
        self._ekf = None  # the EkfEstimator whose row is compiled (ROW_EKF)
        self._no_frame = False  # its geodesy has no frame array
        self._sens_i = np.zeros(3, dtype=np.int64)  # the kernel's sens_i (SENS_*)
        self._sens_now = [0, False, 0]  # what it holds, in Python (written on a change)
        self._quiet_rows: list = []
        self._pos_task = None  # the position row's task when it is compiled (ROW_POSITION)
        self._pos_row = -1  # (its row)
        self._log = None  # (task, row, recorder) of the flight log's row (ROW_LOG)
        #: the compiled rows' (task, row) (their next ticks written back)
        self._back: list = []
        #: _segment_kernel's constant arguments (CONST_ARGS), set by _refresh_kinds
        self._const: tuple = ()
        #: the last call's compiled kernel, and the plant parameter array it was keyed on
        self._entry, self._entry_plant = None, None
        self._out: np.ndarray | None = None  # the state the last call left
        self._env: np.ndarray | None = None  # the environment it checked

    def _kind(self, task, fc) -> int:
        fn = task.fn
        if fn is self._idle:
            return ROW_NOOP
        name = task.spec.name
        if name == "sensors" and fn == fc.task_sensors:
            est, sim = fc.estimator, self.sim
            if sim.sensors is None and getattr(est, "name", None) == "truth" and \
                    est.source == sim._sensor:
                return ROW_TRUTH
            if sim.sensors is not None and type(est) is EkfEstimator and \
                    est.sensors is sim.sensors and fc.scheduler is not None:
                return ROW_EKF
        elif name == "attitude" and fn == fc.task_attitude:
            kernel = getattr(fc.controller, "attitude_kernel", None)
            if kernel is not None and kernel()[0] in LAWS:
                return ROW_ATTITUDE
        elif name == "motors" and fn == fc.task_motors:
            if getattr(fc, "direct_rotor_cmd", None) is None:  # no direct rotor path
                return ROW_MOTORS
        elif name == "position" and fn == fc.task_position:
            if _position_args(fc.controller) is not None:
                return ROW_POSITION
        owner = getattr(fn, "__self__", None)
        if name == "flight_log" and getattr(fn, "__name__", None) == "task_flight_log" and \
                callable(getattr(owner, "kernel_rows", None)):
            return ROW_LOG
        if getattr(fn, "__name__", None) == "task_" + name and \
                callable(getattr(owner, name + "_idle_until_us", None)):
            return ROW_QUIET
        return ROW_PYTHON

    def _refresh_kinds(self, tasks, fc) -> None:
        key = (Task.fn_version, fc.estimator, fc.controller, self.sim.sensors,
               getattr(fc, "direct_rotor_cmd", None) is None, fc.mixer, fc.rotor_cmd_rad_s,
               fc.idle_rad_s)
        kinds = [self._kind(task, fc) for task in tasks]
        self.rowtab[0] = kinds
        self._python_rows = [t for t, kind in zip(tasks, kinds, strict=True) if kind == ROW_PYTHON]
        sens = ROW_TRUTH if ROW_TRUTH in kinds else ROW_EKF
        self._sens_row = kinds.index(sens) if sens in kinds else -1
        self._ekf = fc.estimator if sens in kinds and sens == ROW_EKF else None
        self._quiet_rows = [(t, getattr(t.fn.__self__, t.spec.name + "_idle_until_us"))
                            for t, kind in zip(tasks, kinds, strict=True) if kind == ROW_QUIET]
        self._back = [(t, r) for r, (t, kind) in enumerate(zip(tasks, kinds, strict=True))
                      if kind != ROW_PYTHON]
        self._pos_row = kinds.index(ROW_POSITION) if ROW_POSITION in kinds else -1
        self._pos_task = tasks[self._pos_row] if self._pos_row >= 0 else None
        self._log = None
        if ROW_LOG in kinds:
            r = kinds.index(ROW_LOG)
            self._log = (tasks[r], r, tasks[r].fn.__self__)
        # the kernel's arguments that stay until the rows, the law or the estimator change
        controller, mixer, sim = fc.controller, fc.mixer, self.sim
        kernel, args = controller.attitude_kernel() if \
            hasattr(controller, "attitude_kernel") else (None, ())
        law = LAWS.get(kernel, LAW_QUAT)  # (no compiled attitude row if not a known one)
        c = {"rowtab": self.rowtab, "runs": sim.scheduler.compiled_runs,
             "dt": float(sim.dt_s)}
        pos_args = _position_args(controller)
        if law == LAW_LQR:
            c["quat_args"], c["lqr_args"] = None, args
            c["quat_pos"], c["lqr_pos"] = None, pos_args or _IDLE_LQR_POS
        else:
            c["quat_args"] = args if kernel is not None else _IDLE_QUAT_ARGS
            c["lqr_args"] = None
            c["quat_pos"], c["lqr_pos"] = pos_args or _IDLE_QUAT_POS, None
        xy = fc.xy_integral
        f = xy._flown
        c["xy"] = (xy._state, f.pos_ned_m, f.vel_ned_m_s, f.acc_ned_m_s2, f.q_att,
                   f.rate_frd_rad_s)
        c["scratch"] = self._scratch[getattr(controller, "ATTITUDE_OUT", 9)]
        c["bufs"] = self._bufs
        c["sing_at"] = int(getattr(controller, "SINGULAR_AT", -1))
        c["idle_rad_s"] = float(fc.idle_rad_s)
        c["mix_m"], c["mix_a"] = mixer.inverse, mixer.allocation
        c["lo"], c["hi"], c["mix_out"] = mixer.lo, mixer.hi, mixer._out
        c["rotor_cmd"], c["k_drag"] = fc.rotor_cmd_rad_s, self._k_drag
        c["batt_every"], c["batt_dt"] = self.BATTERY_EVERY, self._batt_dt
        c["cells"] = self._cells
        c["sens_row"] = self._sens_row if self._ekf is not None else -1
        c["rate"] = int(sim.base_rate_hz)
        est = self._ekf
        if est is None:  # (the kernel's version without the EKF: _segment_kernel)
            c["imu_dt"], c["g"] = 0.0, 0.0
            c["ekf"], c["sens_i"], c["ekf_count"] = None, None, None
        else:
            ekf, sensors = est.ekf, sim.sensors
            c["imu_dt"], c["g"] = float(ekf.imu_dt), float(ekf.g)
            c["sens_i"], c["ekf_count"] = self._sens_i, ekf.count
            # the same arrays until the sensors or the estimator change (each owner
            # allocates them once and works in place, the IMU's noise block included):
            # the tuple once here, not per call
            c["ekf"] = sensors.imu_kernel_arrays() + (
                ekf.nom, ekf.acc, ekf.out, ekf.P, ekf.noise, ekf._hist_t, ekf._hist) + \
                est.wind.kernel_arrays() + sensors.aid_kernel_arrays() + \
                (ekf.dx, ekf.status, ekf.rejected_n, ekf.gps_t, ekf.fprm, est.received,
                 getattr(est.geo, "frame", _NO_FRAME), np.array([float(est.home_alt_m)]))
            self._no_frame = not hasattr(est.geo, "frame")
            if len(c["ekf"]) != _E_END:
                raise RuntimeError("the EKF row's arrays are not EKF_ARRAYS (fc/segment.py)")
            c["ekf"] = bundle(c["ekf"])
        self._const = tuple(c[name] for name in CONST_ARGS)
        self._kinds_key = key
        self._entry_plant = None  # (the EKF may fly now, or not: _call looks again)

    def _samples(self, sensors, aid: bool) -> int:
        """The sensors' samples from now a segment may take (with the aiding sensors,
        or the IMU's alone)."""
        if not aid:
            return sensors.imu_only_samples()
        samples = sensors.kernel_samples()
        if self._no_frame:  # (a geodesy without a frame: no GPS fused here)
            samples = min(samples, sensors.next_delivery_tick() - sensors.tick)
        return samples

    def _battery_constants(self, battery) -> tuple:
        key = (battery.drain_s, battery.min_remaining)  # what parameters change
        if key != self._batt_key:
            self._batt_const, self._batt_key = battery.constants(), key
        return self._batt_const

    def _call(self, args: tuple):
        """The kernel on ``args`` (all of them, the constant ones last), when the last
        call's compiled overload may not be the one (:meth:`run` calls that straight
        while the plant's parameter array is the one it was keyed on): through numba's
        dispatcher the first time for a law, then straight to the compiled overload it
        chose (the dispatcher types its ~50 arguments on every call, a few µs: as much as
        the kernels of a tick). Every argument's type is fixed by :meth:`run` except
        whether the plant's parameters are read-only, whether the EKF flies, which law
        and the table's length (``next_ticks``): the key."""
        plant_p = args[ARG.plant_p]
        kernel = _segment_kernel
        if not hasattr(kernel, "get_overload"):  # QUADFC_NO_JIT: plain Python
            return kernel(*args)
        key = (plant_p.flags.writeable, args[ARG.ekf] is None, args[ARG.lqr_args] is None,
               len(args[ARG.next_ticks]))
        entry = _ENTRIES.get(key)
        if entry is not None:
            self._entry, self._entry_plant = entry, plant_p
        else:
            result = kernel(*args)
            try:
                sig = tuple(kernel.typeof_pyval(a) for a in args)
                _ENTRIES[key] = kernel.get_overload(sig)
            except Exception:  # noqa: BLE001 - numba internals moved: keep the dispatcher
                _ENTRIES[key] = kernel
            return result
        return entry(*args)

    def run(self, end_tick: int, watch: np.ndarray | None, owed: bool, partial: bool = True,
            lateness_ns: int = 0, period_ns: int | None = None,
            now: bool = False) -> int | None:
        """Run from now: the end of the previous tick if ``owed`` (its rows ran in Python),
        then the whole ticks up to the next one at which a row without a compiled form is
        due (or ``end_tick``, or the disturbances' next change), then (if ``partial``)
        that tick's rows before its first Python row. A paced loop passes the first
        tick's lateness and the wall period (Scheduler.account_segment: how the ticks'
        lateness is counted). Returns that row's index (the caller runs the rest
        of the tick, ``Simulation._rows``, and then owes its end), -1 when it stopped at
        a whole tick, or None when it ran nothing (the caller finishes what it owes and
        ticks in Python): also when no whole tick is free of Python rows, where the
        call would cost more than the kernels it saves, unless ``now`` or the EKF's row is
        compiled: then the current tick's rows before its first Python row run even with
        no whole tick before it (a paced wake-up's first tick, whose Python rows the loop
        runs after its wait: its cold caches make its sensors, attitude and motors rows
        cost more in Python than the call; with the EKF, the sensors row and the plant
        step in Python cost ~4x the call: a stream due the tick after a Python one, e.g.
        phased so by a SET_MESSAGE_INTERVAL, made every such tick a whole Python tick).

        (This is the Python of every segment, ~100 per second of a headless flight: it
        reads each object once into a local and passes the kernel's per-call arguments
        positionally, the constant ones as one tuple.)"""
        sim = self.sim
        sch = sim.scheduler
        timer = sch.timer_ns
        t_start = timer()
        fc = sim.fc
        tick0 = sch.tick
        tasks = sch.tasks
        # whether anything the rows' kinds and the kernel's constant arguments are read
        # from changed since _refresh_kinds: a row's function (Task.fn_version), the
        # estimator, the law, the sensors, the direct rotor path, the mixer, the rotor
        # command array, the idle speed. Identity checks, short-circuited, here rather
        # than in a method (~0.15 µs a call): ~0.3 µs, where a tuple of every row's
        # function compared was ~1.4 µs
        key = self._kinds_key
        if key is None or key[0] != Task.fn_version or key[1] is not fc.estimator or \
                key[2] is not fc.controller or key[3] is not sim.sensors or \
                key[4] != (getattr(fc, "direct_rotor_cmd", None) is None) or \
                key[5] is not fc.mixer or key[6] is not fc.rotor_cmd_rad_s or \
                key[7] != fc.idle_rad_s:
            self._refresh_kinds(tasks, fc)
        stop = end_tick
        for task in self._python_rows:
            if task.next_tick < stop:
                stop = task.next_tick
        # (a tick's rows before its first Python one are worth a call on their own)
        part_ok = now or self._ekf is not None
        if stop < tick0 or (stop == tick0 and not part_ok):  # (a Python row due now:
            return None  # nothing to compile, asked nothing more)
        for task, idle_until_us in self._quiet_rows:
            if now and task.next_tick <= tick0:  # due now: Python's at this tick, unasked
                stop = tick0  # (the receive row of a wake-up's first tick polls then)
                continue
            # the first tick at or after the owner's time [whole µs], the row Python's
            # from there: the tick whose time (fc.time_us, tick * 10^6 // rate, what the
            # owner compares) first reaches it. (Rounded down, an off-grid time, e.g. a
            # 30 Hz stream's, made a tick of a no-op before it and a tick of Python rows
            # from the first: each tick after a Python one runs whole in Python.)
            quiet = first_tick_at(int(min(idle_until_us(), _NEVER)), sch.base_rate_hz)
            if quiet < stop:
                stop = max(quiet, task.next_tick)
        dist = sim.disturbances
        if dist.active and dist.next_tick < stop:
            stop = dist.next_tick
        est = self._ekf
        # the position row: compiled unless an offboard input takes it (its Python
        # handles rotor commands and the offboard setpoint) or the integral, off on the
        # EKF now, still holds a state (its Python zeroes it)
        pos_on, xy_gain, pos_dt = False, 0.0, 0.0
        pos_task = self._pos_task
        if pos_task is not None:
            if est is not None:  # (the store's read-only view: no method call per name)
                values = fc.params.values
                xy_gain, pos_dt = float(values["FC_XY_POS_I"]), 1.0 / values["FC_POS_RATE"]
            pos_on = fc.offboard_rotor_cmd is None and fc.direct_rotor_cmd is None and \
                not (fc.px4_mode == OFFBOARD and fc.offboard_sp is not None) and \
                (est is None or xy_gain > 0.0 or not fc.xy_integral._held) and \
                (est is not None or getattr(fc.estimator, "ekf", None) is None)
            if not pos_on and pos_task.next_tick < stop:
                stop = pos_task.next_tick
        log = _NO_LOG
        log_spec = self._log
        if log_spec is not None:  # the flight log's next runs: compiled up to its
            log_task, log_row, recorder = log_spec  # next Python one
            rows_left = recorder.kernel_rows()
            if rows_left >= 0:
                py_at = log_task.next_tick + rows_left * log_task.interval_ticks
                if py_at < stop:
                    stop = py_at
                if rows_left:
                    main, sub = fc.px4_mode
                    log = (recorder._buf, recorder._at, rows_left, recorder._row_size,
                           float(fc.max_thrust_n), int(fc.params.values["CTRL_TYPE"]), int(main),
                           int(sub), int(fc.landed_state), bool(fc.output.singular))
            else:
                log = _LOG_NOOP
        sens_until = 0
        if est is not None and stop >= tick0:  # the EKF row: Python's from the first
            if est.ekf.aligned:                  # sample that needs more
                sensors = sim.sensors
                # the aiding sensors' ticks too, but with a failure injected or a sensor
                # blocked (Python's)
                aid = not sensors.failures and not est.blocked
                samples = self._samples(sensors, aid)
                if samples == 0 and sensors.draw_used_blocks():  # a noise block used up:
                    samples = self._samples(sensors, aid)  # its next drawn here, else the
                    # sample that needs it made a whole Python tick of the rows from the
                    # sensors on every 2 s (the IMU's block), the EKF's fusions included
                if aid != self._sens_now[SENS_AID]:  # (sens_i written only on a change:
                    self._sens_i[SENS_AID] = self._sens_now[SENS_AID] = aid  # ~0.1 µs each)
                wind = est.wind
                before = wind.samples_before_step()
                wind_every = _NEVER  # (no wind step in the samples: the kernel never steps)
                if before < samples:  # a wind step in them: the kernel's, or the end
                    if wind.compiled_step() is None:
                        samples = before
                    else:
                        wind_every = wind.every
                sens_until = tick0 + samples
                if wind_every != self._sens_now[SENS_WIND_EVERY]:
                    self._sens_i[SENS_WIND_EVERY] = wind_every
                    self._sens_now[SENS_WIND_EVERY] = wind_every
            else:
                sens_until = tick0
            if sens_until < stop:
                stop = sens_until
        n = int(stop - tick0)
        if n < (0 if part_ok else 1):  # (else a call pays for itself only with a whole
            return None  # tick in it)
        # the tick that stops it is flown, in part; not one whose sample needs a noise
        # block drawn (the next call draws it and goes on: draw_used_blocks)
        partial = partial and stop < end_tick and \
            not (stop == sens_until and est is not None and est.ekf.aligned and
                 sens_until == sim.sensors.next_draw_tick())
        state, env = sim.state, sim.env
        # (the state this segment left, on the environment it checked, is one: the check
        # only for a state the Python path made, or a new environment)
        if (state is not self._out or env is not self._env) and \
                not (type(state) is np.ndarray and state.dtype == np.float64 and
                     state.shape == (_N,) and state.flags.c_contiguous and
                     type(env) is np.ndarray and env.dtype == np.float64 and
                     env.ndim == 1 and env.flags.c_contiguous):
            return None  # nothing to do, or an unusual array: the Python path coerces it
        # (the kernel copies them to rowtab: a tuple is unboxed in ~0.1 µs, an assignment
        # of a list to the array row was ~0.4 µs)
        next_ticks = tuple([t.next_tick for t in tasks])
        if sch.intervals_version != self._intervals:
            self.rowtab[2] = [t.interval_ticks for t in tasks]
            self._intervals = sch.intervals_version
        output = fc.output
        battery = sim.battery
        sp = fc.setpoint  # (Setpoint.kernel_fields, its scalars made floats: a field set
        # after construction may be a numpy scalar or an int, another kernel type)
        sp_fields = (sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, float(sp.yaw_rad),
                     float(sp.yaw_rate_rad_s), sp.q_att, float(sp.thrust_n), sp.rate_frd_rad_s)
        runs = sch.compiled_runs
        log_runs = runs.item(log_spec[1]) if log[2] > 0 else 0
        # (with the EKF the integral steps in each run while the laws fly)
        xy_steps = pos_on and xy_gain > 0.0 and fc.controller_active
        pos_runs = runs.item(self._pos_row) if xy_steps else 0
        prev, out = np.empty(_N), np.empty(_N)
        if est is not None:
            sensors = sim.sensors
            prev_state = sim._prev_state
            prev_in = _NO_PREV if prev_state is None else prev_state
            sens_i, sens_now = self._sens_i, self._sens_now
            row0 = sensors._row
            if row0 != sens_now[SENS_ROW]:  # (the row the last call left, unless Python
                sens_i[SENS_ROW] = sens_now[SENS_ROW] = row0  # sampled since)
        else:  # (None: the version without the EKF does not unbox an array it never reads)
            prev_in = None
        plant_p = sim.plant._params
        att_out = self.att_out
        args = (n, tick0, owed, partial, next_ticks, state, prev, out, plant_p, env, att_out,
                float(output.thrust_n), output.torque_frd_nm,
                bool(getattr(fc.controller, "singular", False)), bool(fc.controller_active),
                bool(fc.armed), bool(fc.saturated), self._battery_constants(battery),
                float(battery.current_a), float(battery.remaining),
                _NO_WATCH if watch is None else watch, sens_until, prev_in, sp_fields, pos_on,
                xy_gain, pos_dt, output.q_target, log)
        if plant_p is self._entry_plant:  # the overload the key's parts chose last (~0.3 µs)
            done, status, py_row, att_ran, saturated, current_a, remaining = \
                self._entry(*args, *self._const)
        else:
            done, status, py_row, att_ran, saturated, current_a, remaining = \
                self._call(args + self._const)
        stepped = owed or done  # a plant step ran
        if not (stepped or py_row >= 0):
            return None  # stopped before its first tick (a singularity change)
        # leave what the Python path would have left: the compiled rows' next ticks (their
        # runs the kernel counted in Scheduler.compiled_runs; a row that did not run
        # gets the tick it had)
        nxt = self._next_ticks.tolist()
        for task, r in self._back:
            task.next_tick = nxt[r]
        if stepped:
            sim._prev_state = prev
        if log[2] > 0:  # the rows the kernel wrote
            log_spec[2].kernel_rows_done(runs.item(log_spec[1]) - log_runs)
        if xy_steps and runs.item(self._pos_row) > pos_runs:
            fc.xy_integral._held = True  # (as XYIntegral.apply: it stepped)
        sim.state = self._out = out
        self._env = env
        sens = self._sens_row  # the sensors row, when it is compiled (else Python's)
        last = -1  # the tick of its last run here
        if 0 <= sens < py_row:  # it ran at the partial tick: on the state reached
            last = tick0 + done
        elif sens >= 0 and done:  # its last run was at the last whole tick
            last = tick0 + done - 1
        if last >= 0:
            fc.time_us = last * 1_000_000 // sch.base_rate_hz
            if est is None:
                fc.est = out if last == tick0 + done else prev
            else:  # the sensors' and filters' counters as their Python methods leave them
                sens_now[SENS_ROW] = row = int(sens_i[SENS_ROW])
                sensors.kernel_done(row - row0, row, sens_now[SENS_AID])
                est.ekf.time_us = fc.time_us
                fc.est = est.out
        if att_ran:  # the output keeps views of att_out: the next call gets a fresh one
            fc.output = ControlOutput(att_out.item(0), att_out[1:4], att_out[4:8],
                                      att_ran == ATT_SINGULAR)
            self.att_out = np.empty(9)
        fc.saturated = saturated
        battery.current_a, battery.remaining = current_a, remaining
        sch.account_segment(done, timer() - t_start, lateness_ns, period_ns)
        if status > 0:
            _raise("Quadrotor.step", int(status))
        return py_row
