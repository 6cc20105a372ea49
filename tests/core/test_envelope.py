"""The safety envelope (core/envelope.py): the loop monitor, the rover motion a landing
can follow, and what the default configuration does past its envelope (lockstep)."""
import math

import numpy as np
import pytest

from sitl_vehicle.config import load_scenario
from sitl_vehicle.core.envelope import LAG_MAX_M, LoopMonitor, RoverMotion
from sitl_vehicle.lockstep.sim import run

from conftest import SCENARIOS

TILT = math.radians(45.0)


def test_the_monitor_sees_motors_held_at_a_limit_and_then_keeps_quiet():
    m = LoopMonitor(0.01, cooldown_s=1.0)
    assert all(m.update(np.zeros(3), TILT, True, 0) is None for _ in range(100))  # level
    tilted = np.array([math.radians(50.0), 0.0, 0.0])
    whys = [m.update(tilted, TILT, True, 0) for _ in range(100)]
    fired = [i for i, w in enumerate(whys) if w]
    assert len(fired) == 1 and "motors at a limit" in whys[fired[0]]
    # held there, it is said again once per cooldown, not every tick
    assert sum(m.update(tilted, TILT, True, 0) is not None for _ in range(300)) == 3


def test_the_monitor_ignores_a_short_saturation_and_a_brief_tilt():
    m = LoopMonitor(0.01)
    for i in range(300):
        assert m.update(np.array([math.radians(62.0), 0.0, 0.0]) if i % 50 < 5 else np.zeros(3),
                        TILT, i % 10 < 3, 0) is None


def test_the_monitor_sees_the_tilt_leave_its_bound_and_estimates_at_their_bounds():
    m = LoopMonitor(0.01)
    whys = [m.update(np.array([math.radians(65.0), 0.0, 0.0]), TILT, False, 0) for _ in range(20)]
    assert any(w and "tilt 65 deg" in w for w in whys)
    m = LoopMonitor(0.01)
    assert all(m.update(np.zeros(3), TILT, False, 3) is None for _ in range(100))  # level
    whys = [m.update(np.array([0.0, math.radians(50.0), 0.0]), TILT, False, 3)
            for _ in range(30)]
    assert any(w and "3 estimates at their (32) bounds" in w for w in whys)


def _rover(v, a):
    c = np.zeros((4, 3))
    c[1, 0], c[2, 0] = v, a
    return c


def test_a_rover_the_tilt_limit_cannot_follow_is_refused_and_a_slow_one_is_not():
    rm = RoverMotion(0.01)
    for _ in range(1000):
        rm.update(_rover(1.0, 2.0))
    assert rm.too_fast(45.0) is None
    for _ in range(1000):
        rm.update(_rover(1.0, 8.0))
    why = rm.too_fast(45.0)
    assert why and "accelerates at" in why and "45 deg tilt limit" in why


def test_a_rover_that_moves_too_far_within_the_latency_is_refused():
    rm = RoverMotion(0.01)
    for _ in range(1000):
        rm.update(_rover(2.0, 0.0))
    assert rm.too_far_to_land(0.02) is None                     # 4 cm in 20 ms
    assert rm.too_fast(45.0) is None                            # following it is fine
    why = rm.too_far_to_land(0.05)                              # 10 cm in 50 ms
    assert why and "within the motion capture's 50 ms latency" in why
    assert 2.0 * 0.05 > LAG_MAX_M > 2.0 * 0.02


@pytest.mark.slow
def test_past_the_envelope_the_landing_is_refused_and_the_drone_holds():
    # a rover at 4 m/s RMS: every run diverged or crashed before (tilt 70-86 deg)
    sc = load_scenario(SCENARIOS / "random_rover.toml", ["rover.random.speed_mps=4.0",
                                                          "sim.duration_s=12.0"])
    r = run(sc, 1)
    m = r.metrics
    assert m["exit_reason"] == "landing_refused", m["exit_reason"]
    assert m["max_tilt_deg"] < 10.0
    assert any("landing refused: " in text and "accelerates at" in text for _, text in r.events)


@pytest.mark.slow
def test_a_labs_motion_capture_lands_with_nothing_told_to_the_vehicle():
    # the case: 1 mm / 0.5 deg, 50 ms late, 10 ms jitter, 5 % lost, 0.8 m/s rover,
    # crosswind, no EHGO_EV_DELAY and no gains file chosen (before: 30, 4.1 and 21.5 cm)
    sc = load_scenario(SCENARIOS / "lab_mocap.toml")
    errs = []
    for seed in (1, 2, 3):
        r = run(sc, seed)
        assert r.metrics["exit_reason"] == "landed_on_rover", (seed, r.metrics["exit_reason"])
        errs.append(r.metrics["touchdown_horizontal_error_m"])
    assert max(errs) < 0.05 and float(np.median(errs)) < 0.04, errs
