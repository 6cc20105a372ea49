"""The drone process's part of the lockstep (sitl_vehicle/sync.py): the loop that waits
for the bridge (and the rover's truth it vouched for) and for a ground station that
takes part, each tick. A mixin of processes/drone.py's DroneVehicle: wiring only, the
flight core is not touched here."""
from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as M

from sitl_vehicle.sync import RESEND_S, SEQ_WAIT_S, TICK_NAME, encode


class LockstepSide:
    """The drone's barriers: tick k is stepped once the bridge's LOCKSTEP marker k (and
    with it the rover's tick) and, in a seeded session, the ground station's are in."""

    def _loop_lockstep(self) -> None:
        """Lockstep (sync.py): every tick waits for the bridge while it takes part; the
        wall clock only paces the ticks at --speed (none at 'max') and never makes
        vehicle time run ahead, so a paused or starved process changes nothing."""
        self._wait_for_peers()
        nxt = time.monotonic()
        self.t0_ns = time.monotonic_ns()
        while not self.stop:
            # alone (no bridge in the lockstep), 'max' has no meaning: real time then
            in_step = not self.bridge_lost and self.peers.has("bridge")
            period = self.dt / self.speed if math.isfinite(self.speed) else \
                (0.0 if in_step else self.dt)
            if period > 0.0:
                now = time.monotonic()
                if now < nxt:
                    self._wait(int(nxt * 1e9))
                elif now - nxt > period:
                    self.overruns += 1          # late: the schedule moves, no catch-up
                    nxt = now
                nxt += period
            self.tick()
            if self.run_for_s is not None and self.t >= self.run_for_s:
                break

    def _wait_for_peers(self) -> None:
        """Before tick 0, wait up to --lockstep-wait for the bridge (gcs up starts the
        three in turn), so that a seeded run starts the same way every time."""
        t_end = time.monotonic() + self.lockstep_wait_s
        while not self.stop and not self.peers.has("bridge") and time.monotonic() < t_end:
            self._poll(0.05)
        if not self.wait_gcs:
            return
        # a seeded session (gcs up --seed): vehicle time starts with the scripted
        # mission's ground station, so the same seed and mission give the same flight
        self.say("vehicle time held at 0 until a lockstep ground station joins "
                 "(gcs mission run)", "notice")
        beat = 0.0
        while not self.stop and not self.peers.has("gcs"):
            if time.monotonic() - beat > 1.0:
                self.send_all(self.telemetry.msg_heartbeat())
                beat = time.monotonic()
            self._poll(0.05)

    def _publish_tick(self, k: int, t: float) -> None:
        c = self.core.commander
        main, sub = c.mode.value
        self.tick_payload = encode({"k": k, "t_us": int(round(t * 1e6)),
                                    "seq": self.last_pose_seq,
                                    "pose_t_us": self.last_pose_t_us, "armed": int(c.armed),
                                    "main": main, "sub": sub, "landed": int(c.landed)})
        self.pub_tick.put(self.tick_payload)

    def _barrier(self, k: int) -> None:
        """Wait until the bridge has relayed this tick's motion capture and run its
        supervisor (its LOCKSTEP marker), handling MAVLink meanwhile; not for a bridge
        that left (its liveliness token went) or stays silent past the bound."""
        self.stepped_with_bridge = False
        if self.bridge_lost or not self.peers.has("bridge"):
            return
        t_wait = time.monotonic()
        try:
            self._barrier_wait(k, t_wait + self.lockstep_timeout_s)
        finally:
            self.barrier_wait_s += time.monotonic() - t_wait
        # the bridge's marker k: the rover (while it takes part) has done tick k too
        self.stepped_with_bridge = self.marker >= k

    def _barrier_wait(self, k: int, t_end: float) -> None:
        resend = time.monotonic() + RESEND_S
        while self.marker < k and not self.stop:
            if time.monotonic() > resend:         # lost on the way (the others ignore a
                self.pub_tick.put(self.tick_payload)      # tick they have done)
                resend = time.monotonic() + RESEND_S
            if not self.peers.has("bridge"):
                self.say("bridge left the lockstep: vehicle time goes on without it",
                         "warning")
                return
            rem = t_end - time.monotonic()
            if rem <= 0.0:
                self.bridge_lost = True
                self.say(f"bridge silent for {self.lockstep_timeout_s:g} s: declared lost, "
                         "vehicle time goes on without it", "warning")
                return
            self._poll(min(rem, 0.02))

    def _gcs_barrier(self, k: int) -> None:
        """A ground station that takes part (a scripted mission, `gcs mission run`:
        its liveliness token 'gcs') is told each tick (NAMED_VALUE_INT TICK over the
        ground-station link, after the telemetry of the tick before) and waited for
        (its LOCKSTEP marker, after whatever it sends in answer): its commands then
        land on the same tick every run, however loaded the machine."""
        if not self.peers.has("gcs"):
            return
        msg = M.MAVLink_named_value_int_message(int(self.t * 1000) & 0xFFFFFFFF,
                                                TICK_NAME.encode(), k)
        for ln in self.links:
            if ln.name == "gcs":
                ln.send(msg)
                ln.flush()
        t_wait, t_end = time.monotonic(), time.monotonic() + self.lockstep_timeout_s
        while self.gcs_marker < k and not self.stop and self.peers.has("gcs") and \
                time.monotonic() < t_end:
            self._poll(0.02)
        self.gcs_wait_s += time.monotonic() - t_wait

    def on_marker(self, k: int, source: str = "bridge") -> None:
        """A LOCKSTEP marker (mavlink/server.py): the bridge, or a ground station that
        takes part, has done tick k."""
        if source == "gcs":
            self.gcs_marker = max(self.gcs_marker, k)
            return
        self.marker = max(self.marker, k)
        if self.bridge_lost:
            self.bridge_lost = False
            self.say("bridge back in the lockstep", "notice")

    def _await_rover_truth(self) -> None:
        """Lockstep: the platform this tick's world steps on is the rover's truth of the
        tick before, whose 'done' the bridge's marker waited for. That truth comes to us
        on zenoh straight from the rover, a path of its own: on a loaded machine it came
        after the marker now and then, and the world then stepped on the truth of two
        ticks ago (extrapolated one tick further: 0.02 mm off at 0.3 m/s on the figure
        eight, the seeded missions' touchdown moved by that, CI). So it is waited for
        (its 'done' names its time), up to SEQ_WAIT_S; a rover that falls behind (paused,
        declared lost by the bridge) is not waited for again until it has caught up."""
        k = self.core.tick
        if not self.stepped_with_bridge or not self.peers.has("rover"):
            return
        if self._rover_truth_in(k - 1):
            self.rover_behind = False
            return
        if self.rover_behind:
            return
        self.rover_truth_waits += 1
        t_end = time.monotonic() + SEQ_WAIT_S
        while not self.stop:
            self.inbox.arrived.clear()
            self._drain_zenoh()
            if self._rover_truth_in(k - 1):
                return
            rem = t_end - time.monotonic()
            if rem <= 0.0:
                self.rover_behind = True
                self.rover_truth_late += 1
                return
            self.inbox.arrived.wait(min(rem, 0.02))

    def _rover_truth_in(self, k: int) -> bool:
        """The rover has said it did tick k, and the truth it published then is in."""
        done_k, truth_us = self.rover_done
        return done_k >= k and self.rover_truth_us >= truth_us
