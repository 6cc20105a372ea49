"""The motion-capture emulator draws its noise ahead (world/mocap.py _normals6): the
poses it releases and its generator's state must be those of one draw at a time, the
plain reference below (the emulator as it was), also when the faults change mid-run."""
import heapq
import math

import numpy as np

from sitl_vehicle.config.world import Glitch, MocapFaults, Window
from sitl_vehicle.world.mocap import MocapEmulator


class Reference:
    """The emulator's capture, one random draw at a time."""

    def __init__(self, faults, rng):
        self.faults, self.rng, self.seq, self.queue = faults, rng, 0, []
        self.frozen, self.done = None, set()

    def capture(self, t_s, p_ned, eul):
        f = self.faults
        self.seq += 1
        inside = MocapEmulator._inside
        if (f.dropouts and inside(t_s, f.dropouts)) or \
                (f.loss_fraction > 0 and self.rng.random() < f.loss_fraction):
            return
        if f.freezes and inside(t_s, f.freezes):
            if self.frozen is None:
                self.frozen = (tuple(map(float, p_ned)), tuple(map(float, eul)))
            p, e = self.frozen
        else:
            self.frozen = None
            p = np.asarray(p_ned, float) + self.rng.normal(0.0, f.position_std_m, 3)
            for i, g in enumerate(f.glitches):
                if i not in self.done and t_s >= g.t_s:
                    self.done.add(i)
                    p = p + np.asarray(g.offset_m)
            p = tuple(p.tolist())
            e = tuple((np.asarray(eul, float) +
                       self.rng.normal(0.0, math.radians(f.attitude_std_deg), 3)).tolist())
        delay = f.latency_s + (self.rng.uniform(0.0, f.jitter_s) if f.jitter_s > 0 else 0.0)
        heapq.heappush(self.queue, (t_s + delay, self.seq, int(t_s * 1e6), p, e))


def test_drawn_ahead_as_one_at_a_time():
    plain = MocapFaults(position_std_m=1e-3, attitude_std_deg=0.5, latency_s=0.02,
                        dropouts=(Window(0.5, 0.1),), freezes=(Window(1.0, 0.05),),
                        glitches=(Glitch(1.5, (0.3, 0.0, -0.1)),))
    lossy = MocapFaults(position_std_m=2e-3, latency_s=0.01, jitter_s=0.005,
                        loss_fraction=0.1)
    em = MocapEmulator(plain, np.random.default_rng(7))
    ref = Reference(plain, np.random.default_rng(7))
    rng = np.random.default_rng(1)
    for k in range(1500):             # past one batch of normals (Z_BATCH / 6 captures)
        if k in (700, 1100):          # faults injected mid-run, and taken back
            em.faults = ref.faults = lossy if k == 700 else plain
        p, e = rng.normal(0, 1, 3), rng.normal(0, 0.1, 3)
        em.capture(k * 0.01, p, e)
        ref.capture(k * 0.01, p, e)
    assert em.queue == ref.queue
    em.faults = lossy                 # the normals drawn ahead are given back
    em.capture(15.0, np.zeros(3), np.zeros(3))
    ref.faults = lossy
    ref.capture(15.0, np.zeros(3), np.zeros(3))
    assert em.queue == ref.queue
    assert em.rng.bit_generator.state == ref.rng.bit_generator.state


def test_faults_changed_before_any_draw():
    """A fault injected while nothing was drawn ahead yet (the stream began in a
    dropout): nothing to give back (this crashed the rover process's tick)."""
    dark = MocapFaults(position_std_m=1e-3, dropouts=(Window(0.0, 1.0),))
    lossy = MocapFaults(position_std_m=1e-3, loss_fraction=0.2)
    em = MocapEmulator(dark, np.random.default_rng(3))
    ref = Reference(dark, np.random.default_rng(3))
    for k in range(200):
        if k == 50:                   # inside the dropout: no normal drawn so far
            em.faults = ref.faults = lossy
        em.capture(k * 0.01, np.ones(3), np.zeros(3))
        ref.capture(k * 0.01, np.ones(3), np.zeros(3))
    assert em.queue == ref.queue and em.dropped > 0
    assert em.rng.bit_generator.state == ref.rng.bit_generator.state
