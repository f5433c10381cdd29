"""fc/geo.py's closed forms against PROJ (pyproj's cart + topocentric pipeline, the
frame fc.geo implemented before and ground stations use)."""

import numpy as np
import pytest
from pyproj import Transformer

from fc.geo import LocalFrame

#: the bound against PROJ [m]: 0.1 mm. PROJ's own inverse (its iterative +proj=cart)
#: round-trips to 0.4 mm at 200 km from home, the closed forms to ~3e-9 m (ROUND_TRIP_M);
#: measured differences to PROJ are ~5e-6 m
BOUND_M, ROUND_TRIP_M = 1e-4, 1e-8


def _proj(lat, lon, alt):
    return Transformer.from_pipeline(
        "+proj=pipeline +step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat!r} +lon_0={lon!r} +h_0={alt!r}")


@pytest.mark.parametrize("home", [(47.397742, 8.545594, 488.0), (0.0, 0.0, 0.0),
                                  (-33.9, 151.2, -50.0), (89.99, -179.0, 3000.0),
                                  (-89.5, 45.0, 9000.0), (60.0, 179.9999, 100.0)])
def test_local_frame_matches_proj_both_ways(home):
    frame, proj = LocalFrame(*home), _proj(*home)
    rng = np.random.default_rng(7)
    # offsets from centimetres to 200 km, heights from -400 m to 20 km
    scale = np.concatenate([np.full(20, 0.05), np.full(20, 200.0), np.full(20, 2e5)])
    ned = rng.uniform(-1.0, 1.0, (60, 3)) * scale[:, None]
    ned[:, 2] = np.clip(ned[:, 2], -2e4, 400.0)
    worst_geo, worst_ned, worst_trip = 0.0, 0.0, 0.0
    for n, e, d in ned:
        lon, lat, alt = proj.transform(e, n, -d, direction="INVERSE")
        got = frame.to_geodetic((n, e, d))
        # compare the geodetic points through PROJ's forward transform: metres
        ge, gn, gu = proj.transform(got[1], got[0], got[2])
        worst_geo = max(worst_geo, abs(ge - e), abs(gn - n), abs(-gu - d),
                        abs(got[2] - alt))
        back = frame.to_ned(lat, lon, alt)
        worst_ned = max(worst_ned, float(np.max(np.abs(back - (n, e, d)))))
        again = frame.to_ned(*got)
        worst_trip = max(worst_trip, float(np.max(np.abs(again - (n, e, d)))))
    assert worst_geo < BOUND_M and worst_ned < BOUND_M, (worst_geo, worst_ned)
    assert worst_trip < ROUND_TRIP_M


def test_home_is_the_origin_and_round_trips_stay_put():
    frame = LocalFrame(47.397742, 8.545594, 488.0)
    assert np.allclose(frame.to_ned(47.397742, 8.545594, 488.0), 0.0, atol=1e-9)
    lat, lon, alt = frame.to_geodetic((0.0, 0.0, 0.0))
    assert (lat, lon) == pytest.approx((47.397742, 8.545594), abs=1e-12)
    assert alt == pytest.approx(488.0, abs=1e-8)
    # a metre north is 1/111.2 km of latitude there (WGS84 meridian radius at 47.4°)
    lat1, _, _ = frame.to_geodetic((1.0, 0.0, 0.0))
    assert (lat1 - 47.397742) * 111_195.0 == pytest.approx(1.0, rel=3e-3)
