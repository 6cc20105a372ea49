"""Motion-capture tracks of the flight core: samples that arrive out of step with the
100 Hz loop, mapped from their capture time to vehicle time and resampled at the
ticks (SampledTrack), and the innovation gate of a stream (JumpGate). Pure: the caller
hands in the capture and receive times; nothing here reads a clock."""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np


@dataclass
class MocapSample:
    t_s: float
    p: np.ndarray


class SampledTrack:
    """Position samples that arrive out of step with the 100 Hz loop, resampled to
    the tick times. Capture timestamps (the sender's clock) are mapped to vehicle
    time by the smallest receive-minus-capture offset seen (the least delayed
    sample), which is taken to be ``delay_s`` late (EHGO_EV_DELAY, as PX4's
    EKF2_EV_DELAY: a latency there from the first sample on cannot be measured). The value at a tick is interpolated between the samples around it (the
    loop may run late, after a stall, and then be behind its newest samples), or
    extrapolated from the last two at most ``horizon_s`` ahead; past that it is a gap
    (None), which the caller bridges with the observer's prediction. A held or
    stretched sample would be read as a jerk by the high-gain observer."""

    WARMUP = 100          # samples during which the offset is the plain minimum
    SLEW_S = 1e-5         # afterwards it moves at most this much per sample

    def __init__(self, horizon_s: float = 0.025, keep: int = 64):
        self.horizon_s = horizon_s
        self.delay_s = 0.0            # latency known a priori (EHGO_EV_DELAY)
        self.offset: float | None = None
        self.lag = 0.0
        self.n = 0
        self.keep = keep
        # The samples in order, oldest first, as plain floats: the track is the newest
        # ``keep`` of them (older ones are trimmed in batches, so that a tick's lookup
        # is a bisection and a few float operations, no array indexing).
        self._t: list[float] = []
        self._p: list[list[float]] = []

    def shift_offset(self, delta_s: float) -> None:
        """Our clock paused (a stall) while the sender's ran on: move the mapping by
        the pause, so new samples continue the old ones without a step."""
        if self.offset is not None:
            self.offset += delta_s

    @property
    def last(self) -> MocapSample | None:
        if not self._t:
            return None
        return MocapSample(self._t[-1], np.array(self._p[-1]))

    @property
    def last_t(self) -> float | None:
        """The vehicle time of the newest sample (None: no samples)."""
        return self._t[-1] if self._t else None

    def repeats(self, p: np.ndarray) -> bool:
        """p is the newest sample to the last bit (what a frozen tracker sends)."""
        return bool(self._p) and self._p[-1] == np.asarray(p, float).tolist()

    def add(self, t_capture_s: float | None, t_rx_s: float, p: np.ndarray) -> None:
        if t_capture_s is None:
            t_v = t_rx_s
        else:
            d = t_rx_s - t_capture_s
            if self.offset is None or abs(d - self.offset) > 0.5:
                # the first sample, or a restarted sender: learn anew
                self.offset, self.n = d, 0
            elif d < self.offset:
                # A step in the offset is a step in the resampled position, which the
                # high-gain observer turns into a jerk: after the warm-up, slew it.
                self.offset = d if self.n < self.WARMUP else max(d, self.offset - self.SLEW_S)
            self.n += 1
            t_v = t_capture_s + self.offset - self.delay_s
            # how late samples arrive past their mapped time (a latency that grew after
            # the offset was learned): the extrapolation horizon stretches by it
            # (slowly, and clipped: the burst of late samples after a stall is not latency)
            lag = min(max(t_rx_s - t_v, 0.0), 0.1)
            self.lag += 0.02 * (lag - self.lag)
        if self._t and t_v <= self._t[-1]:
            return                       # out of order or repeated
        if len(self._t) >= 2 * self.keep:
            old = len(self._t) - self.keep + 1      # keep the newest keep - 1, then add
            del self._t[:old], self._p[:old]
        self._t.append(float(t_v))
        self._p.append(np.asarray(p, float).tolist())

    def expected(self, t_capture_s: float | None, t_rx_s: float) -> np.ndarray | None:
        """Where the stream's own last samples put a sample captured at t_capture_s
        (None without a recent basis): the reference of the jump gate."""
        if t_capture_s is None or self.offset is None:
            return self.at(t_rx_s)
        return self.at(t_capture_s + self.offset - self.delay_s)

    def clear(self) -> None:
        """Forget the samples (not the clock mapping): the stream jumped for good."""
        self._t, self._p = [], []

    def age(self, t: float) -> float:
        return max(0.0, t - self._t[-1]) if self._t else math.inf

    def at(self, t: float) -> np.ndarray | None:
        ts, ps = self._t, self._p
        n = len(ts)
        if n == 0 or t - ts[-1] > self.horizon_s + self.lag:
            return None
        lo = n - self.keep if n > self.keep else 0      # the oldest kept
        if lo == n - 1:
            return np.array(ps[-1])
        if t >= ts[-1]:              # ahead of the newest: extrapolated from the last two
            t1, a, b = ts[-1], ps[-1], ps[-2]
            d, s = t1 - ts[-2], t - t1
            return np.array([a[0] + (a[0] - b[0]) / d * s, a[1] + (a[1] - b[1]) / d * s,
                             a[2] + (a[2] - b[2]) / d * s])
        j = bisect.bisect_left(ts, t, lo, n)
        if j == lo:                  # before the oldest kept: held at it
            return np.array(ps[lo])
        a, b = ps[j - 1], ps[j]
        w = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
        return np.array([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]),
                         a[2] + w * (b[2] - a[2])])


class JumpGate:
    """The innovation gate of a sample stream: a sample further than the limit from
    where the stream's own last samples put it is a glitch and is dropped (fed to a
    high-gain observer, one 0.5 m outlier is a kick of metres per second). After
    ``run_max`` rejections in a row it is the stream that has moved, not a glitch:
    the samples are taken again (a gate must never lock an observer out of its only
    source), and the caller restarts its estimate from them."""

    def __init__(self, run_max: int = 20):
        self.run_max = run_max
        self.run = 0

    def check(self, jump_m: float, limit_m: float) -> str:
        """'ok', 'reject' (the first of a run is 'reject_first') or 'reopen'."""
        if not jump_m > limit_m:
            self.run = 0
            return "ok"
        self.run += 1
        if self.run <= self.run_max:
            return "reject_first" if self.run == 1 else "reject"
        return "reopen" if self.run == self.run_max + 1 else "ok"
