"""``gcs status`` and ``gcs watch``: one snapshot, or a live view, of the vehicle, the
rover, the EHGO stream, the bridge's motion-capture statistics and the landing
supervisor."""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from .common import EXIT_OK, CliError, say
from .link import armed, landed_name, mode_name
from .secure import describe
from .session import find_vehicle, open_link
from .supervisor import zenoh_session


def snapshot(session: dict, g, seconds: float = 1.0, zs=None, stats=None) -> dict:
    """Collect the latest of everything for about ``seconds`` of wall time."""
    d, r = session["drone_id"], session["rover_id"]
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        g.pump(0.05)
    L = g.last
    out: dict = {"time": time.time()}
    hb = L.get((d, "HEARTBEAT"))
    if hb is not None:
        out["mode"] = mode_name(hb.custom_mode)
        out["armed"] = armed(hb)
    if not session.get("connect"):
        out["security"] = describe(session, None if hb is None else bool(hb._signed))
    ess = L.get((d, "EXTENDED_SYS_STATE"))
    if ess is not None:
        out["landed_state"] = landed_name(ess.landed_state)
    lp = L.get((d, "LOCAL_POSITION_NED"))
    if lp is not None:
        out["position_ned_m"] = [round(lp.x, 3), round(lp.y, 3), round(lp.z, 3)]
        out["velocity_ned_mps"] = [round(lp.vx, 3), round(lp.vy, 3), round(lp.vz, 3)]
    att = L.get((d, "ATTITUDE"))
    if att is not None:
        out["attitude_deg"] = [round(math.degrees(v), 2) for v in (att.roll, att.pitch, att.yaw)]
    rp = L.get((r, "LOCAL_POSITION_NED"))
    rhb = L.get((r, "HEARTBEAT"))
    if rp is not None:
        out["rover_position_ned_m"] = [round(rp.x, 3), round(rp.y, 3), round(rp.z, 3)]
        if rhb is not None:
            out["rover_mode"] = mode_name(rhb.custom_mode)
        if lp is not None:
            out["distance_to_rover_m"] = round(math.hypot(lp.x - rp.x, lp.y - rp.y), 3)
            out["height_above_rover_m"] = round(rp.z - lp.z, 3)
    bat = L.get((d, "BATTERY_STATUS"))
    if bat is not None:
        out["battery_percent"] = bat.battery_remaining
    # the EHGO stream (DEBUG_VECT, NAMED_VALUE_FLOAT by name), kept by the Watcher
    out.update(getattr(g, "ehgo", {}))
    out["last_messages"] = [t for _, s, t in g.text_log if s in (d, r)][-5:]
    if zs is not None:
        out.update(zenoh_status(session, zs, stats))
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
    """Keeps the EHGO stream and the bridge statistics while status is collected."""

    def __init__(self, session: dict, g):
        self.session = session
        self.g = g
        self.ehgo = {}
        orig = g._note

        def note(msg):
            orig(msg)
            if msg.get_srcSystem() != session["drone_id"]:
                return
            t = msg.get_type()
            if t == "DEBUG_VECT":
                self.ehgo[msg.name.lower()] = [round(msg.x, 4), round(msg.y, 4), round(msg.z, 4)]
            elif t == "NAMED_VALUE_FLOAT":
                self.ehgo[msg.name.lower()] = round(msg.value, 4)
        g._note = note
        g.ehgo = self.ehgo
        self.zs = None
        self.stats: dict = {}
        if session.get("connect"):
            return                      # a vehicle of its own: no bridge, no zenoh
        try:
            self.zs = zenoh_session(session)

            def on_stats(sample):
                try:
                    self.stats.clear()
                    self.stats.update(json.loads(bytes(sample.payload.to_bytes())))
                except Exception:
                    pass
            self.sub = self.zs.declare_subscriber(f"{session['namespace']}/bridge/stats",
                                                  on_stats)
        except Exception as e:
            say(f"  (no zenoh link to the bridge: {e})")
            self.zs = None

    def close(self):
        if self.zs is not None:
            try:
                self.sub.undeclare()
            except Exception:
                pass


def _fmt_status(s: dict) -> str:
    lines = [f"mode {s.get('mode', '?')}  armed {s.get('armed', '?')}  "
             f"landed {s.get('landed_state', '?')}  battery {s.get('battery_percent', '?')} %  "
             f"supervisor {s.get('supervisor', '?')}",
             f"position {s.get('position_ned_m')} m NED  velocity {s.get('velocity_ned_mps')} "
             f"m/s  attitude {s.get('attitude_deg')} deg",
             f"rover {s.get('rover_position_ned_m')} ({s.get('rover_mode', '?')})  distance "
             f"{s.get('distance_to_rover_m')} m  height above it {s.get('height_above_rover_m')} m"]
    if "mocap" in s:
        lines.append("motion capture " + ", ".join(
            f"{b} {v['rate_hz']} Hz age {1000 * (v['age_s'] or 0):.0f} ms"
            for b, v in s["mocap"].items()))
    lines.append(f"EHGO sigma_rho {s.get('sig_rho')} m/s^2  varsigma_xi {s.get('vsig_xi')} "
                 f"rad/s^2  rover v {s.get('rov_vel')} m/s  residual {s.get('ehgo_res')} m")
    if "security" in s:
        lines.append(f"security: {s['security']}")
    for t in s.get("last_messages", []):
        lines.append(f"  > {t}")
    return "\n".join(lines)


def cmd_status(args, watch: bool = False) -> int:
    session, g = open_link(args)
    w = None
    try:
        find_vehicle(args, session, g, "drone")
        w = Watcher(session, g)
        t0 = time.monotonic()
        while True:
            s = snapshot(session, g, 1.5 if not watch else 0.1, w.zs, w.stats)
            if args.json:
                say(json.dumps(s))
            elif watch:
                sys.stdout.write("\x1b[2J\x1b[H" + _fmt_status(s) + "\n")
                sys.stdout.flush()
            else:
                say(_fmt_status(s))
            if not watch or (args.duration and time.monotonic() - t0 >= args.duration):
                return EXIT_OK
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        if w is not None:
            w.close()
        g.close()
