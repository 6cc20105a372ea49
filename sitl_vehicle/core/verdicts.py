"""The flight core's verdicts on each motion-capture sample before it is taken: stale
(older than the fusion horizon), frozen (a tracker repeating a pose) or refused by the
jump gate. ``SampleVerdicts`` is mixed into flight_core.FlightCore, which holds what
they read and count (stale_runs, frozen_runs, counts, commander.settings) and says what
they found (``_event``). Pure: the caller hands in the capture and receive times."""
from __future__ import annotations

from typing import Callable

import numpy as np

from sitl_vehicle.core.geometry import norm
from sitl_vehicle.core.tracks import JumpGate, SampledTrack


class SampleVerdicts:
    """The sample verdicts of the flight core (a mixin: see the module's docstring)."""

    def _stale(self, what: str, track: SampledTrack, t_capture_s: float | None,
               t_rx_s: float) -> bool:
        """A sample captured longer ago than the fusion can use (LATE_MAX_S by the
        clock mapping: the backlog after an outage) is dropped and counted, never taken
        as the present; the estimate is reseated on the first current one after the
        gap, and the jump gate, without recent samples, measures against the estimate.
        Returns True to drop."""
        run, ok = self.stale_runs[what], track.admit(t_capture_s, t_rx_s)
        if ok and not run.n:
            return False                 # current, and no run of stale ones to end
        text = run.end() if ok else run.drop(track.arrival_age_s)
        if text:
            self._event("notice" if ok else "warning", text)
        self.counts["stale"] += not ok
        return not ok

    def _frozen(self, what: str, repeated: bool) -> bool:
        """A frozen tracker repeats the same pose with fresh timestamps; a real one
        never repeats to the last bit a body that moves (the drone in flight, the
        rover at speed). Such a sample (``repeated``: the stream's last one again,
        while the body moves) is dropped: stale data is a gap (flown on the
        prediction, then reseated), not a body that stopped dead. Even the first
        repeat is: one 10 ms standstill in the samples reads as a 50 m/s^2
        deceleration to the high-gain observer (it kicked the drone by 0.5-0.9 m, and
        a frozen rover by metres). Returns True to drop."""
        if not repeated:
            self.frozen_runs[what] = 0
            return False
        self.frozen_runs[what] += 1
        if self.frozen_runs[what] == 1:
            n = self.counts["frozen"] = self.counts["frozen"] + 1
            if n <= 5 or n % 100 == 0:
                self._event("warning", f"{what} frozen (the same pose repeated): ignored")
        return True

    def _gated(self, what: str, track: SampledTrack, gate: JumpGate, p: np.ndarray,
               t_capture_s: float | None, now: float,
               estimate: Callable[[], np.ndarray | None]) -> str:
        """The jump gate of one sample stream: 'ok', 'reject' (counted, the first of a
        run reported) or 'reopen' (the track forgotten, so it restarts from the new
        samples). Where the stream has no recent samples around the sample's time (a
        gap, or a timestamp from elsewhere) the reference is the estimate (asked of
        ``estimate()`` only then), with a coarser limit."""
        limit = self.commander.settings.max_position_jump_m
        ref = track.expected(t_capture_s, now)
        if ref is None:
            ref, limit = estimate(), max(1.0, 5.0 * limit)
        jump = 0.0 if ref is None else norm(p - ref)
        verdict = gate.check(jump, limit)
        if verdict.startswith("reject"):
            self.counts["rejected"] += 1
            if verdict == "reject_first":
                self._event("warning", f"{what} sample rejected: {jump:.2f} m from the stream")
            return "reject"
        if verdict == "reopen":
            self._event("warning", f"{what} accepted again after {gate.run_max} rejected "
                        f"samples ({jump:.2f} m off): estimate restarted on it")
            track.clear()
        return verdict

