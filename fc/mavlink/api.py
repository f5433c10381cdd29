"""What the MAVLink endpoint needs from the flight controller: one typed interface.

:class:`fc.vehicle.FlightController` implements it, and so does the MAVLink tests' stand-in
(``tests/mavlink/fake_fc.py``); ``tests/mavlink/test_api.py`` checks both against this
Protocol, member by member and signature by signature, and runs the endpoint on an object
that has nothing else. The endpoint and its protocol modules (``fc/mavlink/*.py``) use
the flight controller only through these members, so the endpoint can be driven by any
vehicle that provides them.

Commands return ``(MAV_RESULT, reason)``: the reason is empty when accepted, otherwise the
text the endpoint sends as STATUSTEXT.
"""

from __future__ import annotations

from collections import deque
from typing import Protocol, runtime_checkable

import numpy as np

from fc.estimator import Estimator
from fc.mission import MissionStore
from fc.modes import Failsafe
from fc.params import ParamStore

CommandResult = tuple[int, str]
"""``(MAV_RESULT, reason)``."""


@runtime_checkable
class VehicleApi(Protocol):
    """The flight controller as the MAVLink endpoint sees it (SI units, NED/FRD)."""

    # -- identity, clock, stores -----------------------------------------------------------
    sysid: int
    compid: int
    time_us: int
    """Simulated time [µs]; telemetry intervals and timestamps are in it."""
    params: ParamStore
    """The parameter table (PARAM_* protocol; FC_ATT_RATE, FC_TIMING_RPT, BAT_* read)."""
    mission: MissionStore
    """The mission in force (MISSION_* protocol replaces it whole)."""
    fence: MissionStore
    """Geofence items (mission_type 1), verbatim; replaced whole, as the mission."""
    rally: MissionStore
    """Rally points (mission_type 2), verbatim."""
    events: deque
    """``("statustext", severity, text)``, ``("mission_item_reached", seq)``,
    ``("mission_current",)``: drained by the endpoint's telemetry task."""
    home: tuple[float, float, float]
    """Home (lat [deg], lon [deg], alt AMSL [m]): the local frame's origin."""

    # -- state -----------------------------------------------------------------------------
    armed: bool
    px4_mode: tuple[int, int]
    """(main, sub), PX4's numbering (fc.modes)."""
    landed_state: int
    """MAV_LANDED_STATE."""
    failsafe: Failsafe | None
    mode_label: int | None
    """The ground identity's own number for the current mode (ArduCopter's GUIDED and
    BRAKE both fly HOLD; fc/mavlink/dialect.py), None: the identity's name for px4_mode.
    Set with the mode by ``cmd_set_mode``/``cmd_takeoff``, cleared when the flight
    controller changes mode by itself."""
    announce_modes: bool
    """STATUSTEXT "Mode X" on each change (PX4's names; the ArduCopter identity turns it off)."""
    battery_capacity_mah: float
    """The battery's capacity [mAh] (ArduPilot's BATT_*_MAH thresholds)."""
    estimator: Estimator | None
    """The state estimator (fc.estimator.Estimator, either kind): its ``sensors``
    (HIGHRES_IMU, SCALED_*), ``gps`` (GPS_RAW_INT), health and EKF (ESTIMATOR_STATUS,
    SYS_STATUS bits); the truth estimator's are None, and None means no estimator: ideal
    mode, readings from the state."""
    link_blocked: bool
    """A MAVLink-signal failure is injected: no streams or heartbeats go out, ground
    heartbeats are ignored (fc/failures.py)."""

    @property
    def pos_ned_m(self) -> np.ndarray: ...
    @property
    def vel_ned_m_s(self) -> np.ndarray: ...
    @property
    def quat(self) -> np.ndarray:
        """Attitude ``[w, x, y, z]``, body FRD -> NED."""
    @property
    def rate_frd_rad_s(self) -> np.ndarray: ...
    @property
    def euler_rad(self) -> np.ndarray:
        """ZYX ``[roll, pitch, yaw]``."""
    @property
    def accel_frd_m_s2(self) -> np.ndarray:
        """Specific force in the body frame (an accelerometer's reading)."""
    @property
    def wind_estimate(self) -> tuple[np.ndarray, float, float]:
        """Wind NED [m/s], horizontal and vertical variance [m²/s²] (WIND_COV; NaN:
        unknown)."""
    @property
    def battery(self) -> tuple[float, float, float]:
        """Voltage [V], current [A], remaining fraction (NaN: unknown)."""
    @property
    def load_percent(self) -> float: ...
    @property
    def system_status(self) -> int:
        """MAV_STATE."""
    @property
    def mission_state(self) -> int:
        """MAV_MISSION_STATE."""

    def mission_status_inputs(self) -> tuple:
        """What MISSION_CURRENT's fields are computed from (mission item, count, progress,
        mode), as a tuple cheap to compare: it changes whenever the fields may have (the
        endpoint's 20 ms check computes them only then)."""

    def geodetic(self) -> tuple[float, float, float]:
        """The position as (lat [deg], lon [deg], alt AMSL [m])."""
    def geodetic_of(self, pos_ned_m) -> tuple[float, float, float]:
        """A local NED point [m] as (lat [deg], lon [deg], alt AMSL [m])."""
    def truth(self) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
        """The plant's true attitude quaternion, body rates [rad/s] and (lat, lon, alt AMSL)
        (SIMSTATE); the estimate's where there is no plant."""
    def sim_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The plant's state (sim/quadrotor.py layout) and true specific force FRD [m/s²]
        (SIM_STATE); the estimate's where there is no plant."""
    def actuator_outputs(self) -> np.ndarray:
        """Motor outputs 0..1, motor order."""
    def prearm_ok(self) -> tuple[bool, str]: ...
    def timing_report(self) -> dict[str, float]:
        """The loop-timing figures for NAMED_VALUE_FLOAT T_* (fc.mavlink.streams)."""
    def thrust_from_normalized(self, thrust01: float) -> float:
        """SET_ATTITUDE_TARGET's thrust 0..1 -> collective thrust [N]."""

    # -- inputs ----------------------------------------------------------------------------
    def on_gcs_heartbeat(self, sysid: int, compid: int) -> None:
        """A ground station's HEARTBEAT (the link-loss failsafe watches them)."""
    def set_manual_control(self, sticks) -> None:
        """A MANUAL_CONTROL as :class:`fc.manual.Sticks` (PX4's virtual RC)."""

    def set_position_target(self, sp) -> tuple[bool, str]:
        """An offboard :class:`fc.control.setpoint.Setpoint`; ``(accepted, reason)``."""
    def cmd_arm(self, arm: bool, force: bool) -> CommandResult: ...
    def cmd_set_mode(self, main: int, sub: int, label: int | None = None) -> CommandResult:
        """PX4 mode (main, sub); ``label``: the identity's name for it (``mode_label``)."""
    def cmd_takeoff(self, alt_amsl_m: float,
                    then: tuple[tuple[int, int], int | None] = ((4, 3), None)
                    ) -> CommandResult:
        """NaN: MIS_TAKEOFF_ALT above home; ``then``: (mode, label) entered at the top
        (PX4: Hold; ArduCopter stays in the mode it took off in)."""
    def cmd_land(self) -> CommandResult: ...
    def cmd_rtl(self) -> CommandResult: ...
    def cmd_mission_start(self, first_seq: int | None) -> CommandResult: ...
    def cmd_set_mission_current(self, seq: int) -> CommandResult: ...
    def cmd_reposition(self, lat_deg: float, lon_deg: float, alt_amsl_m: float,
                       yaw_rad: float, ground_speed_m_s: float) -> CommandResult:
        """NaN fields: keep the current one (QGC's pause sends all NaN)."""
    def cmd_change_speed(self, speed_m_s: float) -> CommandResult: ...
    def cmd_inject_failure(self, unit: float, ftype: float, instance: float
                           ) -> CommandResult:
        """MAV_CMD_INJECT_FAILURE's param1-3 (fc/failures.py)."""


#: the members of :class:`VehicleApi` (what the endpoint may touch)
MEMBERS: frozenset[str] = frozenset(
    name for name in dir(VehicleApi)
    if not name.startswith("_") and name not in dir(Protocol)
) | frozenset(VehicleApi.__annotations__)
