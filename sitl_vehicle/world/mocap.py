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

Z_BATCH = 3000            # standard normals drawn at once (500 captures)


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
    # Normals drawn ahead (see _normals6), while the faults make no other draws
    _mode_faults: MocapFaults | None = None      # the faults _z was decided for
    _z: list | None = None                       # standard normals drawn ahead, or None
    _zi: int = 0                                 # the next one of them
    _z_state: dict | None = None                 # the generator's state before them

    def _set_mode(self, f: MocapFaults) -> None:
        """New faults (the first capture, or an injection): normals are drawn ahead
        only while they are the generator's only draws (no loss, no jitter). Those drawn
        ahead and not used are given back first: the state before them restored and the
        used ones drawn again, so the generator stands where one draw at a time leaves
        it (and the next faults draw what they would have)."""
        if self._z_state is not None:      # (none while nothing was drawn ahead yet)
            self.rng.bit_generator.state = self._z_state
            self.rng.standard_normal(self._zi)
        self._z, self._zi, self._z_state = None, 0, None
        self._mode_faults = f
        if not f.loss_fraction > 0 and not f.jitter_s > 0:
            self._z = []

    def _normals6(self) -> list:
        """The next six standard normals of the generator, drawn Z_BATCH at a time:
        ``rng.normal(0, s, 3)`` is ``0 + s * z`` of the generator's next standard
        normals (numpy's random_normal), so position and attitude noise are those sums
        of these, to the bit, at a fraction of two calls' cost per capture."""
        if self._zi + 6 > len(self._z):
            self._z_state = self.rng.bit_generator.state
            self._z, self._zi = self.rng.standard_normal(Z_BATCH).tolist(), 0
        i = self._zi
        self._zi = i + 6
        return self._z[i:i + 6]

    @staticmethod
    def _inside(t: float, windows) -> bool:
        return any(w.t_s <= t < w.t_s + w.duration_s for w in windows)

    def capture(self, t_s: float, p_ned: np.ndarray, eul: np.ndarray) -> None:
        """A capture of the body at t_s; it is released after the latency. (The
        random draws, their order and number, are what a seed's results are made of.)"""
        f = self.faults
        if f is not self._mode_faults:
            self._set_mode(f)
        self.seq += 1
        if (f.dropouts and self._inside(t_s, f.dropouts)) or \
                (f.loss_fraction > 0 and self.rng.random() < f.loss_fraction):
            self.dropped += 1
            return
        if f.freezes and self._inside(t_s, f.freezes):
            if self.frozen is None:
                self.frozen = (tuple(map(float, p_ned)), tuple(map(float, eul)))
            p, e = self.frozen
        elif self._z is not None:        # only normals drawn: from those drawn ahead
            self.frozen = None
            z = self._normals6()
            ps, es = f.position_std_m, math.radians(f.attitude_std_deg)
            x, y, zz = np.asarray(p_ned, float).tolist()
            p = (x + (0.0 + ps * z[0]), y + (0.0 + ps * z[1]), zz + (0.0 + ps * z[2]))
            if f.glitches:
                p = tuple(self._glitch(t_s, np.array(p)).tolist())
            a, b, c = np.asarray(eul, float).tolist()
            e = (a + (0.0 + es * z[3]), b + (0.0 + es * z[4]), c + (0.0 + es * z[5]))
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
