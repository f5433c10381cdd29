"""The parameter table: every tunable of the flight controller, declared once.

This one declaration feeds the code (``ParamStore.get``), the MAVLink parameter protocol
(names, types, indices, ranges), persistence (``ParamStore.save/load``) and the docs
(``python -m fc params-doc`` writes docs/PARAMETERS.md).

Names follow PX4 where ground stations and MAVSDK look for them (MIS_TAKEOFF_ALT,
MPC_XY_CRUISE, RTL_RETURN_ALT, MPC_XY_VEL_MAX, COM_*, NAV_*, BAT_*, GF_*, SIM_BAT_*), and a
PX4 name carries PX4's type, unit, values and default (tests/fc/test_px4_params.py holds
PX4's definitions and the documented deviations); the rest use a module prefix PX4 does not
use (FC_ loop, CTRL_ controller selection, QC_ quaternion law gains, LQR_ Euler-LQR
weights). Controller gains are declared by the controllers themselves (``GAIN_SPECS``)
and turned into parameters here, defaults taken from the airframe file, so they too are
declared once.
"""

from __future__ import annotations

import enum
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType


class ParamType(enum.IntEnum):
    """MAVLink MAV_PARAM_TYPE values used here."""

    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (≤ 16 chars), type, default, range, unit, description."""

    name: str
    type: ParamType
    default: float
    min: float
    max: float
    unit: str
    description: str
    values: dict[int, str] = field(default_factory=dict)  # enum labels for INT32 params
    reboot: bool = False  # takes effect only on the next start

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must be 1..16 characters")
        if not self.min <= self.default <= self.max:
            raise ValueError(
                f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")


R, I = ParamType.REAL32, ParamType.INT32

# fmt: off
# name, type, default, min, max, unit, description
BASE_PARAMS: tuple[ParamSpec, ...] = (
    # identity
    ParamSpec("MAV_SYS_ID", I, 1, 1, 250, "", "MAVLink system id of the vehicle", reboot=True),
    ParamSpec("MAV_COMP_ID", I, 1, 1, 250, "", "MAVLink component id of the autopilot",
              reboot=True),
    # read by ground stations with PX4 identity; the emulator itself does not act on them
    ParamSpec("SYS_AUTOSTART", I, 4001, 0, 9999999, "",
              "Airframe id shown by ground stations (PX4 default 0; 4001 is the id PX4 SITL's "
              "generic quadcopter boots with); informational", reboot=True),
    ParamSpec("COM_RC_IN_MODE", I, 3, 0, 8, "",
              "Manual control input source; the emulator has no RC receiver, so MAVLink "
              "MANUAL_CONTROL is the input whatever the value but 4, which ignores it",
              values={0: "RC only", 1: "MAVLink only", 2: "RC or MAVLink with fallback",
                      3: "RC or MAVLink keep first", 4: "Disable manual control",
                      5: "Prio: RC > MAVL 1 > MAVL 2", 6: "Prio: MAVL 1 > MAVL 2 > RC",
                      7: "Prio: RC > MAVL 2 > MAVL 1", 8: "Prio: MAVL 2 > MAVL 1 > RC"}),
    # controller selection (the Crazyflie-style controller table, fc/control/__init__.py)
    ParamSpec("CTRL_TYPE", I, 0, 0, 1, "", "Attitude/position controller",
              values={0: "quaternion (thesis sec. 3.3)", 1: "Euler-LQR (thesis sec. 3.2)"}),
    # loop rates: each must divide the base (physics) rate
    ParamSpec("FC_ATT_RATE", I, 500, 10, 1000, "Hz", "Attitude controller and mixer rate"),
    ParamSpec("FC_POS_RATE", I, 100, 10, 1000, "Hz", "Position controller rate"),
    ParamSpec("FC_NAV_RATE", I, 50, 1, 1000, "Hz", "Navigation, flight modes and mission rate"),
    ParamSpec("FC_XY_POS_I", R, 2.0, 0.0, 50.0, "1/s^3",
              "Horizontal position-error integral, as an acceleration feed-forward outside the "
              "laws, on the EKF only (fc/hold_integral.py; PX4's MPC_XY_VEL_I_ACC role); 0 = off"),
    ParamSpec("FC_TIMING_RPT", R, 1.0, 0.0, 10.0, "s",
              "Interval of the loop-timing report (NAMED_VALUE_FLOAT T_*) to the ground (0 = off)"),
    # takeoff, mission, navigation
    ParamSpec("MIS_TAKEOFF_ALT", R, 2.5, 0.5, 100.0, "m",
              "Default takeoff altitude above home (PX4 has no maximum and a minimum of 0)"),
    ParamSpec("NAV_ACC_RAD", R, 2.0, 0.05, 200.0, "m",
              "Default waypoint acceptance radius (items with param2 = 0). PX4 default 10 m; "
              "2 m here: the mission path blends each corner inside this radius, and 10 m "
              "would round a 20 m square into a circle"),
    ParamSpec("MPC_XY_CRUISE", R, 5.0, 3.0, 20.0, "m/s",
              "Default horizontal velocity in autonomous modes (missions, return, goto)"),
    ParamSpec("MPC_XY_VEL_MAX", R, 12.0, 0.5, 20.0, "m/s",
              "Maximum horizontal velocity (PX4 minimum 0; 0.5 here so a path always moves)"),
    ParamSpec("MPC_Z_VEL_MAX_UP", R, 3.0, 0.5, 8.0, "m/s", "Maximum ascent velocity"),
    ParamSpec("MPC_Z_VEL_MAX_DN", R, 1.5, 0.5, 4.0, "m/s", "Maximum descent velocity"),
    ParamSpec("MPC_ACC_HOR", R, 3.0, 2.0, 15.0, "m/s^2",
              "Acceleration for autonomous modes (horizontal)"),
    ParamSpec("MPC_ACC_UP_MAX", R, 4.0, 2.0, 15.0, "m/s^2", "Maximum upwards acceleration"),
    ParamSpec("MPC_ACC_DOWN_MAX", R, 3.0, 2.0, 15.0, "m/s^2", "Maximum downwards acceleration"),
    ParamSpec("MPC_LAND_SPEED", R, 0.7, 0.6, 3.0, "m/s",
              "Landing descend rate (PX4 has no maximum)"),
    ParamSpec("MPC_LAND_ALT2", R, 5.0, 0.0, 122.0, "m",
              "Below this height a landing descends at MPC_LAND_SPEED (above: MPC_Z_VEL_MAX_DN)"),
    ParamSpec("MPC_TKO_SPEED", R, 1.5, 1.0, 5.0, "m/s", "Takeoff climb rate"),
    # manual modes (fc/manual.py; PX4 mc_pos_control parameter files)
    ParamSpec("MPC_VEL_MANUAL", R, 10.0, 3.0, 20.0, "m/s",
              "Maximum horizontal velocity setpoint in Position mode (full stick)"),
    ParamSpec("MPC_MAN_TILT_MAX", R, 35.0, 1.0, 70.0, "deg",
              "Maximal tilt angle in Stabilized and Altitude mode (full stick)"),
    ParamSpec("MPC_MAN_Y_MAX", R, 150.0, 0.0, 400.0, "deg/s",
              "Max manual yaw rate for Stabilized, Altitude and Position mode (full stick)"),
    ParamSpec("MPC_HOLD_DZ", R, 0.1, 0.0, 1.0, "", "Deadzone for sticks in manual piloted modes"),
    ParamSpec("MPC_XY_MAN_EXPO", R, 0.6, 0.0, 1.0, "",
              "Manual position control stick exponential curve (0 linear, 1 cubic)"),
    ParamSpec("MPC_Z_MAN_EXPO", R, 0.6, 0.0, 1.0, "",
              "Manual control stick vertical exponential curve (0 linear, 1 cubic)"),
    ParamSpec("MPC_YAW_EXPO", R, 0.6, 0.0, 1.0, "",
              "Manual control stick yaw rotation exponential curve (0 linear, 1 cubic)"),
    # Stabilized (and Manual) mode thrust: PX4 mc_att_control throttle_curve (fc/manual.py)
    ParamSpec("MPC_MANTHR_MIN", R, 0.08, 0.0, 1.0, "norm",
              "Minimum collective thrust in Stabilized mode (lowest throttle, in the air; "
              "0 on the ground)"),
    ParamSpec("MPC_THR_HOVER", R, 0.5, 0.1, 0.8, "norm",
              "Hover thrust, mapped to the centred throttle in Stabilized mode with "
              "MPC_THR_CURVE 2"),
    ParamSpec("MPC_THR_MAX", R, 1.0, 0.0, 1.0, "norm",
              "Maximum collective thrust in Stabilized mode (full throttle)"),
    ParamSpec("MPC_THR_CURVE", I, 0, 0, 2, "",
              "Throttle to thrust in Stabilized mode: centre at the hover thrust estimate "
              "(the airframe's true hover thrust, as PX4's estimator converges to it), "
              "linear, or centre at MPC_THR_HOVER",
              values={0: "Rescale to estimate", 1: "No rescale", 2: "Rescale to parameter"}),
    # Acro mode: PX4 mc_rate_control (fc/manual.py)
    ParamSpec("MC_ACRO_R_MAX", R, 100.0, 0.0, 1800.0, "deg/s",
              "Acro mode maximum roll rate (full stick)"),
    ParamSpec("MC_ACRO_P_MAX", R, 100.0, 0.0, 1800.0, "deg/s",
              "Acro mode maximum pitch rate (full stick)"),
    ParamSpec("MC_ACRO_Y_MAX", R, 100.0, 0.0, 1800.0, "deg/s",
              "Acro mode maximum yaw rate (full stick)"),
    ParamSpec("MC_ACRO_EXPO", R, 0.0, 0.0, 1.0, "",
              "Acro mode roll, pitch expo factor (0 linear, 1 cubic)"),
    ParamSpec("MC_ACRO_EXPO_Y", R, 0.0, 0.0, 1.0, "", "Acro mode yaw expo factor"),
    ParamSpec("MC_ACRO_SUPEXPO", R, 0.0, 0.0, 0.95, "",
              "Acro mode roll, pitch super expo factor (0 pure expo)"),
    ParamSpec("MC_ACRO_SUPEXPOY", R, 0.0, 0.0, 0.95, "", "Acro mode yaw super expo factor"),
    ParamSpec("RTL_RETURN_ALT", R, 60.0, 0.0, 150.0, "m",
              "Return altitude above home (climb to it first when lower)"),
    ParamSpec("RTL_DESCEND_ALT", R, 30.0, 0.0, 150.0, "m",
              "Altitude above home the return descends to before RTL_LAND_DELAY and landing"),
    ParamSpec("RTL_LAND_DELAY", R, 0.0, -1.0, 300.0, "s",
              "Hover time above home before landing (-1 = hover forever)"),
    ParamSpec("COM_DISARM_LAND", R, 2.0, -1.0, 20.0, "s",
              "Auto-disarm this long after landing (0 or less = off)"),
    ParamSpec("COM_DISARM_PRFLT", R, 10.0, -1.0, 60.0, "s",
              "Auto-disarm this long after arming without takeoff (0 or less = off)"),
    # failsafes
    ParamSpec("COM_OF_LOSS_T", R, 1.0, 0.1, 60.0, "s", "Offboard setpoint stream loss timeout"),
    ParamSpec("COM_RC_LOSS_T", R, 0.5, 0.0, 35.0, "s",
              "Manual control (MANUAL_CONTROL) loss timeout: the sticks read as centred after it"),
    ParamSpec("COM_OBL_RC_ACT", I, 0, 0, 7, "",
              "Action on offboard loss; the manual modes need stick input, without it PX4 "
              "falls back to Hold",
              values={0: "Position mode", 1: "Altitude mode", 2: "Stabilized", 3: "Return mode",
                      4: "Land mode", 5: "Hold mode", 6: "Terminate", 7: "Disarm"}),
    ParamSpec("COM_DL_LOSS_T", I, 10, 5, 300, "s", "Ground-station heartbeat loss timeout"),
    ParamSpec("NAV_DLL_ACT", I, 0, 0, 6, "", "Action on ground-station link loss (in air)",
              values={0: "Disabled", 1: "Hold mode", 2: "Return mode", 3: "Land mode",
                      5: "Terminate", 6: "Disarm"}),
    ParamSpec("COM_RCL_EXCEPT", I, 0, 0, 31, "",
              "Manual control loss exceptions, a bitmask of modes where the loss is ignored: "
              "1 Mission, 2 Auto modes (Hold, Takeoff, Land, Return), 4 Offboard; 8 (External "
              "mode) and 16 (Altitude Cruise) are PX4's, accepted and without effect here"),
    ParamSpec("NAV_RCL_ACT", I, 2, 1, 7, "",
              "Action on manual control (MANUAL_CONTROL) loss, once sticks were seen (in air)",
              values={1: "Hold mode", 2: "Return mode", 3: "Land mode", 5: "Terminate",
                      6: "Disarm", 7: "Hold mode (no failsafe)"}),
    ParamSpec("COM_LOW_BAT_ACT", I, 0, 0, 3, "",
              "Battery failsafe action (at BAT_LOW_THR always a warning)",
              values={0: "Warning", 2: "Land mode",
                      3: "Return at critical level, land at emergency level"}),
    ParamSpec("BAT_LOW_THR", R, 0.15, 0.12, 0.4, "norm", "Battery low threshold (fraction)"),
    ParamSpec("BAT_CRIT_THR", R, 0.07, 0.05, 0.1, "norm", "Battery critical threshold (fraction)"),
    ParamSpec("BAT_EMERGEN_THR", R, 0.05, 0.03, 0.07, "norm",
              "Battery emergency threshold (fraction)"),
    ParamSpec("GF_ACTION", I, 2, 0, 5, "", "Geofence breach action",
              values={0: "None", 1: "Warning", 2: "Hold mode", 3: "Return mode", 4: "Terminate",
                      5: "Land mode"}),
    ParamSpec("GF_MAX_HOR_DIST", R, 0.0, 0.0, 10000.0, "m",
              "Geofence: maximum horizontal distance from home (0 = off)"),
    ParamSpec("GF_MAX_VER_DIST", R, 0.0, 0.0, 10000.0, "m",
              "Geofence: maximum altitude above home (0 = off)"),
    # simulator
    ParamSpec("SIM_BAT_DRAIN", R, 0.0, 0.0, 86400.0, "s",
              "Simulated battery: seconds from full to empty while armed. 0 (not in PX4, "
              "whose default is 60 s): drain by the rotors' power and the airframe's capacity"),
    # PX4 v1.15 src/modules/simulation/battery_simulator: SIM_BAT_MIN_PCT 50, so a vehicle
    # left hovering never reaches BAT_LOW_THR and returns on its own (set 0 to test that)
    ParamSpec("SIM_BAT_MIN_PCT", R, 50.0, 0.0, 100.0, "%",
              "Simulated battery never drains below this percentage"),
    # simulated disturbances (sim/wind.py, sim/disturbances.py): ArduPilot SITL's names,
    # defaults and meaning (libraries/SITL/SITL.cpp), except SIM_WIND_TURB (see its text)
    ParamSpec("SIM_WIND_SPD", R, 0.0, 0.0, 50.0, "m/s", "Simulated steady wind speed"),
    ParamSpec("SIM_WIND_DIR", R, 180.0, 0.0, 360.0, "deg",
              "Direction the simulated wind comes from (true)"),
    ParamSpec("SIM_WIND_DIR_Z", R, 0.0, -90.0, 90.0, "deg",
              "Vertical direction of the simulated wind (0 = horizontal, 90 = updraft)"),
    ParamSpec("SIM_WIND_TURB", R, 0.0, 0.0, 30.0, "m/s",
              "Dryden turbulence (MIL-F-8785C low altitude): W20, the wind at 6.1 m that sets "
              "its intensity (light 7.7, moderate 15.4, severe 23.2; 0 = off)"),
    ParamSpec("SIM_WIND_TC", R, 5.0, 0.0, 100.0, "s",
              "Time constant over which a change of the wind parameters takes effect"),
    ParamSpec("SIM_WIND_T", I, 0, 0, 2, "", "Simulated wind profile with height above home",
              values={0: "square law below SIM_WIND_T_ALT", 1: "none",
                      2: "linear, SIM_WIND_T_COEF per m from SIM_WIND_T_ALT"}),
    ParamSpec("SIM_WIND_T_ALT", R, 60.0, 0.1, 1000.0, "m",
              "Height at which the simulated wind reaches full strength"),
    ParamSpec("SIM_WIND_T_COEF", R, 0.01, -1.0, 1.0, "1/s",
              "Linear wind profile: speed change per metre of height above SIM_WIND_T_ALT"),
    ParamSpec("SIM_SHOVE_X", R, 0.0, -100.0, 100.0, "m/s^2", "Shove: body x acceleration"),
    ParamSpec("SIM_SHOVE_Y", R, 0.0, -100.0, 100.0, "m/s^2", "Shove: body y acceleration"),
    ParamSpec("SIM_SHOVE_Z", R, 0.0, -100.0, 100.0, "m/s^2", "Shove: body z acceleration"),
    ParamSpec("SIM_SHOVE_TIME", I, 0, 0, 10000, "ms",
              "Shove the vehicle with SIM_SHOVE_X/Y/Z for this long (goes back to 0 after)"),
    ParamSpec("SIM_TWIST_X", R, 0.0, -100.0, 100.0, "rad/s^2", "Twist: roll acceleration"),
    ParamSpec("SIM_TWIST_Y", R, 0.0, -100.0, 100.0, "rad/s^2", "Twist: pitch acceleration"),
    ParamSpec("SIM_TWIST_Z", R, 0.0, -100.0, 100.0, "rad/s^2", "Twist: yaw acceleration"),
    ParamSpec("SIM_TWIST_TIME", I, 0, 0, 10000, "ms",
              "Twist the vehicle with SIM_TWIST_X/Y/Z for this long (goes back to 0 after)"),
    ParamSpec("SIM_ENGINE_MUL", R, 1.0, 0.0, 1.0, "",
              "Thrust factor of the motors in SIM_ENGINE_FAIL (motor efficiency loss)"),
    ParamSpec("SIM_ENGINE_FAIL", I, 0, 0, 15, "",
              "Bitmask of the motors SIM_ENGINE_MUL applies to (bit 0 = motor 1)"),
    ParamSpec("SYS_FAILURE_EN", I, 0, 0, 1, "",
              "Allow failure injection (MAV_CMD_INJECT_FAILURE), as PX4",
              values={0: "disabled", 1: "enabled"}),
    ParamSpec("SIM_SEED", I, 1, 0, 2**31 - 1, "",
              "Seed of all sensor noise: the same seed gives the same flight bit for bit",
              reboot=True),
    # estimator (fc/estimator/)
    ParamSpec("FC_EST_TYPE", I, 0, 0, 1, "", "State estimator the controllers fly on",
              values={0: "truth (the plant's state, ideal sensors)",
                      1: "EKF on the simulated sensors"}, reboot=True),
)
# fmt: on

# ------------------------------------------------ sensor models and estimator parameters
# fmt: off
_ADIS = "PX4-SITL_gazebo-classic gazebo_imu_plugin.h (ADIS16448 defaults)"
_GPSSIM = "PX4 src/modules/simulation/sensor_gps_sim/SensorGpsSim.hpp"
#: the sensor models' constants (sim/sensors.py: SENSOR_PARAM maps the airframe file's
#: ``[sensors]`` keys to these names, and an airframe's ``[sensors]`` table overrides the
#: defaults), with each number's source
SENSOR_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("SIM_GYRO_ND", R, 2.0 * 35.0 / 3600.0 / 180.0 * math.pi, 0.0, 0.1,
              "rad/s/rtHz", f"Gyro white-noise density ({_ADIS})"),
    ParamSpec("SIM_GYRO_RW", R, 2.0 * 4.0 / 3600.0 / 180.0 * math.pi, 0.0, 0.01,
              "rad/s^2/rtHz", f"Gyro bias random-walk density ({_ADIS})"),
    ParamSpec("SIM_GYRO_TAU", R, 1000.0, 0.0, 1e6, "s",
              f"Gyro bias correlation time, 0 = random walk ({_ADIS})"),
    ParamSpec("SIM_GYRO_B0", R, 0.5 / 180.0 * math.pi, 0.0, 0.2, "rad/s",
              f"Gyro turn-on bias sigma ({_ADIS})"),
    ParamSpec("SIM_ACC_ND", R, 2.0 * 2.0e-3, 0.0, 1.0, "m/s^2/rtHz",
              f"Accelerometer white-noise density ({_ADIS})"),
    ParamSpec("SIM_ACC_RW", R, 2.0 * 3.0e-3, 0.0, 0.1, "m/s^3/rtHz",
              f"Accelerometer bias random-walk density ({_ADIS})"),
    ParamSpec("SIM_ACC_TAU", R, 300.0, 0.0, 1e6, "s",
              f"Accelerometer bias correlation time, 0 = random walk ({_ADIS})"),
    ParamSpec("SIM_ACC_B0", R, 20.0e-3 * 9.8, 0.0, 2.0, "m/s^2",
              f"Accelerometer turn-on bias sigma ({_ADIS})"),
    ParamSpec("SIM_BARO_NOISE", R, 1.0, 0.0, 100.0, "Pa",
              "Barometer white noise (PX4 sensor_baro_sim: 1 Pa RMS)"),
    ParamSpec("SIM_BARO_DRIFT", R, 0.0, -10.0, 10.0, "Pa/s",
              "Barometer drift rate (PX4 sensor_baro_sim: _baro_drift_pa_per_sec, 0)"),
    ParamSpec("SIM_MAG_NOISE", R, 0.02, 0.0, 1.0, "gauss",
              "Magnetometer white noise per axis (PX4 sensor_mag_sim: 0.02, 0.02, 0.03 gauss)"),
    ParamSpec("SIM_GPS_DELAY", R, 0.11, 0.0, 0.5, "s",
              "GPS latency from measurement to delivery (PX4 EKF2_GPS_DELAY default 110 ms)"),
    ParamSpec("SIM_GPS_P_NOISE", R, 0.02 * 0.8, 0.0, 10.0, "m",
              f"GPS horizontal position Gauss-Markov driving noise per 8 Hz sample ({_GPSSIM}: "
              "random walk 0.02 x amplitude 0.8; vertical 1.5x)"),
    ParamSpec("SIM_GPS_P_CORR", R, 0.76, 0.0, 0.999, "",
              f"GPS position Gauss-Markov coefficient per sample, 0 = white ({_GPSSIM})"),
    ParamSpec("SIM_GPS_V_NOISE", R, 0.4 * 0.05, 0.0, 5.0, "m/s",
              f"GPS velocity Gauss-Markov driving noise per sample ({_GPSSIM}: density 0.4 x "
              "amplitude 0.05; vertical 1.2x)"),
    ParamSpec("SIM_GPS_V_CORR", R, 0.54, 0.0, 0.999, "",
              f"GPS velocity Gauss-Markov coefficient per sample, 0 = white ({_GPSSIM})"),
    ParamSpec("SIM_GPS_NSAT", I, 10, 0, 50, "",
              "GPS satellites used; fewer than 4 = no fix (PX4 SIM_GPS_USED, default 10)"),
)
#: the estimator's (fc/estimator/): PX4 EKF2's names, defaults and ranges
#: (tests/fc/test_px4_params.py holds PX4's definitions)
EKF_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("EKF2_PREDICT_US", I, 10000, 1000, 20000, "us",
              "Covariance prediction period (EKF2 default 10 ms)"),
    ParamSpec("EKF2_GYR_NOISE", R, 1.5e-2, 1e-4, 0.1, "rad/s",
              "Rate gyro noise for covariance prediction"),
    ParamSpec("EKF2_ACC_NOISE", R, 3.5e-1, 0.01, 1.0, "m/s^2",
              "Accelerometer noise for covariance prediction"),
    ParamSpec("EKF2_GYR_B_NOISE", R, 1.0e-3, 0.0, 0.01, "rad/s^2",
              "Process noise for gyro bias prediction"),
    ParamSpec("EKF2_ACC_B_NOISE", R, 3.0e-3, 0.0, 0.01, "m/s^3",
              "Process noise for accelerometer bias prediction"),
    ParamSpec("EKF2_GPS_P_NOISE", R, 0.5, 0.01, 10.0, "m", "GPS position measurement noise"),
    ParamSpec("EKF2_GPS_V_NOISE", R, 0.3, 0.01, 5.0, "m/s", "GPS velocity measurement noise"),
    ParamSpec("EKF2_GPS_P_GATE", R, 5.0, 1.0, 10.0, "SD", "GPS position innovation gate"),
    ParamSpec("EKF2_GPS_V_GATE", R, 5.0, 1.0, 10.0, "SD", "GPS velocity innovation gate"),
    ParamSpec("EKF2_GPS_DELAY", R, 110.0, 0.0, 300.0, "ms",
              "GPS measurement delay relative to the IMU"),
    ParamSpec("EKF2_BARO_NOISE", R, 3.5, 0.01, 15.0, "m", "Barometric height measurement noise"),
    ParamSpec("EKF2_BARO_GATE", R, 5.0, 1.0, 10.0, "SD", "Baro height innovation gate"),
    ParamSpec("EKF2_MAG_NOISE", R, 5.0e-2, 1e-3, 1.0, "gauss", "Magnetometer measurement noise"),
    ParamSpec("EKF2_MAG_GATE", R, 3.0, 1.0, 10.0, "SD", "Magnetometer innovation gate"),
    # GPS quality checks before the fix is used (PX4 ekf2_params.c @ 014b89c: EKF2_REQ_NSATS
    # 6 in [4, 12], EKF2_REQ_EPH 3 m in [2, 100] m)
    ParamSpec("EKF2_REQ_NSATS", I, 6, 4, 12, "", "Required satellite count to use GPS"),
    ParamSpec("EKF2_REQ_EPH", R, 3.0, 2.0, 100.0, "m", "Required EPH to use GPS"),
    # the initial covariance (PX4 ekf2_params.c @ 014b89c; EKF2 covariance.cpp
    # initialiseCovariance takes velocity/position from EKF2_GPS_V/P_NOISE, EKF2_BARO_NOISE)
    ParamSpec("EKF2_ANGERR_INIT", R, 0.1, 0.0, 0.5, "rad",
              "1-sigma tilt angle uncertainty after gravity vector alignment", reboot=True),
    ParamSpec("EKF2_GBIAS_INIT", R, 0.02, 0.0, 0.2, "rad/s",
              "1-sigma IMU gyro switch-on bias (PX4 0.1; here ~2x the simulated gyro's "
              "SIM_GYRO_B0)", reboot=True),
    ParamSpec("EKF2_ABIAS_INIT", R, 0.4, 0.0, 0.5, "m/s^2",
              "1-sigma IMU accelerometer switch-on bias (PX4 0.2; here ~2x the simulated "
              "accelerometer's SIM_ACC_B0)", reboot=True),
)
# fmt: on


@dataclass(frozen=True)
class ForeignName:
    """Another autopilot's name for a table parameter, and how its value converts.

    ``value_there = value_here * scale`` (``scale`` a number, or the name of a vehicle
    quantity such as ``"capacity_mah"`` that the identity supplies); ``values`` maps enum
    values here -> there instead, for enums whose numbering differs. ``type`` is the
    MAV_PARAM_TYPE it has there (ArduPilot's RTL_ALT is an int32 in cm, ours a float in m).
    """

    name: str
    table_name: str
    scale: float | str = 1.0
    type: int = 9  # MAV_PARAM_TYPE_REAL32
    values: dict[int, int] | None = None


_I8, _I16, _I32 = 2, 4, 6  # MAV_PARAM_TYPE

# fmt: off
#: ArduCopter's names for the parameters the emulator has (ArduCopter 4.x var_info:
#: ArduCopter/Parameters.cpp, libraries/AC_WPNav/AC_WPNav.cpp, AC_Fence, AP_BattMonitor,
#: GCS_MAVLink): the identity ``--autopilot ardupilot`` shows these names, in ArduPilot's
#: units, for the same values. The one name map; the table above stays the only table.
ARDUPILOT_NAMES: tuple[ForeignName, ...] = (
    ForeignName("SYSID_THISMAV", "MAV_SYS_ID", 1, _I16),
    ForeignName("WPNAV_SPEED", "MPC_XY_CRUISE", 100.0),          # cm/s
    ForeignName("WPNAV_SPEED_UP", "MPC_Z_VEL_MAX_UP", 100.0),    # cm/s
    ForeignName("WPNAV_SPEED_DN", "MPC_Z_VEL_MAX_DN", 100.0),    # cm/s
    ForeignName("WPNAV_ACCEL", "MPC_ACC_HOR", 100.0),            # cm/s/s
    ForeignName("WPNAV_ACCEL_Z", "MPC_ACC_UP_MAX", 100.0),       # cm/s/s
    ForeignName("WPNAV_RADIUS", "NAV_ACC_RAD", 100.0),           # cm
    ForeignName("PILOT_TKOFF_ALT", "MIS_TAKEOFF_ALT", 100.0),    # cm
    ForeignName("RTL_ALT", "RTL_RETURN_ALT", 100.0, _I32),       # cm
    ForeignName("RTL_LOIT_TIME", "RTL_LAND_DELAY", 1000.0, _I32),  # ms
    ForeignName("LAND_SPEED", "MPC_LAND_SPEED", 100.0, _I16),    # cm/s
    ForeignName("LAND_ALT_LOW", "MPC_LAND_ALT2", 100.0, _I16),   # cm
    ForeignName("FS_GCS_TIMEOUT", "COM_DL_LOSS_T", 1.0),         # s
    # FS_GCS_ENABLE: 0 disabled, 1 RTL, 5 land, 7 brake or land (our hold)
    ForeignName("FS_GCS_ENABLE", "NAV_DLL_ACT", 1, _I8, {0: 0, 1: 7, 2: 1, 3: 5}),
    ForeignName("FENCE_RADIUS", "GF_MAX_HOR_DIST", 1.0),         # m
    ForeignName("FENCE_ALT_MAX", "GF_MAX_VER_DIST", 1.0),        # m
    # FENCE_ACTION: 0 report only, 1 RTL or land, 2 always land, 4 brake or land (our Hold);
    # ours (PX4's) 1 warning, 2 Hold, 3 Return, 5 Land; 0 "none" also reads as 0
    ForeignName("FENCE_ACTION", "GF_ACTION", 1, _I8, {1: 0, 0: 0, 3: 1, 5: 2, 2: 4}),
    ForeignName("BATT_LOW_MAH", "BAT_LOW_THR", "capacity_mah"),  # mAh left
    ForeignName("BATT_CRT_MAH", "BAT_CRIT_THR", "capacity_mah"),  # mAh left
)
# fmt: on


#: parameter-name prefix of each controller's gains: QC_KP_TRS is the quaternion law's kp_trs
GAIN_PREFIX = {"quat": "QC_", "lqr": "LQR_"}


def gain_param(controller_name: str, key: str) -> str:
    """The parameter holding gain ``key`` of controller ``controller_name``."""
    return GAIN_PREFIX[controller_name] + key.upper()


def _controller_param_specs(airframe) -> tuple[ParamSpec, ...]:
    """Controller gains as parameters: QC_<KEY> for the quaternion law, LQR_<KEY> for LQR.

    Each controller declares its gains once in ``GAIN_SPECS``; the airframe file's
    ``[controller.<name>]`` table overrides the default, so a thesis vehicle boots with
    the thesis' Table-1 gains and a realistic quad with its own tuning.
    """
    from fc.control import CONTROLLERS  # noqa: PLC0415 - the control package imports numba

    specs = []
    for entry in CONTROLLERS.values():
        overrides = (airframe.controller or {}).get(entry.name, {}) if airframe else {}
        for key, default, lo, hi, unit, description in entry.factory.GAIN_SPECS:
            value = float(overrides.get(key, default))
            specs.append(
                ParamSpec(gain_param(entry.name, key), R, value, lo, hi, unit, description)
            )
    return tuple(specs)


def _sensor_param_specs(airframe) -> tuple[ParamSpec, ...]:
    """SENSOR_PARAMS with the airframe file's ``[sensors]`` values as defaults (checked
    against the range here, where the range is), then EKF_PARAMS."""
    from sim.airframe import AirframeError  # noqa: PLC0415
    from sim.sensors import SENSOR_PARAM  # noqa: PLC0415

    overrides = {SENSOR_PARAM[k]: (k, v) for k, v in (getattr(airframe, "sensors", None)
                                                      or {}).items()}
    specs = []
    for spec in SENSOR_PARAMS:
        if spec.name in overrides:
            key, value = overrides[spec.name]
            if not spec.min <= value <= spec.max:
                raise AirframeError(
                    f"airframe {airframe.name!r}: [sensors] {key} = {value} outside "
                    f"[{spec.min}, {spec.max}] {spec.unit}")
            spec = replace(spec, default=value)
        specs.append(spec)
    return (*specs, *EKF_PARAMS, *_drag_param_specs(airframe))


def _drag_param_specs(airframe) -> tuple[ParamSpec, ...]:
    """EKF2's drag fusion (fc/estimator/wind.py; PX4 src/modules/ekf2/params_drag.yaml and
    params_wind.yaml: names, units, ranges, tests/fc/test_px4_params.py). The
    coefficients' defaults are the airframe's own drag (PX4's defaults 0.15 1/s and
    100 kg/m^2 without one): EKF2_MCOEF the linear drag per mass, the mean of body x and
    y (drag_n_s_m / mass_kg), EKF2_BCOEF_* the ballistic coefficient of the quadratic
    drag, rho0 m / (2 c) at the sea-level density (wind.RHO0), 0 = off when the airframe
    has none (and at most 200)."""
    mcoef, bcoef = 0.15, [100.0, 100.0]
    if airframe is not None:
        d, c = airframe.drag_n_s_m, airframe.drag_quad_n_s2_m2
        mcoef = min(max(0.5 * (float(d[0]) + float(d[1])) / airframe.mass_kg, 0.0), 1.0)
        bcoef = [0.0 if c[i] <= 0.0 else min(0.5 * 1.225 * airframe.mass_kg / float(c[i]),
                                             200.0) for i in (0, 1)]
    src = "the airframe's drag" if airframe is not None else "PX4's default"
    return (
        ParamSpec("EKF2_DRAG_CTRL", I, 1, 0, 1, "",
                  "Multirotor wind estimation from the drag specific force (PX4 default 0; on "
                  "here: the simulated thrust is along body z exactly, what the model needs)",
                  values={0: "disabled", 1: "enabled"}),
        ParamSpec("EKF2_DRAG_NOISE", R, 2.5, 0.5, 10.0, "(m/s^2)^2",
                  "Specific drag force observation noise variance"),
        ParamSpec("EKF2_BCOEF_X", R, round(bcoef[0], 3), 0.0, 200.0, "kg/m^2",
                  f"X-axis ballistic coefficient for wind estimation, 0 = off (PX4 default "
                  f"100; here {src})"),
        ParamSpec("EKF2_BCOEF_Y", R, round(bcoef[1], 3), 0.0, 200.0, "kg/m^2",
                  f"Y-axis ballistic coefficient for wind estimation, 0 = off (PX4 default "
                  f"100; here {src})"),
        ParamSpec("EKF2_MCOEF", R, round(mcoef, 4), 0.0, 1.0, "1/s",
                  f"Propeller momentum drag coefficient for wind estimation (PX4 default "
                  f"0.15; here {src})"),
        ParamSpec("EKF2_WIND_NSD", R, 0.05, 0.0, 1.0, "m/s^2/sqrt(Hz)",
                  "Process noise spectral density for wind velocity prediction"),
    )


def sensor_values(airframe=None, **changes: float) -> dict[str, float]:
    """The sensor models' values by ``sim.sensors`` key: the parameters' defaults (with
    the airframe's ``[sensors]`` overrides), then ``changes`` (keys)."""
    from sim.sensors import SENSOR_PARAM  # noqa: PLC0415

    default = {s.name: s.default for s in _sensor_param_specs(airframe)}
    out = {key: float(default[name]) for key, name in SENSOR_PARAM.items()}
    unknown = changes.keys() - out.keys()
    if unknown:
        raise KeyError(f"unknown sensor keys: {', '.join(sorted(unknown))}")
    out.update({k: float(v) for k, v in changes.items()})
    return out


def build_specs(airframe=None) -> tuple[ParamSpec, ...]:
    """The whole table for one airframe, in a stable order (the protocol's indices)."""
    return BASE_PARAMS + _controller_param_specs(airframe) + _sensor_param_specs(airframe)


class ParamError(ValueError):
    """A parameter set was refused; the message says why (sent to the ground as STATUSTEXT)."""


class ParamStore:
    """Current parameter values, validated on every set, with change callbacks.

    Values are kept as Python floats (REAL32 params) or ints (INT32 params). Setting goes
    through :meth:`set`, which rejects unknown names, NaN/inf, out-of-range values and
    non-integers for INT32, leaving the old value in force. Modules subscribe to the names
    they use and get pushed the new value (PX4's parameter-update pattern), so no module
    polls the table in its hot path.
    """

    def __init__(self, specs: Iterable[ParamSpec]):
        self.specs: tuple[ParamSpec, ...] = tuple(specs)
        self._by_name = {s.name: s for s in self.specs}
        if len(self._by_name) != len(self.specs):
            raise ValueError("duplicate parameter names in the table")
        self._index = {s.name: i for i, s in enumerate(self.specs)}
        self._values: dict[str, float | int] = {
            s.name: self._coerce(s, s.default) for s in self.specs}
        #: the values as a read-only live mapping: a hot path that reads several
        #: parameters indexes it (a dict lookup) instead of calling ``__getitem__`` (~60 ns
        #: less each: the failsafe checks read seven at 50 Hz)
        self.values = MappingProxyType(self._values)
        self._validators: list[Callable[[str, float | int], str | None]] = []
        self._listeners: list[tuple[frozenset[str] | None, Callable[[str, float | int], None]]] = []

    # -- reading -----------------------------------------------------------------------
    def __getitem__(self, name: str) -> float | int:
        return self._values[name]

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __len__(self) -> int:
        return len(self.specs)

    def get(self, name: str) -> float | int:
        return self._values[name]

    def spec(self, name: str) -> ParamSpec:
        return self._by_name[name]

    def index(self, name: str) -> int:
        return self._index[name]

    def by_index(self, index: int) -> ParamSpec:
        return self.specs[index]

    def items(self) -> list[tuple[str, float | int]]:
        return [(s.name, self._values[s.name]) for s in self.specs]

    # -- writing -----------------------------------------------------------------------
    @staticmethod
    def _coerce(spec: ParamSpec, value: float) -> float | int:
        return int(value) if spec.type is ParamType.INT32 else float(value)

    def add_validator(self, fn: Callable[[str, float | int], str | None]) -> None:
        """Register a cross-parameter check; it returns a refusal reason or None."""
        self._validators.append(fn)

    def subscribe(self, names: Iterable[str] | None, fn: Callable[[str, float | int], None]):
        """Call ``fn(name, value)`` after each accepted change of ``names`` (None = all)."""
        self._listeners.append((frozenset(names) if names is not None else None, fn))

    def check(self, name: str, value: float) -> float | int:
        """Validate ``value`` for ``name``; return it coerced, or raise ParamError."""
        spec = self._by_name.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{name}: value {value!r} is not a number") from None
        if not math.isfinite(value):
            raise ParamError(f"{name}: value {value} is not finite")
        if spec.type is ParamType.INT32 and value != int(value):
            raise ParamError(f"{name}: integer parameter, got {value}")
        if not spec.min <= value <= spec.max:
            raise ParamError(f"{name}: {value:g} outside [{spec.min:g}, {spec.max:g}] {spec.unit}")
        if spec.values and int(value) not in spec.values:
            raise ParamError(f"{name}: {int(value)} is not one of its values "
                             f"{sorted(spec.values)}")
        coerced = self._coerce(spec, value)
        for validator in self._validators:
            reason = validator(name, coerced)
            if reason:
                raise ParamError(f"{name}: {reason}")
        return coerced

    def set(self, name: str, value: float) -> float | int:
        """Validate and apply; returns the value now in force. Raises ParamError."""
        coerced = self.check(name, value)
        if self._values[name] != coerced:
            self._values[name] = coerced
            for names, fn in self._listeners:
                if names is None or name in names:
                    fn(name, coerced)
        return coerced

    # -- persistence -------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the values that differ from the default, atomically.

        Written to a temporary file in the same directory, fsync'ed, then renamed over the
        old one: a crash at any moment leaves either the old or the new file.
        """
        changed = {s.name: self._values[s.name] for s in self.specs
                   if self._values[s.name] != self._coerce(s, s.default)}
        atomic_write_text(path, json.dumps({"format": PARAMS_FORMAT, "params": changed},
                                           indent=1, sort_keys=True) + "\n")

    def load(self, path: str | os.PathLike) -> list[str]:
        """Apply a saved file; returns a list of problems (unknown names, refused values).

        A value that fails validation is skipped (the default stays in force), so an old
        file never makes the vehicle unbootable.
        """
        problems: list[str] = []
        data = json.loads(Path(path).read_text())
        saved = data.get("params", {})
        if data.get("format") == "quadfc-params-1":
            saved = migrate_v1(saved)
        for name, value in saved.items():
            try:
                self.set(name, value)
            except ParamError as exc:
                problems.append(str(exc))
        return problems

    def to_markdown(self) -> str:
        """The parameter reference (docs/PARAMETERS.md is generated from this)."""
        lines = ["# Parameters", "",
                 "Generated by `python -m fc params-doc` from `fc/params.py`. Defaults of the",
                 "controller gains come from the airframe file (here: the default airframe).", "",
                 "A PX4 name means what it means in PX4: same type, unit, enum values and",
                 "default, no value PX4's range excludes (tests/fc/test_px4_params.py holds PX4's",
                 "definitions with the PX4-Autopilot file and commit each was read from, and",
                 "every deviation with its reason; descriptions below name a different",
                 "default). Parameters PX4 does not have use the prefixes CTRL_ (controller",
                 "selection), FC_ (loop rates and reports), QC_ (quaternion law gains) and",
                 "LQR_ (Euler-LQR weights), which PX4 does not use; the simulator's SIM_",
                 "parameters other than PX4's SIM_BAT_* carry ArduPilot SITL's names.",
                 "Parameter files written before these names and values (format",
                 "quadfc-params-1) are read in today's meanings.", "",
                 "With `--autopilot ardupilot` the ground sees ArduCopter's names and units for",
                 "the entries that have one (`ARDUPILOT_NAMES`), and ArduPilot's SR0_* stream",
                 "rates besides (docs/MAVLINK.md section 11).", "",
                 "| name | type | default | min | max | unit | description |",
                 "| --- | --- | --- | --- | --- | --- | --- |"]
        ap_names = {n.table_name: n for n in ARDUPILOT_NAMES}
        for s in self.specs:
            desc = s.description
            if s.values:
                desc += " (" + ", ".join(f"{k}: {v}" for k, v in s.values.items()) + ")"
            if s.reboot:
                desc += " (takes effect after restart)"
            foreign = ap_names.get(s.name)
            if foreign is not None:
                scale = foreign.scale
                how = (f"values {foreign.values}" if foreign.values is not None
                       else "same value" if scale == 1
                       else f"value x {scale:g}" if isinstance(scale, float) else f"x {scale}")
                desc += f" (ArduCopter identity: `{foreign.name}`, {how})"
            lines.append(f"| {s.name} | {s.type.name} | {s.default:g} | {s.min:g} | {s.max:g} "
                         f"| {s.unit} | {desc} |")
        return "\n".join(lines) + "\n"


#: the parameter file's format; version 1 used names and values PX4 gives other meanings
PARAMS_FORMAT = "quadfc-params-2"


def migrate_v1(saved: dict) -> dict:
    """A quadfc-params-1 file's values in today's names and PX4's value meanings.

    Version 1 had GF_ACTION 2 = return, 3 = land (PX4: 2 Hold, 3 Return, 5 Land),
    COM_OBL_ACT (0 hold then land, 1 land, 2 return; PX4 >= 1.14 has COM_OBL_RC_ACT),
    COM_LOW_BAT_ACT 1/3 returning at BAT_LOW_THR (PX4 warns at low and returns at critical:
    both become 3), and one MPC_ACC_VERT for PX4's MPC_ACC_UP_MAX / MPC_ACC_DOWN_MAX.
    """
    out = dict(saved)
    if "GF_ACTION" in out:
        out["GF_ACTION"] = {2: 3, 3: 5}.get(int(out["GF_ACTION"]), out["GF_ACTION"])
    if "COM_OBL_ACT" in out:
        out["COM_OBL_RC_ACT"] = {0: 5, 1: 4, 2: 3}.get(int(out.pop("COM_OBL_ACT")), 5)
    if "COM_LOW_BAT_ACT" in out:
        out["COM_LOW_BAT_ACT"] = {1: 3}.get(int(out["COM_LOW_BAT_ACT"]), out["COM_LOW_BAT_ACT"])
    if "MPC_ACC_VERT" in out:
        acc = out.pop("MPC_ACC_VERT")
        out.setdefault("MPC_ACC_UP_MAX", acc)
        out.setdefault("MPC_ACC_DOWN_MAX", acc)
    if "COM_DL_LOSS_T" in out:  # REAL32 in version 1, INT32 seconds in PX4
        out["COM_DL_LOSS_T"] = round(float(out["COM_DL_LOSS_T"]))
    return out


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Replace ``path`` with ``text`` so that readers see either the old or the new file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)  # make the rename itself durable
        finally:
            os.close(dir_fd)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


