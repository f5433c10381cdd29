"""Local NED <-> geodetic about a home position, the same frame the vehicle uses.

PX4 and quadfc define the local frame as the topocentric (east, north, up) frame of the
WGS-84 ellipsoid at home, rearranged to NED. Using PROJ's ``topocentric`` conversion here
too (pyproj, already a dependency of the project) makes a goto or a local mission file
land where the vehicle will compute it — to the millimetre, at any distance — instead of
a flat-earth approximation that drifts by centimetres per kilometre.
"""

from __future__ import annotations

from functools import lru_cache

from pyproj import Transformer


@lru_cache(maxsize=16)
def _transformer(lat_deg: float, lon_deg: float, alt_m: float) -> Transformer:
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=cart +ellps=WGS84 +step +proj=topocentric +ellps=WGS84 "
        f"+lat_0={lat_deg!r} +lon_0={lon_deg!r} +h_0={alt_m!r}")


def ned_to_geodetic(origin: tuple[float, ...], north_m: float, east_m: float,
                    down_m: float = 0.0) -> tuple[float, float, float]:
    """NED offset [m] from ``origin`` (lat, lon [deg][, alt AMSL m]) -> (lat, lon, alt)."""
    lat0, lon0, alt0 = (tuple(origin) + (0.0,))[:3]
    lon, lat, alt = _transformer(float(lat0), float(lon0), float(alt0)).transform(
        float(east_m), float(north_m), -float(down_m), direction="INVERSE")
    return float(lat), float(lon), float(alt)


def geodetic_to_ned(origin: tuple[float, ...], lat_deg: float, lon_deg: float,
                    alt_amsl_m: float | None = None) -> tuple[float, float, float]:
    """(lat, lon [deg], alt AMSL [m]) -> NED [m] from ``origin``; alt None = the origin's."""
    lat0, lon0, alt0 = (tuple(origin) + (0.0,))[:3]
    alt = alt0 if alt_amsl_m is None else alt_amsl_m
    e, n, u = _transformer(float(lat0), float(lon0), float(alt0)).transform(
        float(lon_deg), float(lat_deg), float(alt))
    return float(n), float(e), float(-u)
