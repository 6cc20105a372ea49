"""The self-configuring observer (core/adapt.py): the noise meter, the epsilon schedule,
and the latency measured on a stream stamped on our own clock (core/tracks.py)."""
import numpy as np
import pytest

from sitl_vehicle.core.adapt import (EPS_REF_T, SIGMA_PRIOR_M, SIGMA_REF_M, EpsSchedule,
                                     NoiseMeter, eps_for_noise)
from sitl_vehicle.core.tracks import SampledTrack


def _moving(t):
    """A body on a smooth path (1 m/s, turning): its jerk is small at 100 Hz."""
    return np.array([np.sin(t), np.cos(0.7 * t), -1.5 + 0.1 * np.sin(0.3 * t)])


@pytest.mark.parametrize("sigma", [1e-5, 1e-4, 1e-3, 3e-3])
def test_the_noise_meter_measures_the_noise_of_a_moving_body(sigma):
    rng = np.random.default_rng(7)
    nm = NoiseMeter()
    for k in range(400):
        t = 0.01 * k
        nm.add(t, _moving(t) + rng.normal(0.0, sigma, 3))
    assert nm.sigma_m == pytest.approx(sigma, rel=0.25)


def test_the_noise_meter_skips_a_lost_sample_and_shrugs_off_a_glitch():
    rng = np.random.default_rng(8)
    nm = NoiseMeter()
    for k in range(400):
        if k % 17 == 0:
            continue                          # lost: no difference across the gap
        p = _moving(0.01 * k) + rng.normal(0.0, 1e-4, 3)
        if k == 200:
            p = p + 0.05                      # one 5 cm glitch
        nm.add(0.01 * k, p)
    assert nm.sigma_m == pytest.approx(1e-4, rel=0.3)


def test_the_schedule_keeps_noise_over_eps_to_the_fourth_and_has_floors():
    assert eps_for_noise(SIGMA_REF_M, 0.02) == pytest.approx(EPS_REF_T)
    # sigma / eps^4 constant: 16x the noise doubles epsilon
    assert eps_for_noise(SIGMA_REF_M / 16, 0.01) == pytest.approx(EPS_REF_T / 2)
    assert eps_for_noise(1e-6, 0.02) == 0.02                # a clean source: the floor
    assert eps_for_noise(1.0, 0.02) <= 0.1                  # and a ceiling


def test_the_schedule_rises_at_once_and_falls_only_after_settling():
    s = EpsSchedule((0.02, 0.02, 0.02), settle=25)
    prior = s.current
    assert prior[0] == pytest.approx(eps_for_noise(SIGMA_PRIOR_M, 0.02))
    for _ in range(24):
        assert s.update(1e-5, 1e-5) is None                  # quiet, not yet long enough
    low = s.update(1e-5, 1e-5)
    assert low is not None and low[0] < prior[0]
    high = s.update(3e-3, 3e-3)                              # noisy: at once
    assert high is not None and high[0] > low[0]


def test_a_stream_on_our_clock_measures_its_latency_and_ignores_ev_delay():
    tr = SampledTrack()
    tr.sync, tr.delay_s = True, 0.08                         # EHGO_EV_DELAY told wrong
    for k in range(200):
        t_cap = 0.01 * k
        tr.add(t_cap, t_cap + 0.05 + 0.01 * (k % 3) / 3, np.array([t_cap, 0.0, 0.0]))
    assert tr.synced and tr.latency_s == pytest.approx(0.05, abs=1e-9)
    assert tr.last_t == pytest.approx(0.01 * 199)            # placed at its capture time
    assert tr.at(1.5)[0] == pytest.approx(1.5)


def test_a_stream_on_another_clock_falls_back_to_ev_delay():
    tr = SampledTrack()
    tr.sync, tr.delay_s = True, 0.05
    for k in range(50):
        t_cap = 1000.0 + 0.01 * k                            # the sender's own clock
        tr.add(t_cap, 0.01 * k + 0.05, np.array([0.01 * k, 0.0, 0.0]))
    assert not tr.synced and tr.latency_s == 0.05
    assert tr.last_t == pytest.approx(0.49)                  # least offset, less the delay


