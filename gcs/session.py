"""``gcs up`` and ``gcs down``: start the vehicle, the rover and the bridge as processes,
wait until they are ready, keep what was started in a session file and stop it again;
and the MAVLink link to the vehicles of a running session."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from sitl_vehicle.config import parse_key
from sitl_vehicle.mavlink.links import setup_signing

from .common import EXIT_OK, CliError, say
from .link import GcsLink, M

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SESSION = Path("runs") / ".gcs" / "session.json"
BASE_PORTS = {"gcs": 14550, "gcs_local": 18570, "api": 14540, "api_local": 14580,
              "bridge": 14560, "z_drone": 7450, "z_rover": 7451, "z_bridge": 7452,
              "rover_gcs_local": 18571, "rover_api_local": 14581}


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


def save_session(path: Path, session: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(session, indent=1))


def cmd_up(args) -> int:
    sess_path = Path(args.session)
    if sess_path.exists():
        s = json.loads(sess_path.read_text())
        if any(_alive(p["pid"]) for p in s["procs"]):
            raise CliError(f"a system is already running ({sess_path}); 'gcs down' first")
    if getattr(args, "realtime", False) and not math.isfinite(args.speed):
        raise CliError("--speed max needs the lockstep (drop --realtime)")
    session = start_system(args)
    save_session(sess_path, session)
    say(f"up: vehicle sysid {session['drone_id']}, rover sysid {session['rover_id']}, bridge "
        f"on namespace {session['namespace']}; ground station port udp {session['ports']['gcs']}"
        f"; speed {session['speed']} ({session.get('clock', 'lockstep')}); logs in "
        f"{session['run_dir']}")
    if held(session):
        say(f"seeded (--seed {session['seed']}): vehicle time is held at 0 until "
            "'gcs mission run' starts it, so the same seed and mission fly the same")
    for p in session["procs"]:
        say(f"  {p['name']:7s} pid {p['pid']:7d}  log {p['log']}")
    return EXIT_OK


def held(session: dict) -> bool:
    """A seeded lockstep session: vehicle time waits at 0 for `gcs mission run`."""
    return session.get("seed") is not None and session.get("clock") != "realtime"


def speed_text(speed) -> str:
    """x2, or max."""
    if isinstance(speed, str):
        return speed
    return "max" if not math.isfinite(speed) else f"x{speed:g}"


def speed_factor(session: dict) -> float:
    """The session's nominal speed (inf at max); vehicle time may run slower."""
    s = session.get("speed", 1.0)
    if isinstance(s, str):
        return math.inf if s == "max" else float(s.lstrip("x"))
    return float(s)


def start_system(args) -> dict:
    """Start the vehicle, the rover and the bridge (each waited for until READY), then
    wait for their link; returns the session. What was started is stopped again when
    anything fails."""
    ports = {k: v + args.port_offset for k, v in BASE_PORTS.items()}
    run_dir = Path(args.run_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S")).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    argvs = process_argvs(args, ports, run_dir)
    procs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    try:
        for name, argv in argvs.items():
            log = run_dir / f"{name}.log"
            f = open(log, "w")
            p = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env,
                                 start_new_session=True)
            procs.append({"name": name, "pid": p.pid, "log": str(log), "popen": p})
            _wait_ready(procs[-1], timeout=120)
        session = {"ports": ports, "speed": speed_text(args.speed), "run_dir": str(run_dir),
                   "clock": "realtime" if getattr(args, "realtime", False) else "lockstep",
                   "seed": getattr(args, "seed", None),
                   "namespace": "sitl", "drone_id": 1, "rover_id": 2,
                   "signing_key": args.signing_key or "",
                   "procs": [{k: v for k, v in p.items() if k != "popen"} for p in procs]}
        _wait_link(session, timeout=15)
        return session
    except BaseException:
        _stop_started(procs)
        raise


