"""The landing logic (Section 6.2), as pure code (no compiler: the bridge runs it).

``landing_step`` is the landing supervisor's decision rule, shared by the lockstep
runner and the bridge: approach with a z-offset, hand off within the radius, shape
the descent. Rules:

* ``paper_step``: the paper's rule; the offset is removed as a step at the first
  time the drone is within the radius (the reference drops onto the platform top).
* ``ramp``: at the first crossing the offset is ramped out at the descent speed.
* ``shaped`` (default): the drone must stay within the radius for ``dwell_s``; the
  offset is then ramped out at the descent speed toward ``final_offset_m`` below the
  platform top (so the touchdown happens at a steady, small speed); the descent
  pauses while the drone is farther than ``pause_radius_m`` and resumes inside the
  handoff radius, so the drone never drops onto the platform edge.
* ``follow``: no handoff; the drone follows the rover with the z-offset (the tracking
  runs that measure every configuration over one stated window).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from typing import NamedTuple

import numpy as np

from sitl_vehicle.config import LandingParams


class LandingPhase(Enum):
    IDLE = "idle"
    APPROACH = "approach"
    DESCEND = "descend"
    PAUSED = "paused"
    LANDED = "landed"
    ABORTED = "aborted"


@dataclass(frozen=True)
class LandingState:
    phase: LandingPhase = LandingPhase.IDLE
    t_inside_since_s: float | None = None
    t_handoff_s: float | None = None
    abort_reason: str = ""


class LandingCommand(NamedTuple):
    """What the landing logic asks of the reference this tick. (A named tuple: made
    once or twice a tick, where a frozen dataclass's __init__ costs a microsecond.)"""
    target_z_offset_m: float      # offset of the reference below (+) / above (-) the platform
    z_speed_mps: float            # speed limit of the offset filter along z
    snap_z: bool = False          # paper_step: set the z offset at once (a step)


def landing_start(t_s: float) -> LandingState:
    return LandingState(LandingPhase.APPROACH)


def landing_step(st: LandingState, p: LandingParams, t_s: float, horiz_dist_m: float,
                 current_z_offset_m: float, rover_fresh: bool = True,
                 abort: bool = False, touched_down: bool = False,
                 approach_z_speed_mps: float = 1.0
                 ) -> tuple[LandingState, LandingCommand]:
    """One decision of the landing supervisor (pure).

    ``horiz_dist_m``: horizontal distance drone - platform centre from motion
    capture. ``current_z_offset_m``: the filtered z offset now (to hold it on a pause).
    Returns the new state and the command for the reference.
    """
    hold_high = LandingCommand(-p.z_offset_m, approach_z_speed_mps)
    if st.phase in (LandingPhase.LANDED, LandingPhase.IDLE):
        return st, hold_high
    if st.phase is LandingPhase.ABORTED:
        return st, hold_high
    if touched_down:
        return replace(st, phase=LandingPhase.LANDED), LandingCommand(
            current_z_offset_m, approach_z_speed_mps)
    if abort or not rover_fresh:
        why = "abort requested" if abort else "rover lost"
        return replace(st, phase=LandingPhase.ABORTED, abort_reason=why), hold_high
    inside = horiz_dist_m < p.handoff_radius_m
    if st.phase is LandingPhase.APPROACH:
        if p.rule == "follow":
            return st, hold_high
        if p.rule == "paper_step":
            if inside:
                return (replace(st, phase=LandingPhase.DESCEND, t_handoff_s=t_s),
                        LandingCommand(0.0, approach_z_speed_mps, snap_z=True))
            return st, hold_high
        if p.rule == "ramp":
            if inside:
                return replace(st, phase=LandingPhase.DESCEND, t_handoff_s=t_s), _descend(p)
            return st, hold_high
        # shaped: dwell inside the radius (the state is kept as it is when unchanged)
        if not inside:
            return (st if st.t_inside_since_s is None else
                    replace(st, t_inside_since_s=None)), hold_high
        since = st.t_inside_since_s if st.t_inside_since_s is not None else t_s
        if t_s - since >= p.dwell_s - 1e-9:
            return (replace(st, phase=LandingPhase.DESCEND, t_handoff_s=t_s,
                            t_inside_since_s=since), _descend(p))
        return (st if st.t_inside_since_s is not None else
                replace(st, t_inside_since_s=since)), hold_high
    if st.phase is LandingPhase.DESCEND:
        if p.rule == "paper_step":
            return st, LandingCommand(0.0, approach_z_speed_mps)
        if p.rule == "shaped" and horiz_dist_m > p.pause_radius_m:
            return (replace(st, phase=LandingPhase.PAUSED),
                    LandingCommand(current_z_offset_m, p.descent_speed_mps))
        return st, _descend(p)
    # PAUSED: hold the height until back inside the handoff radius
    if inside:
        return replace(st, phase=LandingPhase.DESCEND), _descend(p)
    return st, LandingCommand(current_z_offset_m, p.descent_speed_mps)


def _descend(p: LandingParams) -> LandingCommand:
    """The descent: the offset ramped out at the descent speed."""
    return LandingCommand(p.final_offset_m, p.descent_speed_mps)


def horizontal_distance(p_drone: np.ndarray, p_rover: np.ndarray) -> float:
    return float(math.hypot(p_drone[0] - p_rover[0], p_drone[1] - p_rover[1]))
