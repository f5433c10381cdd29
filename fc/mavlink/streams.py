"""Telemetry: what the vehicle tells the ground unasked, how often, and in which units.

:data:`STREAMS` is the table (one screen): message, default rate, and the method of
:class:`Telemetry` that encodes it from the flight controller's state. MAVLink scaling
(1e7 deg, mm, cm/s, cdeg, d%) happens here and nowhere else. All timestamps come from the
vehicle's simulated clock ``fc.time_us``.

:class:`StreamScheduler` sends each stream when it is due in *simulated* time. Intervals
are kept in µs and scheduled by deadline accumulation (``next += interval``), so an
interval that is not a whole number of base ticks is still exact on average: at a 1 kHz
tick, 2500 µs (400 Hz) gives gaps of 3, 2, 3, 2 ... ms — 400 messages in every simulated
second — while 2000 µs (500 Hz) gives exactly 2 ms every time. A loop that stalled does
not then burst to catch up: a deadline already passed restarts one interval from now.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from heapq import heapify, heappush, heapreplace

from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from fc.mavlink.codec import Packer
from fc.mavlink.estimator_status import estimator_report, estimator_unhealthy_bits
from fc.modes import Failsafe
from sim import quat
from sim.sensors import isa_pressure_pa, isa_temperature_c

# -- identity: autopilot, version, capabilities and modes are the dialect's (dialect.py) ---
MAV_TYPE = mavlink.MAV_TYPE_QUADROTOR
#: "quadfc\0\0" where PX4 puts its git hash
FLIGHT_CUSTOM_VERSION = tuple(b"quadfc\x00\x00")

# -- SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR) ----------------------------------------
_S = mavlink
SENSORS_PRESENT = (_S.MAV_SYS_STATUS_SENSOR_3D_GYRO | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | _S.MAV_SYS_STATUS_SENSOR_3D_MAG | _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | _S.MAV_SYS_STATUS_SENSOR_GPS | _S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | _S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                   | _S.MAV_SYS_STATUS_SENSOR_YAW_POSITION
                   | _S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                   | _S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                   | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | _S.MAV_SYS_STATUS_GEOFENCE
                   | _S.MAV_SYS_STATUS_AHRS | _S.MAV_SYS_STATUS_SENSOR_BATTERY
                   | _S.MAV_SYS_STATUS_PREARM_CHECK)
#: health bit set only while fc.prearm_ok() (MAVSDK health.is_armable)
PREARM_BIT = _S.MAV_SYS_STATUS_PREARM_CHECK
#: health bit cleared only during a geofence breach (MAVProxy prints "fence breach" if the
#: present+enabled bit lacks health)
GEOFENCE_BIT = _S.MAV_SYS_STATUS_GEOFENCE

UINT16_MAX = 0xFFFF
INT16_MAX = 0x7FFF

# -- packers (one per message type, built once) --------------------------------------------
P = {name: Packer(getattr(mavlink, f"MAVLink_{name.lower()}_message")) for name in (
    "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "ATTITUDE_QUATERNION",
    "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION",
    "BATTERY_STATUS", "VFR_HUD", "SERVO_OUTPUT_RAW", "ACTUATOR_OUTPUT_STATUS",
    "MISSION_CURRENT", "MISSION_ITEM_REACHED", "HIGHRES_IMU", "WIND_COV", "AUTOPILOT_VERSION",
    "NAMED_VALUE_FLOAT", "STATUSTEXT", "COMMAND_ACK", "MESSAGE_INTERVAL", "PING", "TIMESYNC",
    "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "PARAM_VALUE", "PARAM_ERROR",
    "FILE_TRANSFER_PROTOCOL", "SCALED_IMU", "SCALED_PRESSURE", "ESTIMATOR_STATUS",
    "REQUEST_DATA_STREAM", "SIM_STATE", "LOG_ENTRY", "LOG_DATA")}
#: ArduPilot's simulator truth (ardupilotmega.xml), sent by ArduCopter SITL in SR0_EXTRA1
P["SIMSTATE"] = Packer(ardupilotmega.MAVLink_simstate_message)


def _wire(name: str):
    """The Struct pack of a message whose wire order is its fields' (Packer.wire)."""
    packer = P[name]
    if not packer.in_order:
        raise ValueError(f"{name}: the wire order is not the fields' order")
    return packer.wire()


