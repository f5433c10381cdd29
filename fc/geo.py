"""Geodetic <-> local NED conversions about the home position (WGS84, via PROJ).

The local frame is the topocentric (east, north, up) frame of PROJ at home, rearranged to
NED. PROJ does the ellipsoid work (no hand-written flat-earth approximation), so positions
far from home stay consistent with what a ground station computes.
"""

from __future__ import annotations

import numpy as np
from pyproj import Transformer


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
        pipeline = ("+proj=pipeline +step +proj=cart +ellps=WGS84 "
                    f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat_deg!r} "
                    f"+lon_0={lon_deg!r} +h_0={alt_amsl_m!r}")
        self._fwd = Transformer.from_pipeline(pipeline)

    def to_ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> np.ndarray:
        """NED position [m] of a geodetic point."""
        e, n, u = self._fwd.transform(lon_deg, lat_deg, alt_amsl_m)
        return np.array([n, e, -u])

    def to_geodetic(self, pos_ned_m) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of a NED position."""
        lon, lat, alt = self._fwd.transform(float(pos_ned_m[1]), float(pos_ned_m[0]),
                                            -float(pos_ned_m[2]), direction="INVERSE")
        return float(lat), float(lon), float(alt)
