"""The drone's MAVLink server: what PX4's mavlink module answers. Motion capture
(ODOMETRY, ATT_POS_MOCAP, VISION_POSITION_ESTIMATE) and the rover (LANDING_TARGET) go
to the flight core's tracks; commands are decoded (decode.py) and handed to the
flight core or answered here (streams, messages, parameter storage, failure
injection); parameters and missions follow the MAVLink protocols (params_proto.py,
missions.py); FTP is answered at once (px4.ftp_reply).

The server talks to the process (``edge``) through a small interface: ``core``
(the FlightCore), ``telemetry``, ``say(text, severity)``, ``send_all(msg)``,
``now_vehicle_s()``, ``inject_failure(p)``, ``on_marker(k)`` (lockstep, sync.py),
``gcs_heard_wall`` and ``params_file``.
"""
from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as M

from sitl_vehicle.core.modes import MavResult
from sitl_vehicle.histogram import LogHistogram
from sitl_vehicle.mavlink.decode import (CoreCommand, Refused, decode_command, decode_setpoint,
                                        decode_setpoint_global)
from sitl_vehicle.mavlink.missions import MissionServer
from sitl_vehicle.mavlink.params_proto import ParamServer
from sitl_vehicle.mavlink.px4 import command_params, ftp_reply
from sitl_vehicle.mavlink.telemetry import ID_TO_STREAM
from sitl_vehicle.params import ParamError
from sitl_vehicle.sync import MARKER_NAME

SETPOINT_WARN_S = 5.0
MOCAP_TIME_FIELD = {"ODOMETRY": "time_usec", "ATT_POS_MOCAP": "time_usec",
                    "VISION_POSITION_ESTIMATE": "usec"}


