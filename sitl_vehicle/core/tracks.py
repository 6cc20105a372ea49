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


# A sample mapped within this of the last one is no new information: kept, the
# two-point extrapolation over microseconds put the stream 900 m off (after a pause of
# the vehicle's clock, measured)
MIN_SPACING_S = 1e-3


class SampledTrack:
    """Position samples that arrive out of step with the 100 Hz loop, resampled to
    the tick times. Capture timestamps (the sender's clock) are mapped to vehicle
    time by the smallest receive-minus-capture offset seen (the least delayed
    sample), which is taken to be ``delay_s`` late (EHGO_EV_DELAY, as PX4's
    EKF2_EV_DELAY: a latency there from the first sample on cannot be measured). The value at a tick is interpolated between the samples around it (the
    loop may run late, after a stall, and then be behind its newest samples), or
    extrapolated from the last two at most ``horizon_s`` ahead; past that it is a gap
    (None), which the caller bridges with the observer's prediction. A held or
    stretched sample would be read as a jerk by the high-gain observer.

    With ``sync`` (EHGO_EV_SYNC) a stream whose first receive-minus-capture offset lies
    within [-SYNC_TOL_S, SYNC_MAX_S] is stamped on our own clock (the vehicle's world,
    or a sender synced by TIMESYNC as PX4 does): its samples are placed at their
    capture times, and the least offset seen is the latency, measured (``latency_s``),
    so EHGO_EV_DELAY is only the fallback of a stream on another clock."""

    WARMUP = 100          # samples during which the offset is the plain minimum
    SLEW_S = 1e-5         # afterwards it moves at most this much per sample
    RESTART_S = 0.5       # a step of the receive-minus-capture offset this large: the
    RELEARN_S = 0.5       # sender restarted (or its clock paused), once its samples have
    STEADY_S = 0.05       # kept the step (within STEADY_S) for RELEARN_S of receive time
    SYNC_TOL_S, SYNC_MAX_S = 0.002, 0.5

    def __init__(self, horizon_s: float = 0.025, keep: int = 64):
        self.horizon_s = horizon_s
        self.delay_s = 0.0            # latency known a priori (EHGO_EV_DELAY)
        self.sync = False             # stamps near our clock are taken as our clock
        self.synced = False           # ... and this stream's are (its offset is 0)
        self.measured_s = 0.0         # the least receive-minus-capture seen, when synced
        self.offset: float | None = None
        self.lag = 0.0
        self.n = 0
        self.keep = keep
        self.max_age_s = math.inf     # older on arrival (by the mapping): stale, dropped
        self.not_before = -math.inf   # samples mapped before this are not kept (translate)
        self.arrival_age_s = 0.0      # the age of the last sample judged (admit)
        self._old: tuple[float, float] | None = None   # a run of old samples: (d, t_rx)
        # The samples in order, oldest first, as plain floats: the track is the newest
        # ``keep`` of them (older ones are trimmed in batches, so that a tick's lookup
        # is a bisection and a few float operations, no array indexing).
        self._t: list[float] = []
        self._p: list[list[float]] = []

    def _relearn(self, d: float) -> None:
        """A new time base (the first sample, a sender whose clock jumped): the samples
        kept were mapped on the old one and cannot be placed on it, so they go, and the
        stream restarts as after a gap. Kept, the first new sample could land a
        microsecond from the last old one, and the extrapolation through the two put the
        stream 1e11 m away (the jump gate then refused 20 samples, at every start)."""
        self.synced = self.sync and -self.SYNC_TOL_S <= d <= self.SYNC_MAX_S
        self.offset, self.n = (0.0, 0) if self.synced else (d, 0)
        self.measured_s = max(d, 0.0)
        self._t, self._p = [], []

    @property
    def latency_s(self) -> float:
        """The stream's latency: measured on a synced stream, else EHGO_EV_DELAY."""
        return self.measured_s if self.synced else self.delay_s

    def _delay(self) -> float:
        return 0.0 if self.synced else self.delay_s

    def _remap(self, d: float) -> None:
        """The warm-up's new least offset: the samples kept move with the mapping, so
        the stream stays one time base (mapped on the old offset, the first samples
        of a late start sat milliseconds from the next ones)."""
        shift = d - self.offset
        self.offset = d
        self._t = [t + shift for t in self._t]

    def set_delay(self, delay_s: float) -> None:
        """A new latency for the mapping (EHGO_EV_DELAY, or the latency measured on
        another stream of the same motion capture): the kept samples move with it, so
        the stream stays one time base (else old and new samples sit the change apart,
        and the extrapolation through two of them put the rover 1e13 m off)."""
        if not self.synced and delay_s != self.delay_s:
            shift = self.delay_s - delay_s
            self._t = [t + shift for t in self._t]
        self.delay_s = delay_s

    def shift_offset(self, delta_s: float) -> None:
        """Our clock paused (a stall) while the sender's ran on: move the mapping by
        the pause, so new samples continue the old ones without a step."""
        if self.offset is not None:
            self.offset += delta_s

    def translate(self, dp, now_s: float) -> None:
        """Move the samples kept by ``dp`` (m): the body went on while our clock
        paused, and the samples to come continue from where it is now (``now_s``, our
        time). The ones it sent during the pause map before ``now_s`` on the shifted
        clock, among the moved ones: they are not kept."""
        dx, dy, dz = (float(x) for x in dp)
        self._p = [[x + dx, y + dy, z + dz] for x, y, z in self._p]
        self.not_before = now_s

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

    def admit(self, t_capture_s: float | None, t_rx_s: float) -> bool:
        """Whether a sample is recent enough to use, judged on its capture time against
        the receiving clock: False (stale) when it arrives more than ``max_age_s`` after
        its mapped time. After a stall of the path (a bridge paused, a zenoh backlog)
        the samples queued meanwhile come in a burst; taken as the present they are a
        jump into the past, and a step of the offset read as a restarted sender
        (measured: the drone 1-14 m off after a 2-5 s bridge stall). A burst is told
        from a sender whose clock really moved (restarted, or paused while ours ran) by
        its receive-minus-capture offset, which falls 10 ms a sample through a burst
        and holds for a restarted sender: one held RESTART_S or more above the learned
        offset for RELEARN_S of receive time is learned anew."""
        if t_capture_s is None:
            self.arrival_age_s = 0.0
            return True
        d = t_rx_s - t_capture_s
        if self.offset is None or d - self.offset < -self.RESTART_S:
            self._old = None                 # the first sample, or a clock that jumped
            return True                      # ahead: add() learns anew
        self.arrival_age_s = age = d - self.offset + self._delay()
        if age <= self.max_age_s:
            self._old = None
            return True
        run = self._old
        if run is None or abs(d - run[0]) >= self.STEADY_S:
            self._old = (d, t_rx_s)
        elif d - self.offset > self.RESTART_S and t_rx_s - run[1] >= self.RELEARN_S:
            self._relearn(d)
            self._old = None
            self.arrival_age_s = self._delay()
            return True
        return False

    def add(self, t_capture_s: float | None, t_rx_s: float, p: np.ndarray) -> bool:
        """Take a sample; False when it was out of order or repeated (not kept)."""
        if t_capture_s is None:
            t_v = t_rx_s
        else:
            d = t_rx_s - t_capture_s
            if self.offset is None or d - self.offset < -self.RESTART_S or \
                    (d - self.offset > self.RESTART_S and self.max_age_s == math.inf):
                # the first sample, or a restarted sender (ahead of us; or behind, for a
                # track that does not judge ages, admit): learn anew
                self._relearn(d)
            elif self.synced:
                if d < self.measured_s:      # the latency measured: the least seen
                    self.measured_s = max(0.0, d if self.n < self.WARMUP else
                                          max(d, self.measured_s - self.SLEW_S))
            elif d < self.offset:
                # A step in the offset is a step in the resampled position, which the
                # high-gain observer turns into a jerk: after the warm-up, slew it.
                if self.n < self.WARMUP:
                    self._remap(d)
                else:
                    self.offset = max(d, self.offset - self.SLEW_S)
            self.n += 1
            t_v = t_capture_s + self.offset - self._delay()
            # how late samples arrive past their mapped time (a latency that grew after
            # the offset was learned): the extrapolation horizon stretches by it
            # (slowly, and clipped: the burst of late samples after a stall is not latency)
            lag = min(max(t_rx_s - t_v, 0.0), 0.1)
            self.lag += 0.02 * (lag - self.lag)
        if self._t and t_v <= self._t[-1] + MIN_SPACING_S or t_v < self.not_before:
            return False                 # out of order, repeated, or before a pause
        if len(self._t) >= 2 * self.keep:
            old = len(self._t) - self.keep + 1      # keep the newest keep - 1, then add
            del self._t[:old], self._p[:old]
        self._t.append(float(t_v))
        self._p.append(np.asarray(p, float).tolist())
        return True

    def expected(self, t_capture_s: float | None, t_rx_s: float) -> np.ndarray | None:
        """Where the stream's own last samples put a sample captured at t_capture_s
        (None without a recent basis): the reference of the jump gate."""
        if t_capture_s is None or self.offset is None:
            return self.at(t_rx_s)
        return self.at(t_capture_s + self.offset - self._delay())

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


class StaleRun:
    """The samples of one stream dropped as stale (SampledTrack.admit): said once when
    a run of them begins and once, with their count, when current samples are back."""

    def __init__(self, what: str):
        self.what, self.n, self.oldest = what, 0, 0.0

    def drop(self, age_s: float) -> str | None:
        self.n += 1
        self.oldest = max(self.oldest, age_s)
        if self.n == 1:
            return (f"{self.what} sample {age_s:.2f} s old on arrival, older than the "
                    "fusion horizon: dropped")
        return None

    def end(self) -> str | None:
        if not self.n:
            return None
        text = (f"{self.what}: {self.n} stale samples dropped (up to {self.oldest:.2f} s "
                "old); current samples again")
        self.n, self.oldest = 0, 0.0
        return text
