"""``gcs``: start, watch and command the SITL system.

    gcs up [--speed N]            start vehicle, rover and bridge; wait until ready
    gcs status [--json]           one snapshot        gcs watch [--json]  live view
    gcs arm | disarm | takeoff [--alt M] | hold | goto X Y Z | track [--offset M]
    gcs land [--on-rover] | abort | rtl
    gcs param list | get NAME | set NAME VALUE | save FILE | load FILE
    gcs mission run FILE.toml | mission upload FILE.toml
    gcs rover drive | rover path NAME [--speed V] [--size M]
    gcs log list | log plot RUN | log export RUN --csv
    gcs demo [--speed N]          the whole story, unattended
    gcs down                      stop what `gcs up` started

Exit codes: 0 done, 1 refused or failed (the vehicle's reason is printed), 2 bad input.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SESSION = Path("runs") / ".gcs" / "session.json"
BASE_PORTS = {"gcs": 14550, "gcs_local": 18570, "api": 14540, "api_local": 14580,
              "bridge": 14560, "z_drone": 7450, "z_rover": 7451, "z_bridge": 7452,
              "rover_gcs_local": 18571, "rover_api_local": 14581}


class CliError(Exception):
    """A failure with a message a person can act on (exit 1)."""


def say(text: str) -> None:
    print(text, flush=True)


# ---------------------------------------------------------------------- session
def load_session(path: Path) -> dict:
    if not path.exists():
        raise CliError(f"no running system (no {path}); start one with 'gcs up'")
    return json.loads(path.read_text())


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return True
    except OSError:
        return False


def cmd_up(args) -> int:
    sess_path = Path(args.session)
    if sess_path.exists():
        s = json.loads(sess_path.read_text())
        if any(_alive(p["pid"]) for p in s["procs"]):
            raise CliError(f"a system is already running ({sess_path}); 'gcs down' first")
    session = start_system(args)
    sess_path.parent.mkdir(parents=True, exist_ok=True)
    sess_path.write_text(json.dumps(session, indent=1))
    say(f"up: vehicle sysid {session['drone_id']}, rover sysid {session['rover_id']}, bridge "
        f"on namespace {session['namespace']}; ground station port udp {session['ports']['gcs']}"
        f"; speed x{session['speed']:g}; logs in {session['run_dir']}")
    for p in session["procs"]:
        say(f"  {p['name']:7s} pid {p['pid']:7d}  log {p['log']}")
    return 0


def start_system(args) -> dict:
    off = args.port_offset
    ports = {k: v + off for k, v in BASE_PORTS.items()}
    run_dir = Path(args.run_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S")).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    speed = args.speed
    py = sys.executable
    common = ["--speed", str(speed), "--log-dir", str(run_dir)]
    drone = [py, "-m", "sitl_vehicle.cli", "drone", *common,
             "--set", f"mavlink.gcs_port={ports['gcs']}",
             "--set", f"mavlink.gcs_local_port={ports['gcs_local']}",
             "--set", f"mavlink.api_port={ports['api']}",
             "--set", f"mavlink.api_local_port={ports['api_local']}",
             "--set", f"mavlink.bridge_port={ports['bridge']}",
             "--set", f'zenoh.listen=["tcp/127.0.0.1:{ports["z_drone"]}"]']
    if args.drone_config:
        drone += ["--config", args.drone_config]
    rover = [py, "-m", "sitl_vehicle.cli", "rover", *common,
             "--set", f"mavlink.gcs_port={ports['gcs']}",
             "--set", f"mavlink.gcs_local_port={ports['rover_gcs_local']}",
             "--set", f"mavlink.api_port={ports['api']}",
             "--set", f"mavlink.api_local_port={ports['rover_api_local']}",
             "--set", f'zenoh.listen=["tcp/127.0.0.1:{ports["z_rover"]}"]',
             "--set", f"rover.start_mode={args.rover_mode}"]
    if args.rover_config:
        rover += ["--config", args.rover_config]
    bridge = [py, "-m", "bridge.main", "--vehicle-port", str(ports["bridge"]),
              "--gcs-port", str(ports["gcs"]), "--connect", f"tcp/127.0.0.1:{ports['z_drone']}",
              "--connect", f"tcp/127.0.0.1:{ports['z_rover']}",
              "--listen", f"tcp/127.0.0.1:{ports['z_bridge']}"]
    key = getattr(args, "signing_key", None)
    if key:
        from sitl_vehicle.config import parse_key
        try:
            parse_key(key)
        except ValueError as e:
            raise CliError(f"--signing-key: {e}") from None
        for argv in (drone, rover, bridge):     # the rover is commanded too
            argv += ["--set", f"security.signing_key={key}"]
    for extra, argv in ((args.set_drone, drone), (args.set_rover, rover),
                        (args.set_bridge, bridge)):
        for kv in extra or []:
            argv += ["--set", kv]
    procs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    try:
        for name, argv in (("vehicle", drone), ("rover", rover), ("bridge", bridge)):
            log = run_dir / f"{name}.log"
            f = open(log, "w")
            p = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env,
                                 start_new_session=True)
            procs.append({"name": name, "pid": p.pid, "log": str(log), "popen": p})
            _wait_ready(procs[-1], timeout=120)
        session = {"ports": ports, "speed": speed, "run_dir": str(run_dir), "namespace": "sitl",
                   "drone_id": 1, "rover_id": 2, "signing_key": key or "",
                   "procs": [{k: v for k, v in p.items() if k != "popen"} for p in procs]}
        _wait_link(session, timeout=15)
        return session
    except BaseException:
        for p in procs:
            if p["popen"].poll() is None:
                p["popen"].terminate()
        for p in procs:
            try:
                p["popen"].wait(timeout=10)
            except subprocess.TimeoutExpired:
                p["popen"].kill()
        raise


def _wait_ready(p: dict, timeout: float) -> None:
    t0 = time.monotonic()
    last = 0.0
    while time.monotonic() - t0 < timeout:
        text = Path(p["log"]).read_text(errors="replace")
        if "READY" in text:
            return
        if p["popen"].poll() is not None:
            raise CliError(f"{p['name']} exited ({p['popen'].returncode}):\n{text[-2000:]}")
        if time.monotonic() - last > 5:
            if last:
                say(f"  waiting for {p['name']} ({time.monotonic() - t0:.0f} s; the first start "
                    "compiles the flight core)")
            last = time.monotonic()
        time.sleep(0.1)
    raise CliError(f"{p['name']} not ready within {timeout:.0f} s; see {p['log']}")


def link_for(session: dict):
    """The MAVLink link of a session; it signs when the session has a key."""
    from .link import GcsLink
    g = GcsLink(session["ports"]["gcs"], speed=session["speed"])
    if session.get("signing_key"):
        from sitl_vehicle.mavlink.links import setup_signing
        setup_signing(g.m.mav, bytes.fromhex(session["signing_key"]), link_id=9,
                      sign_outgoing=True)
    return g


def _wait_link(session: dict, timeout: float) -> None:
    from pymavlink.dialects.v20 import common as M
    g = link_for(session)
    try:
        port = session["ports"]["gcs"]
        if g.recv(["HEARTBEAT"], timeout, session["drone_id"]) is None:
            raise CliError(f"no vehicle heard on udp {port} within {timeout:.0f} s")
        if g.recv(["HEARTBEAT"], timeout, session["rover_id"]) is None:
            raise CliError(f"no rover heard on udp {port} within {timeout:.0f} s")
        ok = g.wait(lambda m: m.onboard_control_sensors_health &
                    M.MAV_SYS_STATUS_SENSOR_VISION_POSITION, timeout, ("SYS_STATUS",),
                    session["drone_id"])
        if ok is None:
            raise CliError(f"the vehicle has no motion capture after {timeout:.0f} s "
                           "(is the bridge connected to the vehicles' zenoh endpoints?)")
    finally:
        g.close()


def cmd_down(args) -> int:
    path = Path(args.session)
    s = load_session(path)
    for p in reversed(s["procs"]):
        if _alive(p["pid"]):
            os.kill(p["pid"], signal.SIGTERM)
    t0 = time.monotonic()
    for p in reversed(s["procs"]):
        while _alive(p["pid"]) and time.monotonic() - t0 < 10:
            try:
                os.waitpid(p["pid"], os.WNOHANG)
            except ChildProcessError:
                pass
            time.sleep(0.05)
        if _alive(p["pid"]):
            os.kill(p["pid"], signal.SIGKILL)
            say(f"  {p['name']} did not stop in 10 s: killed")
        else:
            say(f"  {p['name']} stopped")
    path.unlink()
    say(f"down: logs kept in {s['run_dir']}")
    return 0


# ---------------------------------------------------------------------- status
def snapshot(session: dict, g, seconds: float = 1.0, zs=None, stats=None) -> dict:
    """Collect the latest of everything for about ``seconds`` of wall time."""
    from .link import LANDED, mode_name
    d, r = session["drone_id"], session["rover_id"]
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        g.pump(0.05)
    L = g.last
    out: dict = {"time": time.time()}
    hb = L.get((d, "HEARTBEAT"))
    if hb is not None:
        out["mode"] = mode_name(hb.custom_mode)
        out["armed"] = bool(hb.base_mode & 128)
    ess = L.get((d, "EXTENDED_SYS_STATE"))
    if ess is not None:
        out["landed_state"] = LANDED.get(ess.landed_state, "?")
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
    for t in s.get("last_messages", []):
        lines.append(f"  > {t}")
    return "\n".join(lines)


def cmd_status(args, watch: bool = False) -> int:
    session = load_session(Path(args.session))
    g = link_for(session)
    w = Watcher(session, g)
    try:
        if g.recv(["HEARTBEAT"], 10, session["drone_id"]) is None:
            raise CliError(f"no vehicle heard on udp {session['ports']['gcs']} within 10 s")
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
                return 0
    except KeyboardInterrupt:
        return 0
    finally:
        w.close()
        g.close()


# ---------------------------------------------------------------------- commands
def _result(g, res, what: str) -> int:
    from .link import RESULT_NAMES
    if res == 0:
        say(f"{what}: accepted")
        return 0
    if res is None:
        raise CliError(f"{what}: no answer from the vehicle")
    raise CliError(f"the vehicle refused to {what}: {g.reason or RESULT_NAMES.get(res, res)}")


def _with_link(args, fn) -> int:
    session = load_session(Path(args.session))
    g = link_for(session)
    try:
        if g.recv(["HEARTBEAT"], 10, args.sysid or session["drone_id"]) is None:
            raise CliError(f"no vehicle heard on udp {session['ports']['gcs']} within 10 s")
        return fn(session, g, args.sysid or session["drone_id"])
    finally:
        g.close()


def _wait_cond(g, session, sysid, pred, vehicle_timeout_s: float, what: str, types):
    wall = vehicle_timeout_s / session["speed"]
    t0 = time.monotonic()
    last = t0
    while time.monotonic() - t0 < wall:
        m = g.recv(list(types), 0.5, sysid)
        if m is not None and pred(m):
            return m
        if time.monotonic() - last > 5:
            say(f"  ... waiting for {what} ({(time.monotonic() - t0) * session['speed']:.0f} s)")
            last = time.monotonic()
    raise CliError(f"timed out after {vehicle_timeout_s:.0f} s (vehicle time) waiting for {what}")


def do_arm(session, g, sysid, arm=True):
    return _result(g, g.command(400, 1 if arm else 0, sysid=sysid), "arm" if arm else "disarm")


def do_takeoff(session, g, sysid, alt=1.5, wait=True):
    from pymavlink.dialects.v20 import common as M
    ok = g.wait(lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK,
                5, ("SYS_STATUS",), sysid)
    if ok is None:
        say("  the vehicle reports pre-arm checks failing; trying anyway")
    hb = g.latest("HEARTBEAT", sysid, 2)
    if hb is not None and not hb.base_mode & 128:
        do_arm(session, g, sysid)
    home = g.latest("HOME_POSITION", sysid, 0.5)
    lp = g.latest("LOCAL_POSITION_NED", sysid, 2)
    z0 = lp.z if lp is not None else 0.0           # the ground, or the rover's platform
    alt_amsl = (home.altitude / 1000.0 if home else 488.0) - z0 + alt
    _result(g, g.command(22, 0, 0, 0, math.nan, math.nan, math.nan, alt_amsl, sysid=sysid),
            f"take off to {alt:.2f} m")
    if wait:
        _wait_cond(g, session, sysid, lambda m: abs(m.z - (z0 - alt)) < 0.05 and abs(m.vz) < 0.1,
                   30, f"the hover {alt:.2f} m up", ("LOCAL_POSITION_NED",))
        say(f"hovering at {alt:.2f} m")
    return 0


def cmd_simple(args) -> int:
    c = args.command

    def run(session, g, sysid):
        if c == "arm":
            return do_arm(session, g, sysid, True)
        if c == "disarm":
            return do_arm(session, g, sysid, False)
        if c == "takeoff":
            return do_takeoff(session, g, sysid, args.alt, wait=not args.no_wait)
        if c == "hold":
            return _result(g, g.set_mode(4, 3, sysid), "hold")
        if c == "rtl":
            return _result(g, g.command(20, sysid=sysid), "return to launch")
        if c == "goto":
            from pymavlink.dialects.v20 import common as M
            res = g.command_int(192, M.MAV_FRAME_LOCAL_NED, int(round(args.x * 1e4)),
                                int(round(args.y * 1e4)), args.z, -1, 0, 0, math.nan,
                                sysid=sysid)
            _result(g, res, f"go to [{args.x}, {args.y}, {args.z}]")
            if not args.no_wait:
                _wait_cond(g, session, sysid, lambda m: math.dist((m.x, m.y, m.z),
                                                                  (args.x, args.y, args.z)) < 0.05,
                           60, "the position", ("LOCAL_POSITION_NED",))
                say("arrived")
            return 0
        if c == "failure":
            return do_failure(g, session, sysid, args)
        if c == "track":
            res = g.command(32, session["rover_id"], args.offset, sysid=sysid)
            return _result(g, res, f"track the rover {args.offset:.2f} m above")
        if c == "land":
            if args.on_rover:
                return land_on_rover(session, g, sysid, wait=not args.no_wait,
                                     direct=args.direct)
            _result(g, g.command(21, sysid=sysid), "land")
            if not args.no_wait:
                _wait_cond(g, session, sysid, lambda m: m.landed_state == 1, 60, "the landing",
                           ("EXTENDED_SYS_STATE",))
                say("landed")
            return 0
        if c == "abort":
            r = supervisor_request(session, {"action": "abort"})
            say(f"abort: {r['reason']}")
            if not r["accepted"]:
                _result(g, g.set_mode(4, 3, sysid), "hold")
            return 0
        raise CliError(f"unknown command {c}")
    return _with_link(args, run)


_ZS: dict = {}


def zenoh_session(session: dict):
    """One zenoh session per process, to the bridge (opening one per request would
    make every peer handle a new connection each time)."""
    from sitl_vehicle.zenoh_io import open_session
    key = session["ports"]["z_bridge"]
    if key not in _ZS:
        _ZS[key] = open_session((), [f"tcp/127.0.0.1:{key}"])
    return _ZS[key]


def close_zenoh() -> None:
    for zs in _ZS.values():
        try:
            zs.close()
        except Exception:
            pass
    _ZS.clear()


def supervisor_request(session: dict, payload: dict, timeout: float = 5.0) -> dict:
    from sitl_vehicle.zenoh_io import query_json
    r = query_json(zenoh_session(session), f"{session['namespace']}/landing/request",
                   payload, timeout)
    if r is not None:
        return r
    raise CliError("no answer from the landing supervisor (is sitl-bridge running?)")


def supervisor_state(session: dict) -> dict:
    return supervisor_request(session, {"action": "status"})["state"]


def land_on_rover(session, g, sysid, wait=True, direct=False, offset=None, timeout_s=120):
    if direct:
        return _result(g, g.command(21, 0, 2, sysid=sysid), "land on the rover")
    req = {"action": "land"}
    if offset is not None:
        req["z_offset_m"] = offset
    r = supervisor_request(session, req)
    if not r["accepted"]:
        raise CliError(f"the landing supervisor refused: {r['reason']}")
    say("landing on the rover: tracking it from above")
    if not wait:
        return 0
    wall = timeout_s / session["speed"]
    t0 = time.monotonic()
    phase = "approach"
    while time.monotonic() - t0 < wall:
        g.pump(0.1)
        st = supervisor_state(session)
        if st["phase"] != phase:
            phase = st["phase"]
            say(f"  supervisor: {phase}")
        if phase == "landed":
            res = st["result"]
            e = res["touchdown_error_m"]
            say(f"landed on the rover: touchdown error [{e[0] * 100:.1f}, {e[1] * 100:.1f}, "
                f"{e[2] * 100:.1f}] cm ({res['touchdown_horizontal_error_m'] * 100:.1f} cm "
                f"horizontal), handoff {res['t_handoff_s'] - res['t_request_s']:.1f} s and "
                f"touchdown {res['t_touchdown_s'] - res['t_request_s']:.1f} s after the request")
            return 0
        if phase == "aborted":
            raise CliError(f"the landing was aborted: {st['reason']}")
        time.sleep(0.2)
    raise CliError(f"timed out after {timeout_s:.0f} s (vehicle time) waiting for the landing")


# ---------------------------------------------------------------------- parameters
def cmd_param(args) -> int:
    from pymavlink.dialects.v20 import common as M
    from sitl_vehicle.mavlink.px4 import pack_int_param, unpack_int_param

    def value_of(m):
        return unpack_int_param(m.param_value) if m.param_type == M.MAV_PARAM_TYPE_INT32 \
            else m.param_value

    def fetch_all(g, sysid):
        g.m.mav.param_request_list_send(sysid, 1)
        vals, count = {}, None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 15 and (count is None or len(vals) < count):
            m = g.recv(["PARAM_VALUE"], 2, sysid)
            if m is None:
                break
            count = m.param_count
            vals[m.param_id] = m
        if count is None or len(vals) < count:
            raise CliError(f"got {len(vals)} of {count} parameters")
        return vals

    def get_one(g, sysid, name):
        g.m.mav.param_request_read_send(sysid, 1, name.encode(), -1)
        m = g.recv(["PARAM_VALUE", "PARAM_ERROR"], 3, sysid,
                   cond=lambda m: m.param_id == name)
        if m is None:
            raise CliError(f"no answer for parameter {name}")
        if m.get_type() == "PARAM_ERROR":
            raise CliError(f"the vehicle has no parameter {name}")
        return m

    def set_one(g, sysid, name, text):
        cur = get_one(g, sysid, name)
        try:
            v = float(text)
        except ValueError:
            raise CliError(f"{name}: {text!r} is not a number") from None
        if cur.param_type == M.MAV_PARAM_TYPE_INT32:
            if v != int(v):
                raise CliError(f"{name} is an integer parameter, got {text}")
            wire = pack_int_param(int(v))
        else:
            wire = v
        n = len(g.texts)
        g.m.mav.param_set_send(sysid, 1, name.encode(), wire, cur.param_type)
        m = g.recv(["PARAM_VALUE", "PARAM_ERROR"], 3, sysid, cond=lambda m: m.param_id == name)
        if m is None:
            raise CliError(f"no answer setting {name}")
        if m.get_type() == "PARAM_ERROR":
            g.recv(["STATUSTEXT"], 0.5, sysid)
            raise CliError(f"the vehicle refused {name} = {text}: "
                           f"{'; '.join(g.texts[n:]) or 'out of range'}")
        return m

    def run(session, g, sysid):
        a = args.action
        if a == "list":
            vals = fetch_all(g, sysid)
            for name in sorted(vals):
                say(f"{name:16s} {value_of(vals[name]):g}")
            return 0
        if a == "get":
            say(f"{args.name} = {value_of(get_one(g, sysid, args.name)):g}")
            return 0
        if a == "set":
            m = set_one(g, sysid, args.name, args.value)
            say(f"{args.name} = {value_of(m):g}")
            return 0
        if a == "save":
            vals = fetch_all(g, sysid)
            Path(args.file).write_text("".join(f"{n}\t{value_of(vals[n])!r}\n"
                                               for n in sorted(vals)))
            say(f"saved {len(vals)} parameters to {args.file}")
            return 0
        if a == "load":
            lines = [ln.split() for ln in Path(args.file).read_text().splitlines()
                     if ln.strip() and not ln.startswith("#")]
            for parts in lines:
                if len(parts) < 2:
                    raise CliError(f"{args.file}: bad line {' '.join(parts)!r}")
                set_one(g, sysid, parts[0], parts[1])
            say(f"loaded {len(lines)} parameters from {args.file}")
            return 0
        raise CliError(f"unknown param action {a}")
    return _with_link(args, run)


# ---------------------------------------------------------------------- failures
FAILURE_UNITS = {"mocap": 6, "vio": 6, "motor": 101}
FAILURE_TYPES = ("ok", "off", "stuck", "garbage", "wrong", "slow", "delayed", "intermittent")


def do_failure(g, session, sysid, args) -> int:
    """MAV_CMD_INJECT_FAILURE, like PX4's ``failure <unit> <type> -i <instance>``."""
    if args.rover:
        sysid = session["rover_id"]
    vals = list(args.value or [])
    if len(vals) > 3:
        raise CliError("at most three --value numbers (param5..param7)")
    vals += [math.nan] * (3 - len(vals))
    res = g.command(420, FAILURE_UNITS[args.unit], FAILURE_TYPES.index(args.type),
                    args.instance, args.duration if args.duration is not None else math.nan,
                    *vals, sysid=sysid)
    what = f"{args.unit} {args.type}" + (f" -i {args.instance}" if args.instance else "")
    return _result(g, res, f"inject failure {what}")


