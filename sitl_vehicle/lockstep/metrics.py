"""Metrics of a lockstep run, from its time series (see record.COLUMNS).

Windows (stated in metrics.json as ``*_window_s``):
* tracking: the 3-D error to the commanded reference (rover + the filtered offset),
  from 1 s after convergence (the approach is over: the horizontal offset is within
  5 cm of zero, and the error is below 0.2 m) to the touchdown (or the end); for a
  hover, from 1 s to the end, against the hold point.
* estimation: from 2 s after the landing request (hover: 1 s) to the handoff (or the
  end). The rotational truth varsigma_xi is built from the definition under (9):
  sigma_xi - d2(theta_r)/dt2 + [f(theta2) - f(xi2 + theta_r_dot_hat)] plus the torque
  the observer's rotor model misses; theta_r is differentiated numerically
  (central differences at 100 Hz, a 5-sample moving average before each).
* the fixed window ``FIXED_WINDOW_S`` (10-30 s after the start), one for every
  configuration: tracking error to the commanded reference, both estimation errors
  and the saturation fractions, given (``fixed_*`` keys) only when the flight lasts
  through the whole window; bench/reproduce.py reads them from a separate tracking run
  of each configuration (``guidance.landing.rule=follow``: no handoff).
"""
from __future__ import annotations

import math

import numpy as np

from numba import njit

from sitl_vehicle.core.autopilot import D_NSAT, D_THETA_R, D_THETA_R_DOT
from sitl_vehicle.core.ehgo import SIG_RHO, VARSIGMA
from sitl_vehicle.core.geometry import euler_rate_drift, mv, psi_matrix
from sitl_vehicle.lockstep.record import COL, ExitReason, cols, diag_cols, plant_state
from sitl_vehicle.world.plant import CS_EVENT_REL, CS_EVENT_T, CS_EVENT_VZ


FIXED_WINDOW_S = (10.0, 30.0)


