"""The flight commands: arm, disarm, takeoff, hold, rtl, goto, track, land (also on the
rover, through the landing supervisor or directly), abort, and failure injection. Each
waits for the vehicle's answer and says it (gcs.common.say: stdout, or gcs.api's
transcript); a refusal raises Refused with the vehicle's reason, a wait past its bound
Timeout. ``gcs mission`` and gcs.api run the same functions."""
from __future__ import annotations

import math
import time

from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult

from gcs.commands.choices import FAILURE_TYPES, FAILURE_UNITS  # noqa: F401
from gcs.common import EXIT_OK, BadInput, CliError, Progress, Refused, Timeout, say
from gcs.protocol.link import M, VehicleTimer, armed, mode_name, result_name
from gcs.commands.params import get_one, value_of
from gcs.stack.session import with_link
from gcs.stack.supervisor import TouchdownLog, supervisor_request, supervisor_state, touchdown_line

DEFAULT_HOME_AMSL_M = 488.0   # the origin in configs/sitl/drone.toml, without a HOME_POSITION


# ---------------------------------------------------------------------- answers and waits
def report_result(g, res, what: str) -> int:
    """Print an accepted command; raise the vehicle's reason for anything else."""
    if res == MavResult.ACCEPTED:
        say(f"{what}: accepted")
        return EXIT_OK
    if res is None:
        raise Timeout(f"{what}: no answer from the vehicle")
    why = g.reason or result_name(res)
    raise Refused(f"the vehicle refused to {what}: {why}", why)


def wait_for(g, session, sysid, pred, vehicle_timeout_s: float, what: str, types):
    """Read ``types`` from ``sysid`` until ``pred`` holds, for at most
    ``vehicle_timeout_s`` of the vehicle's time; after 2 s one progress line says what
    is awaited (rewritten in place on a terminal)."""
    timer = VehicleTimer(g, sysid, vehicle_timeout_s)
    progress = Progress()
    t0 = time.monotonic()
    try:
        while not timer.expired():
            m = g.recv(list(types), 0.5, sysid)
            if m is not None and pred(m):
                return m
            if time.monotonic() - t0 > 2:
                progress.update(f"  ... waiting for {what} ({timer.elapsed():.0f} s vehicle "
                                "time)")
    finally:
        progress.done()
    raise Timeout(f"timed out after {vehicle_timeout_s:.0f} s (vehicle time) waiting for {what}")


# ---------------------------------------------------------------------- commands
def do_arm(session, g, sysid, arm=True):
    res = g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1 if arm else 0, sysid=sysid)
    return report_result(g, res, "arm" if arm else "disarm")


def do_takeoff(session, g, sysid, alt=1.5, wait=True) -> int:
    takeoff(session, g, sysid, alt, wait)
    return EXIT_OK


def takeoff(session, g, sysid, alt=1.5, wait=True):
    """Arm if needed and take off ``alt`` m above where the vehicle stands. What gcs can
    check first (the height against the geofence's ceiling) is checked before arming;
    when the vehicle refuses the takeoff after gcs armed it, gcs disarms it again.
    With ``wait`` returns the LOCAL_POSITION_NED of the settled hover (else None)."""
    try:
        wait_for(g, session, sysid, lambda m: m.onboard_control_sensors_health &
                 M.MAV_SYS_STATUS_PREARM_CHECK, 5, "the pre-arm checks", ("SYS_STATUS",))
    except Timeout:
        say("  the vehicle reports pre-arm checks failing; trying anyway")
    lp = g.latest("LOCAL_POSITION_NED", sysid, 2)
    z0 = lp.z if lp is not None else 0.0           # the ground, or the rover's platform
    check_takeoff_height(g, sysid, z0, alt)
    hb = g.latest("HEARTBEAT", sysid, 3)
    armed_here = hb is None or not armed(hb)
    if armed_here:
        do_arm(session, g, sysid)
    home = g.latest("HOME_POSITION", sysid, 0.5)
    alt_amsl = (home.altitude / 1000.0 if home else DEFAULT_HOME_AMSL_M) - z0 + alt
    res = g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_amsl,
                    sysid=sysid)
    try:
        report_result(g, res, f"take off to {alt:.2f} m")
    except Refused as e:
        if armed_here:
            raise Refused(f"{e}; {disarm_again(g, sysid)}", e.reason) from None
        raise
    if wait:
        settled = ClimbSettled(g, sysid, z0, alt)
        m = wait_for(g, session, sysid, settled, 30, f"the hover {alt:.2f} m up",
                     ("LOCAL_POSITION_NED",))
        h = z0 - m.z
        say((f"hovering at {alt:.2f} m" if abs(h - alt) < 0.05 else
             f"hovering at {h:.2f} m (the vehicle's takeoff height: it raises one below "
             "MIS_TAKEOFF_ALT, as PX4)") + f" (z {m.z:.3f} m, vz {m.vz:+.3f} m/s)")
        return m
    return None


