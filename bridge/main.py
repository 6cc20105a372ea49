"""``sitl-bridge``: the onboard computer of the paper. Relays motion capture from
zenoh to the vehicle over MAVLink (this stage: the relay; the landing supervisor
builds on it)."""
from __future__ import annotations

import argparse
import signal
import sys
import time

from sitl_vehicle.zenoh_io import open_session

from .relay import MocapRelay


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="sitl-bridge", description=__doc__)
    ap.add_argument("--namespace", default="sitl")
    ap.add_argument("--vehicle-port", type=int, default=14560,
                    help="the vehicle's bridge port (UDP, loopback)")
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--rover-id", type=int, default=2)
    ap.add_argument("--connect", action="append", default=None,
                    help="zenoh endpoints to connect to (default: the vehicle's "
                         "tcp/127.0.0.1:7450 and the rover's tcp/127.0.0.1:7451)")
    ap.add_argument("--listen", action="append", default=[])
    ap.add_argument("--mode", choices=("peer", "client"), default="peer",
                    help="zenoh mode: peer (default) or client of a zenohd router")
    args = ap.parse_args(argv)
    connect = args.connect or ["tcp/127.0.0.1:7450", "tcp/127.0.0.1:7451"]
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    signal.signal(signal.SIGINT, lambda *a: stop.append(1))
    zs = open_session(args.listen, connect, args.mode)
    relay = MocapRelay(zs, args.namespace, args.vehicle_port, args.system_id, args.rover_id)
    print(f"READY sitl-bridge namespace={args.namespace} vehicle=udp:127.0.0.1:"
          f"{args.vehicle_port} zenoh={','.join(connect)}", flush=True)
    try:
        while not stop:
            time.sleep(0.1)
    finally:
        relay.close()
        zs.close()
        s = relay.stats
        print("sitl-bridge stopped: " + ", ".join(
            f"{b}: {v.forwarded} forwarded, {v.decode_errors} undecodable, "
            f"{v.out_of_order} out of order, {v.stale} stale" for b, v in s.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
