"""Run folders: ``gcs log list``, ``gcs log plot RUN`` (figures like the paper's
Figs. 6-9 from the tlogs) and ``gcs log export RUN --csv``."""
from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from gcs.common import EXIT_OK, CliError, say

os.environ.setdefault("MAVLINK20", "1")


def runs(base: Path = Path("runs")) -> list[Path]:
    if not base.exists():
        return []
    found = {p.parent for p in base.rglob("*.tlog")}
    return sorted(found, key=lambda p: p.stat().st_mtime)


def _pick(run: str | None, base: Path = Path("runs")) -> Path:
    """RUN as given (a path), else by its name under runs/ (``20261218-084649``, as the
    figures and ``gcs log list`` name it); default the newest run."""
    if run:
        for p in (Path(run), base / run):
            if p.is_dir():
                return p
        raise CliError(f"no run folder {run} (nor {base / run}); 'gcs log list' shows them")
    all_runs = runs()
    if not all_runs:
        raise CliError("no run folders with tlogs under runs/")
    return all_runs[-1]


def read_tlog(path: Path) -> dict[str, list]:
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(path), dialect="common")
    out: dict[str, list] = {}
    while True:
        try:
            m = log.recv_match()
        except Exception:
            break                    # a truncated last record (killed process): stop there
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            continue
        out.setdefault(m.get_type(), []).append(m)
    return out


def cmd_log(args) -> int:
    if args.action == "list":
        rs = runs()
        if not rs:
            say("no runs under runs/")
        for r in rs:
            tl = sorted(r.glob("*.tlog"))
            size = sum(f.stat().st_size for f in tl) / 1e6
            say(f"{r}  {', '.join(f.name for f in tl)}  {size:.1f} MB")
        return EXIT_OK
    run = _pick(args.run)
    if args.action == "export":
        from gcs.commands.log_mcap import check_export, export_mcap   # --mcap: flight.mcap
        check_export(args)
        if args.mcap:
            export_mcap(run)
        if not args.csv:
            return EXIT_OK
    if args.action == "export":
        for tl in sorted(run.glob("*.tlog")):
            n = 0
            out_dir = run / f"{tl.stem}_csv"
            out_dir.mkdir(exist_ok=True)
            for typ, msgs in read_tlog(tl).items():
                fields = msgs[0].get_fieldnames()
                with open(out_dir / f"{typ}.csv", "w", newline="") as f:
                    w = csv.writer(f)
                    w.writerow(["timestamp", "src_system", "src_component", *fields])
                    for m in msgs:
                        w.writerow([f"{m._timestamp:.6f}", m.get_srcSystem(),
                                    m.get_srcComponent(), *[_plain(getattr(m, k)) for k in fields]])
                n += 1
            say(f"exported {tl.name} -> {out_dir}/ ({n} message type{'s' if n != 1 else ''})")
        return EXIT_OK
    files = plot_run(run)
    for f in files:
        say(f"wrote {f}")
    return EXIT_OK


def _plain(v):
    if isinstance(v, (bytes, bytearray)):
        return v.decode(errors="replace").rstrip("\x00")
    if isinstance(v, (list, tuple)):
        return " ".join(str(x) for x in v)
    return v


def plot_run(run: Path) -> list[Path]:
    """Figures like the paper's Figs. 6-9 from the run's drone (and rover) tlog."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    drones = sorted(run.glob("drone*.tlog"))
    rovers = sorted(run.glob("rover*.tlog"))
    if not drones:
        raise CliError(f"{run}: no drone tlog")
    d = read_tlog(drones[0])
    r = read_tlog(rovers[0]) if rovers else {}
    sysid = int(drones[0].stem.replace("drone", "") or 1)
    lp = _series(d.get("LOCAL_POSITION_NED", []), sysid, ("x", "y", "z"))
    rp = _series(r.get("LOCAL_POSITION_NED", []), sysid + 1, ("x", "y", "z")) if r else \
        np.zeros((0, 4))
    if len(lp) == 0:
        raise CliError(f"{run}: the drone tlog has no LOCAL_POSITION_NED")
    files = []
    for name, draw in (("fig6_tracking_error.png", lambda: _tracking(plt, run, lp, rp)),
                       ("fig7_8_disturbance_estimates.png",
                        lambda: _disturbances(plt, d.get("DEBUG_VECT", []), sysid, lp[0, 0])),
                       ("fig9_trajectories_3d.png", lambda: _trajectories(plt, lp, rp))):
        fig = draw()
        f = run / name
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        files.append(f)
    return files


def _series(msgs, src, fields):
    rows = [(m._timestamp, *[getattr(m, f) for f in fields]) for m in msgs
            if m.get_srcSystem() == src]
    return np.array(rows) if rows else np.zeros((0, 1 + len(fields)))


def _tracking(plt, run: Path, lp, rp):
    """The tracking error to the rover (Fig. 6)."""
    t0 = lp[0, 0]
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    if len(rp) > 1:
        ri = np.stack([np.interp(lp[:, 0], rp[:, 0], rp[:, i]) for i in (1, 2, 3)], axis=1)
        e = lp[:, 1:4] - ri
        for i, n in enumerate(("north", "east")):
            axs[0].plot(lp[:, 0] - t0, e[:, i], lw=0.9, label=f"{n}")
        axs[0].plot(lp[:, 0] - t0, e[:, 2], lw=0.9, label="down (height above the platform < 0)")
        axs[1].semilogy(lp[:, 0] - t0, np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-4), lw=0.9,
                        color="k", label="horizontal distance to the rover")
        axs[1].axhline(0.04, color="tab:orange", ls="--", lw=0.8, label="4 cm")
    axs[0].set_ylabel("drone - rover (m)")
    axs[1].set_ylabel("m")
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Tracking the rover ({run.name})" if len(rp) > 1 else
                     f"Tracking the rover ({run.name}): no rover in the tlogs")
    for a in axs:
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    return fig


# the rotational estimate is about the body axes, the translational one along NED
AXIS_LABELS = {"VSIG_XI": ("roll", "pitch", "yaw"),
               "SIG_RHO": ("x (north)", "y (east)", "z (down)")}


def _disturbances(plt, dv, sysid: int, t0: float):
    """The EHGO's disturbance estimates (Figs. 7 and 8)."""
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for ax, name, unit in ((axs[0], "VSIG_XI", "rad/s^2"), (axs[1], "SIG_RHO", "m/s^2")):
        s = np.array([(m._timestamp, m.x, m.y, m.z) for m in dv
                      if m.name == name and m.get_srcSystem() == sysid])
        if len(s):
            for i, lab in enumerate(AXIS_LABELS[name]):
                ax.plot(s[:, 0] - t0, s[:, i + 1], lw=0.8, label=lab)
        ax.set_ylabel(unit)
        ax.set_title(f"{name}: the EHGO's {'rotational' if name == 'VSIG_XI' else 'translational'}"
                     " disturbance estimate", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axs[1].set_xlabel("t (s)")
    return fig


def _trajectories(plt, lp, rp):
    """The 3-D trajectories (Fig. 9)."""
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(lp[:, 1], lp[:, 2], -lp[:, 3], "--", label="hexrotor")
    if len(rp):
        ax.plot(rp[:, 1], rp[:, 2], -rp[:, 3], "-", color="k", label="rover platform")
    ax.scatter([lp[0, 1]], [lp[0, 2]], [-lp[0, 3]], color="red", s=25, label="start")
    ax.set_xlabel("north (m)")
    ax.set_ylabel("east (m)")
    ax.set_zlabel("up (m)")
    ax.legend(fontsize=8)
    return fig
