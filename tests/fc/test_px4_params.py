"""PX4's names mean PX4's values: every PX4-named parameter against PX4's own definition.

A ground station that knows PX4 shows these names with PX4's metadata (QGroundControl's
parameter editor, MAVSDK's param plugin users), so a PX4 name must keep PX4's type, unit,
enum values and default, and accept no value PX4's range excludes. The table below is
copied from PX4-Autopilot's parameter files (module ``*_params.yaml`` / ``*_params.c``) at
the commit given per file; where this vehicle deviates, the deviation is listed with its
reason, and the test fails when a deviation is not listed or a listed one has gone.
Parameters PX4 does not have carry a prefix PX4 does not use (``CTRL_``, ``FC_``, ``QC_``,
``LQR_``: none of PX4's parameter files defines a name with these prefixes), or are the
simulator's ``SIM_`` parameters that ArduPilot SITL names (SIM_WIND_SPD, SIM_SHOVE_X ...:
PX4 does not define these names, PX4's own SIM_BAT_* are in the table).
"""

import math

import pytest

from fc.params import ParamError, ParamStore, ParamType, build_specs, migrate_v1
from sim.airframe import load_airframe

I, F = ParamType.INT32, ParamType.REAL32
INF = math.inf

# PX4-Autopilot files (path @ commit) the rows were read from
COMMANDER = "src/modules/commander/commander_params.yaml @ 00fdcaa3c7700c3c36631bc1a5f963b6c3b3276f"
MAVLINK = "src/modules/mavlink/mavlink_params.yaml @ 0d4bfd42f92e6f15eee6b1dde33e0a1e582ab160"
MISSION = "src/modules/navigator/mission_params.yaml @ 0a2da854233df11202642519813172e29e52a84b"
NAVIGATOR = "src/modules/navigator/navigator_params.yaml @ 014866564299bf6818138f8591403a208571f100"
RTL = "src/modules/navigator/rtl_params.yaml @ 086d1653b992d81eaf4feafd2a5bf21ff190f307"
GEOFENCE = "src/modules/navigator/geofence_params.yaml @ 20164f53552dfc988f75c866d70102107c83029d"
MPC_AUTO = ("src/modules/mc_pos_control/multicopter_autonomous_params.yaml @ "
            "27a05b2c9e743cb91991347313b6b29cee3737c2")
MPC_LIMITS = ("src/modules/mc_pos_control/multicopter_position_control_limits_params.yaml @ "
              "0d67d76adabb747ccb15470e64f10e72e35726fc")
MPC_ALT = ("src/modules/mc_pos_control/multicopter_altitude_mode_params.yaml @ "
           "64a7e0c0a87cb40af03cfb35bc77659013a37c38")
MPC_TKO = ("src/modules/mc_pos_control/multicopter_takeoff_land_params.yaml @ "
           "149d4358c778aac78db342d83c49253f5ce76572")
MPC_POSMODE = ("src/modules/mc_pos_control/multicopter_position_mode_params.yaml @ "
               "05cb49b30913e3a1393f1061f8b58fab3b7e9ae0")
MPC_STAB = ("src/modules/mc_pos_control/multicopter_stabilized_mode_params.yaml @ "
            "0d67d76adabb747ccb15470e64f10e72e35726fc")
MPC_POSCTL = ("src/modules/mc_pos_control/multicopter_position_control_params.yaml @ "
              "3f37953fe9dec3723a320d1ab69fe3582eecd44d")
ACRO = "src/modules/mc_rate_control/mc_acro_params.yaml @ f781c2885af81a59073eef47a0479e567eee83eb"
MPC_C = "src/modules/mc_pos_control/mc_pos_control_params.c (PX4 1.13, MPC_HOLD_DZ and expos)"
BATTERY = "src/lib/battery/battery_params_common.c @ 08ac0ca9459cd231283f9b277042cf56fc09394f"
SIM_BAT_C = ("src/modules/simulation/battery_simulator/battery_simulator_params.c @ "
             "dd0e187eecd6849ef1a2db829be6e9aae949602c (PX4 <= 1.15; later PX4 drains by current, "
             "SIM_BAT_I_IDLE/SIM_BAT_I_MOT)")
