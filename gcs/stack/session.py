"""``gcs up`` and ``gcs down``: start the ground-station link, the vehicle, the rover and
the bridge as processes, wait until they are ready, keep what was started in a session
file and stop it again; and the MAVLink link to the vehicles of a running session
(through its link process, gcs/protocol/router.py), or to any vehicle with ``--connect URL``."""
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

from gcs.common import EXIT_BAD_INPUT, EXIT_OK, BadInput, CliError, NotRunning, Progress, say
from gcs.protocol.link import GcsLink, M, link_id_for_client
from gcs.protocol.ports import check_free, parse_hostport, port_plan
from gcs.stack import robotics

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SESSION = Path("runs") / ".gcs" / "session.json"
LINK_FRESH_S = 5.0        # a link whose status file is older than this is gone


def session_path(args) -> Path:
    """--session, else instance K's file (runs/.gcs/session.json, session-K.json)."""
    if getattr(args, "session", None):
        return Path(args.session)
    k = getattr(args, "instance", 0) or 0
    return DEFAULT_SESSION if k == 0 else DEFAULT_SESSION.with_name(f"session-{k}.json")


def flags(args) -> str:
    """The options that chose the system, as a hint repeats them: ' --session FILE',
    ' --instance K' or nothing (instance 0)."""
    if getattr(args, "session", None):
        return f" --session {args.session}"
    k = getattr(args, "instance", 0) or 0
    return f" --instance {k}" if k else ""


def gcs_hint(args, command: str) -> str:
    """'gcs COMMAND' with the options in use: "'gcs up --instance 7'"."""
    return f"'gcs {command}{flags(args)}'"


def load_session(path: Path, args=None) -> dict:
    if not path.exists():
        raise NotRunning(f"no running system (no {path}); start one with "
                       f"{gcs_hint(args, 'up')}")
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise CliError(f"{path}: not a session file ({e}); remove it") from None


def _start_time(pid: int) -> str | None:
    """The process's start time (clock ticks since boot, /proc/PID/stat field 22), so a
    pid the system gave to another process since is not taken for ours."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def _alive(pid: int, start: str | None = None) -> bool:
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return start is None or _start_time(pid) in (None, start)


def proc_alive(p: dict) -> bool:
    return _alive(p["pid"], p.get("start"))


def save_session(path: Path, session: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(session, indent=1))
    if session.get("signing_key"):          # the key is a secret: the owner's only
        os.chmod(path, 0o600)


def bring_up(args) -> tuple[Path, dict]:
    """Start a system (start_system) and write its session file: ``gcs up`` and
    gcs.api's Session.up. Returns the session file and the session."""
    sess_path = session_path(args)
    if sess_path.exists():
        s = load_session(sess_path, args)
        if any(proc_alive(p) for p in s["procs"]):
            raise CliError(f"a system is already running ({sess_path}); "
                           f"{gcs_hint(args, 'down')} first")
    if getattr(args, "realtime", False) and not math.isfinite(args.speed):
        raise BadInput("--speed max needs the lockstep (drop --realtime)")
    session = start_system(args)
    save_session(sess_path, session)
    return sess_path, session


