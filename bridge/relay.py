"""The motion-capture relay of ``sitl-bridge``: zenoh poses in, MAVLink out.

The drone's pose goes to the vehicle as ODOMETRY (frame LOCAL_NED, child frame
BODY_FRD, estimator MOCAP), the rover's as LANDING_TARGET (position_valid = 1, frame
LOCAL_NED, the platform top centre, target_num = the rover's system id). Samples are
forwarded as they arrive, with their capture timestamps; stale, out-of-order and
undecodable samples are dropped and counted. A sample is stale when it arrives more
than ``max_age_s`` (the vehicle's fusion horizon, 0.15 s) after it was captured, by
the publisher's clock mapped onto ours through the least delayed sample: after a stall
of the bridge the samples queued meanwhile arrive in a burst, and forwarded they were
taken for the present (the drone flew away after a stall of the bridge; README,
"Reliability"). A publisher whose clock went back (restarted) is
learned anew once its samples have kept the new offset for RELEARN_S.
"""
from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as M

from sitl_vehicle import ros2
from sitl_vehicle.codecs import DecodeError, MocapPose, decode_pose
from sitl_vehicle.mavlink.links import signing_now

COMPANION_COMPONENT = 191       # MAV_COMP_ID_ONBOARD_COMPUTER
# A publisher's new clock (the offset held within STEADY_S) is learned after RELEARN_S
# of receive time: a backlog's offsets fall 10 ms a sample and never hold. 0.5 s, as the
# vehicle's tracks (core/tracks.py), dropped the drone's live poses for 0.5 s after its
# own loop paused vehicle time (a SIGSTOP of 1 s), past FS_MOCAP_TO: a failsafe hold
# for nothing
RELEARN_S, STEADY_S = 0.1, 0.05
# A pose behind the last one forwarded by less than these (sequence numbers, capture
# time) is out of order; further behind, the last one was from a sender that jumped
# ahead (or this sender restarted), and the pose is judged on its own.
SEQ_WINDOW, T_WINDOW_US = 1000, 1_000_000
NOTICE_S = 5.0                  # a kind of refusal is said again at most this often


def source_key(src, namespace: str, body_name: str) -> str:
    """The zenoh key a body's poses come on: the own payload's <ns>/mocap/<body>/pose,
    or a ROS 2 source's (sitl_vehicle/ros2.py: its layout, topic, type)."""
    if src is None or src.format == "own":
        return f"{namespace}/mocap/{body_name}/pose"
    return ros2.zenoh_key(src)


@dataclass
class BodyStats:
    received: int = 0
    forwarded: int = 0
    decode_errors: int = 0
    out_of_order: int = 0
    stale: int = 0
    wrong_frame: int = 0          # ROS 2 poses in another header.frame_id (refused)
    no_body: int = 0              # ROS 2 arrays without this body's name
    last_error: str = ""          # why the last pose was refused, as said on the console
    last_seq: int = -1
    last_t_us: int = -1
    last_rx_mono: float = 0.0
    rx_times: list = field(default_factory=list)


def out_of_order(st: BodyStats, seq: int, t_us: int) -> bool:
    """A reordered or repeated pose: its sequence number or capture time at or a little
    behind the last forwarded one. Only a little (SEQ_WINDOW, T_WINDOW_US): a peer
    allowed to publish motion capture that sent poses numbered 10,000,000 on made every
    later real pose "out of order" for good (the real stream locked out, the drone
    dragged 32 m off by the drifting poses, tests/processes/test_secured_stack.py); a wrapped uint32
    counter is far behind too."""
    if st.last_seq < 0:
        return False
    return 0 <= st.last_seq - seq < SEQ_WINDOW or 0 <= st.last_t_us - t_us < T_WINDOW_US


