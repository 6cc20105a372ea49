"""Fixed-size statistics for long runs: a log-binned histogram whose quantiles are
within a relative ``rel`` of numpy's percentile of the same samples, in memory that
does not grow with the samples (a flight of hours keeps the same few kB)."""
from __future__ import annotations

import math

import numpy as np


class LogHistogram:
    """Counts of samples in logarithmic bins over [lo, hi) (each bin ``1 + rel`` times
    the last), plus one bin below lo (zero and negative values too) and one above hi;
    the exact minimum, maximum and count. ``quantile(q)`` is numpy's linear percentile
    of the samples to within one bin: a relative ``rel`` of the value (at or below lo:
    within lo)."""

    def __init__(self, lo: float, hi: float, rel: float = 1e-3, columns: int = 1):
        if not (0.0 < lo < hi and rel > 0.0 and columns >= 1):
            raise ValueError("LogHistogram needs 0 < lo < hi, rel > 0, columns >= 1")
        self.lo, self.hi, self.columns = lo, hi, columns
        self.log_lo, self.log_step = math.log(lo), math.log1p(rel)
        self.nbins = int(math.ceil((math.log(hi) - self.log_lo) / self.log_step))
        # bin 0: below lo, 1..nbins: the log bins, nbins + 1: at or above hi
        self.counts = np.zeros((columns, self.nbins + 2), np.int64)
        self.n = 0
        self.min = np.full(columns, math.inf)
        self.max = np.full(columns, -math.inf)

    def _bin(self, v: float) -> int:
        if not v >= self.lo:               # below lo: zero, negative (and NaN)
            return 0
        if v >= self.hi:
            return self.nbins + 1
        return 1 + min(int((math.log(v) - self.log_lo) / self.log_step), self.nbins - 1)

    def add(self, *values: float) -> None:
        """One sample: a value per column."""
        for c, v in enumerate(values):
            self.counts[c, self._bin(v)] += 1
            if v < self.min[c]:
                self.min[c] = v
            if v > self.max[c]:
                self.max[c] = v
        self.n += 1

    def __len__(self) -> int:
        return self.n

    def _edges(self, b: int) -> tuple[float, float]:
        if b == 0:
            return -math.inf, self.lo
        if b == self.nbins + 1:
            return self.hi, math.inf
        return (math.exp(self.log_lo + (b - 1) * self.log_step),
                math.exp(self.log_lo + b * self.log_step))

    def quantile(self, q: float, column: int = 0) -> float:
        """The q-th quantile (0..1) as numpy's default (linear) percentile, to a bin."""
        if self.n == 0:
            return math.nan
        lo_v, hi_v = float(self.min[column]), float(self.max[column])
        rank = q * (self.n - 1)                  # numpy: between order statistics
        cum = np.cumsum(self.counts[column])
        vals = []
        for r in (math.floor(rank), math.ceil(rank)):
            b = int(np.searchsorted(cum, r, side="right"))
            a, z = self._edges(b)
            # the bin's middle (geometric for the log bins), never outside what was seen
            mid = math.sqrt(a * z) if 0.0 < a and math.isfinite(z) else (
                0.0 if b == 0 else hi_v)
            vals.append(min(max(mid, lo_v), hi_v))
        frac = rank - math.floor(rank)
        return vals[0] + (vals[1] - vals[0]) * frac
