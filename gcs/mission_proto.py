"""The MAVLink mission protocol from the ground station (upload: MISSION_COUNT, answered
MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK; download: MISSION_REQUEST_LIST,
MISSION_COUNT, MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK; clear:
MISSION_CLEAR_ALL) for the mission and the geofence plans, and the gcs mission
actions over it: upload (a .plan or a mission TOML's [[item]]s, optionally started),
start, pause, clear, download (printed, or into a .plan QGroundControl opens)."""
from __future__ import annotations

import math
from pathlib import Path

from sitl_vehicle.config import Origin
from sitl_vehicle.mavlink.geodesy import local_to_global

from .actions import do_arm, report_result
from .common import EXIT_OK, BadInput, CliError, say
from .link import AUTOPILOT, M, armed
from .plan import (LOCAL_NED, Plan, PlanError, fence_fields, fence_from_fields, item_fields,
                   item_from_fields, read_plan, write_plan)

MISSION, FENCE = M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE
TYPE_NAME = {MISSION: "mission", FENCE: "geofence"}


def result_text(code: int) -> str:
    e = M.enums["MAV_MISSION_RESULT"].get(code)
    return e.name.replace("MAV_MISSION_", "").lower() if e else str(code)


def upload_rows(g, sysid, rows: list[tuple], mission_type: int) -> None:
    """Upload MISSION_ITEM_INT fields (frame, command, autocontinue, p1..p4, x, y, z);
    a CliError with the vehicle's reason when it refuses."""
    what = TYPE_NAME[mission_type]
    n = len(g.texts)
    g.m.mav.mission_count_send(sysid, AUTOPILOT, len(rows), mission_type)
    sent = set()
    while True:
        ans = g.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5, sysid,
                     cond=lambda m: m.mission_type == mission_type)
        if ans is None:
            raise CliError(f"{what} upload: no answer from the vehicle "
                           f"({len(sent)} of {len(rows)} items sent)")
        if ans.get_type() == "MISSION_ACK":
            break
        if not 0 <= ans.seq < len(rows):
            raise CliError(f"{what} upload: the vehicle asked for item {ans.seq} of {len(rows)}")
        fr, cmd, ac, p1, p2, p3, p4, x, y, z = rows[ans.seq]
        g.m.mav.mission_item_int_send(sysid, AUTOPILOT, ans.seq, fr, cmd, 0, ac, p1, p2, p3,
                                      p4, x, y, z, mission_type)
        sent.add(ans.seq)
    if ans.type != M.MAV_MISSION_ACCEPTED:
        g.recv(["STATUSTEXT"], 0.3, sysid)
        raise CliError(f"{what} upload refused ({result_text(ans.type)}): "
                       f"{'; '.join(g.texts[n:]) or 'no reason given'}")


def download_rows(g, sysid, mission_type: int) -> tuple[list[tuple], int | None]:
    """The plan's items as MISSION_ITEM_INT fields, and the current item's index."""
    what = TYPE_NAME[mission_type]
    g.m.mav.mission_request_list_send(sysid, AUTOPILOT, mission_type)
    cnt = g.recv(["MISSION_COUNT"], 5, sysid, cond=lambda m: m.mission_type == mission_type)
    if cnt is None:
        raise CliError(f"{what} download: no MISSION_COUNT from the vehicle")
    rows, current = [], None
    for seq in range(cnt.count):
        it = None
        for _ in range(3):                 # the protocol's retries
            g.m.mav.mission_request_int_send(sysid, AUTOPILOT, seq, mission_type)
            it = g.recv(["MISSION_ITEM_INT", "MISSION_ACK"], 2, sysid,
                        cond=lambda m: m.mission_type == mission_type and
                        getattr(m, "seq", seq) == seq)
            if it is not None:
                break
        if it is None or it.get_type() == "MISSION_ACK":
            raise CliError(f"{what} download: item {seq} of {cnt.count} did not arrive")
        rows.append((it.frame, it.command, it.autocontinue, it.param1, it.param2, it.param3,
                     it.param4, it.x, it.y, it.z))
        if it.current:
            current = seq
    g.m.mav.mission_ack_send(sysid, AUTOPILOT, M.MAV_MISSION_ACCEPTED, mission_type)
    return rows, current


def clear(g, sysid, mission_type: int) -> int:
    g.m.mav.mission_clear_all_send(sysid, AUTOPILOT, mission_type)
    ack = g.recv(["MISSION_ACK"], 5, sysid, cond=lambda m: m.mission_type == mission_type)
    if ack is None or ack.type != M.MAV_MISSION_ACCEPTED:
        raise CliError(f"{TYPE_NAME[mission_type]} clear: "
                       f"{'no answer' if ack is None else result_text(ack.type)}")
    say(f"{TYPE_NAME[mission_type]} cleared")
    return EXIT_OK


def home_of(g, sysid) -> Origin:
    """The vehicle's home (HOME_POSITION, asked for when not streamed) as an Origin."""
    h = g.latest("HOME_POSITION", sysid, 2.5)
    if h is None:
        g.command(M.MAV_CMD_REQUEST_MESSAGE, 242, sysid=sysid)
        h = g.recv(["HOME_POSITION"], 3, sysid)
    if h is None:
        raise CliError("no HOME_POSITION from the vehicle: needed for latitude and longitude")
    return Origin(h.latitude / 1e7, h.longitude / 1e7, h.altitude / 1000.0)


def to_global_fn(home: Origin):
    """(north, east, down) m -> (lat, lon, alt above home) for plan.item_from_fields."""
    def f(n, e, d):
        lat, lon, alt = local_to_global(home, (n, e, d))
        return lat, lon, alt - home.alt_m
    return f


def global_fence(rows: list[tuple], home: Origin) -> list[tuple]:
    """Fence rows with local-NED vertices (1e-4 m) moved into MAV_FRAME_GLOBAL (1e-7 deg)."""
    out = []
    for r in rows:
        if r[0] == LOCAL_NED:
            lat, lon, _ = local_to_global(home, (r[7] / 1e4, r[8] / 1e4, 0.0))
            r = (0, *r[1:7], int(round(lat * 1e7)), int(round(lon * 1e7)), r[9])
        out.append(r)
    return out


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


# ---------------------------------------------------------------------- actions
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