#: the 50 Hz streams' packs (the most frequent messages: the pack without Packer.payload)
_PACK_ATTITUDE = _wire("ATTITUDE")
_PACK_ATTITUDE_QUATERNION = _wire("ATTITUDE_QUATERNION")  # + repr_offset_q[4], zeros
_PACK_LOCAL_POSITION_NED = _wire("LOCAL_POSITION_NED")
#: PARAM_VALUE with the int32 bit pattern written straight into the float field
P_PARAM_VALUE_INT32 = Packer(mavlink.MAVLink_param_value_message, fmt="<iHH16sB")


def _sensors(fc):
    """The simulated sensors the EKF reads, or None (truth estimator: ideal mode)."""
    est = fc.estimator
    return None if est is None else est.sensors


def _i(x: float, lo: int, hi: int, default: int = 0) -> int:
    """``x`` rounded and clamped to [lo, hi]; ``default`` if NaN/inf (never raises)."""
    if not math.isfinite(x):
        return default
    v = int(round(float(x)))
    return lo if v < lo else hi if v > hi else v


def _list(v) -> list[float]:
    """A numpy array or sequence as a list of Python floats (fast path for ndarray)."""
    return v.tolist() if hasattr(v, "tolist") else [float(e) for e in v]


def _cdeg(angle_rad: float) -> int:
    """Heading [rad] -> 0..35999 cdeg (UINT16_MAX when unknown)."""
    if not math.isfinite(angle_rad):
        return UINT16_MAX
    return int(round(math.degrees(angle_rad) * 100.0)) % 36000


