"""Scripted missions: ``gcs mission run FILE.toml`` (steps, waits and checks; exit 0
only when every check holds) and ``gcs mission upload FILE.toml`` (MAVLink mission
items). File format in the README; examples under configs/missions/."""
from __future__ import annotations

import math
import sys
import time
import tomllib

from sitl_vehicle.core.modes import LandedState

from gcs.commands.actions import (do_arm, do_takeoff, follow_rover, go_to, hold, land, land_on_rover,
                      return_to_launch)
from gcs.common import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, BadInput,
                     CheckFailed, CliError, JsonOut, Timeout, say)
from gcs.protocol.link import M, VehicleTimer, armed, mode_name
from gcs.files.mission_check import check_mission
from gcs.commands.mission_plan import download, pause, read_plan_file, start, upload_plan
from gcs.protocol.mission_proto import MISSION, upload_rows
from gcs.protocol.mission_proto import clear as clear_plan
from gcs.commands.params import set_one
from gcs.commands.rover import PATHS, set_path
from gcs.stack.session import with_link
from gcs.stack.supervisor import LockstepGcs, TruthWatch, supervisor_state

MISSION_CMDS = {"takeoff": M.MAV_CMD_NAV_TAKEOFF, "waypoint": M.MAV_CMD_NAV_WAYPOINT,
                "loiter": M.MAV_CMD_NAV_LOITER_TIME, "land": M.MAV_CMD_NAV_LAND,
                "land_on_rover": M.MAV_CMD_NAV_LAND, "rtl": M.MAV_CMD_NAV_RETURN_TO_LAUNCH}


def load_mission(path: str) -> dict:
    """The mission TOML, checked whole (mission_check.py) before anything is sent: a
    CliError listing every bad or missing key by its step."""
    try:
        with open(path, "rb") as f:
            m = tomllib.load(f)
    except FileNotFoundError:
        raise BadInput(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"{path}: not valid TOML: {e}") from None
    errs = check_mission(m, tuple(PATHS))
    if errs:
        raise BadInput(f"{path}: " + f"\n  {path}: ".join(errs))
    return m


def _holds(session, g, sysid, cond: str, st: dict) -> bool:
    if cond == "time":
        return False
    lp = g.last.get((sysid, "LOCAL_POSITION_NED"))
    hb = g.last.get((sysid, "HEARTBEAT"))
    ess = g.last.get((sysid, "EXTENDED_SYS_STATE"))
    if cond == "altitude_above":
        return lp is not None and -lp.z >= st["value"]
    if cond == "near":
        return lp is not None and math.dist((lp.x, lp.y, lp.z), st["ned_m"]) <= st.get("tol_m", 0.1)
    if cond == "hover":
        return lp is not None and math.hypot(lp.vx, lp.vy, lp.vz) < st.get("tol_mps", 0.05)
    if cond == "landed":
        return ess is not None and ess.landed_state == LandedState.ON_GROUND
    if cond == "disarmed":
        return hb is not None and not armed(hb)
    if cond == "mode":
        return hb is not None and mode_name(hb.custom_mode) == st["value"]
    raise BadInput(f"unknown condition {cond}")


def cmd_mission(args) -> int:
    acts = {"start": lambda g, sysid: start(g, sysid), "pause": lambda g, sysid: pause(g, sysid),
            "clear": lambda g, sysid: clear_plan(g, sysid, MISSION),
            "download": lambda g, sysid: download(g, sysid, args.file)}
    if args.action in acts:
        return with_link(args, lambda s, g, sysid: acts[args.action](g, sysid))
    if args.action == "upload":
        plan, m = read_upload(args.file)                # checked before the link
        return with_link(args, lambda s, g, sysid: upload_file(g, sysid, args.file, plan, m,
                                                               args.start))
    m = load_mission(args.file)
    run = run_mission_json if getattr(args, "json", False) else run_mission
    return with_link(args, lambda s, g, sysid: in_lockstep(s, g, lambda: run(s, g, sysid, m,
                                                                              args.file)))


