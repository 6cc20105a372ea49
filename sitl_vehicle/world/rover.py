"""Scripted ground-rover trajectories: the reference system of eq. (14).

Each path is a closed-form, smooth function of time, so position, velocity and
acceleration are continuous. ``RoverPath`` packs a path into a code and a parameter
vector that the compiled plant evaluates (the platform moves with the rover).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sitl_vehicle.config import RoverParams
from sitl_vehicle.world.path_codes import CODES, EXTERNAL  # noqa: F401 (re-exported)

N_RANDOM = 4  # sinusoids per axis of the smooth random path


@dataclass(frozen=True)
class RoverPath:
    code: int
    params: np.ndarray          # float64, layout per code (see rover_pva)
    platform_z_m: float
    platform_half_size_m: float

    def pva(self, t_s: float) -> np.ndarray:
        """[p(3), v(3), a(3)] of the platform top centre at time t, NED."""
        out = np.empty(9)
        rover_pva(self.code, self.params, self.platform_z_m, t_s, out)
        return out


def make_path(rp: RoverParams, rng: np.random.Generator | None = None) -> RoverPath:
    """Build the packed path. ``random`` draws its sinusoids from ``rng``."""
    s = rp.shape
    code = CODES[rp.trajectory]
    if rp.trajectory == "paper":
        params = np.zeros(1)
    elif rp.trajectory == "static":
        params = np.array(s["position_ned_m"], float)
    elif rp.trajectory == "line":
        h = math.radians(s["heading_deg"])
        params = np.array([*s["start_ned_m"], s["speed_mps"] * math.cos(h),
                           s["speed_mps"] * math.sin(h)])
    elif rp.trajectory == "circle":
        params = np.array([*s["center_ned_m"], s["radius_m"], 2 * math.pi / s["period_s"]])
    elif rp.trajectory == "figure8":
        params = np.array([*s["center_ned_m"], s["size_m"], 2 * math.pi / s["period_s"]])
    else:  # random: sum of sinusoids, RMS extent and RMS speed as configured
        if rng is None:
            raise ValueError("the random rover path needs a random generator")
        amp = rng.uniform(0.5, 1.0, (2, N_RANDOM)) / np.arange(1, N_RANDOM + 1)
        omega = rng.uniform(0.5, 1.5, (2, N_RANDOM)) * np.arange(1, N_RANDOM + 1)
        phase = rng.uniform(0, 2 * math.pi, (2, N_RANDOM))
        amp *= s["extent_m"] / math.sqrt(0.5 * np.sum(amp ** 2) / 2)  # RMS per axis
        speed_rms = math.sqrt(0.5 * np.sum((amp * omega) ** 2))
        if s["speed_mps"] > 0:
            omega *= s["speed_mps"] / speed_rms
        else:
            omega *= 0.0
        # shift the phase so the rover starts at the centre's offset it has at t = 0
        params = np.concatenate([np.array(s["center_ned_m"], float),
                                 amp.ravel(), omega.ravel(), phase.ravel()])
    return RoverPath(code, params.astype(np.float64), rp.platform_z_m,
                     rp.platform_half_size_m)


@njit(cache=True)
def rover_pva(code: int, prm: np.ndarray, z: float, t: float, out: np.ndarray) -> None:
    """Write [p(3), v(3), a(3)] of the rover platform at time t (s) into ``out``."""
    out[:] = 0.0
    out[2] = z
    if code == 0:      # paper Sec. 5: p_c1(t) = [t + 2, 2 cos t, -0.5]
        out[0], out[1] = t + 2.0, 2.0 * math.cos(t)
        out[3], out[4] = 1.0, -2.0 * math.sin(t)
        out[7] = -2.0 * math.cos(t)
    elif code == 1:    # static [x, y]
        out[0], out[1] = prm[0], prm[1]
    elif code == 2:    # line: start x, y, velocity x, y
        out[0], out[1] = prm[0] + prm[2] * t, prm[1] + prm[3] * t
        out[3], out[4] = prm[2], prm[3]
    elif code == 3:    # circle: centre x, y, radius, angular rate
        r, w = prm[2], prm[3]
        c, s = math.cos(w * t), math.sin(w * t)
        out[0], out[1] = prm[0] + r * c, prm[1] + r * s
        out[3], out[4] = -r * w * s, r * w * c
        out[6], out[7] = -r * w * w * c, -r * w * w * s
    elif code == 4:    # figure eight (Gerono): x = A sin wt, y = A/2 sin 2wt
        a, w = prm[2], prm[3]
        out[0] = prm[0] + a * math.sin(w * t)
        out[1] = prm[1] + 0.5 * a * math.sin(2.0 * w * t)
        out[3] = a * w * math.cos(w * t)
        out[4] = a * w * math.cos(2.0 * w * t)
        out[6] = -a * w * w * math.sin(w * t)
        out[7] = -2.0 * a * w * w * math.sin(2.0 * w * t)
    elif code == 6:    # external: extrapolate the last received sample at constant speed
        dt = t - prm[4]
        out[0], out[1] = prm[0] + prm[2] * dt, prm[1] + prm[3] * dt
        out[3], out[4] = prm[2], prm[3]
    else:              # smooth random: centre + sum of sinusoids per axis
        n = (prm.size - 2) // 6
        for ax in range(2):
            p = prm[ax]
            v = 0.0
            acc = 0.0
            for k in range(n):
                amp = prm[2 + ax * n + k]
                w = prm[2 + 2 * n + ax * n + k]
                ph = prm[2 + 4 * n + ax * n + k]
                p += amp * (math.sin(w * t + ph) - math.sin(ph))
                v += amp * w * math.cos(w * t + ph)
                acc -= amp * w * w * math.sin(w * t + ph)
            out[ax], out[3 + ax], out[6 + ax] = p, v, acc
