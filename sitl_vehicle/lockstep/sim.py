"""The lockstep runner: plant, motion capture, autopilot and landing logic in one
process on a simulated integer-tick clock (``t_us = k * physics_dt_us``).

``run(scenario, seed)`` returns a :class:`SimResult` with the metrics and a compact
time series at the control rate. The same seed gives the same numbers.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numba import njit

from sitl_vehicle.core.autopilot import N_DIAG, Autopilot, RoverEstimator, make_model
from sitl_vehicle.config import Scenario
from sitl_vehicle.core.ehgo import PC1
from sitl_vehicle.core.guidance import (LandingPhase, LandingState, horizontal_distance, landing_start,
                       landing_step, offset_filter_step)
from sitl_vehicle.world.plant import (CS_EVENT, CS_EVENT_REL, CS_EVENT_T, CS_EVENT_VZ, N_CS, N_STATE,
                    TouchdownEvent, disturbance_eval, plant_advance, plant_from_scenario)
from sitl_vehicle.world.rover import make_path, rover_pva


class ExitReason(Enum):
    LANDED_ON_ROVER = "landed_on_rover"
    LANDED_ON_GROUND = "landed_on_ground"
    MISSED_PLATFORM = "missed_platform"
    CRASHED = "crashed"
    DIVERGED = "diverged"
    TIMEOUT = "timeout"
    COMPLETED = "completed"   # a hover scenario that flew its whole duration


_EVENT_EXIT = {TouchdownEvent.LANDED_ON_ROVER: ExitReason.LANDED_ON_ROVER,
               TouchdownEvent.LANDED_ON_GROUND: ExitReason.LANDED_ON_GROUND,
               TouchdownEvent.CRASHED: ExitReason.CRASHED,
               TouchdownEvent.MISSED_PLATFORM: ExitReason.MISSED_PLATFORM}

PHASE_CODE = {p: i for i, p in enumerate(LandingPhase)}
POST_TOUCHDOWN_S = 1.0   # keep simulating this long after touchdown (riding the rover)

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


@dataclass
class SimResult:
    metrics: dict
    series: np.ndarray                       # (n_ticks, len(COLUMNS))
    events: list = field(default_factory=list)
    estimation_errors: tuple = ()            # (sigma_rho error, varsigma_xi error), (n, 3)


def run(sc: Scenario, seed: int, progress=None) -> SimResult:
    """Fly the scenario in lockstep. ``progress(t_s)`` is called about once a
    simulated second, if given."""
    wall0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    plant = plant_from_scenario(sc)
    path = make_path(sc.rover, rng)
    model = make_model(sc.vehicle, sc.gains)
    ap = Autopilot(model)
    rover_est = RoverEstimator(model.mats, 1.0 / sc.control_hz)
    g, v = sc.guidance, sc.vehicle

    x = np.zeros(N_STATE)
    x[0:3] = sc.initial_position_ned_m
    x[6:9] = np.radians(sc.initial_euler_deg)
    cs = np.zeros(N_CS)
    if sc.airborne:
        x[12:18] = v.hover_speed_radps
    else:
        cs[0] = 1.0
    dt_ctrl = 1.0 / sc.control_hz
    tpc = sc.ticks_per_control
    h = 1.0 / sc.physics_hz
    n_ticks = int(round(sc.duration_s * sc.control_hz))
    att_std = math.radians(sc.attitude_estimate.noise_std_deg)
    att_bias = np.radians(sc.attitude_estimate.bias_deg)

    # all measurement noise drawn up front: one generator call, same numbers per seed
    noise = rng.standard_normal((n_ticks + 1, 9))
    noise[:, 0:3] *= sc.mocap.position_std_m
    noise[:, 3:6] *= att_std
    noise[:, 6:9] *= sc.rover_mocap.position_std_m
    rv, p_m, e_m, r_m = np.empty(9), np.empty(3), np.empty(3), np.empty(3)

    def measure(k_tick: int, t: float):
        _measure(x, noise[k_tick], att_bias, path.code, path.params, path.platform_z_m, t,
                 rv, p_m, e_m, r_m)
        return rv, p_m, e_m, r_m

    # The reference system starts as a fixed anchor at the origin (a hold: the offset
    # is the hold point); the landing request switches it to the rover.
    anchor = np.zeros(3)
    rv, p_m, e_m, r_m = measure(0, 0.0)
    ap.reset(p_m, e_m, anchor, rotors_spinning=sc.airborne)
    off = np.zeros(12)
    off[0:3] = sc.initial_position_ned_m
    target = np.array(sc.initial_position_ned_m, float)
    vmax = np.array(g.max_speed_mps, float)
    vlim = vmax.copy()
    tracking_rover = False
    land = LandingState()
    t_request = None
    landing_wanted = sc.mission_kind == "land_on_rover"
    armed = True
    event_tick = None
    events: list[tuple[float, str]] = []
    series = np.full((n_ticks, len(COLUMNS)), np.nan)
    dist = np.empty(7)
    exit_reason = ExitReason.COMPLETED if not landing_wanted else ExitReason.TIMEOUT
    last_progress = -1
    k_end = n_ticks
    for k in range(n_ticks):
        t = k * dt_ctrl
        if k > 0:
            rv, p_m, e_m, r_m = measure(k, t)
        if landing_wanted and not tracking_rover and t >= sc.hover_s - 1e-9:
            # switch the reference to the rover without a jump (ehgo.rebase)
            c_old = ap.chi[PC1:PC1 + 12].reshape(4, 3).copy()
            c_new = rover_est.c.copy()
            ap.rebase(c_new, rover_est.y_prev)
            for j in range(3):
                off[3 * j:3 * j + 3] += c_old[j] - c_new[j]
            tracking_rover = True
            land = landing_start(t)
            t_request = t
            events.append((t, "landing requested: tracking the rover with z-offset"))
        rover_est.update(r_m)
        yc = r_m if tracking_rover else anchor
        if tracking_rover:
            touched = event_tick is not None
            land, cmd = landing_step(land, g.landing, t, horizontal_distance(p_m, r_m),
                                     off[2], touched_down=touched,
                                     approach_z_speed_mps=vmax[2])
            if land.t_handoff_s is not None and not any("handoff" in e[1] for e in events):
                events.append((t, "handoff: removing the z-offset"))
            target = np.array([0.0, 0.0, cmd.target_z_offset_m])
            vz = cmd.z_speed_mps
            if cmd.snap_z:
                off[2] = cmd.target_z_offset_m
                off[5] = off[8] = off[11] = 0.0
        else:
            vz = vmax[2]
        vlim[2] = vz
        offset_filter_step(off, target, vlim, g.max_accel_mps2, g.bandwidth_radps, dt_ctrl)
        w_des = ap.tick(p_m, e_m, yc, off)
        if not armed:
            w_des[:] = 0.0
            ap.w_des[:] = 0.0
        disturbance_eval(plant.dist, plant.gusts, t, dist)
        _log_row(series[k], t, x, rv, p_m, r_m, e_m, ap.chi, ap.diag, off, dist, w_des,
                 PHASE_CODE[land.phase], target[2], 1.0 if armed else 0.0)
        plant_advance(x, cs, w_des, t, tpc, h, plant.pp, plant.alloc, plant.dist,
                      plant.gusts, path.code, path.params)
        if event_tick is None and cs[CS_EVENT] != 0:
            event_tick = k
            ev = TouchdownEvent(int(cs[CS_EVENT]))
            exit_reason = _EVENT_EXIT[ev]
            events.append((float(cs[CS_EVENT_T]), f"touchdown: {exit_reason.value}"))
            armed = False            # land detector: motors off at touchdown
        if not math.isfinite(x.sum()) or abs(x[6]) > 1.4 or abs(x[7]) > 1.4 or \
                abs(x[0]) + abs(x[1]) + abs(x[2]) > 1e4:
            exit_reason = ExitReason.DIVERGED
            events.append((t, "diverged: attitude or position out of bounds"))
            k_end = k + 1
            break
        if event_tick is not None and (k - event_tick) * dt_ctrl >= POST_TOUCHDOWN_S:
            k_end = k + 1
            break
        if exit_reason is ExitReason.CRASHED and event_tick is not None:
            k_end = k + 1
            break
        if progress is not None and int(t) != last_progress:
            last_progress = int(t)
            progress(t)
    series = series[:k_end]
    _lumped_model_error(series, plant, v)
    from sitl_vehicle.lockstep.metrics import compute_metrics
    metrics = compute_metrics(sc, seed, series, cs, exit_reason, t_request, land,
                              event_tick, dt_ctrl, model)
    est_err = metrics.pop("_series_estimation_errors")
    metrics["wall_time_s"] = time.perf_counter() - wall0
    metrics["realtime_factor"] = metrics["sim_time_s"] / max(metrics["wall_time_s"], 1e-9)
    return SimResult(metrics, series, events, est_err)


@njit(cache=True)
def _measure(x, nk, att_bias, code, prm, z, t, rv, p_m, e_m, r_m) -> None:
    """Motion capture of drone and rover, and the attitude estimate, at time t."""
    rover_pva(code, prm, z, t, rv)
    for i in range(3):
        p_m[i] = x[i] + nk[i]
        e_m[i] = x[6 + i] + att_bias[i] + nk[3 + i]
        r_m[i] = rv[i] + nk[6 + i]


@njit(cache=True)
def _log_row(row, t, x, rv, p_m, r_m, e_m, chi, diag, off, dist, w_des, phase, tz, armed):
    j = 0
    row[j] = t
    j += 1
    for arr in (x, rv, p_m, r_m, e_m, chi, diag, off, dist):
        for i in range(arr.size):
            row[j] = arr[i]
            j += 1
    j += 6   # sigma_rho truth and torque error: filled after the run
    for i in range(6):
        row[j + i] = w_des[i]
    row[j + 6], row[j + 7], row[j + 8] = phase, tz, armed


def _lumped_model_error(series: np.ndarray, plant, v) -> None:
    """Fill the truth of what the observer's rotor model leaves out of thrust and
    torque (battery scale, rotor efficiency): the lumped translational disturbance
    it should estimate (sigma_rho truth) and the torque error (rotational truth)."""
    xs = series[:, cols("x", N_STATE)]
    scale = series[:, cols("dist", 7)][:, 6]
    w2 = xs[:, 12:18] ** 2
    ct = v.thrust_coeff_N_per_radps2
    ft_true = ct * (w2 * plant.dist[27:33] * scale[:, None]) @ plant.alloc.T
    ft_nom = ct * w2 @ plant.alloc.T
    phi, th, ps = xs[:, 6], xs[:, 7], xs[:, 8]
    r3v = np.stack([np.cos(phi) * np.sin(th) * np.cos(ps) + np.sin(phi) * np.sin(ps),
                    np.cos(phi) * np.sin(th) * np.sin(ps) - np.sin(phi) * np.cos(ps),
                    np.cos(phi) * np.cos(th)], axis=1)
    dist = series[:, cols("dist", 7)]
    series[:, cols("sigrho_true", 3)] = dist[:, 0:3] - (
        (ft_true[:, 0] - ft_nom[:, 0]) / v.mass_kg)[:, None] * r3v
    series[:, cols("dtau", 3)] = ft_true[:, 1:4] - ft_nom[:, 1:4]
