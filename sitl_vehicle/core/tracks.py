"""Motion-capture tracks of the flight core: samples that arrive out of step with the
100 Hz loop, mapped from their capture time to vehicle time and resampled at the
ticks (SampledTrack), and the innovation gate of a stream (JumpGate). Pure: the caller
hands in the capture and receive times; nothing here reads a clock."""
from __future__ import annotations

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
        self.t = np.full(keep, -np.inf)
        self.p = np.zeros((keep, 3))
        self.count = 0

    def shift_offset(self, delta_s: float) -> None:
        """Our clock paused (a stall) while the sender's ran on: move the mapping by
        the pause, so new samples continue the old ones without a step."""
        if self.offset is not None:
            self.offset += delta_s

    @property
    def last(self) -> MocapSample | None:
        if self.count == 0:
            return None
        i = (self.count - 1) % len(self.t)
        return MocapSample(float(self.t[i]), self.p[i].copy())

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
        last = self.last
        if last is not None and t_v <= last.t_s:
            return                       # out of order or repeated
        i = self.count % len(self.t)
        self.t[i], self.p[i] = t_v, p
        self.count += 1

    def expected(self, t_capture_s: float | None, t_rx_s: float) -> np.ndarray | None:
        """Where the stream's own last samples put a sample captured at t_capture_s
        (None without a recent basis): the reference of the jump gate."""
        if t_capture_s is None or self.offset is None:
            return self.at(t_rx_s)
        return self.at(t_capture_s + self.offset - self.delay_s)

    def clear(self) -> None:
        """Forget the samples (not the clock mapping): the stream jumped for good."""
        self.t[:] = -np.inf
        self.count = 0

    def age(self, t: float) -> float:
        last = self.last
        return math.inf if last is None else max(0.0, t - last.t_s)

    def at(self, t: float) -> np.ndarray | None:
        n = min(self.count, len(self.t))
        if n == 0:
            return None
        idx = [(self.count - n + j) % len(self.t) for j in range(n)]
        ts, ps = self.t[idx], self.p[idx]
        if t - ts[-1] > self.horizon_s + self.lag:
            return None
        if n == 1:
            return ps[-1].copy()
        if t >= ts[-1]:
            rate = (ps[-1] - ps[-2]) / (ts[-1] - ts[-2])
            return ps[-1] + rate * (t - ts[-1])
        j = int(np.searchsorted(ts, t))
        if j == 0:
            return ps[0].copy()
        w = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
        return ps[j - 1] + w * (ps[j] - ps[j - 1])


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
