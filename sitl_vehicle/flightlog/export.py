"""``flight.mcap`` from a run folder's logs (``gcs log export RUN --mcap``): the truth
logs (``drone<N>_truth.csv``, ``rover<M>_truth.csv``, 100 Hz) and the drone's tlog
(the motion capture it received from the bridge as ODOMETRY and LANDING_TARGET, its
mode, estimates and EHGO stream), merged in vehicle time into the channels of
channels.py; ``/mocap/stats`` (rate and age per body, each second) is computed from the
motion capture received. Not in the logs, so not in the file: the supervisor's state
(on zenoh only; ``gcs up`` records it live)."""
from __future__ import annotations

import csv
import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from sitl_vehicle.codecs import MocapPose  # noqa: E402
from sitl_vehicle.core.geometry import euler_to_quaternion_tuple  # noqa: E402
from sitl_vehicle.flightlog.channels import FlightLog  # noqa: E402
from sitl_vehicle.flightlog.feed import Feed  # noqa: E402

TIMED = {"LOCAL_POSITION_NED": "time_boot_ms", "DEBUG_VECT": "time_usec",
         "NAMED_VALUE_FLOAT": "time_boot_ms", "ODOMETRY": "time_usec",
         "ATTITUDE": "time_boot_ms", "SYSTEM_TIME": "time_boot_ms"}


def _truth(path: Path, body: str) -> list[tuple]:
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            try:
                t = float(row["t_s"])
                p = (float(row["x"]), float(row["y"]), float(row["z"]))
                v = (float(row["vx"]), float(row["vy"]), float(row["vz"]))
                q = euler_to_quaternion_tuple(float(row["roll"]), float(row["pitch"]),
                                              float(row["yaw"])) if "roll" in row else None
            except (KeyError, TypeError, ValueError):
                continue                    # a torn last line (a killed process)
            out.append((int(round(t * 1e9)), 0, "truth", (body, p, v, q)))
    return out


def _tlog(path: Path, sysid: int) -> list[tuple]:
    """(t_ns, order, kind, message) of the drone's tlog; a message without a time of its
    own (HEARTBEAT) takes the last one before it."""
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(path), dialect="common")
    out, t_ns, i = [], 0, 0
    while True:
        try:
            m = log.recv_match()
        except Exception:
            break                           # a truncated last record
        if m is None:
            break
        typ = m.get_type()
        if typ == "BAD_DATA" or m.get_srcSystem() != sysid:
            continue
        f = TIMED.get(typ)
        if f is not None and m.get_srcComponent() == 1:
            v = getattr(m, f, 0)
            t_ns = int(v) * (1_000_000 if f.endswith("_ms") else 1000)
        i += 1
        when = int(m.time_usec) * 1000 if typ in ("ODOMETRY", "LANDING_TARGET") else t_ns
        out.append((when, i, "mavlink", m))
    return out


def export_run(run: Path, out: Path | None = None) -> tuple[Path, dict]:
    """Write RUN/flight.mcap (RUN/flight_from_logs.mcap when the run has one already, as
    a ``gcs up`` run does; or ``out``) from the run's logs; (path, counts per topic).
    FileNotFoundError when the run has no drone truth log nor tlog."""
    run = Path(run)
    if out is None:                 # a live flight.mcap (gcs up) holds more: kept
        out = run / ("flight.mcap" if not (run / "flight.mcap").exists() else
                     "flight_from_logs.mcap")
    out = Path(out)
    drone_csv = sorted(run.glob("drone*_truth.csv"))
    tlogs = sorted(run.glob("drone*.tlog"))
    if not drone_csv and not tlogs:
        raise FileNotFoundError(f"{run}: no drone*_truth.csv nor drone*.tlog")
    sysid = int((tlogs or drone_csv)[0].name.split("drone")[1].split(".")[0].split("_")[0]
                or 1)
    events = []
    for f in drone_csv[:1]:
        events += _truth(f, "drone")
    for f in sorted(run.glob("rover*_truth.csv"))[:1]:
        events += _truth(f, "rover")
    for f in tlogs[:1]:
        events += _tlog(f, sysid)
    events.sort(key=lambda e: (e[0], e[1]))
    log = FlightLog(out)
    feed = Feed(log, drone_id=sysid)
    rx: dict[str, list[int]] = {"drone": [], "rover": []}   # motion capture as it arrived
    next_stats = 1_000_000_000
    try:
        for t_ns, _, kind, x in events:
            if t_ns >= next_stats:         # the bridge's statistics, as they would have read
                next_stats += 1_000_000_000 * max(1, (t_ns - next_stats) // 1_000_000_000)
                st = {"t_s": t_ns / 1e9}
                for body, ts in rx.items():
                    rx[body] = [t for t in ts if t_ns - t <= 1_000_000_000]
                    st[body] = {"rate_hz": len(rx[body]),
                                "age_s": (t_ns - ts[-1]) / 1e9 if ts else None}
                log.record("/mocap/stats", t_ns, st)
            if kind == "truth":
                body, p, v, q = x
                if q is not None and body == "drone":
                    feed.q["drone"] = q
                feed.on_truth(body, t_ns // 1000, p, v)
                continue
            typ = x.get_type()
            if typ == "ODOMETRY" and x.get_srcComponent() != 1:         # from the bridge
                feed.on_mocap("drone", MocapPose(int(x.time_usec), 0, (x.x, x.y, x.z),
                                                 tuple(x.q)))
                rx["drone"].append(t_ns)
            elif typ == "LANDING_TARGET" and x.get_srcComponent() != 1:
                feed.on_mocap("rover", MocapPose(int(x.time_usec), 0, (x.x, x.y, x.z),
                                                 tuple(x.q)))
                rx["rover"].append(t_ns)
            else:
                feed.on_mavlink(x)
        return out, dict(log.counts)
    finally:
        log.close()
