"""MAVLink in, as values: what a COMMAND_LONG / COMMAND_INT asks of the flight core,
and a mission item in the local frame. Pure: the message, the current position
estimate and the origin in; no links, no state. The server (server.py) acts on the
result."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as M

from sitl_vehicle.core.commander import MISSION_COMMANDS, MissionItem
from sitl_vehicle.core.modes import FlightMode, MavResult
from sitl_vehicle.mavlink.geodesy import global_to_local
from sitl_vehicle.mavlink.px4 import command_params

FORCE_MAGIC = 21196                 # param2 of ARM_DISARM that forces it (PX4)
LAND_ON_ROVER = 2                   # param2 of NAV_LAND: land on the rover's platform
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
GLOBAL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) + RELATIVE_FRAMES


@dataclass(frozen=True)
class CoreCommand:
    """A command for the flight core: FlightCore.command(name, *args)."""
    name: str
    args: tuple = ()


@dataclass(frozen=True)
class Refused:
    result: MavResult
    text: str


def decode_command(msg, p_ned: np.ndarray, origin) -> CoreCommand | Refused | None:
    """The flight-core command a COMMAND_LONG / COMMAND_INT asks for, a refusal, or
    None when it is not a flight-core command (the server's own: streams, messages,
    storage, failure injection, or unsupported). Unused parameters arrive as NaN."""
    c = msg.command
    is_int = msg.get_type() == "COMMAND_INT"
    p = command_params(msg)
    fin = [math.isfinite(v) for v in p]
    if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
        if not fin[0] or p[0] not in (0.0, 1.0):
            return Refused(MavResult.DENIED, "arm/disarm: param1 must be 0 or 1")
        return CoreCommand("arm", (p[0] == 1.0, fin[1] and int(p[1]) == FORCE_MAGIC))
    if c == M.MAV_CMD_NAV_TAKEOFF:
        # PX4: param7 is the altitude AMSL (NaN: MIS_TAKEOFF_ALT above where it is);
        # as a climb from the current height
        h = None
        if fin[6]:
            amsl = p[6] if not (is_int and msg.frame in RELATIVE_FRAMES) else None
            h = (p[6] if amsl is None else amsl - origin.alt_m) + p_ned[2]
        return CoreCommand("takeoff", (h,))
    if c == M.MAV_CMD_NAV_LAND:
        return CoreCommand("land", (fin[1] and int(p[1]) == LAND_ON_ROVER,))
    if c == M.MAV_CMD_DO_SET_MODE:
        if not fin[0] or not (int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return Refused(MavResult.DENIED, "set mode: only PX4 custom modes (param1 = 1)")
        try:
            mode = FlightMode.from_main_sub(int(p[1]) if fin[1] else 0,
                                            int(p[2]) if fin[2] else 0)
        except ValueError as e:
            return Refused(MavResult.DENIED, str(e))
        return CoreCommand("set_mode", (mode,))
    if c == M.MAV_CMD_DO_REPOSITION:
        target = reposition_target(msg, p, is_int, p_ned, origin)
        if target is None:
            return Refused(MavResult.DENIED, "reposition: invalid or missing position")
        return CoreCommand("reposition", (target,))
    if c == M.MAV_CMD_DO_FOLLOW:
        return CoreCommand("follow", (p[1] if fin[1] else None,))
    modes = {M.MAV_CMD_NAV_RETURN_TO_LAUNCH: FlightMode.AUTO_RTL,
             M.MAV_CMD_MISSION_START: FlightMode.AUTO_MISSION}
    if c in modes:
        return CoreCommand("set_mode", (modes[c],))
    if c == M.MAV_CMD_DO_PAUSE_CONTINUE:
        return CoreCommand("set_mode", (FlightMode.AUTO_LOITER if p[0] == 0
                                        else FlightMode.AUTO_MISSION,))
    return None


def reposition_target(msg, p, is_int: bool, cur: np.ndarray, origin) -> np.ndarray | None:
    """DO_REPOSITION's position in the local frame (None: invalid or missing)."""
    if is_int and msg.frame in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED):
        x, y = msg.x / 1e4, msg.y / 1e4
        z = msg.z if math.isfinite(msg.z) else cur[2]
        tgt = np.array([x, y, z])
        return tgt + (cur if msg.frame == M.MAV_FRAME_LOCAL_OFFSET_NED else 0.0)
    lat, lon, alt = p[4], p[5], p[6]
    if is_int:
        lat, lon = msg.x / 1e7, msg.y / 1e7
    if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
        return None
    if not math.isfinite(alt):
        alt = origin.alt_m - cur[2]
    elif is_int and msg.frame in RELATIVE_FRAMES:
        alt = alt + origin.alt_m
    return global_to_local(origin, lat, lon, alt)


def mission_item_to_local(m, origin, fence_min, fence_max) -> MissionItem:
    """A MISSION_ITEM(_INT) as a MissionItem in the local frame. KeyError for a frame
    we do not fly, ValueError for a command we do not fly or a bad position."""
    frame, cmd = m.frame, m.command
    if cmd not in MISSION_COMMANDS:
        raise ValueError(f"mission command {cmd} not supported")
    is_int = m.get_type() == "MISSION_ITEM_INT"
    x, y, z = m.x, m.y, m.z
    p = None
    if frame == M.MAV_FRAME_LOCAL_NED:
        p = (x / 1e4, y / 1e4, z) if is_int else (x, y, z)
    elif frame in GLOBAL_FRAMES:
        lat, lon = (x / 1e7, y / 1e7) if is_int else (x, y)
        alt = z + (origin.alt_m if frame in RELATIVE_FRAMES else 0.0)
        if lat == 0 and lon == 0:
            p = (math.nan, math.nan, -(alt - origin.alt_m))
        else:
            p = tuple(global_to_local(origin, lat, lon, alt))
    elif frame != M.MAV_FRAME_MISSION:
        raise KeyError(f"frame {frame}")
    if p is not None and not all(math.isfinite(v) for v in p):
        if cmd == M.MAV_CMD_NAV_WAYPOINT:
            raise ValueError("waypoint without a position")
        p = None if cmd != M.MAV_CMD_NAV_TAKEOFF else (0.0, 0.0, p[2])
    if p is not None and cmd in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME) and \
            any(not fence_min[i] <= p[i] <= fence_max[i] for i in range(3)):
        raise ValueError("mission item outside the geofence")
    return MissionItem(m.seq, cmd, p, float(m.param1), float(m.param2), frame, item_raw(m))


def item_raw(m) -> tuple:
    """The MISSION_ITEM_INT fields of a MISSION_ITEM(_INT), for download: x, y as
    integers, 1e7 deg in a global frame, 1e4 m in the local one."""
    is_int = m.get_type() == "MISSION_ITEM_INT"
    scale = 1e7 if m.frame in GLOBAL_FRAMES else 1e4
    x, y = (int(m.x), int(m.y)) if is_int else (int(round(m.x * scale)), int(round(m.y * scale)))
    return (m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
            m.param4, x, y, m.z)
