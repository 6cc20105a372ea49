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
from sitl_vehicle.core.offboard import Setpoint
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
    if c == M.MAV_CMD_DO_LAND_START:
        # MAVProxy's `land`: the start of a mission's landing sequence; a multirotor
        # without one lands where it is (as QGroundControl's Land)
        return CoreCommand("land", (False,))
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
        local = is_int and msg.frame in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)
        if not local and target[2] > -0.1:       # a global altitude at or below home
            return Refused(MavResult.DENIED, f"reposition refused: altitude "
                           f"{origin.alt_m - target[2]:.2f} m AMSL is at or below the ground "
                           f"(home {origin.alt_m:.2f} m AMSL)")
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
    if cmd == M.MAV_CMD_NAV_DELAY and not m.param1 >= 0:
        raise ValueError("NAV_DELAY until a time of day (param1 -1): the vehicle has no "
                         "clock of day; give the delay in seconds")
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
    return MissionItem(m.seq, cmd, p, float(m.param1), float(m.param2), frame, item_raw(m),
                       float(m.param3), float(m.param4))


def item_raw(m) -> tuple:
    """The MISSION_ITEM_INT fields of a MISSION_ITEM(_INT), for download: x, y as
    integers, 1e7 deg in a global frame, 1e4 m in the local one."""
    is_int = m.get_type() == "MISSION_ITEM_INT"
    scale = 1e7 if m.frame in GLOBAL_FRAMES else 1e4
    x, y = (int(m.x), int(m.y)) if is_int else (int(round(m.x * scale)), int(round(m.y * scale)))
    return (m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
            m.param4, x, y, m.z)


# SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT: the frames we take (PX4's), the mask's bits
SETPOINT_FRAMES = {M.MAV_FRAME_LOCAL_NED: "LOCAL_NED", M.MAV_FRAME_LOCAL_OFFSET_NED:
                   "LOCAL_OFFSET_NED", M.MAV_FRAME_BODY_NED: "BODY_NED",
                   M.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED"}
GLOBAL_SETPOINT_FRAMES = {M.MAV_FRAME_GLOBAL_INT: "GLOBAL_INT", M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
                          "GLOBAL_RELATIVE_ALT_INT", M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
                          "GLOBAL_TERRAIN_ALT_INT"}
MASK_FORCE, MASK_YAW, MASK_YAW_RATE = 512, 1024, 2048


def _setpoint_fields(msg, frames: dict, pos_names) -> tuple | Refused:
    """The type mask applied: (position, velocity, acceleration, yaw, yaw rate) with
    NaN for what it ignores; or why the setpoint is refused."""
    mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
    if frame not in frames:
        return Refused(MavResult.UNSUPPORTED, f"offboard setpoint: frame {frame} not supported "
                       f"({', '.join(frames.values())})")
    if mask & MASK_FORCE:
        return Refused(MavResult.UNSUPPORTED, "offboard setpoint: force setpoints (type mask "
                       "bit 9) are not supported")

    def group(names, bit0):
        return [math.nan if mask & (bit0 << i) else float(getattr(msg, n))
                for i, n in enumerate(names)]
    p, v, a = group(pos_names, 1), group(("vx", "vy", "vz"), 8), group(("afx", "afy", "afz"), 64)
    yaw = math.nan if mask & MASK_YAW else float(msg.yaw)
    yaw_rate = math.nan if mask & MASK_YAW_RATE else float(msg.yaw_rate)
    if any(math.isinf(x) for x in (*p, *v, *a, yaw, yaw_rate)):
        return Refused(MavResult.DENIED, "offboard setpoint: infinite value")
    return p, v, a, yaw, yaw_rate


def _setpoint(p, v, a, yaw, yaw_rate) -> Setpoint | Refused:
    sp = Setpoint(tuple(p), tuple(v), tuple(a), yaw, yaw_rate)
    if sp.empty:
        return Refused(MavResult.DENIED, "offboard setpoint: the type mask ignores every "
                       "position, velocity and acceleration")
    return sp


def decode_setpoint(msg, p_ned: np.ndarray, yaw_rad: float) -> Setpoint | Refused:
    """A SET_POSITION_TARGET_LOCAL_NED as an absolute NED setpoint (offboard.Setpoint),
    PX4's way: a field the type mask ignores (bit set), or a NaN, sets nothing on its
    axis. LOCAL_NED is absolute; LOCAL_OFFSET_NED's position is relative to the drone;
    BODY_NED and BODY_OFFSET_NED are relative to the drone and turned by its yaw
    (velocity and acceleration too). Refused: another frame, force setpoints, infinite
    values, nothing set."""
    fields = _setpoint_fields(msg, SETPOINT_FRAMES, "xyz")
    if isinstance(fields, Refused):
        return fields
    p, v, a, yaw, yaw_rate = fields
    frame = int(msg.coordinate_frame)
    if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        p, v, a = ([c * g[0] - s * g[1], s * g[0] + c * g[1], g[2]] for g in (p, v, a))
    if frame != M.MAV_FRAME_LOCAL_NED:
        p = [p[i] + float(p_ned[i]) for i in range(3)]
    return _setpoint(p, v, a, yaw, yaw_rate)


def decode_setpoint_global(msg, origin) -> Setpoint | Refused:
    """A SET_POSITION_TARGET_GLOBAL_INT (MAVSDK's set_position_global) as an absolute NED
    setpoint: lat/lon in 1e-7 deg, the altitude AMSL (GLOBAL_INT) or above home
    (RELATIVE_ALT, and TERRAIN_ALT over this flat world); velocity and acceleration NED."""
    fields = _setpoint_fields(msg, GLOBAL_SETPOINT_FRAMES, ("lat_int", "lon_int", "alt"))
    if isinstance(fields, Refused):
        return fields
    (lat, lon, alt), v, a, yaw, yaw_rate = fields
    if int(msg.coordinate_frame) != M.MAV_FRAME_GLOBAL_INT:
        alt += origin.alt_m
    p = global_to_local(origin, lat / 1e7, lon / 1e7, alt)      # NaN stays on its axis
    return _setpoint(p.tolist(), v, a, yaw, yaw_rate)
