"""Fig. 1 in the paper's own setup: the rotational subsystem alone.

The plant's attitude dynamics (eqs. 1-2 and the ESC lag (16), world/plant.py: the
position states are integrated but feed nothing back), the rotational EHGO block
(30e-f, block 2 of core/ehgo.py, its estimates clipped by (32)) and the attitude law
(33) with the allocation (35), nothing else: the reference attitude is level
(theta_r = 0, theta_r_dot = 0), the collective is the hover thrust, there is no
translational loop, no disturbance and no measurement noise. The observer's rotor
speeds w_hat are the rotor model (17), or w_des with ``actuator_model = false``.

``simulate_rotational(scenario)`` takes the vehicle, gains and [params] (SAT_VARSIG)
of a scenario and its initial attitude; it is pure (no I/O, no clock).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_vehicle.config import Scenario
from sitl_vehicle.core.autopilot import make_model, model_inputs
from sitl_vehicle.core.controller import (SC_ACT_MODEL, SC_AOBS, SC_G, SC_M, SC_WMAX, SC_WMIN,
                                          allocate, rotational_control)
from sitl_vehicle.core.ehgo import VARSIGMA, XI1, XI2, saturate, update_rotational
from sitl_vehicle.core.geometry import euler_rate_drift
from sitl_vehicle.world.plant import N_STATE, plant_from_scenario, rk4_step
from sitl_vehicle.world.setup import make_params
from sitl_vehicle.world.state import PlantState


@dataclass(frozen=True)
class RotationalRun:
    """The time series of a rotational-only run at the control rate."""
    t: np.ndarray            # (n,) s
    eul: np.ndarray          # (n, 3) rad, the plant's attitude (the reference is 0)
    varsigma: np.ndarray     # (n, 3) rad/s^2, the estimate before the clip of (32)
    bound: float             # the (32) bound of varsigma_xi (SAT_VARSIG)

    @property
    def varsigma_used(self) -> np.ndarray:
        """The clipped estimate the attitude law (33) uses."""
        return np.clip(self.varsigma, -self.bound, self.bound)

    def at_bound_fraction(self, t0: float = 0.0) -> float:
        """Fraction of ticks from ``t0`` with an axis of varsigma_xi_hat at its bound."""
        k = self.t >= t0 - 1e-9
        return float(np.mean(np.any(np.abs(self.varsigma[k]) >= self.bound, axis=1)))

    def attitude_rms_deg(self, t0: float = 0.0) -> float:
        k = self.t >= t0 - 1e-9
        return float(np.degrees(np.sqrt(np.mean(np.sum(self.eul[k] ** 2, axis=1)))))


def simulate_rotational(sc: Scenario, duration_s: float | None = None) -> RotationalRun:
    """Fly the rotational subsystem of ``sc`` alone from its initial attitude (the
    module docstring); ``duration_s`` defaults to the scenario's."""
    gains = make_params(sc).gains()
    model = make_model(sc.vehicle, gains)
    plant = plant_from_scenario(sc)
    dist = np.zeros(33)
    dist[24] = dist[26] = 1.0      # thrust scale 1, no rate: no disturbance at all
    dist[27:33] = 1.0              # every rotor at full efficiency
    n = int(round((duration_s or sc.duration_s) * sc.control_hz))
    x = _hover_state(sc)
    s = PlantState(x)
    st = _ObserverState(s.euler, s.rotor_speeds)
    out_t, out_e, out_v = np.empty(n), np.empty((n, 3)), np.empty((n, 3))
    dt, sub = 1.0 / sc.control_hz, sc.ticks_per_control
    work = np.empty((5, N_STATE))
    gusts = np.zeros((0, 5))
    for k in range(n):
        eul = s.euler.copy()
        w_des = st.tick(eul, model)
        out_t[k], out_e[k], out_v[k] = k * dt, eul, st.chi[VARSIGMA:VARSIGMA + 3]
        for j in range(sub):
            rk4_step(x, w_des, k * dt + j * dt / sub, dt / sub, plant.pp, plant.alloc,
                     dist, gusts, work)
        if not np.isfinite(x).all():
            raise FloatingPointError(f"rotational run diverged at t = {k * dt:.2f} s")
    return RotationalRun(out_t, out_e, out_v, float(model.sat[VARSIGMA]))


def _hover_state(sc: Scenario) -> np.ndarray:
    x = np.zeros(N_STATE)
    s = PlantState(x)
    s.position[:] = sc.initial_position_ned_m
    s.euler[:] = np.radians(sc.initial_euler_deg)
    s.rotor_speeds[:] = sc.vehicle.hover_speed_radps
    return x


class _ObserverState:
    """Block 2 of the EHGO and the attitude law, one control period per ``tick``, in
    the order of core/autopilot.autopilot_tick (rotor model, block 2, clip, (33))."""

    def __init__(self, eul0: np.ndarray, w0: np.ndarray):
        self.chi = np.zeros(30)
        self.chi[XI1:XI1 + 3] = eul0          # started on the first measurement
        self.w_hat, self.w_des = w0.copy(), w0.copy()
        self.y_prev, self.u_prev, self.f_rot = eul0.copy(), None, np.zeros(3)

    def tick(self, eul: np.ndarray, model) -> np.ndarray:
        sc, m = model.sc, model.mats
        if sc[SC_ACT_MODEL] > 0.5:             # (17) over the last period
            a = sc[SC_AOBS]
            self.w_hat = self.w_des + (self.w_hat - self.w_des) * a
        else:
            self.w_hat = self.w_des.copy()     # w_hat = w_des
        u_end = self._u_xi(self.w_hat, eul, model)
        u_prev = u_end if self.u_prev is None else self.u_prev
        r0 = np.stack([self.y_prev, u_prev])
        r1 = np.stack([eul, u_end])
        update_rotational(self.chi, m.phi_r, m.q0_r, m.q1_r, r0, r1)
        chis = saturate(self.chi, model.sat)
        zero = np.zeros(3)
        tau_d = rotational_control(chis, eul, zero, model.inertia, sc)
        v_fd = sc[SC_M] * sc[SC_G] / (math.cos(eul[0]) * math.cos(eul[1]))   # m g, tilted
        ws = allocate(v_fd, tau_d, model.alloc_pinv, sc)
        self.w_des = np.clip(np.sqrt(ws), sc[SC_WMIN], sc[SC_WMAX])
        self.f_rot = euler_rate_drift(eul, chis[XI2:XI2 + 3], model.inertia)
        w_start = self.w_hat if sc[SC_ACT_MODEL] > 0.5 else self.w_des
        self.y_prev, self.u_prev = eul.copy(), self._u_xi(w_start, eul, model)
        return self.w_des

    def _u_xi(self, w: np.ndarray, eul: np.ndarray, model) -> np.ndarray:
        """u_xi = f + G tau(w) of (30e) for rotor speeds w."""
        u_rho, u_xi = np.empty(3), np.empty(3)
        model_inputs(w, eul, model.alloc, model.sc, self.f_rot, model.inertia, u_rho, u_xi)
        return u_xi
