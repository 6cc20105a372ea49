"""The real-time simulated Pixhawk: ``sitl-vehicle`` (the drone).

One process, two sides, like PX4's simulation-in-hardware:

* the world (world/world.py): the plant at 1 kHz, the rover's platform taken from the
  rover's truth on zenoh, and a motion-capture emulator publishing what a Vicon
  would see of the drone on ``<ns>/mocap/drone/pose``;
* the autopilot: the flight core (core/flight_core.py, the same class the lockstep
  runner flies) fed only by motion capture (ODOMETRY, ATT_POS_MOCAP,
  VISION_POSITION_ESTIMATE), the rover platform (LANDING_TARGET) and a noisy attitude
  estimate, behind a MAVLink server (mavlink/server.py) that speaks like PX4 SITL.

This module is the wiring: sockets, zenoh, logs and the clock. Time is vehicle time:
tick k is at k / control_hz seconds; the wall clock runs ``--speed`` times slower or
faster, sleeping to absolute deadlines.
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import sys
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as M

from sitl_vehicle.codecs import DecodeError, TruthState, decode_truth, encode_truth
from sitl_vehicle.config import DroneSitlConfig
from sitl_vehicle.core.autopilot import Autopilot
from sitl_vehicle.core.flight_core import FlightCore
from sitl_vehicle.recording import Recorder
from sitl_vehicle.core.guidance import offset_filter_step, paper_reference_step
from sitl_vehicle.core.modes import MavResult
from sitl_vehicle.histogram import LogHistogram
from sitl_vehicle.mavlink.links import Tlog, UdpLink, sign_links
from sitl_vehicle.mavlink.server import DroneServer
from sitl_vehicle.mavlink.statustext import Announcer
from sitl_vehicle.mavlink.telemetry import DroneTelemetry
from sitl_vehicle.processes.drone_lockstep import LockstepSide
from sitl_vehicle.params import ParamStore
from sitl_vehicle.priority import raise_for_wall_clock
from sitl_vehicle.sync import (DEFAULT_TIMEOUT_S, SEQ_WAIT_S, Participants, decode_bytes,
                               done_key, publisher, tick_key)
from sitl_vehicle.world.plant import (CS_EVENT, CS_EVENT_REL, CS_EVENT_T, CS_EVENT_VZ,
                                      CS_MODE, PP_PLAT_Z, TouchdownEvent)
from sitl_vehicle.world.rover import EXTERNAL
from sitl_vehicle.world.setup import core_setup, world_from_sitl
from sitl_vehicle.world.world import DroneWorld

# the companion link (the bridge) carries what the bridge reads of the vehicle, as PX4's
# onboard link streams its own set: its state, texts and answers, not the telemetry
BRIDGE_READS = frozenset({M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                          M.MAVLINK_MSG_ID_STATUSTEXT, M.MAVLINK_MSG_ID_COMMAND_ACK})
STALL_PAUSE_NS = 500_000_000     # a loop stall this long pauses vehicle time
GCS_WALL_S = 1.5                 # at --speed max: a GCS heard this recently (wall) is there


class DroneVehicle(LockstepSide):
    def __init__(self, cfg: DroneSitlConfig, speed: float = 1.0, log_dir: str | None = None,
                 seed: int = 0, params_file: str | None = None, run_for_s: float | None = None,
                 record_core: str | None = None, param_overrides: tuple = (),
                 lockstep: bool = True, lockstep_timeout_s: float = DEFAULT_TIMEOUT_S,
                 lockstep_wait_s: float = 0.0, wait_gcs: bool = False):
        self.cfg = cfg
        self.lockstep = lockstep            # sync.py: one clock with the rover and bridge
        self.lockstep_timeout_s = lockstep_timeout_s
        self.lockstep_wait_s = lockstep_wait_s    # at start, for the bridge
        self.wait_gcs = wait_gcs and lockstep      # at start, for a lockstep gcs
        self.marker = -1                    # the last tick the bridge has done
        self.peers: Participants | None = None
        self.bridge_lost = False            # silent past the bound: not waited for
        self.last_pose_seq = -1
        # the rover's truth each tick steps on (sync.py): its last 'done' (k, the time of
        # the truth it published then), the time of the last truth drained, whether the
        # bridge vouched for the tick before (its marker), the waits for the truth
        self.rover_done, self.rover_truth_us = (-1, -1), -1
        self.stepped_with_bridge, self.rover_behind = False, False
        self.rover_truth_waits, self.rover_truth_late = 0, 0
        self.last_pose_t_us = -1            # its capture time (a ROS 2 pose has no seq)
        self.gcs_heard_wall: float | None = None
        self.barrier_wait_s = 0.0
        self.gcs_marker, self.gcs_wait_s = -1, 0.0
        self._hb_wall = 0.0
        self.profile: dict[str, float] = {}      # wall s per part of the tick
        self.wall_start = time.monotonic()
        self.speed = speed
        self.run_for_s = run_for_s
        self.dt = 1.0 / cfg.control_hz
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.log_dir = Path(log_dir or Path(cfg.log_dir) / stamp)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.params_file = Path(params_file) if params_file else self.log_dir / "params.txt"
        params = ParamStore(cfg.gains, cfg.guidance, cfg.settings)
        for name, value in param_overrides:        # a scenario's [params]
            params.set(name, value)
        if params_file and Path(params_file).exists():
            params.load(params_file)
        ws = world_from_sitl(cfg)
        # the rover's platform from its truth on zenoh: x, y, vx, vy, t_ref
        self.rover_prm = np.array([1e6, 1e6, 0.0, 0.0, 0.0])
        self.rover_truth_z = 0.0
        self.world = DroneWorld(ws, np.random.default_rng(seed), np.random.default_rng(seed + 500),
                                EXTERNAL, self.rover_prm)
        self.core = FlightCore(core_setup(cfg.vehicle, params, cfg.control_hz, ws), params)
        if record_core:
            self.core.recorder = Recorder(record_core, self.core.setup)
        self.telemetry = DroneTelemetry(cfg, self.core, self.world, self)
        self.server = DroneServer(self, cfg)
        self.t0_ns = time.monotonic_ns()
        self.t = 0.0
        self.overruns = 0
        self.clock_slips = 0
        self.jitter_us = LogHistogram(0.1, 1e9, 1e-3)     # per tick, fixed-size
        self.stop = False
        self.links: list[UdpLink] = []
        self.announcer = Announcer("", self.send_all, lambda: self.t)
        self.zenoh_decode_errors = 0

    # ------------------------------------------------------------------ setup
    def open(self) -> None:
        c = self.cfg
        sysid = c.system_id
        self.tlog = Tlog(self.log_dir / f"drone{sysid}.tlog", max_mb=c.tlog_max_mb,
                         keep=c.tlog_keep)
        self.links = [
            UdpLink("gcs", c.ports["gcs_local_port"], c.ports["gcs_port"], sysid, tlog=self.tlog),
            UdpLink("api", c.ports["api_local_port"], c.ports["api_port"], sysid, tlog=self.tlog,
                    tlog_sent=False),
            UdpLink("bridge", c.ports["bridge_port"], None, sysid, tlog=self.tlog,
                    tlog_sent=False),
        ]
        sign_links(self.links, c.signing_key)
        if self.lockstep:
            for ln in self.links:        # a tick's frames go out together (flush_links)
                ln.hold()
        self.truth_f = open(self.log_dir / f"drone{sysid}_truth.csv", "w", buffering=1 << 16)
        self.truth_f.write("t_s,x,y,z,vx,vy,vz,roll,pitch,yaw,p,q,r,w1,w2,w3,w4,w5,w6,"
                           "contact,mode,armed\n")
        from sitl_vehicle.zenoh_io import Inbox, open_session
        self.zs = open_session(c.zenoh.listen, c.zenoh.connect, config=c.zenoh.config or None)
        ns = c.namespace
        from sitl_vehicle.ros2 import pose_out
        key, self.encode_mocap = pose_out(c.mocap_out, ns, "drone")   # own payload or ROS 2
        self.pub_mocap = publisher(self.zs, key)
        self.pub_truth = self.zs.declare_publisher(f"{ns}/truth/drone/state")
        self.pub_touchdown = publisher(self.zs, f"{ns}/truth/drone/touchdown")
        self.inbox = Inbox()
        self.sub_rover = self.zs.declare_subscriber(f"{ns}/truth/{c.rover_body}/state",
                                                    self.inbox.callback("rover_truth"))
        if self.lockstep:
            self.pub_tick = publisher(self.zs, tick_key(ns))
            self.sub_rover_done = self.zs.declare_subscriber(done_key(ns, "rover"),
                                                             self.inbox.callback("rover_done"))
            self.peers = Participants(self.zs, ns, "drone")

    def close(self) -> None:
        for ln in getattr(self, "links", []):
            ln.close()
        if hasattr(self, "truth_f"):
            self.truth_f.flush()
            os.fsync(self.truth_f.fileno())
            self.truth_f.close()
        if hasattr(self, "tlog"):
            self.tlog.close()
        if self.peers is not None:
            self.peers.close()
        if hasattr(self, "zs"):
            try:
                self.zs.close()
            except Exception:
                pass

    def ready_line(self) -> str:
        c = self.cfg
        return (f"READY sitl-vehicle drone sysid={c.system_id} "
                f"gcs=udp:127.0.0.1:{c.ports['gcs_port']} api=udp:127.0.0.1:{c.ports['api_port']} "
                f"bridge=udp:127.0.0.1:{c.ports['bridge_port']} "
                f"zenoh={','.join(c.zenoh.listen) or '-'} speed={self.speed:g} "
                f"clock={'lockstep' if self.lockstep else 'realtime'} log={self.log_dir}")

    # ------------------------------------------------------------------ loop
    def run(self) -> int:
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)
        self.open()
        try:
            self._warm_up()
            print(self.ready_line(), flush=True)
            self.say("sitl-vehicle ready", "info")
            self._loop_lockstep() if self.lockstep else self._loop()
        finally:
            self.close()
            self._report()
        return 0

    def _loop(self) -> None:
        period_ns = int(round(self.dt / self.speed * 1e9))
        t0 = self.t0_ns = time.monotonic_ns()
        k0 = 0
        while not self.stop:
            k = self.core.tick
            deadline = t0 + (k - k0) * period_ns
            now = time.monotonic_ns()
            if now < deadline:
                self._wait(deadline)
                now = time.monotonic_ns()
            late = now - deadline
            self.jitter_us.add(late / 1e3)
            if late > period_ns:
                self.overruns += 1
            if late > max(5 * period_ns, STALL_PAUSE_NS):
                # A long stall (half a second or more): do not race through the missed
                # ticks, whose motion capture would not arrive in time (it goes through
                # the bridge in wall time) and leave the observer running blind. Vehicle
                # time pauses instead; the slip is counted and reported.
                self.clock_slips += 1
                t0, k0 = now, k
                self.t0_ns = now - int(k * self.dt / self.speed * 1e9)
                # the rover's clock ran on while ours paused: its samples now map
                # `late` earlier (our own world's motion capture paused with us)
                self.core.shift_rover_clock(-late / 1e9 * self.speed)
                if self.clock_slips <= 5 or self.clock_slips % 100 == 0:
                    self.say(f"loop stalled {late / 1e6:.0f} ms: vehicle time paused "
                             f"({self.clock_slips} slips)", "warning")
            self.tick()
            if self.run_for_s is not None and self.t >= self.run_for_s:
                break

    def _report(self) -> None:
        if self.core.recorder is not None:
            self.core.recorder.close()
        if self.cfg.signing_key is not None:
            counts = [ln.signing_counts() for ln in self.links]
            print("signing: " + ", ".join(f"{k} {sum(c[k] for c in counts)}"
                                          for k in ("good", "bad", "rejected",
                                                    "unsigned_allowed")), flush=True)
        lat = self.server.mocap_latency
        if len(lat):
            ms = [lat.quantile(q, c) / self.speed * 1e3 for c in (0, 1) for q in (0.5, 0.99)]
            print(f"motion capture: {len(lat)} samples, capture to arrival p50 "
                  f"{ms[0]:.2f} ms p99 {ms[1]:.2f} ms, capture to use p50 {ms[2]:.2f} ms "
                  f"p99 {ms[3]:.2f} ms (wall)", flush=True)
        if self.core.tick:
            print("PROFILE drone " + json.dumps({k: round(v / self.core.tick * 1e6, 1)
                                                 for k, v in self.profile.items()}) +
                  " us per tick", flush=True)
        if self.lockstep:
            wall = max(time.monotonic() - self.wall_start, 1e-9)
            print(f"sitl-vehicle stopped at t = {self.t:.2f} s: {self.core.tick} ticks in "
                  f"{wall:.1f} s wall ({self.t / wall:.1f}x real time), lockstep: "
                  f"{self.barrier_wait_s:.1f} s waiting for the bridge, {self.overruns} "
                  f"late ticks, the rover's truth awaited at {self.rover_truth_waits} ticks "
                  f"({self.rover_truth_late} past {SEQ_WAIT_S:g} s)", flush=True)
        elif len(self.jitter_us):
            j = self.jitter_us
            print(f"sitl-vehicle stopped at t = {self.t:.2f} s: {len(j)} ticks, "
                  f"{self.overruns} overruns, jitter p50 {j.quantile(0.5):.0f} us "
                  f"p99 {j.quantile(0.99):.0f} us, {self.clock_slips} clock slips",
                  flush=True)

    def _warm_up(self) -> None:
        """Load (or compile) the flight core before the clock starts."""
        ap = Autopilot(self.core.model)
        ap.reset(np.zeros(3), np.zeros(3), np.zeros(3), rotors_spinning=True)
        ap.tick(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(12))
        self.world.warm_up()
        offset_filter_step(np.zeros(12), np.zeros(3), np.ones(3), 1.0, 1.0, self.dt)
        paper_reference_step(np.zeros(12), np.zeros(3))
        est = type(self.core.rover_est)(self.core.model.mats, self.dt)
        for _ in range(3):                    # the third update runs the compiled step
            est.update(np.zeros(3))

    def now_vehicle_s(self) -> float:
        """Vehicle time now, between ticks (for receive timestamps): in lockstep the
        tick's own time (what arrives in its barrier belongs to it)."""
        if self.lockstep:
            return self.t
        return max(self.t, (time.monotonic_ns() - self.t0_ns) / 1e9 * self.speed)

    def _on_signal(self, signum, frame) -> None:
        self.stop = True

    def _poll(self, timeout_s: float) -> None:
        """Handle what arrives within timeout_s, returning after the first batch."""
        self.keepalive()
        self.flush_links()
        try:
            r, _, _ = select.select(self.links, [], [], timeout_s)
        except (InterruptedError, ValueError):
            return
        for ln in r:
            for msg, addr in ln.recv():
                self.server.handle(msg, ln, addr)

    def flush_links(self) -> None:
        """What was sent on the links since the last flush, out now (lockstep: before
        every wait and at the end of each tick)."""
        for ln in self.links:
            if ln.held:
                ln.flush()

    def _wait(self, deadline_ns: int) -> None:
        self.flush_links()
        while True:
            rem = (deadline_ns - time.monotonic_ns()) / 1e9
            if rem <= 0:
                return
            try:
                r, _, _ = select.select(self.links, [], [], rem)
            except (InterruptedError, ValueError):
                return
            if time.monotonic_ns() >= deadline_ns:
                # past the deadline (a stall of ours): what came is read in the tick,
                # after _loop has paused vehicle time. Read now, the backlog of a pause
                # was stamped on a clock that ran on through it, and the rover's samples
                # kept as a second in our future (a jump gate refused the live ones)
                return
            for ln in r:
                for msg, addr in ln.recv():
                    self.server.handle(msg, ln, addr)

    # ------------------------------------------------------------------ one tick
    def tick(self) -> None:
        prof, clock = self.profile, time.perf_counter
        c0 = clock()
        for ln in self.links:
            for msg, addr in ln.recv():
                self.server.handle(msg, ln, addr)
        self._drain_zenoh()
        if self.lockstep:
            self._await_rover_truth()
        core, cmdr = self.core, self.core.commander
        k = core.tick
        if not math.isfinite(self.speed) and self.gcs_heard_wall is not None and \
                time.monotonic() - self.gcs_heard_wall < GCS_WALL_S:
            # at --speed max a ground station's heartbeat is judged in wall time: a
            # 1 Hz ground station must not look lost when vehicle time runs 20x
            core.gcs_heartbeat()
        self.t = t = k * self.dt
        cg = clock()
        if self.lockstep:
            self._gcs_barrier(k)
        c1 = clock()
        self._world_outputs(k, t)
        c2 = clock()
        if self.lockstep:
            self._publish_tick(k, t)
            self._barrier(k)
        c3 = clock()
        eul, acc = self.world.sense()
        was_armed, was_mode = cmdr.armed, cmdr.mode
        w_des = core.step(eul, acc)
        c4 = clock()
        if not self.world.advance(w_des, t):
            self.say("plant diverged: resetting on the ground", "critical")
        self._touchdown_truth()
        c5 = clock()
        self._outputs(t, was_armed, was_mode)
        self.flush_links()
        c6 = clock()
        for key, dt in (("mavlink_in", cg - c0), ("gcs_wait", c1 - cg),
                        ("world", c2 - c1 + c5 - c4),
                        ("lockstep_wait", c3 - c2), ("flight_core", c4 - c3),
                        ("mavlink_out_logs", c6 - c5)):
            prof[key] = prof.get(key, 0.0) + dt

    def _outputs(self, t: float, was_armed: bool, was_mode) -> None:
        """Events as STATUSTEXT, telemetry, mission progress, the truth log."""
        core, cmdr = self.core, self.core.commander
        for severity, text in core.take_events():
            self.say(text, severity)
        if cmdr.armed != was_armed or cmdr.mode is not was_mode:
            self.send_all(self.telemetry.msg_heartbeat())
        for msg in self.telemetry.due(t):
            self.send_all(msg)
        self.keepalive()
        reached = core.take_mission_reached()
        for seq in reached:
            self.send_all(M.MAVLink_mission_item_reached_message(seq))
        if reached:
            self.send_all(self.telemetry.msg_mission_current())
        self._log_truth(t)

    def _touchdown_truth(self) -> None:
        """A touchdown in the world (the plant's contact event: where the drone was
        relative to the platform's top centre, how fast) on zenoh, the truth a mission
        judges the landing by; then the event is cleared for the next one."""
        cs = self.world.cs
        if cs[CS_EVENT] == 0:
            return
        ev = {"t_s": round(float(cs[CS_EVENT_T]), 4),
              "kind": TouchdownEvent(int(cs[CS_EVENT])).name.lower(),
              "rel_ned_m": [round(float(v), 5) for v in cs[CS_EVENT_REL:CS_EVENT_REL + 3]],
              "vz_mps": round(float(cs[CS_EVENT_VZ]), 4)}
        cs[CS_EVENT] = 0
        try:
            self.pub_touchdown.put(json.dumps(ev).encode())
        except Exception:
            pass

    def inject_failure(self, p) -> tuple[MavResult, str]:
        """MAV_CMD_INJECT_FAILURE on the world side (failures.py): this drone's motion
        capture or one of its rotors."""
        from sitl_vehicle.world.failures import UNIT_MOTOR, UNIT_VIO, inject_mocap, inject_motor
        if not self.core.commander.settings.failure_injection:
            return MavResult.DENIED, "failure injection is off: set SYS_FAILURE_EN to 1"
        em, dist = self.world.emulator, self.world.plant.dist
        if p[0] == UNIT_VIO:
            faults, res, text = inject_mocap(em.faults, self.cfg.mocap, self.t, p)
            if res is MavResult.ACCEPTED:
                em.faults = faults
        elif p[0] == UNIT_MOTOR:
            eff, res, text = inject_motor(dist[27:33], p)
            if res is MavResult.ACCEPTED:
                dist[27:33] = eff
        else:
            return MavResult.UNSUPPORTED, (f"inject failure: unit {p[0]:g} not simulated "
                                           "(6 motion capture, 101 motor)")
        if res is MavResult.ACCEPTED:
            self.say(f"failure injected: {text}", "warning")
        return res, text

    # ------------------------------------------------------------------ world side
    # ------------------------------------------------------------------ world side
    def _drain_zenoh(self) -> None:
        for key, _, data in self.inbox.drain():
            if key == "rover_done":
                d = decode_bytes(data)
                if d is not None and isinstance(d.get("k"), int) and d["k"] >= self.rover_done[0]:
                    us = d.get("truth_us", -1)        # (a rover that does not name it: -1)
                    self.rover_done = (d["k"], us if isinstance(us, int) else -1)
                continue
            if key == "rover_truth":
                try:
                    s = decode_truth(data)
                except DecodeError:
                    self.zenoh_decode_errors += 1
                    continue
                self.rover_truth_us = s.t_us
                self.rover_prm[:] = [s.p_ned_m[0], s.p_ned_m[1], s.v_ned_mps[0],
                                     s.v_ned_mps[1], self.t]
                if self.rover_truth_z != s.p_ned_m[2]:
                    self.rover_truth_z = s.p_ned_m[2]
                    self.world.plant.pp[PP_PLAT_Z] = s.p_ned_m[2]

    def _world_outputs(self, k: int, t: float) -> None:
        w = self.world
        w.capture(k, t)
        try:
            for pose in w.emulator.due(t):
                self.pub_mocap.put(self.encode_mocap(pose))
                self.last_pose_seq, self.last_pose_t_us = pose.seq, pose.t_us
            s = w.state
            self.pub_truth.put(encode_truth(TruthState(int(t * 1e6), tuple(s.position),
                                                       tuple(s.velocity))))
        except Exception:
            pass

    def _log_truth(self, t: float) -> None:
        x, c = self.world.x, self.core.commander
        self.truth_f.write(f"{t:.3f}," + ",".join(f"{v:.6g}" for v in x) +
                           f",{int(self.world.cs[CS_MODE])},{c.mode.px4_name},{int(c.armed)}\n")

    # ------------------------------------------------------------------ MAVLink out
    def say(self, text: str, severity: str = "info") -> None:
        """STATUSTEXT to every link and the console (mavlink/statustext.py: chunked,
        warnings rate-limited)."""
        self.announcer.say(text, severity)

    def keepalive(self) -> None:
        """A HEARTBEAT at least once a second of wall time: ground stations and
        MAVSDK judge the link in wall time (MAVSDK drops it after 3 s), and in lockstep
        vehicle time may run slower than wall time, or wait for a paused process."""
        if time.monotonic() - self._hb_wall > 1.0 and self.links:
            self.send_all(self.telemetry.msg_heartbeat())

    def send_all(self, msg) -> None:
        if isinstance(msg, M.MAVLink_heartbeat_message):
            self._hb_wall = time.monotonic()
        bridge_too = msg.get_msgId() in BRIDGE_READS
        for ln in self.links:
            if ln.name != "bridge" or (ln.remotes and bridge_too):
                ln.send(msg)


