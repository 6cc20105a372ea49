"""The hexrotor plant: rigid body (eqs. 1-3, 10-11), ESC lag (16), allocation (15),
disturbances, and contact with the ground and the rover's platform.

State ``x`` (18,): p_ned_m(3), v_ned_mps(3), eul_rad(3) (ZYX), omega_frd_radps(3),
rotor speeds w_radps(6). Integration is fixed-step RK4; the contact model acts
between steps. Everything here is compiled with numba and free of I/O and clocks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numba import njit

from sitl_vehicle.config import DisturbanceParams, Scenario, VehicleParams
from sitl_vehicle.core.geometry import allocation_matrix, mv
from sitl_vehicle.world.rover import rover_pva

N_STATE = 18
IX_P, IX_V, IX_EUL, IX_OMEGA, IX_W = 0, 3, 6, 9, 12


class ContactMode(IntEnum):
    AIRBORNE = 0
    ON_GROUND = 1
    ON_PLATFORM = 2


class TouchdownEvent(IntEnum):
    NONE = 0
    LANDED_ON_ROVER = 1
    LANDED_ON_GROUND = 2
    CRASHED = 3
    MISSED_PLATFORM = 4


# contact state vector layout
CS_MODE, CS_ATTACH_X, CS_ATTACH_Y, CS_EVENT, CS_EVENT_T, CS_EVENT_VZ = 0, 1, 2, 3, 4, 5
CS_EVENT_REL = 6  # 3 entries: drone minus platform centre at the event
N_CS = 9

# plant parameter vector layout
PP_M, PP_G, PP_CT, PP_TAU, PP_WMIN, PP_WMAX, PP_J = 0, 1, 2, 3, 4, 5, 6
PP_TD_MAX, PP_BODY_R, PP_HALF, PP_PLAT_Z = 9, 10, 11, 12
N_PP = 13


@dataclass(frozen=True)
class PlantModel:
    """Arrays derived once from the parameters for the compiled plant."""
    pp: np.ndarray       # (N_PP,)
    alloc: np.ndarray    # M of (15), (4, 6)
    dist: np.ndarray     # disturbance terms, see disturbance_eval
    gusts: np.ndarray    # (n, 5): t0, duration, peak xyz


def disturbance_array(d: DisturbanceParams) -> tuple[np.ndarray, np.ndarray]:
    dist = np.concatenate([d.sigma_rho_amplitude_mps2, d.sigma_rho_omega_radps,
                           d.sigma_rho_phase_rad, d.sigma_rho_constant_mps2,
                           d.sigma_xi_amplitude_radps2, d.sigma_xi_omega_radps,
                           d.sigma_xi_phase_rad, d.sigma_xi_constant_radps2,
                           [d.thrust_scale_initial, d.thrust_scale_rate_per_s,
                            d.thrust_scale_min], d.rotor_efficiency]).astype(np.float64)
    gusts = np.array([[g.t_s, g.duration_s, *g.peak_mps2] for g in d.gusts],
                     dtype=np.float64).reshape(-1, 5)
    return dist, gusts


def make_plant(v: VehicleParams, d: DisturbanceParams, platform_z_m: float,
               platform_half_size_m: float) -> PlantModel:
    pp = np.zeros(N_PP)
    pp[PP_M], pp[PP_G], pp[PP_CT], pp[PP_TAU] = (v.mass_kg, v.gravity_mps2,
                                                 v.thrust_coeff_N_per_radps2, v.motor_tau_s)
    pp[PP_WMIN], pp[PP_WMAX] = v.motor_speed_min_radps, v.motor_speed_max_radps
    pp[PP_J:PP_J + 3] = v.inertia_diag_kgm2
    pp[PP_TD_MAX], pp[PP_BODY_R] = v.max_touchdown_speed_mps, v.arm_length_m
    pp[PP_HALF], pp[PP_PLAT_Z] = platform_half_size_m, platform_z_m
    dist, gusts = disturbance_array(d)
    alloc = allocation_matrix(v.arm_length_m, v.drag_coeff_m, v.rotor_angles_deg,
                              v.rotor_spin)
    return PlantModel(pp, alloc, dist, gusts)


def plant_from_scenario(sc: Scenario) -> PlantModel:
    return make_plant(sc.vehicle, sc.disturbance, sc.rover.platform_z_m,
                      sc.rover.platform_half_size_m)


@njit(cache=True)
def disturbance_eval(dist: np.ndarray, gusts: np.ndarray, t: float, out: np.ndarray) -> None:
    """out[0:3] sigma_rho (m/s^2, NED, eq. 10), out[3:6] sigma_xi (rad/s^2, eq. 3),
    out[6] thrust scale (battery), all at time t (s)."""
    for i in range(3):
        out[i] = dist[i] * math.sin(dist[3 + i] * t + dist[6 + i]) + dist[9 + i]
        out[3 + i] = dist[12 + i] * math.sin(dist[15 + i] * t + dist[18 + i]) + dist[21 + i]
    for k in range(gusts.shape[0]):
        t0, dur = gusts[k, 0], gusts[k, 1]
        if t0 <= t <= t0 + dur:
            shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / dur))
            for i in range(3):
                out[i] += gusts[k, 2 + i] * shape
    s0, rate, smin = dist[24], dist[25], dist[26]
    s = s0 + rate * t
    lo, hi = min(s0, smin), max(s0, smin)
    out[6] = min(max(s, lo), hi)


@njit(cache=True)
def thrust_and_torque(w: np.ndarray, scale: float, dist: np.ndarray, ct: float,
                      alloc: np.ndarray) -> np.ndarray:
    """[v_f; tau] = C_T M w_s (15) with each rotor's efficiency and the thrust scale."""
    ws = np.empty(6)
    for i in range(6):
        ws[i] = scale * dist[27 + i] * w[i] * w[i]
    return ct * mv(alloc, ws)


