"""The Commander's missions, as pure logic (no sockets, clocks or files): the items
MAVSDK's Mission plugin and QGroundControl's planner write, flown as PX4 flies them.

* navigation items: NAV_TAKEOFF (22), NAV_WAYPOINT (16; param1 hold s, param2
  acceptance radius), NAV_LOITER_TIME (19), NAV_DELAY (93; param1 s, at the position
  reached), NAV_LAND (21; param2 = 2 on the rover), NAV_RETURN_TO_LAUNCH (20);
* items done at once, in order, before the next navigation item: DO_CHANGE_SPEED (178;
  param1 0/1 horizontal, 2/3 vertical, param2 m/s, -1 no change, -2 the default: the
  mission's cruise speed, within REF_VXY_MAX / REF_VZ_MAX), DO_JUMP (177; param1 the
  item, param2 the repeats, -1 for ever), CONDITION_YAW (115; param1 deg, param3 -1
  counter-clockwise, param4 1 relative), DO_SET_ROI_LOCATION (195) and DO_SET_ROI (201,
  mode 3: the nose points at it), DO_SET_ROI_NONE (197);
* camera and gimbal items (``NOTHING_TO_DO``): accepted, and the vehicle says there is
  nothing to do (it has neither).

``MissionFlight`` is mixed into ``commander.Commander``, which holds the state
(mission, mission_seq, mission_t0, mission_reached, mstate, hold_ned, guidance) and the
moves (``_enter``, ``_say``, ``_hold``, ``_precland``, ``_land_here``, ``_rtl``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from sitl_vehicle.core.geometry import norm, wrap_pi
from sitl_vehicle.core.modes import FlightMode, LandedState

MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_RTL = 16, 19, 20
MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_DELAY = 21, 22, 93
MAV_CMD_CONDITION_YAW, MAV_CMD_DO_JUMP, MAV_CMD_DO_CHANGE_SPEED = 115, 177, 178
ROI_LOCATION, ROI_WPNEXT_OFFSET, ROI_NONE, DO_SET_ROI = 195, 196, 197, 201
NAV_COMMANDS = {MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_RTL,
                MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_DELAY}
NOTHING_TO_DO = {                  # camera and gimbal: accepted, nothing to do here
    202: "DO_DIGICAM_CONFIGURE", 203: "DO_DIGICAM_CONTROL", 204: "DO_MOUNT_CONFIGURE",
    205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST", 214: "DO_SET_CAM_TRIGG_INTERVAL",
    530: "SET_CAMERA_MODE", 531: "SET_CAMERA_ZOOM", 532: "SET_CAMERA_FOCUS",
    1000: "DO_GIMBAL_MANAGER_PITCHYAW", 1001: "DO_GIMBAL_MANAGER_CONFIGURE",
    2000: "IMAGE_START_CAPTURE", 2001: "IMAGE_STOP_CAPTURE", 2003: "DO_TRIGGER_CONTROL",
    2500: "VIDEO_START_CAPTURE", 2501: "VIDEO_STOP_CAPTURE"}
DO_COMMANDS = {MAV_CMD_CONDITION_YAW, MAV_CMD_DO_JUMP, MAV_CMD_DO_CHANGE_SPEED, ROI_LOCATION,
               ROI_WPNEXT_OFFSET, ROI_NONE, DO_SET_ROI}
MISSION_COMMANDS = NAV_COMMANDS | DO_COMMANDS | set(NOTHING_TO_DO)
ROI_MIN_M = 0.3                    # nearer than this (horizontally) the heading is kept


@dataclass
class MissionItem:
    seq: int
    command: int                 # MAV_CMD
    p_ned: tuple[float, float, float] | None
    param1: float = 0.0
    param2: float = 0.0
    frame: int = 1
    raw: tuple = ()              # the MISSION_ITEM_INT fields, for download
    param3: float = 0.0
    param4: float = 0.0


@dataclass
class MissionState:
    """What the items done at once set for the rest of the mission."""
    speed_xy: float | None = None        # DO_CHANGE_SPEED; None: REF_VXY_MAX
    speed_z: float | None = None
    yaw: float = 0.0                     # CONDITION_YAW (rad, NED), else psi_r = 0
    roi: tuple | None = None             # DO_SET_ROI: the nose points at it
    jumps: dict = field(default_factory=dict)    # DO_JUMP item: jumps done


class MissionFlight:
    def set_mission(self, items: list[MissionItem]) -> None:
        self.mission = items
        self.mission_seq = 0
        self.mission_t0 = None
        self.mission_reached = []
        self.mstate = MissionState()

    def _mission_next(self, inp) -> None:
        self.mission_reached.append(self.mission_seq)
        self._say(f"mission item {self.mission_seq} reached")
        self.mission_seq += 1
        self.mission_t0 = None
        if self.mission_seq >= len(self.mission):
            self._say("mission complete")
            self._enter(inp, FlightMode.AUTO_LOITER, "mission complete", hold=self.hold_ned)

    def _mission(self, inp):
        g = self.guidance
        vxy, vz = g.max_speed_mps[0], g.max_speed_mps[2]
        for _ in range(len(self.mission) + 1):    # the items done at once, bounded
            if self.mission_seq >= len(self.mission) or \
                    self.mission[self.mission_seq].command in NAV_COMMANDS:
                break
            self._mission_do(inp, self.mission[self.mission_seq])
        else:
            self._enter(inp, FlightMode.AUTO_LOITER, "mission: DO_JUMP loops without a "
                        "navigation item: holding")
            return self._hold(self.hold_ned, vxy, vz)
        if self.mission_seq >= len(self.mission):
            if self.mode is FlightMode.AUTO_MISSION:
                self._enter(inp, FlightMode.AUTO_LOITER, "mission complete")
            return self._hold(self.hold_ned, vxy, vz)
        it = self.mission[self.mission_seq]
        if self.mission_t0 is None:
            out = self._mission_begin(inp, it, vxy, vz)
            if out is not None:
                return out
        err = norm(inp.p_ned - self.hold_ned)
        if self.landed is LandedState.TAKEOFF and inp.p_ned[2] < -0.3:
            self.landed = LandedState.IN_AIR
        if it.command == MAV_CMD_NAV_TAKEOFF:
            if abs(inp.p_ned[2] - self.hold_ned[2]) < 0.1:
                self._mission_next(inp)
        elif it.command == MAV_CMD_NAV_WAYPOINT:
            if err < max(0.1, it.param2 if it.param2 > 0 else 0.1):
                hold = it.param1 if it.param1 > 0 else 0.0
                if inp.t_s - self.mission_t0 >= hold:
                    self._mission_next(inp)
            else:
                self.mission_t0 = inp.t_s
        elif it.command in (MAV_CMD_NAV_LOITER_TIME, MAV_CMD_NAV_DELAY):
            if inp.t_s - self.mission_t0 >= max(0.0, it.param1):
                self._mission_next(inp)
        ms = self.mstate
        gd = self._hold(self.hold_ned, ms.speed_xy or vxy, ms.speed_z or vz)
        if self.mode is not FlightMode.AUTO_MISSION:
            return gd
        return replace(gd, yaw=self._mission_yaw(inp))

    def _mission_begin(self, inp, it, vxy: float, vz: float):
        """A navigation item's first tick: its target; the guidance when it hands over
        to a mode of its own (landing, return), else None."""
        self.mission_t0 = inp.t_s
        if it.command == MAV_CMD_NAV_TAKEOFF:
            h = it.p_ned and -it.p_ned[2]
            h = h if h and h > 0.2 else self.settings.takeoff_alt_m
            self.hold_ned = inp.p_ned.copy()
            self.hold_ned[2] = -h
            if not self.in_air:
                self.landed = LandedState.TAKEOFF
        elif it.command == MAV_CMD_NAV_WAYPOINT and it.p_ned is not None:
            self.hold_ned = np.array(it.p_ned, float)
            if not self.in_air and self.hold_ned[2] < -0.3:
                self.landed = LandedState.TAKEOFF     # PX4 climbs to a first waypoint
        elif it.command == MAV_CMD_NAV_LOITER_TIME:
            self.hold_ned = np.array(it.p_ned, float) if it.p_ned is not None \
                else inp.p_ned.copy()
        elif it.command == MAV_CMD_NAV_LAND:
            if int(it.param2) == 2:
                late = inp.landing_envelope or self._landing_latency_problem(inp)
                if late is not None:      # as the command is refused: hold, say why
                    self._enter(inp, FlightMode.AUTO_LOITER,
                                f"mission: landing on the rover refused: {late}")
                    return self._hold(self.hold_ned, vxy, vz)
                self.mission_reached.append(self.mission_seq)
                self._enter(inp, FlightMode.AUTO_PRECLAND, "mission: land on the rover")
                return self._precland(inp, vxy, vz)
            self.mission_reached.append(self.mission_seq)
            self._enter(inp, FlightMode.AUTO_LAND, "mission: land")
            self.hold_ned[0:2] = (it.p_ned[0:2] if it.p_ned is not None
                                  else inp.p_ned[0:2])
            return self._land_here(inp, vxy)
        elif it.command == MAV_CMD_NAV_RTL:
            self.mission_reached.append(self.mission_seq)
            self._enter(inp, FlightMode.AUTO_RTL, "mission: return")
            return self._rtl(inp, vxy, vz)
        return None

    def _mission_yaw(self, inp) -> float:
        ms = self.mstate
        if ms.roi is not None:
            d = np.asarray(ms.roi[0:2], float) - inp.p_ned[0:2]
            if math.hypot(d[0], d[1]) > ROI_MIN_M:
                ms.yaw = math.atan2(d[1], d[0])
        return ms.yaw

    def _mission_do(self, inp, it) -> None:
        """An item done at once: then the next (a jump: its target)."""
        ms, c, g = self.mstate, it.command, self.guidance
        if c == MAV_CMD_DO_CHANGE_SPEED:
            vertical = int(it.param1) in (2, 3)
            lim = g.max_speed_mps[2 if vertical else 0]
            v = it.param2
            if v == -2:
                ms.speed_z, ms.speed_xy = (None, ms.speed_xy) if vertical else (ms.speed_z, None)
                self._say("mission: speed back to the default")
            elif v > 0:
                s = min(v, lim)
                if vertical:
                    ms.speed_z = s
                else:
                    ms.speed_xy = s
                self._say(f"mission: {'vertical' if vertical else 'cruise'} speed {s:.2f} "
                          "m/s" + (f" (limited by {'REF_VZ_MAX' if vertical else 'REF_VXY_MAX'}"
                                   f" {lim:g})" if v > lim else ""))
            elif v != -1:
                self._say(f"mission item {it.seq}: DO_CHANGE_SPEED {v:g} m/s ignored")
        elif c == MAV_CMD_DO_JUMP:
            target, repeat = int(it.param1), int(it.param2)
            done = ms.jumps.get(it.seq, 0)
            if 0 <= target < len(self.mission) and (repeat < 0 or done < repeat):
                ms.jumps[it.seq] = done + 1
                self._say(f"mission: jump to item {target} ({done + 1} of "
                          f"{repeat if repeat >= 0 else 'for ever'})")
                self.mission_seq, self.mission_t0 = target, None
                return
        elif c == MAV_CMD_CONDITION_YAW:
            a = math.radians(it.param1) if math.isfinite(it.param1) else 0.0
            ms.roi = None
            ms.yaw = wrap_pi(ms.yaw + (-a if it.param3 < 0 else a) if it.param4 == 1 else a)
            self._say(f"mission: heading {math.degrees(ms.yaw):.0f} deg")
        elif c in (ROI_LOCATION, DO_SET_ROI) and (c == ROI_LOCATION or int(it.param1) == 3):
            if it.p_ned is not None:
                ms.roi = tuple(it.p_ned)
                self._say(f"mission: nose toward [{it.p_ned[0]:.2f}, {it.p_ned[1]:.2f}] m")
        elif c == ROI_NONE or (c == DO_SET_ROI and int(it.param1) == 0):
            ms.roi = None
        elif c in NOTHING_TO_DO or c in (ROI_WPNEXT_OFFSET, DO_SET_ROI):
            what = NOTHING_TO_DO.get(c, f"region of interest {c} mode {it.param1:g}")
            self._say(f"mission item {it.seq}: {what}: no camera or gimbal here, nothing "
                      "to do" if c in NOTHING_TO_DO else f"mission item {it.seq}: {what}: "
                      "nothing to do")
        self.mission_reached.append(self.mission_seq)
        self.mission_seq += 1
        self.mission_t0 = None
