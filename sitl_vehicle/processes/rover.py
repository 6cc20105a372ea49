"""``sitl-vehicle rover``: the ground rover with the landing platform, a MAVLink
vehicle of its own (MAV_TYPE_GROUND_ROVER, system id 2 by default).

Modes (PX4 custom-mode encoding): MANUAL (1, 0) driven by MANUAL_CONTROL (x: north,
y: east, +-1000 = full speed; stops 0.5 s after the last message), AUTO (4, 4) runs
the configured scripted path from where the rover is, HOLD (4, 3) stops. It
publishes its motion-capture pose and its truth on zenoh and reports its position
over MAVLink.
"""
from __future__ import annotations

import math
import select
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as M

from sitl_vehicle.codecs import TruthState, encode_pose, encode_truth
from sitl_vehicle.config import RoverSitlConfig
from sitl_vehicle.mavlink.links import Tlog, UdpLink, sign_links
from sitl_vehicle.mavlink.statustext import Announcer
from sitl_vehicle.sync import Participants, decode, done_key, encode, publisher, tick_key
from sitl_vehicle.world.rover import CODES, EXTERNAL, make_path
from sitl_vehicle.mavlink.geodesy import local_to_global

MODES = {"MANUAL": (1, 0), "AUTO": (4, 4), "HOLD": (4, 3)}
CLOCK_SLACK_S = 0.05       # --realtime: the rover's time this far behind the wall jumps
CMD_SET_PATH = 31010      # ours (MAV_CMD_USER_1 range): param1 path, param2 speed, param3 size
PATH_CODES = {code: name for name, code in CODES.items() if code != EXTERNAL}


MISSION_REQUESTS = ("MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL")

