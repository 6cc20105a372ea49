"""Flight modes, arming, failsafes (failsafes.py) and missions: the commander of the
simulated Pixhawk, as pure logic. No sockets, clocks or files: the vehicle process
hands it the time and the estimates each tick and gets back what the reference should
do.

The reference the controller tracks is p_r = p_c1 + o (guidance.py). The commander
chooses the reference system (``ANCHOR``: a fixed point at the origin, so the offset
is an absolute NED setpoint; ``ROVER``: the rover's platform, so the offset is
relative to it) and the offset target with its speed limits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sitl_vehicle.config import GuidanceParams, VehicleSettings
from sitl_vehicle.core.failsafes import Failsafes, outside_fence
from sitl_vehicle.core.mission_flight import (MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TIME,  # noqa: F401
                                              MAV_CMD_NAV_RTL, MAV_CMD_NAV_TAKEOFF,
                                              MAV_CMD_NAV_WAYPOINT, MISSION_COMMANDS,
                                              MissionFlight, MissionItem, MissionState)
from sitl_vehicle.core.geometry import hypot_xy, norm
from sitl_vehicle.core.guidance import LandingPhase, LandingState, landing_start, landing_step
from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult, Motors, RefSource
from sitl_vehicle.core.offboard import OffboardState, offboard_reference


@dataclass(slots=True)
class Inputs:
    """What the commander knows this tick (all from measurements and estimates)."""
    t_s: float
    p_ned: np.ndarray            # drone position estimate (absolute NED)
    v_ned: np.ndarray
    mocap_age_s: float           # since the last accepted motion-capture sample
    rover_p_ned: np.ndarray | None
    rover_v_ned: np.ndarray | None
    rover_age_s: float
    observer_ok: bool            # estimate consistent with the measurements
    gcs_age_s: float | None      # since the last ground-station heartbeat (None: never)
    rel_z_m: float               # drone z relative to the reference source
    rel_vz_mps: float
    offset_z_m: float            # current filtered offset z
    # horizontal distance drone - rover platform from this tick's measurements (the
    # motion-capture samples, as PX4's precland uses the target's measured position);
    # None: use the estimates
    rover_dist_meas_m: float | None = None
    # the IMU felt the impact of a touchdown this tick (an upward deceleration no
    # flight command asks for; IMPACT_MPS2)
    impact: bool = False
    # the motion-capture latency (measured, or EHGO_EV_DELAY) and why the rover's
    # motion is outside what a landing can follow (core/envelope.py), or None
    latency_s: float = 0.0
    envelope: str | None = None            # ... of following it
    landing_envelope: str | None = None    # ... of landing on it


@dataclass(slots=True)
class Guidance:
    source: RefSource
    target: np.ndarray           # offset target, relative to the source
    vmax: np.ndarray             # per-axis speed limit of the offset filter
    motors: Motors
    snap_z: bool = False
    hold_on_prediction: bool = False   # motion capture lost: run the observer open loop
    v_ff: np.ndarray | None = None     # offboard: the target's velocity and acceleration,
    a_ff: np.ndarray | None = None     # fed forward (offboard.tracking_filter_step)
    # the heading: a yaw target (rad, NED) or, with yaw NaN, a yaw rate (rad/s; NaN
    # too: hold the heading). Every mode but OFFBOARD flies the paper's psi_r = 0.
    yaw: float = 0.0
    yaw_rate: float = math.nan


# Latency of the motion capture above which a landing on the rover is refused: with
# 100 ms a descent was taken for a touchdown (fell 3.9 m/s), 125-150 ms never settle
# (lockstep, random rover 0.5-1 m/s, measured); up to 75 ms it lands.
LAND_MAX_LATENCY_MS = 80
# a switch to AUTO.LOITER is undone by a goto refused within this (vehicle s) after it
LOITER_UNDO_S = 0.5
# the blind touchdown's impact counts this near the surface by the dead-reckoned height
# (centimetres off): a jolt higher up (a gust) is no touchdown
IMPACT_NEAR_M = 0.5


@dataclass
class Commander(Failsafes, MissionFlight):
    settings: VehicleSettings
    guidance: GuidanceParams
    armed: bool = False
    mode: FlightMode = FlightMode.AUTO_LOITER
    landed: LandedState = LandedState.ON_GROUND
    hold_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    takeoff_z: float = -1.5
    follow_height_m: float | None = None
    land: LandingState = field(default_factory=LandingState)
    t_armed: float = 0.0
    t_landed: float | None = None
    t_still: float | None = None
    landed_on_rover: bool = False
    mission: list[MissionItem] = field(default_factory=list)
    mission_seq: int = 0
    mission_t0: float | None = None
    mission_reached: list[int] = field(default_factory=list)
    mstate: MissionState = field(default_factory=MissionState)
    # a switch to AUTO.LOITER since the last tick (MAVSDK's goto_location sends one
    # before its DO_REPOSITION): (tick time, mode, hold), undone if the goto is refused
    loiter_undo: tuple | None = None
    rtl_phase: int = 0
    failsafes: set = field(default_factory=set)   # active: mocap_land, gcs, fence
    fence: tuple = ()            # the uploaded fence plan (fence.FenceZone), beside the box
    t_mocap_lost: float | None = None
    events: list[str] = field(default_factory=list)
    last: Inputs | None = None
    offboard: OffboardState = field(default_factory=OffboardState)

    # ------------------------------------------------------------------ helpers
    def _say(self, text: str) -> None:
        self.events.append(text)

    def take_events(self) -> list[str]:
        ev, self.events = self.events, []
        return ev

    def _set_mode(self, mode: FlightMode, why: str = "") -> None:
        if mode is not self.mode:
            self.mode = mode
            self._say(f"mode {mode.px4_name}" + (f": {why}" if why else ""))

    @property
    def in_air(self) -> bool:
        return self.landed in (LandedState.IN_AIR, LandedState.TAKEOFF, LandedState.LANDING)

    def prearm_failures(self, inp: Inputs) -> list[str]:
        out = []
        if inp.mocap_age_s > self.settings.mocap_timeout_s:
            out.append("motion capture is stale" if math.isfinite(inp.mocap_age_s)
                       else "no motion capture received")
        elif not inp.observer_ok:
            out.append("observer not converged")
        if outside_fence(inp.p_ned, self.settings, self.fence):
            out.append("outside the geofence")
        if self.mode is FlightMode.OFFBOARD and \
                self.offboard.lost(inp.t_s, self.settings.offboard_loss_s):
            out.append("no offboard setpoints (COM_OF_LOSS_T)")
        return out

    # ------------------------------------------------------------------ commands
    def cmd_arm(self, inp: Inputs, arm: bool, force: bool = False) -> tuple[MavResult, str]:
        if arm:
            if self.armed:
                return MavResult.ACCEPTED, "already armed"
            fails = [] if force else self.prearm_failures(inp)
            if fails:
                return MavResult.DENIED, "arming refused: " + ", ".join(fails)
            self.armed, self.t_armed = True, inp.t_s
            self.t_landed = None
            self.landed_on_rover = False
            self.hold_ned = inp.p_ned.copy()
            self._say("armed")
            return MavResult.ACCEPTED, "armed"
        if not self.armed:
            return MavResult.ACCEPTED, "already disarmed"
        if self.in_air and self.landed is not LandedState.LANDING and not force:
            return MavResult.DENIED, "disarm refused: in air (land first, or force)"
        self._disarm("disarmed by command")
        return MavResult.ACCEPTED, "disarmed"

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.t_landed = None
        self.landed = LandedState.ON_GROUND
        self.land = LandingState()
        self._say(why)

    def cmd_takeoff(self, inp: Inputs, height_m: float | None) -> tuple[MavResult, str]:
        if not self.armed:
            return MavResult.DENIED, "takeoff refused: not armed"
        if self.in_air and self.mode is not FlightMode.AUTO_TAKEOFF:
            return MavResult.TEMPORARILY_REJECTED, "takeoff refused: already flying"
        h_min, top = self.settings.takeoff_alt_m, -self.settings.fence_min_ned_m[2]
        h = h_min if height_m is None or not math.isfinite(height_m) else height_m
        if h > 100.0 or inp.p_ned[2] - h < -top:
            return MavResult.DENIED, (f"takeoff refused: {h:.2f} m up is above the limit "
                                      f"(100 m, geofence {top:g} m up)")
        if h < h_min - 0.05:      # PX4: below the minimum takes off to MIS_TAKEOFF_ALT
            self._say(f"warning: takeoff altitude {h:.2f} m is below the minimum: "
                      f"taking off to MIS_TAKEOFF_ALT {h_min:.2f} m")
            h = h_min
        self.hold_ned = inp.p_ned.copy()
        self.takeoff_z = inp.p_ned[2] - h       # above where it is (ground or platform)
        self.hold_ned[2] = self.takeoff_z
        self._set_mode(FlightMode.AUTO_TAKEOFF, f"to {h:.2f} m")
        if not self.in_air:
            self.landed = LandedState.TAKEOFF
        return MavResult.ACCEPTED, "taking off"

    def cmd_set_mode(self, inp: Inputs, mode: FlightMode) -> tuple[MavResult, str]:
        if mode in (FlightMode.MANUAL, FlightMode.ALTCTL, FlightMode.AUTO_READY):
            return MavResult.UNSUPPORTED, f"mode {mode.px4_name} is not supported here"
        if mode is FlightMode.OFFBOARD and self.mode is not mode:
            why = self.offboard.stream_problem(inp.t_s)
            if why is not None:
                return MavResult.TEMPORARILY_REJECTED, f"OFFBOARD refused: {why}"
            self.offboard.start()
        if mode is FlightMode.AUTO_TAKEOFF:
            return self.cmd_takeoff(inp, None)
        if mode in (FlightMode.AUTO_FOLLOW_TARGET, FlightMode.AUTO_PRECLAND):
            problem = self._rover_problem(inp, mode)
            if problem is not None:
                return problem[0], f"{mode.px4_name} refused: {problem[1]}"
        if mode is FlightMode.AUTO_MISSION:
            if not self.mission:
                return MavResult.DENIED, "mission refused: no mission uploaded"
            if not self.armed:
                return MavResult.DENIED, "mission refused: not armed"
            if self.mission_seq >= len(self.mission):
                self.mission_seq = 0
            if self.mission_seq == 0:
                self.mstate = MissionState()
            self.mission_t0 = None
        if mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_RTL, FlightMode.AUTO_LOITER,
                    FlightMode.POSCTL) and not self.armed:
            self._set_mode(mode)
            return MavResult.ACCEPTED, f"mode {mode.px4_name}"
        if mode is FlightMode.AUTO_LOITER and self.mode is not mode:
            self.loiter_undo = (inp.t_s, self.mode, self.hold_ned.copy(), self.t_still)
        self._enter(inp, mode)
        return MavResult.ACCEPTED, f"mode {mode.px4_name}"

    def _rover_problem(self, inp: Inputs, mode: FlightMode) -> tuple[MavResult, str] | None:
        """Why FOLLOW_TARGET or a landing on the rover cannot start now (the answer and
        the reason), or None."""
        if inp.rover_age_s > self.settings.rover_timeout_s:
            return MavResult.TEMPORARILY_REJECTED, "no rover position (LANDING_TARGET)"
        if not self.armed or not self.in_air:
            return MavResult.TEMPORARILY_REJECTED, "not flying"
        if inp.rover_v_ned is not None and norm(inp.rover_v_ned) > 5.0:
            return MavResult.TEMPORARILY_REJECTED, "the rover estimate is not settled"
        why = inp.landing_envelope if mode is FlightMode.AUTO_PRECLAND else inp.envelope
        if why is not None:
            return MavResult.DENIED, why
        late = self._landing_latency_problem(inp) if mode is FlightMode.AUTO_PRECLAND else None
        return None if late is None else (MavResult.DENIED, late)

    def _landing_latency_problem(self, inp: Inputs) -> str | None:
        told = self.settings.mocap_delay_s >= inp.latency_s
        late_ms = 1e3 * max(inp.latency_s, self.settings.mocap_delay_s)
        if late_ms > LAND_MAX_LATENCY_MS:
            return f"motion capture {late_ms:.0f} ms late " \
                f"({'EHGO_EV_DELAY' if told else 'measured'}); a landing holds" \
                f" up to {LAND_MAX_LATENCY_MS} ms"
        return None

    def _enter(self, inp: Inputs, mode: FlightMode, why: str = "",
               hold: np.ndarray | None = None) -> None:
        if mode in (FlightMode.AUTO_LOITER, FlightMode.POSCTL, FlightMode.AUTO_LAND):
            self.hold_ned = inp.p_ned.copy() if hold is None else np.asarray(hold, float).copy()
        if mode is FlightMode.AUTO_PRECLAND:
            self.land = landing_start(inp.t_s)
        if mode is FlightMode.AUTO_RTL:
            self.rtl_phase = 0
        if mode is FlightMode.AUTO_LAND and self.in_air:
            self.landed = LandedState.LANDING
        self.t_still = None
        self._set_mode(mode, why)

    def cmd_land(self, inp: Inputs, on_rover: bool) -> tuple[MavResult, str]:
        if not self.armed or not self.in_air:
            return MavResult.DENIED, "land refused: not flying"
        return self.cmd_set_mode(inp, FlightMode.AUTO_PRECLAND if on_rover
                                 else FlightMode.AUTO_LAND)

    def cmd_follow(self, inp: Inputs, height_m: float | None) -> tuple[MavResult, str]:
        if height_m is not None and not 0.0 <= height_m <= 20.0:
            return MavResult.DENIED, f"follow refused: height {height_m} out of [0, 20] m"
        res, text = self.cmd_set_mode(inp, FlightMode.AUTO_FOLLOW_TARGET)
        if res is MavResult.ACCEPTED:
            self.follow_height_m = height_m
        return res, text

    def cmd_reposition(self, inp: Inputs, p_ned: np.ndarray) -> tuple[MavResult, str]:
        res, text = self._reposition(inp, p_ned)
        undo, self.loiter_undo = self.loiter_undo, None
        if res is not MavResult.ACCEPTED and undo is not None and \
                inp.t_s - undo[0] <= LOITER_UNDO_S + 1e-9 and self.mode is FlightMode.AUTO_LOITER:
            # a refused goto changes nothing: the switch to AUTO.LOITER just before it
            # (MAVSDK's goto_location) is undone, when nothing else moved the mode since
            # (the two can arrive ticks apart: on a busy machine they did, and a takeoff
            # was left half-way for a hold 1 m up)
            _, mode, hold, self.t_still = undo
            self.hold_ned = hold
            self._set_mode(mode, "the goto was refused")
        return res, text

    def _reposition(self, inp: Inputs, p_ned: np.ndarray) -> tuple[MavResult, str]:
        if not self.armed or not self.in_air:
            return MavResult.DENIED, "reposition refused: not flying"
        z = float(p_ned[2])
        if z > -0.1:        # at or below the ground (NED: z is down)
            hint = f"; did you mean {-z:.2f}?" if z > 0 else ""
            return MavResult.DENIED, (f"reposition refused: z is down in NED: {z:.2f} m is "
                                      f"{'below' if z > 0 else 'at'} the ground{hint}")
        if outside_fence(p_ned, self.settings, self.fence):
            return MavResult.DENIED, "reposition refused: target outside the geofence"
        self._set_mode(FlightMode.AUTO_LOITER, "reposition")
        self.hold_ned = np.asarray(p_ned, float).copy()
        return MavResult.ACCEPTED, "repositioning"

    # ------------------------------------------------------------------ the tick
    def tick(self, inp: Inputs) -> Guidance:
        self.last = inp
        if self.loiter_undo is not None and inp.t_s - self.loiter_undo[0] > LOITER_UNDO_S:
            self.loiter_undo = None
        st = self.settings
        g = self.guidance
        vxy, vz = g.max_speed_mps[0], g.max_speed_mps[2]
        self._failsafes(inp)
        if not self.armed:
            return Guidance(RefSource.ANCHOR, inp.p_ned.copy(), np.array([vxy, vxy, vz]),
                            Motors.OFF)
        on_ground = self.landed is LandedState.ON_GROUND
        if on_ground and self.t_landed is not None:
            self._after_landing(inp)
            return Guidance(RefSource.ROVER if self.landed_on_rover else RefSource.ANCHOR,
                            np.array([0.0, 0.0, 0.3]), np.array([vxy, vxy, vz]), Motors.IDLE)
        if on_ground and self.mode is FlightMode.OFFBOARD:
            return self._offboard(inp, vxy, vz)
        if on_ground and self.mode is not FlightMode.AUTO_TAKEOFF and \
                self.mode is not FlightMode.AUTO_MISSION:
            if st.disarm_preflight_s > 0 and inp.t_s - self.t_armed > st.disarm_preflight_s:
                self._disarm(f"auto-disarmed: no takeoff within {st.disarm_preflight_s:g} s")
            return Guidance(RefSource.ANCHOR, inp.p_ned.copy(), np.array([vxy, vxy, vz]),
                            Motors.IDLE)
        mode = self.mode
        if mode is FlightMode.AUTO_MISSION:
            return self._mission(inp)
        if mode is FlightMode.AUTO_TAKEOFF:
            if inp.p_ned[2] < -0.3 and self.landed is LandedState.TAKEOFF:
                self.landed = LandedState.IN_AIR
            if abs(inp.p_ned[2] - self.takeoff_z) < 0.1:
                self.landed = LandedState.IN_AIR
                self._enter(inp, FlightMode.AUTO_LOITER, "takeoff complete", hold=self.hold_ned)
            return self._hold(self.hold_ned, vxy, vz)
        if mode in (FlightMode.AUTO_LOITER, FlightMode.POSCTL):
            return self._hold(self.hold_ned, vxy, vz)
        if mode is FlightMode.AUTO_LAND:
            return self._land_here(inp, vxy)
        if mode is FlightMode.AUTO_RTL:
            return self._rtl(inp, vxy, vz)
        if mode is FlightMode.AUTO_FOLLOW_TARGET:
            if inp.rover_age_s > st.rover_timeout_s:
                self.abort_landing(inp, "rover lost")
                return self._hold(self.hold_ned, vxy, vz)
            h = self.follow_height_m if self.follow_height_m is not None else st.follow_height_m
            return Guidance(RefSource.ROVER, np.array([0.0, 0.0, -h]), np.array([vxy, vxy, vz]),
                            Motors.FLY)
        if mode is FlightMode.AUTO_PRECLAND:
            return self._precland(inp, vxy, vz)
        if mode is FlightMode.OFFBOARD:
            return self._offboard(inp, vxy, vz)
        return self._hold(self.hold_ned, vxy, vz)

    def _offboard(self, inp: Inputs, vxy: float, vz: float) -> Guidance:
        """OFFBOARD: the setpoint's reference (offboard.py); on the ground, idle until a
        setpoint asks to climb; COM_OF_LOSS_T without a setpoint: COM_OBL_RC_ACT."""
        st, ob, vmax = self.settings, self.offboard, np.array([vxy, vxy, vz])
        lost = ob.loss_failsafe(inp.t_s, st.offboard_loss_s, st.offboard_loss_action)
        if lost is not None:
            self._say(lost[1])
            self.hold_ned = inp.p_ned.copy()
            self._enter(inp, lost[0], "offboard setpoints lost")
            return self._hold(self.hold_ned, vxy, vz)
        target, v_ff, a_ff, held = offboard_reference(ob, inp.p_ned, inp.v_ned, inp.t_s, vmax,
                                                      st.fence_min_ned_m, st.fence_max_ned_m)
        if held and (text := ob.warn("fence", inp.t_s, "warning: offboard setpoint outside "
                                     "the geofence: held at the fence")):
            self._say(text)
        if self.landed is LandedState.ON_GROUND:
            if target[2] > inp.p_ned[2] - 0.2:         # not asked to climb: idle
                if st.disarm_preflight_s > 0 and inp.t_s - self.t_armed > st.disarm_preflight_s:
                    self._disarm(f"auto-disarmed: no takeoff within {st.disarm_preflight_s:g} s")
                return Guidance(RefSource.ANCHOR, inp.p_ned.copy(), vmax, Motors.IDLE)
            self.landed = LandedState.TAKEOFF
        if self.landed is LandedState.TAKEOFF and inp.p_ned[2] < -0.3:
            self.landed = LandedState.IN_AIR
        sp = ob.sp
        yaw = sp.yaw if sp is not None else math.nan
        rate = sp.yaw_rate if sp is not None else math.nan
        return Guidance(RefSource.ANCHOR, target, vmax, Motors.FLY, v_ff=v_ff, a_ff=a_ff,
                        yaw=yaw, yaw_rate=rate)

    def _hold(self, p, vxy, vz) -> Guidance:
        return Guidance(RefSource.ANCHOR, np.asarray(p, float).copy(), np.array([vxy, vxy, vz]),
                        Motors.FLY)

    def _landed_detect(self, inp: Inputs, target_z_rel: float) -> bool:
        """Landed: on the surface (within 3 cm of it, descending slowly or stopped), or
        asked to go lower than it is and not moving, for 0.5 s. Without motion capture
        the first does not apply: a dead-reckoned height is centimetres off, and the
        motors cut 5 cm up drop the drone at 1 m/s (measured); the second, like PX4's
        land detector, needs only that the vehicle stopped while asked to go lower, or
        the IMU's impact of the touchdown."""
        blind = inp.mocap_age_s > self.settings.mocap_timeout_s
        if not blind and target_z_rel > inp.rel_z_m and inp.rel_z_m > -0.03 and \
                abs(inp.rel_vz_mps) < 1.0:
            return True
        if blind and inp.impact and target_z_rel > inp.rel_z_m and inp.rel_z_m > -IMPACT_NEAR_M:
            # Blind, the touchdown is the IMU's impact. Waiting for "stopped" instead
            # left the motors fighting the ground: the contact's jolt peaks the
            # high-gain observer, and the drone bounced off and flew 1.7 m around for
            # 13 s before it read as stopped (measured, real processes).
            return True
        # "asked lower" by the reference flown now (the filtered offset), not only by the
        # target: at the start of a descent the target is already below while the
        # reference is still ramping down to it, and a slow observer's vertical speed
        # read under 0.15 m/s for 0.5 s: 'landed' 1 m up, the motors cut, a 4 m/s crash
        # (3 mm noise, 50 ms latency, measured)
        if min(target_z_rel, inp.offset_z_m) > inp.rel_z_m + 0.1 and \
                abs(inp.rel_vz_mps) < 0.15:
            if self.t_still is None:
                self.t_still = inp.t_s
            return inp.t_s - self.t_still >= 0.5
        self.t_still = None
        return False

    def _touchdown(self, inp: Inputs, on_rover: bool) -> None:
        self.landed = LandedState.ON_GROUND
        self.landed_on_rover = on_rover
        self.t_landed = inp.t_s
        self._say("landed on the rover" if on_rover else "landed")

    def _after_landing(self, inp: Inputs) -> bool:
        if self.t_landed is not None and self.landed is LandedState.ON_GROUND:
            if inp.t_s - self.t_landed >= self.settings.disarm_land_s:
                self._disarm("disarmed after landing")
            return True
        return False

    def _land_here(self, inp: Inputs, vxy: float) -> Guidance:
        self.landed = LandedState.LANDING if self.landed is not LandedState.ON_GROUND \
            else self.landed
        if self._after_landing(inp):
            return Guidance(RefSource.ANCHOR, inp.p_ned.copy(), np.array([vxy, vxy, 1.0]),
                            Motors.IDLE)
        target = np.array([self.hold_ned[0], self.hold_ned[1], 0.3])
        if self._landed_detect(inp, target[2]):
            self._touchdown(inp, on_rover=False)
        return Guidance(RefSource.ANCHOR, target, np.array([vxy, vxy, self.settings.land_speed_mps]),
                        Motors.FLY)

    def _rtl(self, inp: Inputs, vxy: float, vz: float) -> Guidance:
        z_rtl = -self.settings.rtl_alt_m
        if self.rtl_phase == 0:      # climb (never descend) to the return height
            z = min(inp.p_ned[2], z_rtl)
            self.hold_ned = np.array([inp.p_ned[0], inp.p_ned[1], z])
            self.rtl_phase = 1
        if self.rtl_phase == 1 and abs(inp.p_ned[2] - self.hold_ned[2]) < 0.15:
            self.hold_ned = np.array([0.0, 0.0, self.hold_ned[2]])
            self.rtl_phase = 2
        if self.rtl_phase == 2 and np.hypot(*inp.p_ned[0:2]) < 0.15:
            self._enter(inp, FlightMode.AUTO_LAND, "home reached")
            return self._land_here(inp, vxy)
        return self._hold(self.hold_ned, vxy, vz)

    def _precland(self, inp: Inputs, vxy: float, vz: float) -> Guidance:
        if self._after_landing(inp):
            return Guidance(RefSource.ROVER, np.array([0.0, 0.0, 0.3]), np.array([vxy, vxy, vz]),
                            Motors.IDLE)
        rover_fresh = inp.rover_age_s <= self.settings.rover_timeout_s
        # the measured distance, or else the estimates'
        d = inp.rover_dist_meas_m
        if d is None:
            d = math.inf if inp.rover_p_ned is None else hypot_xy(inp.p_ned, inp.rover_p_ned)
        prev = self.land.phase
        self.land, cmd = landing_step(self.land, self.guidance.landing, inp.t_s, d,
                                      inp.offset_z_m, rover_fresh=rover_fresh,
                                      approach_z_speed_mps=vz)
        if self.land.phase is LandingPhase.ABORTED:
            self.abort_landing(inp, self.land.abort_reason)
            return self._hold(self.hold_ned, vxy, vz)
        if prev is not self.land.phase:
            self._say(f"precland: {self.land.phase.value}")
        if self.land.phase in (LandingPhase.DESCEND, LandingPhase.PAUSED):
            self.landed = LandedState.LANDING
            if self._landed_detect(inp, cmd.target_z_offset_m):
                self.land, _ = landing_step(self.land, self.guidance.landing, inp.t_s, d,
                                            inp.offset_z_m, touched_down=True)
                self._touchdown(inp, on_rover=True)
        return Guidance(RefSource.ROVER, np.array([0.0, 0.0, cmd.target_z_offset_m]),
                        np.array([vxy, vxy, cmd.z_speed_mps]), Motors.FLY, snap_z=cmd.snap_z)
