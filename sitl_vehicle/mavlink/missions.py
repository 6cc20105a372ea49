"""The MAVLink mission protocol of the drone (upload, download, clear, set current),
for the main mission type; items are converted by decode.mission_item_to_local and
flown by the flight core's Commander."""
from __future__ import annotations

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.mavlink.decode import mission_item_to_local

MAX_ITEMS = 500


class MissionServer:
    """``edge``: ``core``, ``say``, ``send_all``, ``telemetry``."""

    def __init__(self, edge, cfg):
        self.edge, self.cfg = edge, cfg
        self.upload = None          # an upload in progress

    def handle(self, msg, link, addr) -> None:
        typ = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mt = getattr(msg, "mission_type", 0)
        if mt != 0 and typ != "MISSION_ACK":
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_UNSUPPORTED, mt), addr)
            return
        core = self.edge.core
        if typ == "MISSION_COUNT":
            self._count(msg, link, addr, src)
        elif typ in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, link, addr, src)
        elif typ == "MISSION_REQUEST_LIST":
            link.send(M.MAVLink_mission_count_message(*src, len(core.cmdr.mission), 0), addr)
        elif typ in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._download(msg, link, addr, src)
        elif typ == "MISSION_CLEAR_ALL":
            core.set_mission([])
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0), addr)
        elif typ == "MISSION_SET_CURRENT":
            core.set_mission_current(msg.seq)
            self.edge.send_all(self.edge.telemetry.msg_mission_current())

    def _count(self, msg, link, addr, src) -> None:
        if msg.count == 0:
            self.edge.core.set_mission([])
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0), addr)
            return
        if msg.count > MAX_ITEMS:
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_NO_SPACE, 0), addr)
            return
        self.upload = {"count": msg.count, "items": [], "src": src}
        link.send(M.MAVLink_mission_request_int_message(*src, 0, 0), addr)

    def _refuse(self, link, addr, src, result: int, text: str) -> None:
        self.upload = None
        link.send(M.MAVLink_mission_ack_message(*src, result, 0), addr)
        self.edge.say(text, "warning")

    def _item(self, msg, link, addr, src) -> None:
        up = self.upload
        if up is None:
            return
        if msg.seq != len(up["items"]):
            link.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), 0), addr)
            return
        st = self.edge.core.cmdr.settings
        try:
            item = mission_item_to_local(msg, self.cfg.origin, st.fence_min_ned_m,
                                         st.fence_max_ned_m)
        except KeyError:
            self._refuse(link, addr, src, M.MAV_MISSION_UNSUPPORTED_FRAME,
                         f"mission refused: item {msg.seq} frame {msg.frame} unsupported")
            return
        except ValueError as e:
            self._refuse(link, addr, src, M.MAV_MISSION_UNSUPPORTED if "command" in str(e)
                         else M.MAV_MISSION_DENIED, f"mission refused: item {msg.seq}: {e}")
            return
        up["items"].append(item)
        if len(up["items"]) == up["count"]:
            self.edge.core.set_mission(up["items"])
            self.upload = None
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0), addr)
            self.edge.say(f"mission uploaded: {len(up['items'])} items", "info")
        else:
            link.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), 0), addr)

    def _download(self, msg, link, addr, src) -> None:
        cmdr = self.edge.core.cmdr
        if 0 <= msg.seq < len(cmdr.mission):
            it = cmdr.mission[msg.seq]
            fr, cmd, cur, ac, p1, p2, p3, p4, x, y, z = it.raw
            link.send(M.MAVLink_mission_item_int_message(
                *src, it.seq, fr, cmd, int(it.seq == cmdr.mission_seq), ac, p1, p2, p3,
                p4, x, y, z, 0), addr)
        else:
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_INVALID_SEQUENCE, 0),
                      addr)
