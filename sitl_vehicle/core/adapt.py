"""The observer that configures itself: motion-capture noise measured from the samples,
and the per-block epsilon of the EHGO (29)-(31) scheduled on it.

Why epsilon, and why this law. The EHGO's gains are H_j = alpha_j / eps^j (30b-c):
white measurement noise of standard deviation sigma reaches the j-th estimate of a
block scaled by 1/eps^(j-1), so the highest estimate, the lumped disturbance
(sigma_rho, and through theta_r the rotational block's varsigma_xi, docs/paper_notes.md
P4), carries noise ~ sigma / eps^4 once it has passed the rotational block. The
paper's conclusion names the remedy for when noise becomes a problem: a slower
observer, or one whose gain changes ([12] Ahrens and Khalil's switched-gain observer,
Automatica 45(4), 2009; [40] Astolfi et al.'s low-power observer; [41] Khalil's cascade).
We keep the paper's observer and schedule its epsilon on the noise measured in flight,
so that sigma / eps^4 stays where a sweep found the flight good:

    eps_t(sigma) = clip(EPS_REF_T * (sigma / SIGMA_REF_M)^(1/4), eps_floor_t, EPS_MAX)
    eps_r(sigma) = clip(R_RATIO * eps_t(sigma), eps_floor_r, EPS_MAX)
    eps_c(sigma_rover) as eps_t, on the rover's own noise

The reference point EPS_REF_T = 0.07 at SIGMA_REF_M = 1 mm and the ratio R_RATIO = 0.6
come from the tuning sweep (bench/eps_schedule.py, seeds 101-102, random_rover at 1
and 2 m/s): at each noise of 10 um - 3 mm the eps_t it gives is the best of the grid
within one grid step. Below about 20 um the law reaches the floor: the gains file's
own epsilon (Table 2's 0.02), so a clean motion capture flies the paper's observer.

The translational loop follows the observer. Its gains gamma1, gamma2 of (23) set
the loop's natural frequency omega (gamma1 = omega^2, gamma2 = 2 zeta omega): the
position error a lagging estimate leaves is the estimate's error over gamma1, so a
stiff loop tracks a fast rover closely, but it must stay slower than the observer that
feeds it (a slow observer, on a noisy motion capture, under a stiff loop diverged). So
omega follows the scheduled eps_t (or eps_r / R_RATIO, when a file sets the rotational
block slower than the schedule would):

    omega(eps_t) = clip(OMEGA_REF * (EPS_REF_T / eps_t)^OMEGA_POW, sqrt(gamma1_file),
                        min(OMEGA_MAX, OMEGA_ROTOR / tau_rotor))
    gamma1 = omega^2,  gamma2 = max(gamma2_file, 2 ZETA omega)

Only the horizontal axes: the vertical keeps the file's gamma (the platform's height
does not move; under the paper_step rule the offset's 1 m step, bounded by (51) to
gamma1 delta_rho, slammed a stiff loop onto the platform). OMEGA_REF = 3.16 rad/s at
eps_t = 0.07 (1 mm), OMEGA_MAX = 4 rad/s (gamma (16, 5.8): a
stiffer loop, (16, 8) or (25, 8), diverged against the attitude loop even on a clean
motion capture), ZETA = 0.72, OMEGA_POW = 0.8; read off a sweep of gamma (3, 1.8) /
(6, 3.4) / (10, 4.5) / (16, 6) x noise 0.1-3 mm x latency 0-50 ms on random_rover at
2 m/s, tuning seeds 101-109 (docs/robust_default.md). At 1 mm and no latency the
landings came down within 2.8 cm (5.1 cm median, 8.5 cm worst with the file's (3, 1.8)).
The loop must also stay slower than the rotors: tau_rotor is the lag compensation's
tau_c when it is on, else the observer's tau_m (17); with a slow ESC (0.15 s, no
compensation) a hover under (16, 6) diverged and under (10, 4.5) wobbled 8.5 cm, and
(6, 3.4) held within 0.7 cm: OMEGA_ROTOR = 0.37.

The noise is measured on the samples themselves, not on the observer's innovation
(which the observer's own gain shapes): the third difference of positions sampled at
a steady rate, d3 = y_k - 3 y_(k-1) + 3 y_(k-2) - y_(k-3), is the noise's
(variance 20 sigma^2) plus jerk * h^3 of the motion (5e-5 m at 50 m/s^3, below the
floor's noise); its median absolute value over a window, / (0.6745 sqrt 20), is
sigma, robust to a glitch or a lost sample. Pure: samples in, numbers out.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numba import njit

from sitl_vehicle.core.autopilot import make_model

SIGMA_REF_M, EPS_REF_T, R_RATIO, EPS_MAX = 1e-3, 0.07, 0.6, 0.1
OMEGA_REF, OMEGA_POW, OMEGA_MAX, ZETA, OMEGA_ROTOR = 3.16, 0.8, 4.0, 0.72, 0.37
SOFT_S = 3.0              # motors at a limit SOFT_MOTOR_FRAC: the file's gamma this long
SOFT_MOTOR_FRAC = 0.3
# ... with the tilt past this share of CTL_TILT_MAX: a manoeuvre at the motors' limits,
# not the rotor noise of a noisy attitude estimate (1 deg: motors at a limit 84 % of the
# ticks in a level flight, which softened gamma for good and timed out 5 of 5 landings)
SOFT_TILT_SHARE = 0.5
SLOW_FACTOR = 1.4         # the loop monitor's slow-down (AdaptiveObserver._slow_observer)
# the noise assumed before it is measured: a lab's worst (a fast observer on a noisy
# motion capture diverges within a second; a slow one on a clean one only lags)
SIGMA_PRIOR_M = 1e-3
MAD_TO_SIGMA = 1.0 / (0.6745 * math.sqrt(20.0))


class NoiseMeter:
    """The noise of one motion-capture stream (module docstring). ``add`` takes each
    accepted sample (its time on the vehicle's clock and position); ``sigma_m`` is the
    noise of the last ``window`` steady third differences (None before ``min_n``)."""

    def __init__(self, window: int = 200, min_n: int = 20, every: int = 10):
        self.window, self.min_n, self.every = window, min_n, every
        # the last four samples (time, x, y, z), newest last, the third differences as
        # a flat ring of 3 * window, and the counts [samples held, differences taken]:
        # a sample is one compiled call (_noise_add)
        self._s = np.zeros((4, 4))
        self._d = np.zeros(3 * window)
        self._k = np.zeros(2, np.int64)
        self.sigma_m: float | None = None

    @property
    def n(self) -> int:
        """The third differences taken."""
        return int(self._k[1])

    def add(self, t_s: float, p) -> None:
        sigma = _noise_add(self._s, self._d, self._k, t_s, np.asarray(p, float), self.window,
                           self.min_n, self.every)
        if sigma >= 0.0 or sigma != sigma:           # a new median (NaN too)
            self.sigma_m = sigma * MAD_TO_SIGMA

    def reset(self) -> None:
        """A gap or a new time base: the next differences start afresh (kept sigma)."""
        self._k[0] = 0


@njit(cache=True)
def _noise_add(s, d, k, t_s, p, window, min_n, every) -> float:
    """NoiseMeter.add: the sample into the last four ``s`` (k[0] held), its third
    difference p3 - 3 p2 + 3 p1 - p0 into the ring ``d`` when the four are steady (k[1]
    taken), and the median of the ring's absolute values when one is due (else -1)."""
    if k[0] == 4:
        for i in range(3):
            s[i, :] = s[i + 1, :]
    else:
        k[0] += 1
    r = k[0] - 1
    s[r, 0] = t_s
    for i in range(3):
        s[r, 1 + i] = p[i]
    if k[0] < 4:
        return -1.0
    h = (s[3, 0] - s[0, 0]) / 3.0
    if h <= 0.0 or max(abs(s[1, 0] - s[0, 0] - h), abs(s[2, 0] - s[1, 0] - h),
                       abs(s[3, 0] - s[2, 0] - h)) > 0.2 * h:
        return -1.0                    # not steady (a lost sample): no difference
    j = 3 * (k[1] % window)
    for i in range(3):
        d[j + i] = s[3, 1 + i] - 3.0 * s[2, 1 + i] + 3.0 * s[1, 1 + i] - s[0, 1 + i]
    k[1] += 1
    n = k[1]
    if n >= min_n and n % every == 0:
        return _median_abs(d, 3 * min(n, window))
    return -1.0


@njit(cache=True)
def _median_abs(d: np.ndarray, m: int) -> float:
    """float(np.median(np.abs(d[:m]))), to the bit (numba's median selects the same
    middle order statistics, and halves the sum of two as numpy's does), NaN if any
    is NaN."""
    a = np.abs(d[:m])
    for v in a:
        if np.isnan(v):
            return np.nan
    return np.median(a)


def eps_for_noise(sigma_m: float, floor: float, ratio: float = 1.0) -> float:
    """The scheduled epsilon of a block for noise ``sigma_m`` (module docstring)."""
    eps = ratio * EPS_REF_T * (max(sigma_m, 1e-9) / SIGMA_REF_M) ** 0.25
    return min(max(eps, floor), max(EPS_MAX, floor))


def gamma_for_eps(eps_t: float, gamma_floor: tuple[float, float],
                  rotor_tau_s: float) -> tuple[float, float]:
    """The translational gains (gamma1, gamma2) of (23) for the translational block's
    epsilon ``eps_t`` and the rotors' response time ``rotor_tau_s`` (module docstring),
    never softer than ``gamma_floor``."""
    w_top = min(OMEGA_MAX, OMEGA_ROTOR / max(rotor_tau_s, 1e-6))
    w = OMEGA_REF * (EPS_REF_T / eps_t) ** OMEGA_POW
    w = min(w, w_top)
    if w <= math.sqrt(gamma_floor[0]):
        return tuple(gamma_floor)          # the gains file's, as it is
    return (max(w * w, gamma_floor[0]), max(2.0 * ZETA * w, gamma_floor[1]))


class EpsSchedule:
    """The three epsilons flown, from the measured noise of drone and rover.

    ``update`` returns the new (eps_t, eps_r, eps_c) when they should change, else
    None. A larger epsilon (more noise measured) is taken at once; a smaller one only
    when it is 20 % smaller and has been asked for ``settle`` calls (ticks) in a row,
    and then in steps of at most STEP_DOWN, so a moment of quiet samples never makes
    the observer faster than its noise allows."""

    STEP_DOWN = 4.0

    def __init__(self, floors: tuple[float, float, float], settle: int = 25,
                 sigma: tuple[float | None, float | None] = (None, None)):
        """``sigma``: the noise already measured (new floors in flight, a parameter
        set): the schedule starts where it is, not at the prior (which stepped a hover's
        observer from 0.03 to 0.07 and back: 3.1 cm, measured)."""
        self.floors = floors
        self.settle = settle
        self.current = self.target(*sigma)
        self._lower = 0
        self._key: tuple | None = None       # (sigmas, current, floors) of the last verdict
        self._verdict: tuple = ()            # (want, up, down) for _key

    def target(self, sigma_drone: float | None, sigma_rover: float | None
               ) -> tuple[float, float, float]:
        ft, fr, fc = self.floors
        sd = SIGMA_PRIOR_M if sigma_drone is None else sigma_drone
        sr = sd if sigma_rover is None else sigma_rover
        return (eps_for_noise(sd, ft), eps_for_noise(sd, fr, R_RATIO),
                eps_for_noise(sr, fc))

    def update(self, sigma_drone: float | None, sigma_rover: float | None
               ) -> tuple[float, float, float] | None:
        cur = self.current
        key = (sigma_drone, sigma_rover, cur, self.floors)
        if key != self._key:
            # the noise changes every few samples, the epsilons rarely: the verdicts
            # are those of the last call until one of them does
            want = self.target(sigma_drone, sigma_rover)
            up = any(w > c * 1.05 for w, c in zip(want, cur))
            down = all(w <= c for w, c in zip(want, cur)) and \
                any(w < c / 1.2 for w, c in zip(want, cur))
            self._key, self._verdict = key, (want, up, down)
        want, up, down = self._verdict
        if up:
            # never lower one block while raising another within the same step
            self.current = tuple(max(w, c) if w < c else w for w, c in zip(want, cur))
            self._lower = 0
            return self.current
        if down:
            self._lower += 1
            if self._lower >= self.settle:
                # in steps of at most STEP_DOWN: one step from a slow observer to a
                # fast one moved a hover by 1.3 cm (measured), the steps by a tenth
                self._lower = 0
                self.current = tuple(max(w, c / self.STEP_DOWN) for w, c in zip(want, cur))
                return self.current
        else:
            self._lower = 0
        return None


class AdaptiveObserver:
    """The flight core's part of it (a mixin of flight_core.FlightCore): the model
    built with the scheduled epsilons, and their change as the noise is measured."""

    def _make_model(self):
        """The autopilot's model from the parameters, with the scheduled epsilons when
        EHGO_EPS_AUTO (core/adapt.py: the EHGO_EPS_* are then their floors)."""
        g = self.params.gains()
        if not g.eps_schedule:
            self.eps_sched = None
        else:
            floors = (g.eps_translational, g.eps_rotational, g.eps_rover)
            if self.eps_sched is None or self.eps_sched.floors != floors:
                self.eps_sched = EpsSchedule(floors, sigma=(self.noise["drone"].sigma_m,
                                                            self.noise["rover"].sigma_m))
            e = self.eps_sched.current
            g = replace(g, eps_translational=e[0], eps_rotational=e[1], eps_rover=e[2])
        if g.gamma_schedule and self.gamma_soft_until >= 0.0:
            g = replace(g, gamma_schedule=False)     # the loop monitor tripped: the file's
        if g.gamma_schedule:
            tau = g.lag_compensation_tau_s if g.lag_compensation_tau_s > 0.0 else \
                g.observer_motor_tau_s
            # the slower of the translational and the rotational block sets the pace (the
            # schedule flies eps_r = R_RATIO eps_t; a file may set them apart)
            eps = max(g.eps_translational, g.eps_rotational / R_RATIO)
            g = replace(g, gamma=gamma_for_eps(eps, g.gamma, tau), gamma_z=g.gamma)
        self.gamma_flown = g.gamma
        return make_model(self.vehicle, g)

    def _schedule_eps(self) -> None:
        """The epsilons follow the measured noise (adapt.EpsSchedule); a change takes
        new matrices from the next tick on, the estimate kept (Autopilot.set_model)."""
        sd, sr = self.noise["drone"].sigma_m, self.noise["rover"].sigma_m
        if self.eps_sched.update(sd, sr) is None:
            return
        self.model = self._make_model()
        self.autopilot.set_model(self.model)
        self.rover_est.mats = self.model.mats
        e = self.eps_sched.current
        gm = self.gamma_flown
        self._event("info", f"observer epsilon {e[0]:.3f} / {e[1]:.3f} / {e[2]:.3f} "
                    f"(translational / rotational / rover), gamma {gm[0]:.1f} / {gm[1]:.1f}, "
                    f"for motion-capture noise {_mm(sd)} (drone), {_mm(sr)} (rover)")

    def _slow_observer(self) -> None:
        """The loop monitor saw the loop leaving its envelope: with the schedule on,
        every epsilon up by SLOW_FACTOR at once (a slower observer passes less noise
        and peaks less), falling back with the measured noise as before."""
        if self.eps_sched is None:
            return
        self.eps_sched.current = tuple(min(EPS_MAX, e * SLOW_FACTOR)
                                       for e in self.eps_sched.current)
        self.eps_sched._lower = -10 * self.eps_sched.settle     # stays up ~10 settles
        self.model = self._make_model()
        self.autopilot.set_model(self.model)
        self.rover_est.mats = self.model.mats

    def _soften_gamma(self, motor_frac: float) -> None:
        """The motors sit at a limit SOFT_MOTOR_FRAC of the loop monitor's window: the
        gains file's gamma for SOFT_S, before the loop leaves its envelope. With the
        observer's tau_m twice the rotors' (bench/reproduce.py d) the stiff loop
        saturated the motors 84 % of the time on the approach and one seed in five
        diverged; softened only once the monitor tripped (at 80 %), two did."""
        self.gamma_soft_until = self.t + SOFT_S
        self.model = self._make_model()
        self.autopilot.set_model(self.model)
        self.rover_est.mats = self.model.mats
        gm = self.gamma_flown
        self._event("notice", f"motors at a limit {100 * motor_frac:.0f} % of the last "
                    f"0.5 s: gamma {gm[0]:.1f} / {gm[1]:.1f} for {SOFT_S:g} s")

    def _unsoften_gamma(self) -> None:
        """SOFT_S after the loop monitor tripped: gamma's schedule again."""
        self.gamma_soft_until = -1.0
        self.model = self._make_model()
        self.autopilot.set_model(self.model)
        self.rover_est.mats = self.model.mats

    def mocap_latency_s(self) -> float:
        """The drone's motion-capture latency: measured on a synced stream (tracks.
        SampledTrack), else EHGO_EV_DELAY."""
        return self.mocap.latency_s



def _mm(sigma_m: float | None) -> str:
    return "not yet measured" if sigma_m is None else f"{1e3 * sigma_m:.3f} mm"