def process_argvs(args, ports: dict, run_dir: Path) -> dict[str, list[str]]:
    """The command lines of the vehicle, the rover and the bridge, in start order."""
    py = sys.executable
    common = ["--speed", "max" if not math.isfinite(args.speed) else str(args.speed),
              "--log-dir", str(run_dir)]
    clock = ["--realtime"] if getattr(args, "realtime", False) else \
        ["--lockstep-timeout", str(getattr(args, "lockstep_timeout", 20.0))]
    wait = [] if getattr(args, "realtime", False) else ["--lockstep-wait", "60"]
    common += clock + wait
    if args.scenario:                           # the processes run in ROOT: an absolute path
        common += ["--scenario", str(Path(args.scenario).resolve())]
    drone = [py, "-m", "sitl_vehicle.cli", "drone", *common,
             "--set", f"mavlink.gcs_port={ports['gcs']}",
             "--set", f"mavlink.gcs_local_port={ports['gcs_local']}",
             "--set", f"mavlink.api_port={ports['api']}",
             "--set", f"mavlink.api_local_port={ports['api_local']}",
             "--set", f"mavlink.bridge_port={ports['bridge']}",
             "--set", f'zenoh.listen=["tcp/127.0.0.1:{ports["z_drone"]}"]',
             "--seed", str(getattr(args, "seed", None) or 0)]
    if getattr(args, "seed", None) is not None and not getattr(args, "realtime", False):
        drone.append("--wait-gcs")          # a seeded session starts with its mission
    if args.drone_config:
        drone += ["--config", args.drone_config]
    rover = [py, "-m", "sitl_vehicle.cli", "rover", *common,
             "--set", f"mavlink.gcs_port={ports['gcs']}",
             "--set", f"mavlink.gcs_local_port={ports['rover_gcs_local']}",
             "--set", f"mavlink.api_port={ports['api']}",
             "--set", f"mavlink.api_local_port={ports['rover_api_local']}",
             "--set", f'zenoh.listen=["tcp/127.0.0.1:{ports["z_rover"]}"]',
             "--set", f"rover.start_mode={args.rover_mode}",
             "--seed", str(getattr(args, "seed", None) or 0)]
    if args.rover_config:
        rover += ["--config", args.rover_config]
    bridge = [py, "-m", "bridge.main", "--vehicle-port", str(ports["bridge"]),
              "--gcs-port", str(ports["gcs"]), "--connect", f"tcp/127.0.0.1:{ports['z_drone']}",
              "--connect", f"tcp/127.0.0.1:{ports['z_rover']}",
              "--listen", f"tcp/127.0.0.1:{ports['z_bridge']}", *clock]   # no wait: last
    if args.signing_key:
        try:
            parse_key(args.signing_key)
        except ValueError as e:
            raise CliError(f"--signing-key: {e}") from None
        for argv in (drone, rover, bridge):     # the rover is commanded too
            argv += ["--set", f"security.signing_key={args.signing_key}"]
    for extra, argv in ((args.set_drone, drone), (args.set_rover, rover),
                        (args.set_bridge, bridge)):
        for kv in extra or []:
            argv += ["--set", kv]
    return {"vehicle": drone, "rover": rover, "bridge": bridge}


def _stop_started(procs: list[dict]) -> None:
    for p in procs:
        if p["popen"].poll() is None:
            p["popen"].terminate()
    for p in procs:
        try:
            p["popen"].wait(timeout=10)
        except subprocess.TimeoutExpired:
            p["popen"].kill()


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
    g = GcsLink(session["ports"]["gcs"], speed=speed_factor(session))
    if session.get("signing_key"):
        setup_signing(g.m.mav, bytes.fromhex(session["signing_key"]), link_id=9,
                      sign_outgoing=True)
    return g


def _wait_link(session: dict, timeout: float) -> None:
    g = link_for(session)
    try:
        port = session["ports"]["gcs"]
        if g.recv(["HEARTBEAT"], timeout, session["drone_id"]) is None:
            raise CliError(f"no vehicle heard on udp {port} within {timeout:.0f} s")
        if g.recv(["HEARTBEAT"], timeout, session["rover_id"]) is None:
            raise CliError(f"no rover heard on udp {port} within {timeout:.0f} s")
        if held(session):
            return                  # vehicle time starts with the mission: nothing yet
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
    return EXIT_OK


def with_link(args, fn, role: str = "drone") -> int:
    """Open the link of the running session, wait for the heartbeat of ``args.sysid``
    (default: the session's drone, or with ``role="rover"`` its rover) and return
    ``fn(session, link, sysid)``."""
    session = load_session(Path(args.session))
    g = link_for(session)
    try:
        sysid = args.sysid or session[f"{role}_id"]
        if g.recv(["HEARTBEAT"], 10, sysid) is None:
            who = "rover" if role == "rover" else "vehicle"
            raise CliError(f"no {who} heard on udp {session['ports']['gcs']} within 10 s")
        return fn(session, g, sysid)
    finally:
        g.close()
