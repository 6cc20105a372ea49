"""``gcs mode NAME`` (MAV_CMD_DO_SET_MODE with PX4's mode names as MAVProxy and
QGroundControl spell them, or the rover's own) and ``gcs rate MSG HZ``
(MAV_CMD_SET_MESSAGE_INTERVAL, then the rate measured in the vehicle's time)."""
from __future__ import annotations

import math

from sitl_vehicle.core.modes import FlightMode
from sitl_vehicle.core.modes import ROVER_MODES

from gcs.commands.actions import report_result
from gcs.common import EXIT_OK, BadInput, say
from gcs.protocol.link import M, VehicleTimer
from gcs.stack.session import with_link

# PX4's names (MAVProxy's and QGroundControl's spelling), then the usual aliases
PX4_MODES = {m.px4_name: m for m in (
    FlightMode.MANUAL, FlightMode.ALTCTL, FlightMode.POSCTL, FlightMode.OFFBOARD,
    FlightMode.AUTO_TAKEOFF, FlightMode.AUTO_LOITER, FlightMode.AUTO_MISSION,
    FlightMode.AUTO_RTL, FlightMode.AUTO_LAND, FlightMode.AUTO_FOLLOW_TARGET,
    FlightMode.AUTO_PRECLAND)}
ALIASES = {"HOLD": "AUTO.LOITER", "LOITER": "AUTO.LOITER", "LAND": "AUTO.LAND",
           "RTL": "AUTO.RTL", "RETURN": "AUTO.RTL", "MISSION": "AUTO.MISSION",
           "TAKEOFF": "AUTO.TAKEOFF", "FOLLOW": "AUTO.FOLLOW_TARGET",
           "FOLLOWME": "AUTO.FOLLOW_TARGET", "PRECLAND": "AUTO.PRECLAND",
           "POSITION": "POSCTL", "ALTITUDE": "ALTCTL"}


def drone_mode(name: str) -> FlightMode | None:
    """The PX4 mode of a name or alias, any case ("hold", "auto.loiter"); None if none."""
    key = name.strip().upper()
    return PX4_MODES.get(ALIASES.get(key, key))


def mode_names() -> str:
    return (", ".join(PX4_MODES) + "; aliases " +
            ", ".join(f"{a}={t}" for a, t in ALIASES.items()) +
            "; the rover (--sysid of the rover): " + ", ".join(ROVER_MODES))


def cmd_mode(args) -> int:
    """Switch the vehicle (or the rover, by its --sysid) to a mode by name."""
    want = args.name.strip().upper()
    if drone_mode(want) is None and want not in ROVER_MODES:
        raise BadInput(f"unknown mode {args.name!r}; one of {mode_names()}")

    def run(session, g, sysid):
        if sysid == session["rover_id"]:
            if want not in ROVER_MODES:
                raise BadInput(f"the rover has no mode {args.name!r}; one of "
                               f"{', '.join(ROVER_MODES)}")
            main, sub, name = *ROVER_MODES[want], want
        else:
            mode = drone_mode(want)
            if mode is None:
                raise BadInput(f"{args.name!r} is a rover mode; the vehicle's: "
                               f"{', '.join(PX4_MODES)}")
            (main, sub), name = mode.value, mode.px4_name
        return report_result(g, g.set_mode(main, sub, sysid=sysid), f"switch to {name}")
    return with_link(args, run)


# ---------------------------------------------------------------------- rate
INTERVAL_DEFAULT_US = 0      # MAV_CMD_SET_MESSAGE_INTERVAL param2: the default rate
INTERVAL_STOP_US = -1        # ... and: stop sending it
MEASURE_S = 2.0              # vehicle seconds the new rate is measured over


def message_id(name: str) -> tuple[int, str]:
    """(id, NAME) of a MAVLink message by name (any case) or number, from pymavlink."""
    if name.isdigit():
        mid = int(name)
        cls = M.mavlink_map.get(mid)
        if cls is None:
            raise BadInput(f"no MAVLink message with id {mid}")
        return mid, cls.msgname
    key = name.strip().upper()
    mid = getattr(M, f"MAVLINK_MSG_ID_{key}", None)
    if mid is None:
        raise BadInput(f"no MAVLink message named {name!r} (e.g. ATTITUDE, "
                       "LOCAL_POSITION_NED, DEBUG_VECT)")
    return mid, key


def interval_us(hz: str) -> float:
    """The SET_MESSAGE_INTERVAL interval of a rate: 'default' 0, HZ 0 = stop (-1)."""
    if hz.strip().lower() == "default":
        return INTERVAL_DEFAULT_US
    try:
        rate = float(hz)
    except ValueError:
        raise BadInput(f"HZ: {hz!r} is not a number (or 'default')") from None
    if not math.isfinite(rate) or rate < 0:
        raise BadInput(f"HZ: {hz!r} must be a rate >= 0 (0 stops the message)")
    return INTERVAL_STOP_US if rate == 0 else 1e6 / rate


def cmd_rate(args) -> int:
    """Set a message's rate, then count it over MEASURE_S of the vehicle's time."""
    mid, name = message_id(args.message)
    us = interval_us(args.hz)

    def run(session, g, sysid):
        res = g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, us, sysid=sysid)
        what = {INTERVAL_DEFAULT_US: "its default rate", INTERVAL_STOP_US: "stopped"}.get(us) \
            or f"{1e6 / us:g} Hz"
        report_result(g, res, f"set {name} to {what}")
        say(f"{name}: {measured_rate(g, sysid, name):.1f} Hz measured over "
            f"{MEASURE_S:g} s of vehicle time")
        return EXIT_OK
    return with_link(args, run)


def measured_rate(g, sysid: int, name: str) -> float:
    n = 0
    g.drain(0.0)                      # what came before the change does not count
    timer = VehicleTimer(g, sysid, MEASURE_S)
    while not timer.expired():
        m = g.pump(0.1)
        n += m is not None and m.get_srcSystem() == sysid and m.get_type() == name
    return n / max(timer.elapsed(), 1e-3)

