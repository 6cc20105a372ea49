"""``gcs status`` and ``gcs watch``: one snapshot, or a live view, of the vehicle, the
rover, the EHGO stream, the bridge's motion-capture statistics and the landing
supervisor. Every field remembers when its message last came: one older than STALE_S
is marked stale with its age (``stale_s`` in the JSON). How it is shown is gcs/view.py."""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from sitl_vehicle.mavlink.rover_server import ROVER_MODES

from .common import EXIT_OK
from .link import armed, landed_name, mode_name
from .secure import describe
from .session import find_vehicle, link_alive, open_link
from .supervisor import zenoh_session
from .view import LiveView

STALE_S = 2.0             # a field whose message has not come for this long is stale
ROVER_MODE_NAMES = {main << 16 | sub << 24: name for name, (main, sub) in ROVER_MODES.items()}


def rover_mode_name(custom_mode: int) -> str:
    """The rover's own name of its HEARTBEAT custom_mode (MANUAL, AUTO, HOLD)."""
    return ROVER_MODE_NAMES.get(custom_mode) or mode_name(custom_mode)


def _vehicle_fields(L, d: int, namer=mode_name) -> dict:
    """(value, source message) of the vehicle's fields; ``namer`` names its modes."""
    out = {}
    hb = L.get((d, "HEARTBEAT"))
    if hb is not None:
        out["mode"] = namer(hb.custom_mode), "HEARTBEAT"
        out["armed"] = armed(hb), "HEARTBEAT"
    ess = L.get((d, "EXTENDED_SYS_STATE"))
    if ess is not None:
        out["landed_state"] = landed_name(ess.landed_state), "EXTENDED_SYS_STATE"
    lp = L.get((d, "LOCAL_POSITION_NED"))
    if lp is not None:
        out["position_ned_m"] = [round(lp.x, 3), round(lp.y, 3), round(lp.z, 3)], \
            "LOCAL_POSITION_NED"
        out["velocity_ned_mps"] = [round(lp.vx, 3), round(lp.vy, 3), round(lp.vz, 3)], \
            "LOCAL_POSITION_NED"
    att = L.get((d, "ATTITUDE"))
    if att is not None:
        out["attitude_deg"] = [round(math.degrees(v), 2) for v in (att.roll, att.pitch,
                                                                   att.yaw)], "ATTITUDE"
    bat = L.get((d, "BATTERY_STATUS"))
    if bat is not None:
        out["battery_percent"] = bat.battery_remaining, "BATTERY_STATUS"
    return out


def _rover_fields(L, d: int, r: int) -> dict:
    out = {}
    rp, rhb, lp = L.get((r, "LOCAL_POSITION_NED")), L.get((r, "HEARTBEAT")), \
        L.get((d, "LOCAL_POSITION_NED"))
    if rp is None:
        return out
    out["rover_position_ned_m"] = [round(rp.x, 3), round(rp.y, 3), round(rp.z, 3)], \
        "rover LOCAL_POSITION_NED"
    if rhb is not None:
        out["rover_mode"] = rover_mode_name(rhb.custom_mode), "rover HEARTBEAT"
    if lp is not None:
        both = ("LOCAL_POSITION_NED", "rover LOCAL_POSITION_NED")
        out["distance_to_rover_m"] = round(math.hypot(lp.x - rp.x, lp.y - rp.y), 3), both
        out["height_above_rover_m"] = round(rp.z - lp.z, 3), both
    return out


def snapshot(session: dict, g, seconds: float = 1.0, zs=None, stats=None, sysid=None,
             heard=None) -> dict:
    """Collect the latest of everything for about ``seconds`` of wall time. ``heard``
    (source name: monotonic time it last came, kept by the Watcher) marks stale fields."""
    d, r = sysid or session["drone_id"], session["rover_id"]
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        g.pump(0.05)
    fields = _vehicle_fields(g.last, d, rover_mode_name if d == r else mode_name)
    fields.update(_rover_fields(g.last, d, r))
    # the EHGO stream (DEBUG_VECT, NAMED_VALUE_FLOAT by name), kept by the Watcher
    fields.update({k: (v, f"ehgo {k}") for k, v in getattr(g, "ehgo", {}).items()})
    out: dict = {"time": time.time()}
    out.update({k: v for k, (v, _) in fields.items()})
    out["last_messages"] = [t for _, s, t in g.text_log if s in (d, r)][-5:]
    if zs is not None:
        out.update(zenoh_status(session, zs, stats))
    link = link_status(session)
    if link is not None:
        out["link"] = link
    if not session.get("connect"):
        hb = g.last.get((d, "HEARTBEAT"))
        out["security"] = describe(session, None if hb is None else bool(hb._signed))
    if heard is not None:
        out["stale_s"] = stale_fields(fields, heard, time.monotonic())
    return out


