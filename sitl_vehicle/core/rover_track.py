"""The flight core's standalone rover estimate through the rover's samples, late
samples and gaps: the rover block of (30c-d) run on its own (autopilot.RoverEstimator),
with what a gap leaves behind (the estimate when it began, when the newest sample was)
and the restart when samples return. Pure: the caller hands in the rover's track
(tracks.SampledTrack), the tick's time and, while samples are fused late, the EHGO's
block 3; nothing here reads a clock or touches the EHGO."""
from __future__ import annotations

import math

import numpy as np

from sitl_vehicle.core.autopilot import RoverEstimator
from sitl_vehicle.core.tracks import SampledTrack

REACQUIRE_GAP_TICKS = 5     # a rover gap this long (50 ms) restarts its estimate


class RoverTrack:
    """The rover estimate of a flight core, tick by tick (``measure``)."""

    BRIDGE_MAX_S = 0.5     # gaps up to this long are bridged by a quadratic (_across_gap)

    # past the newest sample by up to this (the first ticks of a gap, before late fusion
    # at LATE_ENTER_S): extrapolated on the estimate (_extrapolated). Not further: with
    # a latency of 50 ms every tick is that far, and the estimate's own acceleration
    # fed back over 50 ms unsettled it (the landing of mocap_latency.toml timed out)
    EXTRAPOLATE_MAX_S = 0.025

    def __init__(self, mats, dt_s: float):
        self.est = RoverEstimator(mats, dt_s)
        self.dt = dt_s
        self.gap_ticks = 0
        self.c_at_gap = np.zeros((4, 3))
        self.gap_since = 0.0
        self.t_c_at_gap = 0.0        # the time of c_at_gap (the tick before the gap's first)
        # the estimate before this tick's update: (c, y_prev, n_samples), what the EHGO
        # is rebased onto (it is at the previous tick too)
        self.before = (np.zeros((4, 3)), np.zeros(3), 0)
        self.last_gap_s = 0.0        # the gap the last restart ended

    def restart_on_next(self) -> None:
        """The jump gate reopened on the rover's stream: the next sample restarts the
        estimate, whatever the gap."""
        self.gap_ticks = max(self.gap_ticks, REACQUIRE_GAP_TICKS)
        self.gap_since = -math.inf

    def measure(self, t: float, track: SampledTrack, rover_age: float, timeout_s: float,
                block3: np.ndarray | None):
        """The rover's measurement of this tick and the estimate's update:
        (r_meas or None, restarted, fused). ``block3`` (4, 3), given while the
        samples are fused late with the drone's (the EHGO tracking the rover, the
        newest rover sample inside the fusion horizon), is the EHGO's block 3."""
        est = self.est
        r_meas = track.at(t) if rover_age <= timeout_s else None
        if block3 is not None and self.gap_ticks == 0 and est.n_samples >= 2:
            self.before = (est.c.copy(), est.y_prev.copy(), est.n_samples)
            # fused with the drone's samples at their own time (fusion.DelayedFusion):
            # the standalone estimate is the EHGO's block 3 meanwhile, the same filter
            # on the same samples (fed the late samples as current, or counting them as
            # a gap and restarting on them, it would be off by centimetres). After a
            # real gap (past LATE_MAX_S) the estimate restarts on the samples as before.
            est.restart(block3)
            return est.c[0] + est.c[1] * self.dt, False, True
        restarted = False
        if r_meas is None and est.n_samples >= 2:
            # a gap: position and velocity of the estimate only; extrapolating its own
            # acceleration and jerk open loop would let a kicked estimate run away
            if self.gap_ticks == 0:
                self.c_at_gap, self.t_c_at_gap = est.c.copy(), t - self.dt
                self.gap_since = t - rover_age      # its newest sample's time
            self.gap_ticks += 1
            r_meas = est.c[0] + est.c[1] * self.dt
        elif r_meas is not None:
            # unseen for REACQUIRE_GAP_TICKS or more, counting the time it was late
            # before the gap (predicted then, not fed): a restart, not a step
            if self.gap_ticks > 0 and est.n_samples >= 2 and \
                    t - self.gap_since >= REACQUIRE_GAP_TICKS * self.dt - 1e-9:
                self._restart(t, track)
                restarted = True
            self.gap_ticks = 0
            if 0.0 < rover_age <= self.EXTRAPOLATE_MAX_S and est.n_samples >= 2:
                r_meas = self._extrapolated(t, track)
        self.before = (est.c.copy(), est.y_prev.copy(), est.n_samples)
        if r_meas is not None:
            est.update(r_meas)
        return r_meas, restarted, False

    def _extrapolated(self, t: float, track: SampledTrack) -> np.ndarray:
        """The rover at t, past its newest sample: from that sample on at the
        estimate's velocity and acceleration there. The track's own extrapolation
        (the chord of the last two samples) drops the acceleration: a kink that the
        high-gain rover block (30c-d) reads as a jerk, and whose acceleration estimate
        p_c3 couples into the drone's (30b). Fed in the first ticks of a rover gap
        (before late fusion takes over, LATE_ENTER_S), it cost up to 9 cm of tracking
        after a 0.1 s frozen rover at 1 m/s (measured)."""
        last, c = track.last, self.est.c
        s, back = t - last.t_s, t - self.dt - last.t_s       # c is at the previous tick
        v = c[1] - c[2] * back
        return last.p + v * s + 0.5 * c[2] * s * s

    def _across_gap(self, t0: float, p0: np.ndarray, t1: float, p1: np.ndarray):
        """Velocity and acceleration at t1, the first sample after a gap from t0: the
        quadratic from p0 at the estimate's velocity there to p1 (exact for a constant
        acceleration). The samples' own difference over 50 ms spans the gap: its chord
        is a velocity off by a T / 2 (22 cm/s after 0.3 s at 1.1 m/s^2), which the
        EHGO, rebased onto it, took out through its disturbance estimate: 4 m/s^2 off
        and the drone 3 m away (measured)."""
        ca, T = self.c_at_gap, t1 - t0
        v0 = ca[1] - ca[2] * (self.t_c_at_gap - t0)
        a = 2.0 * (p1 - p0 - v0 * T) / (T * T)
        return v0 + a * T, a

    def _restart(self, t: float, track: SampledTrack) -> None:
        """The rover's samples are back after a gap bridged by prediction. Where the
        rover really is now differs from the prediction by a step, which the high-gain
        rover block (lightly damped, PAPER_NOTES item 8) would turn into a jerk estimate
        of hundreds of m/s^3, kicking the drone. Instead the estimate restarts from the
        samples, as at the first contact: position and velocity at the previous tick
        from the newest samples, the acceleration it had when the gap began, no jerk.
        (The flight core rebases the EHGO onto it if it tracks the rover: a change of
        coordinates, no kick.)"""
        tp, w = t - self.dt, 0.05
        # from the samples at their own time (the newest, and 50 ms before it), then
        # on to the previous tick at that velocity: after a stall the first samples
        # back are a burst from the past, and the track's own two-sample extrapolation
        # over that age put the restart centimetres off (a kick of metres, measured)
        last = track.last
        p1 = last.p.copy()
        before = track.around(last.t_s)
        c = np.zeros((4, 3))
        if before is not None and w < last.t_s - before[0] <= self.BRIDGE_MAX_S:
            c[1], c[2] = self._across_gap(before[0], before[1], last.t_s, p1)
        else:
            p0 = track.at(last.t_s - w)
            c[1] = (p1 - p0) / w if p0 is not None else self.c_at_gap[1]
            c[2] = self.c_at_gap[2]
        c[0] = p1 + c[1] * (tp - last.t_s)
        self.est.restart(c)
        self.last_gap_s = self.gap_ticks * self.dt