SIM_BAT_Y = ("src/modules/simulation/battery_simulator/battery_simulator_params.yaml @ "
             "13bd7b2af68aea8568b05e8d2c558b35bcea6cbc")
SYSTEM = "PX4 parameter reference, group System (SYS_AUTOSTART)"
SYS_FAILURE = "PX4 parameter reference, group Failure Detector (SYS_FAILURE_EN, boolean)"
#: a PX4 boolean: 0/1, however the labels read
BOOLEAN = "boolean"
EKF2 = "src/modules/ekf2/module.yaml @ 02e5d22ee36f5062c72204343e58d69217206a72"
EKF2_GYRB = "src/modules/ekf2/params_gyro_bias.yaml @ 1e944a5a8cc08b2bd95dc978ce006eb5a1980128"
EKF2_ACCB = "src/modules/ekf2/params_accel_bias.yaml @ 19fb21db7e9c829180d8f6f0a490d9cdb299ce1c"
EKF2_GNSS = "src/modules/ekf2/params_gnss.yaml @ 01a986dbce2e6fea5bde8ab2747f2c1c0e2f32c4"
EKF2_GNSS_115 = ("src/modules/ekf2/params_gnss.yaml, PX4 1.15 (PX4 1.18 moves it to "
                 "SENS_GPS0_DELAY)")
EKF2_BARO = "src/modules/ekf2/params_barometer.yaml @ 11944d1790a546f825f2d90f690d28809ebe06b2"
EKF2_MAG = "src/modules/ekf2/params_magnetometer.yaml @ 11944d1790a546f825f2d90f690d28809ebe06b2"
EKF2_C = "src/modules/ekf2/ekf2_params.c @ 014b89c74117e57138c8a77c573496e9e2337692"
EKF2_DRAG = "src/modules/ekf2/params_drag.yaml @ 15c4f0887da95b50c9b17e2a64dabe42dbd7a683"
EKF2_WIND = "src/modules/ekf2/params_wind.yaml @ 1e944a5a8cc08b2bd95dc978ce006eb5a1980128"

DISABLED_HOLD_RTL_LAND = {0: "Disabled", 1: "Hold mode", 2: "Return mode", 3: "Land mode",
                          5: "Terminate", 6: "Disarm"}

