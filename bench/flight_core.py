"""Flight-core benchmark: microseconds per controller+observer tick, per plant step,
and the real-time factor of the paper_sec5 lockstep run (medians over several runs).

    python bench/flight_core.py [--runs 5] [--json] [--no-profile]

Targets (the issue "Speed"): the lockstep run at least 500x real time (median), the
autopilot tick at most 20 us. Besides the wall-clock figure it prints the run's CPU-time
figure (simulated time over the process's CPU time: what the code costs, whatever the
machine's other users take) and, last, the profile of what is left: one run under
cProfile, the functions by their own time per tick. With --json the last line is one
JSON object with keys tick_us, plant_step_us, realtime_factor, cpu_realtime_factor (and a
few more). The first call of each compiled function loads
numba's cache (or compiles, ~30 s on a fresh checkout); that warm-up is excluded.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sitl_vehicle.core.autopilot import Autopilot, make_model  # noqa: E402
from sitl_vehicle.config import load_scenario  # noqa: E402
from sitl_vehicle.world.plant import N_CS, plant_advance, plant_from_scenario  # noqa: E402
from sitl_vehicle.world.rover import make_path  # noqa: E402
from sitl_vehicle.lockstep.sim import run  # noqa: E402

SCENARIO = Path(__file__).resolve().parent.parent / "configs" / "scenarios" / "paper_sec5.toml"


def bench_tick(sc, n=20000) -> float:
    model = make_model(sc.vehicle, sc.gains)
    ap = Autopilot(model)
    rng = np.random.default_rng(0)
    p0 = np.array([-10.0, 1.0, -5.0])
    ap.reset(p0, np.zeros(3), np.zeros(3), rotors_spinning=True)
    off = np.zeros(12)
    off[0:3] = p0
    meas = p0 + rng.normal(0, 1e-5, (n, 3))
    att = rng.normal(0, 3e-3, (n, 3))
    yc = np.zeros(3)
    for k in range(200):
        ap.tick(meas[k], att[k], yc, off)
    t0 = time.perf_counter()
    for k in range(n):
        ap.tick(meas[k], att[k], yc, off)
    return (time.perf_counter() - t0) / n * 1e6


def bench_plant(sc, n_calls=5000) -> float:
    pl = plant_from_scenario(sc)
    path = make_path(sc.rover, np.random.default_rng(0))
    x = np.zeros(18)
    x[2] = -5.0
    x[12:18] = sc.vehicle.hover_speed_radps
    cs = np.zeros(N_CS)
    w = x[12:18].copy()
    tpc, h = sc.ticks_per_control, 1.0 / sc.physics_hz
    plant_advance(x, cs, w, 0.0, tpc, h, pl.pp, pl.alloc, pl.dist, pl.gusts, path.code,
                  path.params)
    t0 = time.perf_counter()
    for k in range(n_calls):
        plant_advance(x, cs, w, k * tpc * h, tpc, h, pl.pp, pl.alloc, pl.dist, pl.gusts,
                      path.code, path.params)
    return (time.perf_counter() - t0) / (n_calls * tpc) * 1e6


def profile(sc, top: int = 14) -> None:
    """What is left: one paper_sec5 run under cProfile, the functions by their own time
    (tottime) per tick. The profiler's overhead inflates each Python call about 2x; the
    shares are what to read. A compiled function's time is its whole call."""
    import cProfile
    import pstats
    prof = cProfile.Profile()
    prof.enable()
    m = run(sc, 1).metrics
    prof.disable()
    n_ticks = m["sim_time_s"] * sc.control_hz
    st = pstats.Stats(prof)
    rows = sorted(st.stats.items(), key=lambda kv: -kv[1][2])
    total = sum(v[2] for _, v in rows)
    calls = sum(v[1] for _, v in rows)
    print(f"profile of one run (cProfile, {calls / n_ticks:.0f} Python-level calls a tick, "
          f"{total / n_ticks * 1e6:.0f} us a tick profiled):")
    for (file, line, name), (_, nc, tt, _, _) in rows[:top]:
        where = f"{Path(file).parent.name}/{Path(file).name}:{line}" if line else file
        print(f"  {tt / n_ticks * 1e6:6.1f} us/tick {100 * tt / total:5.1f} %  "
              f"{nc / n_ticks:5.1f} calls/tick  {name}  ({where})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--no-profile", action="store_true",
                    help="skip the profile of what is left (one run under cProfile)")
    ap.add_argument("--no-interpreted", action="store_true",
                    help="skip the run of the same code uncompiled (NUMBA_DISABLE_JIT=1)")
    args = ap.parse_args()
    sc = load_scenario(SCENARIO)
    t_warm = time.perf_counter()
    run(sc, 1)                       # warm-up: load (or build) the compiled code
    warm_s = time.perf_counter() - t_warm
    ticks, steps, rtf, walls, cpu_rtf = [], [], [], [], []
    for i in range(args.runs):
        ticks.append(bench_tick(sc))
        steps.append(bench_plant(sc))
        c0 = time.process_time()
        m = run(sc, 1 + i).metrics
        cpu_rtf.append(m["sim_time_s"] / max(time.process_time() - c0, 1e-9))
        rtf.append(m["realtime_factor"])
        walls.append(m["wall_time_s"])
        print(f"run {i + 1}/{args.runs}: tick {ticks[-1]:.1f} us, plant step "
              f"{steps[-1]:.2f} us, paper_sec5 {m['sim_time_s']:.1f} s simulated in "
              f"{m['wall_time_s']:.3f} s = {rtf[-1]:.0f}x real time ({cpu_rtf[-1]:.0f}x "
              "in CPU time)", flush=True)
    res = {"tick_us": statistics.median(ticks), "plant_step_us": statistics.median(steps),
           "realtime_factor": statistics.median(rtf),
           "cpu_realtime_factor": statistics.median(cpu_rtf),
           "paper_sec5_wall_s": statistics.median(walls), "runs": args.runs,
           "warmup_s": warm_s, "physics_hz": sc.physics_hz, "control_hz": sc.control_hz}
    if not args.no_interpreted:
        # the same code, interpreted: 3 s of paper_sec5 in a subprocess
        import os
        import subprocess
        code = ("import sys; sys.path.insert(0, %r); from sitl_vehicle.config import "
                "load_scenario; from sitl_vehicle.lockstep.sim import run; "
                "m = run(load_scenario(%r, ['sim.duration_s=3']), 1).metrics; "
                "print(m['realtime_factor'])" % (str(SCENARIO.parent.parent.parent), str(SCENARIO)))
        env = dict(os.environ, NUMBA_DISABLE_JIT="1")
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, timeout=600)
        res["interpreted_realtime_factor"] = float(r.stdout.strip().splitlines()[-1])
        res["compiled_over_interpreted"] = (res["realtime_factor"]
                                            / res["interpreted_realtime_factor"])
        print(f"same code interpreted (NUMBA_DISABLE_JIT=1): "
              f"{res['interpreted_realtime_factor']:.1f}x real time; compiled is "
              f"{res['compiled_over_interpreted']:.0f}x faster")
    print(f"median: controller+observer tick {res['tick_us']:.1f} us (target <= 20), "
          f"plant step {res['plant_step_us']:.2f} us, paper_sec5 "
          f"{res['realtime_factor']:.0f}x real time, {res['cpu_realtime_factor']:.0f}x in CPU "
          "time (target >= 500) on one core")
    if not args.no_profile:
        profile(sc)
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