def read_upload(path: str):
    """A .plan (plan, None) or a mission TOML (None, its table), checked whole."""
    plan = read_plan_file(path) if str(path).endswith(".plan") else None
    return plan, (load_mission(path) if plan is None else None)


def upload_file(g, sysid, path: str, plan, m, start_it: bool = False) -> int:
    """Upload what read_upload read (a plan's geofence too); with ``start_it`` arm and
    start it."""
    if plan is not None:
        upload_plan(g, sysid, plan, path)
    else:
        upload(g, sysid, m, path)
    return start(g, sysid) if start_it else EXIT_OK


def in_lockstep(session, g, fn):
    """Run fn with this ground station in the lockstep, unless the session is on the
    wall clock."""
    if session.get("clock") == "realtime":
        return fn()
    ls = LockstepGcs(session, g)
    try:
        return fn()
    finally:
        ls.close()


def run_mission_json(session, g, sysid, m: dict, path: str) -> int:
    """run_mission, then one JSON line (mission_result)."""
    rc, result, _ = mission_result(session, g, sysid, m, path)
    if "error" in result:
        print(f"gcs: {result['error']}", file=sys.stderr, flush=True)
    JsonOut.final(result)
    return rc


def mission_result(session, g, sysid, m: dict, path: str):
    """run_mission and its result: passed, checks, the touchdown error from the
    truth (drone minus platform top at the contact, as the vehicle's world recorded
    it: <ns>/truth/drone/touchdown), the vehicle and wall time the mission took, the
    exit code, and ``error`` (the message) when a step or check failed: (exit code,
    result, the CliError or None)."""
    watch = TruthWatch(session)
    t_wall, t_v0 = time.monotonic(), g.vehicle_s(sysid)
    result = {"passed": False, "checks": [], "touchdown_error_m": None}
    rc = EXIT_INTERRUPTED             # unless the mission ends (Ctrl-C leaves it so)
    err = None
    try:
        rc = run_mission(session, g, sysid, m, path, result["checks"])
        result["passed"] = rc == EXIT_OK
    except CliError as e:
        result["error"], err = str(e), e
        rc = EXIT_BAD_INPUT if isinstance(e, BadInput) else EXIT_FAILED
    finally:
        landed = any(c["name"] == "landed_on_rover_within_m" and c["ok"]
                     for c in result["checks"])
        td = session.get("touchdown")               # what land_on_rover printed
        rel = td["error_m"] if td else watch.touchdown()
        if landed and rel is not None:
            result["touchdown_error_m"] = rel
        t_v1 = g.vehicle_s(sysid)
        result["vehicle_time_s"] = None if t_v0 is None or t_v1 is None else \
            round(t_v1 - t_v0, 3)
        result["wall_time_s"] = round(time.monotonic() - t_wall, 3)
        watch.close()
        result["exit_code"] = rc
    return rc, result, err


def run_mission(session, g, sysid, m: dict, path: str, checks: list | None = None) -> int:
    """The steps in order, then the checks; a CliError when one fails. ``checks``
    collects {name, ok, detail} of each check."""
    total = VehicleTimer(g, sysid, m.get("timeout_s", 600.0))
    for i, st in enumerate(m.get("step", []), 1):
        if total.expired():
            raise Timeout(f"mission timed out after {m.get('timeout_s', 600)} s")
        say(f"step {i}: {st['do']} " + " ".join(f"{k}={v}" for k, v in st.items() if k != "do"))
        _run_step(session, g, sysid, i, st)
    failed = []
    for c in m.get("check", []):
        ok, detail = check(session, g, sysid, c)
        say(f"check {c['kind']} {c.get('value', '')}: {'ok' if ok else 'FAILED'} {detail}")
        if checks is not None:
            checks.append({"name": c["kind"], "ok": bool(ok), "detail": detail.strip("() ")})
        if not ok:
            failed.append(c["kind"])
    if failed:
        raise CheckFailed(f"mission {m.get('name', path)}: {len(failed)} check(s) failed: "
                       f"{', '.join(failed)}")
    say(f"mission {m.get('name', path)}: all {len(m.get('check', []))} checks hold")
    return EXIT_OK