# ---------------------------------------------------------------------- rover
def cmd_rover(args) -> int:
    from .rover import drive, set_path
    session = load_session(Path(args.session))
    g = link_for(session)
    try:
        rid = args.sysid or session["rover_id"]
        if g.recv(["HEARTBEAT"], 10, rid) is None:
            raise CliError(f"no rover heard on udp {session['ports']['gcs']} within 10 s")
        if args.action == "path":
            return set_path(g, rid, args.name, args.speed, args.size)
        return drive(g, rid, args.duration)
    finally:
        g.close()


# ---------------------------------------------------------------------- entry
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gcs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--session", default=str(DEFAULT_SESSION),
                    help="session file of 'gcs up' (default runs/.gcs/session.json)")
    sub = ap.add_subparsers(dest="command", required=True)

    def with_sysid(p):
        p.add_argument("--sysid", type=int, help="vehicle system id (default: the drone)")
        return p

    up = sub.add_parser("up", help="start vehicle, rover and bridge")
    up.add_argument("--speed", type=float, default=1.0)
    up.add_argument("--run-dir")
    up.add_argument("--port-offset", type=int, default=0,
                    help="add this to every port (to run a second system beside the first)")
    up.add_argument("--rover-mode", default="AUTO", choices=("AUTO", "HOLD", "MANUAL"))
    up.add_argument("--drone-config")
    up.add_argument("--rover-config")
    up.add_argument("--set-drone", action="append", metavar="KEY=VALUE")
    up.add_argument("--set-rover", action="append", metavar="KEY=VALUE")
    up.add_argument("--set-bridge", action="append", metavar="KEY=VALUE")
    up.add_argument("--signing-key", help="MAVLink 2 signing key, 64 hex digits: the "
                                          "vehicle then takes only signed messages; gcs "
                                          "and the bridge sign with it (kept in the session)")
    up.set_defaults(func=cmd_up)
    sub.add_parser("down", help="stop what 'gcs up' started").set_defaults(func=cmd_down)
    for name in ("status", "watch"):
        p = with_sysid(sub.add_parser(name, help=f"{name} the system"))
        p.add_argument("--json", action="store_true")
        p.add_argument("--duration", type=float, help="watch: stop after this many seconds")
        p.set_defaults(func=lambda a, w=(name == "watch"): cmd_status(a, w))
    for name in ("arm", "disarm", "hold", "rtl", "abort"):
        with_sysid(sub.add_parser(name)).set_defaults(func=cmd_simple)
    p = with_sysid(sub.add_parser("takeoff"))
    p.add_argument("--alt", type=float, default=1.5)
    p.add_argument("--no-wait", action="store_true")
    p.set_defaults(func=cmd_simple)
    p = with_sysid(sub.add_parser("goto", help="go to a local NED position (z down)"))
    for k in ("x", "y", "z"):
        p.add_argument(k, type=float)
    p.add_argument("--no-wait", action="store_true")
    p.set_defaults(func=cmd_simple)
    p = with_sysid(sub.add_parser("track", help="track the rover from above"))
    p.add_argument("--offset", type=float, default=1.0)
    p.set_defaults(func=cmd_simple)
    p = with_sysid(sub.add_parser("land"))
    p.add_argument("--on-rover", action="store_true")
    p.add_argument("--direct", action="store_true",
                   help="with --on-rover: the vehicle's own PRECLAND, without the supervisor")
    p.add_argument("--no-wait", action="store_true")
    p.set_defaults(func=cmd_simple)
    p = with_sysid(sub.add_parser(
        "failure", help="inject a failure (MAV_CMD_INJECT_FAILURE; SYS_FAILURE_EN must be 1)",
        description="Inject a failure into the simulated world, as PX4's 'failure' command: "
                    "'gcs failure mocap off --duration 0.2' drops the drone's motion capture "
                    "for 0.2 s, 'gcs failure motor wrong -i 1 --value 0.8' leaves rotor 1 "
                    "at 80 %% thrust, 'gcs failure mocap ok' clears. README, Failure injection."))
    p.add_argument("unit", choices=tuple(FAILURE_UNITS))
    p.add_argument("type", choices=FAILURE_TYPES)
    p.add_argument("-i", "--instance", type=int, default=0, help="motor 1..6 (0: all)")
    p.add_argument("--duration", type=float, help="seconds of a dropout or freeze "
                                                  "(default: until 'ok')")
    p.add_argument("--value", type=float, action="append",
                   help="param5..7: latency ms, jitter ms; loss fraction; thrust factor; "
                        "glitch offset x y z (m)")
    p.add_argument("--rover", action="store_true", help="the rover's motion capture")
    p.set_defaults(func=cmd_simple)
    p = with_sysid(sub.add_parser("param"))
    ps = p.add_subparsers(dest="action", required=True)
    ps.add_parser("list")
    ps.add_parser("get").add_argument("name")
    s = ps.add_parser("set")
    s.add_argument("name")
    s.add_argument("value")
    ps.add_parser("save").add_argument("file")
    ps.add_parser("load").add_argument("file")
    p.set_defaults(func=cmd_param)
    p = with_sysid(sub.add_parser("mission"))
    ms = p.add_subparsers(dest="action", required=True)
    ms.add_parser("run").add_argument("file")
    ms.add_parser("upload").add_argument("file")
    p.set_defaults(func=lambda a: __import__("gcs.mission", fromlist=["x"]).cmd_mission(a))
    p = with_sysid(sub.add_parser("rover"))
    rs = p.add_subparsers(dest="action", required=True)
    d = rs.add_parser("drive", help="keyboard teleop: w/s north/south, a/d west/east, "
                                    "space stop, q quit")
    d.add_argument("--duration", type=float)
    pp = rs.add_parser("path")
    pp.add_argument("name", choices=("paper", "static", "line", "circle", "figure8", "random"))
    pp.add_argument("--speed", type=float, default=0.3)
    pp.add_argument("--size", type=float, default=1.2)
    p.set_defaults(func=cmd_rover)
    p = sub.add_parser("log")
    ls = p.add_subparsers(dest="action", required=True)
    ls.add_parser("list")
    lp = ls.add_parser("plot")
    lp.add_argument("run", nargs="?", help="run folder (default: the newest)")
    le = ls.add_parser("export")
    le.add_argument("run", nargs="?")
    le.add_argument("--csv", action="store_true", required=True)
    p.set_defaults(func=lambda a: __import__("gcs.logs", fromlist=["x"]).cmd_log(a))
    p = sub.add_parser("demo", help="up, take off, hover, land on the moving rover, plots, down")
    p.add_argument("--speed", type=float, default=2.0)
    p.add_argument("--run-dir")
    p.add_argument("--port-offset", type=int, default=0)
    p.add_argument("--alt", type=float, default=1.5)
    p.set_defaults(func=lambda a: __import__("gcs.demo", fromlist=["x"]).cmd_demo(a))
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CliError as e:
        print(f"gcs: {e}", file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        close_zenoh()


if __name__ == "__main__":
    # run the module's canonical copy, so that errors raised from the submodules
    # (which import gcs.cli) are the same CliError class that main() catches
    from gcs.cli import main as _main
    sys.exit(_main())
