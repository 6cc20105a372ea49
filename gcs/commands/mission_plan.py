"""The gcs mission actions over the mission protocol (gcs/protocol/mission_proto.py):
upload (a .plan or a mission TOML's [[item]]s, optionally started), start, pause,
download (printed, or into a .plan QGroundControl opens)."""
from __future__ import annotations

import math
from pathlib import Path

from gcs.commands.actions import do_arm, report_result
from gcs.common import EXIT_OK, BadInput, say
from gcs.files.plan import Plan, PlanError, fence_fields, fence_from_fields, item_fields, \
    item_from_fields, read_plan, write_plan
from gcs.protocol.link import M, armed
from gcs.protocol.mission_proto import FENCE, MISSION, download_rows, global_fence, home_of, \
    to_global_fn, upload_rows


def read_plan_file(path: str) -> Plan:
    try:
        plan = read_plan(Path(path).read_text())
    except FileNotFoundError:
        raise BadInput(f"{path}: file not found") from None
    except PlanError as e:
        raise BadInput(f"{path}: {e}") from None
    for note in plan.notes:
        say(f"{path}: {note}")
    return plan


def start(g, sysid) -> int:
    """Arm if needed and MAV_CMD_MISSION_START: the mission flies from its current item
    (the first after an upload, where it was paused after a pause)."""
    hb = g.latest("HEARTBEAT", sysid, 3)
    if hb is None or not armed(hb):
        do_arm(None, g, sysid)
    return report_result(g, g.command(M.MAV_CMD_MISSION_START, 0, 0, sysid=sysid),
                         "start the mission")


def pause(g, sysid) -> int:
    """MAV_CMD_DO_PAUSE_CONTINUE(0), as PX4 pauses: hold where it is (AUTO.LOITER);
    'gcs mission start' continues."""
    return report_result(g, g.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0, sysid=sysid),
                         "pause the mission")


def upload_plan(g, sysid, plan: Plan, path: str) -> int:
    """A plan's mission, then its geofence when it has one."""
    if not plan.items:
        raise BadInput(f"{path}: the plan has no mission items")
    upload_rows(g, sysid, [item_fields(it) for it in plan.items], MISSION)
    say(f"uploaded {len(plan.items)} mission items from {path}")
    if plan.has_fence:
        upload_rows(g, sysid, fence_fields(plan), FENCE)
        say(f"uploaded the geofence: {len(plan.polygons)} polygon(s), "
            f"{len(plan.circles)} circle(s)")
    return EXIT_OK


def download(g, sysid, path: str | None) -> int:
    rows, current = download_rows(g, sysid, MISSION)
    for i, r in enumerate(rows):
        e = M.enums["MAV_CMD"].get(r[1])
        name = e.name.replace("MAV_CMD_", "") if e else str(r[1])
        where = f"lat {r[7] / 1e7:.7f} lon {r[8] / 1e7:.7f} alt {r[9]:g}" if r[0] != 1 \
            else f"ned {r[7] / 1e4:g} {r[8] / 1e4:g} {r[9]:g}"
        p = " ".join(f"{v:g}" for v in r[3:7] if not math.isnan(v))
        say(f"{i:3d}{'*' if i == current else ' '} {name:14s} frame {r[0]} {where}  {p}")
    say(f"{len(rows)} mission items" + ("" if current is None else f", current {current}"))
    if path is None:
        return EXIT_OK
    home = home_of(g, sysid)
    polygons, circles = fence_from_fields(global_fence(download_rows(g, sysid, FENCE)[0], home))
    plan = Plan(tuple(item_from_fields(r, to_global_fn(home)) for r in rows),
                (home.lat_deg, home.lon_deg, home.alt_m), polygons, circles)
    Path(path).write_text(write_plan(plan))
    say(f"wrote {path}: {len(rows)} items, {len(polygons)} fence polygon(s), "
        f"{len(circles)} circle(s)")
    return EXIT_OK
