"""Figures of a lockstep run, like the paper's Figs. 1-3 (PNG, matplotlib Agg)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sitl_vehicle.core.autopilot import D_THETA_R  # noqa: E402
from sitl_vehicle.core.ehgo import VARSIGMA  # noqa: E402
from sitl_vehicle.lockstep.record import cols, diag_cols, plant_state  # noqa: E402


def _marks(ax, metrics):
    for key, color, label in (("t_request_s", "tab:gray", "landing request"),
                              ("t_handoff_s", "tab:orange", "handoff"),
                              ("t_touchdown_s", "tab:green", "touchdown")):
        if metrics.get(key) is not None:
            ax.axvline(metrics[key], color=color, ls=":", lw=1, label=label)


def until_touchdown(t: np.ndarray, metrics: dict, *series: np.ndarray) -> list[np.ndarray]:
    """Copies of ``series`` (rows of ``t``) ending at the touchdown: NaN after it. A
    landed drone rides the platform (the plant holds it there), but what is tracked
    then is no flight: its reference becomes its own position once it disarms (the
    error read the rover's whole position, -16 m), and its attitude is the surface's
    against the controller's idle demand (12 deg)."""
    out = [np.array(x, dtype=float, copy=True) for x in series]
    td = metrics.get("t_touchdown_s")
    if td is not None:
        after = t > td + 1e-9
        for x in out:
            x[after] = np.nan
    return out


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _finish(axs, metrics, ncol: int) -> None:
    for a in axs:
        _marks(a, metrics)
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=ncol, loc="upper right")


def plot_run(series: np.ndarray, metrics: dict, est_err, out_dir: Path) -> list[Path]:
    """Write the run's figures into out_dir (Figs. 2, 3, 6, 1 in this order)."""
    out_dir = Path(out_dir)
    return [plot_trajectory_3d(series, metrics, out_dir / "fig2_trajectory_3d.png"),
            plot_disturbance_errors(series, metrics, est_err,
                                    out_dir / "fig3_disturbance_errors.png"),
            plot_tracking_error(series, metrics, out_dir / "fig6_tracking_error.png"),
            plot_rotational(series, metrics, out_dir / "fig1_rotational.png")]


def plot_trajectory_3d(series: np.ndarray, metrics: dict, path: Path) -> Path:
    """Fig. 2: the 3-D trajectories of drone and rover (NED plotted with up positive)."""
    t = series[:, 0]
    p = plant_state(series).position
    rover = series[:, cols("rover", 3)]
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(p[:, 0], p[:, 1], -p[:, 2], "--", color="tab:blue", label="hexrotor")
    ax.plot(rover[:, 0], rover[:, 1], -rover[:, 2], "-", color="k", label="rover platform")
    ax.scatter([p[0, 0], rover[0, 0]], [p[0, 1], rover[0, 1]], [-p[0, 2], -rover[0, 2]],
               color="red", s=25, label="start")
    if metrics.get("t_touchdown_s") is not None:
        k = min(int(round(metrics["t_touchdown_s"] / (t[1] - t[0]))), len(t) - 1)
        ax.scatter([p[k, 0]], [p[k, 1]], [-p[k, 2]], color="green", s=40, label="touchdown")
    ax.set_xlabel("north (m)")
    ax.set_ylabel("east (m)")
    ax.set_zlabel("up (m)")
    ax.set_title(f"{metrics['scenario']} seed {metrics['seed']}: {metrics['exit_reason']}")
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def plot_disturbance_errors(series: np.ndarray, metrics: dict, est_err, path: Path) -> Path:
    """Fig. 3: the disturbance estimation errors (sigma_rho, varsigma_xi) while flying,
    not after the touchdown."""
    t = series[:, 0]
    sig_err, vs_err = (e.copy() for e in est_err)
    if metrics.get("t_touchdown_s") is not None:
        landed = t >= metrics["t_touchdown_s"]
        sig_err[landed] = np.nan
        vs_err[landed] = np.nan
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for i, name in enumerate("xyz"):
        axs[0].plot(t, sig_err[:, i], lw=0.8, label=f"sigma_rho {name}")
        axs[1].plot(t, vs_err[:, i], lw=0.8, label=f"varsigma_xi {['phi', 'theta', 'psi'][i]}")
    axs[0].set_ylabel("m/s^2")
    axs[1].set_ylabel("rad/s^2")
    axs[0].set_title("Disturbance estimation error (estimate - truth)")
    lim0 = 4 * max(np.nanpercentile(np.abs(sig_err), 95), 1e-3)
    lim1 = 4 * max(np.nanpercentile(np.abs(vs_err), 95), 1e-3)
    axs[0].set_ylim(-lim0, lim0)
    axs[1].set_ylim(-lim1, lim1)
    _finish(axs, metrics, ncol=4)
    axs[1].set_xlabel("t (s)")
    return _save(fig, path)


