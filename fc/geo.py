"""Geodetic <-> local NED conversions about the home position (WGS84, closed form).

The local frame is the topocentric (east, north, up) frame at home, rearranged to NED
(PROJ's cart + topocentric pipeline, which this module called before): the closed forms
and their kernels are sim/geodesy.py's, shared with the simulated GPS and the EKF's GPS
fusion. tests/fc/test_geo.py holds both directions against PROJ: within 0.1 mm to 200 km
from home (measured ~5 µm, PROJ's own inverse round-trips to 0.4 mm there), round trips
within 1e-8 m.
"""

from __future__ import annotations

import numpy as np

from sim.geodesy import geodetic_to_ned, make_frame, ned_to_geodetic

__all__ = ["LocalFrame", "geodetic_to_ned", "make_frame", "ned_to_geodetic"]


class LocalFrame:
    """Local NED frame with its origin at ``home = (lat_deg, lon_deg, alt_amsl_m)``.

    Altitudes are ellipsoidal-as-AMSL: the emulator has no geoid model, as PX4 SITL.
    """

    def __init__(self, lat_deg: float, lon_deg: float, alt_amsl_m: float):
        for name, value, lo, hi in (("latitude", lat_deg, -90.0, 90.0),
                                    ("longitude", lon_deg, -180.0, 180.0),
                                    ("altitude", alt_amsl_m, -500.0, 10000.0)):
            if not (np.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"home {name} {value} outside [{lo}, {hi}]")
        self.home = (float(lat_deg), float(lon_deg), float(alt_amsl_m))
        #: the kernels' frame array (:func:`make_frame`)
        self.frame = make_frame(*self.home)
        # both kernels loaded now, at boot: a first call in flight (a mission's or a
        # fence's first geodetic point) would load them from the disk cache then, tens
        # of ms: a late tick at 4x real time
        self.to_geodetic(self.to_ned(*self.home))

    def to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        """NED position [m] of a geodetic point."""
        out = np.empty(3)
        geodetic_to_ned(float(lat_deg), float(lon_deg), float(alt_amsl_m), self.frame, out)
        return out

    def to_geodetic(self, pos_ned_m) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of a NED position."""
        return ned_to_geodetic(float(pos_ned_m[0]), float(pos_ned_m[1]),
                               float(pos_ned_m[2]), self.frame)
