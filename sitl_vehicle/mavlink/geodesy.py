"""The local NED frame on the globe (home = the configured origin), flat-earth, as
PX4's map projection does over a flying field. Packing helpers for MAVLink's
fixed-width integer fields."""
from __future__ import annotations

import math

import numpy as np

EARTH_R = 6378137.0


def local_to_global(origin, p_ned):
    lat0 = math.radians(origin.lat_deg)
    lat = origin.lat_deg + math.degrees(p_ned[0] / EARTH_R)
    lon = origin.lon_deg + math.degrees(p_ned[1] / (EARTH_R * math.cos(lat0)))
    return lat, lon, origin.alt_m - p_ned[2]


def global_to_local(origin, lat_deg, lon_deg, alt_m):
    lat0 = math.radians(origin.lat_deg)
    n = math.radians(lat_deg - origin.lat_deg) * EARTH_R
    e = math.radians(lon_deg - origin.lon_deg) * EARTH_R * math.cos(lat0)
    return np.array([n, e, -(alt_m - origin.alt_m)])


def i16(x: float) -> int:
    return int(min(32767, max(-32768, x))) if math.isfinite(x) else 0


def i32(x: float) -> int:
    return int(min(2**31 - 1, max(-2**31, x))) if math.isfinite(x) else 0
