"""The geofence plan (the mission protocol's MISSION_TYPE_FENCE) in the local NED frame:
inclusion and exclusion polygons and circles, checked as PX4's Geofence checks them
(navigator/geofence.cpp): the vehicle must be inside at least one inclusion zone when
there is one, and outside every exclusion zone. Horizontal only; the GF_* box of the
Commander (failsafes.outside_fence) bounds the height. Pure: the MAVLink edge
(mavlink/missions.py) converts the items' latitude and longitude with geodesy.py.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

RETURN_POINT = 5000              # MAV_CMD_NAV_FENCE_RETURN_POINT: kept, not used
POLYGON_INCLUSION, POLYGON_EXCLUSION = 5001, 5002   # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*
CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5003, 5004     # MAV_CMD_NAV_FENCE_CIRCLE_*
FENCE_COMMANDS = (RETURN_POINT, POLYGON_INCLUSION, POLYGON_EXCLUSION, CIRCLE_INCLUSION,
                  CIRCLE_EXCLUSION)


@dataclass(frozen=True)
class FenceZone:
    """A polygon (``vertices_ne_m``: (north, east) m, in order, not closed) or a
    circle (``center_ne_m``, ``radius_m``); ``inclusion``: the vehicle must stay
    inside (else outside)."""
    inclusion: bool
    vertices_ne_m: tuple[tuple[float, float], ...] = ()
    center_ne_m: tuple[float, float] | None = None
    radius_m: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if self.center_ne_m is not None:
            return math.hypot(n - self.center_ne_m[0], e - self.center_ne_m[1]) <= self.radius_m
        return inside_polygon(n, e, self.vertices_ne_m)


def inside_polygon(n: float, e: float, vertices) -> bool:
    """Whether (n, e) is inside the polygon: the even-odd rule (a ray to +east crosses
    the edges an odd number of times), as PX4's Geofence::insidePolygon."""
    inside = False
    m = len(vertices)
    for i in range(m):
        n1, e1 = vertices[i]
        n2, e2 = vertices[i - 1]
        if (n1 > n) != (n2 > n):
            e_cross = e1 + (n - n1) * (e2 - e1) / (n2 - n1)
            if e < e_cross:
                inside = not inside
    return inside


def breached(p_ned, zones) -> bool:
    """Whether the position ``p_ned`` (m) is outside the fence plan ``zones``; a NaN
    position is inside (as the box check: no estimate, no breach)."""
    if not zones:
        return False
    n, e = float(p_ned[0]), float(p_ned[1])
    if math.isnan(n) or math.isnan(e):
        return False
    had_inclusion = inside_inclusion = False
    for z in zones:
        inside = z.contains(n, e)
        if z.inclusion:
            had_inclusion = True
            inside_inclusion = inside_inclusion or inside
        elif inside:
            return True
    return had_inclusion and not inside_inclusion


def zones_from_items(items) -> tuple[FenceZone, ...]:
    """The zones of a fence plan from its items in order, each (command, param1,
    north_m, east_m): a polygon is ``param1`` (its vertex count, >= 3) consecutive
    vertex items of one command, a circle one item with its radius in ``param1``.
    ValueError naming the item for a plan that is not well formed."""
    zones, i = [], 0
    while i < len(items):
        cmd, p1, n, e = items[i]
        if cmd not in FENCE_COMMANDS:
            raise ValueError(f"item {i}: command {cmd} is no fence item")
        if not (math.isfinite(n) and math.isfinite(e)):
            raise ValueError(f"item {i}: no position")
        if cmd in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
            if not (math.isfinite(p1) and p1 > 0):
                raise ValueError(f"item {i}: circle radius {p1} must be above 0")
            zones.append(FenceZone(cmd == CIRCLE_INCLUSION, center_ne_m=(n, e), radius_m=p1))
        elif cmd in (POLYGON_INCLUSION, POLYGON_EXCLUSION):
            count = int(p1) if math.isfinite(p1) else 0
            if count < 3:
                raise ValueError(f"item {i}: polygon vertex count {p1} (3 or more)")
            run = items[i:i + count]
            if len(run) < count or any(c != cmd or int(q) != count for c, q, _, _ in run):
                raise ValueError(f"item {i}: polygon of {count} vertices is not followed by "
                                 f"{count - 1} more of the same kind")
            zones.append(FenceZone(cmd == POLYGON_INCLUSION,
                                   vertices_ne_m=tuple((a, b) for _, _, a, b in run)))
            i += count
            continue
        i += 1
    return tuple(zones)
