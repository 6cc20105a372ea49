"""Short rover motion-capture faults cost the tracking millimetres (lockstep runner,
seeded; bench/rover_gap.py measures the same over more seeds).

A 0.1 s frozen rover is fused late (its gap is inside the 150 ms fusion horizon); a
0.2 s dropout is a gap, after which the rover estimate restarts from its samples. Both
used to kick the EHGO through its rover block (30c-d): the track's chord across the
gap and its two-sample extrapolation are velocity kinks that the block reads as jerks,
and a restart from a velocity across the gap was 20 cm/s off. Measured before the fix
at 1 m/s (cost of tracking RMS over the 3.5 s after the fault, seeds 1-5): frozen 0.1 s
+4.1 cm median [+0.4, +26.7]; dropout 0.2 s +4.3 cm [+1.3, +61.5]."""
from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np

from sitl_vehicle.config import load_scenario
from sitl_vehicle.lockstep.record import COL
from sitl_vehicle.lockstep.sim import run

SCENARIO = str(Path(__file__).resolve().parent.parent / "configs/scenarios/random_rover.toml")
AT = 8.0
SETS = ["guidance.landing.rule=follow", "rover.random.speed_mps=1.0", f"sim.duration_s={AT + 4}"]


def _rms(series: np.ndarray) -> float:
    t = series[:, COL["t"]]
    m = (t >= AT - 0.5) & (t <= AT + 3.0)
    d = series[m][:, [COL["x0"], COL["x1"]]] - series[m][:, [COL["rover0"], COL["rover1"]]]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))


def _cost(seed: int, fault: str) -> float:
    clean = run(load_scenario(SCENARIO, SETS), seed)
    faulty = run(load_scenario(SCENARIO, SETS + [f"rover.mocap.{fault}"]), seed)
    return _rms(faulty.series) - _rms(clean.series)


def test_a_frozen_rover_for_0_1_s_costs_millimetres():
    costs = [_cost(s, f"freezes=[{{t_s = {AT}, duration_s = 0.1}}]") for s in (1, 3, 5)]
    # before: +26.7, +4.1, +5.4 cm
    assert max(costs) < 0.005, costs


def test_a_0_2_s_rover_dropout_costs_under_a_centimetre_in_the_median():
    costs = [_cost(s, f"dropouts=[{{t_s = {AT}, duration_s = 0.2}}]") for s in (2, 3, 4, 5)]
    # before: +3.0, +4.3, +1.3, +4.0 cm
    assert statistics.median(costs) < 0.01 and max(costs) < 0.03, costs


def test_150_ms_of_latency_with_ev_delay_150_neither_drops_samples_nor_crashes():
    """The issue's run: 150 ms on both bodies from the first sample, EHGO_EV_DELAY
    150. A sample exactly 150 ms old was stale by a rounding, one in two dropped, and
    the drone crashed 1.7 s after the landing request (4.6 m off). Now the samples
    are fused, the landing is refused (above 80 ms) and the drone holds."""
    sc = load_scenario(SCENARIO, ["rover.random.speed_mps=0.5", "mocap.latency_ms=150.0",
                                  "rover.mocap.latency_ms=150.0", "params.EHGO_EV_DELAY=150.0",
                                  "sim.duration_s=8.0"])
    res = run(sc, 1)
    assert res.metrics["exit_reason"] == "timeout", res.events
    assert not any("stale" in text or "failsafe" in text for _, text in res.events), res.events
    x = res.series[:, [COL["x0"], COL["x1"], COL["x2"]]]
    # the landing refused, it holds where it started: no flyaway, no crash
    assert np.abs(x - [-1.5, 0.5, -1.5]).max() < 0.05
