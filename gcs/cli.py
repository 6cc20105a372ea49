"""``gcs``: start, watch and command the SITL system.

    gcs up [--speed N] [--secure] start vehicle, rover and bridge; wait until ready
    gcs status [--json]           one snapshot        gcs watch [--json]  live view
    gcs arm | disarm | takeoff [--alt M] | hold | goto X Y Z | track [--offset M]
    gcs land [--on-rover] | abort | rtl
    gcs param list | get NAME | set NAME VALUE | save FILE | load FILE
    gcs mission run FILE.toml | mission upload FILE.toml
    gcs rover drive | rover path NAME [--speed V] [--size M]
    gcs log list | log plot RUN | log export RUN --csv
    gcs demo [--speed N] [--secure]  the whole story, unattended
    gcs secure init DIR --router tls/HOST:PORT   certificates and configs across machines
    gcs down                      stop what `gcs up` started

Exit codes: 0 done, 1 refused or failed (the vehicle's reason is printed), 2 bad input.
"""
from __future__ import annotations

import argparse
import functools
import sys

from .actions import FAILURE_TYPES, FAILURE_UNITS, cmd_simple
from .common import EXIT_FAILED, EXIT_INTERRUPTED, CliError
from .demo import cmd_demo
from .logs import cmd_log
from .mission import cmd_mission
from .params import cmd_param
from .rover import PATHS, ROVER_MODES, cmd_rover
from .session import cmd_down, cmd_link, cmd_up
from .status import cmd_status
from .supervisor import close_zenoh


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gcs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--session", default=None,
                    help="session file of 'gcs up' (default runs/.gcs/session.json, or "
                         "session-K.json for --instance K)")
    ap.add_argument("--instance", type=_instance, default=0, metavar="K",
                    help="the K-th system, 0-9: every port is its base + K (README, Ports)")
    ap.add_argument("--connect", metavar="URL", type=_url,
                    help="drive any MAVLink vehicle (udpin:HOST:PORT, udpout:HOST:PORT, "
                         "tcp:HOST:PORT, serial:DEV[:BAUD]) instead of the session's")
    sub = ap.add_subparsers(dest="command", required=True)
    _add_session(sub)
    _add_flight(sub)
    _add_failure(sub)
    _add_param(sub)
    _add_mission(sub)
    _add_rover(sub)
    _add_log(sub)
    _add_demo(sub)
    _add_secure(sub)
    return ap


def _instance(text: str) -> int:
    from .ports import check_instance
    try:
        return check_instance(int(text))
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e) if text.lstrip("-").isdigit()
                                         else f"{text!r}: an integer 0-9") from None


def _url(text: str) -> str:
    from .link import URL_SCHEMES
    if not text.startswith(URL_SCHEMES) or text.count(":") < 2 and \
            not text.startswith("serial:"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected udpin:HOST:PORT, "
                                         "udpout:HOST:PORT, tcp:HOST:PORT or "
                                         "serial:DEVICE[:BAUD]")
    return text