SETTLE_Z_M = 0.03       # the climb has settled: z this close to the target ...
SETTLE_VZ_MPS = 0.03    # ... and the vertical speed below this ...
SETTLE_S = 0.5          # ... for this long (vehicle time)


class ClimbSettled:
    """A predicate over LOCAL_POSITION_NED: true once the climb has settled, z within
    SETTLE_Z_M of the target and |vz| below SETTLE_VZ_MPS for SETTLE_S of vehicle time
    (a first touch of the target while still climbing, z -1.454 m at 6 cm/s, is not the
    hover). Where the vehicle chose its own height (PX4 takes one below MIS_TAKEOFF_ALT
    as MIS_TAKEOFF_ALT): done with the takeoff (AUTO.LOITER), well off the ask and as
    still for as long."""

    def __init__(self, g, sysid: int, z0: float, alt: float):
        self.g, self.sysid, self.z0, self.alt = g, sysid, z0, alt
        self.since: float | None = None        # vehicle time the settled run began

    def still(self, m) -> bool:
        if abs(m.vz) >= SETTLE_VZ_MPS:
            return False
        if abs(m.z - (self.z0 - self.alt)) < SETTLE_Z_M:
            return True
        hb = self.g.last.get((self.sysid, "HEARTBEAT"))
        h = self.z0 - m.z
        return hb is not None and mode_name(hb.custom_mode) == "AUTO.LOITER" and \
            h > 0.1 and abs(h - self.alt) > 0.2

    def __call__(self, m) -> bool:
        t = m.time_boot_ms / 1000.0
        if not self.still(m):
            self.since = None
            return False
        if self.since is None:
            self.since = t
        return t - self.since >= SETTLE_S


TAKEOFF_MAX_M = 100.0     # MIS_TAKEOFF_ALT's upper bound: the vehicle refuses higher


def check_takeoff_height(g, sysid, z0: float, alt: float) -> None:
    """Refuse, before anything is armed, a takeoff the vehicle would refuse or that
    would leave the geofence: above TAKEOFF_MAX_M, or above its ceiling GF_Z_MIN (NED,
    read with PARAM_REQUEST_READ)."""
    if alt > TAKEOFF_MAX_M:
        raise BadInput(f"takeoff to {alt:g} m refused before arming: the vehicle takes off "
                       f"to at most {TAKEOFF_MAX_M:g} m")
    try:
        ceiling_z = float(value_of(get_one(g, sysid, "GF_Z_MIN")))
    except CliError:
        return                        # a vehicle without our fence: it judges for itself
    if z0 - alt < ceiling_z:
        raise Refused(f"takeoff to {alt:g} m refused before arming: above the geofence "
                       f"(GF_Z_MIN {ceiling_z:g} m NED: at most {z0 - ceiling_z:.2f} m up "
                       "from here)")


def disarm_again(g, sysid) -> str:
    """After a refused takeoff: disarm what gcs armed, and say how that went."""
    res = g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, sysid=sysid)
    if res == MavResult.ACCEPTED:
        return "disarmed it again"
    return f"and disarming it again failed ({g.reason or result_name(res)}): it is ARMED"


