"""QGroundControl's plan file (``.plan``: JSON, fileType "Plan", mission version 2,
geoFence version 2), read and written, and its items as MAVLink mission items. Pure:
text in, values out (the gcs commands in gcs/commands/mission_plan.py and fence.py do the I/O).

Read: mission.items of type SimpleItem (command, frame, params, autoContinue),
plannedHomePosition, geoFence polygons and circles (version 1 files: the single
"polygon", taken as an inclusion polygon). ComplexItems (survey, corridor scan,
structure scan) are refused with the item number: QGroundControl expands them only
when it uploads. Rally points are ignored with a note (the vehicle has none).
Written: the same format, so QGroundControl 4.x opens the file.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

GLOBAL, LOCAL_NED, MISSION, RELATIVE = 0, 1, 2, 3           # MAV_FRAME
GLOBAL_INT, RELATIVE_INT, TERRAIN, TERRAIN_INT = 5, 6, 10, 11
GLOBAL_FRAMES = (GLOBAL, RELATIVE, GLOBAL_INT, RELATIVE_INT, TERRAIN, TERRAIN_INT)
POLYGON_INCLUSION, POLYGON_EXCLUSION = 5001, 5002   # MAV_CMD_NAV_FENCE_*
CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5003, 5004
FIRMWARE_PX4, VEHICLE_HEXAROTOR = 12, 13                  # MAV_AUTOPILOT, MAV_TYPE


class PlanError(ValueError):
    """A plan file that is not what QGroundControl writes; the text names the place."""


@dataclass(frozen=True)
class PlanItem:
    """One SimpleItem: ``params`` are the 7 MAVLink params (NaN for QGC's null; 5 and 6
    latitude and longitude in a global frame)."""
    command: int
    frame: int
    params: tuple
    autocontinue: bool = True


@dataclass(frozen=True)
class FencePolygon:
    inclusion: bool
    vertices_deg: tuple            # ((lat, lon), ...), not closed


@dataclass(frozen=True)
class FenceCircle:
    inclusion: bool
    center_deg: tuple              # (lat, lon)
    radius_m: float


@dataclass(frozen=True)
class Plan:
    items: tuple = ()
    home: tuple | None = None      # (lat, lon, alt AMSL m)
    polygons: tuple = ()
    circles: tuple = ()
    notes: tuple = field(default=(), compare=False)   # what reading left out

    @property
    def has_fence(self) -> bool:
        return bool(self.polygons or self.circles)


# ---------------------------------------------------------------------- reading
def _num(v, where: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PlanError(f"{where}: {v!r} is not a number")
    return float(v)


def _latlon(v, where: str) -> tuple:
    if not isinstance(v, list) or len(v) < 2:
        raise PlanError(f"{where}: expected [latitude, longitude]")
    lat, lon = _num(v[0], where), _num(v[1], where)
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise PlanError(f"{where}: [{lat}, {lon}] is no latitude and longitude")
    return lat, lon


def _item(d, i: int) -> PlanItem:
    where = f"mission item {i + 1}"
    if not isinstance(d, dict):
        raise PlanError(f"{where}: not an object")
    if d.get("type") != "SimpleItem":
        raise PlanError(f"{where}: type {d.get('type')!r} (a survey or scan, "
                        "ComplexItem) is not supported: only SimpleItem")
    for key in ("command", "frame", "params"):
        if key not in d:
            raise PlanError(f"{where}: missing key {key!r}")
    params = d["params"]
    if not isinstance(params, list) or len(params) != 7:
        raise PlanError(f"{where}: 'params' must be a list of 7")
    return PlanItem(int(_num(d["command"], where)), int(_num(d["frame"], where)),
                    tuple(_num(p, f"{where} params") for p in params),
                    bool(d.get("autoContinue", True)))


def _fence(gf) -> tuple[tuple, tuple]:
    if not isinstance(gf, dict):
        raise PlanError("geoFence: not an object")
    if gf.get("version", 2) == 1:           # QGC 3.2: one inclusion polygon
        poly = gf.get("polygon", [])
        return ((FencePolygon(True, tuple(_latlon(v, "geoFence polygon") for v in poly)),)
                if poly else ()), ()
    polygons = []
    for i, p in enumerate(gf.get("polygons", [])):
        verts = tuple(_latlon(v, f"geoFence polygon {i + 1}") for v in p.get("polygon", []))
        if len(verts) < 3:
            raise PlanError(f"geoFence polygon {i + 1}: {len(verts)} vertices (3 or more)")
        polygons.append(FencePolygon(bool(p.get("inclusion", True)), verts))
    circles = []
    for i, c in enumerate(gf.get("circles", [])):
        circ = c.get("circle", {})
        where = f"geoFence circle {i + 1}"
        r = _num(circ.get("radius"), where)
        if not r > 0:
            raise PlanError(f"{where}: radius {r} must be above 0")
        circles.append(FenceCircle(bool(c.get("inclusion", True)),
                                   _latlon(circ.get("center"), where), r))
    return tuple(polygons), tuple(circles)


def read_plan(text: str) -> Plan:
    """A Plan from the text of a .plan file; PlanError naming what is wrong."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanError(f"not JSON: {e}") from None
    if not isinstance(d, dict) or d.get("fileType") != "Plan":
        raise PlanError('not a QGroundControl plan (fileType must be "Plan")')
    mission = d.get("mission", {})
    if not isinstance(mission, dict):
        raise PlanError("mission: not an object")
    items = tuple(_item(it, i) for i, it in enumerate(mission.get("items", [])))
    home = mission.get("plannedHomePosition")
    if home is not None:
        lat, lon = _latlon(home, "plannedHomePosition")
        home = (lat, lon, _num(home[2], "plannedHomePosition") if len(home) > 2 else 0.0)
    polygons, circles = _fence(d["geoFence"]) if "geoFence" in d else ((), ())
    notes = []
    rally = d.get("rallyPoints", {}).get("points", []) if isinstance(d.get("rallyPoints"),
                                                                      dict) else []
    if rally:
        notes.append(f"{len(rally)} rally point(s) ignored: the vehicle has none")
    return Plan(items, home, polygons, circles, tuple(notes))


