"""Motion-capture latency benchmark: tracking error of the drone following the rover
while the motion capture of both bodies arrives late, with the late samples fused at
their own time (EHGO_LATE_FUSE = 1, fusion.DelayedFusion) and, for comparison in the
same run, extrapolated and fed as if current (EHGO_LATE_FUSE = 0). Real processes
(vehicle, rover, bridge), the latency injected with MAV_CMD_INJECT_FAILURE, truth
from zenoh. Prints a table of medians over the repeats and writes a plot.

    python bench/latency.py [--latencies 0,20,50,100] [--repeats 1] [--out FILE.png]

A series (one flight per setting and repeat) stops at the first case that loses the
rover (RMS over 0.5 m, or the vehicle out of FOLLOW_TARGET): the cases after it are
reported as not flown, since a diverged flight says nothing about the next case.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

from faultlib import DELAYED, NAN, OK, VIO, Flight  # noqa: E402

LOST_M = 0.5


def series(tmp: Path, fuse: int, latencies: list[float], settle_s: float,
           measure_s: float) -> dict[float, float]:
    """One flight: follow the rover, then each latency on both bodies in turn. Returns
    {latency_ms: tracking RMS (m), or inf where the rover was lost, nan not flown}."""
    out = {lat: math.nan for lat in latencies}
    f = Flight.start(tmp, speed=2.0)
    try:
        f.param("EHGO_LATE_FUSE", fuse)
        f.takeoff(1.5)
        f.follow(1.0, settle_s=4.0)
        for lat in latencies:
            for rover in (False, True):
                ok = f.inject(VIO, DELAYED, 0, NAN, lat, 0.0, rover=rover) if lat > 0 \
                    else f.inject(VIO, OK, rover=rover)
                assert ok == 0, f.g.texts[-5:]
            f.fly(settle_s)
            t0 = time.monotonic()
            f.fly(measure_s)
            rms = f.truth.tracking_rms(t0, time.monotonic())
            lost = not rms < LOST_M or f.mode() != "AUTO.FOLLOW_TARGET"
            out[lat] = math.inf if lost else rms
            print(f"  EHGO_LATE_FUSE={fuse} latency {lat:5.0f} ms: "
                  f"{'lost the rover' if lost else f'track RMS {100 * rms:.2f} cm'}", flush=True)
            if lost:
                break
    finally:
        f.close()
    return out


def fmt(v: float) -> str:
    if math.isnan(v):
        return "not flown"
    return "lost" if math.isinf(v) else f"{100 * v:.2f} cm"


def median(vals: list[float]) -> float:
    flown = [v for v in vals if not math.isnan(v)]
    return statistics.median(flown) if flown else math.nan


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--latencies", default="0,20,50,100",
                    help="latencies to inject on both bodies, ms (comma-separated)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--settle", type=float, default=2.0, help="vehicle s before measuring")
    ap.add_argument("--measure", type=float, default=4.0, help="vehicle s measured")
    ap.add_argument("--out", default=str(ROOT / "runs" / "bench-latency.png"))
    args = ap.parse_args()
    try:
        lats = [float(x) for x in args.latencies.split(",")]
    except ValueError:
        ap.error(f"--latencies: not a list of numbers: {args.latencies!r}")
    if not lats or any(not 0 <= x <= 150 for x in lats) or args.repeats < 1:
        ap.error("latencies must be 0-150 ms (past 150 ms a sample is a gap), repeats >= 1")
    results: dict[int, list[dict[float, float]]] = {1: [], 0: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for fuse in (1, 0):
                print(f"repeat {r + 1}/{args.repeats}, EHGO_LATE_FUSE = {fuse}", flush=True)
                results[fuse].append(series(Path(tmp) / f"r{r}f{fuse}", fuse, lats,
                                            args.settle, args.measure))
    med = {fuse: {lat: median([run[lat] for run in runs]) for lat in lats}
           for fuse, runs in results.items()}
    print(f"\ntracking RMS, median of {args.repeats} (both bodies late):")
    print(f"{'latency':>9}  {'fused at its time':>18}  {'fed as current':>15}  ratio")
    for lat in lats:
        a, b = med[1][lat], med[0][lat]
        ratio = b / a if a > 0 and math.isfinite(a) and math.isfinite(b) else math.nan
        print(f"{lat:7.0f} ms  {fmt(a):>18}  {fmt(b):>15}  "
              f"{'' if math.isnan(ratio) else f'{ratio:.1f}x'}")
    plot(med, lats, Path(args.out))
    print(f"plot: {args.out}")
    return 0


def plot(med, lats, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for fuse, label, style in ((1, "fused at its own time (EHGO_LATE_FUSE=1)", "o-"),
                               (0, "extrapolated, fed as current (EHGO_LATE_FUSE=0)", "s--")):
        xs = [lat for lat in lats if math.isfinite(med[fuse][lat])]
        ax.plot(xs, [100 * med[fuse][lat] for lat in xs], style, label=label)
        lost = [lat for lat in lats if math.isinf(med[fuse][lat])]
        if lost:
            ax.plot(lost, [100 * LOST_M] * len(lost), "x", color="tab:red", ms=10,
                    label="lost the rover" if fuse == 0 else None)
    ax.set_yscale("log")
    ax.set_xlabel("motion-capture latency of drone and rover (ms)")
    ax.set_ylabel("tracking RMS (cm)")
    ax.set_title("Following the rover with late motion capture")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