def _speed(text: str) -> float:
    from sitl_vehicle.sync import parse_speed
    try:
        return parse_speed(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a factor in [0.05, 50] or 'max'") from None


def _clock_args(p, speed: float) -> None:
    p.add_argument("--speed", type=_speed, default=speed,
                   help=f"vehicle time over wall time (default {speed:g}); 'max': as fast as "
                        "the machine allows (lockstep only)")
    p.add_argument("--realtime", action="store_true",
                   help="wall-clock mode, no lockstep: for a real motion-capture feed")
    p.add_argument("--seed", type=int, default=None,
                   help="seeds every random source of the world (noise, loss, jitter, paths) "
                        "and holds vehicle time at 0 until `gcs mission run` joins the "
                        "lockstep: the same seed and mission give the same flight")
    p.add_argument("--lockstep-timeout", type=float, default=20.0, metavar="S",
                   help="a paused process is waited for this long (wall s) before it is "
                        "declared lost (default 20)")


def _with_sysid(p):
    p.add_argument("--sysid", type=int, help="vehicle system id (default: the drone)")
    return p


def _add_session(sub) -> None:
    """up, down, status, watch."""
    up = sub.add_parser("up", help="start vehicle, rover and bridge")
    _clock_args(up, 1.0)
    up.add_argument("--run-dir")
    up.add_argument("--port-offset", type=int, default=0,
                    help="move the whole port plan by this much (test harnesses; to run a "
                         "second system beside the first use --instance K)")
    up.add_argument("--out", action="append", metavar="udp:HOST:PORT",
                    help="the link process also forwards the whole MAVLink stream both ways "
                         "to this address (QGroundControl, MAVProxy, a MAVSDK script), like "
                         "MAVProxy's --out; repeatable")
    up.add_argument("--rover-mode", default="AUTO", choices=sorted(ROVER_MODES))
    up.add_argument("--drone-config")
    up.add_argument("--rover-config")
    up.add_argument("--set-drone", action="append", metavar="KEY=VALUE")
    up.add_argument("--set-rover", action="append", metavar="KEY=VALUE")
    up.add_argument("--set-bridge", action="append", metavar="KEY=VALUE")
    up.add_argument("--signing-key", help="MAVLink 2 signing key, 64 hex digits: the "
                                          "vehicle then takes only signed messages; gcs "
                                          "and the bridge sign with it (kept in the session)")
    up.add_argument("--secure", action="store_true",
                    help="a session CA and a certificate per process role, zenoh over TLS "
                         "with mutual authentication and access control by role, and "
                         "MAVLink signing with a generated key (unless --signing-key)")
    up.add_argument("--scenario", metavar="FILE",
                    help="scenario TOML (e.g. configs/scenarios/experiment_like.toml), passed "
                         "as an absolute path to the vehicle and the rover")
    up.set_defaults(func=cmd_up)
    sub.add_parser("down", help="stop what 'gcs up' started").set_defaults(func=cmd_down)
    lk = sub.add_parser(
        "link", help="run a ground-station link process in the foreground",
        description="The ground-station link (gcs up starts one per system): it owns the "
                    "port the vehicles send to, sends the ground station's heartbeat, and "
                    "serves any number of clients (udpout to --clients, TCP to --tcp) and "
                    "--out addresses. Without --listen: the session's link, when it stopped. "
                    "With --listen 127.0.0.1:14550: a link of its own, e.g. for a PX4 SITL.")
    lk.add_argument("--listen", metavar="HOST:PORT", help="where the vehicles send")
    lk.add_argument("--clients", metavar="HOST:PORT", help="UDP client port (default 14570+K)")
    lk.add_argument("--tcp", metavar="HOST:PORT", help="TCP client port (default 5760+K)")
    lk.add_argument("--out", action="append", metavar="udp:HOST:PORT")
    lk.add_argument("--vehicle", action="append", metavar="HOST:PORT",
                    help="a vehicle's address, sent the heartbeat before it is heard")
    lk.add_argument("--tlog", help="write every frame once into this .tlog")
    lk.add_argument("--status", help="status file (JSON), rewritten every second")
    lk.add_argument("--signing-key", help="sign the link's heartbeat with this key (hex)")
    lk.set_defaults(func=cmd_link)
    for name in ("status", "watch"):
        p = _with_sysid(sub.add_parser(name, help=f"{name} the system"))
        p.add_argument("--json", action="store_true")
        p.add_argument("--duration", type=float, help="watch: stop after this many seconds")
        p.set_defaults(func=functools.partial(cmd_status, watch=name == "watch"))


def _add_flight(sub) -> None:
    """arm, disarm, hold, rtl, abort, takeoff, goto, track, land."""
    for name in ("arm", "disarm", "hold", "rtl", "abort"):
        _with_sysid(sub.add_parser(name)).set_defaults(func=cmd_simple)
    p = _with_sysid(sub.add_parser("takeoff"))
    p.add_argument("--alt", type=float, default=1.5)
    p.add_argument("--no-wait", action="store_true")
    p.set_defaults(func=cmd_simple)
    p = _with_sysid(sub.add_parser("goto", help="go to a local NED position (z down)"))
    for k in ("x", "y", "z"):
        p.add_argument(k, type=float)
    p.add_argument("--no-wait", action="store_true")
    p.set_defaults(func=cmd_simple)
    p = _with_sysid(sub.add_parser("track", help="track the rover from above"))
    p.add_argument("--offset", type=float, default=1.0)
    p.set_defaults(func=cmd_simple)
    p = _with_sysid(sub.add_parser("land"))
    p.add_argument("--on-rover", action="store_true")
    p.add_argument("--direct", action="store_true",
                   help="with --on-rover: the vehicle's own PRECLAND, without the supervisor")
    p.add_argument("--no-wait", action="store_true")
    p.set_defaults(func=cmd_simple)


def _add_failure(sub) -> None:
    p = _with_sysid(sub.add_parser(
        "failure", help="inject a failure (MAV_CMD_INJECT_FAILURE; SYS_FAILURE_EN must be 1)",
        description="Inject a failure into the simulated world, as PX4's 'failure' command: "
                    "'gcs failure mocap off --duration 0.2' drops the drone's motion capture "
                    "for 0.2 s, 'gcs failure motor wrong -i 1 --value 0.8' leaves rotor 1 "
                    "at 80 %% thrust, 'gcs failure mocap ok' clears. README, Failure injection."))
    p.add_argument("unit", choices=tuple(FAILURE_UNITS))
    p.add_argument("type", choices=tuple(FAILURE_TYPES))
    p.add_argument("-i", "--instance", type=int, default=0, help="motor 1..6 (0: all)")
    p.add_argument("--duration", type=float, help="seconds of a dropout or freeze "
                                                  "(default: until 'ok')")
    p.add_argument("--value", type=float, action="append",
                   help="param5..7: latency ms, jitter ms; loss fraction; thrust factor; "
                        "glitch offset x y z (m)")
    p.add_argument("--rover", action="store_true", help="the rover's motion capture")
    p.set_defaults(func=cmd_simple)


def _add_param(sub) -> None:
    p = _with_sysid(sub.add_parser("param"))
    ps = p.add_subparsers(dest="action", required=True)
    ps.add_parser("list")
    ps.add_parser("get").add_argument("name")
    s = ps.add_parser("set")
    s.add_argument("name")
    s.add_argument("value")
    ps.add_parser("save").add_argument("file")
    ps.add_parser("load").add_argument("file")
    p.set_defaults(func=cmd_param)


def _add_mission(sub) -> None:
    p = _with_sysid(sub.add_parser("mission"))
    ms = p.add_subparsers(dest="action", required=True)
    r = ms.add_parser("run")
    r.add_argument("file")
    r.add_argument("--json", action="store_true",
                   help="last line: one JSON object (passed, checks, touchdown_error_m from "
                        "the truth, vehicle_time_s, wall_time_s)")
    ms.add_parser("upload").add_argument("file")
    p.set_defaults(func=cmd_mission)


def _add_rover(sub) -> None:
    p = _with_sysid(sub.add_parser("rover"))
    rs = p.add_subparsers(dest="action", required=True)
    d = rs.add_parser("drive", help="keyboard teleop: w/s north/south, a/d west/east, "
                                    "space stop, q quit")
    d.add_argument("--duration", type=float)
    pp = rs.add_parser("path")
    pp.add_argument("name", choices=tuple(PATHS))
    pp.add_argument("--speed", type=float, default=0.3)
    pp.add_argument("--size", type=float, default=1.2)
    p.set_defaults(func=cmd_rover)


def _add_log(sub) -> None:
    p = sub.add_parser("log")
    ls = p.add_subparsers(dest="action", required=True)
    ls.add_parser("list")
    lp = ls.add_parser("plot")
    lp.add_argument("run", nargs="?", help="run folder (default: the newest)")
    le = ls.add_parser("export")
    le.add_argument("run", nargs="?")
    le.add_argument("--csv", action="store_true", required=True)
    p.set_defaults(func=cmd_log)


def _add_secure(sub) -> None:
    from .secure import cmd_secure
    p = sub.add_parser("secure", help="the certificates and zenoh configs of a secured "
                                      "deployment across machines (a router between)")
    ss = p.add_subparsers(dest="secure_cmd", required=True)
    i = ss.add_parser("init", help="a CA, a certificate per role, router.json5 and "
                                   "client-<role>.json5 in DIR")
    i.add_argument("dir")
    i.add_argument("--router", required=True, metavar="tls/HOST:PORT")
    i.add_argument("--namespace", default="sitl")
    p.set_defaults(func=cmd_secure)


def _add_demo(sub) -> None:
    p = sub.add_parser("demo", help="up, take off, hover, land on the moving rover, plots, down")
    _clock_args(p, 2.0)
    p.add_argument("--run-dir")
    p.add_argument("--port-offset", type=int, default=0)
    p.add_argument("--out", action="append", metavar="udp:HOST:PORT",
                   help="forward the MAVLink stream to this ground station too")
    p.add_argument("--alt", type=float, default=1.5)
    p.add_argument("--secure", action="store_true",
                   help="as 'gcs up --secure': TLS with mutual authentication, access "
                        "control by role, MAVLink signing")
    p.set_defaults(func=cmd_demo)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CliError as e:
        print(f"gcs: {e}", file=sys.stderr, flush=True)
        return EXIT_FAILED
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        close_zenoh()


if __name__ == "__main__":
    sys.exit(main())