# name: (type, default, min, max, unit, enum values or None, source)
PX4 = {
    "MAV_SYS_ID": (I, 1, 1, 250, "", None, MAVLINK),
    "MAV_COMP_ID": (I, 1, 1, 250, "", None, MAVLINK),
    "SYS_AUTOSTART": (I, 0, 0, 9999999, "", None, SYSTEM),
    "COM_RC_IN_MODE": (I, 3, 0, 8, "", {
        0: "RC only", 1: "MAVLink only", 2: "RC or MAVLink with fallback",
        3: "RC or MAVLink keep first", 4: "Disable manual control",
        5: "Prio: RC > MAVL 1 > MAVL 2", 6: "Prio: MAVL 1 > MAVL 2 > RC",
        7: "Prio: RC > MAVL 2 > MAVL 1", 8: "Prio: MAVL 2 > MAVL 1 > RC"}, COMMANDER),
    "MIS_TAKEOFF_ALT": (F, 2.5, 0, INF, "m", None, MISSION),
    "NAV_ACC_RAD": (F, 10.0, 0.05, 200.0, "m", None, NAVIGATOR),
    "MPC_XY_CRUISE": (F, 5.0, 3, 20, "m/s", None, MPC_AUTO),
    "MPC_XY_VEL_MAX": (F, 12.0, 0, 20, "m/s", None, MPC_LIMITS),
    "MPC_Z_VEL_MAX_UP": (F, 3.0, 0.5, 8, "m/s", None, MPC_LIMITS),
    "MPC_Z_VEL_MAX_DN": (F, 1.5, 0.5, 4, "m/s", None, MPC_LIMITS),
    "MPC_ACC_HOR": (F, 3.0, 2, 15, "m/s^2", None, MPC_AUTO),
    "MPC_ACC_UP_MAX": (F, 4.0, 2, 15, "m/s^2", None, MPC_ALT),
    "MPC_ACC_DOWN_MAX": (F, 3.0, 2, 15, "m/s^2", None, MPC_ALT),
    "MPC_LAND_SPEED": (F, 0.7, 0.6, INF, "m/s", None, MPC_TKO),
    "MPC_LAND_ALT2": (F, 5.0, 0, 122, "m", None, MPC_TKO),
    "MPC_TKO_SPEED": (F, 1.5, 1, 5, "m/s", None, MPC_TKO),
    "MPC_VEL_MANUAL": (F, 10.0, 3, 20, "m/s", None, MPC_POSMODE),
    "MPC_MAN_TILT_MAX": (F, 35.0, 1, 70, "deg", None, MPC_STAB),
    "MPC_MAN_Y_MAX": (F, 150.0, 0, 400, "deg/s", None, MPC_STAB),
    "MPC_HOLD_DZ": (F, 0.1, 0, 1, "", None, MPC_C),
    "MPC_XY_MAN_EXPO": (F, 0.6, 0, 1, "", None, MPC_C),
    "MPC_Z_MAN_EXPO": (F, 0.6, 0, 1, "", None, MPC_C),
    "MPC_YAW_EXPO": (F, 0.6, 0, 1, "", None, MPC_C),
    "MPC_MANTHR_MIN": (F, 0.08, 0, 1, "norm", None, MPC_STAB),
    "MPC_THR_CURVE": (I, 0, 0, 2, "", {
        0: "Rescale to estimate", 1: "No rescale", 2: "Rescale to parameter"}, MPC_STAB),
    "MPC_THR_HOVER": (F, 0.5, 0.1, 0.8, "norm", None, MPC_POSCTL),
    "MPC_THR_MAX": (F, 1.0, 0, 1, "norm", None, MPC_LIMITS),
    "MC_ACRO_R_MAX": (F, 100.0, 0, 1800, "deg/s", None, ACRO),
    "MC_ACRO_P_MAX": (F, 100.0, 0, 1800, "deg/s", None, ACRO),
    "MC_ACRO_Y_MAX": (F, 100.0, 0, 1800, "deg/s", None, ACRO),
    "MC_ACRO_EXPO": (F, 0.0, 0, 1, "", None, ACRO),
    "MC_ACRO_EXPO_Y": (F, 0.0, 0, 1, "", None, ACRO),
    "MC_ACRO_SUPEXPO": (F, 0.0, 0, 0.95, "", None, ACRO),
    "MC_ACRO_SUPEXPOY": (F, 0.0, 0, 0.95, "", None, ACRO),
    "COM_RCL_EXCEPT": (I, 0, 0, 31, "", None, COMMANDER),  # a bitmask, bits 0..4
    "RTL_RETURN_ALT": (F, 60.0, 0, INF, "m", None, RTL),
    "RTL_DESCEND_ALT": (F, 30.0, 0, INF, "m", None, RTL),
    "RTL_LAND_DELAY": (F, 0.0, -1, INF, "s", None, RTL),
    "COM_DISARM_LAND": (F, 2.0, -INF, INF, "s", None, COMMANDER),
    "COM_DISARM_PRFLT": (F, 10.0, -INF, INF, "s", None, COMMANDER),
    "COM_OF_LOSS_T": (F, 1.0, 0, 60, "s", None, COMMANDER),
    "COM_RC_LOSS_T": (F, 0.5, 0, 35, "s", None, COMMANDER),
    "COM_OBL_RC_ACT": (I, 0, 0, 7, "", {
        0: "Position mode", 1: "Altitude mode", 2: "Stabilized", 3: "Return mode",
        4: "Land mode", 5: "Hold mode", 6: "Terminate", 7: "Disarm"}, COMMANDER),
    "COM_DL_LOSS_T": (I, 10, 5, 300, "s", None, COMMANDER),
    "NAV_DLL_ACT": (I, 0, 0, 6, "", DISABLED_HOLD_RTL_LAND, COMMANDER),
    "NAV_RCL_ACT": (I, 2, 1, 7, "", {
        1: "Hold mode", 2: "Return mode", 3: "Land mode", 5: "Terminate", 6: "Disarm",
        7: "Hold mode (no failsafe)"}, COMMANDER),
    "COM_LOW_BAT_ACT": (I, 0, 0, 3, "", {
        0: "Warning", 2: "Land mode", 3: "Return at critical level, land at emergency level"},
        COMMANDER),
    "BAT_LOW_THR": (F, 0.15, 0.12, 0.4, "norm", None, BATTERY),
    "BAT_CRIT_THR": (F, 0.07, 0.05, 0.1, "norm", None, BATTERY),
    "BAT_EMERGEN_THR": (F, 0.05, 0.03, 0.07, "norm", None, BATTERY),
    "GF_ACTION": (I, 2, 0, 5, "", {
        0: "None", 1: "Warning", 2: "Hold mode", 3: "Return mode", 4: "Terminate",
        5: "Land mode"}, GEOFENCE),
    "GF_MAX_HOR_DIST": (F, 0.0, 0, 10000, "m", None, GEOFENCE),
    "GF_MAX_VER_DIST": (F, 0.0, 0, 10000, "m", None, GEOFENCE),
    "SIM_BAT_DRAIN": (F, 60.0, 1, 86400, "s", None, SIM_BAT_C),
    "SIM_BAT_MIN_PCT": (F, 50.0, 0, 100, "%", None, SIM_BAT_Y),
    "SYS_FAILURE_EN": (I, 0, 0, 1, "", BOOLEAN, SYS_FAILURE),
    "EKF2_PREDICT_US": (I, 10000, 1000, 20000, "us", None, EKF2),
    "EKF2_GYR_NOISE": (F, 0.015, 0.0001, 0.1, "rad/s", None, EKF2),
    "EKF2_ACC_NOISE": (F, 0.35, 0.01, 1.0, "m/s^2", None, EKF2),
    "EKF2_GYR_B_NOISE": (F, 0.001, 0.0, 0.01, "rad/s^2", None, EKF2_GYRB),
    "EKF2_ACC_B_NOISE": (F, 0.003, 0.0, 0.01, "m/s^3", None, EKF2_ACCB),
    "EKF2_GPS_P_NOISE": (F, 0.5, 0.01, 10.0, "m", None, EKF2_GNSS),
    "EKF2_GPS_V_NOISE": (F, 0.3, 0.01, 5.0, "m/s", None, EKF2_GNSS),
    "EKF2_GPS_P_GATE": (F, 5.0, 1.0, INF, "SD", None, EKF2_GNSS),
    "EKF2_GPS_V_GATE": (F, 5.0, 1.0, INF, "SD", None, EKF2_GNSS),
    "EKF2_GPS_DELAY": (F, 110.0, 0, 300, "ms", None, EKF2_GNSS_115),
    "EKF2_BARO_NOISE": (F, 3.5, 0.01, 15.0, "m", None, EKF2_BARO),
    "EKF2_BARO_GATE": (F, 5.0, 1.0, INF, "SD", None, EKF2_BARO),
    "EKF2_MAG_NOISE": (F, 0.05, 0.001, 1.0, "gauss", None, EKF2_MAG),
    "EKF2_MAG_GATE": (F, 3.0, 1.0, INF, "SD", None, EKF2_MAG),
    "EKF2_REQ_NSATS": (I, 6, 4, 12, "", None, EKF2_C),
    "EKF2_REQ_EPH": (F, 3.0, 2, 100, "m", None, EKF2_C),
    "EKF2_ANGERR_INIT": (F, 0.1, 0.0, 0.5, "rad", None, EKF2),
    "EKF2_GBIAS_INIT": (F, 0.1, 0.0, 0.2, "rad/s", None, EKF2_C),
    "EKF2_ABIAS_INIT": (F, 0.2, 0.0, 0.5, "m/s^2", None, EKF2_C),
    "EKF2_DRAG_CTRL": (I, 0, 0, 1, "", BOOLEAN, EKF2_DRAG),
    "EKF2_DRAG_NOISE": (F, 2.5, 0.5, 10.0, "(m/s^2)^2", None, EKF2_DRAG),
    "EKF2_BCOEF_X": (F, 100.0, 0.0, 200.0, "kg/m^2", None, EKF2_DRAG),
    "EKF2_BCOEF_Y": (F, 100.0, 0.0, 200.0, "kg/m^2", None, EKF2_DRAG),
    "EKF2_MCOEF": (F, 0.15, 0.0, 1.0, "1/s", None, EKF2_DRAG),
    "EKF2_WIND_NSD": (F, 0.05, 0.0, 1.0, "m/s^2/sqrt(Hz)", None, EKF2_WIND),
}

