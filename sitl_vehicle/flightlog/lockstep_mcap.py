"""``flight.mcap`` of a lockstep run (``sitl-vehicle sim``), from its 100 Hz series."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from sitl_vehicle.core.ehgo import PC2, RHO1, RHO2, SIG_RHO, VARSIGMA
from sitl_vehicle.core.geometry import euler_to_quaternion_tuple
from sitl_vehicle.core.guidance import LandingPhase
from sitl_vehicle.flightlog.channels import FlightLog
from sitl_vehicle.lockstep.record import COL, cols, plant_state

PHASES = [p.name.lower() for p in LandingPhase]


def _l(a) -> list:
    return [None if not np.isfinite(v) else float(v) for v in a]


def write(series: np.ndarray, metrics: dict, path: Path) -> dict:
    """Write the run's channels (channels.py) into ``path``; returns the message count
    per topic."""
    log = FlightLog(path)
    try:
        xs = plant_state(series)
        pos, vel, eul = xs.position, xs.velocity, xs.euler
        rover = series[:, cols("rover", 9)]
        pm, chi = series[:, cols("pm", 3)], series[:, cols("chi", 30)]
        off, sig_true = series[:, cols("off", 3)], series[:, cols("sigrho_true", 3)]
        t_req = metrics.get("t_request_s")
        last_phase = None
        for k in range(series.shape[0]):
            t = float(series[k, COL["t"]])
            t_ns = int(round(t * 1e9))
            after = t_req is not None and t >= t_req
            ref = off[k] + (rover[k, 0:3] if after else 0.0)
            log.reference = tuple(ref) if np.all(np.isfinite(ref)) else None
            log.target = tuple(rover[k, 0:3] + np.array([0.0, 0.0, off[k, 2]])) \
                if np.all(np.isfinite(off[k])) else None
            log.pose("rover", "truth", t_ns, tuple(rover[k, 0:3]))
            log.pose("drone", "truth", t_ns, tuple(pos[k]), euler_to_quaternion_tuple(*eul[k]))
            if np.all(np.isfinite(pm[k])):
                log.pose("drone", "mocap", t_ns, tuple(pm[k]),
                         euler_to_quaternion_tuple(*series[k, cols("eulm", 3)]))
            rm = series[k, cols("rm", 3)]
            if np.all(np.isfinite(rm)):
                log.pose("rover", "mocap", t_ns, tuple(rm))
            if k % 10 == 0:
                log.record("/drone/estimate", t_ns, {
                    "t_s": t, "p_est": _l(chi[k, RHO1:RHO1 + 3]), "p_true": _l(pos[k]),
                    "v_est": _l(chi[k, RHO2:RHO2 + 3]), "v_true": _l(vel[k]),
                    "p_err_m": float(np.linalg.norm(chi[k, RHO1:RHO1 + 3] - pos[k]))})
                log.record("/drone/ehgo", t_ns, {
                    "t_s": t, "sigma_rho_hat": _l(chi[k, SIG_RHO:SIG_RHO + 3]),
                    "sigma_rho_true": _l(sig_true[k]),
                    "varsigma_xi_hat": _l(chi[k, VARSIGMA:VARSIGMA + 3]),
                    "rover_v_hat": _l(chi[k, PC2:PC2 + 3]), "rover_v_true": _l(rover[k, 3:6])})
            phase = int(series[k, COL["phase"]]) if np.isfinite(series[k, COL["phase"]]) else 0
            if k % 100 == 0 or phase != last_phase:
                log.record("/vehicle/mode", t_ns, {"t_s": t, "armed": bool(series[k, COL["armed"]]),
                                                   "mode": "lockstep"})
                log.record("/supervisor/state", t_ns, {"t_s": t, "phase": PHASES[phase]})
                last_phase = phase
        return dict(log.counts)
    finally:
        log.close()