def path_params(name: str, speed: float, size: float, platform_z: float, half: float,
                heading_deg: float = 0.0):
    """A scripted path by name with a mean speed (m/s) and a size (m)."""
    from sitl_vehicle.config import RoverParams
    speed = max(speed, 0.01)
    shape = {"paper": {}, "static": {"position_ned_m": (0.0, 0.0)},
             "line": {"start_ned_m": (0.0, 0.0), "heading_deg": heading_deg,
                      "speed_mps": speed},
             "circle": {"center_ned_m": (0.0, 0.0), "radius_m": size,
                        "period_s": 2 * math.pi * size / speed},
             # a Gerono eight of half-width A is about 6.1 A long
             "figure8": {"center_ned_m": (0.0, 0.0), "size_m": size,
                         "period_s": 6.1 * size / speed},
             "random": {"center_ned_m": (0.0, 0.0), "extent_m": size, "speed_mps": speed}}[name]
    return RoverParams(name, platform_z, half, shape)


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
        self.peers = None
        self.tick_s, self.ticks_driven = 0.0, 0
        self.last_done = -1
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
        self.announcer = Announcer("", self._send, lambda: self.t)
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
        self.pub_mocap = publisher(self.zs, f"{c.namespace}/mocap/{c.body}/pose")
        self.pub_truth = self.zs.declare_publisher(f"{c.namespace}/truth/{c.body}/state")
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
                # MAVLink is read at the start of each tick (a command then lands on the
                # same tick every run); here only a heartbeat while vehicle time waits
                time.sleep(0.005)
                with self.lock:
                    nxt = time.monotonic()
                    if nxt - self.last_tick_wall > 1.0 and nxt - self._beat > 1.0:
                        self._send(self.msg_heartbeat())
                        self._beat = nxt
                continue
            r, _, _ = select.select(self.links, [], [], 0.005)
            with self.lock:
                for ln in r:
                    for msg, addr in ln.recv():
                        self.handle(msg, ln, addr)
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
                self.pub_done.put(encode({"k": self.last_done, "seq": self.last_pose_seq}))
                return
            self.last_done = d["k"]
            c0 = time.perf_counter()
            self.last_tick_wall = time.monotonic()
            t_drone = d["t_us"] / 1e6
            if self.offset is None:
                self.offset = (self.t + self.dt if self.k else 0.0) - t_drone
            self.tick(t_drone + self.offset)
            self.pub_done.put(encode({"k": d.get("k"), "seq": self.last_pose_seq}))
            self.tick_s += time.perf_counter() - c0
            self.ticks_driven += 1

    def tick(self, t: float) -> None:
        for ln in self.links:
            for msg, addr in ln.recv():
                self.handle(msg, ln, addr)
        self.t = t
        if self.mode == "AUTO":
            pva = self.path.pva(t - self.auto_t0)
            self.p = self.auto_origin + pva[0:3]
            self.p[2] = self.cfg.platform_z_m
            self.v = pva[3:6].copy()
        else:
            if self.mode == "MANUAL" and t - self.manual[2] < 0.5:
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
                self.pub_mocap.put(encode_pose(pose))
                self.last_pose_seq = pose.seq
            self.pub_truth.put(encode_truth(TruthState(t_us, tuple(self.p), tuple(self.v))))
        except Exception:
            pass
        self._telemetry(t)
        self.truth_f.write(f"{t:.3f}," + ",".join(f"{x:.5f}" for x in (*self.p, *self.v)) +
                           f",{self.mode}\n")
        self.k += 1

    def handle(self, msg, link, addr) -> None:
        try:
            typ = msg.get_type()
            if typ == "MANUAL_CONTROL":
                if msg.target in (0, self.cfg.system_id):
                    s = self.cfg.max_speed_mps / 1000.0
                    x = max(-1000, min(1000, msg.x))
                    y = max(-1000, min(1000, msg.y))
                    self.manual = (x * s, y * s, self.t)
            elif typ in ("COMMAND_LONG", "COMMAND_INT"):
                if msg.target_system in (0, self.cfg.system_id):
                    self._command(msg, link, addr)
            elif typ in MISSION_REQUESTS and msg.target_system == self.cfg.system_id:
                self._mission(msg, link, addr)
        except Exception as e:
            self.say(f"rejected {msg.get_type()}: {e}"[:150])

    def _mission(self, msg, link, addr) -> None:
        """The rover drives its scenario path and keeps no plan: a download finds an
        empty one, and an upload or a clear is refused at once (MAV_MISSION_UNSUPPORTED)
        rather than left to the client's timeout."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mt = getattr(msg, "mission_type", 0)
        if msg.get_type() == "MISSION_REQUEST_LIST":
            link.send(M.MAVLink_mission_count_message(*src, 0, mt), addr)
            return
        link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_UNSUPPORTED, mt), addr)
        self.say("rover: no mission or fence plans (it drives its path; see gcs rover)",
                 "warning")

    def _command(self, msg, link, addr) -> None:
        res = M.MAV_RESULT_UNSUPPORTED
        if msg.command == M.MAV_CMD_DO_SET_MODE:
            want = (int(msg.param2), int(msg.param3)) if math.isfinite(msg.param2) and \
                math.isfinite(msg.param3) else None
            name = next((n for n, v in MODES.items() if v == want), None)
            if name is None:
                res = M.MAV_RESULT_DENIED
                self.say(f"rover: unknown mode {want}")
            else:
                res = M.MAV_RESULT_ACCEPTED
                if name != self.mode:
                    self.mode = name
                    if name == "AUTO":
                        self._start_auto()
                    self.say(f"rover mode {name}")
                    self._send(self.msg_heartbeat())
        elif msg.command == CMD_SET_PATH:
            code = int(msg.param1) if math.isfinite(msg.param1) else -1
            if code not in PATH_CODES or not (math.isfinite(msg.param2) and msg.param2 > 0):
                res = M.MAV_RESULT_DENIED
                self.say("rover: set path needs param1 in 0-5 and param2 (speed) > 0")
            else:
                size = msg.param3 if math.isfinite(msg.param3) and msg.param3 > 0 else 1.2
                rp = path_params(PATH_CODES[code], msg.param2, size, self.cfg.platform_z_m,
                                 self.cfg.path.platform_half_size_m,
                                 msg.param4 if math.isfinite(msg.param4) else 0.0)
                self.path = make_path(rp, self.rng)
                self.mode = "AUTO"
                self._start_auto()
                res = M.MAV_RESULT_ACCEPTED
                self.say(f"rover path {PATH_CODES[code]} at {msg.param2:.2f} m/s")
                self._send(self.msg_heartbeat())
        elif msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 == 1
            res = M.MAV_RESULT_ACCEPTED
        elif msg.command == M.MAV_CMD_INJECT_FAILURE:
            res = self._inject_failure(msg)
        elif msg.command == M.MAV_CMD_REQUEST_MESSAGE:
            res = M.MAV_RESULT_ACCEPTED if int(msg.param1) in (0, 32, 33) else \
                M.MAV_RESULT_UNSUPPORTED
            if int(msg.param1) == 32:
                link.send(self.msg_local_position_ned(), addr)
        link.send(M.MAVLink_command_ack_message(msg.command, res, 0, 0, msg.get_srcSystem(),
                                                msg.get_srcComponent()), addr)

    def _inject_failure(self, msg) -> int:
        """MAV_CMD_INJECT_FAILURE: the rover's motion capture (failures.py)."""
        from sitl_vehicle.world.failures import UNIT_VIO, inject_mocap
        from sitl_vehicle.mavlink.px4 import command_params
        p = [float(v) for v in command_params(msg)]
        if not self.cfg.failure_injection:
            self.say("rover: failure injection is off (rover.failure_injection)")
            return M.MAV_RESULT_DENIED
        if p[0] != UNIT_VIO:
            self.say(f"rover: inject failure: unit {p[0]:g} not simulated (6 motion capture)")
            return M.MAV_RESULT_UNSUPPORTED
        faults, res, text = inject_mocap(self.emulator.faults, self.cfg.mocap, self.t, p)
        if int(res) == M.MAV_RESULT_ACCEPTED:
            self.emulator.faults = faults
            text = f"failure injected: {text}"
        self.say(f"rover: {text}")
        return int(res)

    def say(self, text: str, severity: str = "info") -> None:
        """STATUSTEXT (chunked, mavlink/statustext.py) and the console."""
        self.announcer.say(text, severity)

    def _send(self, msg) -> None:
        for ln in getattr(self, "links", []):
            ln.send(msg)

    def _telemetry(self, t: float) -> None:
        for name, rate in self.cfg.rates.items():
            if rate <= 0 or t + 1e-9 < self.next_send[name]:
                continue
            self.next_send[name] = t + 1.0 / rate
            self._send(getattr(self, f"msg_{name}")())

    def msg_heartbeat(self):
        main, sub = MODES[self.mode]
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if self.armed
                                                      else 0)
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_PX4, base,
                                           main << 16 | sub << 24, M.MAV_STATE_ACTIVE, 3)

    def msg_local_position_ned(self):
        return M.MAVLink_local_position_ned_message(int(self.t * 1000), *map(float, self.p),
                                                    *map(float, self.v))

    def msg_global_position_int(self):
        lat, lon, alt = local_to_global(self.cfg.origin, self.p)
        return M.MAVLink_global_position_int_message(
            int(self.t * 1000), int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
            int(-self.p[2] * 1000), int(self.v[0] * 100), int(self.v[1] * 100), 0,
            int(math.degrees(self.yaw) % 360 * 100))


