"""Late motion capture, fused at its own time (the EHGO of (30) with a fusion horizon).

A high-gain observer cannot take a late measurement as if it were current: with
eps = 0.02 its innovation loop has a bandwidth of ~150 rad/s, so 50 ms of latency
inside that loop (or an extrapolated measurement, whose error it takes for a
disturbance) makes it diverge (measured: 0.8-6 m with the extrapolation this
replaces). PX4's EKF2 meets the same problem with a fusion time horizon and an output
predictor; this is that scheme for the EHGO:

* blocks 1 and 3 of (30) are linear in their inputs once the model input u_rho
  is known, so they can be rerun. Their state ``z`` is kept at the newest tick
  ``k`` for which the positions of the drone and of its reference (the rover
  platform) have both arrived (the fusion horizon), and is advanced tick by tick,
  with the normal observer matrices, as late samples come in (``catch_up``), with
  the u_rho recorded at each tick;
* the estimate the controller uses is ``z`` predicted from ``k`` to now on the model
  alone: the same block with its innovations taken out (ehgo.predictor_system),
  driven by the recorded u_rho (the rotors the controller really commanded, through
  the actuator model (17)), the disturbance estimates held (``predict``).

The innovation loop then has no delay in it, and the latency is outside it, as in a
Smith predictor. Pure: numpy in, numpy out; the vehicle supplies the samples.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from sitl_vehicle.core.ehgo import PC1, PC2, PC3, RHO1, RHO2, SIG_RHO, EhgoMatrices, update_translational_rover
from sitl_vehicle.core.geometry import norm

# the states of blocks 1 and 3 in chi: rho1, rho2, sigma_rho | p_c1..p_c3, sigma_pc
BLOCK13 = np.r_[0:9, 18:30]


Sample = Callable[[int], "tuple[np.ndarray, np.ndarray | None] | None"]


class DelayedFusion:
    """The fusion horizon of the motion-capture measurements (module docstring).

    Per tick ``n`` the vehicle calls ``record`` (the model inputs of the tick); in
    normal running ``follow`` (the horizon is
    now); with late samples ``catch_up`` then ``predict``, whose result replaces
    blocks 1 and 3 of chi before the tick, which then runs as the predictor
    (Autopilot.tick(predict=True))."""

    def __init__(self, keep: int = 48):
        self.keep = keep
        self.tick = np.full(keep, -1, dtype=np.int64)
        self.u0 = np.zeros((keep, 3))       # u_rho at the start of the tick's period
        self.u1 = np.zeros((keep, 3))       # ... and at its end
        self.z = np.zeros(30)               # blocks 1 and 3 at tick k (the rest unused)
        self.k = -1
        self.p = np.zeros(3)                # the drone position fed at tick k
        self.p_c = np.zeros(3)              # ... and the reference position
        self.active = False                 # the estimate is a prediction from k
        self.reseat_pending = False

    def record(self, n: int, u0: np.ndarray, u1: np.ndarray) -> None:
        i = n % self.keep
        self.tick[i] = n
        self.u0[i], self.u1[i] = u0, u1

    def follow(self, chi: np.ndarray, n: int, p_fed: np.ndarray, yc_fed: np.ndarray) -> None:
        """The horizon is tick ``n``: chi is an estimate from measurements to n."""
        self.z[:] = chi
        self.k = n
        self.p[:], self.p_c[:] = p_fed, yc_fed
        self.active = False

    def resync(self, chi: np.ndarray, n: int) -> None:
        """Start the horizon again at ``n`` from chi (after a change of coordinates,
        ehgo.rebase, which the saved inputs do not know): the samples up to n are
        dropped, the positions fed there are the estimate's own."""
        self.z[:] = chi
        self.k = n
        self.p_c[:] = chi[PC1:PC1 + 3]
        self.p[:] = chi[RHO1:RHO1 + 3] + self.p_c

    def _has(self, j: int) -> bool:
        return self.tick[j % self.keep] == j

    def catch_up(self, sample: Sample, k_to: int, mats: EhgoMatrices,
                 dt: float) -> np.ndarray | None:
        """Advance the horizon over the ticks up to ``k_to`` whose measurements
        ``sample(j)`` -> (drone, reference) have arrived (stops at the first without a
        drone sample, or without recorded inputs). A reference given as None (its
        samples stopped: a gap) is the block's own prediction, so the drone's samples
        are still fused and the reference's estimate runs on without an innovation
        (a stale value fed instead is a step to a high-gain observer: 1 mm is a
        disturbance estimate of metres per second squared). With ``reseat_pending``
        (a gap of the drone's samples ended), the first drone sample is not fed as a
        step but the horizon is moved onto it (as Autopilot.reseat does): returns that
        move, else None."""
        moved = None
        for j in range(self.k + 1, k_to + 1):
            if not self._has(j):
                break
            s = sample(j)
            if s is None:
                break
            p, yc = s
            i = j % self.keep
            if yc is None:
                z = self.z
                yc = z[PC1:PC1 + 3] + z[PC2:PC2 + 3] * dt + 0.5 * z[PC3:PC3 + 3] * dt * dt
            if self.reseat_pending:
                z = self.z
                acc = self.u0[i] + z[SIG_RHO:SIG_RHO + 3]
                pred = (z[RHO1:RHO1 + 3] + z[PC1:PC1 + 3] +
                        (z[RHO2:RHO2 + 3] + z[PC2:PC2 + 3]) * dt + 0.5 * acc * dt * dt)
                moved = p - pred
                z[RHO1:RHO1 + 3] += moved
                self.p += moved
                self.reseat_pending = False
            w0 = np.stack((self.p - self.p_c, self.p_c, self.u0[i]))
            w1 = np.stack((p - yc, yc, self.u1[i]))
            update_translational_rover(self.z, mats.phi_t, mats.q0_t, mats.q1_t, w0, w1)
            self.k = j
            self.p[:], self.p_c[:] = p, yc
        return moved

    def predict(self, n: int, mats: EhgoMatrices) -> np.ndarray:
        """Blocks 1 and 3 at tick n - 1, predicted from the horizon on the model.
        Returns a 30-vector (only BLOCK13 meaningful)."""
        z = self.z.copy()
        zero = np.zeros(3)
        for j in range(self.k + 1, n):
            if not self._has(j):
                continue                    # no inputs recorded (cannot happen in flight)
            i = j % self.keep
            w0 = np.stack((zero, zero, self.u0[i]))
            w1 = np.stack((zero, zero, self.u1[i]))
            update_translational_rover(z, mats.phi_p, mats.q0_p, mats.q1_p, w0, w1)
        return z

    def horizon_residual(self) -> float:
        """The last fused drone sample against the estimate at its time (m)."""
        return norm(self.p - self.z[RHO1:RHO1 + 3] - self.z[PC1:PC1 + 3])
