"""Fault injection in flight, shared by tests/processes/test_faults.py (a case per fault, with
assertions), tests/stalllib.py and bench/latency.py.

A Flight is a real stack (vehicle, rover, bridge: separate processes, real MAVLink
and zenoh), the product's ground-station link, and a zenoh watcher of both bodies'
truth. Faults go in as MAV_CMD_INJECT_FAILURE (the vehicle's world side drops,
delays, freezes or offsets its motion capture, or weakens a rotor), as signals to
the processes (SIGSTOP/SIGCONT for a stall, SIGKILL), or as a ground station that
stops talking. What happened is measured on the truth, never on the vehicle's own
estimate."""
from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from gcs.protocol.link import VehicleTimer
from harness import Gcs, Stack
from pymavlink.dialects.v20 import common as MAV
from sitl_vehicle.codecs import decode_truth

HOME_ALT = 488.0
NAN = math.nan
PLATFORM_Z = -0.3
from sitl_vehicle.world.failures import (DELAYED, INTERMITTENT, OFF, OK, STUCK,  # noqa: E402,F401
                                   UNIT_MOTOR as MOTOR, UNIT_VIO as VIO, WRONG)


@dataclass
class Row:
    """One line of the fault report."""
    item: str
    case: str
    figures: dict
    outcome: str

    def line(self) -> str:
        figs = ", ".join(f"{k} {v}" for k, v in self.figures.items())
        return f"{self.item:10s} {self.case:42s} {figs:60s} {self.outcome}"


REPORT: list[Row] = []


