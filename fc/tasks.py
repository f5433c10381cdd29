"""The task table: what the flight controller does every tick, on one screen.

Rows run in this order within a tick (data-flow order, as ArduCopter's scheduler_tasks[]):
sensors -> attitude control -> motors -> setpoint source -> position control -> navigation ->
MAVLink.
Each row: name, rate (Hz, "base" = every tick, or the parameter holding it), time budget
[µs], what it does. A task named ``x`` is the method ``task_x`` of the first object that
has it (the flight controller; the MAVLink endpoint, a flight log or an in-process setpoint
source bind theirs when attached, fc/runner.py; a row nothing owns does nothing).
"""

from fc.scheduler import TaskSpec

# fmt: off
TASKS: tuple[TaskSpec, ...] = (
    #        name          rate            budget us  what
    TaskSpec("sensors",    "base",         20,  "read IMU/state estimate, advance the FC clock"),
    TaskSpec("attitude",   "FC_ATT_RATE",  60,  "attitude law -> collective thrust, body torque"),
    TaskSpec("motors",     "FC_ATT_RATE",  20,  "mixer -> rotor speed commands (held)"),
    TaskSpec("setpoint_source", "FC_POS_RATE", 20, "in-process offboard program (if any): "
             "setpoint for this position step"),
    TaskSpec("position",   "FC_POS_RATE",  80,  "position law -> thrust vector/attitude target"),
    TaskSpec("navigation", "FC_NAV_RATE", 300,  "modes, mission, land detector, failsafes"),
    TaskSpec("receive",    "base",        300,  "receive and handle MAVLink datagrams"),
    TaskSpec("telemetry",  "base",        300,  "send the telemetry streams that are due"),
    TaskSpec("heartbeat",  1,             100,  "HEARTBEAT to every link"),
    TaskSpec("flight_log", 100,           100,  "append a row to the flight log (if recording)"),
)
# fmt: on