class Telemetry:
    """Encodes the flight controller's state into message payloads (one method each).

    Each method returns the payload bytes of one message (or a list of payloads for the
    timing report); the endpoint frames and sends them. The geodetic position, the costly
    conversion (PROJ), is computed once per simulated tick however many streams use it.
    """

    def __init__(self, fc, dialect=None):
        if dialect is None:
            from fc.mavlink.dialect import Px4  # noqa: PLC0415 - dialect.py imports this module

            dialect = Px4(fc)
        self.fc = fc
        self.dialect = dialect  # fc/mavlink/dialect.py: PX4 (default) or ArduCopter
        self._geo_t: int | None = None
        self._geo = (math.nan, math.nan, math.nan)

    def _geodetic(self) -> tuple[float, float, float]:
        t = self.fc.time_us
        if t != self._geo_t:
            self._geo = self.fc.geodetic()
            self._geo_t = t
        return self._geo

    def _ms(self) -> int:
        return (int(self.fc.time_us) // 1000) & 0xFFFFFFFF

    # -- identity ------------------------------------------------------------------------
    def heartbeat(self) -> bytes:
        d = self.dialect
        return P["HEARTBEAT"].payload(MAV_TYPE, d.autopilot, d.base_mode(), d.custom_mode(),
                                      d.system_status(), 3)

    def autopilot_version(self) -> bytes:
        uid = (0x5155414446430000 | int(self.fc.sysid)) & 0xFFFFFFFFFFFFFFFF  # "QUADFC" + id
        d = self.dialect
        return P["AUTOPILOT_VERSION"].payload(
            d.capabilities, d.flight_sw_version, 0, 0, 0, FLIGHT_CUSTOM_VERSION, (0,) * 8,
            (0,) * 8, 0, 0, uid, (0,) * 18)

    # -- state ---------------------------------------------------------------------------
    def sys_status(self) -> bytes:
        fc = self.fc
        volt, amp, remaining = fc.battery
        health = SENSORS_PRESENT & ~PREARM_BIT
        est = fc.estimator
        if est is not None:  # the EKF's health drives the bits MAVSDK's health reads
            health &= ~estimator_unhealthy_bits(est)
        if fc.prearm_ok()[0]:
            health |= PREARM_BIT
        if fc.failsafe is Failsafe.GEOFENCE:
            health &= ~GEOFENCE_BIT
        return P["SYS_STATUS"].payload(
            SENSORS_PRESENT, SENSORS_PRESENT, health,
            _i(fc.load_percent * 10.0, 0, 1000),  # [d%]
            _i(volt * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX),  # [mV]
            _i(amp * 100.0, -1, INT16_MAX, -1),  # [cA]
            _i(remaining * 100.0, 0, 100, -1),  # [%]
            0, 0, 0, 0, 0, 0)

    def extended_sys_state(self) -> bytes:
        return P["EXTENDED_SYS_STATE"].payload(mavlink.MAV_VTOL_STATE_UNDEFINED,
                                               int(self.fc.landed_state))

    # the 50 Hz streams: one pack of the values, trimmed as Packer.payload does
    # (MAVLink 2 drops trailing zero bytes); the same bytes (test_streams.py)
    def attitude(self) -> bytes:
        fc = self.fc
        # the angles from the quaternion's components (quat.to_euler_t): ~0.5 µs, where
        # fc.euler_rad's array form costs ~6 µs a call from Python (typing, allocation)
        r, p, y = quat.to_euler_t(*fc.quat.tolist())
        data = _PACK_ATTITUDE((int(fc.time_us) // 1000) & 0xFFFFFFFF, r, p, y,
                              *fc.rate_frd_rad_s.tolist())
        return data.rstrip(b"\x00") or data[:1]

    def attitude_quaternion(self) -> bytes:
        fc = self.fc
        data = _PACK_ATTITUDE_QUATERNION((int(fc.time_us) // 1000) & 0xFFFFFFFF,
                                         *fc.quat.tolist(), *fc.rate_frd_rad_s.tolist(),
                                         0.0, 0.0, 0.0, 0.0)
        return data.rstrip(b"\x00") or data[:1]

    def local_position_ned(self) -> bytes:
        fc = self.fc
        data = _PACK_LOCAL_POSITION_NED((int(fc.time_us) // 1000) & 0xFFFFFFFF,
                                        *fc.pos_ned_m.tolist(), *fc.vel_ned_m_s.tolist())
        return data.rstrip(b"\x00") or data[:1]

    def global_position_int(self) -> bytes:
        fc = self.fc
        lat, lon, alt = self._geodetic()
        vn, ve, vd = _list(fc.vel_ned_m_s)
        yaw = quat.heading_of_t(*fc.quat.tolist())
        return P["GLOBAL_POSITION_INT"].payload(
            self._ms(), _i(lat * 1e7, -900000000, 900000000),
            _i(lon * 1e7, -1800000000, 1800000000),
            _i(alt * 1000.0, -(2**31), 2**31 - 1),  # AMSL [mm]
            _i((alt - fc.home[2]) * 1000.0, -(2**31), 2**31 - 1),  # above home [mm]
            _i(vn * 100.0, -32768, 32767), _i(ve * 100.0, -32768, 32767),
            _i(vd * 100.0, -32768, 32767), _cdeg(yaw))

    def gps_raw_int(self) -> bytes:
        fc = self.fc
        g = None if fc.estimator is None else fc.estimator.gps
        if g is not None:  # the simulated receiver's latest solution (sim/sensors.py)
            vn, ve, _ = _list(g.vel_ned_m_s)
            speed = math.hypot(vn, ve)
            cog = _cdeg(math.atan2(ve, vn)) if speed > 0.2 else UINT16_MAX
            alt_mm = _i(g.alt_amsl_m * 1000.0, -(2**31), 2**31 - 1)
            return P["GPS_RAW_INT"].payload(
                int(g.time_us), int(g.fix_type), _i(g.lat_deg * 1e7, -900000000, 900000000),
                _i(g.lon_deg * 1e7, -1800000000, 1800000000), alt_mm,
                _i(g.hdop * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
                _i(g.vdop * 100.0, 0, UINT16_MAX - 1, UINT16_MAX),
                _i(speed * 100.0, 0, UINT16_MAX - 1), cog, int(g.satellites), alt_mm,
                _i(g.eph_m * 1000.0, 0, 2**32 - 1), _i(g.epv_m * 1000.0, 0, 2**32 - 1),
                _i(g.sacc_m_s * 1000.0, 0, 2**32 - 1), 0, 0)
        lat, lon, alt = self._geodetic()
        vn, ve, _ = _list(fc.vel_ned_m_s)
        speed = math.hypot(vn, ve)
        cog = _cdeg(math.atan2(ve, vn)) if speed > 0.2 else UINT16_MAX
        alt_mm = _i(alt * 1000.0, -(2**31), 2**31 - 1)
        # A perfect receiver: 3D fix, 12 satellites, HDOP 0.7 / VDOP 1.0; no geoid model, so
        # the ellipsoid altitude equals AMSL (as fc.geo). h/v/vel accuracy [mm, mm, mm/s].
        return P["GPS_RAW_INT"].payload(
            int(fc.time_us), mavlink.GPS_FIX_TYPE_3D_FIX, _i(lat * 1e7, -900000000, 900000000),
            _i(lon * 1e7, -1800000000, 1800000000), alt_mm, 70, 100,
            _i(speed * 100.0, 0, UINT16_MAX - 1), cog, 12, alt_mm, 300, 500, 100, 0, 0)

    def home_position(self) -> bytes:
        fc = self.fc
        lat, lon, alt = fc.home
        # home is the origin of the local NED frame
        return P["HOME_POSITION"].payload(
            _i(lat * 1e7, -900000000, 900000000), _i(lon * 1e7, -1800000000, 1800000000),
            _i(alt * 1000.0, -(2**31), 2**31 - 1), 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0),
            0.0, 0.0, 0.0, int(fc.time_us))

    def battery_status(self) -> bytes:
        fc = self.fc
        volt, amp, remaining = fc.battery
        params = fc.params
        state = mavlink.MAV_BATTERY_CHARGE_STATE_OK
        if math.isfinite(remaining):
            if remaining <= params.get("BAT_EMERGEN_THR"):
                state = mavlink.MAV_BATTERY_CHARGE_STATE_EMERGENCY
            elif remaining <= params.get("BAT_CRIT_THR"):
                state = mavlink.MAV_BATTERY_CHARGE_STATE_CRITICAL
            elif remaining <= params.get("BAT_LOW_THR"):
                state = mavlink.MAV_BATTERY_CHARGE_STATE_LOW
        # no per-cell voltages: voltages[0] carries the pack voltage, the rest "unknown"
        voltages = (_i(volt * 1000.0, 0, UINT16_MAX - 1, UINT16_MAX),) + (UINT16_MAX,) * 9
        return P["BATTERY_STATUS"].payload(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, INT16_MAX,
            voltages, _i(amp * 100.0, -1, INT16_MAX, -1), -1, -1,
            _i(remaining * 100.0, 0, 100, -1), 0, state, (0, 0, 0, 0), 0, 0)

    def vfr_hud(self) -> bytes:
        fc = self.fc
        vn, ve, vd = _list(fc.vel_ned_m_s)
        speed = math.hypot(vn, ve)  # no wind: airspeed = ground speed
        outputs = _list(fc.actuator_outputs())
        throttle = sum(outputs) / len(outputs) * 100.0 if outputs else 0.0
        heading = _cdeg(quat.heading_of_t(*fc.quat.tolist()))
        heading = heading // 100 if heading != UINT16_MAX else 0
        return P["VFR_HUD"].payload(speed, speed, heading, _i(throttle, 0, 100),
                                    self._geodetic()[2], -vd)

    def servo_output_raw(self) -> bytes:
        # PWM-like view of the normalised outputs: 1000 µs = 0, 2000 µs = 1
        pwm = [_i(1000.0 + 1000.0 * u, 1000, 2000, 1000) for u in _list(self.fc.actuator_outputs())]
        pwm = (pwm + [0] * 16)[:16]
        return P["SERVO_OUTPUT_RAW"].payload(int(self.fc.time_us) & 0xFFFFFFFF, 0, *pwm)

    def actuator_output_status(self) -> bytes:
        outputs = _list(self.fc.actuator_outputs())[:32]
        active = (1 << len(outputs)) - 1
        return P["ACTUATOR_OUTPUT_STATUS"].payload(int(self.fc.time_us), active,
                                                   outputs + [0.0] * (32 - len(outputs)))

    def highres_imu(self) -> bytes:
        fc = self.fc
        s = _sensors(fc)
        if s is not None:  # the simulated sensors' latest readings (sim/sensors.py)
            gx, gy, gz, ax, ay, az = _list(s.imu)
            mx, my, mz = _list(s.mag_frd_gauss)
            return P["HIGHRES_IMU"].payload(
                int(fc.time_us), ax, ay, az, gx, gy, gz, mx, my, mz, s.baro_pa / 100.0, 0.0,
                s.baro_alt_amsl_m, s.baro_temp_c, 0x1BFF, 0)  # all but diff pressure
        ax, ay, az = _list(fc.accel_frd_m_s2)
        gx, gy, gz = _list(fc.rate_frd_rad_s)
        # accel + gyro only (fields_updated bits 0..5); no magnetometer/baro model
        return P["HIGHRES_IMU"].payload(int(fc.time_us), ax, ay, az, gx, gy, gz, 0.0, 0.0,
                                        0.0, 0.0, 0.0, 0.0, 0.0, 0x3F, 0)

    def wind_cov(self) -> bytes:
        """The estimator's wind (PX4 mavlink streams/WIND_COV.hpp: north/east of the wind
        estimate, variances summed, altitude AMSL; the accuracies 0 as PX4). With the truth
        estimator wind_z is the plant's vertical wind (PX4's EKF2 estimates none: 0)."""
        fc = self.fc
        wind, var_h, var_v = fc.wind_estimate
        wx, wy, wz = _list(wind)
        return P["WIND_COV"].payload(int(fc.time_us), wx, wy, wz, float(var_h), float(var_v),
                                     float(self._geodetic()[2]), 0.0, 0.0)

    def scaled_imu(self) -> bytes:
        fc = self.fc
        s = _sensors(fc)
        if s is None:
            gx, gy, gz = _list(fc.rate_frd_rad_s)
            ax, ay, az = _list(fc.accel_frd_m_s2)
            mag, temp = (0.0, 0.0, 0.0), 0.0
        else:
            gx, gy, gz, ax, ay, az = _list(s.imu)
            mag, temp = _list(s.mag_frd_gauss), s.baro_temp_c
        mg = [_i(a / 9.80665 * 1000.0, -32768, 32767) for a in (ax, ay, az)]  # [mG]
        mrad = [_i(g * 1000.0, -32768, 32767) for g in (gx, gy, gz)]  # [mrad/s]
        mgauss = [_i(m * 1000.0, -32768, 32767) for m in mag]  # [mgauss]
        return P["SCALED_IMU"].payload(self._ms(), *mg, *mrad, *mgauss,
                                       _i(temp * 100.0, -32768, 32767))

    def scaled_pressure(self) -> bytes:
        fc = self.fc
        s = _sensors(fc)
        if s is None:  # ideal mode: the ISA at the true altitude, no noise
            alt = fc.home[2] - float(fc.pos_ned_m[2])
            press_pa, temp_c = isa_pressure_pa(alt), isa_temperature_c(alt)
        else:
            press_pa, temp_c = s.baro_pa, s.baro_temp_c
        return P["SCALED_PRESSURE"].payload(self._ms(), press_pa / 100.0, 0.0,
                                            _i(temp_c * 100.0, -32768, 32767), 0)

    def sim_state(self) -> bytes:
        """The plant's true state (ArduPilot's SIMSTATE role in common's SIM_STATE), for
        evaluating the estimate; off unless requested."""
        fc = self.fc
        x, accel = fc.sim_truth()
        w, qx, qy, qz = _list(x[6:10])
        roll, pitch, yaw = _list(quat.to_euler(x[6:10]))
        lat, lon, alt = fc.truth()[2]
        ax, ay, az = _list(accel)
        gx, gy, gz = _list(x[10:13])
        vn, ve, vd = _list(x[3:6])
        return P["SIM_STATE"].payload(
            w, qx, qy, qz, roll, pitch, yaw, ax, ay, az, gx, gy, gz, lat, lon, alt, 0.0, 0.0,
            vn, ve, vd, _i(lat * 1e7, -900000000, 900000000),
            _i(lon * 1e7, -1800000000, 1800000000))

    def estimator_status(self) -> bytes:
        fc = self.fc
        flags, ratios, acc = estimator_report(fc.estimator)
        return P["ESTIMATOR_STATUS"].payload(int(fc.time_us), flags, *ratios, *acc)

    def mission_current(self) -> bytes:
        fc = self.fc
        # total excludes a home item 0 (ArduPilot), so on the last item seq == total
        total = len(fc.mission.items)
        mode = 1 if self.dialect.mission_mode() else 2  # MISSION_MODE: in mission / suspended
        seq = fc.mission.current_seq + self.dialect.mission_offset
        return P["MISSION_CURRENT"].payload(
            _i(seq, 0, UINT16_MAX), total if total else UINT16_MAX, int(fc.mission_state), mode)

    def simstate(self) -> bytes:
        """SIMSTATE (ardupilotmega): the plant's true attitude, rates and position, which
        a ground tool compares with what the estimator reports."""
        fc = self.fc
        q, rate, (lat, lon, _) = fc.truth()
        r, p, y = _list(quat.to_euler(q))
        ax, ay, az = _list(fc.accel_frd_m_s2)
        wx, wy, wz = _list(rate)
        return P["SIMSTATE"].payload(r, p, y, ax, ay, az, wx, wy, wz,
                                     _i(lat * 1e7, -900000000, 900000000),
                                     _i(lon * 1e7, -1800000000, 1800000000))

    def timing(self) -> list[bytes]:
        """The loop-timing report, one NAMED_VALUE_FLOAT per figure (names: timing_name)."""
        ms = self._ms()
        packer = P["NAMED_VALUE_FLOAT"]
        return [packer.payload(ms, timing_name(key).encode(), float(value))
                for key, value in self.fc.timing_report().items()]


def timing_name(key: str) -> str:
    """NAMED_VALUE_FLOAT name of a ``fc.timing_report()`` key: ``T_`` + key in capitals,
    unit suffix (``_us``, ``_pct``) dropped, cut to MAVLink's 10 characters.

    ``load_pct`` -> ``T_LOAD``, ``att_p99_us`` -> ``T_ATT_P99``, ``slips`` -> ``T_SLIPS``,
    ``late_max_us`` -> ``T_LATE_MAX``. (``TIMING_`` would leave 3 characters.)
    """
    for suffix in ("_us", "_pct"):
        if key.endswith(suffix):
            key = key[: -len(suffix)]
    return ("T_" + key.upper())[:10]


@dataclass(frozen=True)
class StreamSpec:
    """One row of the stream table."""

    name: str  # MAVLink message name
    rate_hz: float  # default rate; 0 = only on request / SET_MESSAGE_INTERVAL
    build: Callable[[Telemetry], bytes]
    msg_id: int = field(init=False)  # from the packer, for the send of every sample
    crc_extra: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "msg_id", P[self.name].msg_id)
        object.__setattr__(self, "crc_extra", P[self.name].crc_extra)


# fmt: off
#   message                  default [Hz]  builder           (docs/MAVLINK.md section 3)
STREAMS: tuple[StreamSpec, ...] = (
    StreamSpec("ATTITUDE",               50.0, Telemetry.attitude),
    StreamSpec("ATTITUDE_QUATERNION",    50.0, Telemetry.attitude_quaternion),
    # (PX4 SITL's GCS link's rate: ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink,
    # "mavlink stream -r 50 -s LOCAL_POSITION_NED"; taken for this stream alone, which
    # puts it on the 20 ms grid of the other 50 Hz streams and the navigation row: at
    # 30 Hz two of every three fell between those ticks, each a tick of its own; that
    # file's 50 Hz GLOBAL_POSITION_INT and SERVO_OUTPUT_RAW stay at 10 Hz here)
    StreamSpec("LOCAL_POSITION_NED",     50.0, Telemetry.local_position_ned),
    StreamSpec("GLOBAL_POSITION_INT",    10.0, Telemetry.global_position_int),
    StreamSpec("SYS_STATUS",              2.0, Telemetry.sys_status),
    StreamSpec("EXTENDED_SYS_STATE",      2.0, Telemetry.extended_sys_state),
    StreamSpec("GPS_RAW_INT",             5.0, Telemetry.gps_raw_int),
    StreamSpec("HOME_POSITION",           0.5, Telemetry.home_position),
    StreamSpec("BATTERY_STATUS",          1.0, Telemetry.battery_status),
    StreamSpec("VFR_HUD",                 4.0, Telemetry.vfr_hud),
    StreamSpec("SERVO_OUTPUT_RAW",       10.0, Telemetry.servo_output_raw),
    StreamSpec("ACTUATOR_OUTPUT_STATUS", 10.0, Telemetry.actuator_output_status),
    StreamSpec("MISSION_CURRENT",         1.0, Telemetry.mission_current),  # + on change
    StreamSpec("HIGHRES_IMU",             0.0, Telemetry.highres_imu),  # MAVSDK telemetry.imu
    StreamSpec("SCALED_IMU",              0.0, Telemetry.scaled_imu),
    StreamSpec("SCALED_PRESSURE",         0.0, Telemetry.scaled_pressure),
    StreamSpec("ESTIMATOR_STATUS",        1.0, Telemetry.estimator_status),
    StreamSpec("SIM_STATE",               0.0, Telemetry.sim_state),  # truth, on request
    StreamSpec("WIND_COV",                0.5, Telemetry.wind_cov),  # PX4 normal mode: 0.5 Hz
    StreamSpec("SIMSTATE",                0.0, Telemetry.simstate),  # ArduPilot's SR0_EXTRA1
)
# fmt: on
STREAMS_BY_ID: dict[int, StreamSpec] = {s.msg_id: s for s in STREAMS}

#: MAVLink ids that REQUEST_MESSAGE can produce besides the streams
ON_REQUEST = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: Telemetry.autopilot_version,
              mavlink.MAVLINK_MSG_ID_HEARTBEAT: Telemetry.heartbeat}


#: a stream SET_MESSAGE_INTERVAL (re)starts has its first message at the next multiple of
#: this [µs of vehicle time] (of its interval, if shorter), then every interval: the
#: default streams start together at boot, on multiples of their intervals, and the
#: navigation row runs on this grid (FC_NAV_RATE 50 Hz), so a re-rated 50 Hz stream still
#: shares their ticks; started at an arbitrary tick it made ticks of its own between them
#: (in a compiled flight a Python tick each, fc/segment.py)
PHASE_GRID_US = 20_000


class StreamScheduler:
    """Per-stream intervals [µs of simulated time] and deadlines.

    Parameters
    ----------
    min_interval_us : int
        Fastest allowed stream; faster requests are clamped to it (the endpoint passes one
        attitude tick: 1/FC_ATT_RATE, 2000 µs at the default 500 Hz).
    """

    #: slowest interval SET_MESSAGE_INTERVAL accepts [µs]; longer is refused as absurd
    MAX_INTERVAL_US = 60_000_000

    def __init__(self, min_interval_us: int = 1000, on_at_boot: bool = True):
        self.min_interval_us = max(1, int(min_interval_us))
        self.specs = STREAMS
        # ArduPilot sends nothing but HEARTBEAT until a stream is asked for
        self.interval_us: list[int] = [self.default_interval_us(s) if on_at_boot else 0
                                       for s in STREAMS]
        self._next_us: list[int | None] = [None] * len(STREAMS)
        #: no stream is due before this [µs]: most ticks stop here (-1: look again)
        self.next_due_us = -1
        #: (deadline [µs], first table index, (indices, specs, interval)) per group of
        #: streams on with the same deadline and interval (see due); built from these
        self._heap: list[tuple] = []
        self._heap_intervals: list[int] | None = None
        self._index = {s.msg_id: i for i, s in enumerate(STREAMS)}
        #: called after :meth:`set_interval` (the endpoint's task then looks again at once)
        self.on_change: Callable[[], None] | None = None

    def copy(self) -> StreamScheduler:
        """The same intervals and deadlines, to diverge from here (one link's own set)."""
        self._sync()
        new = StreamScheduler(self.min_interval_us)
        new.interval_us = list(self.interval_us)
        new._next_us = list(self._next_us)
        new.on_change = self.on_change
        return new

    @staticmethod
    def default_interval_us(spec: StreamSpec) -> int:
        return int(round(1e6 / spec.rate_hz)) if spec.rate_hz > 0 else 0

    def due(self, now_us: int) -> list[StreamSpec]:
        """The streams to send at ``now_us`` (advances their deadlines), in table order.

        A heap of the deadlines of the streams that are on, one entry per group of
        streams with the same interval and deadline (they stay together: ATTITUDE and
        ATTITUDE_QUATERNION, the 10 Hz ones...), so a call touches the due groups only,
        not the table. Rebuilt when an interval changed (``set_interval``, or
        ``interval_us`` edited in place: compared with the copy the heap was built from);
        ``_next_us`` is brought up to date from it then (:meth:`_sync`)."""
        if now_us < self.next_due_us:
            return []
        if self.next_due_us < 0 or self.interval_us != self._heap_intervals:
            fresh = self._rebuild(now_us)
        else:
            fresh = ()
        heap = self._heap
        out: list[StreamSpec] = []
        if heap and heap[0][0] <= now_us:
            # each due group's next deadline in its place (one heapreplace: the group is
            # not due again at now_us), until the earliest is in the future
            t, first, group = heap[0]
            due = None
            while True:
                interval = group[2]
                t += interval
                if t <= now_us:  # a stall: one interval from now, no burst to catch up
                    t = now_us + interval
                heapreplace(heap, (t, first, group))
                t, first, nxt = heap[0]
                if t > now_us:
                    break
                if due is None:
                    due = [group]
                group = nxt
                due.append(group)
            if due is None:
                out = list(group[1])
            else:  # several groups: their streams in table order
                specs = self.specs
                out = [specs[i] for i in sorted(i for g in due for i in g[0])]
        for entry in fresh:  # started now: due at the next call, not this one
            heappush(heap, entry)
        # nothing on: look again in a second
        self.next_due_us = heap[0][0] if heap else now_us + 1_000_000
        return out

    def _sync(self) -> None:
        """``_next_us`` from the heap (the deadlines due() advanced there)."""
        nxt = self._next_us
        for t, _, (indices, _, _) in self._heap:
            for i in indices:
                nxt[i] = t

    def _rebuild(self, now_us: int) -> list[tuple]:
        """The heap from ``_next_us`` and ``interval_us``; returns the entries of the streams
        on that had no deadline yet (started at ``now_us``, first due at the next call: on
        the first tick every stream starts, so streams of commensurate rates share ticks
        and go out in one datagram, Transport.begin_batch)."""
        self._sync()
        self._heap_intervals = list(self.interval_us)
        groups: dict[tuple, list[int]] = {}
        for i, interval in enumerate(self.interval_us):
            if interval <= 0:
                continue
            t = self._next_us[i]
            if t is None:
                self._next_us[i] = now_us
                key = (None, interval)
            else:
                key = (t, interval)
            groups.setdefault(key, []).append(i)
        heap, fresh = [], []
        for (t, interval), indices in groups.items():
            group = (tuple(indices), tuple(self.specs[i] for i in indices), interval)
            if t is None:
                fresh.append((now_us, indices[0], group))
            else:
                heap.append((t, indices[0], group))
        heapify(heap)
        self._heap = heap
        return fresh

    def interval_of(self, msg_id: int) -> int | None:
        """Interval [µs] of a stream (0 = off), None if ``msg_id`` is not a stream."""
        i = self._index.get(msg_id)
        return None if i is None else self.interval_us[i]

    def set_interval(self, msg_id: int, interval_us: int, now_us: int,
                     min_interval_us: int | None = None) -> int:
        """Apply SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else clamped.

        Returns the interval now in force [µs] (0 = off). The caller has validated
        ``msg_id`` and the range; ``min_interval_us`` overrides the fastest allowed.
        """
        floor = self.min_interval_us if min_interval_us is None else max(1, min_interval_us)
        i = self._index[msg_id]
        if interval_us < 0:
            value = 0
        elif interval_us == 0:
            value = self.default_interval_us(self.specs[i])
        else:
            value = max(int(interval_us), floor)
        self._sync()
        self._heap = []  # _next_us holds the deadlines until the next due() rebuilds it
        self.interval_us[i] = value
        # the first message on the stream grid (at most PHASE_GRID_US from now), then
        # every interval
        grid = min(value, PHASE_GRID_US) if value > 0 else 1
        self._next_us[i] = -(-now_us // grid) * grid
        self.next_due_us = -1
        if self.on_change is not None:
            self.on_change()
        return value
