"""The figures of bench/reproduce.py: one PNG per claim of the paper (matplotlib Agg).

Each function takes the runs it draws (lockstep SimResults or row summaries) and a
path, writes the PNG at a small dpi (the README links the committed copies) and
returns the path.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sitl_vehicle.core.autopilot import D_THETA_R  # noqa: E402
from sitl_vehicle.core.ehgo import SIG_RHO, VARSIGMA  # noqa: E402
from sitl_vehicle.lockstep.record import cols, diag_cols, plant_state  # noqa: E402

DPI = 90


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _td_index(res) -> int:
    t = res.series[:, 0]
    td = res.metrics.get("t_touchdown_s")
    return len(t) - 1 if td is None else min(int(round(td / (t[1] - t[0]))), len(t) - 1)


def fig2_landings(runs: list[tuple[str, object]], path: Path) -> Path:
    """Fig. 2: drone and rover from above for each configuration (seed 1), and the
    horizontal distance to the platform centre over time (log)."""
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    for i, (label, res) in enumerate(runs):
        s, m = res.series, res.metrics
        p, r = s[:, cols("x", 3)], s[:, cols("rover", 3)]
        k = _td_index(res)
        c = f"C{i}"
        axs[0].plot(p[:k + 1, 1], p[:k + 1, 0], "--", color=c, lw=1.2, label=f"drone: {label}")
        axs[0].plot(r[:k + 1, 1], r[:k + 1, 0], "-", color="k", lw=0.8)
        td = m.get("touchdown_horizontal_error_m")
        axs[0].scatter([p[k, 1]], [p[k, 0]], color=c, s=30, marker="x")
        dxy = np.hypot(p[:, 0] - r[:, 0], p[:, 1] - r[:, 1])
        txt = f"{label}: {m['exit_reason']}" + ("" if td is None else f", {100 * td:.1f} cm")
        axs[1].semilogy(s[:k + 1, 0], np.maximum(dxy[:k + 1], 1e-4), color=c, lw=1, label=txt)
    axs[0].scatter([runs[0][1].series[0, cols("x", 2)][1]], [runs[0][1].series[0, 1]],
                   color="red", s=30, label="drone start", zorder=5)
    axs[0].plot([], [], "-k", lw=0.8, label="rover platform")
    axs[0].set_xlabel("east (m)")
    axs[0].set_ylabel("north (m)")
    axs[0].set_title("Fig. 2 (from above): paths until touchdown (x)")
    axs[0].legend(fontsize=7, loc="lower right")
    axs[0].set_aspect("equal", adjustable="datalim")
    axs[1].axhline(0.04, color="tab:orange", ls="--", lw=0.8, label="4 cm handoff radius")
    axs[1].axhline(0.3, color="tab:red", ls=":", lw=0.8, label="platform edge (0.3 m)")
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylabel("horizontal distance drone - platform centre (m)")
    axs[1].set_title("seed 1; touchdown error in the legend")
    axs[1].legend(fontsize=7, loc="upper right")
    for a in axs:
        a.grid(alpha=0.3)
    return _save(fig, path)


def fig3_estimation(res, window_s, path: Path) -> Path:
    """Fig. 3: both estimation errors (sigma_rho, varsigma_xi) of a tracking run, with
    the fixed window shaded and its RMS values in the titles."""
    t, m = res.series[:, 0], res.metrics
    sig_err, vs_err = res.estimation_errors
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for i, n in enumerate("xyz"):
        axs[0].plot(t, sig_err[:, i], lw=0.7, label=f"sigma_rho {n}")
    for i, n in enumerate(("phi", "theta", "psi")):
        axs[1].plot(t, vs_err[:, i], lw=0.5, label=f"varsigma_xi {n}")
    axs[0].set_title("Fig. 3: disturbance estimation error (estimate - truth), "
                     f"RMS over {window_s[0]:.0f}-{window_s[1]:.0f} s: "
                     f"{m['fixed_sigma_rho_err_rms']:.3f} m/s^2")
    axs[1].set_title(f"RMS {m['fixed_varsigma_xi_err_rms']:.1f} rad/s^2: the truth "
                     "differentiates theta_r twice, so its noise dominates", fontsize=9)
    axs[0].set_ylabel("sigma_rho error (m/s^2)")
    axs[1].set_ylabel("varsigma_xi error (rad/s^2)")
    for a, e in zip(axs, (sig_err, vs_err)):
        lim = 4 * max(np.nanpercentile(np.abs(e[int(2 / (t[1] - t[0])):]), 95), 1e-3)
        a.set_ylim(-lim, lim)
        a.axvspan(*window_s, color="tab:green", alpha=0.08, label="fixed window")
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=4, loc="upper right")
    axs[1].set_xlabel("t (s)  (tracking run: the drone follows the rover, no handoff)")
    return _save(fig, path)


def fig1_rotational(runs: list[tuple[float, bool, object]], bound: float, path: Path) -> Path:
    """Fig. 1: varsigma_xi_hat (roll) clipped by (32), as the attitude law uses it,
    against its bound, with and without the rotor model in the observer, one row per
    tau_m (the unclipped start transient's peak in the legend); the roll tracking
    error beside it."""
    taus = sorted({tau for tau, _, _ in runs})
    fig, axs = plt.subplots(len(taus), 2, figsize=(11, 2.4 * len(taus)), sharex=True,
                            squeeze=False)
    for tau, model, res in runs:
        i = taus.index(tau)
        s = res.series
        t = s[:, 0]
        raw = s[:, cols("chi", 30)][:, VARSIGMA]
        vs = np.clip(raw, -bound, bound)         # (32): what the attitude law (33) uses
        err = np.degrees(plant_state(s).roll - s[:, diag_cols(D_THETA_R)][:, 0])
        at = 100 * res.metrics["estimate_saturation_fraction"]
        lab = ("with rotor model" if model else "w_hat = w_des") + \
            f" ({at:.0f} % at bound; unclipped peak {np.nanmax(np.abs(raw)):.0f})"
        c = "tab:blue" if model else "tab:red"
        axs[i, 0].plot(t, vs, color=c, lw=0.7, label=lab)
        axs[i, 1].plot(t, err, color=c, lw=0.7, label=lab)
        axs[i, 0].set_ylabel(f"tau_m {tau:.3f} s\nvarsigma_xi phi (rad/s^2)", fontsize=8)
        axs[i, 1].set_ylabel("phi - phi_r (deg)", fontsize=8)
    for i in range(len(taus)):
        for b in (bound, -bound):
            axs[i, 0].axhline(b, color="k", ls="--", lw=0.7)
        axs[i, 0].set_ylim(-1.4 * bound, 1.4 * bound)
        for a in axs[i]:
            a.grid(alpha=0.3)
            a.legend(fontsize=7, loc="upper right")
    axs[0, 0].set_title("Fig. 1 (full vehicle in hover): varsigma_xi_hat as the law uses it, "
                        f"clipped by (32) to +-{bound:g}", fontsize=9)
    axs[0, 1].set_title("roll tracking error")
    axs[-1, 0].set_xlabel("t (s)")
    axs[-1, 1].set_xlabel("t (s)")
    return _save(fig, path)


def fig6_tracking(res, path: Path) -> Path:
    """Fig. 6: the translational tracking error rho_1 (drone - commanded reference)."""
    s, m = res.series, res.metrics
    t = s[:, 0]
    k = _td_index(res)
    ref = s[:, cols("off", 3)] + np.where((t >= (m["t_request_s"] or 0.0))[:, None],
                                          s[:, cols("rover", 3)], 0.0)
    err = (s[:, cols("x", 3)] - ref)[:k + 1]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for i, n in enumerate("xyz"):
        ax.plot(t[:k + 1], 100 * err[:, i], lw=0.9, label=n)
    e = m.get("touchdown_error_m")
    ax.set_title(f"Fig. 6: tracking error, {m['scenario']} seed {m['seed']}; error to the "
                 "platform at touchdown " + ("-" if e is None else
                                              "[" + ", ".join(f"{100 * v:.1f}" for v in e)
                                              + "] cm"))
    for key, c in (("t_request_s", "gray"), ("t_handoff_s", "tab:orange")):
        if m.get(key) is not None:
            ax.axvline(m[key], color=c, ls=":", lw=1, label=key[2:-2])
    ax.set_ylabel("drone - (rover + offset) (cm)")
    ax.set_xlabel("t (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def fig7_8_estimates(res, path: Path) -> Path:
    """Figs. 7 and 8: the EHGO's rotational and translational disturbance estimates
    during a flight (truth dashed for sigma_rho); the battery drain shows in z."""
    s, m = res.series, res.metrics
    t = s[:, 0]
    k = _td_index(res)
    chi = s[:, cols("chi", 30)]
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for i, n in enumerate(("phi", "theta", "psi")):
        axs[0].plot(t[:k], chi[:k, VARSIGMA + i], lw=0.6, label=f"varsigma_xi hat {n}")
    tr = s[:, cols("sigrho_true", 3)]
    for i, n in enumerate("xyz"):
        axs[1].plot(t[:k], chi[:k, SIG_RHO + i], lw=0.8, color=f"C{i}", label=f"sigma_rho hat {n}")
        axs[1].plot(t[:k], tr[:k, i], lw=0.8, ls="--", color=f"C{i}")
    axs[0].set_title(f"Fig. 7: rotational disturbance estimate ({m['scenario']} seed {m['seed']})")
    axs[1].set_title("Fig. 8: translational disturbance estimate (dashed: truth, incl. the "
                     "battery's thrust loss in z)", fontsize=9)
    axs[0].set_ylabel("rad/s^2")
    axs[1].set_ylabel("m/s^2")
    axs[1].set_xlabel("t (s)")
    for a in axs:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=3, loc="upper right")
    return _save(fig, path)


def fig9_landings(runs: list[tuple[str, object]], path: Path) -> Path:
    """Fig. 9: several landings from different start points on different rover paths,
    seen from above: drone dashed, rover solid, red dots where the landing was asked."""
    fig, ax = plt.subplots(figsize=(7, 6))
    for i, (label, res) in enumerate(runs):
        s, m = res.series, res.metrics
        k = _td_index(res)
        p, r = s[:k + 1, cols("x", 3)], s[:k + 1, cols("rover", 3)]
        c = f"C{i}"
        kr = int(round((m["t_request_s"] or 0.0) / (s[1, 0] - s[0, 0])))
        td = m.get("touchdown_horizontal_error_m")
        ax.plot(p[kr:, 1], p[kr:, 0], "--", color=c, lw=1.2,
                label=f"{label}: " + ("-" if td is None else f"{100 * td:.1f} cm"))
        ax.plot(r[:, 1], r[:, 0], "-", color=c, lw=0.8, alpha=0.7)
        ax.scatter([p[kr, 1], r[kr, 1]], [p[kr, 0], r[kr, 0]], color="red", s=18, zorder=5)
        ax.scatter([p[-1, 1]], [p[-1, 0]], color="green", s=30, marker="x", zorder=5)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Fig. 9: landings from several starts (drone dashed, rover solid;\n"
                 "red: at the landing request, green x: touchdown; legend: error)", fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def rows_summary(rows: list[dict], title: str, path: Path) -> Path:
    """A claim's rows side by side: touchdown error and fixed-window tracking RMS,
    median with the seeds' min-max, and how many seeds landed."""
    labels = [f"{r['label']}  [{r['landed']}/{r['n']}]" for r in rows]
    fig, axs = plt.subplots(1, 2, figsize=(11, 0.45 * len(rows) + 1.4), sharey=True)
    y = np.arange(len(rows))
    for a, key, name in ((axs[0], "td_cm", "touchdown error (cm)"),
                         (axs[1], "fx_trk_cm", "tracking RMS 10-30 s (cm, log)")):
        for j, r in enumerate(rows):
            v = r.get(key)
            if v is None:
                a.text(0.02, j, "none (no touchdown / diverged)", transform=a.get_yaxis_transform(),
                       va="center", fontsize=7, color="gray")
                continue
            med, lo, hi = v
            a.errorbar([med], [j], xerr=[[med - lo], [hi - med]], fmt="o", color="C0", capsize=3)
        a.set_xlabel(name)
        a.grid(alpha=0.3)
    axs[1].set_xscale("log")
    axs[0].axvline(30, color="tab:red", ls=":", lw=0.8)
    axs[0].set_yticks(y, labels, fontsize=8)
    axs[0].invert_yaxis()
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig1_rotational_only(runs: list[tuple[float, bool, object]], path: Path) -> Path:
    """Fig. 1 in the paper's setup (lockstep/rotational.py: the rotational subsystem
    alone): the clipped varsigma_xi_hat (roll) the attitude law uses, against its
    bound, with and without the rotor model, one row per tau_m; the roll beside it."""
    taus = sorted({tau for tau, _, _ in runs})
    fig, axs = plt.subplots(len(taus), 2, figsize=(11, 2.2 * len(taus)), sharex=True,
                            squeeze=False)
    bound = runs[0][2].bound
    for tau, model, r in runs:
        i = taus.index(tau)
        lab = ("with rotor model" if model else "w_hat = w_des") + \
            f" ({100 * r.at_bound_fraction():.0f} % at bound)"
        c = "tab:blue" if model else "tab:red"
        axs[i, 0].plot(r.t, r.varsigma_used[:, 0], color=c, lw=0.7, label=lab)
        axs[i, 1].plot(r.t, np.degrees(r.eul[:, 0]), color=c, lw=0.7, label=lab)
        axs[i, 0].set_ylabel(f"tau_m {tau:.3f} s\nvarsigma_xi phi (rad/s^2)", fontsize=8)
        axs[i, 1].set_ylabel("phi (deg)", fontsize=8)
    for i in range(len(taus)):
        for b in (bound, -bound):
            axs[i, 0].axhline(b, color="k", ls="--", lw=0.7)
        axs[i, 0].set_ylim(-1.3 * bound, 1.3 * bound)
        for a in axs[i]:
            a.grid(alpha=0.3)
            a.legend(fontsize=7, loc="upper right")
    axs[0, 0].set_title("Fig. 1, rotational subsystem alone: varsigma_xi_hat as used "
                        f"(clipped by (32) to +-{bound:g})", fontsize=9)
    axs[0, 1].set_title("roll (reference 0), no translation, no disturbance", fontsize=9)
    axs[-1, 0].set_xlabel("t (s)")
    axs[-1, 1].set_xlabel("t (s)")
    return _save(fig, path)
