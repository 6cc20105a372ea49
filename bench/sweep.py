"""Sweep throughput: landings per minute on this machine, 1 worker against 2.

    python bench/sweep.py [--runs 30] [--rounds 3] [--scenario FILE] [--json]

Flies ``--runs`` seeds of the scenario (paper_sec5: each a whole landing of the lockstep
flight core, as `sitl-vehicle sweep` flies them) on a process pool of 1 worker, then
on one of 2, ``--rounds`` times alternately (so a neighbour's load falls on both), and
prints the median over the rounds of landings per minute for each (wall time from the
pool's start to its last result, the workers' start-up included), the 2/1 ratio, the
median run's wall and CPU time (their gap: waiting for a core the machine's other
users hold), and each worker's start-up: how much longer its first run took
than the median (importing the flight core and loading its compiled code from numba's
cache; without the cache it would compile, about 20 s). With ``--json`` the last line
is one JSON object. Targets (the issue "Speed"): 3,000 landings a minute on 2 workers, 2 workers >= 1.8x one.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl_vehicle.config import load_scenario  # noqa: E402
from sitl_vehicle.sweep.runner import local_results  # noqa: E402
from sitl_vehicle.sweep.worker import Task  # noqa: E402


def measure(sc, runs: int, workers: int) -> dict:
    tasks = [Task(f"s{seed}", sc, seed) for seed in range(1, runs + 1)]
    t0 = time.perf_counter()
    results = [m for _, m, err in local_results(tasks, workers) if err is None]
    wall = time.perf_counter() - t0
    landed = sum(bool(m["success"]) for m in results)
    med = statistics.median(m["run_wall_s"] for m in results)
    cpu = statistics.median(m["run_cpu_s"] for m in results)
    first: dict[str, float] = {}
    for m in results:              # results come in completion order: a worker's first
        first.setdefault(m["worker"], m["run_wall_s"])
    return {"workers": workers, "runs": len(results), "landed": landed, "wall_s": wall,
            "landings_per_min": 60.0 * landed / wall, "runs_per_min": 60.0 * len(results) / wall,
            "median_run_s": med, "median_run_cpu_s": cpu, "sim_s_per_run": statistics.median(
                m["sim_time_s"] for m in results),
            "worker_startup_s": sorted(max(0.0, v - med) for v in first.values())}


def _median_round(ms: list[dict]) -> dict:
    """The round with the median landings per minute."""
    return sorted(ms, key=lambda m: m["landings_per_min"])[len(ms) // 2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=30, help="runs per pool and round (30)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of 1 then 2 workers (3)")
    ap.add_argument("--scenario", default=str(ROOT / "configs/scenarios/paper_sec5.toml"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    rounds = {1: [], 2: []}
    for _ in range(args.rounds):
        for w in (1, 2):
            rounds[w].append(measure(sc, args.runs, w))
    one, two = (_median_round(rounds[w]) for w in (1, 2))
    ratio = two["landings_per_min"] / max(one["landings_per_min"], 1e-9)
    load = os.getloadavg()[0]
    for m in (one, two):
        print(f"{m['workers']} worker(s): {m['landed']}/{m['runs']} landed in {m['wall_s']:.1f} s"
              f" = {m['landings_per_min']:.0f} landings/min (median round; median run "
              f"{m['median_run_s']:.3f} s wall, {m['median_run_cpu_s']:.3f} s CPU for {m['sim_s_per_run']:.1f} s of flight); worker start-up "
              + ", ".join(f"{s:.2f} s" for s in m["worker_startup_s"]))
    print(f"2 workers / 1 worker: {ratio:.2f}x (target 1.8x); 2 workers: "
          f"{two['landings_per_min']:.0f} landings/min (target 3000); "
          f"{os.cpu_count()} cores, load average {load:.1f}")
    print(f"on idle cores (CPU time per run): {60.0 / one['median_run_cpu_s']:.0f} "
          f"landings/min per core")
    if args.json:
        print(json.dumps({"landings_per_min_1": round(one["landings_per_min"], 1),
                          "landings_per_min_2": round(two["landings_per_min"], 1),
                          "ratio": round(ratio, 3), "load_average": load,
                          "landings_per_min_per_idle_core": round(
                              60.0 / one["median_run_cpu_s"], 1),
                          "rounds": rounds}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
