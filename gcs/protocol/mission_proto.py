"""The MAVLink mission protocol from the ground station (upload: MISSION_COUNT, answered
MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK; download: MISSION_REQUEST_LIST,
MISSION_COUNT, MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK; clear:
MISSION_CLEAR_ALL) for the mission and the geofence plans; the gcs mission actions over
it are in gcs/commands/mission_plan.py."""
from __future__ import annotations


from sitl_vehicle.config import Origin
from sitl_vehicle.mavlink.geodesy import local_to_global

from gcs.common import EXIT_OK, CliError, say
from gcs.protocol.link import AUTOPILOT, M
from gcs.files.plan import LOCAL_NED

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
