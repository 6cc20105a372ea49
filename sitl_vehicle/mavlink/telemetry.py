"""The drone's telemetry as PX4 sends it: one encoder per stream (``msg_<stream>``),
read from the flight core's estimates and modes, the world's rotors and battery, and
the process's link counters. The streams and their rates (SET_MESSAGE_INTERVAL) are
kept here too."""
from __future__ import annotations

import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as M

from sitl_vehicle.core.autopilot import D_NSAT
from sitl_vehicle.core.ehgo import PC2, PC3, SIG_PC, SIG_RHO, VARSIGMA
from sitl_vehicle.core.geometry import euler_to_quaternion
from sitl_vehicle.core.modes import FlightMode, MavResult
from sitl_vehicle.mavlink.geodesy import i16, i32, local_to_global

MSG_IDS = {"heartbeat": 0, "sys_status": 1, "system_time": 2, "attitude": 30,
           "attitude_quaternion": 31, "local_position_ned": 32, "global_position_int": 33,
           "vfr_hud": 74, "home_position": 242, "battery_status": 147,
           "extended_sys_state": 245, "mission_current": 42, "ehgo": 250}
ID_TO_STREAM = {v: k for k, v in MSG_IDS.items()}


class DroneTelemetry:
    """``edge`` is the process: its ``links``, ``overruns`` and ``zenoh_decode_errors``."""

    def __init__(self, cfg, core, world, edge):
        self.cfg, self.core, self.world, self.edge = cfg, core, world, edge
        self.streams = {name: (1.0 / r if r > 0 else None) for name, r in cfg.rates.items()}
        self.next_send = {name: 0.0 for name in self.streams}

    def due(self, t: float) -> list:
        """The stream messages due at vehicle time t."""
        out = []
        for name, interval in self.streams.items():
            if interval is None or t + 1e-9 < self.next_send[name]:
                continue
            self.next_send[name] = t + interval
            m = self.stream_msg(name)
            out.extend(m if isinstance(m, list) else [m])
        return out

    def stream_msg(self, name: str):
        return getattr(self, f"msg_{name}")()

    def set_interval(self, p):
        if not math.isfinite(p[0]) or int(p[0]) not in ID_TO_STREAM:
            return MavResult.DENIED, f"message interval: message {p[0]} not streamed here"
        name = ID_TO_STREAM[int(p[0])]
        us = p[1]
        if not math.isfinite(us):
            return MavResult.DENIED, "message interval: interval is not a number"
        if us == -1:
            self.streams[name] = None
        elif us == 0:
            r = self.cfg.rates[name]
            self.streams[name] = 1.0 / r if r > 0 else None
        elif us > 0:
            self.streams[name] = max(us / 1e6, 0.001)
        else:
            return MavResult.DENIED, "message interval: negative interval"
        self.next_send[name] = self.core.t
        return MavResult.ACCEPTED, ""

    def _time_ms(self) -> int:
        return int(self.core.t * 1000) & 0xFFFFFFFF

    def msg_heartbeat(self):
        c = self.core.commander
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | \
            M.MAV_MODE_FLAG_GUIDED_ENABLED
        if c.mode.value[0] == 4:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        if c.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_CRITICAL if c.failsafe else (
            M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_HEXAROTOR, M.MAV_AUTOPILOT_PX4, base,
                                           c.mode.custom_mode, status, 3)

    def _sensor_bits(self):
        S = M
        present = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL |
                   S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE |
                   S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_SENSOR_VISION_POSITION |
                   S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL |
                   S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION |
                   S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL |
                   S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL |
                   S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | S.MAV_SYS_STATUS_GEOFENCE |
                   S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY |
                   S.MAV_SYS_STATUS_PREARM_CHECK)
        health = present
        inp = self.core.inputs
        if not self.core.mocap_ok():
            # the global position is motion capture on the origin: no mocap, no GPS either
            health &= ~(S.MAV_SYS_STATUS_SENSOR_VISION_POSITION | S.MAV_SYS_STATUS_SENSOR_GPS)
        if inp is None or self.core.commander.prearm_failures(inp):
            health &= ~S.MAV_SYS_STATUS_PREARM_CHECK
        if self.core.commander.fence_breached:
            health &= ~S.MAV_SYS_STATUS_GEOFENCE
        return present, health

    def msg_sys_status(self):
        present, health = self._sensor_bits()
        v_mv, i_ca, pct = self.world.battery()
        drop = 0
        return M.MAVLink_sys_status_message(present, present, health, 250, v_mv, i_ca, pct, drop,
                                            sum(ln.rx_errors for ln in self.edge.links),
                                            (self.core.counts['rejected'] + self.edge.server.rejected_decode) & 0xFFFF, self.edge.overruns & 0xFFFF,
                                            0, 0)

    def msg_battery_status(self):
        v_mv, i_ca, pct = self.world.battery()
        cells = [v_mv // 4] * 4 + [65535] * 6
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL,
                                                M.MAV_BATTERY_TYPE_LIPO, 2500, cells, i_ca,
                                                int(self.world.battery_j / 14.8 / 3.6), -1, pct)

    def msg_extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.core.commander.landed))

    def _est(self):
        return self.core.p_hat(), self.core.v_hat()

    def msg_attitude(self):
        e = self.core.eul_meas
        om = self.world.state.rates
        return M.MAVLink_attitude_message(self._time_ms(), e[0], e[1], e[2], om[0], om[1], om[2])

    def msg_attitude_quaternion(self):
        q = euler_to_quaternion(self.core.eul_meas)
        om = self.world.state.rates
        return M.MAVLink_attitude_quaternion_message(self._time_ms(), *map(float, q), om[0],
                                                     om[1], om[2], (0, 0, 0, 0))

    def msg_local_position_ned(self):
        p, v = self._est()
        return M.MAVLink_local_position_ned_message(self._time_ms(), *map(float, p),
                                                    *map(float, v))

    def msg_global_position_int(self):
        p, v = self._est()
        lat, lon, alt = local_to_global(self.cfg.origin, p)
        hdg = int(round(math.degrees(self.core.eul_meas[2]) % 360 * 100)) % 36000
        return M.MAVLink_global_position_int_message(
            self._time_ms(), int(lat * 1e7), int(lon * 1e7), i32(alt * 1000), i32(-p[2] * 1000),
            i16(v[0] * 100), i16(v[1] * 100), i16(v[2] * 100), hdg)

    def msg_home(self):
        o = self.cfg.origin
        return M.MAVLink_home_position_message(int(o.lat_deg * 1e7), int(o.lon_deg * 1e7),
                                               int(o.alt_m * 1000), 0.0, 0.0, 0.0,
                                               (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0,
                                               int(self.core.t * 1e6))

    msg_home_position = msg_home

    def msg_system_time(self):
        return M.MAVLink_system_time_message(int(time.time() * 1e6), self._time_ms())

    def msg_vfr_hud(self):
        p, v = self._est()
        thr = int(100 * np.mean(self.world.state.rotor_speeds)
                  / self.cfg.vehicle.motor_speed_max_radps)
        hdg = int(math.degrees(self.core.eul_meas[2]) % 360)
        return M.MAVLink_vfr_hud_message(0.0, float(np.hypot(v[0], v[1])), hdg, thr,
                                         float(self.cfg.origin.alt_m - p[2]), float(-v[2]))

    def msg_mission_current(self):
        n = len(self.core.commander.mission)
        state = (M.MISSION_STATE_NO_MISSION if n == 0 else
                 M.MISSION_STATE_ACTIVE if self.core.commander.mode is FlightMode.AUTO_MISSION else
                 M.MISSION_STATE_COMPLETE if self.core.commander.mission_seq >= n else
                 M.MISSION_STATE_NOT_STARTED)
        return M.MAVLink_mission_current_message(min(self.core.commander.mission_seq, max(n - 1, 0)), n,
                                                 state, int(self.core.commander.mode is
                                                            FlightMode.AUTO_MISSION))

    def msg_ehgo(self):
        """The EHGO's own estimates as DEBUG_VECT and NAMED_VALUE_FLOAT (README)."""
        c = self.core.autopilot.chi
        us = int(self.core.t * 1e6)
        out = [M.MAVLink_debug_vect_message(b"SIG_RHO", us, *map(float, c[SIG_RHO:SIG_RHO + 3])),
               M.MAVLink_debug_vect_message(b"VSIG_XI", us, *map(float, c[VARSIGMA:VARSIGMA + 3])),
               M.MAVLink_debug_vect_message(b"ROV_VEL", us, *map(float, c[PC2:PC2 + 3])),
               M.MAVLink_debug_vect_message(b"ROV_ACC", us, *map(float, c[PC3:PC3 + 3])),
               M.MAVLink_debug_vect_message(b"ROV_JERK", us, *map(float, c[SIG_PC:SIG_PC + 3]))]
        inp = self.core.inputs
        ms = self._time_ms()
        resid = self.core.residual_m()
        out.append(M.MAVLink_named_value_float_message(ms, b"EHGO_RES", resid))
        out.append(M.MAVLink_named_value_float_message(ms, b"EHGO_SAT",
                                                       float(self.core.autopilot.diag[D_NSAT])))
        if inp is not None:
            out.append(M.MAVLink_named_value_float_message(
                ms, b"MOCAP_AGE", float(min(inp.mocap_age_s, 1e6))))
            out.append(M.MAVLink_named_value_float_message(
                ms, b"ROVER_AGE", float(min(inp.rover_age_s, 1e6))))
        out.append(M.MAVLink_named_value_float_message(ms, b"MOCAP_REJ", float((self.core.counts['rejected'] + self.edge.server.rejected_decode))))
        out.append(M.MAVLink_named_value_float_message(ms, b"ZENOH_BAD",
                                                       float(self.edge.zenoh_decode_errors)))
        if self.cfg.signing_key is not None:
            counts = [ln.signing_counts() for ln in self.edge.links]
            out.append(M.MAVLink_named_value_float_message(
                ms, b"SIGN_OK", float(sum(c["good"] for c in counts))))
            out.append(M.MAVLink_named_value_float_message(
                ms, b"SIGN_REJ", float(sum(c["bad"] + c["rejected"] for c in counts))))
        return out

    def msg_autopilot_version(self):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT |
                M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 |
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        ver = (1 << 24) | (15 << 16) | (0 << 8) | 255     # reported as PX4 1.15.0 release
        return M.MAVLink_autopilot_version_message(caps, ver, ver, 0, 0, bytes(8), bytes(8),
                                                   bytes(8), 0x26AC, 0x0011,
                                                   0xE46F00 + self.cfg.system_id)
