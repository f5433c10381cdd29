"""The flight loop's compiled segment: the ticks where only kernels are due, in one call.

The task table (fc/tasks.py) stays the one definition of what runs when; this module only
runs some of its ticks faster. Most base ticks of a flight run nothing but kernels: the
sensors row with the ideal estimator (the estimate *is* the plant's state), the attitude
law (``_attitude_kernel`` of fc/control/quaternion.py or fc/control/lqr.py), the mixer
(``mix_kernel``, fc/mixer.py), a row nothing owns (no link, not recording), then the
plant's RK4 step (``_step_kernel``, sim/quadrotor.py) and every 10th tick the battery
(``rotor_power_w`` and ``drain``, sim/battery.py). In Python each of those ticks costs ~10 µs
of calls around ~2 µs of arithmetic.

When the next tick at which a row *without* a compiled form is due (position, setpoint
source, navigation, the link's rows, the flight log, ...) lies ``k`` ticks ahead,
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

import numpy as np

from fc.control.setpoint import ControlOutput
from fc.mixer import mix_kernel
from sim._jit import njit
from sim.battery import drain, rotor_power_w
from sim.layout import STATE
from sim.quadrotor import _raise, _step_kernel

#: what a row of the table does inside a segment
ROW_PYTHON = -1  # no compiled form: the segment ends before it is due
ROW_NOOP = 0  # nothing (a row nobody owns): counted as a run, as the Python path does
ROW_TRUTH = 1  # sensors with the ideal estimator: the estimate is the state (no work)
ROW_ATTITUDE = 2  # the law's attitude kernel, if the laws fly
ROW_MOTORS = 3  # the mixer kernel (armed and flying), idle or stopped rotors

#: why a segment ended (a positive status is the plant kernel's error code)
DONE, BEFORE_SINGULAR, WATCH, BEFORE_PYTHON = 0, -1, -2, -3

_DOWN = STATE.pos_ned_m + 2
_N = STATE.size


@njit
def _segment_kernel(n, tick0, rowtab, x0, prev, out, dt, plant_p, env,
                    att_kernel, att_args, scratch, att_out, thrust_n, torque_frd_nm, sing_at,
                    singular, active, armed, saturated, idle_rad_s, mix_m, mix_a, lo, hi,
                    mix_out, rotor_cmd, k_drag, batt_every, batt_dt, cells, bconst,
                    current_a, remaining, watch):
    """Up to ``n`` base ticks from ``tick0``: the rows of the table (``rowtab`` rows:
    kind, next_tick, interval, runs in this call), then the plant step, then the battery
    every ``batt_every`` ticks, as ``Simulation.tick`` does them. ``out`` gets the state
    after them, ``prev`` the state at the last tick's start (the estimate the rows read),
    ``att_out`` the last attitude run's output. Returns ``(ticks done, status, attitude
    ran, saturated, current_a, remaining)``."""
    rows = rowtab.shape[1]
    kinds, next_tick, interval, runs = rowtab[0], rowtab[1], rowtab[2], rowtab[3]
    for r in range(rows):
        runs[r] = 0
    att_out[0] = thrust_n
    for i in range(3):
        att_out[1 + i] = torque_frd_nm[i]
    att_ran = False
    a = x0.copy()
    b = np.empty(_N)
    for k in range(n):
        tick = tick0 + k
        att_due = False
        for r in range(rows):
            if tick >= next_tick[r]:
                if kinds[r] == ROW_PYTHON:
                    out[:] = a
                    return k, BEFORE_PYTHON, att_ran, saturated, current_a, remaining
                if kinds[r] == ROW_ATTITUDE:
                    att_due = True
        if att_due and active:
            att_kernel(a, *att_args, scratch)
            if sing_at >= 0 and (scratch[sing_at] > 0.5) != singular:
                out[:] = a  # the Python path says so (a STATUSTEXT)
                return k, BEFORE_SINGULAR, att_ran, saturated, current_a, remaining
        for r in range(rows):
            if tick >= next_tick[r]:
                kind = kinds[r]
                if kind == ROW_ATTITUDE:
                    if active:
                        for i in range(scratch.shape[0]):
                            att_out[i] = scratch[i]
                        att_ran = True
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
                runs[r] += 1
                next_tick[r] = tick + interval[r]
        prev[:] = a
        status = _step_kernel(a, rotor_cmd, dt, plant_p, env, b)
        if status != 0:
            out[:] = a
            return k + 1, status, att_ran, saturated, current_a, remaining
        a, b = b, a
        if (tick + 1) % batt_every == 0:
            current_a, remaining = drain(rotor_power_w(a, k_drag), armed, batt_dt, cells,
                                         bconst[0], bconst[1], bconst[2], bconst[3],
                                         bconst[4], bconst[5], bconst[6], remaining)
        if watch[0] > 0.5:  # the run's stop condition (fc.runner.Touchdown)
            z = a[_DOWN]
            if z < watch[2]:
                watch[1] = 1.0
            if watch[1] > 0.5 and z >= 0.0:
                out[:] = a
                return k + 1, WATCH, att_ran, saturated, current_a, remaining
    out[:] = a
    return n, DONE, att_ran, saturated, current_a, remaining


_NO_WATCH = np.zeros(3)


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
        #: per row: kind, next_tick, interval, runs in the last call
        self.rowtab = np.zeros((4, rows), dtype=np.int64)
        self._intervals: list[int] = []
        self.att_out = np.zeros(9)
        self._scratch = {size: np.zeros(size) for size in range(1, 10)}
        self._k_drag = float(sim._k_drag)
        self._batt_dt = float(self.BATTERY_EVERY * sim.dt_s)
        self._cells = int(sim.battery.cells)
        self._kinds_key: tuple | None = None
        self._python_rows: list = []
        self._entries: dict = {}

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
        elif name == "attitude" and fn == fc.task_attitude:
            if hasattr(fc.controller, "attitude_kernel"):
                return ROW_ATTITUDE
        elif name == "motors" and fn == fc.task_motors:
            if getattr(fc, "direct_rotor_cmd", None) is None:  # no direct rotor path
                return ROW_MOTORS
        return ROW_PYTHON

    def _refresh_kinds(self, tasks, fc) -> None:
        key = (tuple([t.fn for t in tasks]), fc.estimator, fc.controller, self.sim.sensors,
               getattr(fc, "direct_rotor_cmd", None))
        if key == self._kinds_key:
            return
        kinds = [self._kind(task, fc) for task in tasks]
        self.rowtab[0] = kinds
        self._python_rows = [t for t, kind in zip(tasks, kinds, strict=True) if kind == ROW_PYTHON]
        self._kinds_key = key

    def _call(self, args):
        """The kernel on ``args``: through numba's dispatcher the first time for a law,
        then straight to the compiled overload it chose (the dispatcher types a kernel
        passed as an argument in Python, ~5 µs a call, more than the ticks it saves).
        Every argument's type is fixed by :meth:`run` except the law's kernel and its
        arguments and whether the plant's parameters are read-only: the key."""
        kernel = _segment_kernel
        if not hasattr(kernel, "get_overload"):  # QUADFC_NO_JIT: plain Python
            return kernel(*args)
        key = (args[9], args[7].flags.writeable)
        entry = self._entries.get(key)
        if entry is None:
            result = kernel(*args)
            try:
                sig = tuple(kernel.typeof_pyval(a) for a in args)
                self._entries[key] = kernel.get_overload(sig)
            except Exception:  # noqa: BLE001 - numba internals moved: keep the dispatcher
                self._entries[key] = kernel
            return result
        return entry(*args)

    def run(self, end_tick: int, watch: np.ndarray | None = None) -> int:
        """Run the ticks from now up to (not including) the next one at which a row
        without a compiled form is due, ``end_tick`` or the disturbances' next change;
        returns how many ran (0: the current tick is a Python tick)."""
        sim = self.sim
        sch = sim.scheduler
        timer = sch.timer_ns
        t_start = timer()
        fc = sim.fc
        tick0 = sch.tick
        tasks = sch.tasks
        self._refresh_kinds(tasks, fc)
        stop = end_tick
        for task in self._python_rows:
            if task.next_tick < stop:
                stop = task.next_tick
        dist = sim.disturbances
        if dist.active and dist.next_tick < stop:
            stop = dist.next_tick
        n = int(stop - tick0)
        if n < 1:
            return 0
        state, env = sim.state, sim.env
        if not (type(state) is np.ndarray and state.dtype == np.float64 and
                state.shape == (_N,) and state.flags.c_contiguous and
                type(env) is np.ndarray and env.dtype == np.float64 and
                env.ndim == 1 and env.flags.c_contiguous):
            return 0  # an unusual state or env array: the Python path coerces it
        rowtab = self.rowtab
        rowtab[1] = [t.next_tick for t in tasks]
        intervals = [t.interval_ticks for t in tasks]
        if intervals != self._intervals:
            rowtab[2] = self._intervals = intervals
        controller = fc.controller
        kernel, args = controller.attitude_kernel()
        sing_at = controller.SINGULAR_AT
        output = fc.output
        battery = sim.battery
        mixer = fc.mixer
        prev, out = np.empty(_N), np.empty(_N)
        done, status, att_ran, saturated, current_a, remaining = self._call((
            n, tick0, rowtab, state, prev, out, sim.dt_s, sim.plant._params, env, kernel,
            args, self._scratch[controller.ATTITUDE_OUT], self.att_out,
            float(output.thrust_n), output.torque_frd_nm, sing_at,
            bool(getattr(controller, "singular", False)), bool(fc.controller_active),
            bool(fc.armed), bool(fc.saturated), float(fc.idle_rad_s), mixer.inverse,
            mixer.allocation, mixer.lo, mixer.hi, mixer._out, fc.rotor_cmd_rad_s,
            self._k_drag, self.BATTERY_EVERY, self._batt_dt, self._cells,
            battery.constants(), float(battery.current_a), float(battery.remaining),
            _NO_WATCH if watch is None else watch))
        if done == 0:
            return 0
        # leave what the Python path would have left
        for task, runs, nxt in zip(tasks, rowtab[3].tolist(), rowtab[1].tolist(), strict=True):
            if runs:
                task.next_tick = nxt
                task.compiled_runs += runs
        fc.time_us = (tick0 + done - 1) * 1_000_000 // sch.base_rate_hz
        fc.est = sim._prev_state = prev
        sim.state = out
        if att_ran:
            o = self.att_out[:controller.ATTITUDE_OUT].copy()
            fc.output = ControlOutput(o.item(0), o[1:4], o[4:8],
                                      bool(o[sing_at] > 0.5) if sing_at >= 0 else False)
        fc.saturated = saturated
        battery.current_a, battery.remaining = current_a, remaining
        sch.account_segment(done, timer() - t_start)
        if status > 0:
            _raise("Quadrotor.step", int(status))
        return done