# (name, field): why this vehicle differs; a narrower range refuses values PX4 would take
DEVIATIONS = {
    ("EKF2_GBIAS_INIT", "default"): "0.02 rad/s: about twice the simulated gyro's turn-on bias "
                                    "sigma (SIM_GYRO_B0 0.0087 rad/s); PX4's 0.1 covers real "
                                    "IMUs and doubles the time to armable (tilt sigma 0.05 rad)",
    ("EKF2_ABIAS_INIT", "default"): "0.4 m/s^2: about twice the simulated accelerometer's "
                                    "turn-on bias sigma (SIM_ACC_B0 0.196 m/s^2)",
    ("EKF2_DRAG_CTRL", "default"): "1: the simulated thrust is along body z exactly (what "
                                   "drag fusion needs), so the EKF reports the wind",
    ("EKF2_BCOEF_X", "default"): "the airframe's quadratic drag as rho0 m / (2 c); 0 (off) "
                                 "for the x500, whose drag is linear only",
    ("EKF2_BCOEF_Y", "default"): "as EKF2_BCOEF_X",
    ("EKF2_MCOEF", "default"): "the airframe's linear drag per mass (x500: 0.25 N s/m / 2 kg "
                               "= 0.125 1/s)",
    ("SYS_AUTOSTART", "default"): "4001, the id PX4 SITL's generic quadcopter boots with",
    ("MIS_TAKEOFF_ALT", "min"): "0.5 m: a takeoff below it would not leave the land detector",
    ("MIS_TAKEOFF_ALT", "max"): "100 m",
    ("NAV_ACC_RAD", "default"): "2 m: corners are blended inside it",
    ("MPC_XY_VEL_MAX", "min"): "0.5 m/s: a path at 0 m/s would never move",
    ("MPC_LAND_SPEED", "max"): "3 m/s",
    ("RTL_RETURN_ALT", "max"): "150 m (PX4 1.15's maximum)",
    ("RTL_DESCEND_ALT", "max"): "150 m",
    ("RTL_LAND_DELAY", "max"): "300 s (PX4 1.15's maximum)",
    ("COM_DISARM_LAND", "min"): "-1 s",
    ("COM_DISARM_LAND", "max"): "20 s",
    ("COM_DISARM_PRFLT", "min"): "-1 s",
    ("COM_DISARM_PRFLT", "max"): "60 s",
    ("COM_OF_LOSS_T", "min"): "0.1 s: a zero timeout fails every offboard stream",
    ("SIM_BAT_DRAIN", "default"): "0: drain by rotor power and the airframe's capacity",
    ("SIM_BAT_DRAIN", "min"): "0 selects the physics drain",
    ("EKF2_GPS_P_GATE", "max"): "10 SD",
    ("EKF2_GPS_V_GATE", "max"): "10 SD",
    ("EKF2_BARO_GATE", "max"): "10 SD",
    ("EKF2_MAG_GATE", "max"): "10 SD",
}
#: the one bound that admits a value PX4 does not have (it means nothing in PX4)
EXTENSIONS = {("SIM_BAT_DRAIN", "min")}

