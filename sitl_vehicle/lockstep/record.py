"""What a lockstep run records: the columns of its time series at the control rate,
how it ended, and its result. A leaf of the lockstep package (sim, metrics and plots
import it; it imports none of them)."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from sitl_vehicle.core.autopilot import N_DIAG
from sitl_vehicle.core.guidance import LandingPhase
from sitl_vehicle.world.plant import N_STATE, TouchdownEvent
from sitl_vehicle.world.state import PlantState


class ExitReason(Enum):
    LANDED_ON_ROVER = "landed_on_rover"
    LANDED_ON_GROUND = "landed_on_ground"
    MISSED_PLATFORM = "missed_platform"
    CRASHED = "crashed"
    DIVERGED = "diverged"
    TIMEOUT = "timeout"
    REFUSED = "landing_refused"   # the vehicle refused the landing all along, and held
    COMPLETED = "completed"   # a hover scenario that flew its whole duration
    LEFT_HOLD = "left_hold"   # ... but left its hold point by more than HOVER_HOLD_MAX_M


EVENT_EXIT = {TouchdownEvent.LANDED_ON_ROVER: ExitReason.LANDED_ON_ROVER,
              TouchdownEvent.LANDED_ON_GROUND: ExitReason.LANDED_ON_GROUND,
              TouchdownEvent.CRASHED: ExitReason.CRASHED,
              TouchdownEvent.MISSED_PLATFORM: ExitReason.MISSED_PLATFORM}

PHASE_CODE = {p: i for i, p in enumerate(LandingPhase)}

# columns of the time series
COLUMNS = (["t"] + [f"x{i}" for i in range(N_STATE)] + [f"rover{i}" for i in range(9)]
           + [f"pm{i}" for i in range(3)] + [f"rm{i}" for i in range(3)]
           + [f"eulm{i}" for i in range(3)]
           + [f"chi{i}" for i in range(30)] + [f"diag{i}" for i in range(N_DIAG)]
           + [f"off{i}" for i in range(12)] + [f"dist{i}" for i in range(7)]
           + [f"sigrho_true{i}" for i in range(3)] + [f"dtau{i}" for i in range(3)]
           + [f"wdes{i}" for i in range(6)] + ["phase", "ref_target_z", "armed"])
COL = {c: i for i, c in enumerate(COLUMNS)}
N_LOGGED = COL["sigrho_true0"]   # columns written each tick; the rest filled after the run


def cols(prefix: str, n: int) -> slice:
    i = COL[f"{prefix}0"]
    return slice(i, i + n)


def diag_cols(index: int, n: int = 1) -> slice:
    """The columns of the autopilot's diagnostics from ``index`` (autopilot.D_*) on."""
    i = COL[f"diag{index}"]
    return slice(i, i + n)


def plant_state(series: np.ndarray) -> PlantState:
    """The plant's state columns (``x0``...) of a series (n, len(COLUMNS)), or of one
    row, read by name: views, no copy."""
    return PlantState(series[..., cols("x", N_STATE)])


@dataclass
class SimResult:
    metrics: dict
    series: np.ndarray                       # (n_ticks, len(COLUMNS))
    events: list = field(default_factory=list)
    estimation_errors: tuple = ()            # (sigma_rho error, varsigma_xi error), (n, 3)