def cmd_up(args) -> int:
    _, session = bring_up(args)
    pt = session["ports"]
    say(f"up: instance {session.get('instance', 0)}: vehicle sysid {session['drone_id']}, rover "
        f"sysid {session['rover_id']}, bridge on namespace {session['namespace']}; speed "
        f"{session['speed']} ({session.get('clock', 'lockstep')}); logs in {session['run_dir']}")
    say(f"  ground-station link: vehicles send to udp {pt['gcs']}; other ground stations "
        f"connect to udp 127.0.0.1:{pt['gcs_clients']} (udpout) or tcp 127.0.0.1:"
        f"{pt['gcs_tcp']}" + "".join(f"; out {o}" for o in session.get("outs", [])))
    if session.get("secure"):
        say(f"  secured: zenoh over TLS with mutual authentication and access control by "
            f"role, MAVLink signed (certificates in {session['secure']['dir']})")
    if held(session):
        say(f"seeded (--seed {session['seed']}): vehicle time is held at 0 until "
            "'gcs mission run' starts it, so the same seed and mission fly the same")
    for p in session["procs"]:
        say(f"  {p['name']:7s} pid {p['pid']:7d}  log {p['log']}")
    robotics.announce(session)                  # --foxglove: where to connect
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
    instance = getattr(args, "instance", 0) or 0
    try:
        ports = port_plan(instance, getattr(args, "port_offset", 0) or 0)
        outs = [f"udp:{h}:{p}" for h, p in (parse_hostport(o, "--out")
                                            for o in getattr(args, "out", None) or [])]
    except ValueError as e:
        raise BadInput(str(e)) from None
    check_free(ports, instance)
    check_configs(args)
    if args.signing_key:                        # before anything is made
        try:
            parse_key(args.signing_key)
        except ValueError as e:
            raise BadInput(f"--signing-key: {e}") from None
    run_dir = Path(args.run_dir or Path("runs") / time.strftime("%Y%m%d-%H%M%S")).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    sec = None
    if getattr(args, "secure", False):          # certificates, zenoh configs, signing key
        from gcs.stack.secure import prepare
        sec = prepare(run_dir, "sitl", args.signing_key)
        args.signing_key = sec.pop("signing_key")
    argvs = process_argvs(args, ports, run_dir, outs, sec)
    procs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1", MAVLINK_DIALECT="common")   # (ours all use it)
    prof = os.environ.get("EHGO_PROFILE_DIR")   # each process under cProfile (bench/)
    try:
        for name, argv in argvs.items():
            if prof and argv[1] == "-m":
                argv = [argv[0], "-m", "cProfile", "-o",
                        str(Path(prof).resolve() / f"{name}.prof"), *argv[1:]]
            log = run_dir / f"{name}.log"
            with open(log, "w") as f:          # the child has its own copy
                p = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT,
                                     env=env, start_new_session=True)
            procs.append({"name": name, "pid": p.pid, "start": _start_time(p.pid),
                          "log": str(log), "popen": p})
            _wait_ready(procs[-1], timeout=120)
        session = {"ports": ports, "speed": speed_text(args.speed), "run_dir": str(run_dir),
                   "instance": instance, "outs": outs,
                   "link_status": str(run_dir / "link.json"),
                   "clock": "realtime" if getattr(args, "realtime", False) else "lockstep",
                   "seed": getattr(args, "seed", None),
                   "namespace": "sitl", "drone_id": 1, "rover_id": 2,
                   "signing_key": args.signing_key or "", "secure": sec,
                   "procs": [{k: v for k, v in p.items() if k != "popen"} for p in procs]}
        _wait_link(session, timeout=15)
        return session
    except BaseException:
        _stop_started(procs)
        raise


def check_configs(args) -> None:
    """The processes' configs with the --set-drone/-rover/-bridge overrides, loaded here
    first: a bad key (with the nearest names) is bad input, before anything starts."""
    from sitl_vehicle.config import CONFIG_DIR, ConfigError, load_drone_sitl, load_rover_sitl
    sitl = CONFIG_DIR / "sitl"
    try:
        load_drone_sitl(getattr(args, "drone_config", None) or sitl / "drone.toml",
                        list(getattr(args, "set_drone", None) or []))
        load_rover_sitl(getattr(args, "rover_config", None) or sitl / "rover.toml",
                        list(getattr(args, "set_rover", None) or []))
        if getattr(args, "set_bridge", None):
            from sitl_vehicle.config import load_bridge_sitl
            load_bridge_sitl(sitl / "bridge.toml", list(args.set_bridge))
    except ConfigError as e:
        raise BadInput(str(e)) from None


def link_argv(ports: dict, run_dir: Path, outs, key: str | None,
              tlog_max_mb: float = 0.0) -> list[str]:
    """The link process's command line (gcs/protocol/router.py)."""
    argv = [sys.executable, "-m", "gcs.cli", "link", "--listen", f"127.0.0.1:{ports['gcs']}",
            "--clients", f"127.0.0.1:{ports['gcs_clients']}",
            "--tcp", f"127.0.0.1:{ports['gcs_tcp']}",
            "--vehicle", f"127.0.0.1:{ports['gcs_local']}",
            "--vehicle", f"127.0.0.1:{ports['rover_gcs_local']}",
            "--tlog", str(run_dir / "gcs.tlog"), "--status", str(run_dir / "link.json")]
    for o in outs:
        argv += ["--out", o]
    if tlog_max_mb:
        argv += ["--tlog-max-mb", f"{tlog_max_mb:g}"]
    if key:
        argv += ["--signing-key", key]
    return argv


