"""The flight-log process of a ``gcs up`` session: it subscribes to what already flows
on zenoh (truth, motion capture in either format, the supervisor's state, the bridge's
statistics) and listens to the vehicle's MAVLink telemetry as a client of the
ground-station link, and writes it all to ``flight.mcap`` and, with ``--foxglove
PORT``, serves it live to Foxglove (ws://127.0.0.1:PORT).

    python -m sitl_vehicle.flightlog.live --connect tcp/127.0.0.1:7470 \\
        --mavlink 127.0.0.1:14570 --mcap RUN/flight.mcap [--foxglove 8765]

zenoh's callbacks only queue; one thread does the logging, so a slow moment here never
holds up a publisher (the vehicles publish their poses blocking and reliable)."""
from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
NICE = 5          # (its zenoh callbacks only queue, so a publisher never waits on it)
MAX_QUEUE = 200_000   # zenoh samples waiting (about 4 min of a --speed 2 flight)

from pymavlink.dialects.v20 import common as M  # noqa: E402

from sitl_vehicle.codecs import DecodeError, decode_pose, decode_truth  # noqa: E402
from sitl_vehicle.config.ros2 import MocapSource  # noqa: E402
from sitl_vehicle.flightlog.channels import FlightLog  # noqa: E402
from sitl_vehicle.flightlog.feed import Feed  # noqa: E402


WANTED = {M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
          M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_DEBUG_VECT,
          M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT}


def wanted_frames(data: bytes, sysid: int = 1) -> bytes:
    """The MAVLink 2 frames of a datagram that the feed reads (the drone's messages of
    WANTED), the rest dropped unparsed: the link forwards everything, and decoding it
    all was most of this process's work."""
    out, i, n = [], 0, len(data)
    while i + 12 <= n and data[i] == 0xFD:
        size = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        if data[i + 5] == sysid and msgid in WANTED:
            out.append(data[i:i + size])
        i += size
    return b"".join(out)


def _body(key: str, after: str) -> str:
    parts = key.split("/")
    return parts[parts.index(after) + 1] if after in parts else "?"


class Recorder:
    def __init__(self, args):
        from sitl_vehicle.zenoh_io import open_session
        self.args = args
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.log = FlightLog(args.mcap, args.foxglove)
        self.feed = Feed(self.log)
        self.bad = 0
        ns = args.namespace
        self.zs = open_session([], args.connect, config=args.zenoh_config)
        q, self.dropped = self.q, 0

        def put(item):              # bounded: a starved logger drops, never grows for good
            if q.qsize() < MAX_QUEUE:
                q.put(item)
            else:
                self.dropped += 1
        keys = {f"{ns}/truth/*/state": "truth", f"{ns}/mocap/*/pose": "mocap",
                f"{ns}/vrpn_mocap/*/pose": "ros2",              # zenoh-bridge-ros2dds
                f"*/{ns}/vrpn_mocap/*/pose/**": "ros2",         # rmw_zenoh
                f"{ns}/landing/state": "landing", f"{ns}/bridge/stats": "stats"}
        self.subs = [self.zs.declare_subscriber(
            k, lambda s, kind=kind: put((kind, str(s.key_expr), bytes(s.payload.to_bytes()))))
            for k, kind in keys.items()]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.005)
        host, port = args.mavlink.rsplit(":", 1)
        self.link = (host, int(port))
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=191)
        self.mav.robust_parsing = True
        self.stop = False

    def _zenoh(self, kind: str, key: str, data: bytes) -> None:
        try:
            if kind == "truth":
                s = decode_truth(data)
                self.feed.on_truth(_body(key, "truth"), s.t_us, s.p_ned_m, s.v_ned_mps)
            elif kind == "mocap":
                self.feed.on_mocap(_body(key, "mocap"), decode_pose(data))
            elif kind == "ros2":
                from sitl_vehicle import ros2
                body = _body(key, "vrpn_mocap")
                self.feed.on_mocap(body, ros2.decode(data, MocapSource(
                    format="ros2", topic=key, name=body)))
            elif kind == "landing":
                self.feed.on_landing_state(json.loads(data))
            elif kind == "stats":
                self.feed.on_bridge_stats(json.loads(data))
        except (DecodeError, ValueError, TypeError, KeyError):
            self.bad += 1

    def run(self) -> int:
        signal.signal(signal.SIGTERM, lambda *a: setattr(self, "stop", True))
        signal.signal(signal.SIGINT, lambda *a: setattr(self, "stop", True))
        where = f"mcap={self.args.mcap or '-'}"
        if self.log.port is not None:
            where += f" foxglove=ws://127.0.0.1:{self.log.port}"
        print(f"READY flightlog {where}", flush=True)
        next_beat = 0.0
        try:
            while not self.stop:
                now = time.monotonic()
                if now >= next_beat:           # a client of the link is one heard of late
                    next_beat = now + 1.0
                    try:
                        self.sock.sendto(M.MAVLink_heartbeat_message(
                            M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(self.mav),
                            self.link)
                    except OSError:
                        pass
                try:
                    data = wanted_frames(self.sock.recv(65535))
                    for m in (self.mav.parse_buffer(data) or []) if data else ():
                        self.feed.on_mavlink(m)
                except (socket.timeout, BlockingIOError):
                    pass
                except Exception:
                    self.bad += 1
                for _ in range(2000):
                    try:
                        item = self.q.get_nowait()
                    except queue.Empty:
                        break
                    self._zenoh(*item)
        finally:
            for s in self.subs:
                try:
                    s.undeclare()
                except Exception:
                    pass
            while True:                       # what was queued before the stop
                try:
                    self._zenoh(*self.q.get_nowait())
                except queue.Empty:
                    break
            self.log.close()
            try:
                self.zs.close()
            except Exception:
                pass
            print("flightlog stopped: " + json.dumps({"messages": self.log.counts,
                                                      "undecodable": self.bad,
                                                      "dropped": self.dropped}), flush=True)
        return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl_vehicle.flightlog.live",
                                 description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--namespace", default="sitl")
    ap.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    ap.add_argument("--zenoh-config", help="a zenoh config file (a secured session's)")
    ap.add_argument("--mavlink", default="127.0.0.1:14570", metavar="HOST:PORT",
                    help="the ground-station link's client port (default 127.0.0.1:14570)")
    ap.add_argument("--mcap", help="write the flight log here (flight.mcap)")
    ap.add_argument("--foxglove", type=int, metavar="PORT",
                    help="serve it live to Foxglove on ws://127.0.0.1:PORT")
    args = ap.parse_args(argv)
    if not args.mcap and args.foxglove is None:
        print("error: nothing to do: give --mcap FILE and/or --foxglove PORT", file=sys.stderr)
        return 2
    try:
        os.nice(NICE)               # a logger: the vehicles and the ground station first
    except OSError:
        pass
    try:
        rec = Recorder(args)
    except Exception as e:          # the port taken, the file not writable, ...
        print(f"error: flight log: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return rec.run()


if __name__ == "__main__":
    sys.exit(main())
