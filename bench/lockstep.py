"""The whole simulated system in lockstep as fast as the machine allows.

    python bench/lockstep.py [--mission configs/missions/land_on_rover.toml]
                             [--speed max] [--seed 1] [--json]

Starts vehicle, rover and bridge with ``gcs up --speed max`` (lockstep, on a free port
block), flies the mission with ``gcs mission run --json``, stops everything and prints
vehicle time over wall time, and where one tick's wall time goes: in the drone (its
MAVLink in, its world side, the wait for the lockstep, the flight core, its MAVLink out
and logs), in the rover (its step) and in the bridge (its supervisor and marker). The
wait of the drone is the round trip through zenoh, the rover, the bridge and MAVLink.
Last, what limits it: the CPU time each process (and the ground station) takes a tick,
from /proc over the mission; 10x real time needs their sum under 1 ms per core. With ``--json`` the last line is ``{"speedup": ..., ...}``. Target: 10x real time for
the whole system on 2 cores (the flight core alone runs far faster: bench/flight_core.py).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from gcs.protocol.ports import free_offset  # noqa: E402
def gcs(session: Path, *args, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs.cli", "--session", str(session), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def profiles(run_dir: Path) -> dict:
    out = {}
    for name in ("vehicle", "rover", "bridge"):
        log = run_dir / f"{name}.log"
        text = log.read_text() if log.exists() else ""
        m = re.search(r"PROFILE (\w+) (\{.*?\})", text)
        if m:
            out[m.group(1)] = json.loads(m.group(2))
    return out


def cpu_s(pid: int) -> float | None:
    """A process's CPU time so far (user + system, all its threads), from /proc."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def procs_cpu(session: Path) -> dict[str, float | None]:
    try:
        procs = json.loads(session.read_text())["procs"]
    except (OSError, ValueError, KeyError):
        return {}
    return {p["name"]: cpu_s(p["pid"]) for p in procs}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", default="configs/missions/land_on_rover.toml")
    ap.add_argument("--speed", default="max")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-lockstep-"))
    session = tmp / "session.json"
    r = gcs(session, "up", "--speed", args.speed, "--seed", str(args.seed), "--port-offset",
            str(free_offset()), "--run-dir", str(tmp / "run"))
    if r.returncode != 0:
        print(r.stdout + r.stderr, file=sys.stderr)
        return 1
    try:
        before, kids = procs_cpu(session), resource.getrusage(resource.RUSAGE_CHILDREN)
        r = gcs(session, "mission", "run", args.mission, "--json")
        after, kids2 = procs_cpu(session), resource.getrusage(resource.RUSAGE_CHILDREN)
    finally:
        gcs(session, "down")
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    if not lines:
        print(r.stdout + r.stderr, file=sys.stderr)
        return 1
    res = json.loads(lines[-1])
    prof = profiles(tmp / "run")
    speedup = (res["vehicle_time_s"] or 0.0) / max(res["wall_time_s"], 1e-9)
    print(f"mission {args.mission}: passed {res['passed']}, {res['vehicle_time_s']:.1f} s of "
          f"vehicle time in {res['wall_time_s']:.1f} s wall: {speedup:.1f}x real time "
          f"(target 10x), touchdown error {res['touchdown_error_m']}")
    for who, parts in prof.items():
        total = sum(parts.values())
        shares = ", ".join(f"{k} {v:.0f} us" for k, v in parts.items())
        print(f"  {who}: {shares} (sum {total:.0f} us per tick)")
    # what limits it: CPU. Each process's CPU time over the mission (its zenoh threads
    # included), and the ground station's (the mission command, start-up included)
    ticks = max((res["vehicle_time_s"] or 0.0) * 100.0, 1.0)
    cpu = {k: (after[k] - before[k]) / ticks * 1e6 for k in before
           if before.get(k) is not None and after.get(k) is not None}
    cpu["ground station"] = (kids2.ru_utime + kids2.ru_stime - kids.ru_utime
                             - kids.ru_stime) / ticks * 1e6
    total = sum(cpu.values())
    print("  CPU a tick: " + ", ".join(f"{k} {v:.0f} us" for k, v in cpu.items()) +
          f"; total {total:.0f} us (10x on {os.cpu_count()} cores allows "
          f"{1000 * (os.cpu_count() or 1):.0f} us)")
    if args.json:
        print(json.dumps({"speedup": round(speedup, 2), "passed": res["passed"],
                          "vehicle_time_s": res["vehicle_time_s"],
                          "wall_time_s": res["wall_time_s"], "profile_us_per_tick": prof,
                          "cpu_us_per_tick": {k: round(v, 1) for k, v in cpu.items()}}))
    return 0 if res["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
