"""``gcs``: start, watch and command the SITL system.

    gcs up [--speed N] [--secure] start vehicle, rover and bridge; wait until ready
    gcs status [--json]           one snapshot        gcs watch [--json]  live view
    gcs arm | disarm | takeoff [--alt M] | hold | goto X Y Z | track [--offset M]
    gcs land [--on-rover] | abort | rtl
    gcs mode NAME                 POSCTL, AUTO.LOITER (HOLD), AUTO.LAND (LAND), ...
    gcs rate MSG HZ               a message's rate (0 stops it, 'default' resets it)
    gcs failure UNIT TYPE         inject a failure (SYS_FAILURE_EN = 1)
    gcs param list | get NAME | set NAME VALUE | save FILE | load FILE
    gcs mission run FILE.toml | upload FILE.plan|FILE.toml [--start] | start | pause
    gcs mission clear | download [FILE.plan]    gcs fence upload FILE | download [FILE] | clear
    gcs rover drive | rover path NAME [--speed V] [--size M]
    gcs log list | log plot RUN | log export RUN --csv
    gcs demo [--speed N] [--secure]  the whole story, unattended
    gcs secure init DIR --router tls/HOST:PORT   certificates and configs across machines
    gcs down                      stop what `gcs up` started

Global options (before or after the subcommand): --session FILE, --sysid N,
--instance K, --connect URL. `gcs CMD --help` says more, with an example.

Exit codes: 0 done (`gcs down` with nothing running too: nothing is left running);
1 refused or failed: by the vehicle (its reason is printed: a parameter out of its range,
a takeoff above its geofence) or the system's state (no system running); 2 bad input,
judged by gcs alone before anything is sent: the command line, a file (missing or
malformed: mission, plan, fence, parameters), a value out of a fixed bound (takeoff
above 100 m); 130 Ctrl-C, 143 SIGTERM (what the command started is stopped first);
141 stdout closed (`gcs watch | head`). With --json stdout
ends in one JSON object, errors too ({"error": ..., "exit_code": ...}).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import textwrap
import threading

from gcs.commands.choices import FAILURE_TYPES, FAILURE_UNITS, PATHS, ROVER_MODES
from gcs.common import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_PIPE,
                        EXIT_TERMINATED, BadInput, CliError, JsonOut)
from gcs.stack.robotics import add_up_args


def _lazy(where: str, **fixed):
    """The command ``module:function``, imported when it runs: a command pays only for
    the modules it uses (``gcs status`` needs no compiler, ``gcs link`` no MAVSDK), so a
    short command starts in a fraction of the time every command took before."""
    module, name = where.split(":")

    def run(args):
        import importlib
        return getattr(importlib.import_module(module), name)(args, **fixed)
    run.__qualname__ = run.__name__ = name
    return run


cmd_simple = _lazy("gcs.commands.actions:cmd_simple")
cmd_demo = _lazy("gcs.commands.demo:cmd_demo")
cmd_fence = _lazy("gcs.commands.fence:cmd_fence")
cmd_log = _lazy("gcs.commands.logs:cmd_log")
cmd_mission = _lazy("gcs.commands.mission:cmd_mission")
cmd_mode = _lazy("gcs.commands.mode_rate:cmd_mode")
cmd_rate = _lazy("gcs.commands.mode_rate:cmd_rate")
cmd_param = _lazy("gcs.commands.params:cmd_param")
cmd_rover = _lazy("gcs.commands.rover:cmd_rover")
cmd_up = _lazy("gcs.stack.session:cmd_up")
cmd_down = _lazy("gcs.stack.session:cmd_down")
cmd_link = _lazy("gcs.stack.session:cmd_link")
cmd_secure = _lazy("gcs.stack.secure:cmd_secure")


def close_zenoh() -> None:
    """The zenoh sessions a command opened, closed (none opened: nothing imported)."""
    mod = sys.modules.get("gcs.stack.supervisor")
    if mod is not None:
        mod.close_zenoh()


FORMATTER = argparse.RawDescriptionHelpFormatter


class Parser(argparse.ArgumentParser):
    """argparse's parser (subcommands get the same class), remembering its error for
    the JSON line of --json."""
    last_error: str | None = None

    def error(self, message):
        Parser.last_error = f"{self.prog}: error: {message}"
        super().error(message)


# ---------------------------------------------------------------------- value types
def _number(kind, low=None, positive=False, what="a number"):
    """An argparse type: ``kind`` (float, int) at least ``low`` (or > 0); else exit 2."""
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if v != v or (positive and v <= 0) or (low is not None and v < low):
            bound = "> 0" if positive else f">= {low}"
            raise argparse.ArgumentTypeError(f"{text!r} must be {bound}")
        return v
    parse.__name__ = what               # argparse names the type in its message
    return parse


def _number_text(text: str) -> str:
    """A parameter value: any number (kept as typed; the vehicle says which kind)."""
    _number(float)(text)
    return text


POSITIVE = _number(float, positive=True, what="a positive number")
NONNEG_INT = _number(int, low=0, what="an integer")
NUMBER = _number(float)


def _speed(text: str) -> float:
    from sitl_vehicle.sync import parse_speed
    try:
        return parse_speed(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a factor in [0.05, 50] or 'max'") from None


def _instance(text: str) -> int:
    from gcs.protocol.ports import check_instance
    try:
        return check_instance(int(text))
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e) if text.lstrip("-").isdigit()
                                         else f"{text!r}: an integer 0-9") from None


def _url(text: str) -> str:
    from gcs.protocol.link import URL_SCHEMES
    if not text.startswith(URL_SCHEMES) or text.count(":") < 2 and \
            not text.startswith("serial:"):
        raise argparse.ArgumentTypeError(f"{text!r}: expected udpin:HOST:PORT, "
                                         "udpout:HOST:PORT, tcp:HOST:PORT or "
                                         "serial:DEVICE[:BAUD]")
    return text


# ---------------------------------------------------------------------- global options
def global_options(suppress: bool) -> argparse.ArgumentParser:
    """--session, --sysid, --instance, --connect. The top-level parser holds the
    defaults; each subcommand's copy defaults to SUPPRESS so an option given after the
    subcommand wins and one not given there leaves the top-level value alone."""
    def d(v):
        return argparse.SUPPRESS if suppress else v
    p = Parser(add_help=False)
    g = p.add_argument_group("global options (before or after the subcommand)")
    g.add_argument("--session", default=d(None), metavar="FILE",
                   help="session file of 'gcs up' (default runs/.gcs/session.json, "
                        "session-K.json for --instance K)")
    g.add_argument("--sysid", type=NONNEG_INT, default=d(None), metavar="N",
                   help="MAVLink system id of the vehicle to talk to (default: the "
                        "session's drone, 1; the rover is 2)")
    g.add_argument("--instance", type=_instance, default=d(0), metavar="K",
                   help="the K-th system, 0-9 (ports base + K, see README Ports); default 0")
    g.add_argument("--connect", type=_url, default=d(None), metavar="URL",
                   help="drive any MAVLink vehicle (udpin:HOST:PORT, udpout:HOST:PORT, "
                        "tcp:HOST:PORT, serial:DEV[:BAUD]) instead of the session's")
    return p


SUB_GLOBALS = global_options(suppress=True)


def command(sub, name: str, help: str, example: str, description: str | None = None):
    """A subcommand parser with the global options, its help and an example."""
    text = textwrap.fill(description or help[:1].upper() + help[1:] + ".", 79)
    return sub.add_parser(name, help=help, description=text,
                          epilog="example:\n  " + example, formatter_class=FORMATTER,
                          parents=[SUB_GLOBALS])


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="gcs", description=__doc__, formatter_class=FORMATTER,
                parents=[global_options(suppress=False)])
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                         help="what to do (gcs COMMAND --help)")
    for add in (_add_session, _add_status, _add_flight, _add_mode_rate, _add_failure,
                _add_param, _add_mission, _add_rover, _add_log, _add_demo, _add_secure):
        add(sub)
    return ap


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
    p.add_argument("--lockstep-timeout", type=POSITIVE, default=20.0, metavar="S",
                   help="a paused process is waited for this long (wall s) before it is "
                        "declared lost (default 20)")


def _add_session(sub) -> None:
    """up, down."""
    up = command(sub, "up", "start vehicle, rover and bridge; wait until they are ready",
                 "gcs up --speed 2 --rover-mode HOLD")
    _clock_args(up, 1.0)
    up.add_argument("--run-dir", metavar="DIR",
                    help="folder for the logs, tlogs and truth (default runs/<date-time>)")
    up.add_argument("--port-offset", type=int, default=0, metavar="N",
                    help="move the whole port plan by N (test harnesses; to run a second "
                         "system beside the first use --instance K)")
    _outs(up)
    up.add_argument("--rover-mode", default="AUTO", choices=sorted(ROVER_MODES),
                    help="the rover's mode at start (default AUTO: its path)")
    up.add_argument("--drone-config", metavar="FILE",
                    help="vehicle config TOML (default configs/sitl/drone.toml)")
    up.add_argument("--rover-config", metavar="FILE",
                    help="rover config TOML (default configs/sitl/rover.toml)")
    for who in ("drone", "rover", "bridge"):
        up.add_argument(f"--set-{who}", action="append", metavar="KEY=VALUE",
                        help=f"override a key of the {who}'s config (repeatable), e.g. "
                             "log.tlog_max_mb=50")
    up.add_argument("--signing-key", metavar="HEX",
                    help="MAVLink 2 signing key, 64 hex digits: the vehicle then takes only "
                         "signed messages; gcs and the bridge sign with it (kept in the "
                         "session)")
    _secure_flag(up)
    _tlog_limit(up)
    up.add_argument("--scenario", metavar="FILE",
                    help="scenario TOML (e.g. configs/scenarios/experiment_like.toml), passed "
                         "as an absolute path to the vehicle and the rover")
    add_up_args(up)                 # --mocap-format, --foxglove (gcs/stack/robotics.py)
    up.set_defaults(func=cmd_up)
    command(sub, "down", "stop what 'gcs up' started (SIGTERM, SIGKILL after 10 s)",
            "gcs down").set_defaults(func=cmd_down)
    _add_link(sub)


def _secure_flag(p) -> None:
    p.add_argument("--secure", action="store_true",
                   help="a session CA and a certificate per process role, zenoh over TLS "
                        "with mutual authentication and access control by role, and "
                        "MAVLink signing with a generated key (unless --signing-key)")


def _add_secure(sub) -> None:
    p = command(sub, "secure", "the certificates and zenoh configs of a secured deployment "
                "across machines (a zenoh router between)",
                "gcs secure init deploy/ --router tls/192.168.1.10:7447")
    ss = p.add_subparsers(dest="secure_cmd", required=True, metavar="ACTION",
                          help="what to do (gcs secure ACTION --help)")
    i = command(ss, "init", "write a CA, a certificate per role, router.json5 and "
                "client-<role>.json5 into DIR", "gcs secure init deploy/ --router "
                "tls/192.168.1.10:7447")
    i.add_argument("dir", help="folder to write (created)")
    i.add_argument("--router", required=True, metavar="tls/HOST:PORT",
                   help="the zenoh router's TLS endpoint every process connects to")
    i.add_argument("--namespace", default="sitl", help="key namespace (default sitl)")
    p.set_defaults(func=cmd_secure)


def _tlog_limit(p) -> None:
    p.add_argument("--tlog-max-mb", type=float, default=0.0, metavar="MB",
                   help="rotate each tlog at MB megabytes (NAME.tlog.1, .2, .3 kept; the "
                        "vehicles' log.tlog_max_mb); default 0: no limit")


def _outs(p) -> None:
    p.add_argument("--out", action="append", metavar="udp:HOST:PORT",
                   help="the link process also forwards the whole MAVLink stream both ways "
                        "to this address (QGroundControl, MAVProxy, a MAVSDK script), like "
                        "MAVProxy's --out; repeatable")


def _add_link(sub) -> None:
    lk = command(
        sub, "link", "run a ground-station link process in the foreground",
        "gcs link --listen 127.0.0.1:14550 --out udp:127.0.0.1:14551",
        description="The ground-station link (gcs up starts one per system): it owns the "
                    "port the vehicles send to, sends the ground station's heartbeat, and "
                    "serves any number of clients (udpout to --clients, TCP to --tcp) and "
                    "--out addresses. Without --listen: the session's link, when it has "
                    "stopped. With --listen: a link of its own, e.g. for a PX4 SITL.")
    lk.add_argument("--listen", metavar="HOST:PORT", help="where the vehicles send")
    lk.add_argument("--clients", metavar="HOST:PORT", help="UDP client port (default 14570+K)")
    lk.add_argument("--tcp", metavar="HOST:PORT", help="TCP client port (default 5760+K)")
    _outs(lk)
    lk.add_argument("--vehicle", action="append", metavar="HOST:PORT",
                    help="a vehicle's address, sent the heartbeat before it is heard")
    lk.add_argument("--tlog", metavar="FILE", help="write every frame once into this .tlog")
    _tlog_limit(lk)
    lk.add_argument("--status", metavar="FILE",
                    help="status file (JSON), rewritten every second")
    lk.add_argument("--signing-key", metavar="HEX",
                    help="sign the link's heartbeat with this key")
    lk.set_defaults(func=cmd_link)


def _add_status(sub) -> None:
    """status, watch."""
    p = command(sub, "status", "print one snapshot of the vehicle, the rover, the EHGO, "
                "the motion capture and the supervisor", "gcs status --json | jq .mode")
    p.add_argument("--json", action="store_true", help="one JSON object instead of text")
    p.set_defaults(func=_lazy("gcs.commands.status:cmd_status", watch=False), duration=None)
    p = command(sub, "watch", "live view, about 10 updates a second; a field whose message "
                "is older than 2 s is marked stale with its age",
                "gcs watch --duration 30 > watch.txt",
                description="Live view of the system, about 10 updates a second: on a "
                            "terminal redrawn in place; into a pipe or a file one plain line "
                            "per update; with --json one JSON object a line. A field whose "
                            "message has not come for more than 2 s is shown stale, with its "
                            "age (JSON: stale_s). Ctrl-C ends it.")
    p.add_argument("--json", action="store_true", help="one JSON object a line")
    p.add_argument("--duration", type=POSITIVE, metavar="S",
                   help="stop after S seconds (wall time; default: until Ctrl-C)")
    p.set_defaults(func=_lazy("gcs.commands.status:cmd_status", watch=True))


def _no_wait(p) -> None:
    p.add_argument("--no-wait", action="store_true",
                   help="return once the vehicle accepted, without waiting for the result")


def _add_flight(sub) -> None:
    """arm, disarm, hold, rtl, abort, takeoff, goto, track, land."""
    for name, text in (("arm", "arm the motors (the vehicle's pre-arm checks apply)"),
                       ("disarm", "disarm the motors"),
                       ("hold", "hold where it is (AUTO.LOITER)"),
                       ("rtl", "return to launch and land (AUTO.RTL)"),
                       ("abort", "abort the landing on the rover: climb and hold")):
        command(sub, name, text, f"gcs {name}").set_defaults(func=cmd_simple)
    p = command(sub, "takeoff", "arm if needed, take off and wait for the hover",
                "gcs takeoff --alt 2",
                description="Arm if needed, take off --alt metres above where the vehicle "
                            "stands, wait until it hovers there. A height above the "
                            "geofence is refused before arming; a takeoff the vehicle "
                            "refuses after gcs armed it is disarmed again.")
    p.add_argument("--alt", type=POSITIVE, default=1.5, metavar="M",
                   help="height above the ground (or the platform) in m (default 1.5)")
    _no_wait(p)
    p.set_defaults(func=cmd_simple)
    p = command(sub, "goto", "fly to a local NED position in m (z down: -1.5 is 1.5 m up)",
                "gcs goto 1.0 0.5 -1.5")
    for k, axis in (("x", "north"), ("y", "east"), ("z", "down (negative is up)")):
        p.add_argument(k, type=NUMBER, help=f"{axis}, m from the origin")
    _no_wait(p)
    p.set_defaults(func=cmd_simple)
    p = command(sub, "track", "track the rover from above (DO_FOLLOW, AUTO.FOLLOW_TARGET)",
                "gcs track --offset 1.0")
    p.add_argument("--offset", type=POSITIVE, default=1.0, metavar="M",
                   help="height above the rover's platform in m (default 1.0)")
    p.set_defaults(func=cmd_simple)
    p = command(sub, "land", "land in place and wait for the touchdown; --on-rover on the "
                "moving rover", "gcs land --on-rover")
    p.add_argument("--on-rover", action="store_true",
                   help="land on the rover through the bridge's landing supervisor")
    p.add_argument("--direct", action="store_true",
                   help="with --on-rover: the vehicle's own PRECLAND, without the supervisor")
    _no_wait(p)
    p.set_defaults(func=cmd_simple)


def _add_mode_rate(sub) -> None:
    p = command(sub, "mode", "switch the flight mode by its PX4 name (any case)",
                "gcs mode hold      (gcs mode AUTO.LAND; gcs --sysid 2 mode MANUAL)",
                description="Switch the flight mode (MAV_CMD_DO_SET_MODE) by its PX4 name, "
                            "as MAVProxy and QGroundControl spell it: MANUAL, ALTCTL, "
                            "POSCTL, OFFBOARD, AUTO.TAKEOFF, AUTO.LOITER (HOLD, LOITER), "
                            "AUTO.MISSION (MISSION), AUTO.RTL (RTL), AUTO.LAND (LAND), "
                            "AUTO.FOLLOW_TARGET (FOLLOW), AUTO.PRECLAND (PRECLAND); any "
                            "case. The rover (--sysid 2): MANUAL, AUTO, HOLD. An unknown "
                            "name exits 2 with the list.")
    p.add_argument("name", metavar="NAME", help="the mode, e.g. POSCTL, HOLD, auto.land")
    p.set_defaults(func=cmd_mode)
    p = command(sub, "rate", "set how often the vehicle sends a message",
                "gcs rate ATTITUDE 5      (gcs rate ATTITUDE 0 stops it)",
                description="Set how often the vehicle sends a message "
                            "(MAV_CMD_SET_MESSAGE_INTERVAL), then measure the new rate over "
                            "2 s of vehicle time. MSG is a MAVLink message name (any case) "
                            "or id; the EHGO stream is DEBUG_VECT.")
    p.add_argument("message", metavar="MSG", help="message name or id, e.g. ATTITUDE, 32")
    p.add_argument("hz", metavar="HZ",
                   help="rate in Hz of vehicle time; 0 stops the message, 'default' resets "
                        "it to the configured rate")
    p.set_defaults(func=cmd_rate)


def _add_failure(sub) -> None:
    p = command(sub, "failure", "inject a failure (MAV_CMD_INJECT_FAILURE; SYS_FAILURE_EN "
                "must be 1)", "gcs failure mocap off --duration 0.2",
                description="Inject a failure into the simulated world, as PX4's 'failure' "
                            "command: 'gcs failure mocap off --duration 0.2' drops the "
                            "drone's motion capture for 0.2 s, 'gcs failure motor wrong -i 1 "
                            "--value 0.8' leaves rotor 1 at 80 % thrust, 'gcs failure mocap "
                            "ok' clears. README, Failure injection.")
    p.add_argument("unit", choices=tuple(FAILURE_UNITS), help="what fails")
    p.add_argument("type", choices=tuple(FAILURE_TYPES), help="how it fails ('ok' clears)")
    p.add_argument("-i", "--motor", type=NONNEG_INT, default=0, metavar="N",
                   help="motor 1..6 (default 0: all)")
    p.add_argument("--duration", type=POSITIVE, metavar="S",
                   help="seconds of a dropout or freeze (default: until 'ok')")
    p.add_argument("--value", type=NUMBER, action="append",
                   help="param5..7 (repeat): latency ms, jitter ms; loss fraction; thrust "
                        "factor; glitch offset x y z (m)")
    p.add_argument("--rover", action="store_true", help="the rover's motion capture")
    p.set_defaults(func=cmd_simple)


def _add_param(sub) -> None:
    p = command(sub, "param", "list, get, set, save and load the vehicle's parameters",
                "gcs param set LND_DWELL 0.2")
    ps = p.add_subparsers(dest="action", required=True, metavar="ACTION",
                        help="what to do (gcs param ACTION --help)")
    command(ps, "list", "print every parameter and its value", "gcs param list")
    command(ps, "get", "print one parameter", "gcs param get MIS_TAKEOFF_ALT").add_argument(
        "name", help="parameter name, e.g. LND_RADIUS")
    s = command(ps, "set", "set one parameter; the vehicle checks its range",
                "gcs param set LND_DWELL 0.2")
    s.add_argument("name", help="parameter name")
    s.add_argument("value", type=_number_text, help="new value (a number; integer "
                                                    "parameters take whole numbers)")
    command(ps, "save", "write every parameter to a file", "gcs param save params.txt"
            ).add_argument("file", help="file to write")
    command(ps, "load", "set every parameter of a file", "gcs param load params.txt"
            ).add_argument("file", help="file written by 'gcs param save'")
    p.set_defaults(func=cmd_param)


def _add_mission(sub) -> None:
    p = command(sub, "mission", "run a scripted mission, or upload a MAVLink mission",
                "gcs mission run configs/missions/land_on_rover.toml")
    ms = p.add_subparsers(dest="action", required=True, metavar="ACTION",
                        help="what to do (gcs mission ACTION --help)")
    r = command(ms, "run", "fly a mission file's steps, then check its checks (exit 0 only "
                "when every check holds)", "gcs mission run configs/missions/land_on_rover.toml")
    r.add_argument("file", help="mission TOML ([[step]] and [[check]] tables, README)")
    r.add_argument("--json", action="store_true",
                   help="last line: one JSON object (passed, checks, touchdown_error_m from "
                        "the truth, vehicle_time_s, wall_time_s)")
    u = command(ms, "upload", "upload a QGroundControl .plan (mission and geofence) or a "
                "mission TOML's [[item]] tables as a MAVLink mission",
                "gcs mission upload tests/data/qgc_square.plan --start")
    u.add_argument("file", help="FILE.plan (QGroundControl) or FILE.toml ([[item]] tables)")
    u.add_argument("--start", action="store_true", help="then arm and MISSION_START")
    command(ms, "start", "arm if needed and MISSION_START (continues after a pause)",
            "gcs mission start")
    command(ms, "pause", "DO_PAUSE_CONTINUE 0: hold where it is (AUTO.LOITER), as PX4",
            "gcs mission pause")
    command(ms, "clear", "MISSION_CLEAR_ALL: remove the mission", "gcs mission clear")
    command(ms, "download", "print the vehicle's mission (* the current item); with FILE.plan "
            "also write it, with the geofence, for QGroundControl",
            "gcs mission download flown.plan").add_argument(
        "file", nargs="?", help="a .plan to write (optional)")
    p.set_defaults(func=cmd_mission)
    f = command(sub, "fence", "the geofence plan: inclusion/exclusion polygons and circles "
                "(MISSION_TYPE_FENCE), enforced with GF_ACTION",
                "gcs fence upload tests/data/qgc_square.plan")
    fs = f.add_subparsers(dest="action", required=True, metavar="ACTION",
                          help="what to do (gcs fence ACTION --help)")
    command(fs, "upload", "upload FILE.plan's geoFence or a fence TOML ([[polygon]], "
            "[[circle]])", "gcs fence upload fence.toml").add_argument(
        "file", help="FILE.plan or FILE.toml")
    command(fs, "download", "print the vehicle's fence; with FILE.plan also write it",
            "gcs fence download fence.plan").add_argument(
        "file", nargs="?", help="a .plan to write (optional)")
    command(fs, "clear", "remove the fence (MISSION_CLEAR_ALL, type FENCE)", "gcs fence clear")
    f.set_defaults(func=cmd_fence)


def _add_rover(sub) -> None:
    p = command(sub, "rover", "drive the rover by keyboard, or set its path",
                "gcs rover path figure8 --speed 0.3")
    rs = p.add_subparsers(dest="action", required=True, metavar="ACTION",
                        help="what to do (gcs rover ACTION --help)")
    d = command(rs, "drive", "keyboard teleop: w/s north/south, a/d west/east, space stop, "
                "q quit (MANUAL_CONTROL at 20 Hz)", "gcs rover drive")
    d.add_argument("--duration", type=POSITIVE, metavar="S",
                   help="stop after S seconds (default: until q)")
    pp = command(rs, "path", "set the rover's scripted path (AUTO)",
                 "gcs rover path circle --speed 0.5 --size 1.0")
    pp.add_argument("name", choices=tuple(PATHS), help="the path")
    pp.add_argument("--speed", type=POSITIVE, default=0.3, metavar="V",
                    help="speed along the path in m/s (default 0.3)")
    pp.add_argument("--size", type=POSITIVE, default=1.2, metavar="M",
                    help="size of the path in m (default 1.2)")
    p.set_defaults(func=cmd_rover)


def _add_log(sub) -> None:
    p = command(sub, "log", "list runs, plot a run's flight, export its tlogs to CSV",
                "gcs log plot runs/20261213-212624")
    ls = p.add_subparsers(dest="action", required=True, metavar="ACTION",
                        help="what to do (gcs log ACTION --help)")
    command(ls, "list", "list the run folders under runs/", "gcs log list")
    lp = command(ls, "plot", "plot tracking error, disturbance estimates and 3-D paths",
                 "gcs log plot")
    lp.add_argument("run", nargs="?", help="run folder (default: the newest)")
    le = command(ls, "export", "write one CSV per message type from the run's tlogs",
                 "gcs log export --csv")
    le.add_argument("run", nargs="?", help="run folder (default: the newest)")
    le.add_argument("--csv", action="store_true", help="one CSV per message type")
    le.add_argument("--mcap", action="store_true", help="RUN/flight.mcap from the tlogs and "
                    "truth logs, for Foxglove and PlotJuggler")
    p.set_defaults(func=cmd_log)


def _add_demo(sub) -> None:
    p = command(sub, "demo", "up, take off, hover, land on the moving rover, plots, down",
                "gcs demo --speed 2")
    _clock_args(p, 2.0)
    p.add_argument("--run-dir", metavar="DIR", help="folder for the logs and the plots")
    p.add_argument("--port-offset", type=int, default=0, metavar="N",
                   help="move the whole port plan by N")
    _outs(p)
    p.add_argument("--alt", type=POSITIVE, default=1.5, metavar="M",
                   help="hover height in m (default 1.5)")
    _secure_flag(p)
    add_up_args(p)
    p.set_defaults(func=cmd_demo)


def _stdout_closed() -> int:
    """The reader of stdout went away (`gcs watch | head`): end quietly. stdout is
    pointed at /dev/null so Python's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return EXIT_PIPE