@njit(cache=True)
def plant_deriv_into(x: np.ndarray, w_cmd: np.ndarray, t: float, pp: np.ndarray,
                     alloc: np.ndarray, dist: np.ndarray, gusts: np.ndarray,
                     d: np.ndarray, dx: np.ndarray) -> None:
    """dx/dt of the free-flying hexrotor into ``dx``; ``w_cmd`` (6,) already within
    the motor limits; ``d`` (7,) is scratch space. Scalar code: no allocation."""
    disturbance_eval(dist, gusts, t, d)
    ct, scale = pp[PP_CT], d[6]
    vf = tx = ty = tz = 0.0
    for i in range(6):
        f = ct * scale * dist[27 + i] * x[12 + i] * x[12 + i]
        vf += alloc[0, i] * f
        tx += alloc[1, i] * f
        ty += alloc[2, i] * f
        tz += alloc[3, i] * f
    phi, th, ps = x[6], x[7], x[8]
    sp, cp, st, cth = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
    ss, cs_ = math.sin(ps), math.cos(ps)
    a = -vf / pp[PP_M]
    dx[0], dx[1], dx[2] = x[3], x[4], x[5]
    dx[3] = a * (cp * st * cs_ + sp * ss) + d[0]                     # eq. (10), (11)
    dx[4] = a * (cp * st * ss - sp * cs_) + d[1]
    dx[5] = a * cp * cth + pp[PP_G] + d[2]
    p_, q, r = x[9], x[10], x[11]
    tt = st / cth
    dx[6] = p_ + sp * tt * q + cp * tt * r                             # eq. (2)
    dx[7] = cp * q - sp * r
    dx[8] = (sp * q + cp * r) / cth
    jx, jy, jz = pp[PP_J], pp[PP_J + 1], pp[PP_J + 2]
    # eq. (1), plus the Euler-rate disturbance of (3) mapped to body rates by Psi^-1
    dx[9] = (tx - (q * jz * r - r * jy * q)) / jx + d[3] - st * d[5]
    dx[10] = (ty - (r * jx * p_ - p_ * jz * r)) / jy + cp * d[4] + sp * cth * d[5]
    dx[11] = (tz - (p_ * jy * q - q * jx * p_)) / jz - sp * d[4] + cp * cth * d[5]
    tau = pp[PP_TAU]
    for i in range(6):
        dx[12 + i] = (w_cmd[i] - x[12 + i]) / tau                    # eq. (16)


@njit(cache=True)
def plant_deriv(x: np.ndarray, w_cmd: np.ndarray, t: float, pp: np.ndarray,
                alloc: np.ndarray, dist: np.ndarray, gusts: np.ndarray) -> np.ndarray:
    """dx/dt of the free-flying hexrotor (allocating wrapper of plant_deriv_into)."""
    dx = np.empty(N_STATE)
    plant_deriv_into(x, w_cmd, t, pp, alloc, dist, gusts, np.empty(7), dx)
    return dx