# ---------------------------------------------------------------------- writing
def _json_num(v: float):
    if not math.isfinite(v):
        return None
    return int(v) if float(v).is_integer() and abs(v) < 2**53 else v


def _item_json(it: PlanItem, jump_id: int) -> dict:
    d = {"autoContinue": it.autocontinue, "command": it.command, "doJumpId": jump_id,
         "frame": it.frame, "params": [_json_num(p) for p in it.params],
         "type": "SimpleItem"}
    if it.frame in GLOBAL_FRAMES:
        d = {"AMSLAltAboveTerrain": None, "Altitude": _json_num(it.params[6]),
             "AltitudeMode": 2 if it.frame in (GLOBAL, GLOBAL_INT) else 1, **d}
    return d


def write_plan(plan: Plan) -> str:
    """The text of a .plan file QGroundControl 4.x opens."""
    home = list(plan.home) if plan.home is not None else [0, 0, 0]
    doc = {
        "fileType": "Plan",
        "geoFence": {
            "circles": [{"circle": {"center": list(c.center_deg), "radius": c.radius_m},
                         "inclusion": c.inclusion, "version": 1} for c in plan.circles],
            "polygons": [{"inclusion": p.inclusion, "polygon": [list(v) for v in p.vertices_deg],
                          "version": 1} for p in plan.polygons],
            "version": 2},
        "groundStation": "QGroundControl",
        "mission": {"cruiseSpeed": 15, "firmwareType": FIRMWARE_PX4,
                    "globalPlanAltitudeMode": 1, "hoverSpeed": 5,
                    "items": [_item_json(it, i + 1) for i, it in enumerate(plan.items)],
                    "plannedHomePosition": home, "vehicleType": VEHICLE_HEXAROTOR,
                    "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "version": 1}
    return json.dumps(doc, indent=4) + "\n"


# ---------------------------------------------------------------------- MAVLink items
def item_fields(it: PlanItem) -> tuple:
    """MISSION_ITEM_INT fields (frame, command, autocontinue, p1..p4, x, y, z): x, y in
    1e7 deg in a global frame, 1e4 m in the local one (this project's convention)."""
    p = it.params
    scale = 1e7 if it.frame in GLOBAL_FRAMES else 1e4
    x, y = (int(round(v * scale)) if math.isfinite(v) else 0 for v in p[4:6])
    return (it.frame, it.command, int(it.autocontinue), *p[0:4], x, y, p[6])


def fence_fields(plan: Plan) -> list[tuple]:
    """The fence plan as MISSION_ITEM_INT fields (as item_fields), in MAV_FRAME_GLOBAL
    as QGroundControl sends them: each polygon as its vertices (param1 the count)."""
    rows = []
    for poly in plan.polygons:
        cmd = POLYGON_INCLUSION if poly.inclusion else POLYGON_EXCLUSION
        for lat, lon in poly.vertices_deg:
            rows.append((GLOBAL, cmd, 1, float(len(poly.vertices_deg)), 0.0, 0.0, 0.0,
                         int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0))
    for c in plan.circles:
        cmd = CIRCLE_INCLUSION if c.inclusion else CIRCLE_EXCLUSION
        rows.append((GLOBAL, cmd, 1, float(c.radius_m), 0.0, 0.0, 0.0,
                     int(round(c.center_deg[0] * 1e7)), int(round(c.center_deg[1] * 1e7)), 0.0))
    return rows


def item_from_fields(row: tuple, to_global=None) -> PlanItem:
    """A PlanItem from MISSION_ITEM_INT fields (as item_fields). A local-NED item is
    written in MAV_FRAME_GLOBAL_RELATIVE_ALT with ``to_global(north, east, down) ->
    (lat, lon, alt above home)``, as QGroundControl has no local frame."""
    frame, cmd, ac, p1, p2, p3, p4, x, y, z = row
    if frame in GLOBAL_FRAMES:
        lat, lon = (math.nan, math.nan) if x == 0 and y == 0 else (x / 1e7, y / 1e7)
        return PlanItem(cmd, frame, (p1, p2, p3, p4, lat, lon, z), bool(ac))
    if frame == LOCAL_NED and to_global is not None:
        return PlanItem(cmd, RELATIVE, (p1, p2, p3, p4, *to_global(x / 1e4, y / 1e4, z)),
                        bool(ac))
    return PlanItem(cmd, frame, (p1, p2, p3, p4, x / 1e4, y / 1e4, z), bool(ac))


def fence_from_fields(rows: list[tuple]) -> tuple[tuple, tuple]:
    """(polygons, circles) from the fence plan's MISSION_ITEM_INT fields in a global
    frame; PlanError for a run of vertices shorter than its count."""
    polygons, circles, i = [], [], 0
    while i < len(rows):
        frame, cmd, _, p1 = rows[i][0:4]
        x, y = rows[i][7:9]
        if cmd in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
            circles.append(FenceCircle(cmd == CIRCLE_INCLUSION, (x / 1e7, y / 1e7), p1))
            i += 1
        elif cmd in (POLYGON_INCLUSION, POLYGON_EXCLUSION):
            n = int(p1)
            run = rows[i:i + n]
            if n < 3 or len(run) < n:
                raise PlanError(f"fence item {i}: polygon of {n} vertices, {len(run)} sent")
            polygons.append(FencePolygon(cmd == POLYGON_INCLUSION,
                                         tuple((r[7] / 1e7, r[8] / 1e7) for r in run)))
            i += n
        else:
            i += 1                       # a return point: not part of QGC's geoFence
    return tuple(polygons), tuple(circles)
