"""The standalone rover estimate (core/rover_track.py, autopilot.RoverEstimator) on a
late, noisy stream: filtered at the samples' own time and predicted to the tick."""
from dataclasses import replace

import numpy as np
import pytest

from sitl_vehicle.config import load_gains, load_vehicle
from sitl_vehicle.core.autopilot import RoverEstimator, chain_predict, make_model
from sitl_vehicle.core.rover_track import RoverTrack
from sitl_vehicle.core.tracks import SampledTrack

from conftest import ROOT

DT = 0.01


def _mats(eps_rover=0.07):
    v = load_vehicle(ROOT / "configs/vehicle/hexrotor.toml")
    g = load_gains(ROOT / "configs/gains/tuned.toml")
    return make_model(v, replace(g, eps_rover=eps_rover)).mats


def _truth(t):
    """A rover on a circle of 1.5 m at 1 rad/s: 1.5 m/s, 1.5 m/s^2."""
    w, r = 1.0, 1.5
    p = np.array([r * np.cos(w * t), r * np.sin(w * t), -0.3])
    a = np.array([-r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t), 0.0])
    return p, a


def _fly(latency_s, noise_m=1e-3, seconds=8.0, seed=3):
    """The rover's estimate at each tick from samples captured at the tick and heard
    ``latency_s`` later (on our clock: a synced stream). The acceleration error, RMS
    over the last half, and the position error, RMS."""
    rng = np.random.default_rng(seed)
    track = SampledTrack(horizon_s=0.025)
    track.sync = True
    rover = RoverTrack(_mats(), DT)
    n_lat = int(round(latency_s / DT))
    queue = []
    ea, ep = [], []
    for k in range(int(seconds / DT)):
        t = k * DT
        p, _ = _truth(t)
        queue.append((t, p + rng.normal(0.0, noise_m, 3)))
        while queue and queue[0][0] <= t - n_lat * DT + 1e-9:
            tc, pc = queue.pop(0)
            track.add(tc, t, pc)
        rover.measure(t, track, track.age(t), 0.5, None)
        if t > seconds / 2:
            pt, at = _truth(t)
            ea.append(np.linalg.norm(rover.est.c[2, :2] - at[:2]))
            ep.append(np.linalg.norm(rover.est.c[0, :2] - pt[:2]))
    return float(np.sqrt(np.mean(np.square(ea)))), float(np.sqrt(np.mean(np.square(ep))))


def test_a_late_stream_is_filtered_at_its_own_time():
    """50 ms late with 1 mm of noise: fed the samples extrapolated to the tick from the
    last two (noise x 8), the estimate's acceleration was 3 m/s^2 off when a landing
    started on it; filtered at the samples' time and predicted, it stays within what
    the same stream gives on time."""
    a_now, p_now = _fly(0.0)
    a_late, p_late = _fly(0.05)
    assert a_late < 1.5 * a_now, (a_late, a_now)
    assert p_late < 2.0 * p_now + 2e-3, (p_late, p_now)


def test_the_lead_is_the_streams_latency():
    track = SampledTrack()
    track.sync = True
    rover = RoverTrack(_mats(), DT)
    for k in range(300):        # the track's horizon stretches to the lag in ~2 s
        track.add(k * DT, k * DT + 0.05, np.zeros(3))
        rover.measure(k * DT + 0.05, track, track.age(k * DT + 0.05), 0.5, None)
    assert rover.est.lead_s == pytest.approx(0.05)


def test_without_latency_the_estimator_is_the_filter():
    """No latency: no lead, the filter's state is the estimate (the paper's rows stay
    bit-exact)."""
    est = RoverEstimator(_mats(), DT)
    for k in range(5):
        est.update(np.array([0.01 * k, 0.0, 0.0]))
    assert est.lead_s == 0.0 and est.c_d is est.c


def test_chain_prediction_there_and_back():
    c = np.array([[1.0, 2, 3], [0.5, -1, 0], [0.2, 0.1, 0], [3.0, -2, 1]])
    np.testing.assert_allclose(chain_predict(chain_predict(c, 0.05), -0.05), c, atol=1e-12)
    fwd = chain_predict(c, 0.1)
    assert fwd[0, 0] == pytest.approx(1.0 + 0.05 + 0.2 * 0.005 + 3.0 * 1e-3 / 6)


def test_a_restart_lands_on_the_tick_whatever_the_lead():
    est = RoverEstimator(_mats(), DT)
    for k in range(3):
        est.update(np.zeros(3))
    est.set_lead(0.05)
    c = np.zeros((4, 3))
    c[0], c[1] = [1.0, 0, 0], [2.0, 0, 0]
    est.restart(c)
    np.testing.assert_allclose(est.c, c)
    np.testing.assert_allclose(est.c_d[0], [0.9, 0, 0])
