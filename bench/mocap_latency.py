"""Motion-capture path benchmark: capture (the world side of the vehicle) -> zenoh ->
bridge -> MAVLink -> the vehicle, p50 and p99 of the latency to arrival and to the tick
that uses the sample, and the rate the bridge delivered.

    python bench/mocap_latency.py [--seconds 10] [--json]
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

from harness import Stack  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        st = Stack(Path(tmp), realtime=True)   # the wall-clock transport
        try:
            st.start_drone()
            st.start_rover(("--set", "rover.start_mode=AUTO"))
            st.start_bridge()
            time.sleep(args.seconds)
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
        return 1
    stats = json.loads(b.group(1))
    n, a50, a99, u50, u99 = m.groups()
    res = {"samples": int(n), "arrival_p50_ms": float(a50), "arrival_p99_ms": float(a99),
           "use_p50_ms": float(u50), "use_p99_ms": float(u99),
           "delivered_hz_drone": stats["drone"]["forwarded"] / stats["t_s"],
           "delivered_hz_rover": stats["rover"]["forwarded"] / stats["t_s"],
           "gap_max_ms": max(stats["drone"]["gap_max_ms"], stats["rover"]["gap_max_ms"])}
    print(f"motion capture over zenoh + bridge + MAVLink, {n} samples: capture to arrival "
          f"p50 {a50} ms, p99 {a99} ms (target p99 < 5 ms); capture to the tick that uses it "
          f"p50 {u50} ms, p99 {u99} ms (the 100 Hz loop adds up to one period); delivered "
          f"{res['delivered_hz_drone']:.1f} Hz (drone), {res['delivered_hz_rover']:.1f} Hz (rover)")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
