"""The landing supervisor of the bridge (Section 6.2), as pure logic.

On a landing request it has the vehicle track the rover from above with the z-offset
(DO_FOLLOW), watches the horizontal distance between drone and rover from motion
capture, and hands off with the same rule as the lockstep runner
(``sitl_vehicle.core.guidance.landing_step``: within the radius, with its dwell) by
commanding the landing on the rover (NAV_LAND, param2 = 2), then waits for the
touchdown (the vehicle's landed state), sees the vehicle disarm and reports the
result with the touchdown error measured by motion capture. It aborts on request, or
when the rover or the drone's motion capture is lost, by having the vehicle climb to
a safe height over where it is and hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from sitl_vehicle.config import LandingParams
from sitl_vehicle.core.landing import LandingPhase, landing_start, landing_step


class Phase(Enum):
    IDLE = "idle"
    APPROACH = "approach"
    LANDING = "landing"          # handed off: the vehicle lands on the rover
    LANDED = "landed"
    ABORTED = "aborted"


@dataclass(frozen=True)
class SupervisorParams:
    landing: LandingParams
    lost_timeout_s: float = 0.5
    safe_height_m: float = 1.5       # above the rover platform, on abort
    retry_s: float = 1.0             # resend a command the vehicle has not acted on
    disarm_wait_s: float = 3.0


@dataclass
class VehicleView:
    """What the bridge last heard from the vehicle."""
    armed: bool = False
    in_air: bool = False
    landed_state: int = 0            # MAV_LANDED_STATE
    main_mode: int = 0
    sub_mode: int = 0
    heard_s: float = -math.inf


@dataclass
class Inputs:
    t_s: float
    drone_p: np.ndarray | None
    drone_age_s: float
    rover_p: np.ndarray | None
    rover_age_s: float
    vehicle: VehicleView


@dataclass(frozen=True)
class Action:
    kind: str                        # follow | precland | hold_at | disarm
    value: tuple = ()


FOLLOW_MODE, PRECLAND_MODE = (4, 8), (4, 9)


@dataclass
class Supervisor:
    params: SupervisorParams
    phase: Phase = Phase.IDLE
    z_offset_m: float = 1.0
    land: object = None
    t_request: float | None = None
    t_handoff: float | None = None
    t_touchdown: float | None = None
    t_last_cmd: float = -math.inf
    touchdown_error_m: list | None = None
    reason: str = ""
    seen_mode: bool = False          # the vehicle has been in the mode this phase asked for
    result: dict | None = None
    events: list = field(default_factory=list)
    grace_until: float = -math.inf   # after a stall of the bridge: ages judged from then

    def _say(self, text: str) -> None:
        self.events.append(text)

    def take_events(self) -> list[str]:
        e, self.events = self.events, []
        return e

    # ------------------------------------------------------------------ requests
    def request(self, inp: Inputs, z_offset_m: float | None = None,
                radius_m: float | None = None) -> tuple[bool, str]:
        if self.phase in (Phase.APPROACH, Phase.LANDING):
            return False, f"a landing is already in progress ({self.phase.value})"
        v = inp.vehicle
        if inp.t_s - v.heard_s > 3.0:
            return False, "no vehicle heard"
        if not v.armed or not v.in_air:
            return False, "the vehicle is not flying"
        if inp.rover_p is None or inp.rover_age_s > self.params.lost_timeout_s:
            return False, "no motion capture of the rover"
        if inp.drone_p is None or inp.drone_age_s > self.params.lost_timeout_s:
            return False, "no motion capture of the drone"
        if z_offset_m is not None and not 0.0 <= z_offset_m <= 20.0:
            return False, f"z_offset_m = {z_offset_m} out of [0, 20]"
        if radius_m is not None and not 0.001 <= radius_m <= 5.0:
            return False, f"handoff_radius_m = {radius_m} out of [0.001, 5]"
        lp = self.params.landing
        if z_offset_m is not None:
            lp = replace(lp, z_offset_m=z_offset_m)
        if radius_m is not None:
            lp = replace(lp, handoff_radius_m=radius_m,
                         pause_radius_m=max(lp.pause_radius_m, radius_m))
        self.params = replace(self.params, landing=lp)
        self.z_offset_m = lp.z_offset_m
        self.phase = Phase.APPROACH
        self.land = landing_start(inp.t_s)
        self.t_request, self.t_handoff, self.t_touchdown = inp.t_s, None, None
        self.touchdown_error_m, self.result, self.reason = None, None, ""
        self.t_last_cmd = -math.inf
        self.seen_mode = False
        self._say(f"landing requested: tracking the rover {lp.z_offset_m:.2f} m above")
        return True, "accepted"

    def abort(self, inp: Inputs, reason: str = "abort requested") -> tuple[bool, str]:
        if self.phase not in (Phase.APPROACH, Phase.LANDING):
            return False, f"nothing to abort ({self.phase.value})"
        self._abort(reason)
        return True, "aborting"

    def refused(self, what: str, reason: str) -> None:
        """The vehicle DENIED the supervisor's FOLLOW_TARGET or PRECLAND (outside its
        envelope, with its reason): the landing ends there, the vehicle holding, and the
        ground station is told why, instead of the supervisor asking each second."""
        if self.phase in (Phase.APPROACH, Phase.LANDING):
            self._abort(f"the vehicle refused {what}: {reason}")

    def _abort(self, reason: str) -> None:
        self.phase = Phase.ABORTED
        self.reason = reason
        self.t_last_cmd = -math.inf
        if reason.startswith(("the vehicle left", "the vehicle refused")):
            self._say(f"landing aborted: {reason}; leaving the vehicle to it")
        else:
            self._say(f"landing aborted: {reason}; climbing to a safe height and holding")

    def resumed(self, t_s: float) -> None:
        """The bridge itself stalled and runs again at t_s: the distance it measured
        before says nothing of now, so the handoff's dwell starts again, and the
        motion capture's ages (what it last had is old: the stall, not an outage) are
        judged again after lost_timeout_s; until fresh samples are in, the landing rule
        is not stepped."""
        self.grace_until = t_s + self.params.lost_timeout_s
        if self.phase is Phase.APPROACH:
            self.land = landing_start(t_s)
            self._say("bridge stalled: the handoff's dwell starts again")

    # ------------------------------------------------------------------ the step
    def step(self, inp: Inputs) -> list[Action]:
        p = self.params
        v = inp.vehicle
        out: list[Action] = []
        due = inp.t_s - self.t_last_cmd >= p.retry_s
        grace = inp.t_s < self.grace_until
        stale = max(inp.drone_age_s, inp.rover_age_s) > 0.1
        if self.phase in (Phase.APPROACH, Phase.LANDING) and not grace:
            if inp.rover_p is None or inp.rover_age_s > p.lost_timeout_s:
                self._abort("rover lost")
            elif inp.drone_p is None or inp.drone_age_s > p.lost_timeout_s:
                self._abort("motion capture of the drone lost")
        mode = (v.main_mode, v.sub_mode)
        want = {Phase.APPROACH: FOLLOW_MODE, Phase.LANDING: PRECLAND_MODE}.get(self.phase)
        if want is not None and self.t_touchdown is None:
            if mode == want:
                self.seen_mode = True
            elif self.seen_mode:
                # a failsafe or the pilot took the vehicle out of the mode: never fight it
                self._abort(f"the vehicle left {'FOLLOW_TARGET' if want == FOLLOW_MODE else 'PRECLAND'}"
                            f" (mode {mode[0]}/{mode[1]})")
        if self.phase is Phase.APPROACH and not (grace and stale):
            if (v.main_mode, v.sub_mode) != FOLLOW_MODE and due:
                out.append(Action("follow", (self.z_offset_m,)))
                self.t_last_cmd = inp.t_s
            d = float(np.hypot(*(inp.drone_p[0:2] - inp.rover_p[0:2])))
            prev = self.land.phase
            self.land, _ = landing_step(self.land, p.landing, inp.t_s, d, -self.z_offset_m)
            if self.land.phase is not prev and self.land.phase is LandingPhase.DESCEND:
                self.phase = Phase.LANDING
                self.t_handoff = inp.t_s
                self.t_last_cmd = -math.inf
                self.seen_mode = False
                self._say(f"handoff: {d * 100:.1f} cm from the rover centre, removing the "
                          "offset and landing on the rover")
        if self.phase is Phase.LANDING:
            due = inp.t_s - self.t_last_cmd >= p.retry_s
            if v.landed_state == 1 and self.t_touchdown is None:     # ON_GROUND
                self.t_touchdown = inp.t_s
                e = inp.drone_p - inp.rover_p
                self.touchdown_error_m = [float(x) for x in e]
                self._say(f"touchdown: {np.hypot(e[0], e[1]) * 100:.1f} cm from the platform "
                          "centre")
            if self.t_touchdown is None:
                if (v.main_mode, v.sub_mode) != PRECLAND_MODE and due:
                    out.append(Action("precland"))
                    self.t_last_cmd = inp.t_s
            elif not v.armed:
                self.phase = Phase.LANDED
                self.result = self._result(inp)
                self._say(f"landed on the rover: error {self.result['touchdown_horizontal_error_m'] * 100:.1f} cm, "
                          f"{self.result['t_touchdown_s'] - self.result['t_request_s']:.1f} s after the request")
            elif inp.t_s - self.t_touchdown > p.disarm_wait_s and due:
                out.append(Action("disarm"))
                self.t_last_cmd = inp.t_s
        if self.phase is Phase.ABORTED and v.in_air and self.t_last_cmd == -math.inf and \
                not self.reason.startswith(("the vehicle left", "the vehicle refused")):
            ref = inp.drone_p if inp.drone_p is not None else np.zeros(3)
            z_plat = inp.rover_p[2] if inp.rover_p is not None else 0.0
            out.append(Action("hold_at", (float(ref[0]), float(ref[1]),
                                          float(min(ref[2], z_plat - p.safe_height_m)))))
            self.t_last_cmd = inp.t_s
        return out

    def _result(self, inp: Inputs) -> dict:
        e = self.touchdown_error_m or [math.nan] * 3
        return {"success": True, "t_request_s": self.t_request, "t_handoff_s": self.t_handoff,
                "t_touchdown_s": self.t_touchdown, "touchdown_error_m": e,
                "touchdown_horizontal_error_m": float(math.hypot(e[0], e[1]))}

    def state(self) -> dict:
        return {"phase": self.phase.value, "z_offset_m": self.z_offset_m,
                "t_request_s": self.t_request, "t_handoff_s": self.t_handoff,
                "t_touchdown_s": self.t_touchdown, "touchdown_error_m": self.touchdown_error_m,
                "reason": self.reason, "result": self.result,
                "landing_rule_phase": self.land.phase.value if self.land else None}
