"""``sitl-vehicle rover``: the ground rover with the landing platform, a MAVLink
vehicle of its own (MAV_TYPE_GROUND_ROVER, system id 2 by default).

The wiring of the process: its sockets, zenoh, logs and clock, and the rover's motion
in its modes (MANUAL stops 0.5 s after the last MANUAL_CONTROL, AUTO runs the scripted
path from where the rover is, HOLD stops). Its MAVLink protocol (modes, commands,
telemetry) is mavlink/rover_server.py. It publishes its motion-capture pose and its
truth on zenoh and reports its position over MAVLink.
"""
from __future__ import annotations

import math
import select
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from sitl_vehicle.codecs import TruthState, encode_truth
from sitl_vehicle.config import RoverSitlConfig
from sitl_vehicle.mavlink.links import Tlog, UdpLink, sign_links
from sitl_vehicle.mavlink.rover_server import RoverServer
from sitl_vehicle.mavlink.statustext import Announcer
from sitl_vehicle.priority import raise_for_wall_clock
from sitl_vehicle.sync import Participants, decode, done_key, encode, publisher, tick_key
from sitl_vehicle.world.rover import make_path

CLOCK_SLACK_S = 0.05       # --realtime: the rover's time this far behind the wall jumps
MAV_PENDING_MAX = 20000    # MAVLink messages read while vehicle time waits, at most
MANUAL_TIMEOUT_S = 0.5     # MANUAL: the rover stops this long after the last MANUAL_CONTROL


