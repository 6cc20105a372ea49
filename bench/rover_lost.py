"""How far the drone overshoots its hold point when the rover-lost failsafe fires while
following, in the lockstep runner.

    python bench/rover_lost.py [--seeds 1 2 3 4 5] [--speed 1.0] [--at 8] [--dur 2]

Each seed flies configs/scenarios/random_rover.toml following the rover (landing rule
``follow``) at the given RMS rover speed; the rover's motion capture drops out for
``--dur`` s at ``--at`` s. FS_ROVER_TO later the failsafe aborts into a hold at the
Commander's ``hold_ned``. Printed per seed: the drone's speed when it fired, the
overshoot (the largest distance of the drone, truth, past the hold point along the
horizontal direction it was moving in, over the 3 s after), the largest horizontal
distance from the hold point over the last second of those 3 s, and the largest
distance from where the drone was when the dropout began; then the medians.
"""
from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

from sitl_vehicle.config import load_scenario
from sitl_vehicle.core.modes import MavResult
from sitl_vehicle.lockstep.sim import Lockstep

SCENARIO = Path(__file__).resolve().parent.parent / "configs/scenarios/random_rover.toml"
AFTER_S = 3.0


def fly(seed: int, speed: float, at: float, dur: float) -> dict:
    sets = ["guidance.landing.rule=follow", f"rover.random.speed_mps={speed}",
            f"rover.mocap.dropouts=[{{t_s = {at}, duration_s = {dur}}}]"]
    sc = load_scenario(str(SCENARIO), sets)
    ls = Lockstep(sc, seed)
    core, world = ls.core, ls.world
    asked, fired, hold, v0, p_start = False, None, None, None, None
    track = []
    for k in range(int(round((at + dur + AFTER_S + 1.0) * sc.control_hz))):
        t = k * ls.dt
        if not asked and t >= sc.hover_s - 1e-9 and core.inputs is not None:
            asked = core.command("land", True)[0] is MavResult.ACCEPTED
        if p_start is None and t >= at:
            p_start = world.state.position.copy()
        w_des = ls.step(k, t)
        if fired is None and any("rover lost" in text for _, text in core.take_events()):
            fired, hold = t, core.commander.hold_ned.copy()
            v0 = world.state.velocity.copy()
        world.advance(w_des, t)
        if fired is not None:
            if t > fired + AFTER_S:
                break
            track.append((t, *world.state.position))
    if fired is None:
        raise RuntimeError(f"seed {seed}: the failsafe never fired")
    a = np.array(track)
    u = v0[0:2] / max(np.hypot(*v0[0:2]), 1e-9)
    past = (a[:, 1:3] - hold[0:2]) @ u
    late = a[a[:, 0] >= fired + AFTER_S - 1.0]
    return dict(speed=float(np.hypot(*v0[0:2])), overshoot=max(0.0, float(past.max())),
                off_hold_last_s=float(np.max(np.hypot(*(late[:, 1:3] - hold[0:2]).T))),
                moved=float(np.max(np.linalg.norm(a[:, 1:4] - p_start, axis=1))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--at", type=float, default=8.0)
    ap.add_argument("--dur", type=float, default=2.0)
    a = ap.parse_args()
    rows = []
    for s in a.seeds:
        r = fly(s, a.speed, a.at, a.dur)
        rows.append(r)
        print(f"seed {s}: speed {r['speed']:.2f} m/s  overshoot {100 * r['overshoot']:.1f} cm"
              f"  off the hold point (last 1 s) {100 * r['off_hold_last_s']:.1f} cm"
              f"  moved {100 * r['moved']:.1f} cm", flush=True)
    for key in ("overshoot", "off_hold_last_s", "moved"):
        v = [100 * r[key] for r in rows]
        print(f"{key}: median {statistics.median(v):.1f} cm [{min(v):.1f}, {max(v):.1f}]")


if __name__ == "__main__":
    main()