@njit(cache=True)
def rk4_step(x: np.ndarray, w_cmd: np.ndarray, t: float, h: float, pp: np.ndarray,
             alloc: np.ndarray, dist: np.ndarray, gusts: np.ndarray,
             work: np.ndarray) -> None:
    """One classic RK4 step of h seconds, in place; ``work`` is (5, N_STATE) scratch."""
    d = np.empty(7)
    k1, k2, k3, k4, xt = work[0], work[1], work[2], work[3], work[4]
    plant_deriv_into(x, w_cmd, t, pp, alloc, dist, gusts, d, k1)
    for i in range(N_STATE):
        xt[i] = x[i] + 0.5 * h * k1[i]
    plant_deriv_into(xt, w_cmd, t + 0.5 * h, pp, alloc, dist, gusts, d, k2)
    for i in range(N_STATE):
        xt[i] = x[i] + 0.5 * h * k2[i]
    plant_deriv_into(xt, w_cmd, t + 0.5 * h, pp, alloc, dist, gusts, d, k3)
    for i in range(N_STATE):
        xt[i] = x[i] + h * k3[i]
    plant_deriv_into(xt, w_cmd, t + h, pp, alloc, dist, gusts, d, k4)
    for i in range(N_STATE):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def _hold_on_surface(x: np.ndarray, cs: np.ndarray, rv: np.ndarray) -> None:
    """A landed drone sits level on its surface and moves with it."""
    if cs[CS_MODE] == 2:
        x[0], x[1], x[2] = rv[0] + cs[CS_ATTACH_X], rv[1] + cs[CS_ATTACH_Y], rv[2]
        x[3], x[4], x[5] = rv[3], rv[4], rv[5]
    else:
        x[2] = 0.0
        x[3], x[4], x[5] = 0.0, 0.0, 0.0
    x[6], x[7] = 0.0, 0.0
    x[9], x[10], x[11] = 0.0, 0.0, 0.0


@njit(cache=True)
def _record(cs: np.ndarray, code: int, t: float, vz: float, x: np.ndarray,
            rv: np.ndarray) -> None:
    if cs[CS_EVENT] == 0:
        cs[CS_EVENT], cs[CS_EVENT_T], cs[CS_EVENT_VZ] = code, t, vz
        for i in range(3):
            cs[CS_EVENT_REL + i] = x[i] - rv[i]


@njit(cache=True)
def plant_advance(x: np.ndarray, cs: np.ndarray, w_des: np.ndarray, t0: float, n: int,
                  h: float, pp: np.ndarray, alloc: np.ndarray, dist: np.ndarray,
                  gusts: np.ndarray, rcode: int, rprm: np.ndarray) -> None:
    """Advance the plant ``n`` RK4 steps of ``h`` s from t0 with rotor command
    ``w_des`` held (zero-order hold of the 100 Hz controller), in place.

    Contact: crossing the platform top inside its footprint is a touchdown on the
    rover (or a crash above ``max_touchdown_speed``); crossing it with the airframe
    overlapping the edge is a miss; reaching z = 0 elsewhere is a ground touchdown.
    The first event is recorded in ``cs``; a landed drone rides with its surface
    until its thrust exceeds its weight.
    """
    w_cmd = np.empty(6)
    for i in range(6):
        w_cmd[i] = min(max(w_des[i], pp[PP_WMIN]), pp[PP_WMAX])
    rv = np.empty(9)
    half, zp, body_r = pp[PP_HALF], pp[PP_PLAT_Z], pp[PP_BODY_R]
    d = np.empty(7)
    work = np.empty((5, N_STATE))
    for k in range(n):
        t = t0 + k * h
        if cs[CS_MODE] != 0:
            # landed: lift off once the thrust along the vertical exceeds the weight
            disturbance_eval(dist, gusts, t, d)
            ft = thrust_and_torque(x[IX_W:IX_W + 6], d[6], dist, pp[PP_CT], alloc)
            x[12:18] += h * (w_cmd - x[12:18]) / pp[PP_TAU]
            rover_pva(rcode, rprm, zp, t + h, rv)
            if ft[0] / pp[PP_M] > pp[PP_G] + d[2] + 1e-6:
                cs[CS_MODE] = 0
            else:
                _hold_on_surface(x, cs, rv)
            continue
        z_before = x[2]
        rk4_step(x, w_cmd, t, h, pp, alloc, dist, gusts, work)
        x[8] = x[8] - 2.0 * math.pi * math.floor((x[8] + math.pi) / (2.0 * math.pi))
        rover_pva(rcode, rprm, zp, t + h, rv)
        dx, dy = x[0] - rv[0], x[1] - rv[1]
        if z_before <= zp < x[2]:
            vz_rel = x[5] - rv[5]
            if abs(dx) <= half and abs(dy) <= half:
                if vz_rel > pp[PP_TD_MAX]:
                    _record(cs, 3, t + h, vz_rel, x, rv)
                else:
                    _record(cs, 1, t + h, vz_rel, x, rv)
                cs[CS_MODE] = 2
                cs[CS_ATTACH_X], cs[CS_ATTACH_Y] = dx, dy
                _hold_on_surface(x, cs, rv)
                continue
            if abs(dx) <= half + body_r and abs(dy) <= half + body_r:
                _record(cs, 4, t + h, vz_rel, x, rv)
        if x[2] >= 0.0:
            vz = x[5]
            _record(cs, 3 if vz > pp[PP_TD_MAX] else 2, t + h, vz, x, rv)
            cs[CS_MODE] = 1
            _hold_on_surface(x, cs, rv)
