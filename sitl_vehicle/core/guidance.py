"""Reference shaping and the landing logic (Section 6.2), as pure code.

The controller tracks p_r = p_c1 + o: the reference system's position (the rover
platform, or a fixed anchor) plus an offset o on the controller side, never in the
measurement (docs/paper_notes.md item 6). ``offset_filter_step`` moves o toward a target
through a critically damped third-order filter with speed and acceleration limits,
so o, do/dt and d2o/dt2 are continuous and the feedforward terms of u_t (eq. 23) and of
its rate (26) are defined. With ``[reference] approach = "paper"`` there is no filter
(``paper_reference_step``): the offset is its target at once, so at the landing request
the reference is the rover estimate plus the z-offset from that tick on, and (51), the
tanh bound on the position error, is the only thing that limits the approach, as in
Sec. 6.2 of the paper.

The landing logic (``landing_step``) is in landing.py, pure Python without the compiler (the
bridge runs it too); its names are kept here for the modules that import them from here.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from sitl_vehicle.config import GuidanceParams
from sitl_vehicle.core.landing import (LandingCommand, LandingPhase, LandingState,  # noqa: F401
                                       horizontal_distance, landing_start, landing_step)


@njit(cache=True)
def offset_filter_step(state: np.ndarray, target: np.ndarray, vmax: np.ndarray,
                       amax: float, omega: float, dt: float) -> None:
    """Advance the offset filter ``state`` (12,): o, do, d2o, d3o, in place.

    A cascade with limits: v_des = clip(w/3 (target - o), +-vmax),
    a_des = clip(w (v_des - do), +-amax), d3o = 3 w (a_des - d2o). Away from the
    limits this is a triple pole at -w (critically damped); for large moves the
    offset ramps at vmax with accelerations below amax."""
    n = 4
    h = dt / n
    for _ in range(n):
        for i in range(3):
            v_des = min(max(omega / 3.0 * (target[i] - state[i]), -vmax[i]), vmax[i])
            a_des = min(max(omega * (v_des - state[3 + i]), -amax), amax)
            j = 3.0 * omega * (a_des - state[6 + i])
            state[9 + i] = j
            state[6 + i] += h * j
            state[3 + i] += h * state[6 + i]
            state[i] += h * state[3 + i]


@njit(cache=True)
def paper_reference_step(state: np.ndarray, target: np.ndarray) -> None:
    """The paper's reference (Sec. 6.2): the offset ``state`` (12,) set to ``target``
    at once, its derivatives zero (no feedforward from the offset into u_t of (23) or
    its rate (26)); a step in the reference is bounded only by (51)."""
    for i in range(3):
        state[i] = target[i]
        state[3 + i] = state[6 + i] = state[9 + i] = 0.0


def reference_step(state: np.ndarray, target: np.ndarray, vmax: np.ndarray,
                   g: GuidanceParams, dt: float) -> None:
    """One tick of the offset toward ``target``, as the guidance file's
    ``reference.approach`` says: ``filter`` (offset_filter_step) or ``paper``."""
    if g.approach == "paper":
        paper_reference_step(state, target)
    else:
        offset_filter_step(state, target, vmax, g.max_accel_mps2, g.bandwidth_radps, dt)