class DroneServer:
    def __init__(self, edge, cfg):
        self.edge, self.cfg = edge, cfg
        self.core = edge.core
        self.params = ParamServer(edge, cfg.system_id)
        self.missions = MissionServer(edge, cfg)
        # capture to arrival and to use (vehicle s): fixed-size, however long the flight
        self.mocap_latency = LogHistogram(1e-6, 100.0, 1e-3, columns=2)
        self.rejected_decode = 0        # mocap/rover samples refused before the core
        self._setpoint_warned = -math.inf

    def handle(self, msg, link, addr) -> None:
        try:
            self._handle(msg, link, addr)
        except Exception as e:      # a bad message never takes the vehicle down
            self.edge.say(f"rejected {msg.get_type()}: {type(e).__name__}: {e}"[:200], "warning")

    def _ours(self, msg) -> bool:
        return getattr(msg, "target_system", 0) in (0, self.cfg.system_id)

    def _handle(self, msg, link, addr) -> None:
        typ = msg.get_type()
        if typ == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self.core.gcs_heartbeat()
                self.edge.gcs_heard_wall = time.monotonic()
        elif typ == "NAMED_VALUE_INT":
            name = msg.name if isinstance(msg.name, str) else msg.name.decode("ascii", "replace")
            if name.rstrip("\x00") == MARKER_NAME:     # a lockstep marker (sync.py)
                self.edge.on_marker(int(msg.value), "bridge" if link.name == "bridge" else "gcs")
        elif typ in MOCAP_TIME_FIELD:
            self._mocap_in(msg)
        elif typ == "LANDING_TARGET":
            self._rover_in(msg)
        elif typ in ("COMMAND_LONG", "COMMAND_INT"):
            if self._ours(msg):
                self._command(msg, link, addr)
        elif typ in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            if self._ours(msg):
                self._setpoint(msg)
        elif typ == "SET_MODE":
            if self._ours(msg):
                self._set_mode(msg, link, addr)
        elif typ in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if self._ours(msg):
                self.params.handle(msg, link, addr)
        elif typ.startswith("MISSION_"):
            if self._ours(msg):
                self.missions.handle(msg, link, addr)
        elif typ == "TIMESYNC":
            if msg.tc1 == 0:
                # answered on the vehicle's own clock, as PX4 answers on its boot time:
                # a source synced by it stamps its poses on our clock, and its latency is
                # measured (EHGO_EV_SYNC); the wall clock put it 1.8e9 s off. Never
                # tc1 = 0, which is a request, not an answer (at vehicle time 0 the peer
                # read it as one and never had its answer): PX4's boot time is never 0
                link.send(M.MAVLink_timesync_message(
                    max(1, int(round(self.edge.now_vehicle_s() * 1e9))), msg.ts1), addr)
        elif typ == "FILE_TRANSFER_PROTOCOL":
            if msg.target_system in (0, self.cfg.system_id):
                reply = ftp_reply(bytes(msg.payload))
                if reply is not None:
                    link.send(M.MAVLink_file_transfer_protocol_message(
                        0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)), addr)

    # ------------------------------------------------------------------ samples
    def _mocap_in(self, msg) -> None:
        typ = msg.get_type()
        if typ == "ODOMETRY" and msg.frame_id not in (M.MAV_FRAME_LOCAL_NED,
                                                      M.MAV_FRAME_LOCAL_FRD):
            self.rejected_decode += 1
            return
        p = np.array([msg.x, msg.y, msg.z], float)
        if not np.all(np.isfinite(p)) or np.any(np.abs(p) > 1e4):
            self.rejected_decode += 1
            return
        tc = getattr(msg, MOCAP_TIME_FIELD[typ], 0)
        now = self.edge.now_vehicle_s()
        verdict = self.core.mocap_in(p, tc / 1e6 if tc else None, now)
        if verdict == "ok" and tc:
            # capture (our own world's clock) to arrival, and to the tick that uses it
            self.mocap_latency.add(now - tc / 1e6, self.core.tick * self.core.dt - tc / 1e6)

    def _rover_in(self, msg) -> None:
        if msg.position_valid != 1 or msg.frame != M.MAV_FRAME_LOCAL_NED:
            return
        p = np.array([msg.x, msg.y, msg.z], float)
        if not (np.all(np.isfinite(p)) and np.all(np.abs(p) < 1e4)):
            self.rejected_decode += 1
            return
        tc = msg.time_usec / 1e6 if msg.time_usec else None
        self.core.rover_in(p, tc, self.edge.now_vehicle_s())

    # ------------------------------------------------------------------ offboard
    def _setpoint(self, msg) -> None:
        """An offboard setpoint into the core; a bad one is dropped with a warning (at
        most one each SETPOINT_WARN_S: a stream runs at 20 Hz or more)."""
        core = self.core
        if core.inputs is None:
            return
        if msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            sp = decode_setpoint_global(msg, self.cfg.origin)
        else:
            sp = decode_setpoint(msg, core.inputs.p_ned, float(core.eul_meas[2]))
        if isinstance(sp, Refused):
            now = time.monotonic()
            if now - self._setpoint_warned > SETPOINT_WARN_S:
                self._setpoint_warned = now
                self.edge.say(sp.text + " (ignored)", "warning")
            return
        core.offboard_setpoint(sp)

    def _set_mode(self, msg, link, addr) -> None:
        """SET_MODE (the message), answered as PX4 does: as DO_SET_MODE, with its ACK."""
        cmd = M.MAVLink_command_long_message(msg.target_system, 0, M.MAV_CMD_DO_SET_MODE, 0,
                                             msg.base_mode, (msg.custom_mode >> 16) & 0xFF,
                                             (msg.custom_mode >> 24) & 0xFF, 0, 0, 0, 0)
        cmd._header.srcSystem, cmd._header.srcComponent = msg.get_srcSystem(), \
            msg.get_srcComponent()
        self._command(cmd, link, addr)

    # ------------------------------------------------------------------ commands
    def ack(self, link, addr, msg, result: MavResult, text: str = "") -> None:
        # the reason first, so a client that stops reading at the ACK has it already
        if text and result is not MavResult.ACCEPTED:
            self.edge.say(text, "warning")
        link.send(M.MAVLink_command_ack_message(msg.command, int(result), 0, 0,
                                                msg.get_srcSystem(), msg.get_srcComponent()),
                  addr)

    def _command(self, msg, link, addr) -> None:
        core = self.core
        if core.inputs is None:
            self.ack(link, addr, msg, MavResult.TEMPORARILY_REJECTED, "vehicle starting")
            return
        decoded = decode_command(msg, core.inputs.p_ned, self.cfg.origin)
        if isinstance(decoded, Refused):
            res, text = decoded.result, decoded.text
        elif isinstance(decoded, CoreCommand):
            res, text = core.command(decoded.name, *decoded.args)
        else:
            res, text = self._edge_command(msg, command_params(msg), link, addr)
        self.ack(link, addr, msg, res, text)

    def _edge_command(self, msg, p, link, addr) -> tuple[MavResult, str]:
        c = msg.command
        tel = self.edge.telemetry
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return tel.set_interval(p)
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p, link, addr)
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            link.send(tel.msg_autopilot_version(), addr)
            return MavResult.ACCEPTED, ""
        if c == M.MAV_CMD_GET_HOME_POSITION:
            link.send(tel.msg_home(), addr)
            return MavResult.ACCEPTED, ""
        if c == M.MAV_CMD_PREFLIGHT_STORAGE:
            return self._storage(p)
        if c == M.MAV_CMD_INJECT_FAILURE:
            return self.edge.inject_failure(p)
        return MavResult.UNSUPPORTED, f"command {c} is not supported"

    def _request_message(self, p, link, addr) -> tuple[MavResult, str]:
        if not math.isfinite(p[0]):
            return MavResult.DENIED, "request message: id is not a number"
        mid = int(p[0])
        tel = self.edge.telemetry
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            link.send(tel.msg_autopilot_version(), addr)
        elif mid in ID_TO_STREAM:
            m = tel.stream_msg(ID_TO_STREAM[mid])
            for one in (m if isinstance(m, list) else [m]):
                link.send(one, addr)
        else:
            return MavResult.UNSUPPORTED, f"request message: {mid} not available"
        return MavResult.ACCEPTED, ""

    def _storage(self, p) -> tuple[MavResult, str]:
        path, store = self.edge.params_file, self.core.params
        try:
            if p[0] == 0:
                if not path.exists():
                    return MavResult.FAILED, f"no parameter file {path}"
                changed = store.load(path)
                # through the core, so a recording of its inputs has them
                self.core.set_params({n: store.values[n] for n in changed})
                self.edge.say(f"parameters loaded from {path} ({len(changed)} changed)")
                return MavResult.ACCEPTED, ""
            if p[0] == 1:
                store.save(path)
                self.edge.say(f"parameters saved to {path}")
                return MavResult.ACCEPTED, ""
        except (ParamError, OSError) as e:
            return MavResult.FAILED, f"parameter storage: {e}"
        return MavResult.DENIED, "storage: param1 must be 0 (load) or 1 (save)"
