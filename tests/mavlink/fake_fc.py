"""A small stand-in for fc.vehicle.FlightController with the interface the endpoint uses.

It behaves plausibly (arming checks, mode changes, a takeoff that climbs, a kinematic
goto) so the MAVLink tests exercise real replies, and it records every command call in
``calls`` so a test can check what reached the vehicle — and what did not. Real
parameter and mission stores (fc.params, fc.mission) are used as is.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from fc.mission import MissionStore
from fc.modes import MissionState
from fc.params import BASE_PARAMS, ParamStore

ACCEPTED, DENIED = 0, 2
HOLD, TAKEOFF, MISSION, RTL, LAND, OFFBOARD = (4, 3), (4, 2), (4, 4), (4, 5), (4, 6), (6, 0)
EARTH_RADIUS_M = 6378137.0


class FlatFrame:
    """Local NED <-> geodetic, flat-earth (good to mm over the test distances)."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_amsl_m: float):
        self.home = (lat_deg, lon_deg, alt_amsl_m)
        self._k_lat = math.radians(1.0) * EARTH_RADIUS_M
        self._k_lon = self._k_lat * math.cos(math.radians(lat_deg))

    def to_ned(self, lat_deg, lon_deg, alt_amsl_m) -> np.ndarray:
        lat0, lon0, alt0 = self.home
        return np.array([(lat_deg - lat0) * self._k_lat, (lon_deg - lon0) * self._k_lon,
                         -(alt_amsl_m - alt0)])

    def to_geodetic(self, ned) -> tuple[float, float, float]:
        lat0, lon0, alt0 = self.home
        return (lat0 + ned[0] / self._k_lat, lon0 + ned[1] / self._k_lon, alt0 - ned[2])


