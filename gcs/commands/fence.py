"""``gcs fence upload FILE.plan|FILE.toml | download [FILE.plan] | clear``: the vehicle's
geofence plan (MISSION_TYPE_FENCE: inclusion and exclusion polygons and circles),
enforced by the vehicle with GF_ACTION beside its GF_* box.

A fence TOML (local NED metres, or latitude and longitude)::

    [[polygon]]                   # inclusion unless inclusion = false
    ned_m = [[-4, -4], [-4, 4], [4, 4], [4, -4]]      # or lat_lon_deg = [[lat, lon], ...]
    [[circle]]
    inclusion = false
    center_ned_m = [-3, -3]                           # or center_lat_lon_deg = [lat, lon]
    radius_m = 0.5
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from sitl_vehicle.mavlink.geodesy import local_to_global

from gcs.common import EXIT_OK, BadInput, say
from gcs.commands.mission_plan import read_plan_file
from gcs.protocol.mission_proto import FENCE, clear, download_rows, global_fence, home_of, \
    upload_rows
from gcs.files.plan import FenceCircle, FencePolygon, Plan, fence_fields, fence_from_fields, write_plan
from gcs.stack.session import with_link


def _pairs(v, where: str, n: int | None = None) -> list:
    ok = isinstance(v, list) and all(
        isinstance(p, list) and len(p) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in p) for p in v)
    if not ok or (n is not None and len(v) < n):
        raise BadInput(f"{where}: expected {'at least %d ' % n if n else ''}[a, b] pairs")
    return [tuple(map(float, p)) for p in v]


def _points(t: dict, where: str, ned_key: str, deg_key: str, to_deg, single: bool) -> list:
    """A table's points, (lat, lon), from its NED key or its degrees key (one of them)."""
    if (ned_key in t) == (deg_key in t):
        raise BadInput(f"{where}: give one of '{ned_key}' or '{deg_key}'")
    key = ned_key if ned_key in t else deg_key
    pts = _pairs([t[key]] if single else t[key], f"{where}: '{key}'", None if single else 3)
    return [tuple(to_deg(*p)) for p in pts] if key == ned_key else pts


def fence_from_toml(d: dict, path: str, to_deg) -> Plan:
    """A fence TOML's table as a Plan with only a fence; ``to_deg(n, e) -> (lat, lon)``.
    BadInput (exit 2) naming the table and key."""
    known = {"polygon": {"inclusion", "ned_m", "lat_lon_deg"},
             "circle": {"inclusion", "center_ned_m", "center_lat_lon_deg", "radius_m"}}
    for k in d:
        if k not in known:
            raise BadInput(f"{path}: unknown key '{k}' (known: polygon, circle)")
    polygons, circles = [], []
    for kind, out in (("polygon", polygons), ("circle", circles)):
        for i, t in enumerate(d.get(kind, []), 1):
            where = f"{path}: {kind} {i}"
            extra = set(t) - known[kind]
            if extra:
                raise BadInput(f"{where}: unknown key '{sorted(extra)[0]}'")
            inc = t.get("inclusion", True)
            if not isinstance(inc, bool):
                raise BadInput(f"{where}: 'inclusion' must be true or false")
            if kind == "polygon":
                out.append(FencePolygon(inc, tuple(_points(t, where, "ned_m", "lat_lon_deg",
                                                           to_deg, False))))
                continue
            r = t.get("radius_m")
            if not isinstance(r, (int, float)) or isinstance(r, bool) or not r > 0:
                raise BadInput(f"{where}: 'radius_m' must be a number above 0")
            c = _points(t, where, "center_ned_m", "center_lat_lon_deg", to_deg, True)[0]
            out.append(FenceCircle(inc, c, float(r)))
    if not polygons and not circles:
        raise BadInput(f"{path}: no [[polygon]] or [[circle]]")
    return Plan(polygons=tuple(polygons), circles=tuple(circles))


def _load(g, sysid, path: str) -> Plan:
    if path.endswith(".plan"):
        plan = read_plan_file(path)
        if not plan.has_fence:
            raise BadInput(f"{path}: the plan has no geoFence polygons or circles")
        return plan
    try:
        d = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise BadInput(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"{path}: not valid TOML: {e}") from None
    home = home_of(g, sysid)
    return fence_from_toml(d, path, lambda n, e: local_to_global(home, (n, e, 0.0))[0:2])


def _upload(g, sysid, args) -> int:
    plan = _load(g, sysid, args.file)
    upload_rows(g, sysid, fence_fields(plan), FENCE)
    say(f"geofence uploaded: {len(plan.polygons)} polygon(s), {len(plan.circles)} circle(s)")
    return EXIT_OK


def _download(g, sysid, args) -> int:
    home = home_of(g, sysid)
    polygons, circles = fence_from_fields(global_fence(download_rows(g, sysid, FENCE)[0], home))
    for p in polygons:
        say(f"polygon ({'inclusion' if p.inclusion else 'exclusion'}): " +
            " ".join(f"[{lat:.7f}, {lon:.7f}]" for lat, lon in p.vertices_deg))
    for c in circles:
        say(f"circle ({'inclusion' if c.inclusion else 'exclusion'}): centre "
            f"[{c.center_deg[0]:.7f}, {c.center_deg[1]:.7f}] radius {c.radius_m:g} m")
    say(f"{len(polygons)} polygon(s), {len(circles)} circle(s)")
    if args.file:
        Path(args.file).write_text(write_plan(Plan(home=(home.lat_deg, home.lon_deg,
                                                         home.alt_m),
                                                   polygons=polygons, circles=circles)))
        say(f"wrote {args.file}")
    return EXIT_OK


ACTIONS = {"upload": _upload, "download": _download,
           "clear": lambda g, sysid, args: clear(g, sysid, FENCE)}


def cmd_fence(args) -> int:
    return with_link(args, lambda s, g, sysid: ACTIONS[args.action](g, sysid, args))