def process_argvs(args, ports: dict, run_dir: Path, outs=(), sec=None) -> dict[str, list[str]]:
    """The command lines of the link, the vehicle, the rover and the bridge, in start
    order (the link first: it owns the port the vehicles send to); with ``sec``
    (gcs/stack/secure.py) every zenoh endpoint is tls/ and each process gets its role's config."""
    py = sys.executable
    z = "tls" if sec else "tcp"
    common = ["--speed", "max" if not math.isfinite(args.speed) else str(args.speed),
              "--log-dir", str(run_dir)]
    clock = ["--realtime"] if getattr(args, "realtime", False) else \
        ["--lockstep-timeout", str(getattr(args, "lockstep_timeout", 20.0))]
    wait = [] if getattr(args, "realtime", False) else ["--lockstep-wait", "60"]
    common += clock + wait
    if args.scenario:                           # the processes run in ROOT: an absolute path
        common += ["--scenario", str(Path(args.scenario).resolve())]
    for name in ("drone_config", "rover_config"):     # the same for the config files
        if getattr(args, name, None):
            setattr(args, name, str(Path(getattr(args, name)).resolve()))
    drone = [py, "-m", "sitl_vehicle.cli", "drone", *common,
             "--set", f"mavlink.gcs_port={ports['gcs']}",
             "--set", f"mavlink.gcs_local_port={ports['gcs_local']}",
             "--set", f"mavlink.api_port={ports['api']}",
             "--set", f"mavlink.api_local_port={ports['api_local']}",
             "--set", f"mavlink.bridge_port={ports['bridge']}",
             "--set", f'zenoh.listen=["{z}/127.0.0.1:{ports["z_drone"]}"]',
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
             "--set", f'zenoh.listen=["{z}/127.0.0.1:{ports["z_rover"]}"]',
             "--set", f"rover.start_mode={args.rover_mode}",
             "--seed", str(getattr(args, "seed", None) or 0)]
    if args.rover_config:
        rover += ["--config", args.rover_config]
    bridge = [py, "-m", "bridge.main", "--vehicle-port", str(ports["bridge"]),
              "--gcs-port", str(ports["gcs"]), "--connect", f"{z}/127.0.0.1:{ports['z_drone']}",
              "--connect", f"{z}/127.0.0.1:{ports['z_rover']}",
              "--listen", f"{z}/127.0.0.1:{ports['z_bridge']}", *clock]   # no wait: last
    if args.signing_key:
        try:
            parse_key(args.signing_key)
        except ValueError as e:
            raise BadInput(f"--signing-key: {e}") from None
        for argv in (drone, rover, bridge):     # the rover is commanded too
            argv += ["--set", f"security.signing_key={args.signing_key}"]
    for role, argv in ((("drone", drone), ("rover", rover), ("bridge", bridge)) if sec else ()):
        argv += ["--set", f"zenoh.config={json.dumps(sec['configs'][role])}"]
    mb = getattr(args, "tlog_max_mb", None) or 0.0
    for argv in (drone, rover) if mb else ():      # before --set-*: those win
        argv += ["--set", f"log.tlog_max_mb={mb:g}"]
    robotics.apply(args, drone, rover, bridge)     # --mocap-format (gcs/stack/robotics.py)
    for extra, argv in ((args.set_drone, drone), (args.set_rover, rover),
                        (args.set_bridge, bridge)):
        for kv in extra or []:
            argv += ["--set", kv]
    rec = robotics.recorder_argv(args, ports, run_dir, z, sec and sec["configs"].get("gcs"))
    return {"link": link_argv(ports, run_dir, outs, args.signing_key, mb), "vehicle": drone,
            "rover": rover, "bridge": bridge, **({"flightlog": rec} if rec else {})}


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
    """Until the process prints READY (one progress line meanwhile, updated in place)."""
    t0 = time.monotonic()
    prog = Progress()
    try:
        while time.monotonic() - t0 < timeout:
            text = Path(p["log"]).read_text(errors="replace")
            if "READY" in text:
                return
            if p["popen"].poll() is not None:
                raise CliError(f"{p['name']} exited ({p['popen'].returncode}):\n"
                               f"{text[-2000:]}")
            waited = time.monotonic() - t0
            if waited > 5:
                prog.update(f"  waiting for the {p['name']} ({waited:.0f} s; the first start "
                            "compiles the flight core)")
            time.sleep(0.1)
    finally:
        prog.done()
    raise CliError(f"{p['name']} not ready within {timeout:.0f} s; see {p['log']}")