class FakeFC:
    """The flight controller as the endpoint sees it (fc.mavlink.api.VehicleApi), with toy
    dynamics."""

    def __init__(self, sysid: int = 1, compid: int = 1,
                 home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)):
        self.params = ParamStore(BASE_PARAMS)
        self.mission = MissionStore()
        self.fence = MissionStore()  # geofence and rally items (mission types 1, 2)
        self.rally = MissionStore()
        self.sysid, self.compid = sysid, compid
        self.time_us = 0
        self.armed = False
        self.px4_mode: tuple[int, int] = HOLD
        self.landed_state = 1  # ON_GROUND
        self.failsafe = None
        self.estimator = None  # a perfect estimate
        self.mode_label = None
        self.announce_modes = True
        self.battery_capacity_mah = 5000.0
        self.estimator = None  # ideal mode: readings from the state
        self.link_blocked = False
        self.pos_ned_m = np.zeros(3)
        self.vel_ned_m_s = np.zeros(3)
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.rate_frd_rad_s = np.zeros(3)
        self.accel_frd_m_s2 = np.array([0.0, 0.0, -9.81])
        self.rotor_cmd_rad_s = np.zeros(4)
        self.geo = FlatFrame(*home)
        self.home = home
        self.events: deque = deque(maxlen=512)
        self.mission_seq_reached = -1
        self.load_percent = 12.5
        self.battery = (16.2, 3.5, 0.87)  # V, A, fraction
        self.wind_estimate = (np.array([1.5, -2.0, 0.25]), 0.04, 0.01)  # NED m/s, m^2/s^2
        self.prearm = (True, "")
        self.timing = {"load_pct": 12.5, "att_p99_us": 41.0, "slips": 0.0, "overruns": 2.0}
        self.calls: list[tuple] = []
        self.gcs_heartbeats: list[tuple[int, int]] = []
        self.setpoints: list = []
        self.target_ned: np.ndarray | None = None
        self.max_thrust_n = 40.0

    # -- telemetry views -----------------------------------------------------------------
    @property
    def euler_rad(self) -> np.ndarray:
        w, x, y, z = self.quat
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return np.array([roll, pitch, yaw])

    @property
    def system_status(self) -> int:
        return 4 if self.armed else 3  # ACTIVE / STANDBY

    @property
    def mission_state(self) -> int:
        if not self.mission.items:
            return MissionState.NO_MISSION
        return MissionState.ACTIVE if self.px4_mode == MISSION else MissionState.NOT_STARTED

    def mission_status_inputs(self) -> tuple:
        return (self.mission.current_seq, len(self.mission.items), self.px4_mode,
                self.mode_label)

    def geodetic_of(self, pos_ned_m) -> tuple[float, float, float]:
        return self.geo.to_geodetic(pos_ned_m)

    def geodetic(self) -> tuple[float, float, float]:
        return self.geo.to_geodetic(self.pos_ned_m)

    def actuator_outputs(self) -> np.ndarray:
        return self.rotor_cmd_rad_s / 1000.0

    def prearm_ok(self) -> tuple[bool, str]:
        return self.prearm

    def timing_report(self) -> dict[str, float]:
        return dict(self.timing)

    def thrust_from_normalized(self, thrust01: float) -> float:
        return float(thrust01) * self.max_thrust_n

    # -- the loop --------------------------------------------------------------------------
    def tick(self, dt_us: int = 1000) -> None:
        """Advance the clock and move toward the target at 2 m/s (toy kinematics)."""
        self.time_us += dt_us
        dt = dt_us * 1e-6
        if self.armed and self.target_ned is not None:
            err = self.target_ned - self.pos_ned_m
            dist = float(np.linalg.norm(err))
            step = min(dist, 2.0 * dt)
            self.vel_ned_m_s = err / dist * 2.0 if dist > 1e-6 else np.zeros(3)
            self.pos_ned_m = self.pos_ned_m + (err / dist * step if dist > 1e-9 else 0.0)
            if dist < 0.01:
                self.vel_ned_m_s = np.zeros(3)
                if self.px4_mode == TAKEOFF:
                    self._mode(HOLD)
                if self.px4_mode == LAND and self.pos_ned_m[2] > -0.01:
                    self.landed_state = 1
                    self.armed = False
                    self.statustext(6, "Disarmed (landed)")
        self.rotor_cmd_rad_s[:] = 600.0 if self.armed else 0.0

    def statustext(self, severity: int, text: str) -> None:
        self.events.append(("statustext", severity, text))

    def _mode(self, mode) -> None:
        if mode != self.px4_mode:
            self.px4_mode = mode
            self.statustext(6, f"Mode {mode}")

    # -- commands --------------------------------------------------------------------------
    def cmd_arm(self, arm: bool, force: bool) -> tuple[int, str]:
        self.calls.append(("arm", arm, force))
        if arm and not self.armed:
            ok, why = self.prearm_ok()
            if not ok and not force:
                return DENIED, f"Arming denied: {why}"
        self.armed = arm
        return ACCEPTED, ""

    def sim_truth(self):
        state = np.concatenate([self.pos_ned_m, self.vel_ned_m_s, self.quat,
                                self.rate_frd_rad_s, np.zeros(4)])
        return state, self.accel_frd_m_s2

    def cmd_inject_failure(self, unit: float, ftype: float, instance: float
                           ) -> tuple[int, str]:
        return 3, "INJECT_FAILURE: this vehicle has no simulated world"  # UNSUPPORTED

    def truth(self):
        return self.quat, self.rate_frd_rad_s, self.geodetic()

    def cmd_set_mode(self, main: int, sub: int, label: int | None = None) -> tuple[int, str]:
        self.calls.append(("set_mode", main, sub))
        self.mode_label = label
        if main in (1, 5, 7):
            return DENIED, "mode needs manual control input"
        mode = (main, sub if main == 4 else 0)
        if mode == MISSION and not self.mission.items:
            return DENIED, "Mission mode denied: no mission"
        self._mode(mode)
        return ACCEPTED, ""

    def cmd_takeoff(self, alt_amsl_m: float, then=(HOLD, None)) -> tuple[int, str]:
        self.calls.append(("takeoff", alt_amsl_m))
        rel = self.params.get("MIS_TAKEOFF_ALT") if math.isnan(alt_amsl_m) \
            else alt_amsl_m - self.home[2]
        if not 0.5 <= rel <= 1000.0:
            return DENIED, f"Takeoff denied: altitude {rel:.1f} m above home"
        self.target_ned = np.array([self.pos_ned_m[0], self.pos_ned_m[1], -rel])
        self.landed_state = 3
        self._mode(TAKEOFF)
        return ACCEPTED, ""

    def cmd_land(self) -> tuple[int, str]:
        self.calls.append(("land",))
        self.target_ned = np.array([self.pos_ned_m[0], self.pos_ned_m[1], 0.0])
        self._mode(LAND)
        return ACCEPTED, ""

    def cmd_rtl(self) -> tuple[int, str]:
        self.calls.append(("rtl",))
        if not self.armed:
            return DENIED, "RTL denied: landed and disarmed"
        self._mode(RTL)
        return ACCEPTED, ""

    def cmd_hold(self) -> tuple[int, str]:
        self.calls.append(("hold",))
        self._mode(HOLD)
        return ACCEPTED, ""

    def cmd_mission_start(self, first_seq: int | None) -> tuple[int, str]:
        self.calls.append(("mission_start", first_seq))
        if not self.mission.items:
            return DENIED, "Mission start denied: no mission"
        if first_seq is not None and not self.mission.set_current(first_seq):
            return DENIED, f"Mission start denied: no item {first_seq}"
        self._mode(MISSION)
        return ACCEPTED, ""

    def cmd_reposition(self, lat_deg: float, lon_deg: float, alt_amsl_m: float,
                       yaw_rad: float, ground_speed_m_s: float) -> tuple[int, str]:
        self.calls.append(("reposition", lat_deg, lon_deg, alt_amsl_m, yaw_rad,
                           ground_speed_m_s))
        if not self.armed:
            return DENIED, "Reposition denied: not flying"
        target = self.pos_ned_m.copy()
        if not math.isnan(lat_deg):
            ned = self.geo.to_ned(lat_deg, lon_deg, self.home[2])
            target[:2] = ned[:2]
        if not math.isnan(alt_amsl_m):
            target[2] = -(alt_amsl_m - self.home[2])
        self.target_ned = target
        self._mode(HOLD)
        return ACCEPTED, ""

    def cmd_change_speed(self, speed_m_s: float) -> tuple[int, str]:
        self.calls.append(("change_speed", speed_m_s))
        vmax = self.params.get("MPC_XY_VEL_MAX")
        if not 0 < speed_m_s <= vmax:
            return DENIED, f"Speed {speed_m_s} m/s outside (0, {vmax:g}]"
        return ACCEPTED, ""

    def cmd_set_mission_current(self, seq: int) -> tuple[int, str]:
        self.calls.append(("set_mission_current", seq))
        if not self.mission.set_current(seq):
            return DENIED, f"no mission item {seq}"
        self.events.append(("mission_current",))
        return ACCEPTED, ""

    def set_manual_control(self, sticks) -> None:
        self.calls.append(("set_manual_control", sticks))

    def set_position_target(self, sp) -> tuple[bool, str]:
        self.calls.append(("set_position_target",))
        if self.px4_mode == (99, 99):  # a test hook for an FC-side refusal
            return False, "Offboard setpoint refused: test"
        self.setpoints.append(sp)
        return True, ""

    def on_gcs_heartbeat(self, sysid: int, compid: int) -> None:
        self.gcs_heartbeats.append((sysid, compid))
