"""The figures of a sweep and DIR/summary.md, from DIR/sweep.json and DIR/results.csv.

* ``heatmap.png``: success rate (top row) and median touchdown error (bottom row)
  over the first two axes (x: the first, y: the second), one column of panels per
  value of the third axis; further axes are pooled (said in the title).
* ``cdf.png``: the CDF of the touchdown errors, over all runs and per value of the
  first axis; a curve ends at its success rate (runs that did not land never reach it).
* ``summary.md``: the table of every cell, the runs that did not land with their exit
  reasons, and the command that flies any one run again.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sitl_vehicle.sweep.aggregate import cdf, cdf_steps, cell_stats, group, heat_grid, ordered
from sitl_vehicle.sweep.results import read_results


def _label(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _panel(ax, grid, xs, ys, n, cmap, vmin, vmax, fmt):
    import matplotlib.pyplot as plt
    m = np.ma.masked_invalid(grid)
    cm = plt.get_cmap(cmap).with_extremes(bad="0.85")
    im = ax.imshow(m, origin="lower", aspect="auto", cmap=cm, vmin=vmin, vmax=vmax)
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            text = "-" if not math.isfinite(grid[i, j]) else fmt(grid[i, j])
            ax.text(j, i, text if n[i, j] else "", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45, fontsize=7)
    ax.set_yticks(range(len(ys)), [_label(v) if v is not None else "" for v in ys],
                  fontsize=7)
    return im


def heatmap(plan: dict, rows: list[dict], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    axes = plan["axes"]
    x, y = axes[0], axes[1] if len(axes) > 1 else None
    facets = [None] if len(axes) < 3 else [(axes[2]["name"], v)
                                           for v in ordered(axes[2]["values"])]
    fig, grid_axes = plt.subplots(2, len(facets), squeeze=False,
                                  figsize=(2.4 + 3.4 * len(facets), 7.0), layout="constrained")
    med_max = max([r["touchdown_horizontal_error_m"] or 0.0 for r in rows
                   if r["success"] is True] + [0.01]) * 100
    for c, facet in enumerate(facets):
        xs, ys, rate, med, n = heat_grid(rows, x, y, facet)
        a, b = grid_axes[0, c], grid_axes[1, c]
        im1 = _panel(a, rate * 100, xs, ys, n, "RdYlGn", 0, 100, lambda v: f"{v:.0f}")
        # a landing the vehicle refused (and held) is not a failed one: said in the cell
        held = [dict(r, success=r.get("exit_reason") == "landing_refused") for r in rows]
        refused = heat_grid(held, x, y, facet)[2]
        for i in range(refused.shape[0]):
            for j in range(refused.shape[1]):
                if n[i, j] and refused[i, j] > 0:
                    a.text(j, i - 0.3, f"{100 * refused[i, j]:.0f}% refused", ha="center",
                           va="center", fontsize=6)
        im2 = _panel(b, med * 100, xs, ys, n, "viridis", 0, med_max, lambda v: f"{v:.1f}")
        if facet is not None:
            a.set_title(f"{facet[0]} = {_label(facet[1])}", fontsize=8)
        for ax in (a, b):
            ax.set_xlabel(x["name"], fontsize=8)
            ax.set_ylabel(y["name"] if y else "", fontsize=8)
    fig.colorbar(im1, ax=list(grid_axes[0]), label="landed on the rover (%)")
    fig.colorbar(im2, ax=list(grid_axes[1]), label="median touchdown error (cm)")
    pooled = [a["name"] for a in axes[3:]]
    ns = len(plan["seeds"])
    fig.suptitle(f"{Path(plan['sweep_file']).name}: {len(rows)} runs, "
                 f"{ns} seed{'s' if ns != 1 else ''} a cell"
                 + (f" (pooled over {', '.join(pooled)})" if pooled else ""), fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cdf_figure(plan: dict, rows: list[dict], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    errs, _ = cdf(rows)
    lo, hi = (max(errs[0] / 1.5, 1e-6), errs[-1] * 1.5) if errs.size else (1e-3, 1e-1)
    e, f = cdf_steps(rows, lo, hi)
    n_ok = sum(r["success"] is True for r in rows)
    ax.step(e * 100, f, where="post", color="k", lw=2.5, alpha=0.6,
            label=f"all runs ({n_ok} of {len(rows)} landed)")
    x = plan["axes"][0]
    cells = group(rows, [x["name"]])
    for v in ordered(x["values"]):        # every value, a single landing or none too
        if (v,) in cells:
            c = cells[(v,)]
            e, f = cdf_steps(c, lo, hi)
            n_ok = sum(r["success"] is True for r in c)
            ax.step(e * 100, f, where="post", lw=1.2, label=f"{x['name']} = {_label(v)} "
                    f"({n_ok} of {len(c)} landed)")
    ax.set_xscale("log")
    ax.set_xlabel("touchdown error, horizontal (cm)")
    ax.set_ylabel("fraction of runs at or below")
    ax.set_ylim(-0.03, 1.03)          # a curve of no landings runs along 0, visibly
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("CDF of touchdown errors (a curve ends at its success rate)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cm(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v * 100:.1f}"


def summary_md(plan: dict, rows: list[dict]) -> str:
    names = [a["name"] for a in plan["axes"]]
    ok = sum(r["success"] is True for r in rows)
    lines = [f"# Sweep {plan['sweep_file']}", "",
             f"Base scenario `{plan['base']}`, seeds {plan['seeds']}, fixed overrides "
             f"{plan['set'] or 'none'}; {len(rows)} runs of {len(plan['runs'])}, "
             f"{ok} landed on the rover.", "", f"Command: `{plan['command']}`", "",
             "| " + " | ".join(names) + " | runs | landed | median error (cm) | "
             "max error (cm) | median tracking RMS (cm) | exit reasons |",
             "|" + "---|" * (len(names) + 6)]
    cells = group(rows, names)
    for key in sorted(cells, key=lambda k: min(r["index"] for r in cells[k])):
        s = cell_stats(cells[key])
        exits = ", ".join(f"{k} {n}" for k, n in s.exits.items())
        lines.append("| " + " | ".join(_label(v) for v in key) +
                     f" | {s.n} | {s.landed} | {_cm(s.median_error_m)} | {_cm(s.max_error_m)}"
                     f" | {_cm(s.median_tracking_m)} | {exits} |")
    lines += ["", _failures(plan, rows, names), "", "## Fly any run again", "",
              "Every run's command is in `sweep.json` (`runs.<run_id>.reproduce`); the "
              "first one:", "", "```",
              next(iter(plan["runs"].values()))["reproduce"] if plan["runs"] else "", "```"]
    return "\n".join(lines) + "\n"


def _failures(plan: dict, rows: list[dict], names: list[str], limit: int = 50) -> str:
    bad = sorted((r for r in rows if r["success"] is not True), key=lambda r: r["index"])
    out = [f"## Runs that did not land ({len(bad)})", ""]
    if not bad:
        return "\n".join(out + ["None."])
    for r in bad[:limit]:
        point = ", ".join(f"{n} = {_label(r[n])}" for n in names)
        err = f" ({r['error']})" if r.get("error") else ""
        cmd = plan["runs"].get(r["run_id"], {}).get("reproduce", "")
        out.append(f"- `{r['run_id']}` {point}, seed {int(r['seed'])}: "
                   f"**{r['exit_reason']}**{err}: `{cmd}`")
    if len(bad) > limit:
        out.append(f"- ... and {len(bad) - limit} more (results.csv)")
    return "\n".join(out)


def plot_sweep(out: Path) -> list[Path]:
    """Draw DIR's figures and write DIR/summary.md; returns the files written."""
    plan, rows = read_results(out)
    files = [heatmap(plan, rows, out / "heatmap.png"), cdf_figure(plan, rows, out / "cdf.png")]
    (out / "summary.md").write_text(summary_md(plan, rows))
    return files + [out / "summary.md"]