def rover_with_scenario(cfg: RoverSitlConfig, sc) -> RoverSitlConfig:
    """The rover in a scenario's world: its path (driven from the start, from where the
    path begins), platform and motion capture."""
    import dataclasses
    start = make_path(sc.rover, np.random.default_rng(0)).pva(0.0)[0:2]
    return dataclasses.replace(cfg, path=sc.rover, platform_z_m=sc.rover.platform_z_m,
                               initial_position_ned_m=tuple(map(float, start)),
                               start_mode="AUTO", mocap=sc.rover_mocap,
                               mocap_rate_hz=sc.rover_mocap_rate_hz)


def main_rover(args) -> int:
    from sitl_vehicle.config import ConfigError, load_rover_sitl, load_scenario
    try:
        cfg = load_rover_sitl(args.config, args.set)
        if getattr(args, "scenario", None):
            cfg = rover_with_scenario(cfg, load_scenario(args.scenario))
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        return RoverVehicle(cfg, speed=args.speed, log_dir=args.log_dir, seed=args.seed,
                            run_for_s=args.duration,
                            lockstep=not getattr(args, "realtime", False),
                            lockstep_wait_s=getattr(args, "lockstep_wait", 0.0)).run()
    except OSError as e:
        print(f"error: {e} (is another rover using the same ports?)", file=sys.stderr)
        return 1