class TruthWatch:
    """Both bodies' truth from zenoh, stamped with the wall clock on arrival (the two
    processes have their own vehicle clocks; arrival pairs them within a few ms), and
    with their own time. ``lockstep``: the two clocks step together (the rover's is
    the drone's plus a constant), and ``relative`` pairs on them: after a pause the
    two streams resume in bursts, and paired by arrival a drone 0.06 cm from the rover
    read 8 cm off."""

    def __init__(self, zs, ns: str, lockstep: bool = False):
        self.lock = threading.Lock()
        self.lockstep = lockstep
        self.data = {"drone": [], "rover": []}
        self.t_us = {"drone": [], "rover": []}
        self.subs = [zs.declare_subscriber(f"{ns}/truth/{b}/state", self._cb(b))
                     for b in ("drone", "rover")]

    def _cb(self, body):
        def f(sample):
            try:
                s = decode_truth(bytes(sample.payload.to_bytes()))
            except Exception:
                return
            with self.lock:
                self.data[body].append((time.monotonic(), *s.p_ned_m, *s.v_ned_mps))
                self.t_us[body].append(s.t_us)
        return f

    def wait_vehicle_s(self, seconds: float, wall_max_s: float = 90.0) -> bool:
        """Wait until the drone's own time (its truth's stamps) has run ``seconds`` on:
        a wait for a matter of vehicle time with no ground station to read it from (a
        lockstep on a busy machine runs slower than its --speed). False when the wall
        bound came first."""
        def latest():
            with self.lock:
                return self.t_us["drone"][-1] / 1e6 if self.t_us["drone"] else None
        t_end = time.monotonic() + wall_max_s
        t0 = None
        while time.monotonic() < t_end:
            t = latest()
            if t0 is None:
                t0 = t
            elif t is not None and t - t0 >= seconds:
                return True
            time.sleep(0.02)
        return False

    def arr(self, body: str, t0: float = -math.inf, t1: float = math.inf) -> np.ndarray:
        with self.lock:
            a = np.array(self.data[body], float).reshape(-1, 7)
        return a[(a[:, 0] >= t0) & (a[:, 0] <= t1)]

    def now(self, body: str = "drone") -> np.ndarray:
        a = self.arr(body, time.monotonic() - 0.5)
        return a[-1] if len(a) else np.full(7, NAN)

    def excursion(self, t0: float, t1: float, ref: np.ndarray | None = None) -> tuple[float, float]:
        """Largest horizontal and vertical distance of the drone from ``ref`` (its
        position at t0 by default) over [t0, t1]."""
        a = self.arr("drone", t0, t1)
        if len(a) == 0:
            return NAN, NAN
        ref = a[0, 1:4] if ref is None else ref
        d = a[:, 1:4] - ref
        return float(np.max(np.hypot(d[:, 0], d[:, 1]))), float(np.max(np.abs(d[:, 2])))

    def relative(self, t0: float, t1: float) -> np.ndarray:
        """Drone minus rover (N, 3) for the drone's samples that arrived in [t0, t1],
        paired by arrival time, or in the lockstep by the bodies' own times."""
        rel = self._relative_lockstep(t0, t1) if self.lockstep else self._relative_wall(t0, t1)
        if rel is not None:
            return rel
        d, r = self.arr("drone", t0, t1), self.arr("rover", t0 - 0.1, t1 + 0.1)
        if len(d) == 0 or len(r) < 2:
            return np.zeros((0, 3))
        rp = np.column_stack([np.interp(d[:, 0], r[:, 0], r[:, i]) for i in (1, 2, 3)])
        return d[:, 1:4] - rp

    def _relative_lockstep(self, t0: float, t1: float) -> np.ndarray | None:
        """None where the rover's clock did not run straight on (then: by arrival)."""
        with self.lock:
            d = np.array(self.data["drone"], float).reshape(-1, 7)
            r = np.array(self.data["rover"], float).reshape(-1, 7)
            td = np.array(self.t_us["drone"], float) / 1e6
            tr = np.array(self.t_us["rover"], float) / 1e6
        if len(d) == 0 or len(r) < 2 or np.any(np.diff(tr) <= 0):
            return None
        # the rover's clock minus the drone's: constant in the lockstep; the median of
        # the arrival pairs, which a burst after a pause does not move
        offset = float(np.median(np.interp(d[:, 0], r[:, 0], tr) - td))
        sel = (d[:, 0] >= t0) & (d[:, 0] <= t1)
        t_rover = td[sel] + offset
        rp = np.column_stack([np.interp(t_rover, tr, r[:, i]) for i in (1, 2, 3)])
        return d[sel, 1:4] - rp

    def _relative_wall(self, t0: float, t1: float) -> np.ndarray | None:
        """On the wall clock: each stream's own times mapped onto the monotonic clock by
        its least delayed sample over the window (what a burst or a late arrival does
        not move), and the rover at the drone's mapped times. On a busy machine the
        two streams arrive late by different amounts, and paired by arrival a drone on
        the rover read centimetres off. None where a clock paused within the window
        (its mapping stepped): then by arrival."""
        with self.lock:
            d = np.array(self.data["drone"], float).reshape(-1, 7)
            r = np.array(self.data["rover"], float).reshape(-1, 7)
            td = np.array(self.t_us["drone"], float) / 1e6
            tr = np.array(self.t_us["rover"], float) / 1e6
        mapped = []
        for a, t in ((d, td), (r, tr)):
            w = (a[:, 0] >= t0 - 1.0) & (a[:, 0] <= t1 + 1.0) if len(a) else np.zeros(0, bool)
            a, t = a[w], t[w]
            if len(a) < 20 or np.any(np.diff(t) <= 0):
                return None
            lag = a[:, 0] - t
            half = len(lag) // 2
            if abs(lag[:half].min() - lag[half:].min()) > 0.05:
                return None
            mapped.append((a, t + lag.min()))
        (d, md), (r, mr) = mapped
        sel = (d[:, 0] >= t0) & (d[:, 0] <= t1)
        if not np.any(sel):
            return None
        rp = np.column_stack([np.interp(md[sel], mr, r[:, i]) for i in (1, 2, 3)])
        return d[sel, 1:4] - rp

    def tracking_rms(self, t0: float, t1: float) -> float:
        rel = self.relative(t0, t1)
        return float(np.sqrt(np.mean(np.sum(rel[:, 0:2] ** 2, axis=1)))) if len(rel) else NAN

    def rest(self) -> dict:
        """Where the drone came to rest: on the platform, on the ground, or not at rest;
        its horizontal distance from the rover; the impact speed."""
        a = self.arr("drone", time.monotonic() - 20.0)
        r = self.now("rover")
        if len(a) == 0:
            return {"where": "unknown"}
        p, v = a[-1, 1:4], a[-1, 4:7]
        rel = p - r[1:4]
        moving = np.linalg.norm(v - (r[4:7] if abs(p[2] - PLATFORM_Z) < 0.03 else 0.0)) > 0.05
        # the impact: the fastest descent relative to the surface in the last 20 s
        # before coming to rest
        vz = float(np.max(a[:, 6])) if len(a) else NAN
        if abs(p[2] - PLATFORM_Z) < 0.03 and np.hypot(*rel[0:2]) < 0.3:
            where = "platform"
        elif p[2] > -0.03:
            where = "ground"
        else:
            where = "air"
        if moving and where != "air":
            where += " (moving)"
        return {"where": where, "rover_dist_m": float(np.hypot(*rel[0:2])), "vz_max": vz}


