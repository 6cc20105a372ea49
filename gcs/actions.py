"""The flight commands: arm, disarm, takeoff, hold, rtl, goto, track, land (also on the
rover, through the landing supervisor or directly), abort, and failure injection. Each
waits for the vehicle's answer and prints it; a refusal is a CliError with the
vehicle's reason."""
from __future__ import annotations

import math
import time

from .common import CliError, say
from .session import with_link
from .supervisor import supervisor_request, supervisor_state


def report_result(g, res, what: str) -> int:
    from .link import RESULT_NAMES
    if res == 0:
        say(f"{what}: accepted")
        return 0
    if res is None:
        raise CliError(f"{what}: no answer from the vehicle")
    raise CliError(f"the vehicle refused to {what}: {g.reason or RESULT_NAMES.get(res, res)}")


def wait_for(g, session, sysid, pred, vehicle_timeout_s: float, what: str, types):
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
    return report_result(g, g.command(400, 1 if arm else 0, sysid=sysid), "arm" if arm else "disarm")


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
    report_result(g, g.command(22, 0, 0, 0, math.nan, math.nan, math.nan, alt_amsl, sysid=sysid),
            f"take off to {alt:.2f} m")
    if wait:
        wait_for(g, session, sysid, lambda m: abs(m.z - (z0 - alt)) < 0.05 and abs(m.vz) < 0.1,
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
            return report_result(g, g.set_mode(4, 3, sysid), "hold")
        if c == "rtl":
            return report_result(g, g.command(20, sysid=sysid), "return to launch")
        if c == "goto":
            from pymavlink.dialects.v20 import common as M
            res = g.command_int(192, M.MAV_FRAME_LOCAL_NED, int(round(args.x * 1e4)),
                                int(round(args.y * 1e4)), args.z, -1, 0, 0, math.nan,
                                sysid=sysid)
            report_result(g, res, f"go to [{args.x}, {args.y}, {args.z}]")
            if not args.no_wait:
                wait_for(g, session, sysid, lambda m: math.dist((m.x, m.y, m.z),
                                                                  (args.x, args.y, args.z)) < 0.05,
                           60, "the position", ("LOCAL_POSITION_NED",))
                say("arrived")
            return 0
        if c == "failure":
            return do_failure(g, session, sysid, args)
        if c == "track":
            res = g.command(32, session["rover_id"], args.offset, sysid=sysid)
            return report_result(g, res, f"track the rover {args.offset:.2f} m above")
        if c == "land":
            if args.on_rover:
                return land_on_rover(session, g, sysid, wait=not args.no_wait,
                                     direct=args.direct)
            report_result(g, g.command(21, sysid=sysid), "land")
            if not args.no_wait:
                wait_for(g, session, sysid, lambda m: m.landed_state == 1, 60, "the landing",
                           ("EXTENDED_SYS_STATE",))
                say("landed")
            return 0
        if c == "abort":
            r = supervisor_request(session, {"action": "abort"})
            say(f"abort: {r['reason']}")
            if not r["accepted"]:
                report_result(g, g.set_mode(4, 3, sysid), "hold")
            return 0
        raise CliError(f"unknown command {c}")
    return with_link(args, run)

def land_on_rover(session, g, sysid, wait=True, direct=False, offset=None, timeout_s=120):
    if direct:
        return report_result(g, g.command(21, 0, 2, sysid=sysid), "land on the rover")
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
    return report_result(g, res, f"inject failure {what}")