def _run_step(session, g, sysid, i: int, st: dict) -> None:
    what = st["do"]
    if what in ("arm", "disarm"):
        do_arm(session, g, sysid, what == "arm")
    elif what == "takeoff":
        do_takeoff(session, g, sysid, st.get("alt_m", 1.5), wait=st.get("wait", True))
    elif what == "goto":
        go_to(g, sysid, st["ned_m"], f"go to {st['ned_m']}")
    elif what == "track":
        follow_rover(session, g, sysid, st.get("offset_m", 1.0), "track the rover")
    elif what == "hold":
        hold(g, sysid)
    elif what == "rtl":
        return_to_launch(g, sysid, "return")
    elif what == "land":
        land(g, sysid)
    elif what == "land_on_rover":
        land_on_rover(session, g, sysid, wait=st.get("wait", False),
                      offset=st.get("offset_m"), timeout_s=st.get("timeout_s", 120))
    elif what == "param":
        set_one(g, sysid, st["name"], st["value"])       # its own type; a refusal raises
    elif what == "rover_path":
        set_path(g, session["rover_id"], st["name"], st.get("speed_mps", 0.3),
                 st.get("size_m", 1.2))
    elif what == "wait":
        _wait_step(session, g, sysid, i, st)


def _wait_step(session, g, sysid, i: int, st: dict) -> None:
    wait_until(session, g, sysid, st["until"], st, st.get("timeout_s", 60.0), f"step {i}: ")


def wait_until(session, g, sysid, cond, st: dict, limit: float, where: str = "") -> float:
    """Until the condition ``cond`` (mission_check.CONDITIONS, its keys in ``st``; or a
    function of nothing, called after each batch of telemetry) holds, for at most
    ``limit`` s of vehicle time (else Timeout); returns the vehicle time waited."""
    timer = VehicleTimer(g, sysid, limit)
    while True:
        g.drain(0.05)
        el = timer.elapsed()
        if not callable(cond) and cond == "time" and el >= st["value"]:
            return el
        if callable(cond) and cond() or \
                not callable(cond) and cond != "time" and _holds(session, g, sysid, cond, st):
            return el
        if timer.expired():
            what = getattr(cond, "__name__", "the condition") if callable(cond) else cond
            raise Timeout(f"{where}'{what}' did not hold within {limit:g} s (vehicle time)")


def check(session, g, sysid, c) -> tuple[bool, str]:
    for _ in range(20):
        g.drain(0.05)
    k = c["kind"]
    if k == "landed_on_rover_within_m":
        st = supervisor_state(session)
        if st["phase"] != "landed" or not st.get("result"):
            return False, f"(supervisor: {st['phase']})"
        td = session.get("touchdown")               # the one touchdown error (truth)
        e = math.hypot(*td["error_m"][0:2]) if td else \
            st["result"]["touchdown_horizontal_error_m"]
        return e <= c["value"], f"(touchdown {e * 100:.3f} cm from the centre)"
    return _holds(session, g, sysid, k, c), ""       # the other checks are conditions


def upload(g, sysid, m, path) -> int:
    """A mission TOML's [[item]]s as MISSION_ITEM_INT in the local NED frame."""
    items = m.get("item", [])
    if not items:
        raise BadInput(f"{path}: no [[item]] to upload")
    rows = []
    for it in items:
        x, y, z = it.get("ned_m", [0.0, 0.0, 0.0])
        precland = M.PRECISION_LAND_MODE_REQUIRED if it["kind"] == "land_on_rover" else 0
        rows.append((M.MAV_FRAME_LOCAL_NED, MISSION_CMDS[it["kind"]], 1,
                     float(it.get("seconds", it.get("hold_s", 0.0))), float(precland), 0.0,
                     math.nan, int(round(x * 1e4)), int(round(y * 1e4)), float(z)))
    upload_rows(g, sysid, rows, MISSION)
    say(f"uploaded {len(rows)} mission items")
    return EXIT_OK
