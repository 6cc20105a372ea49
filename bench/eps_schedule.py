"""The tuning sweep behind the epsilon schedule (sitl_vehicle/core/adapt.py).

    python bench/eps_schedule.py [--seeds 101,102] [--workers 2] [--json]

Flies configs/scenarios/random_rover.toml (rover at 1 and 2 m/s RMS, no latency) over
motion-capture noise 10 um - 3 mm x a fixed epsilon eps_t = eps_c in 0.02-0.1 with eps_r
= 0.6 eps_t and eps_r = eps_t (the schedule off: gains.observer.eps_schedule=false), on
the TUNING seeds (101, 102: the reported figures use seeds 1-3), and prints per noise
and epsilon the landings and the median / worst touchdown error, then the epsilon the
schedule picks for each noise beside the grid's best. The schedule's law,
eps_t = 0.07 (sigma / 1 mm)^(1/4), eps_r = 0.6 eps_t, was read off this table.
"""
from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
from multiprocessing import Pool
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl_vehicle.config import load_scenario  # noqa: E402
from sitl_vehicle.core.adapt import R_RATIO, eps_for_noise  # noqa: E402
from sitl_vehicle.lockstep.sim import run  # noqa: E402

NOISES = (1e-5, 1e-4, 3e-4, 1e-3, 3e-3)
EPS = (0.02, 0.03, 0.04, 0.05, 0.07, 0.1)
RATIOS = (R_RATIO, 1.0)
SPEEDS = (1.0, 2.0)


def one(task):
    noise, eps, ratio, speed, seed = task
    ov = [f"mocap.position_std_m={noise}", f"rover.mocap.position_std_m={noise}",
          f"rover.random.speed_mps={speed}", "gains.observer.eps_schedule=false",
          f"gains.observer.eps_translational={eps}",
          f"gains.observer.eps_rotational={max(0.001, round(eps * ratio, 4))}",
          f"gains.observer.eps_rover={eps}"]
    m = run(load_scenario(ROOT / "configs" / "scenarios" / "random_rover.toml", ov), seed).metrics
    return task, m["exit_reason"], m["touchdown_horizontal_error_m"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="101,102")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    tasks = list(itertools.product(NOISES, EPS, RATIOS, SPEEDS, seeds))
    with Pool(a.workers) as pool:
        res = pool.map(one, tasks)
    cells: dict = {}
    for (noise, eps, ratio, _, _), exit_reason, err in res:
        cells.setdefault((noise, eps, ratio), []).append((exit_reason, err))
    rows = []
    print("noise (mm)  eps_t  eps_r  landed  median / worst (cm)")
    for (noise, eps, ratio), runs in sorted(cells.items()):
        errs = [100 * e for x, e in runs if x == "landed_on_rover"]
        row = dict(noise_m=noise, eps_t=eps, eps_r=round(eps * ratio, 4), landed=len(errs),
                   runs=len(runs), median_cm=statistics.median(errs) if errs else None,
                   worst_cm=max(errs) if errs else None)
        rows.append(row)
        print(f"{1e3 * noise:9.3g}  {eps:5.3f}  {row['eps_r']:5.3f}  {len(errs)}/{len(runs)}   "
              + (f"{row['median_cm']:.1f} / {row['worst_cm']:.1f}" if errs else "-"))
    print("\nthe schedule (floors 0.02) against the grid's best (all landed, least worst):")
    for noise in NOISES:
        ok = [r for r in rows if r["noise_m"] == noise and r["landed"] == r["runs"]]
        best = min(ok, key=lambda r: r["worst_cm"]) if ok else None
        print(f"  {1e3 * noise:.3g} mm: schedule eps_t {eps_for_noise(noise, 0.02):.3f} "
              f"eps_r {eps_for_noise(noise, 0.02, R_RATIO):.3f}; grid best " +
              (f"eps_t {best['eps_t']} eps_r {best['eps_r']} ({best['worst_cm']:.1f} cm worst)"
               if best else "none landed every run"))
    if a.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
