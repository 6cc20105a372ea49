"""Motion-capture path benchmark: capture (the world side of the vehicle) -> zenoh ->
bridge -> MAVLink -> the vehicle, p50 and p99 of the latency to arrival and to the tick
that uses the sample, and the rate the bridge delivered; in one run over plain tcp/ and
as gcs up --secure makes it (zenoh over TLS with mutual authentication, access control).
Exit 1 when a p99 is over the 5 ms budget.

    python bench/mocap_latency.py [--seconds 10] [--json] [--plain-only] [--rounds N]
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

from harness import Stack  # noqa: E402

BUDGET_P99_MS = 5.0


def measure(seconds: float, secure: bool) -> dict | None:
    """One realtime stack (plain tcp/, or as gcs up --secure: TLS with mutual
    authentication and the access control); the drone's and the bridge's closing lines."""
    with tempfile.TemporaryDirectory() as tmp:
        sec = None
        if secure:
            from gcs.stack.secure import prepare
            sec = prepare(Path(tmp), "sitl")
        st = Stack(Path(tmp), realtime=True, secure=sec)   # the wall-clock transport
        try:
            st.start_drone()
            st.start_rover(("--set", "rover.start_mode=AUTO"))
            st.start_bridge()
            time.sleep(seconds)
            for p in (st.procs[2], st.procs[0]):
                p.popen.terminate()
                p.popen.wait(timeout=10)
            drone, bridge = st.procs[0].text(), st.procs[2].text()
        finally:
            st.stop()
    m = re.search(r"motion capture: (\d+) samples, capture to arrival p50 ([\d.]+) ms p99 "
                  r"([\d.]+) ms, capture to use p50 ([\d.]+) ms p99 ([\d.]+) ms", drone)
    b = re.search(r"sitl-bridge stopped: (\{.*\})", bridge)
    if not m or not b:
        print(drone[-1500:], bridge[-1500:])
        return None
    stats = json.loads(b.group(1))
    n, a50, a99, u50, u99 = m.groups()
    return {"samples": int(n), "arrival_p50_ms": float(a50), "arrival_p99_ms": float(a99),
            "use_p50_ms": float(u50), "use_p99_ms": float(u99),
            "delivered_hz_drone": stats["drone"]["forwarded"] / stats["t_s"],
            "delivered_hz_rover": stats["rover"]["forwarded"] / stats["t_s"],
            "gap_max_ms": max(stats["drone"]["gap_max_ms"], stats["rover"]["gap_max_ms"])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--plain-only", action="store_true", help="skip the TLS run")
    ap.add_argument("--rounds", type=int, default=1, help="plain and TLS alternated N times")
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {}
    for _ in range(args.rounds):          # alternated, so a busy spell hits both alike
        for name, secure in (("plain", False), ("tls", True))[:1 if args.plain_only else 2]:
            res = measure(args.seconds, secure)
            if res is None:
                return 1
            runs.setdefault(name, []).append(res)
    out = {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
           for name, rs in runs.items()}
    for name, res in out.items():
        print(f"{name:5s} (median of {args.rounds}) motion capture over zenoh + bridge + MAVLink, {res['samples']} "
              f"samples: capture to arrival p50 {res['arrival_p50_ms']} ms, p99 "
              f"{res['arrival_p99_ms']} ms (budget p99 < {BUDGET_P99_MS:g} ms); capture to the "
              f"tick that uses it p50 {res['use_p50_ms']} ms, p99 {res['use_p99_ms']} ms (the "
              f"100 Hz loop adds up to one period); delivered {res['delivered_hz_drone']:.1f} Hz "
              f"(drone), {res['delivered_hz_rover']:.1f} Hz (rover)")
    if "tls" in out:
        d50 = out["tls"]["arrival_p50_ms"] - out["plain"]["arrival_p50_ms"]
        d99 = out["tls"]["arrival_p99_ms"] - out["plain"]["arrival_p99_ms"]
        print(f"TLS + access control adds {d50:+.3f} ms at p50, {d99:+.3f} ms at p99")
    over = [k for k, v in out.items() if v["arrival_p99_ms"] >= BUDGET_P99_MS]
    if over:
        print(f"over the p99 budget of {BUDGET_P99_MS:g} ms: {', '.join(over)}")
    if args.json:
        print(json.dumps(out))
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
