"""``gcs status`` and ``gcs watch``: one snapshot, or a live view, of the vehicle, the
rover, the EHGO stream, the bridge's motion-capture statistics and the landing
supervisor. Every field remembers when its message last came: one older than STALE_S
is marked stale with its age (``stale_s`` in the JSON). How it is shown is gcs/commands/view.py."""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from sitl_vehicle.core.modes import ROVER_MODES

from gcs.common import EXIT_OK
from gcs.protocol.link import armed, landed_name, mode_name
from gcs.stack.secure import describe
from gcs.stack.session import find_vehicle, held, link_alive, open_link, proc_alive, session_path
from gcs.stack.supervisor import zenoh_session
from gcs.commands.view import LiveView

STALE_S = 2.0             # a field whose message has not come for this long is stale
ROVER_MODE_NAMES = {main << 16 | sub << 24: name for name, (main, sub) in ROVER_MODES.items()}


def rover_mode_name(custom_mode: int) -> str:
    """The rover's own name of its HEARTBEAT custom_mode (MANUAL, AUTO, HOLD)."""
    return ROVER_MODE_NAMES.get(custom_mode) or mode_name(custom_mode)


def vehicle_fields(L, d: int, namer=mode_name) -> dict:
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


def rover_fields(L, d: int, r: int) -> dict:
    out = {}
    rp, rhb, lp = L.get((r, "LOCAL_POSITION_NED")), L.get((r, "HEARTBEAT")), \
        L.get((d, "LOCAL_POSITION_NED"))
    if rp is None:
        return out
    out["rover_position_ned_m"] = [round(rp.x, 3), round(rp.y, 3), round(rp.z, 3)], \
        "rover LOCAL_POSITION_NED"
    if rhb is not None:
        out["rover_mode"] = rover_mode_name(rhb.custom_mode), "rover HEARTBEAT"
    out["rover_velocity_ned_mps"] = [round(rp.vx, 3), round(rp.vy, 3), round(rp.vz, 3)], \
        "rover LOCAL_POSITION_NED"           # the rover's own, not the drone's estimate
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
    fields = vehicle_fields(g.last, d, rover_mode_name if d == r else mode_name)
    fields.update(rover_fields(g.last, d, r))
    # the EHGO stream (DEBUG_VECT, NAMED_VALUE_FLOAT by name), kept by the Watcher
    fields.update({k: (v, f"ehgo {k}") for k, v in getattr(g, "ehgo", {}).items()})
    out: dict = {"time": time.time(), "system": "running"}
    if session.get("run_dir"):
        out["run_dir"] = session["run_dir"]
    out["vehicle_time_s"] = g.vehicle_s(d)
    why = held_reason(session, g, d)
    if why:
        out["vehicle_time_held"] = why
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
        now = time.monotonic()
        out["stale_s"] = stale_fields(fields, heard, now)
        age = now - heard.get("bridge stats", -math.inf)
        if "mocap" in out and age > STALE_S:        # the bridge's statistics stopped
            out["stale_s"]["mocap"] = round(age, 1) if math.isfinite(age) else None
    return out


def held_reason(session: dict, g, d: int) -> str | None:
    """Why the vehicle's time stands at 0, when it does: a seeded session's lockstep
    waits for 'gcs mission run' (the vehicle sends heartbeats only until then)."""
    if not held(session) or g.vehicle_s(d) not in (None, 0.0):
        return None
    return (f"held at 0 s: a seeded session (gcs up --seed {session['seed']}) starts its "
            f"clock when 'gcs mission run{session.get('flags', '')}' joins the lockstep, so "
            "the same seed and mission fly the same; until then nothing moves or is sent "
            "but heartbeats")


def gone_snapshot(reason: str, path) -> dict:
    """What status and watch show once the system is gone: that, and no values."""
    return {"time": time.time(), "system": "gone", "reason": reason, "session": str(path)}


def system_state(args, session: dict) -> tuple[str, str]:
    """("running" | "gone" | "new", why) of the system a watch looks at: gone once its
    session file is removed ('gcs down') or its processes stopped; new when another
    'gcs up' wrote the session file since (its values must not mix with these)."""
    if session.get("connect"):
        return "running", ""
    path = session_path(args)
    try:
        now = json.loads(path.read_text())
    except (OSError, ValueError):
        return "gone", f"stopped: {path} was removed ('gcs down{session.get('flags', '')}')"
    if _identity(now) != _identity(session):
        alive = any(proc_alive(p) for p in now.get("procs", []))
        return ("new", "a new 'gcs up'") if alive else ("gone", "its processes stopped")
    if not any(proc_alive(p) for p in session.get("procs", [])):
        return "gone", "its processes stopped"
    return "running", ""


def _identity(session: dict):
    return session.get("run_dir"), tuple(p.get("pid") for p in session.get("procs", []))


def link_status(session: dict) -> dict | None:
    """The link process's status file (gcs/protocol/router.py), when it is fresh."""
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
            stats = json.loads(bytes(sample.payload.to_bytes()))
            self.stats.clear()
            self.stats.update(stats)
            self.heard["bridge stats"] = time.monotonic()
        except Exception:
            pass

    def close(self):
        if self.zs is not None:
            try:
                self.sub.undeclare()
            except Exception:
                pass


class Watch:
    """The link, the Watcher and the vehicle of one session: opened again for a new
    session, so nothing of the old one (its last values, its statistics) is shown."""

    def __init__(self, args):
        self.session, self.g = open_link(args)
        self.w = None
        try:
            self.sysid = find_vehicle(args, self.session, self.g, "drone")
            self.w = Watcher(self.session, self.g, self.sysid)
        except BaseException:
            self.close()
            raise

    def snapshot(self, seconds: float) -> dict:
        return snapshot(self.session, self.g, seconds, self.w.zs, self.w.stats, self.sysid,
                        self.w.heard)

    def close(self) -> None:
        if self.w is not None:
            self.w.close()
        self.g.close()


def cmd_status(args, watch: bool = False) -> int:
    """``gcs status`` (one snapshot) and ``gcs watch`` (a live view until Ctrl-C or
    ``--duration``) of ``--sysid`` (default: the session's drone). The watch checks
    its system about twice a second: once it is gone it says so, shows no values,
    and waits for a new 'gcs up', which it then watches from scratch."""
    cur = Watch(args)
    view = None
    try:
        view = LiveView(json_lines=args.json, live=watch)
        t0 = time.monotonic()
        gone, checked = None, 0.0
        while True:
            if watch and time.monotonic() - checked >= 0.5:
                checked = time.monotonic()
                state, why = system_state(args, cur.session)
                if state == "new" or (state == "running" and gone):
                    cur.close()
                    cur, gone = Watch(args), None
                elif state == "gone" and gone is None:
                    gone = why
            if gone:
                view.show(gone_snapshot(f"{gone}; waiting for a new 'gcs up"
                                        f"{cur.session.get('flags', '')}'",
                                        session_path(args)))
                time.sleep(0.1)
            else:
                view.show(cur.snapshot(0.1 if watch else 1.5))
            if not watch or (args.duration and time.monotonic() - t0 >= args.duration):
                return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        if view is not None:
            view.close()
        cur.close()