class MocapRelay:
    def __init__(self, session, namespace: str, vehicle_port: int, system_id: int = 1,
                 rover_id: int = 2, drone_body: str = "drone", rover_body: str = "rover",
                 max_age_s: float = 0.15, host: str = "127.0.0.1", signing_key: bytes | None = None,
                 sources: dict | None = None):
        self.addr = (host, vehicle_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.mav = M.MAVLink(None, srcSystem=system_id, srcComponent=COMPANION_COMPONENT)
        if signing_key is not None:
            from sitl_vehicle.mavlink.links import setup_signing
            setup_signing(self.mav, signing_key, link_id=200, sign_outgoing=True)
        self.lock = threading.Lock()
        self.system_id, self.rover_id = system_id, rover_id
        self.max_age_s = max_age_s
        self.stats = {"drone": BodyStats(), "rover": BodyStats()}
        self.latest: dict[str, MocapPose] = {}
        self._offset: dict[str, float] = {}          # least (arrival - capture) seen
        self._old: dict[str, tuple[float, float]] = {}   # a run of stale samples
        # every pose decoded, forwarded or dropped (the lockstep waits on these)
        self.processed_seq = {"drone": -1, "rover": -1}
        self.processed_t_us = {"drone": -1, "rover": -1}     # (ROS 2 poses have no seq)
        self.notices: list[str] = []       # refusals to say (bridge/main.py), rate-limited
        self._said: dict[tuple[str, str], float] = {}
        self.sources = sources or {}
        self._ros2_seq = {"drone": 0, "rover": 0}
        self.clock = time.monotonic        # vehicle time in lockstep (bridge/follower.py)
        self.on_processed = None           # called after each pose (the lockstep's advance)
        # last: a sample may arrive on zenoh's thread as soon as a subscriber is declared,
        # and everything _on uses must be there by then
        self.keys = {b: source_key(self.sources.get(b), namespace, name)
                     for b, name in (("drone", drone_body), ("rover", rover_body))}
        self.subs = [session.declare_subscriber(self.keys[b], lambda s, b=b: self._on(b, s))
                     for b in ("drone", "rover")]

    def _on(self, body: str, sample) -> None:
        st = self.stats[body]
        st.received += 1
        src = self.sources.get(body)
        ros = src is not None and src.format == "ros2"
        try:
            data = bytes(sample.payload.to_bytes())
            if ros:
                pose = ros2.decode(data, src, self._ros2_seq[body] + 1)
                self._ros2_seq[body] += 1
            else:
                pose = decode_pose(data)
        except ros2.Ros2Error as e:
            if e.kind == "wrong_frame":
                st.wrong_frame += 1
            elif e.kind == "no_body":
                st.no_body += 1
            else:
                st.decode_errors += 1
            self._refused(body, st, e.kind, str(e))
            return
        except (DecodeError, Exception) as e:
            st.decode_errors += 1
            self._refused(body, st, "malformed", str(e))
            return
        try:
            self._relay(body, st, pose)
        finally:
            if not ros:             # a ROS 2 pose's seq is ours: the lockstep waits on t
                self.processed_seq[body] = max(self.processed_seq[body], pose.seq)
            self.processed_t_us[body] = max(self.processed_t_us[body], pose.t_us)
            if self.on_processed is not None:
                self.on_processed()

    def _refused(self, body: str, st: BodyStats, kind: str, why: str) -> None:
        """A refused pose: counted (above), and said on the console and to the ground
        station, the first of a kind at once and then at most every NOTICE_S."""
        st.last_error = why
        now = time.monotonic()
        if now - self._said.get((body, kind), -math.inf) >= NOTICE_S:
            self._said[(body, kind)] = now
            n = getattr(st, "decode_errors" if kind == "malformed" else kind)
            if len(self.notices) < 20:
                self.notices.append(f"{body} motion capture refused ({kind}, {n} so far) "
                                    f"on {self.keys[body]}: {why}")

    def processed(self, body: str, seq: int, t_us: float) -> bool:
        """Has the pose of this sequence number (own payload) or capture time (ROS 2)
        been relayed, or one after it?"""
        return self.processed_seq[body] >= seq or self.processed_t_us[body] >= t_us

    def _relay(self, body: str, st: BodyStats, pose: MocapPose) -> None:
        if out_of_order(st, pose.seq, pose.t_us):
            st.out_of_order += 1
            return
        now = self.clock()
        if not self._fresh(body, pose.t_us, now):
            st.stale += 1
            return
        st.last_seq, st.last_t_us, st.last_rx_mono = pose.seq, pose.t_us, now
        st.rx_times.append(now)
        if len(st.rx_times) > 400:
            del st.rx_times[:200]
        self.latest[body] = pose
        self._send(body, pose)
        st.forwarded += 1

    def _fresh(self, body: str, t_us: int, now: float) -> bool:
        """The sample's age, its arrival minus capture against the least seen, within
        max_age_s (or the start of a publisher's new clock, held for RELEARN_S)."""
        d = now - t_us / 1e6
        off = self._offset.get(body)
        if off is None or d <= off + self.max_age_s:
            if off is None or d < off:
                self._offset[body] = d
            self._old.pop(body, None)
            return True
        run = self._old.get(body)
        if run is None or abs(d - run[0]) >= STEADY_S:
            self._old[body] = (d, now)
        elif now - run[1] >= RELEARN_S:
            self._offset[body] = d
            del self._old[body]
            return True
        return False

    def stale_total(self) -> int:
        return sum(s.stale for s in self.stats.values())

    def _send(self, body: str, pose: MocapPose) -> None:
        x, y, z = pose.p_ned_m
        nan = float("nan")
        if body == "drone":
            msg = M.MAVLink_odometry_message(
                pose.t_us, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, x, y, z,
                list(pose.q_wxyz), nan, nan, nan, nan, nan, nan, [nan] * 21, [nan] * 21, 0,
                M.MAV_ESTIMATOR_TYPE_MOCAP, 100)
        else:
            msg = M.MAVLink_landing_target_message(
                pose.t_us, self.rover_id, M.MAV_FRAME_LOCAL_NED, 0.0, 0.0, 0.0, 0.6, 0.6,
                x, y, z, list(pose.q_wxyz), M.LANDING_TARGET_TYPE_VISION_OTHER, 1)
        with self.lock:
            signing_now(self.mav)
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256      # pack() does not advance it
            try:
                self.sock.sendto(buf, self.addr)
            except OSError:
                pass

    def send_mavlink(self, msg) -> None:
        with self.lock:
            try:
                signing_now(self.mav)
                buf = msg.pack(self.mav)
                self.mav.seq = (self.mav.seq + 1) % 256
                self.sock.sendto(buf, self.addr)
            except OSError:
                pass

    def close(self) -> None:
        for s in self.subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self.sock.close()
