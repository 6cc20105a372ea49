"""The rover's MAVLink face (MAV_TYPE_GROUND_ROVER): its modes, its commands, its
telemetry messages, beside the drone's server (server.py).

Modes (PX4 custom-mode encoding, :data:`ROVER_MODES`): MANUAL (1, 0) driven by
MANUAL_CONTROL (x: north, y: east, +-1000 = full speed), AUTO (4, 4) runs the scripted
path, HOLD (4, 3) stops. Commands: MAV_CMD_DO_SET_MODE, our :data:`CMD_SET_PATH`,
MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_INJECT_FAILURE (its motion capture) and
MAV_CMD_REQUEST_MESSAGE (:data:`REQUESTABLE`). It keeps no mission or fence plan.

The server talks to the rover process (``edge``, processes/rover.py) through a small
interface: its state ``t``, ``p``, ``v``, ``yaw``, ``mode``, ``armed``, ``emulator``
(the motion-capture emulator, whose ``faults`` an injection replaces), ``rng``, and
``drive(vn, ve)``, ``set_mode(name)``, ``set_path(path)``, ``say(text, severity)``,
``send_all(msg)``.
"""
from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.config import RoverParams, RoverSitlConfig
from sitl_vehicle.mavlink.geodesy import local_to_global
from sitl_vehicle.core.modes import ROVER_MODES
from sitl_vehicle.mavlink.px4 import command_params
from sitl_vehicle.world.failures import UNIT_VIO, inject_mocap
from sitl_vehicle.world.path_codes import CMD_SET_PATH  # noqa: F401 (re-exported)
from sitl_vehicle.world.rover import CODES, EXTERNAL, make_path