def link_alive(session: dict) -> bool:
    """The session's link process is there: its status file is fresh and its pid lives."""
    path = session.get("link_status")
    if not path:
        return False
    try:
        st = json.loads(Path(path).read_text())
        age = time.time() - Path(path).stat().st_mtime
    except (OSError, ValueError):
        return False
    return age < LINK_FRESH_S and _alive(st.get("pid", -1))


def link_for(session: dict, quiet: bool = False):
    """A MAVLink link to the vehicles of a session: through its link process (a client
    of its own, beside any number of others); without one (an old session, a link that
    was stopped), on the ground-station port itself, as the only ground station. It
    signs when the session has a key."""
    if link_alive(session):
        url = f"udpout:127.0.0.1:{session['ports']['gcs_clients']}"
    else:
        if "gcs_clients" in session.get("ports", {}) and not quiet:
            say("  the session's link process is not running: using udp "
                f"{session['ports']['gcs']} directly (start it again with 'gcs link"
                f"{session.get('flags', '')}')")
        url = f"udpin:127.0.0.1:{session['ports']['gcs']}"
    g = GcsLink(url=url, speed=speed_factor(session))
    if session.get("signing_key"):
        setup_signing(g.m.mav, bytes.fromhex(session["signing_key"]),
                      link_id=link_id_for_client(), sign_outgoing=True)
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
    """Stop the session's processes. With nothing running the end is already there:
    exit 0, saying so (a session file whose processes are gone is removed)."""
    path = session_path(args)
    if not path.exists():
        say(f"down: nothing running (no {path})")
        return EXIT_OK
    s = load_session(path, args)
    if not any(proc_alive(p) for p in s["procs"]) and not link_alive(s):
        path.unlink()
        say(f"down: the system of {path} had already stopped; its session file is removed "
            f"(logs in {s['run_dir']})")
        return EXIT_OK
    stop_session(s)
    path.unlink()
    say(f"down: logs kept in {s['run_dir']}")
    return EXIT_OK


def stop_session(s: dict, grace_s: float = 10.0) -> None:
    """Stop a session's processes, the link last started first: SIGTERM, then SIGKILL
    after ``grace_s``; a pid is signalled only while its start time is the recorded one."""
    if link_alive(s):                       # a link run again by hand ('gcs link') too
        pid = json.loads(Path(s["link_status"]).read_text())["pid"]
        if pid not in [p["pid"] for p in s["procs"]]:
            s["procs"].insert(0, {"name": "link", "pid": pid, "start": _start_time(pid)})
    for p in reversed(s["procs"]):
        if proc_alive(p):
            os.kill(p["pid"], signal.SIGTERM)
    t0 = time.monotonic()
    for p in reversed(s["procs"]):
        while proc_alive(p) and time.monotonic() - t0 < grace_s:
            try:
                os.waitpid(p["pid"], os.WNOHANG)
            except ChildProcessError:
                pass
            time.sleep(0.05)
        if proc_alive(p):
            os.kill(p["pid"], signal.SIGKILL)
            say(f"  {p['name']} did not stop in {grace_s:g} s: killed")
        else:
            say(f"  {p['name']} stopped")


def with_link(args, fn, role: str = "drone") -> int:
    """Open the link of the running session (or with ``--connect URL`` of any MAVLink
    vehicle), wait for the heartbeat of ``args.sysid`` (default: the session's drone,
    or with ``role="rover"`` its rover) and return ``fn(session, link, sysid)``."""
    session, g = open_link(args)
    try:
        return fn(session, g, find_vehicle(args, session, g, role))
    finally:
        g.close()


