"""The motion-capture emulator of the world side: what a Vicon would publish of a
body, with configurable faults (like ArduPilot's simulated Vicon). Pure: truth and a
random generator in, timed poses out; the caller publishes them.

Faults: Gaussian noise on position and attitude; a fixed latency plus uniform jitter;
random packet loss; scheduled dropouts (nothing published) and freezes (the same pose
repeated, with fresh timestamps, as a stuck tracker does); scheduled glitches (one
sample offset by a jump).
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from sitl_vehicle.codecs import MocapPose
from sitl_vehicle.config import MocapFaults
from sitl_vehicle.core.geometry import euler_to_quaternion_tuple


@dataclass
class MocapEmulator:
    faults: MocapFaults
    rng: np.random.Generator
    seq: int = 0
    # (release time, seq, capture time in us, position, Euler angles): the quaternion
    # is made on release, and only for ``due`` (the flight core takes positions)
    queue: list = field(default_factory=list)
    frozen: tuple | None = None                  # (position, Euler angles) held
    done_glitches: set = field(default_factory=set)
    published: int = 0
    dropped: int = 0

    @staticmethod
    def _inside(t: float, windows) -> bool:
        return any(w.t_s <= t < w.t_s + w.duration_s for w in windows)

    def capture(self, t_s: float, p_ned: np.ndarray, eul: np.ndarray) -> None:
        """A capture of the body at t_s; it is released after the latency. (The
        random draws, their order and number, are what a seed's results are made of.)"""
        f = self.faults
        self.seq += 1
        if (f.dropouts and self._inside(t_s, f.dropouts)) or \
                (f.loss_fraction > 0 and self.rng.random() < f.loss_fraction):
            self.dropped += 1
            return
        if f.freezes and self._inside(t_s, f.freezes):
            if self.frozen is None:
                self.frozen = (tuple(map(float, p_ned)), tuple(map(float, eul)))
            p, e = self.frozen
        else:
            self.frozen = None
            p = np.asarray(p_ned, float) + self.rng.normal(0.0, f.position_std_m, 3)
            if f.glitches:
                p = self._glitch(t_s, p)
            p = tuple(p.tolist())
            e = tuple((np.asarray(eul, float) +
                       self.rng.normal(0.0, math.radians(f.attitude_std_deg), 3)).tolist())
        delay = f.latency_s + (self.rng.uniform(0.0, f.jitter_s) if f.jitter_s > 0 else 0.0)
        heapq.heappush(self.queue, (t_s + delay, self.seq, int(t_s * 1e6), p, e))

    def _glitch(self, t_s: float, p: np.ndarray) -> np.ndarray:
        """p with the offsets of the glitches due by t_s (each applied once)."""
        for i, g in enumerate(self.faults.glitches):
            if i not in self.done_glitches and t_s >= g.t_s:
                self.done_glitches.add(i)
                p = p + np.asarray(g.offset_m)
        return p

    def _release(self, t_s: float) -> list[tuple]:
        out = []
        while self.queue and self.queue[0][0] <= t_s + 1e-9:
            out.append(heapq.heappop(self.queue))
        self.published += len(out)
        return out

    def due(self, t_s: float) -> list[MocapPose]:
        """Poses whose release time has come, oldest first."""
        return [MocapPose(t_us, seq, p, euler_to_quaternion_tuple(*e))
                for _, seq, t_us, p, e in self._release(t_s)]

    def due_positions(self, t_s: float) -> list[tuple[int, tuple]]:
        """As ``due``, but (capture time in us, position) only: what the flight core
        takes, without the quaternion of each pose."""
        return [(t_us, p) for _, _, t_us, p, _ in self._release(t_s)]