PATH_CODES = {code: name for name, code in CODES.items() if code != EXTERNAL}
MISSION_REQUESTS = ("MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL")
MANUAL_FULL_SCALE = 1000  # MANUAL_CONTROL x, y at full speed
# the messages MAV_CMD_REQUEST_MESSAGE accepts, by id: the ones the rover sends
REQUESTABLE = {M.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat",
               M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned",
               M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int"}
DEFAULT_PATH_SIZE_M = 1.2


def path_params(name: str, speed: float, size: float, platform_z: float, half: float,
                heading_deg: float = 0.0) -> RoverParams:
    """A scripted path by name with a mean speed (m/s) and a size (m)."""
    speed = max(speed, 0.01)
    shape = {"paper": {}, "static": {"position_ned_m": (0.0, 0.0)},
             "line": {"start_ned_m": (0.0, 0.0), "heading_deg": heading_deg,
                      "speed_mps": speed},
             "circle": {"center_ned_m": (0.0, 0.0), "radius_m": size,
                        "period_s": 2 * math.pi * size / speed},
             # a Gerono eight of half-width A is about 6.1 A long
             "figure8": {"center_ned_m": (0.0, 0.0), "size_m": size,
                         "period_s": 6.1 * size / speed},
             "random": {"center_ned_m": (0.0, 0.0), "extent_m": size, "speed_mps": speed}}[name]
    return RoverParams(name, platform_z, half, shape)


class RoverServer:
    def __init__(self, edge, cfg: RoverSitlConfig):
        self.edge, self.cfg = edge, cfg

    def handle(self, msg, link, addr) -> None:
        try:
            typ = msg.get_type()
            if typ == "MANUAL_CONTROL":
                if msg.target in (0, self.cfg.system_id):
                    s = self.cfg.max_speed_mps / MANUAL_FULL_SCALE
                    x = max(-MANUAL_FULL_SCALE, min(MANUAL_FULL_SCALE, msg.x))
                    y = max(-MANUAL_FULL_SCALE, min(MANUAL_FULL_SCALE, msg.y))
                    self.edge.drive(x * s, y * s)
            elif typ in ("COMMAND_LONG", "COMMAND_INT"):
                if msg.target_system in (0, self.cfg.system_id):
                    self._command(msg, link, addr)
            elif typ in MISSION_REQUESTS and msg.target_system == self.cfg.system_id:
                self._mission(msg, link, addr)
        except Exception as e:      # a bad message never takes the rover down
            self.edge.say(f"rejected {msg.get_type()}: {e}"[:150])

    def _mission(self, msg, link, addr) -> None:
        """The rover drives its scenario path and keeps no plan: a download finds an
        empty one, and an upload or a clear is refused at once (MAV_MISSION_UNSUPPORTED)
        rather than left to the client's timeout."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mt = getattr(msg, "mission_type", 0)
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.send(M.MAVLink_mission_count_message(*src, 0, mt), addr)
            return
        link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_UNSUPPORTED, mt), addr)
        self.edge.say("rover: no mission or fence plans (it drives its path; see gcs rover)",
                      "warning")

    def _command(self, msg, link, addr) -> None:
        edge = self.edge
        res = M.MAV_RESULT_UNSUPPORTED
        if msg.command == M.MAV_CMD_DO_SET_MODE:
            want = (int(msg.param2), int(msg.param3)) if math.isfinite(msg.param2) and \
                math.isfinite(msg.param3) else None
            name = next((n for n, v in ROVER_MODES.items() if v == want), None)
            if name is None:
                res = M.MAV_RESULT_DENIED
                edge.say(f"rover: unknown mode {want}")
            else:
                res = M.MAV_RESULT_ACCEPTED
                if name != edge.mode:
                    edge.set_mode(name)
                    edge.say(f"rover mode {name}")
                    edge.send_all(self.msg_heartbeat())
        elif msg.command == CMD_SET_PATH:
            code = int(msg.param1) if math.isfinite(msg.param1) else -1
            if code not in PATH_CODES or not (math.isfinite(msg.param2) and msg.param2 > 0):
                res = M.MAV_RESULT_DENIED
                edge.say("rover: set path needs param1 in 0-5 and param2 (speed) > 0")
            else:
                size = msg.param3 if math.isfinite(msg.param3) and msg.param3 > 0 else \
                    DEFAULT_PATH_SIZE_M
                rp = path_params(PATH_CODES[code], msg.param2, size, self.cfg.platform_z_m,
                                 self.cfg.path.platform_half_size_m,
                                 msg.param4 if math.isfinite(msg.param4) else 0.0)
                edge.set_path(make_path(rp, edge.rng))
                res = M.MAV_RESULT_ACCEPTED
                edge.say(f"rover path {PATH_CODES[code]} at {msg.param2:.2f} m/s")
                edge.send_all(self.msg_heartbeat())
        elif msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            edge.armed = msg.param1 == 1
            res = M.MAV_RESULT_ACCEPTED
        elif msg.command == M.MAV_CMD_INJECT_FAILURE:
            res = self._inject_failure(msg)
        elif msg.command == M.MAV_CMD_REQUEST_MESSAGE:
            res = M.MAV_RESULT_ACCEPTED if int(msg.param1) in REQUESTABLE else \
                M.MAV_RESULT_UNSUPPORTED
            if int(msg.param1) == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                link.send(self.msg_local_position_ned(), addr)
        link.send(M.MAVLink_command_ack_message(msg.command, res, 0, 0, msg.get_srcSystem(),
                                                msg.get_srcComponent()), addr)

    def _inject_failure(self, msg) -> int:
        """MAV_CMD_INJECT_FAILURE: the rover's motion capture (world/failures.py)."""
        edge = self.edge
        p = [float(v) for v in command_params(msg)]
        if not self.cfg.failure_injection:
            edge.say("rover: failure injection is off (rover.failure_injection)")
            return M.MAV_RESULT_DENIED
        if p[0] != UNIT_VIO:
            edge.say(f"rover: inject failure: unit {p[0]:g} not simulated (6 motion capture)")
            return M.MAV_RESULT_UNSUPPORTED
        faults, res, text = inject_mocap(edge.emulator.faults, self.cfg.mocap, edge.t, p)
        if int(res) == M.MAV_RESULT_ACCEPTED:
            edge.emulator.faults = faults
            text = f"failure injected: {text}"
        edge.say(f"rover: {text}")
        return int(res)

    # ------------------------------------------------------------------ telemetry
    def message(self, name: str):
        """The telemetry message ``name`` (a key of the rover's [rates] table)."""
        return getattr(self, f"msg_{name}")()

    def msg_heartbeat(self):
        main, sub = ROVER_MODES[self.edge.mode]
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            M.MAV_MODE_FLAG_SAFETY_ARMED if self.edge.armed else 0)
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_PX4, base,
                                           main << 16 | sub << 24, M.MAV_STATE_ACTIVE, 3)

    def msg_local_position_ned(self):
        e = self.edge
        return M.MAVLink_local_position_ned_message(int(e.t * 1000), *map(float, e.p),
                                                    *map(float, e.v))

    def msg_global_position_int(self):
        e = self.edge
        lat, lon, alt = local_to_global(self.cfg.origin, e.p)
        return M.MAVLink_global_position_int_message(
            int(e.t * 1000), int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
            int(-e.p[2] * 1000), int(e.v[0] * 100), int(e.v[1] * 100), 0,
            int(math.degrees(e.yaw) % 360 * 100))