def main_drone(args) -> int:
    from sitl_vehicle.config import ConfigError, load_drone_sitl, load_scenario
    from sitl_vehicle.world.setup import apply_scenario_params, sitl_with_scenario
    try:
        cfg = load_drone_sitl(args.config, args.set)
        overrides = ()
        if getattr(args, "scenario", None):
            sc = load_scenario(args.scenario)
            cfg, overrides = sitl_with_scenario(cfg, sc), sc.params
            apply_scenario_params(ParamStore(cfg.gains, cfg.guidance, cfg.settings), sc)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if getattr(args, "realtime", False):
        print(raise_for_wall_clock(), flush=True)
    try:
        v = DroneVehicle(cfg, speed=args.speed, log_dir=args.log_dir, seed=args.seed,
                         params_file=args.params, run_for_s=args.duration,
                         record_core=getattr(args, "record_core", None),
                         param_overrides=overrides,
                         lockstep=not getattr(args, "realtime", False),
                         lockstep_timeout_s=getattr(args, "lockstep_timeout", DEFAULT_TIMEOUT_S),
                         lockstep_wait_s=getattr(args, "lockstep_wait", 0.0),
                         wait_gcs=getattr(args, "wait_gcs", False))
    except Exception as e:
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    try:
        return v.run()
    except OSError as e:
        print(f"error: {e} (is another sitl-vehicle using the same ports?)", file=sys.stderr)
        return 1
