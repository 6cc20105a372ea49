"""The plant's packed state read by name: :class:`PlantState` over the array ``x`` of
plant.py (p_ned_m, v_ned_mps, eul_rad (ZYX), omega_frd_radps, rotor speeds w_radps).

Every property is a view into the array (basic slicing: no copy, writes go through),
so it costs what ``x[6:9]`` costs and reads the very same numbers. It works on one
state, shape (18,), and on a series of them, shape (n, 18) (the ``x`` columns of a
lockstep series, lockstep/record.py): the state is the last axis.
"""
from __future__ import annotations

import numpy as np

from sitl_vehicle.world.plant import IX_EUL, IX_OMEGA, IX_P, IX_V, IX_W, N_STATE


class PlantState:
    """Named views into a plant state ``x`` (..., 18)."""
    __slots__ = ("x",)

    def __init__(self, x: np.ndarray):
        if x.shape[-1] != N_STATE:
            raise ValueError(f"a plant state has {N_STATE} entries, got shape {x.shape}")
        self.x = x

    @property
    def position(self) -> np.ndarray:
        """p (NED, m), (..., 3)."""
        return self.x[..., IX_P:IX_P + 3]

    @property
    def velocity(self) -> np.ndarray:
        """v (NED, m/s), (..., 3)."""
        return self.x[..., IX_V:IX_V + 3]

    @property
    def euler(self) -> np.ndarray:
        """theta1 = (phi, theta, psi), ZYX Euler angles (rad), (..., 3)."""
        return self.x[..., IX_EUL:IX_EUL + 3]

    @property
    def rates(self) -> np.ndarray:
        """omega, the body rates (FRD, rad/s), (..., 3)."""
        return self.x[..., IX_OMEGA:IX_OMEGA + 3]

    @property
    def rotor_speeds(self) -> np.ndarray:
        """w, the six rotor speeds (rad/s), (..., 6)."""
        return self.x[..., IX_W:IX_W + 6]

    @property
    def roll(self):
        return self.x[..., IX_EUL]

    @property
    def pitch(self):
        return self.x[..., IX_EUL + 1]

    @property
    def yaw(self):
        return self.x[..., IX_EUL + 2]