OUR_PREFIXES = ("CTRL_", "FC_", "QC_", "LQR_", "SIM_")


@pytest.fixture(scope="module")
def store():
    return ParamStore(build_specs(load_airframe("x500")))


def differences(spec, row):
    ptype, default, lo, hi, unit, values, _source = row
    assert spec.type is ptype, f"{spec.name}: type {spec.type.name}, PX4 {ptype.name}"
    assert spec.unit == unit, f"{spec.name}: unit {spec.unit!r}, PX4 {unit!r}"
    if values == BOOLEAN:
        assert set(spec.values or (0, 1)) == {0, 1}, f"{spec.name}: a boolean in PX4"
    else:
        assert (spec.values or None) == values, f"{spec.name}: enum values differ from PX4's"
    assert (lo <= spec.min or (spec.name, "min") in EXTENSIONS) and spec.max <= hi, \
        f"{spec.name}: [{spec.min}, {spec.max}] accepts values outside PX4's [{lo}, {hi}]"
    found = set()
    if spec.default != pytest.approx(default):
        found.add("default")
    if spec.min != lo:
        found.add("min")
    if spec.max != hi:
        found.add("max")
    return found


def test_every_px4_name_means_what_it_means_in_px4(store):
    for name, row in PX4.items():
        spec = store.spec(name)
        found = differences(spec, row)
        listed = {f for (n, f) in DEVIATIONS if n == name}
        assert found == listed, f"{name}: differs from PX4 in {found}, listed {listed}"
        if "default" in found:  # the docs (generated from the description) say so
            assert "PX4" in spec.description, name