def plot_tracking_error(series: np.ndarray, metrics: dict, path: Path) -> Path:
    """Fig. 6 style: the drone minus the commanded reference, which is the anchor
    (origin) + offset before the landing request and the rover + offset after it."""
    t = series[:, 0]
    p = plant_state(series).position
    rover = series[:, cols("rover", 3)]
    ref = series[:, cols("off", 3)].copy()
    if metrics.get("t_request_s") is not None:
        after = t >= metrics["t_request_s"] - 1e-9
        ref[after] += rover[after]
    err, dxy = until_touchdown(t, metrics, p - ref,
                               np.hypot(p[:, 0] - rover[:, 0], p[:, 1] - rover[:, 1]))
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for i, name in enumerate("xyz"):
        axs[0].plot(t, err[:, i], lw=0.9, label=f"{name}")
    axs[0].set_ylabel("error (m)")
    axs[0].set_title("Tracking error: drone - (rover + offset)"
                     + (", until the touchdown" if metrics.get("t_touchdown_s") else ""))
    n = np.linalg.norm(err, axis=1)
    axs[1].semilogy(t, np.maximum(n, 1e-5), lw=0.9, color="k", label="|error| 3-D")
    axs[1].semilogy(t, np.maximum(dxy, 1e-5), lw=0.9, color="tab:purple",
                    label="horizontal distance to rover")
    axs[1].axhline(0.04, color="tab:orange", lw=0.8, ls="--", label="4 cm")
    axs[1].set_ylabel("m")
    axs[1].set_xlabel("t (s)")
    if metrics.get("tracking_window_s"):
        for a in axs:
            a.axvspan(*metrics["tracking_window_s"], color="tab:green", alpha=0.07)
    _finish(axs, metrics, ncol=3)
    return _save(fig, path)


def plot_rotational(series: np.ndarray, metrics: dict, path: Path) -> Path:
    """Fig. 1 style: the rotational disturbance estimate and the attitude tracking error."""
    t = series[:, 0]
    eul = plant_state(series).euler
    vs_hat, att_err = until_touchdown(
        t, metrics, series[:, cols("chi", 30)][:, VARSIGMA:VARSIGMA + 3],
        np.degrees(eul - series[:, diag_cols(D_THETA_R, 3)]))
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for i, name in enumerate(("phi", "theta", "psi")):
        axs[0].plot(t, vs_hat[:, i], lw=0.8, label=f"varsigma_xi hat {name}")
        axs[1].plot(t, att_err[:, i], lw=0.8, label=f"{name} - {name}_r")
    axs[0].set_ylabel("rad/s^2")
    axs[1].set_ylabel("deg")
    axs[0].set_title("Rotational disturbance estimate and attitude tracking error"
                     + (", until the touchdown" if metrics.get("t_touchdown_s") else ""))
    _finish(axs, metrics, ncol=3)
    axs[1].set_xlabel("t (s)")
    return _save(fig, path)