def open_link(args) -> tuple[dict, GcsLink]:
    """The session and its link; with --connect, a session of what is heard there."""
    url = getattr(args, "connect", None)
    if not url:
        path = session_path(args)
        session = load_session(path, args)
        if session.get("procs") and not any(proc_alive(p) for p in session["procs"]):
            raise NotRunning(f"the system of {path} is gone (none of its processes runs); "
                           f"{gcs_hint(args, 'down')} clears it, {gcs_hint(args, 'up')} "
                           "starts a new one")
        session["flags"] = flags(args)          # for the hints; not saved
        return session, link_for(session)
    try:
        g = GcsLink(url=url)
    except ValueError as e:
        raise BadInput(f"--connect: {e}") from None
    g.foreign = True            # any vehicle: its parameters are what it lists
    return {"connect": url, "drone_id": None, "rover_id": None, "ports": {}, "speed": 1.0,
            "namespace": None}, g


def find_vehicle(args, session: dict, g: GcsLink, role: str) -> int:
    """The system id to command: --sysid, the session's, or with --connect the first
    autopilot heard (a ground rover for ``role="rover"``)."""
    who = "rover" if role == "rover" else "vehicle"
    where = session.get("connect") or f"udp {session['ports'].get('gcs')}"
    sysid = getattr(args, "sysid", None) or session.get(f"{role}_id")
    if sysid:
        if g.recv(["HEARTBEAT"], 10, sysid) is None:
            raise NotRunning(f"no {who} (sysid {sysid}) heard on {where} within 10 s")
        return sysid
    found = g.first_autopilots(10.0)
    if not found:
        raise NotRunning(f"no MAVLink vehicle heard on {where} within 10 s")
    rovers = [s for s, t in found.items() if t == M.MAV_TYPE_GROUND_ROVER]
    others = [s for s in found if s not in rovers]
    pick = (rovers if role == "rover" else others) or ([] if role == "rover" else rovers)
    if not pick:
        raise CliError(f"no {who} among the systems heard on {where}: {sorted(found)}")
    session["drone_id"] = (others or [None])[0]
    session["rover_id"] = (rovers or [None])[0]
    return pick[0]


def cmd_link(args) -> int:
    """``gcs link``: run a ground-station link in the foreground: the session's (when
    its own has stopped), or with --listen one of its own (for a PX4 SITL, say)."""
    from gcs.protocol.router import Router, run_router
    try:
        session = None if args.listen else load_session(session_path(args), args)
        if session is not None and link_alive(session):
            raise CliError(f"the session's link is running (pid "
                           f"{json.loads(Path(session['link_status']).read_text())['pid']})")
        ports = session["ports"] if session else port_plan(getattr(args, "instance", 0) or 0)
        listen = _addr(args.listen) if args.listen else ("127.0.0.1", ports["gcs"])
        clients = _addr(args.clients) if args.clients else ("127.0.0.1", ports["gcs_clients"])
        tcp = _addr(args.tcp) if args.tcp else ("127.0.0.1", ports["gcs_tcp"])
        outs = [parse_hostport(o, "--out") for o in (args.out or [])]
        if session is not None:
            outs += [parse_hostport(o, "--out") for o in session.get("outs", [])]
        vehicles = [_addr(v) for v in (args.vehicle or [])]
        if session is not None and not vehicles:
            vehicles = [("127.0.0.1", ports[k]) for k in ("gcs_local", "rover_gcs_local")]
        key = args.signing_key or (session or {}).get("signing_key") or None
        status = Path(args.status) if args.status else \
            (Path(session["link_status"]) if session else None)
        tlog = Path(args.tlog) if args.tlog else \
            (Path(session["run_dir"]) / "gcs.tlog" if session else None)
        r = Router(listen, clients, tcp, outs, vehicles, tlog, status,
                   bytes.fromhex(key) if key else None,
                   tlog_max_mb=getattr(args, "tlog_max_mb", None) or 0.0)
    except ValueError as e:
        say(f"gcs link: {e}")
        return EXIT_BAD_INPUT
    except OSError as e:
        raise CliError(str(e)) from None
    return run_router(r, say)


def _addr(text: str) -> tuple[str, int]:
    return parse_hostport(text, "address")
