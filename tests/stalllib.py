"""Motion-capture outages on the wall clock (a stalled process), shared by tests/processes/test_stall.py
(the cases, with their bounds) and bench/stall.py (the same cases, several runs, the
README figures). A Flight (faultlib.py) in ``--realtime`` mode: a stall is a SIGSTOP of
a process for that much wall time, a burst is 200 ODOMETRY samples with old capture
times sent to the vehicle's motion-capture port. What happened is measured on the truth."""
from __future__ import annotations

import math
import socket
import time

import numpy as np

from faultlib import Flight, report
from pymavlink.dialects.v20 import common as MAV

ACC = MAV.MAV_RESULT_ACCEPTED
COMPANION = 191


def start(tmp, drone=()) -> Flight:
    """A realtime stack whose motion-capture failsafe holds for 8 s before it lands
    in place (FS_MOCAP_HOLD, 2 s by default), so a 5 s outage is a hold throughout, and
    which declares the rover lost after 0.3 s (FS_ROVER_TO, 0.5 s by default): with the
    default the drone follows the rover's prediction 0.2 s longer into a rover stall,
    and a 2 s rover stall measured 47-51 cm, on the test's 0.5 m bound."""
    f = Flight.start(tmp, speed=1.0, realtime=True, drone=drone)
    f.param("FS_MOCAP_HOLD", 8.0)
    f.param("FS_ROVER_TO", 0.3)
    return f


def moved(f: Flight, t0: float, t1: float, ref: np.ndarray) -> float:
    """The largest 3-D distance of the drone (truth) from ``ref`` over [t0, t1]."""
    a = f.truth.arr("drone", t0, t1)
    return float(np.max(np.linalg.norm(a[:, 1:4] - ref, axis=1))) if len(a) else math.nan


def outage(f: Flight, what: str, cause, after_s: float = 2.0) -> tuple[float, str]:
    """Run ``cause()`` (a stall, a burst) and fly ``after_s`` on: the drone's largest
    distance from where it was when the outage began, and the mode after."""
    f.fly(0.5)
    t0 = time.monotonic()
    ref = f.truth.now()[1:4]
    cause()
    f.fly(after_s)
    d = moved(f, t0, time.monotonic(), ref)
    return d, f.mode()


def refollow(f: Flight, settle_s: float = 6.0) -> float:
    """Ask for FOLLOW_TARGET again (DO_FOLLOW, 1 m above) and, after ``settle_s``, the
    largest horizontal distance from the rover over the last second (truth)."""
    if f.mode() != "AUTO.FOLLOW_TARGET":
        assert f.g.command(32, f.st.rover_id, 1.0) == ACC, f.g.texts
    f.fly(settle_s)
    t1 = time.monotonic()
    rel = f.truth.relative(t1 - 1.0, t1)
    return float(np.max(np.hypot(rel[:, 0], rel[:, 1]))) if len(rel) else math.nan


def stall_case(f: Flight, name: str, wall_s: float, following: bool) -> dict:
    """SIGSTOP ``name`` for ``wall_s``; while following, ask to follow again after it.
    Reports and returns the figures."""
    d, mode = outage(f, name, lambda: f.stall(name, wall_s))
    back = refollow(f) if following else math.nan
    case = f"{name} SIGSTOP {wall_s:g} s, {'following' if following else 'hover'}"
    figs = dict(moved=d)
    if following:
        figs["refollow"] = back
    report("16 stall", case, f"mode after: {mode}", **figs)
    return {"moved": d, "mode": mode, "refollow": back}


def vehicle_time_s(f: Flight) -> float:
    m = f.g.recv(["LOCAL_POSITION_NED"], 2.0, f.st.drone_id)
    assert m is not None, f.logs()
    return m.time_boot_ms / 1e3


def burst(f: Flight, n: int = 200, age_s: float = 2.5) -> None:
    """``n`` ODOMETRY samples at once on the vehicle's motion-capture port, captured
    (time_usec, the vehicle's clock as the bridge stamps it) from ``age_s`` ago on at
    100 Hz, at where the drone really was then (truth): a backlog delivered late."""
    t_v = vehicle_time_s(f)
    now = time.monotonic()
    hist = f.truth.arr("drone", now - age_s - 0.5, now)
    assert len(hist) > 10, "no truth history"
    mav = MAV.MAVLink(None, srcSystem=f.st.drone_id, srcComponent=COMPANION)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    nan = math.nan
    try:
        for i in range(n):
            dt = -age_s + 0.01 * i
            p = [float(np.interp(now + dt, hist[:, 0], hist[:, j])) for j in (1, 2, 3)]
            msg = MAV.MAVLink_odometry_message(
                int((t_v + dt) * 1e6), MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_FRAME_BODY_FRD,
                *p, [1.0, 0.0, 0.0, 0.0], nan, nan, nan, nan, nan, nan, [nan] * 21,
                [nan] * 21, 0, MAV.MAV_ESTIMATOR_TYPE_MOCAP, 100)
            sock.sendto(msg.pack(mav), ("127.0.0.1", f.st.ports["bridge"]))
            mav.seq = (mav.seq + 1) % 256
    finally:
        sock.close()


def burst_case(f: Flight) -> dict:
    """The burst while following: the live stream goes on beside it, so the vehicle
    must go on following. The worst horizontal distance from the rover over the 3 s
    after it and over the last second of them, and how far the drone moved (it follows
    the rover meanwhile)."""
    f.fly(0.5)
    t0 = time.monotonic()
    ref = f.truth.now()[1:4]
    burst(f)
    f.fly(3.0)
    t1 = time.monotonic()
    rel = f.truth.relative(t0, t1)
    dist = np.hypot(rel[:, 0], rel[:, 1]) if len(rel) else np.full(1, math.nan)
    worst, last = float(np.max(dist)), float(np.max(dist[-len(dist) // 3:]))
    d, mode = moved(f, t0, t1, ref), f.mode()
    report("16 stall", "burst of 200 samples 0.5-2.5 s old, following", f"mode after: {mode}",
           moved=d, worst_from_rover=worst, last_s=last)
    return {"moved": d, "mode": mode, "worst": worst, "refollow": last}
