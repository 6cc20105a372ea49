"""The MAVLink mission protocol of the drone (upload, download, clear, set current) for
two plan types: the mission (MISSION_TYPE_MISSION, items converted by
decode.mission_item_to_local and flown by the flight core's Commander) and the
geofence (MISSION_TYPE_FENCE: inclusion/exclusion polygons and circles, converted by
fence_item_to_local into core.fence zones and enforced with GF_ACTION beside the GF_*
box). Rally points are answered MAV_MISSION_UNSUPPORTED."""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.core.fence import FENCE_COMMANDS, breached, zones_from_items
from sitl_vehicle.mavlink.decode import GLOBAL_FRAMES, item_raw, mission_item_to_local
from sitl_vehicle.mavlink.geodesy import global_to_local

MAX_ITEMS = 500
MISSION, FENCE, ALL = M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_ALL


def fence_item_to_local(m, origin) -> tuple[int, float, float, float]:
    """A fence MISSION_ITEM(_INT) as (command, param1, north_m, east_m); KeyError for a
    frame we do not take, ValueError for a command that is no fence item."""
    if m.command not in FENCE_COMMANDS:
        raise ValueError(f"command {m.command} is no fence item")
    is_int = m.get_type() == "MISSION_ITEM_INT"
    if m.frame == M.MAV_FRAME_LOCAL_NED:
        n, e = (m.x / 1e4, m.y / 1e4) if is_int else (m.x, m.y)
    elif m.frame in GLOBAL_FRAMES:
        lat, lon = (m.x / 1e7, m.y / 1e7) if is_int else (m.x, m.y)
        n, e, _ = global_to_local(origin, lat, lon, origin.alt_m)
    else:
        raise KeyError(f"frame {m.frame}")
    return m.command, float(m.param1), float(n), float(e)


class MissionServer:
    """``edge``: ``core``, ``say``, ``send_all``, ``telemetry``."""

    def __init__(self, edge, cfg):
        self.edge, self.cfg = edge, cfg
        self.upload = None          # an upload in progress
        self.fence_raw: list[tuple] = []   # the fence plan's items as uploaded

    def _ack(self, link, addr, src, result: int, mt: int) -> None:
        link.send(M.MAVLink_mission_ack_message(*src, result, mt), addr)

    def handle(self, msg, link, addr) -> None:
        typ = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mt = getattr(msg, "mission_type", 0)
        if typ == "MISSION_ACK":
            return
        if mt not in (MISSION, FENCE) and not (typ == "MISSION_CLEAR_ALL" and mt == ALL):
            self._ack(link, addr, src, M.MAV_MISSION_UNSUPPORTED, mt)
            return
        core = self.edge.core
        if typ == "MISSION_COUNT":
            self._count(msg, link, addr, src, mt)
        elif typ in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, link, addr, src, mt)
        elif typ == "MISSION_REQUEST_LIST":
            n = len(core.commander.mission) if mt == MISSION else len(self.fence_raw)
            link.send(M.MAVLink_mission_count_message(*src, n, mt), addr)
        elif typ in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._download(msg, link, addr, src, mt)
        elif typ == "MISSION_CLEAR_ALL":
            self._clear(mt)
            self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED, mt)
        elif typ == "MISSION_SET_CURRENT":
            core.set_mission_current(msg.seq)
            self.edge.send_all(self.edge.telemetry.msg_mission_current())

    def _clear(self, mt: int) -> None:
        if mt in (MISSION, ALL):
            self.edge.core.set_mission([])
        if mt in (FENCE, ALL):
            self.fence_raw = []
            self.edge.core.set_fence(())
            self.edge.say("geofence plan cleared", "info")

    def _count(self, msg, link, addr, src, mt: int) -> None:
        if msg.count == 0:
            self._clear(mt)
            self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED, mt)
            return
        if msg.count > MAX_ITEMS:
            self._ack(link, addr, src, M.MAV_MISSION_NO_SPACE, mt)
            return
        self.upload = {"count": msg.count, "items": [], "raw": [], "src": src, "type": mt}
        link.send(M.MAVLink_mission_request_int_message(*src, 0, mt), addr)

    def _refuse(self, link, addr, src, result: int, text: str, mt: int) -> None:
        self.upload = None
        self._ack(link, addr, src, result, mt)
        self.edge.say(text, "warning")

    def _item(self, msg, link, addr, src, mt: int) -> None:
        up = self.upload
        if up is None or up["type"] != mt:
            return
        if msg.seq != len(up["items"]):
            link.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), mt), addr)
            return
        what = "mission" if mt == MISSION else "geofence"
        try:
            item = self._convert(msg, mt)
        except KeyError:
            self._refuse(link, addr, src, M.MAV_MISSION_UNSUPPORTED_FRAME,
                         f"{what} refused: item {msg.seq} frame {msg.frame} unsupported", mt)
            return
        except ValueError as e:
            self._refuse(link, addr, src, M.MAV_MISSION_UNSUPPORTED if "command" in str(e)
                         else M.MAV_MISSION_DENIED, f"{what} refused: item {msg.seq}: {e}", mt)
            return
        up["items"].append(item)
        up["raw"].append(item_raw(msg))
        if len(up["items"]) < up["count"]:
            link.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), mt), addr)
            return
        self.upload = None
        if mt == FENCE:
            try:
                zones = zones_from_items(up["items"])
            except ValueError as e:
                self._refuse(link, addr, src, M.MAV_MISSION_INVALID, f"geofence refused: {e}",
                             mt)
                return
            self.fence_raw = up["raw"]
            self.edge.core.set_fence(zones)
            text = f"geofence uploaded: {len(zones)} zones"
        else:
            self.edge.core.set_mission(up["items"])
            text = f"mission uploaded: {len(up['items'])} items"
        self._ack(link, addr, src, M.MAV_MISSION_ACCEPTED, mt)
        self.edge.say(text, "info")

    def _convert(self, msg, mt: int):
        if mt == FENCE:
            return fence_item_to_local(msg, self.cfg.origin)
        st = self.edge.core.commander.settings
        item = mission_item_to_local(msg, self.cfg.origin, st.fence_min_ned_m,
                                     st.fence_max_ned_m)
        p = item.p_ned
        if p is not None and all(math.isfinite(v) for v in p[0:2]) and \
                breached(p, self.edge.core.commander.fence):
            raise ValueError("mission item outside the geofence plan")
        return item

    def _download(self, msg, link, addr, src, mt: int) -> None:
        cmdr = self.edge.core.commander
        if mt == MISSION and 0 <= msg.seq < len(cmdr.mission):
            it = cmdr.mission[msg.seq]
            raw, current = it.raw, int(it.seq == cmdr.mission_seq)
        elif mt == FENCE and 0 <= msg.seq < len(self.fence_raw):
            raw, current = self.fence_raw[msg.seq], 0
        else:
            self._ack(link, addr, src, M.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        fr, cmd, _, ac, p1, p2, p3, p4, x, y, z = raw
        link.send(M.MAVLink_mission_item_int_message(
            *src, msg.seq, fr, cmd, current, ac, p1, p2, p3, p4, x, y, z, mt), addr)
