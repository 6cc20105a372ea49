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
# a stream this late (its latency, measured or EHGO_EV_DELAY) is filtered at its own
# time and predicted to the tick (autopilot.RoverEstimator.lead_s); below it, the
# samples are taken as they are resampled to the tick
LEAD_MIN_S = 0.002


class RoverTrack:
    """The rover estimate of a flight core, tick by tick (``measure``)."""

    def __init__(self, mats, dt_s: float):
        self.est = RoverEstimator(mats, dt_s)
        self.dt = dt_s
        self.gap_ticks = 0
        self.c_at_gap = np.zeros((4, 3))
        self.gap_since = 0.0
        # the estimate before this tick's update: (c, y_prev, n_samples), what the EHGO
        # is rebased onto (it is at the previous tick too)
        self.before = (np.zeros((4, 3)), np.zeros(3), 0)
        self.last_gap_s = 0.0        # the gap the last restart ended
        # the last measurement of the tick fed (at the tick, whatever the estimator's
        # lead): the first-order hold's last sample of an EHGO rebased onto the estimate
        self.r_prev = np.zeros(3)

    def restart_on_next(self) -> None:
        """The jump gate reopened on the rover's stream: the next sample restarts the
        estimate, whatever the gap."""
        self.gap_ticks = max(self.gap_ticks, REACQUIRE_GAP_TICKS)
        self.gap_since = -math.inf

    def carry_forward(self, pause_s: float, track: SampledTrack,
                      now_s: float) -> np.ndarray | None:
        """Our clock paused for ``pause_s`` (a stall of the vehicle's loop) while the
        rover drove on: its samples to come continue the old ones in time but not in
        place. The estimate, its memory and the samples kept (``track``) move on by
        the pause along the estimate (p + v T + a T^2 / 2, horizontally), so the next
        samples continue them (``now_s``: our time at the pause; what the rover sent
        during it is not kept). Left where they were, a 0.5 s pause at 0.45 m/s was a
        0.24 m step in the stream: the jump gate refused it, the restarted rover block
        read it as up to 56 m/s^2, and following was refused for 10 s on an RMS
        acceleration of 13.6 m/s^2 (measured). Returns the first-order hold's last
        sample, moved (the EHGO is rebased onto the estimate with it), or None when
        there is no estimate to move."""
        est = self.est
        if not pause_s > 0.0 or est.n_samples < 2:
            return None
        c = est.c
        dp = pause_s * c[1] + 0.5 * pause_s * pause_s * c[2]
        dp[2] = 0.0
        y_prev = (self.r_prev if est.lead_s > 0.0 else est.y_prev) + dp
        est.translate(dp)
        track.translate(dp, now_s)
        self.r_prev = self.r_prev + dp
        self.c_at_gap[0] += dp
        return y_prev

    def measure(self, t: float, track: SampledTrack, rover_age: float, timeout_s: float,
                block3: np.ndarray | None):
        """The rover's measurement of this tick and the estimate's update:
        (r_meas or None, restarted, fused). ``block3`` (4, 3), given while the
        samples are fused late with the drone's (the EHGO tracking the rover, the
        newest rover sample inside the fusion horizon), is the EHGO's block 3."""
        est = self.est
        r_meas = track.at(t) if rover_age <= timeout_s else None
        if block3 is not None and self.gap_ticks == 0 and est.n_samples >= 2:
            self.before = (est.c.copy(), self.r_prev.copy() if est.lead_s > 0.0 else
                           est.y_prev.copy(), est.n_samples)
            # fused with the drone's samples at their own time (fusion.DelayedFusion):
            # the standalone estimate is the EHGO's block 3 meanwhile, the same filter
            # on the same samples (fed the late samples as current, or counting them as
            # a gap and restarting on them, it would be off by centimetres). After a
            # real gap (past LATE_MAX_S) the estimate restarts on the samples as before.
            est.restart(block3)
            self.r_prev = est.c[0].copy()
            return est.c[0] + est.c[1] * self.dt, False, True
        restarted = False
        bridged = False
        if r_meas is None and est.n_samples >= 2:
            # a gap: position and velocity of the estimate only; extrapolating its own
            # acceleration and jerk open loop would let a kicked estimate run away
            if self.gap_ticks == 0:
                self.c_at_gap = est.c.copy()
                self.gap_since = t - rover_age      # its newest sample's time
            self.gap_ticks += 1
            r_meas = est.c[0] + est.c[1] * self.dt
            bridged = True
        elif r_meas is not None:
            # unseen for REACQUIRE_GAP_TICKS or more, counting the time it was late
            # before the gap (predicted then, not fed): a restart, not a step
            if self.gap_ticks > 0 and est.n_samples >= 2 and \
                    t - self.gap_since >= REACQUIRE_GAP_TICKS * self.dt - 1e-9:
                self._restart(t, track)
                restarted = True
            self.gap_ticks = 0
        self.before = (est.c.copy(), self.r_prev.copy() if est.lead_s > 0.0 else
                       est.y_prev.copy(), est.n_samples)
        if r_meas is not None:
            lead = track.latency_s if track.latency_s >= LEAD_MIN_S else 0.0
            est.set_lead(lead)
            y = None
            if lead > 0.0:
                # the sample at its own time; through a gap, the filter's own prediction
                y = est.c_d[0] + est.c_d[1] * self.dt if bridged else track.at(t - lead)
            est.update(r_meas if y is None else y)
            self.r_prev = np.asarray(r_meas, float)
        return r_meas, restarted, False

    def _restart(self, t: float, track: SampledTrack) -> None:
        """The rover's samples are back after a gap bridged by prediction. Where the
        rover really is now differs from the prediction by a step, which the high-gain
        rover block (lightly damped, docs/paper_notes.md item 8) would turn into a jerk
        estimate of hundreds of m/s^3, kicking the drone. Instead the estimate restarts from the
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
        p0 = track.at(last.t_s - w)
        c = np.zeros((4, 3))
        c[1] = (p1 - p0) / w if p0 is not None else self.c_at_gap[1]
        c[0] = p1 + c[1] * (tp - last.t_s)
        c[2] = self.c_at_gap[2]
        self.est.restart(c)
        self.last_gap_s = self.gap_ticks * self.dt