def _smooth(a: np.ndarray, n: int = 5) -> np.ndarray:
    k = np.ones(n) / n
    return np.stack([np.convolve(np.pad(a[:, i], (n // 2, n // 2), mode="edge"), k,
                                 mode="valid") for i in range(a.shape[1])], axis=1)


def _rms(a: np.ndarray) -> float | None:
    if a.size == 0:
        return None
    return float(np.sqrt(np.mean(np.sum(a * a, axis=1))))


def varsigma_truth(series: np.ndarray, dt: float, inertia: np.ndarray) -> np.ndarray:
    th_r = series[:, diag_cols(D_THETA_R, 3)]
    th_r_dot_hat = series[:, diag_cols(D_THETA_R_DOT, 3)]
    th_r_dot = np.gradient(_smooth(th_r), dt, axis=0)
    th_r_ddot = np.gradient(_smooth(th_r_dot), dt, axis=0)
    xs = plant_state(series)
    return _varsigma_loop(xs.euler.copy(), xs.rates.copy(), th_r_dot, th_r_ddot,
                          th_r_dot_hat.copy(), series[:, cols("dist", 7)][:, 3:6].copy(),
                          series[:, cols("dtau", 3)].copy(), inertia)


@njit(cache=True)
def _varsigma_loop(euls, rates, th_r_dot, th_r_ddot, th_r_dot_hat, sig_xi, dtau, inertia):
    out = np.empty((euls.shape[0], 3))
    for k in range(euls.shape[0]):
        eul = euls[k].copy()
        psi = psi_matrix(eul[0], eul[1])
        th2 = mv(psi, rates[k].copy())
        xi2 = th2 - th_r_dot[k]
        diff = euler_rate_drift(eul, th2, inertia) - euler_rate_drift(
            eul, xi2 + th_r_dot_hat[k], inertia)
        out[k] = sig_xi[k] - th_r_ddot[k] + diff + mv(psi, dtau[k] / inertia)
    return out


# a hover that leaves its hold point by more than this has failed (exit 'left_hold')
HOVER_HOLD_MAX_M = 0.5


def compute_metrics(sc, seed, series, cs, exit_reason, t_request, land, event_tick,
                    dt, model) -> dict:
    """The metrics of a run (the windows are in the module docstring); the estimation
    error series ride along under ``_series_estimation_errors`` for the plots."""
    t = series[:, 0]
    end_flight = event_tick if event_tick is not None else len(t)
    landing = sc.mission_kind == "land_on_rover"
    t_handoff = land.t_handoff_s
    m: dict = {"scenario": sc.name, "seed": seed,
               "success": (exit_reason is ExitReason.LANDED_ON_ROVER) if landing else
               (exit_reason is ExitReason.COMPLETED),
               "exit_reason": exit_reason.value,
               "t_request_s": t_request, "t_handoff_s": t_handoff}
    m.update(_touchdown_metrics(cs, event_tick))
    if landing and t_request is not None:
        m.update(_landing_tracking_metrics(series, t_request, end_flight, dt))
        k_est0 = int(round(t_request / dt)) + int(round(2.0 / dt))
        k_est1 = int(round(t_handoff / dt)) if t_handoff is not None else end_flight
    else:
        m.update(_hover_tracking_metrics(series, sc.initial_position_ned_m, end_flight, dt))
        k_est0, k_est1 = int(round(1.0 / dt)), end_flight
        if exit_reason is ExitReason.COMPLETED and \
                (m["hover_max_error_m"] or 0.0) > HOVER_HOLD_MAX_M:
            # flown to the end, but not held: a flyaway is a failed hover
            m["success"], m["exit_reason"] = False, ExitReason.LEFT_HOLD.value
    est, sig_err, vs_err = _estimation_metrics(series, k_est0, k_est1, dt, model.inertia)
    m.update(est)
    m.update(_actuator_metrics(series, end_flight, sc.vehicle))
    m.update(fixed_window_metrics(series, sig_err, vs_err, end_flight, dt, sc.vehicle))
    m["sim_time_s"] = float(t[-1] + dt) if t.size else 0.0
    m["_series_estimation_errors"] = (sig_err, vs_err)
    return m


def _touchdown_metrics(cs, event_tick) -> dict:
    """Where and how fast the drone met a surface (the plant's contact event), or Nones."""
    if event_tick is None:
        return {"t_touchdown_s": None, "touchdown_error_m": None,
                "touchdown_horizontal_error_m": None, "touchdown_speed_mps": None}
    rel = cs[CS_EVENT_REL:CS_EVENT_REL + 3]
    return {"t_touchdown_s": float(cs[CS_EVENT_T]),
            "touchdown_error_m": [float(v) for v in rel],
            "touchdown_horizontal_error_m": float(math.hypot(*rel[:2])),
            "touchdown_speed_mps": float(cs[CS_EVENT_VZ])}


def _landing_tracking_metrics(series, t_request, end_flight, dt) -> dict:
    """The error to the reference actually commanded (rover + the filtered offset), from
    1 s after convergence to the touchdown (or the end)."""
    t = series[:, 0]
    err = plant_state(series).position - (series[:, cols("rover", 3)]
                                          + series[:, cols("off", 3)])
    k_req = int(round(t_request / dt))
    norm = np.linalg.norm(err, axis=1)
    # converged: the approach is over (the offset is within 5 cm of its target
    # horizontally) and the drone is within 0.2 m of the reference
    off_xy = np.linalg.norm(series[:, cols("off", 2)], axis=1)
    below = np.nonzero((norm[k_req:end_flight] < 0.2)
                       & (off_xy[k_req:end_flight] < 0.05))[0]
    if not below.size:
        return {"t_converged_s": None, "tracking_window_s": None,
                "tracking_rms_m": None, "tracking_max_m": None}
    k_conv = k_req + int(below[0])
    k_a = min(k_conv + int(round(1.0 / dt)), max(end_flight - 1, k_conv))
    return {"t_converged_s": float(t[k_conv]),
            "tracking_window_s": [float(t[k_a]), float(t[max(end_flight - 1, k_a)])],
            "tracking_rms_m": _rms(err[k_a:end_flight]),
            "tracking_max_m": float(norm[k_a:end_flight].max()) if end_flight > k_a
            else None}


def fixed_window_metrics(series, sig_err, vs_err, end_flight, dt, vehicle,
                         window_s=FIXED_WINDOW_S) -> dict:
    """Tracking, estimation and saturation over ``window_s`` [t0, t1) when the flight
    (before any touchdown) covers all of it, else Nones. The tracking error is drone -
    (reference system + the offset), the reference the controller is commanded to."""
    k0, k1 = (int(round(w / dt)) for w in window_s)
    keys = ("fixed_tracking_rms_m", "fixed_sigma_rho_err_rms", "fixed_varsigma_xi_err_rms",
            "fixed_estimate_saturation_fraction", "fixed_motor_saturation_fraction")
    m = {"fixed_window_s": list(window_s), **{k: None for k in keys}}
    if end_flight < k1 or series.shape[0] < k1:
        return m
    err = plant_state(series[k0:k1]).position - (series[k0:k1, cols("rover", 3)]
                                                 + series[k0:k1, cols("off", 3)])
    act = _actuator_metrics(series[k0:k1], k1 - k0, vehicle)
    return {"fixed_window_s": list(window_s), "fixed_tracking_rms_m": _rms(err),
            "fixed_sigma_rho_err_rms": _rms(sig_err[k0:k1]),
            "fixed_varsigma_xi_err_rms": _rms(vs_err[k0:k1]),
            "fixed_estimate_saturation_fraction": act["estimate_saturation_fraction"],
            "fixed_motor_saturation_fraction": act["motor_saturation_fraction"]}


def _hover_tracking_metrics(series, hold_ned, end_flight, dt) -> dict:
    """The error to the hold point, from 1 s to the end of the flight."""
    t = series[:, 0]
    err = plant_state(series).position - np.array(hold_ned)
    k_a = int(round(1.0 / dt))
    return {"tracking_window_s": [float(t[min(k_a, len(t) - 1)]), float(t[end_flight - 1])],
            "tracking_rms_m": _rms(err[k_a:end_flight]),
            "hover_max_error_m": float(np.max(np.linalg.norm(err[k_a:end_flight], axis=1)))
            if end_flight > k_a else None}


def _estimation_metrics(series, k_est0, k_est1, dt, inertia):
    """The RMS errors of the EHGO's sigma_rho and varsigma_xi (truth under (9), see
    varsigma_truth) over [k_est0, k_est1); also returns both error series."""
    t = series[:, 0]
    chi = series[:, cols("chi", 30)]
    sig_err = chi[:, SIG_RHO:SIG_RHO + 3] - series[:, cols("sigrho_true", 3)]
    vs_err = chi[:, VARSIGMA:VARSIGMA + 3] - varsigma_truth(series, dt, inertia)
    m = {"estimation_window_s": [float(t[min(k_est0, len(t) - 1)]),
                                 float(t[max(min(k_est1, len(t)) - 1, 0)])],
         "sigma_rho_err_rms": _rms(sig_err[k_est0:k_est1]),
         "varsigma_xi_err_rms": _rms(vs_err[k_est0:k_est1])}
    return m, sig_err, vs_err


def _actuator_metrics(series, end_flight, vehicle) -> dict:
    """Attitude, motor and estimator saturation over the flight (until the touchdown)."""
    eul = plant_state(series[:end_flight]).euler
    tilt = np.degrees(np.arccos(np.clip(np.cos(eul[:, 0]) * np.cos(eul[:, 1]), -1, 1)))
    w = series[:end_flight, cols("wdes", 6)]
    wmax, wmin = vehicle.motor_speed_max_radps, vehicle.motor_speed_min_radps
    hit = np.any((w >= wmax - 1e-6) | (w <= wmin + 1e-6), axis=1)
    nsat = series[:end_flight, COL[f"diag{D_NSAT}"]]
    return {"max_tilt_deg": float(tilt.max()) if tilt.size else 0.0,
            "motor_saturation_fraction": float(hit.mean()) if hit.size else 0.0,
            "estimate_saturation_fraction": float((nsat > 0).mean()) if nsat.size else 0.0}
