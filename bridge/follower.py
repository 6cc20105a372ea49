"""The bridge's part of the lockstep (sitl_vehicle/sync.py): for each tick of the drone,
once every motion-capture pose the drone and the rover published with it has been
relayed, run the landing supervisor at the tick's time and send the vehicle the
LOCKSTEP marker. Runs on zenoh's threads as the pieces arrive (no hop through the main
loop); the main loop only checks the bound on a silent rover."""
from __future__ import annotations

import math
import threading
import time
from collections import deque

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.sync import (MARKER_NAME, SEQ_WAIT_S, Participants, decode, done_key,
                               tick_key)


class LockstepFollower:
    def __init__(self, bridge, zs, ns: str, rover_timeout_s: float):
        self.bridge = bridge
        self.lock = threading.RLock()
        self.pending: deque = deque()        # ticks of the drone not yet done
        self.rover_done = -1                 # the rover's last tick done
        self.rover_seq = -1                  # the seq of its last pose published then
        self.rover_pose_t = math.inf         # and its capture time (us; ROS 2 poses)
        self.rover_timeout_s = rover_timeout_s
        self.rover_lost = False
        self.t_s: float | None = None        # vehicle time: the last tick done
        self.waiting_since: float | None = None
        self.ticks = 0
        self.done_k = -1                     # the last tick done (marker sent)
        self.tick_s = 0.0                    # wall s in the supervisor and the marker
        self.subs = [zs.declare_subscriber(tick_key(ns), self._on_tick),
                     zs.declare_subscriber(done_key(ns, "rover"), self._on_rover)]
        self.peers = Participants(zs, ns, "bridge")      # after the subscribers

    @property
    def active(self) -> bool:
        """Vehicle time comes from the drone's ticks (its token is there, or ticks are
        still to be done)."""
        return self.peers.has("drone") or bool(self.pending)

    def _on_tick(self, sample) -> None:
        d = decode(sample.payload)
        if d is None or not isinstance(d.get("k"), int) or not isinstance(d.get("t_us"), int):
            return
        with self.lock:
            if d["k"] <= self.done_k or any(q["k"] == d["k"] for q in self.pending):
                if d["k"] <= self.done_k:        # our marker was lost: send it again
                    self._marker(self.done_k)
                return
            self.pending.append(d)
        self.advance()

    def _on_rover(self, sample) -> None:
        d = decode(sample.payload)
        if d is None or not isinstance(d.get("k"), int):
            return
        with self.lock:
            self.rover_done = max(self.rover_done, d["k"])
            self.rover_seq = max(self.rover_seq, int(d.get("seq", -1)))
            if isinstance(d.get("pose_t_us"), int):
                self.rover_pose_t = d["pose_t_us"] if self.rover_pose_t == math.inf else \
                    max(self.rover_pose_t, d["pose_t_us"])
            if self.rover_lost:
                self.rover_lost = False
                self.bridge.statustext("rover back in the lockstep", "notice")
        self.advance()

    def advance(self) -> None:
        """Do every pending tick whose pieces are all in (called from the relay's pose
        callbacks too, and by the main loop for the rover's bound)."""
        with self.lock:
            while self.pending:
                d = self.pending[0]
                if not self._ready(d):
                    return
                self.pending.popleft()
                self.waiting_since = None
                self._do(d)

    def _ready(self, d: dict) -> bool:
        relay = self.bridge.relay
        now = time.monotonic()
        if self.waiting_since is None:
            self.waiting_since = now
        if not relay.processed("drone", d.get("seq", -1), d.get("pose_t_us", math.inf)) and \
                now - self.waiting_since < SEQ_WAIT_S:
            return False                     # (a pose lost on the way is given up)
        rover_in = self.peers.has("rover") and not self.rover_lost
        if not rover_in:
            return True
        if self.rover_done >= d["k"] and (
                relay.processed("rover", self.rover_seq, self.rover_pose_t) or
                now - self.waiting_since > SEQ_WAIT_S):
            return True
        if now - self.waiting_since > self.rover_timeout_s:
            self.rover_lost = True
            self.bridge.statustext(f"rover silent for {self.rover_timeout_s:g} s: declared "
                                   "lost, the lockstep goes on without it", "warning")
            return True
        return False

    def _do(self, d: dict) -> None:
        with self.bridge.vehicle_lock:
            # what the vehicle answered before this tick (a DENIED command of the tick
            # before: it is sent before the tick is) first, so that it is in on this tick
            # every run, not whenever the main loop reads it; and the vehicle's view from
            # the tick, with no telemetry the main loop reads late in between
            self.bridge.read_vehicle()
            self._do_locked(d)

    def _do_locked(self, d: dict) -> None:
        self.t_s = d["t_us"] / 1e6
        v = self.bridge.vehicle
        v.armed = bool(d.get("armed", 0))
        v.main_mode, v.sub_mode = int(d.get("main", 0)), int(d.get("sub", 0))
        v.landed_state = int(d.get("landed", 0))
        v.in_air = v.landed_state in (M.MAV_LANDED_STATE_IN_AIR, M.MAV_LANDED_STATE_TAKEOFF,
                                      M.MAV_LANDED_STATE_LANDING)
        v.heard_s = self.t_s
        c0 = time.perf_counter()
        self.bridge.supervise()
        self.done_k = d["k"]
        self._marker(d["k"])
        self.ticks += 1
        self.tick_s += time.perf_counter() - c0

    def _marker(self, k: int) -> None:
        t_ms = int((self.t_s or 0.0) * 1000) & 0xFFFFFFFF
        self.bridge.relay.send_mavlink(
            M.MAVLink_named_value_int_message(t_ms, MARKER_NAME.encode(), k))

    def close(self) -> None:
        for s in self.subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self.peers.close()