def link_status(session: dict) -> dict | None:
    """The link process's status file (gcs/router.py), when it is fresh."""
    if not session.get("link_status") or not link_alive(session):
        return None
    try:
        return json.loads(Path(session["link_status"]).read_text())
    except (OSError, ValueError):
        return None


def stale_fields(fields: dict, heard: dict, now: float) -> dict:
    """{field: age in s} of the fields whose (newest) source is older than STALE_S."""
    out = {}
    for name, (_, src) in fields.items():
        srcs = (src,) if isinstance(src, str) else src
        age = max(now - heard.get(s, -math.inf) for s in srcs)
        if age > STALE_S:
            out[name] = round(age, 1) if math.isfinite(age) else None
    return out


def zenoh_status(session: dict, zs, stats=None, timeout: float = 1.0) -> dict:
    ns = session["namespace"]
    out = {}
    try:
        for rep in zs.get(f"{ns}/landing/request", payload=b'{"action": "status"}',
                          timeout=timeout):
            if rep.ok is not None:
                out["supervisor"] = json.loads(bytes(rep.ok.payload.to_bytes()))["state"]["phase"]
    except Exception:
        pass
    if stats:
        out["mocap"] = {b: {"rate_hz": v.get("rate_hz"), "age_s": v.get("age_s")}
                        for b, v in stats.items() if isinstance(v, dict)}
    return out


class Watcher:
    """Keeps the EHGO stream, when each message last came (``heard``) and the bridge's
    statistics while status is collected."""

    def __init__(self, session: dict, g, sysid: int):
        self.session, self.g, self.sysid = session, g, sysid
        self.ehgo: dict = {}
        self.heard: dict[str, float] = {}
        orig = g._note

        def note(msg):
            orig(msg)
            self._heard(msg)
        g._note = note
        g.ehgo = self.ehgo
        for msg in list(g.last.values()):     # heard just now, before the Watcher was
            self._heard(msg)
        self.zs = None
        self.stats: dict = {}
        if session.get("connect"):
            return                      # a vehicle of its own: no bridge, no zenoh
        try:
            self.zs = zenoh_session(session)
            self.sub = self.zs.declare_subscriber(f"{session['namespace']}/bridge/stats",
                                                  self._on_stats)
        except Exception as e:
            print(f"gcs: (no zenoh link to the bridge: {e})", file=sys.stderr)
            self.zs = None

    def _heard(self, msg) -> None:
        src, t = msg.get_srcSystem(), msg.get_type()
        now = time.monotonic()
        if src == self.session["rover_id"] and src != self.sysid:
            self.heard[f"rover {t}"] = now
        if src != self.sysid:
            return
        self.heard[t] = now
        if t == "DEBUG_VECT":
            name = msg.name.lower()
            self.ehgo[name] = [round(msg.x, 4), round(msg.y, 4), round(msg.z, 4)]
            self.heard[f"ehgo {name}"] = now
        elif t == "NAMED_VALUE_FLOAT":
            name = msg.name.lower()
            self.ehgo[name] = round(msg.value, 4)
            self.heard[f"ehgo {name}"] = now

    def _on_stats(self, sample) -> None:
        try:
            self.stats.clear()
            self.stats.update(json.loads(bytes(sample.payload.to_bytes())))
        except Exception:
            pass

    def close(self):
        if self.zs is not None:
            try:
                self.sub.undeclare()
            except Exception:
                pass


def cmd_status(args, watch: bool = False) -> int:
    """``gcs status`` (one snapshot) and ``gcs watch`` (a live view until Ctrl-C or
    ``--duration``) of ``--sysid`` (default: the session's drone)."""
    session, g = open_link(args)
    w = view = None
    try:
        sysid = find_vehicle(args, session, g, "drone")
        w = Watcher(session, g, sysid)
        view = LiveView(json_lines=args.json, live=watch)
        t0 = time.monotonic()
        while True:
            s = snapshot(session, g, 0.1 if watch else 1.5, w.zs, w.stats, sysid, w.heard)
            view.show(s)
            if not watch or (args.duration and time.monotonic() - t0 >= args.duration):
                return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        if view is not None:
            view.close()
        if w is not None:
            w.close()
        g.close()

