"""Failure injection as PX4 does it: MAV_CMD_INJECT_FAILURE (param1 unit, param2 type,
param3 instance; 0 = all), allowed only with ``SYS_FAILURE_EN = 1``.

Units and types are MAVLink's FAILURE_UNIT / FAILURE_TYPE. What each failure does and how
the vehicle reacts (PX4 commander/navigator/EKF2 behaviour) is the table in
docs/SENSORS.md ("Failure injection"); the sensor effects are in sim/sensors.py
(``Sensors.fail``), the reactions in fc/vehicle.py (``_check_failsafes``).
Type ``ok`` (0) clears a unit's failure.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fc.modes import Result

M = mavlink
#: unit -> (name, supported types, instances (None: just one))
UNITS: dict[int, tuple[str, frozenset[int], int | None]] = {
    M.FAILURE_UNIT_SENSOR_GYRO: ("gyro", frozenset({1, 2, 3}), None),
    M.FAILURE_UNIT_SENSOR_ACCEL: ("accel", frozenset({1, 2, 3}), None),
    M.FAILURE_UNIT_SENSOR_MAG: ("mag", frozenset({1, 2, 3}), None),
    M.FAILURE_UNIT_SENSOR_BARO: ("baro", frozenset({1, 2, 3}), None),
    M.FAILURE_UNIT_SENSOR_GPS: ("gps", frozenset({1, 2, 3, 4}), None),
    M.FAILURE_UNIT_SYSTEM_MOTOR: ("motor", frozenset({1, 5}), 4),
    M.FAILURE_UNIT_SYSTEM_BATTERY: ("battery", frozenset({1}), None),
    M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL: ("mavlink", frozenset({1}), None),
}
TYPE_NAMES = {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_OFF: "off",
              M.FAILURE_TYPE_STUCK: "stuck", M.FAILURE_TYPE_GARBAGE: "garbage",
              M.FAILURE_TYPE_WRONG: "wrong", M.FAILURE_TYPE_SLOW: "slow",
              M.FAILURE_TYPE_DELAYED: "delayed", M.FAILURE_TYPE_INTERMITTENT: "intermittent"}
#: the sensor units need the simulated sensors (FC_EST_TYPE = 1)
SENSOR_UNITS = frozenset({M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_UNIT_SENSOR_ACCEL,
                          M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_UNIT_SENSOR_BARO,
                          M.FAILURE_UNIT_SENSOR_GPS})
#: motor thrust factor for FAILURE_TYPE_SLOW ("reduced thrust")
MOTOR_SLOW_FACTOR = 0.5


def check(p1: float, p2: float, p3: float, enabled: bool, have_sensors: bool
          ) -> tuple[int, str, tuple[int, int, int] | None]:
    """Validate INJECT_FAILURE's parameters: (result, reason, (unit, type, instance))."""
    if not enabled:
        return Result.DENIED, "Failure injection disabled (set SYS_FAILURE_EN 1)", None
    for name, v in (("unit", p1), ("type", p2), ("instance", p3)):
        if not math.isfinite(v) or v != int(v) or v < 0:
            return Result.DENIED, f"INJECT_FAILURE: {name} {v} is not a valid number", None
    unit, ftype, instance = int(p1), int(p2), int(p3)
    if unit not in UNITS:
        return Result.UNSUPPORTED, f"INJECT_FAILURE: unit {unit} not supported", None
    name, types, count = UNITS[unit]
    if ftype != M.FAILURE_TYPE_OK and ftype not in types:
        tname = TYPE_NAMES.get(ftype, str(ftype))
        return Result.UNSUPPORTED, f"INJECT_FAILURE: {name} {tname} not supported", None
    if instance > (count or 1):
        return Result.DENIED, f"INJECT_FAILURE: no {name} instance {instance}", None
    if unit in SENSOR_UNITS and not have_sensors:
        return Result.DENIED, "INJECT_FAILURE: sensor failures need FC_EST_TYPE 1", None
    return Result.ACCEPTED, "", (unit, ftype, instance)


def describe(unit: int, ftype: int, instance: int) -> str:
    name = UNITS[unit][0]
    which = f" {instance}" if instance and UNITS[unit][2] else ""
    return f"Failure injected: {name}{which} {TYPE_NAMES[ftype]}"
