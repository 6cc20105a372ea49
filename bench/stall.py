"""Motion-capture outages on the wall clock (a stalled process): the cases of
tests/processes/test_stall.py (stalls of the bridge and the rover, a burst of old samples), flown
``--runs`` times in ``--realtime`` mode on real processes; prints each case's figures
and the medians over the runs (the README's reliability rows).

    python bench/stall.py [--runs 3] [--hog] [--keep DIR]

``--hog`` runs a CPU-bound process beside the stack. A run goes on after a case that
fails (the next case starts from wherever the drone is), so a flyaway shows in its
figures rather than stopping the bench.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

import stalllib as S  # noqa: E402

CASES = [("bridge", 0.5, False), ("bridge", 2.0, False), ("bridge", 5.0, False),
         ("bridge", 0.5, True), ("bridge", 2.0, True), ("bridge", 5.0, True),
         ("rover", 2.0, True), ("drone", 1.0, True), ("burst", 0.0, True)]


def one_run(tmp: Path) -> dict:
    out = {}
    f = S.start(tmp)
    try:
        f.takeoff(1.5)
        for name, s, following in CASES:
            key = f"{name} {s:g} s {'following' if following else 'hover'}"
            print(f"  {key}: from vehicle time {S.vehicle_time_s(f):.2f} s", flush=True)
            try:
                if following and f.mode() != "AUTO.FOLLOW_TARGET":
                    S.refollow(f)
                out[key] = S.burst_case(f) if name == "burst" else \
                    S.stall_case(f, name, s, following)
            except AssertionError as e:
                print(f"  {key}: {e}", flush=True)
    finally:
        f.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--hog", action="store_true")
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep each run's logs in KEEP/run<i> (the processes' logs, the "
                         "vehicle's flight log)")
    args = ap.parse_args()
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.hog else None
    runs = []
    try:
        for i in range(args.runs):
            if args.keep is not None:
                runs.append(one_run(args.keep / f"run{i}"))
                continue
            with tempfile.TemporaryDirectory() as d:
                runs.append(one_run(Path(d)))
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    print("\ncase | moved (m) median [min-max] | refollow (m) median [min-max]")
    for key in runs[0]:
        row = [key]
        for fig in ("moved", "refollow"):
            v = [r[key][fig] for r in runs if key in r]
            row.append(f"{statistics.median(v):.2f} [{min(v):.2f}-{max(v):.2f}]")
        print(" | ".join(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
