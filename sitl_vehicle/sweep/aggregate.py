"""What the figures and summary.md show, from the typed rows of results.csv (pure).

A cell is one combination of axis values; its runs are the seeds (and, for the
heat maps, every value of the axes past the third, pooled). The success rate counts
``success`` (landed on the rover); the touchdown error is the horizontal distance of
the drone to the platform centre at touchdown (``touchdown_horizontal_error_m``),
its median over the landings on the rover of the cell.
"""
from __future__ import annotations

import math
import statistics
from collections import Counter
from dataclasses import dataclass

import numpy as np

from sitl_vehicle.sweep.results import finite

ERR = "touchdown_horizontal_error_m"


@dataclass(frozen=True)
class CellStats:
    n: int
    landed: int
    median_error_m: float          # nan: no landing in the cell
    max_error_m: float
    median_tracking_m: float
    exits: dict

    @property
    def rate(self) -> float:
        return self.landed / self.n if self.n else math.nan


def _median(vals: list) -> float:
    vals = [v for v in vals if finite(v)]
    return statistics.median(vals) if vals else math.nan


def cell_stats(rows: list[dict]) -> CellStats:
    ok = [r for r in rows if r["success"] is True]
    errs = [r[ERR] for r in ok if finite(r[ERR])]
    return CellStats(len(rows), len(ok), _median(errs), max(errs) if errs else math.nan,
                     _median([r["tracking_rms_m"] for r in ok]),
                     dict(Counter(str(r["exit_reason"]) for r in rows).most_common()))


def group(rows: list[dict], names: list[str]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r[n] for n in names), []).append(r)
    return out


def ordered(values) -> list:
    """An axis's values for a figure: numbers ascending, anything else as written."""
    vals = list(values)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return sorted(vals)
    return vals


def heat_grid(rows: list[dict], x: dict, y: dict | None, facet: tuple | None = None):
    """Success rate and median touchdown error (m) on the grid of axis ``x`` (columns)
    by axis ``y`` (rows; None: one row), for the rows of one facet value
    (``facet`` = (axis name, value)); axes are sweep.json's {"name", "values"}."""
    if facet is not None:
        rows = [r for r in rows if r[facet[0]] == facet[1]]
    xs = ordered(x["values"])
    ys = ordered(y["values"]) if y is not None else [None]
    rate = np.full((len(ys), len(xs)), np.nan)
    med = np.full((len(ys), len(xs)), np.nan)
    n = np.zeros((len(ys), len(xs)), dtype=int)
    names = [x["name"]] + ([y["name"]] if y is not None else [])
    cells = group(rows, names)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            key = (xv,) if y is None else (xv, yv)
            if key in cells:
                s = cell_stats(cells[key])
                rate[i, j], med[i, j], n[i, j] = s.rate, s.median_error_m, s.n
    return xs, ys, rate, med, n


def cdf(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """The touchdown errors of the landings on the rover, sorted, and the fraction of
    *all* the rows at or below each (so the curve ends at the success rate)."""
    errs = np.sort(np.array([r[ERR] for r in rows
                             if r["success"] is True and finite(r[ERR])], float))
    frac = np.arange(1, errs.size + 1) / max(len(rows), 1)
    return errs, frac


def cdf_steps(rows: list[dict], lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """The empirical CDF of ``cdf(rows)`` as a curve to draw with ``where="post"`` from
    ``lo`` to ``hi`` (the plot's ends, lo at most the smallest error): 0 until the first
    error, a step up at each (ties once, to the fraction at or below them), held at the
    success rate to ``hi``. A single landing is a step from 0, not an invisible point;
    the curve rises from 0 instead of starting at the first fraction."""
    errs, frac = cdf(rows)
    if errs.size == 0:
        return np.array([lo, hi]), np.zeros(2)
    last = np.r_[errs[1:] != errs[:-1], True]          # the last of each run of ties
    e, f = errs[last], frac[last]
    return np.r_[min(lo, e[0]), e, max(hi, e[-1])], np.r_[0.0, f, f[-1]]
