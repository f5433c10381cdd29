"""The task table: what the flight controller does every tick, on one screen.

Rows run in this order within a tick (data-flow order, as ArduCopter's scheduler_tasks[]):
sensors -> attitude control -> motors -> setpoint source -> position control -> flight log
-> navigation -> MAVLink. The flight log records the control rows' outputs at its tick; a
mode, mission or setpoint change that navigation or a command makes at that tick is in its
next row (10 ms later), as in PX4, whose logger samples the topics on its own schedule.
(Before navigation, its row stays in the flight loop's compiled segment at the 50 Hz
navigation ticks, fc/segment.py: after it, it ran in Python at each of them.)
Each row: name, rate (Hz, "base" = every tick, or the parameter holding it), time budget
[µs], what it does. A task named ``x`` is the method ``task_x`` of the first object that
has it (the flight controller; the MAVLink endpoint, a flight log or an in-process setpoint
source bind theirs when attached, fc/runner.py; a row nothing owns does nothing).

Free-running lockstep (no clock: ticks back to back, ~10 µs of wall time apart) runs the
receive task once every ``FREE_RUNNING_RECEIVE_EVERY`` ticks (~50 µs of wall time) instead
of a socket poll per tick: when a datagram arrives in wall time is arbitrary in that mode,
so nothing is lost by the coarser grid (``TaskSpec.free_running_every``,
``Scheduler.free_running``).
"""

from fc.scheduler import TaskSpec

#: free-running lockstep: the receive task runs once every this many ticks
FREE_RUNNING_RECEIVE_EVERY = 5

# fmt: off
TASKS: tuple[TaskSpec, ...] = (
    #        name          rate            budget us  what
    TaskSpec("sensors",    "base",         20,  "read IMU/state estimate, advance the FC clock"),
    TaskSpec("attitude",   "FC_ATT_RATE",  60,  "attitude law -> collective thrust, body torque"),
    TaskSpec("motors",     "FC_ATT_RATE",  20,  "mixer -> rotor speed commands (held)"),
    TaskSpec("setpoint_source", "FC_POS_RATE", 20, "in-process offboard program (if any): "
             "setpoint for this position step"),
    TaskSpec("position",   "FC_POS_RATE",  80,  "position law -> thrust vector/attitude target"),
    TaskSpec("flight_log", 100,           100,  "append a row to the flight log (if recording)"),
    TaskSpec("navigation", "FC_NAV_RATE", 300,  "modes, mission, land detector, failsafes"),
    TaskSpec("receive",    "base",        300,  "receive and handle MAVLink datagrams",
             free_running_every=FREE_RUNNING_RECEIVE_EVERY),
    TaskSpec("telemetry",  "base",        300,  "send the telemetry streams that are due"),
    TaskSpec("heartbeat",  1,             100,  "HEARTBEAT to every link"),
)
# fmt: on
