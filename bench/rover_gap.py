"""What a short rover motion-capture fault costs the tracking, in the lockstep runner.

    python bench/rover_gap.py --seeds 1 2 3 4 5 --speed 0.3 --fault freezes --dur 0.1

Each seed flies configs/scenarios/random_rover.toml following the rover (landing rule
``follow``) at the given RMS rover speed, once clean and once with the rover's motion
capture frozen (``freezes``: the same pose repeated) or dropped (``dropouts``) for
``--dur`` s at ``--at`` s. Printed: the horizontal tracking RMS over [at - 0.5, at + 3]
s of each run and the difference (the fault's cost), their medians and range.
"""
from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

from sitl_vehicle.config import load_scenario
from sitl_vehicle.lockstep.record import COL
from sitl_vehicle.lockstep.sim import run

SCENARIO = Path(__file__).resolve().parent.parent / "configs/scenarios/random_rover.toml"


def window_rms(series: np.ndarray, t0: float, t1: float) -> float:
    t = series[:, COL["t"]]
    m = (t >= t0) & (t <= t1)
    d = series[m][:, [COL["x0"], COL["x1"]]] - series[m][:, [COL["rover0"], COL["rover1"]]]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))


def cost(seed: int, speed: float, fault: str, dur: float, at: float, extra=()) -> tuple:
    sets = ["guidance.landing.rule=follow", f"rover.random.speed_mps={speed}",
            f"sim.duration_s={at + 4.0}", *extra]
    clean = run(load_scenario(str(SCENARIO), sets), seed)
    faulty = run(load_scenario(str(SCENARIO), sets + [
        f"rover.mocap.{fault}=[{{t_s = {at}, duration_s = {dur}}}]"]), seed)
    a, b = (window_rms(r.series, at - 0.5, at + 3.0) for r in (clean, faulty))
    return a, b, b - a


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--speed", type=float, default=0.3)
    ap.add_argument("--fault", choices=("freezes", "dropouts"), default="freezes")
    ap.add_argument("--dur", type=float, default=0.1)
    ap.add_argument("--at", type=float, default=8.0)
    ap.add_argument("--set", action="append", default=[])
    a = ap.parse_args()
    costs = []
    for s in a.seeds:
        c, f, d = cost(s, a.speed, a.fault, a.dur, a.at, a.set)
        costs.append(d)
        print(f"seed {s}: clean {100 * c:.2f} cm, {a.fault} {a.dur:g} s {100 * f:.2f} cm, "
              f"cost {100 * d:+.2f} cm", flush=True)
    print(f"cost median {100 * statistics.median(costs):+.2f} cm "
          f"[{100 * min(costs):+.2f}, {100 * max(costs):+.2f}]")


if __name__ == "__main__":
    main()
