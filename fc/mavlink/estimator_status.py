"""The estimator's state in MAVLink terms: ESTIMATOR_STATUS fields and SYS_STATUS health.

MAVSDK's health plugin (telemetry_impl.cpp, process_sys_status) reads
``is_global_position_ok`` from the GPS bit being present, enabled and healthy, derives
``is_local_position_ok`` from it (no flow/vision here), and ``is_armable`` from the
PREARM_CHECK bit; QGroundControl shows the same bits. So: the GPS bit is unhealthy while
the EKF is not fusing GPS, the AHRS bit while its attitude is not aligned or not finite.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from fc.estimator.ekf import ES

_F = mavlink
#: what a perfect estimate reports (truth estimator)
FLAGS_GOOD = (_F.ESTIMATOR_ATTITUDE | _F.ESTIMATOR_VELOCITY_HORIZ | _F.ESTIMATOR_VELOCITY_VERT
              | _F.ESTIMATOR_POS_HORIZ_REL | _F.ESTIMATOR_POS_HORIZ_ABS
              | _F.ESTIMATOR_POS_VERT_ABS)
#: dead reckoning without GPS: attitude and height from IMU/baro/mag, horizontal predicted
FLAGS_NO_GPS = (_F.ESTIMATOR_ATTITUDE | _F.ESTIMATOR_VELOCITY_VERT | _F.ESTIMATOR_POS_VERT_ABS
                | _F.ESTIMATOR_PRED_POS_HORIZ_REL | _F.ESTIMATOR_PRED_POS_HORIZ_ABS)


def estimator_unhealthy_bits(est) -> int:
    """SYS_STATUS sensor bits the estimator's state makes unhealthy."""
    bits = 0
    if not est.healthy:
        bits |= _F.MAV_SYS_STATUS_AHRS
    if not est.gps_ok():
        bits |= _F.MAV_SYS_STATUS_SENSOR_GPS
    return bits


def estimator_report(est) -> tuple[int, tuple[float, ...], tuple[float, float]]:
    """(flags, (vel, pos_horiz, pos_vert, mag, hagl, tas) test ratios, (eph, epv) [m]).

    A test ratio is the innovation over its gate, sqrt(nu^2 / (gate^2 S)): above 1 the
    measurement was rejected (as EKF2's estimator_status)."""
    ekf = None if est is None else est.ekf
    if ekf is None:  # no estimator, or the truth: a perfect estimate
        return FLAGS_GOOD, (0.0,) * 6, (0.0, 0.0)
    if not ekf.aligned:
        return 0, (0.0,) * 6, (0.0, 0.0)
    flags = FLAGS_GOOD if est.gps_ok() else FLAGS_NO_GPS
    r = {k: math.sqrt(max(v, 0.0)) for k, v in ekf.test_ratio.items()}
    sd = ekf.sd(ES.pos_ned_m)
    return flags, (r["vel"], r["pos"], r["hgt"], r["mag"], 0.0, 0.0), \
        (float(math.hypot(sd[0], sd[1])), float(sd[2]))