def test_new_floors_in_flight_start_where_the_noise_is_not_at_the_prior():
    # EHGO_EPS_T set in flight: the schedule is rebuilt on the measured noise (from the
    # prior it stepped the observer 0.03 -> 0.07 -> 0.03 and moved a hover 3.1 cm)
    s = EpsSchedule((0.03, 0.02, 0.03), sigma=(1e-5, 1e-5))
    assert s.current == pytest.approx((0.03, 0.02, 0.03))
    assert EpsSchedule((0.03, 0.02, 0.03)).current[0] == pytest.approx(EPS_REF_T)


def test_the_translational_gains_follow_the_observer():
    """gamma of (23) from the scheduled eps_t (core/adapt.py): stiff on a clean motion
    capture, the sweep's (10, 4.5) at 1 mm, softer with more noise, never softer than the
    gains file's and never faster than the rotors allow."""
    from sitl_vehicle.core.adapt import gamma_for_eps
    floor = (3.0, 1.8)
    clean = gamma_for_eps(0.02, floor, 0.02)
    assert clean == pytest.approx((16.0, 5.76))
    at_1mm = gamma_for_eps(0.07, floor, 0.02)
    assert at_1mm == pytest.approx((10.0, 4.55), rel=0.01)
    at_3mm = gamma_for_eps(0.07 * 3 ** 0.25, floor, 0.02)
    assert 6.0 < at_3mm[0] < at_1mm[0]
    assert gamma_for_eps(1.0, floor, 0.02) == floor              # the file's is the floor
    slow_esc = gamma_for_eps(0.02, floor, 0.15)                  # 0.37 / 0.15 s = 2.47 rad/s
    assert slow_esc[0] == pytest.approx(2.467 ** 2, rel=0.01)


class _PlainNoiseMeter:
    """NoiseMeter as it was in numpy, the reference of the compiled one."""

    def __init__(self, window=200, min_n=20, every=10):
        self.window, self.min_n, self.every = window, min_n, every
        self._t, self._p, self._d = [], [], np.zeros((window, 3))
        self.n, self.sigma_m = 0, None

    def add(self, t_s, p):
        self._t.append(t_s)
        self._p.append(np.asarray(p, float))
        if len(self._t) > 4:
            del self._t[0], self._p[0]
        if len(self._t) < 4:
            return
        t = self._t
        h = (t[3] - t[0]) / 3.0
        if h <= 0.0 or max(abs(t[1] - t[0] - h), abs(t[2] - t[1] - h),
                           abs(t[3] - t[2] - h)) > 0.2 * h:
            return
        p = self._p
        self._d[self.n % self.window] = p[3] - 3.0 * p[2] + 3.0 * p[1] - p[0]
        self.n += 1
        if self.n >= self.min_n and self.n % self.every == 0:
            d = self._d[:min(self.n, self.window)]
            self.sigma_m = float(np.median(np.abs(d))) * (1.0 / (0.6745 * np.sqrt(20.0)))

    def reset(self):
        self._t, self._p = [], []


def test_the_compiled_noise_meter_is_the_plain_one_to_the_bit():
    rng = np.random.default_rng(3)
    nm, ref = NoiseMeter(), _PlainNoiseMeter()
    t = 0.0
    for k in range(1500):
        t += 0.01 if k % 23 else 0.02                 # a lost sample now and then
        p = _moving(t) + rng.normal(0.0, 10.0 ** rng.uniform(-5, -2), 3)
        if k == 1400:
            p[1] = np.nan
        if k % 300 == 299:
            nm.reset()
            ref.reset()
        nm.add(t, p)
        ref.add(t, p)
        assert nm.n == ref.n
        assert nm.sigma_m == ref.sigma_m or (np.isnan(nm.sigma_m) and np.isnan(ref.sigma_m))
    assert np.isnan(nm.sigma_m)