def go_to(g, sysid, ned_m, what: str) -> int:
    """MAV_CMD_DO_REPOSITION to a local NED position (x, y in 1e-4 m, z in m)."""
    x, y, z = ned_m
    res = g.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_LOCAL_NED, int(round(x * 1e4)),
                        int(round(y * 1e4)), z, -1, 0, 0, math.nan, sysid=sysid)
    return report_result(g, res, what)


def follow_rover(session, g, sysid, offset_m: float, what: str) -> int:
    res = g.command(M.MAV_CMD_DO_FOLLOW, session["rover_id"], offset_m, sysid=sysid)
    return report_result(g, res, what)


def hold(g, sysid) -> int:
    return report_result(g, g.set_flight_mode(FlightMode.AUTO_LOITER, sysid), "hold")


def return_to_launch(g, sysid, what: str) -> int:
    return report_result(g, g.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, sysid=sysid), what)


def land(g, sysid) -> int:
    return report_result(g, g.command(M.MAV_CMD_NAV_LAND, sysid=sysid), "land")


def land_on_rover(session, g, sysid, wait=True, direct=False, offset=None, timeout_s=120):
    """Through the landing supervisor (or with ``direct`` the vehicle's own PRECLAND);
    with ``wait``, until the supervisor reports the touchdown."""
    if direct:
        res = g.command(M.MAV_CMD_NAV_LAND, 0, M.PRECISION_LAND_MODE_REQUIRED, sysid=sysid)
        return report_result(g, res, "land on the rover")
    req = {"action": "land"}
    if offset is not None:
        req["z_offset_m"] = offset
    log = TouchdownLog(session) if wait else None
    try:
        r = supervisor_request(session, req)
        if not r["accepted"]:
            raise Refused(f"the landing supervisor refused: {r['reason']}", r["reason"])
        say("landing on the rover: tracking it from above")
        if not wait:
            return EXIT_OK
        timer = VehicleTimer(g, sysid, timeout_s)
        phase = "approach"
        while not timer.expired():
            g.drain(0.1)
            st = supervisor_state(session)
            if st["phase"] != phase:
                phase = st["phase"]
                say(f"  supervisor: {phase}")
            if phase == "landed":
                session["touchdown"] = touchdown(log, st["result"])
                say(touchdown_line(session["touchdown"]["error_m"],
                                   session["touchdown"]["source"], st["result"]))
                return EXIT_OK
            if phase == "aborted":
                raise Refused(f"the landing was aborted: {st['reason']}", st["reason"])
            g.drain(0.2)
    finally:
        if log is not None:
            log.close()
    raise Timeout(f"timed out after {timeout_s:.0f} s (vehicle time) waiting for the landing")


def touchdown(log, result: dict) -> dict:
    """The touchdown error (gcs.stack.supervisor.TOUCHDOWN_DEFINITION) from the world's truth;
    the supervisor's own measure (motion capture at the vehicle's first ON_GROUND) only
    where the world publishes none (a vehicle that is not ours)."""
    rel = log.on_rover(wait_s=2.0) if log is not None else None
    if rel is not None:
        return {"error_m": [float(v) for v in rel], "source": "truth"}
    return {"error_m": [float(v) for v in result["touchdown_error_m"]],
            "source": "motion capture at the landed state"}


def do_failure(g, session, sysid, args) -> int:
    return inject_failure(g, session, sysid, args.unit, args.type, args.motor, args.duration,
                          args.value, args.rover)