def _json_end(error: str, code: int) -> None:
    """--json's last line when the command did not write its own: the error."""
    if not JsonOut.written:
        JsonOut.final({"error": error, "exit_code": code})


class Terminated(KeyboardInterrupt):
    """SIGTERM, taken as Ctrl-C is: what a command started (``gcs demo``'s system, a
    ``gcs up`` half done) is stopped on the way out, not left running."""


def _terminated(signum, frame) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    JsonOut.written = False
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:
        if e.code and "--json" in argv:
            _json_end(Parser.last_error or "bad command line", e.code)
        raise
    want_json = getattr(args, "json", False)
    # (restored at the end: main() is called in-process too, by tests and scripts)
    prev_term = signal.signal(signal.SIGTERM, _terminated) \
        if threading.current_thread() is threading.main_thread() else None
    try:
        return args.func(args)
    except CliError as e:
        code = EXIT_BAD_INPUT if isinstance(e, BadInput) else EXIT_FAILED
        print(f"gcs: {e}", file=sys.stderr, flush=True)
        if want_json:
            _json_end(str(e), code)
        return code
    except BrokenPipeError:
        return _stdout_closed()
    except KeyboardInterrupt as e:
        code = EXIT_TERMINATED if isinstance(e, Terminated) else EXIT_INTERRUPTED
        if want_json:
            _json_end("terminated" if code == EXIT_TERMINATED else "interrupted", code)
        return code
    finally:
        close_zenoh()
        if prev_term is not None:
            signal.signal(signal.SIGTERM, prev_term)


if __name__ == "__main__":
    sys.exit(main())
