"""WGS84 geodesy in closed form, compiled: geodetic <-> ECEF <-> a local NED frame.

The local frame is the topocentric (east, north, up) frame at a home, rearranged to NED:
the ECEF offset from home rotated into home's north/east/down axes, exactly PROJ's
``+proj=cart +ellps=WGS84`` then ``+proj=topocentric`` pipeline. Both directions are
closed forms:

- geodetic -> ECEF: ``N(φ) = a / √(1 − e² sin²φ)``, ``X = (N + h) cos φ cos λ``,
  ``Y = (N + h) cos φ sin λ``, ``Z = (N (1 − e²) + h) sin φ`` (exact);
- ECEF -> geodetic: Heikkinen's closed form for the latitude (Heikkinen 1982, as in Zhu
  1993, "Conversion of Earth-centered Earth-fixed coordinates to geodetic coordinates",
  IEEE TAES 30(3)), then the height ``h = p cos φ + Z sin φ − a √(1 − e² sin²φ)``
  (stable at any latitude).

Kernels, so that the simulated GPS (sim/sensors.py) and the EKF's GPS fusion
(fc/estimator) convert each fix without a PROJ call; fc/geo.py's LocalFrame is the
object on top. tests/fc/test_geo.py holds both directions against PROJ (pyproj).
"""

from __future__ import annotations

import math

import numpy as np

from sim._jit import njit

#: WGS84 (NIMA TR8350.2): semi-major axis [m], flattening; derived e², b, e'²
WGS84_A_M, WGS84_F = 6378137.0, 1.0 / 298.257223563
_E2 = WGS84_F * (2.0 - WGS84_F)
_B = WGS84_A_M * (1.0 - WGS84_F)
_EP2 = _E2 / (1.0 - _E2)

#: a frame array: home's ECEF position [m] (3), then the rotation ECEF -> NED (row-major 9)
FRAME_SIZE = 12


@njit
def _ecef(lat_deg, lon_deg, h_m, out):
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    s, c = math.sin(lat), math.cos(lat)
    n = WGS84_A_M / math.sqrt(1.0 - _E2 * s * s)
    out[0] = (n + h_m) * c * math.cos(lon)
    out[1] = (n + h_m) * c * math.sin(lon)
    out[2] = (n * (1.0 - _E2) + h_m) * s


@njit
def geodetic_to_ned(lat_deg, lon_deg, alt_m, frame, out):
    """NED position [m] (``out``) of a geodetic point in the frame ``frame``
    (:func:`make_frame`)."""
    x = np.empty(3)
    _ecef(lat_deg, lon_deg, alt_m, x)
    dx, dy, dz = x[0] - frame[0], x[1] - frame[1], x[2] - frame[2]
    for i in range(3):
        out[i] = frame[3 + 3 * i] * dx + frame[4 + 3 * i] * dy + frame[5 + 3 * i] * dz


@njit
def ned_to_geodetic(n_m, e_m, d_m, frame):
    """(lat_deg, lon_deg, alt_m) of a NED position in the frame ``frame``."""
    x = frame[0] + frame[3] * n_m + frame[6] * e_m + frame[9] * d_m
    y = frame[1] + frame[4] * n_m + frame[7] * e_m + frame[10] * d_m
    z = frame[2] + frame[5] * n_m + frame[8] * e_m + frame[11] * d_m
    a, b, e2 = WGS84_A_M, _B, _E2
    p = math.sqrt(x * x + y * y)
    # Heikkinen: the latitude in closed form
    f = 54.0 * b * b * z * z
    g = p * p + (1.0 - e2) * z * z - e2 * (a * a - b * b)
    c = e2 * e2 * f * p * p / (g * g * g)
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    pp = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * e2 * e2 * pp)
    r0 = -pp * e2 * p / (1.0 + q) + math.sqrt(max(
        0.5 * a * a * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z * z / (q * (1.0 + q))
        - 0.5 * pp * p * p, 0.0))
    t = p - e2 * r0
    v = math.sqrt(t * t + (1.0 - e2) * z * z)
    z0 = b * b * z / (a * v)
    lat = math.atan2(z + _EP2 * z0, p)
    sl = math.sin(lat)
    h = p * math.cos(lat) + z * sl - a * math.sqrt(1.0 - e2 * sl * sl)
    return math.degrees(lat), math.degrees(math.atan2(y, x)), h


def make_frame(lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
    """The frame array of the local NED frame at a home (:data:`FRAME_SIZE`)."""
    frame = np.zeros(FRAME_SIZE)
    _ecef(float(lat_deg), float(lon_deg), float(alt_m), frame[0:3])
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sp, cp, sl, cl = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    frame[3:12] = [-sp * cl, -sp * sl, cp,  # north
                   -sl, cl, 0.0,  # east
                   -cp * cl, -cp * sl, -sp]  # down
    return frame
