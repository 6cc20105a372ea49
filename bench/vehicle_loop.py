"""Real-time loop benchmark: the vehicle's tick jitter (p50, p99) and overruns at
100 Hz, with the rover, the bridge and a listening ground station running.

    python bench/vehicle_loop.py [--seconds 20] [--speed 1] [--json]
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

from harness import Gcs, Stack  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        st = Stack(Path(tmp), speed=args.speed, realtime=True)   # the wall-clock loop
        try:
            st.start_drone()
            st.start_rover(("--set", "rover.start_mode=AUTO"))
            st.start_bridge()
            g = Gcs(st)
            n = 0
            t0 = time.monotonic()
            while time.monotonic() - t0 < args.seconds:
                if g.recv(["ATTITUDE", "LOCAL_POSITION_NED"], 0.5) is not None:
                    n += 1
            st.procs[0].popen.terminate()
            st.procs[0].popen.wait(timeout=10)
            text = st.procs[0].text()
        finally:
            st.stop()
    m = re.search(r"(\d+) ticks, (\d+) overruns, jitter p50 (\d+) us p99 (\d+) us", text)
    if not m:
        print(text[-2000:])
        return 1
    ticks, over, p50, p99 = map(int, m.groups())
    res = {"ticks": ticks, "overruns": over, "jitter_p50_us": p50, "jitter_p99_us": p99,
           "period_us": 10000 / args.speed, "gcs_messages": n, "speed": args.speed}
    print(f"vehicle loop at {100 * args.speed:.0f} Hz wall for {args.seconds:.0f} s: {ticks} ticks, "
          f"{over} overruns, wake-up lateness p50 {p50} us, p99 {p99} us "
          f"({100 * p99 / res['period_us']:.1f} % of the period); the GCS read {n} messages")
    if args.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