def inject_failure(g, session, sysid, unit: str, kind: str, instance: int = 0,
                   duration_s: float | None = None, values=(), rover: bool = False) -> int:
    """MAV_CMD_INJECT_FAILURE, like PX4's ``failure <unit> <type> -i <instance>``."""
    if unit not in FAILURE_UNITS or kind not in FAILURE_TYPES:
        raise BadInput(f"failure {unit} {kind}: the unit is one of {', '.join(FAILURE_UNITS)}, "
                       f"the type one of {', '.join(FAILURE_TYPES)}")
    if rover:
        sysid = session["rover_id"]
    vals = list(values or [])
    if len(vals) > 3:
        raise BadInput("at most three --value numbers (param5..param7)")
    vals += [math.nan] * (3 - len(vals))
    res = g.command(M.MAV_CMD_INJECT_FAILURE, FAILURE_UNITS[unit], FAILURE_TYPES[kind],
                    instance, duration_s if duration_s is not None else math.nan,
                    *vals, sysid=sysid)
    what = f"{unit} {kind}" + (f" -i {instance}" if instance else "")
    return report_result(g, res, f"inject failure {what}")


# ---------------------------------------------------------------------- the subcommands
def goto_and_wait(session, g, sysid, target, wait=True, tol_m=0.05, timeout_s=60.0):
    """Go to a local NED position; with ``wait`` until within ``tol_m`` of it (returns
    that LOCAL_POSITION_NED)."""
    x, y, z = target
    go_to(g, sysid, target, f"go to [{x}, {y}, {z}]")
    if not wait:
        return None
    m = wait_for(g, session, sysid, lambda m: math.dist((m.x, m.y, m.z), target) < tol_m,
                 timeout_s, "the position", ("LOCAL_POSITION_NED",))
    say("arrived")
    return m


def land_and_wait(session, g, sysid, wait=True, timeout_s=60.0):
    """MAV_CMD_NAV_LAND where it is; with ``wait`` until the vehicle is on the ground."""
    land(g, sysid)
    if wait:
        wait_for(g, session, sysid, lambda m: m.landed_state == LandedState.ON_GROUND,
                 timeout_s, "the landing", ("EXTENDED_SYS_STATE",))
        say("landed")


def _goto(session, g, sysid, args) -> int:
    goto_and_wait(session, g, sysid, (args.x, args.y, args.z), wait=not args.no_wait)
    return EXIT_OK


def _land(session, g, sysid, args) -> int:
    if args.on_rover:
        return land_on_rover(session, g, sysid, wait=not args.no_wait, direct=args.direct)
    land_and_wait(session, g, sysid, wait=not args.no_wait)
    return EXIT_OK


def _abort(session, g, sysid, args) -> int:
    r = supervisor_request(session, {"action": "abort"})
    say(f"abort: {r['reason']}")
    if not r["accepted"]:
        hold(g, sysid)
    return EXIT_OK


SUBCOMMANDS = {
    "arm": lambda session, g, sysid, args: do_arm(session, g, sysid, True),
    "disarm": lambda session, g, sysid, args: do_arm(session, g, sysid, False),
    "takeoff": lambda session, g, sysid, args: do_takeoff(session, g, sysid, args.alt,
                                                          wait=not args.no_wait),
    "hold": lambda session, g, sysid, args: hold(g, sysid),
    "rtl": lambda session, g, sysid, args: return_to_launch(g, sysid, "return to launch"),
    "goto": _goto,
    "failure": lambda session, g, sysid, args: do_failure(g, session, sysid, args),
    "track": lambda session, g, sysid, args: follow_rover(
        session, g, sysid, args.offset, f"track the rover {args.offset:.2f} m above"),
    "land": _land,
    "abort": _abort,
}


def cmd_simple(args) -> int:
    """The one-shot flight subcommands (``SUBCOMMANDS``) on the running session."""
    if args.command == "takeoff" and args.alt > TAKEOFF_MAX_M:    # bad input: exit 2
        check_takeoff_height(None, None, 0.0, args.alt)              # before any link
    if args.command == "failure" and len(args.value or []) > 3:
        raise BadInput("at most three --value numbers (param5..param7)")

    def run(session, g, sysid):
        if args.command not in SUBCOMMANDS:
            raise CliError(f"unknown command {args.command}")
        return SUBCOMMANDS[args.command](session, g, sysid, args)
    return with_link(args, run)