class RoverVehicle:
    def __init__(self, cfg: RoverSitlConfig, speed: float = 1.0, log_dir: str | None = None,
                 seed: int = 0, run_for_s: float | None = None, lockstep: bool = True,
                 lockstep_wait_s: float = 0.0):
        self.cfg = cfg
        self.lockstep = lockstep         # driven by the drone's ticks (sync.py) while it runs
        self.lock = threading.Lock()     # ticks come on zenoh's thread, MAVLink on ours
        self.offset: float | None = None  # our time minus the drone's, while driven
        self.last_tick_wall = -math.inf
        self.wait_until = time.monotonic() + (lockstep_wait_s if lockstep else 0.0)
        self.last_pose_seq = -1
        self.last_truth_us = -1          # the time of the last truth published (done names it)
        self.last_pose_t_us = -1
        self.peers = None
        self.tick_s, self.ticks_driven = 0.0, 0
        self.last_done = -1
        # lockstep: what came on MAVLink while vehicle time waited, read off the sockets
        # and handled at the start of the next tick (sockets left unread filled up)
        self.mav_pending: deque = deque(maxlen=MAV_PENDING_MAX)
        self._beat = 0.0
        self.speed = speed
        self.run_for_s = run_for_s
        self.rng = np.random.default_rng(seed + 1000)
        self.dt = 0.01
        self.log_dir = Path(log_dir or Path(cfg.log_dir) / time.strftime("%Y%m%d-%H%M%S"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.p = np.array([*cfg.initial_position_ned_m, cfg.platform_z_m], float)
        self.v = np.zeros(3)
        self.yaw = 0.0
        self.mode = cfg.start_mode
        self.path = make_path(cfg.path, self.rng)
        self.auto_t0 = 0.0
        self.auto_origin = self.p.copy()
        self.manual = (0.0, 0.0, -math.inf)
        self.t = 0.0
        self.k = 0
        self.stop = False
        self.announcer = Announcer("", self.send_all, lambda: self.t)
        self.server = RoverServer(self, cfg)
        self.seq = 0
        self.next_send = {k: 0.0 for k in cfg.rates}
        self.armed = False
        from sitl_vehicle.world.mocap import MocapEmulator
        self.emulator = MocapEmulator(cfg.mocap, np.random.default_rng(seed + 700))
        self.mocap_every = max(1, int(round(100.0 / cfg.mocap_rate_hz)))
        if self.mode == "AUTO":
            self._start_auto()

    def _start_auto(self) -> None:
        self.auto_t0 = self.t
        self.auto_origin = self.p - self.path.pva(0.0)[0:3]
        self.auto_origin[2] = 0.0

    def open(self) -> None:
        c = self.cfg
        self.tlog = Tlog(self.log_dir / f"rover{c.system_id}.tlog", max_mb=c.tlog_max_mb,
                         keep=c.tlog_keep)
        self.links = [UdpLink("gcs", c.ports["gcs_local_port"], c.ports["gcs_port"],
                              c.system_id, tlog=self.tlog),
                      UdpLink("api", c.ports["api_local_port"], c.ports["api_port"],
                              c.system_id, tlog=self.tlog, tlog_sent=False)]
        sign_links(self.links, c.signing_key)
        from sitl_vehicle.zenoh_io import open_session
        self.zs = open_session(c.zenoh.listen, c.zenoh.connect, config=c.zenoh.config or None)
        from sitl_vehicle.ros2 import pose_out
        key, self.encode_mocap = pose_out(c.mocap_out, c.namespace, c.body)  # own or ROS 2
        self.pub_mocap = publisher(self.zs, key)
        # the drone's world steps on this truth in lockstep (sync.py): never dropped
        self.pub_truth = publisher(self.zs, f"{c.namespace}/truth/{c.body}/state")
        self.truth_f = open(self.log_dir / f"rover{c.system_id}_truth.csv", "w")
        self.truth_f.write("t_s,x,y,z,vx,vy,vz,mode\n")
        if self.lockstep:
            self.pub_done = publisher(self.zs, done_key(c.namespace, "rover"))
            self.sub_tick = self.zs.declare_subscriber(tick_key(c.namespace), self._on_tick)
            self.peers = Participants(self.zs, c.namespace, "rover")   # after the subscriber

    def close(self) -> None:
        for ln in getattr(self, "links", []):
            ln.close()
        if hasattr(self, "tlog"):
            self.tlog.close()
        if hasattr(self, "truth_f"):
            self.truth_f.close()
        if self.peers is not None:
            self.peers.close()
        if hasattr(self, "zs"):
            try:
                self.zs.close()
            except Exception:
                pass

    def run(self) -> int:
        signal.signal(signal.SIGTERM, lambda *a: setattr(self, "stop", True))
        signal.signal(signal.SIGINT, lambda *a: setattr(self, "stop", True))
        self.open()
        try:
            self.path.pva(0.0)           # load (or compile) the path code before the clock starts
            c = self.cfg
            print(f"READY sitl-vehicle rover sysid={c.system_id} body={c.namespace}/{c.body} "
                  f"gcs=udp:127.0.0.1:{c.ports['gcs_port']} mode={self.mode} "
                  f"zenoh={','.join(c.zenoh.listen) or '-'} log={self.log_dir}", flush=True)
            self._loop()
        finally:
            self.close()
            if self.ticks_driven:
                print(f"PROFILE rover {{\"tick\": {self.tick_s / self.ticks_driven * 1e6:.1f}}} "
                      f"us per tick ({self.ticks_driven} lockstep ticks)", flush=True)
        return 0

    def _loop(self) -> None:
        """Driven by the drone's ticks while they come (lockstep: the tick is run on
        zenoh's thread as it arrives), on our own wall clock at --speed otherwise."""
        period = self.dt / self.speed if math.isfinite(self.speed) else self.dt
        nxt = time.monotonic()
        while not self.stop:
            if self._driven():
                # MAVLink is handled at the start of each tick (a command then lands on
                # the same tick every run); here it is only read off the sockets while
                # vehicle time waits, and a heartbeat sent. Left unread through a seeded
                # session's hold at 0, the clients' requests filled the socket's buffer
                # and the mission's first command after them was dropped: its retry
                # 0.5 s later moved the whole flight by 0.5 s (measured: once in 8 runs
                # with MAVSDK and a pymavlink client on the link, on a loaded machine)
                r, _, _ = select.select(self.links, [], [], 0.005)
                with self.lock:
                    for ln in r:
                        self.mav_pending.extend((ln, msg, addr) for msg, addr in ln.recv())
                    nxt = time.monotonic()
                    if nxt - self.last_tick_wall > 1.0 and nxt - self._beat > 1.0:
                        self.send_all(self.server.msg_heartbeat())
                        self._beat = nxt
                continue
            r, _, _ = select.select(self.links, [], [], 0.005)
            with self.lock:
                for ln in r:
                    for msg, addr in ln.recv():
                        self.server.handle(msg, ln, addr)
                now = time.monotonic()
                if now >= nxt:
                    nxt = nxt + period if now - nxt < period else now + period
                    self.offset = None
                    self.tick(self._next_t(now))
            if self.run_for_s is not None and self.t >= self.run_for_s:
                break

    def _next_t(self, now: float) -> float:
        """The time of the next tick on our own clock. In --realtime the rover's world
        keeps the wall clock, as a real rover and its motion capture do through a stall
        of its computer: behind it by more than CLOCK_SLACK_S (a SIGSTOP, a loaded
        machine) it jumps to it. Its capture times otherwise fell behind for good and
        read, at the vehicle, as a latency past the fusion horizon."""
        if not self.k:
            self._wall0 = now
            return 0.0
        t = self.t + self.dt
        if self.lockstep or not math.isfinite(self.speed):
            return t
        t_wall = (now - self._wall0) * self.speed
        return t_wall if t_wall - t > CLOCK_SLACK_S else t

    def _driven(self) -> bool:
        if not self.lockstep:
            return False
        if self.k == 0 and time.monotonic() < self.wait_until:
            return True                 # --lockstep-wait: the drone's first tick, not ours
        return time.monotonic() - self.last_tick_wall < 1.0 or \
            (self.peers is not None and self.peers.has("drone"))

    def _on_tick(self, sample) -> None:
        """A tick of the drone: our world to its time (our own clock continued), then
        our motion capture, then 'done' (sync.py)."""
        d = decode(sample.payload)
        if d is None or not isinstance(d.get("t_us"), int) or not isinstance(d.get("k"), int):
            return
        with self.lock:
            if d["k"] <= self.last_done:          # sent again: our answer was lost
                self.pub_done.put(self._done_payload())
                return
            self.last_done = d["k"]
            c0 = time.perf_counter()
            self.last_tick_wall = time.monotonic()
            t_drone = d["t_us"] / 1e6
            if self.offset is None:
                self.offset = (self.t + self.dt if self.k else 0.0) - t_drone
            self.tick(t_drone + self.offset)
            self.pub_done.put(self._done_payload())
            self.tick_s += time.perf_counter() - c0
            self.ticks_driven += 1

    def _done_payload(self) -> bytes:
        """'done' for the last tick: its pose's seq (the bridge relays it first) and its
        truth's time (the drone's world steps on that truth, sync.py)."""
        return encode({"k": self.last_done, "seq": self.last_pose_seq,
                       "pose_t_us": self.last_pose_t_us, "truth_us": self.last_truth_us})

    def tick(self, t: float) -> None:
        while self.mav_pending:
            ln, msg, addr = self.mav_pending.popleft()
            self.server.handle(msg, ln, addr)
        for ln in self.links:
            for msg, addr in ln.recv():
                self.server.handle(msg, ln, addr)
        self.t = t
        if self.mode == "AUTO":
            pva = self.path.pva(t - self.auto_t0)
            self.p = self.auto_origin + pva[0:3]
            self.p[2] = self.cfg.platform_z_m
            self.v = pva[3:6].copy()
        else:
            if self.mode == "MANUAL" and t - self.manual[2] < MANUAL_TIMEOUT_S:
                target = np.array([self.manual[0], self.manual[1], 0.0])
            else:
                target = np.zeros(3)
            # first-order speed response (0.3 s), position and velocity continuous
            self.v += (target - self.v) * min(1.0, self.dt / 0.3)
            self.p += self.v * self.dt
        if np.hypot(self.v[0], self.v[1]) > 0.05:
            self.yaw = math.atan2(self.v[1], self.v[0])
        t_us = int(t * 1e6)
        if self.k % self.mocap_every == 0:
            self.emulator.capture(t, self.p, np.array([0.0, 0.0, self.yaw]))
        try:
            for pose in self.emulator.due(t):
                self.pub_mocap.put(self.encode_mocap(pose))
                self.last_pose_seq, self.last_pose_t_us = pose.seq, pose.t_us
            self.pub_truth.put(encode_truth(TruthState(t_us, tuple(self.p), tuple(self.v))))
            self.last_truth_us = t_us
        except Exception:
            pass
        self._telemetry(t)
        self.truth_f.write(f"{t:.3f}," + ",".join(f"{x:.5f}" for x in (*self.p, *self.v)) +
                           f",{self.mode}\n")
        self.k += 1

    # ------------------------------------------------------------------ for the server
    def drive(self, vn: float, ve: float) -> None:
        """MANUAL: drive at (vn, ve) m/s until MANUAL_TIMEOUT_S from now."""
        self.manual = (vn, ve, self.t)

    def set_mode(self, name: str) -> None:
        self.mode = name
        if name == "AUTO":
            self._start_auto()

    def set_path(self, path) -> None:
        """Drive ``path`` (world/rover.py) in AUTO from where the rover is."""
        self.path = path
        self.mode = "AUTO"
        self._start_auto()

    def say(self, text: str, severity: str = "info") -> None:
        """STATUSTEXT (chunked, mavlink/statustext.py) and the console."""
        self.announcer.say(text, severity)

    def send_all(self, msg) -> None:
        for ln in getattr(self, "links", []):
            ln.send(msg)

    def _telemetry(self, t: float) -> None:
        for name, rate in self.cfg.rates.items():
            if rate <= 0 or t + 1e-9 < self.next_send[name]:
                continue
            self.next_send[name] = t + 1.0 / rate
            self.send_all(self.server.message(name))


def rover_with_scenario(cfg: RoverSitlConfig, sc) -> RoverSitlConfig:
    """The rover in a scenario's world: its path (driven from the start, from where the
    path begins), platform and motion capture."""
    import dataclasses

    from sitl_vehicle.world.setup import with_mocap_format
    start = make_path(sc.rover, np.random.default_rng(0)).pva(0.0)[0:2]
    return dataclasses.replace(cfg, path=sc.rover, platform_z_m=sc.rover.platform_z_m,
                               initial_position_ned_m=tuple(map(float, start)),
                               start_mode="AUTO", mocap=sc.rover_mocap,
                               mocap_rate_hz=sc.rover_mocap_rate_hz,
                               mocap_out=with_mocap_format(cfg.mocap_out, sc))


def main_rover(args) -> int:
    from sitl_vehicle.config import ConfigError, load_rover_sitl, load_scenario
    try:
        cfg = load_rover_sitl(args.config, args.set)
        if getattr(args, "scenario", None):
            cfg = rover_with_scenario(cfg, load_scenario(args.scenario))
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if getattr(args, "realtime", False):
        print(raise_for_wall_clock(), flush=True)
    try:
        return RoverVehicle(cfg, speed=args.speed, log_dir=args.log_dir, seed=args.seed,
                            run_for_s=args.duration,
                            lockstep=not getattr(args, "realtime", False),
                            lockstep_wait_s=getattr(args, "lockstep_wait", 0.0)).run()
    except OSError as e:
        print(f"error: {e} (is another rover using the same ports?)", file=sys.stderr)
        return 1