@dataclass
class Flight:
    st: Stack
    speed: float
    g: Gcs = field(init=False)

    def __post_init__(self):
        self.g = Gcs(self.st)
        self.zs = self.st.zenoh()
        self.truth = TruthWatch(self.zs, self.st.ns, lockstep=not self.st.realtime)
        self.states: list[dict] = []
        self._sub = self.zs.declare_subscriber(
            f"{self.st.ns}/landing/state",
            lambda s: self.states.append(json.loads(bytes(s.payload.to_bytes()))))

    @classmethod
    def start(cls, tmp, speed=2.0, drone=(), rover=(), bridge=True,
              realtime=False) -> "Flight":
        tmp.mkdir(parents=True, exist_ok=True)
        st = Stack(tmp, speed=speed, realtime=realtime)
        try:
            st.start_drone(("--set", "failsafe.failure_injection=true", *drone))
            st.start_rover(("--set", "rover.start_mode=AUTO",
                            "--set", "rover.failure_injection=true", *rover))
            if bridge:
                st.start_bridge()
        except Exception:
            st.stop()
            raise
        return cls(st, speed)

    def close(self) -> None:
        try:
            self._sub.undeclare()
            for s in self.truth.subs:
                s.undeclare()
            self.zs.close()
        except Exception:
            pass
        self.g.close()
        self.st.stop()

    # -------------------------------------------------------------- time and state
    def fly(self, vehicle_s: float) -> None:
        """Keep the link going (heartbeats, reading) for this much vehicle time."""
        self.until(lambda: False, vehicle_s)

    def until(self, pred, vehicle_s: float) -> bool:
        """pred() true within ``vehicle_s`` of the vehicle's own time (its time_boot_ms),
        which in the lockstep runs as fast as the machine lets it: on a loaded machine
        the wait stretches with it (30 s of vehicle time once ran out after 15 s of wall
        time, 2 s of vehicle time into a blind landing). A vehicle whose time stopped
        ends it after VehicleTimer's wall bound. Counted from the first message after
        the backlog: timed from a reading seconds old (the socket left unread through
        a stall of ours, past its buffer), the wait ended at once."""
        self.g.drain(0.05)
        expired = VehicleTimer(self.g, self.st.drone_id, vehicle_s, fresh=True).expired
        while not expired():
            self.g.pump(0.02)
            if pred():
                return True
        return False

    def wait_msg(self, pred, vehicle_s: float, types=("LOCAL_POSITION_NED",)):
        """The drone's first message of ``types`` for which pred() is true within
        ``vehicle_s`` of vehicle time, else None."""
        self.g.drain(0.05)
        expired = VehicleTimer(self.g, self.st.drone_id, vehicle_s, fresh=True).expired
        while not expired():
            m = self.g.recv(list(types), 0.1, self.st.drone_id, cond=pred)
            if m is not None:
                return m
        return None

    def mode(self) -> str:
        from gcs.protocol.link import mode_name
        hb = self.g.last.get((self.st.drone_id, "HEARTBEAT"))
        return mode_name(hb.custom_mode) if hb is not None else "?"

    def armed(self) -> bool:
        hb = self.g.last.get((self.st.drone_id, "HEARTBEAT"))
        return bool(hb is not None and hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)

    def phase(self) -> str:
        return self.states[-1]["phase"] if self.states else ""

    # -------------------------------------------------------------- commands
    def inject(self, unit, ftype, instance=0, duration=NAN, *vals, rover=False) -> int:
        vals = list(vals) + [NAN] * (3 - len(vals))
        sysid = self.st.rover_id if rover else self.st.drone_id
        return self.g.command(420, unit, ftype, instance, duration, *vals, sysid=sysid)

    def param(self, name: str, value: float) -> None:
        g = self.g
        kind = MAV.MAV_PARAM_TYPE_INT32 if isinstance(value, int) else MAV.MAV_PARAM_TYPE_REAL32
        if isinstance(value, int):
            from sitl_vehicle.mavlink.px4 import pack_int_param
            value = pack_int_param(value)
        for _ in range(5):
            g.m.mav.param_set_send(self.st.drone_id, 1, name.encode(), float(value), kind)
            m = g.recv(["PARAM_VALUE"], 1.0, self.st.drone_id,
                       cond=lambda m: m.param_id == name)
            if m is not None:
                return
        raise AssertionError(f"no PARAM_VALUE for {name}")

    def takeoff(self, alt=1.5) -> None:
        g = self.g
        assert g.wait(lambda m: m.onboard_control_sensors_health &
                      MAV.MAV_SYS_STATUS_PREARM_CHECK, 20, types=("SYS_STATUS",)), g.texts
        assert g.command(400, 1) == MAV.MAV_RESULT_ACCEPTED, g.texts
        assert g.command(22, 0, 0, 0, NAN, NAN, NAN, HOME_ALT + alt) == MAV.MAV_RESULT_ACCEPTED
        assert self.wait_msg(lambda m: abs(m.z + alt) < 0.05 and abs(m.vz) < 0.05, 40.0)
        assert self.until(lambda: self.mode() == "AUTO.LOITER", 5.0), g.texts

    def follow(self, height=1.0, settle_s=6.0) -> None:
        assert self.g.command(32, self.st.rover_id, height) == MAV.MAV_RESULT_ACCEPTED, \
            self.g.texts
        self.fly(settle_s)

    def request_landing(self, z_offset=1.0) -> dict:
        t0 = time.monotonic()
        while True:
            r = self.st.request(self.zs, {"action": "land", "z_offset_m": z_offset})
            if r["accepted"] or time.monotonic() - t0 > 10:
                return r
            time.sleep(0.2)

    def wait_landing(self, vehicle_s=60.0) -> dict:
        self.until(lambda: self.phase() in ("landed", "aborted"), vehicle_s)
        return self.states[-1] if self.states else {}

    def landing_outcome(self, item: str, case: str, vehicle_s=60.0):
        """Wait for the landing's end and report it (the fault report): the
        supervisor's phase, where the drone came to rest (truth), the touchdown error
        and the truth's distance to the rover. Returns (phase, rest, touchdown error)."""
        final = self.wait_landing(vehicle_s)
        rest = self.truth.rest()
        err = (final.get("result") or {}).get("touchdown_horizontal_error_m", math.nan)
        phase = final.get("phase", "?")
        report(item, case, f"{phase} on the {rest['where']}", touchdown=err,
               truth_dist=rest.get("rover_dist_m", math.nan))
        return phase, rest, err

    def wait_disarmed(self, vehicle_s=30.0) -> bool:
        return self.until(lambda: not self.armed(), vehicle_s)

    def stall(self, name: str, wall_s: float) -> None:
        """SIGSTOP a process for ``wall_s`` of wall time, then SIGCONT (a stall)."""
        pid = next(p for p in self.st.procs if p.name == name).popen.pid
        os.kill(pid, signal.SIGSTOP)
        try:
            t_end = time.monotonic() + wall_s
            while time.monotonic() < t_end:    # the ground station goes on (heartbeats)
                self.g.pump(0.02)
        finally:
            os.kill(pid, signal.SIGCONT)

    def logs(self) -> str:
        return self.st.logs()[-5000:] + "\nGCS texts: " + " | ".join(self.g.texts[-40:])


def cm(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:.1f} cm"


def report(item: str, case: str, outcome: str, **figures) -> Row:
    row = Row(item, case, {k: (cm(v) if isinstance(v, float) else v) for k, v in figures.items()},
              outcome)
    REPORT.append(row)
    print(row.line(), flush=True)
    return row