def test_parameters_px4_does_not_have_carry_our_prefixes(store):
    for spec in store.specs:
        if spec.name not in PX4:
            assert spec.name.startswith(OUR_PREFIXES), spec.name
    assert {s.name for s in store.specs} >= set(PX4)


@pytest.mark.parametrize(("name", "value"), [
    ("GF_ACTION", 6), ("NAV_DLL_ACT", 4), ("COM_LOW_BAT_ACT", 1), ("COM_OBL_RC_ACT", 8),
    ("NAV_RCL_ACT", 0), ("NAV_RCL_ACT", 4), ("COM_DL_LOSS_T", 2)])
def test_values_px4_does_not_define_are_refused(store, name, value):
    before = store[name]
    with pytest.raises(ParamError):
        store.set(name, value)
    assert store[name] == before


def test_a_version_1_file_is_read_in_px4_meanings(tmp_path, store):
    # version 1: GF_ACTION 2 = return, COM_OBL_ACT 1 = land, one vertical acceleration
    path = tmp_path / "params.json"
    path.write_text('{"format": "quadfc-params-1", "params": {"GF_ACTION": 2, '
                    '"COM_OBL_ACT": 1, "MPC_ACC_VERT": 5.0, "COM_DL_LOSS_T": 7.0, '
                    '"COM_LOW_BAT_ACT": 1}}')
    fresh = ParamStore(store.specs)
    assert fresh.load(path) == []
    assert (fresh["GF_ACTION"], fresh["COM_OBL_RC_ACT"], fresh["COM_LOW_BAT_ACT"]) == (3, 4, 3)
    assert fresh["MPC_ACC_UP_MAX"] == fresh["MPC_ACC_DOWN_MAX"] == 5.0
    assert fresh["COM_DL_LOSS_T"] == 7 and isinstance(fresh["COM_DL_LOSS_T"], int)
    assert migrate_v1({"GF_ACTION": 3}) == {"GF_ACTION": 5}  # land
    # a file written today is not migrated again
    fresh.save(path)
    again = ParamStore(store.specs)
    assert again.load(path) == [] and again["GF_ACTION"] == 3
