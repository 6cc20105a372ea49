"""The real-time simulated Pixhawk: ``sitl-vehicle`` (the drone).

One process, two sides, like PX4's simulation-in-hardware:

* the world: the plant at 1 kHz (plant.py), the rover's platform taken from the
  rover's truth on zenoh, and a motion-capture emulator publishing what a Vicon
  would see of the drone on ``<ns>/mocap/drone/pose``;
* the autopilot: the same EHGO and controller as the lockstep runner at 100 Hz,
  fed only by motion capture (ODOMETRY, ATT_POS_MOCAP, VISION_POSITION_ESTIMATE),
  the rover platform (LANDING_TARGET) and a noisy attitude estimate, with PX4 flight
  modes, parameters, missions and failsafes, speaking MAVLink 2 like PX4 SITL.

Time is vehicle time: tick k is at k / control_hz seconds; the wall clock runs
``--speed`` times slower or faster, sleeping to absolute deadlines.
"""
from __future__ import annotations

import math
import os
import select
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl_vehicle.core.autopilot import D_URHO1, MEM_P, MEM_URHO, MEM_YC, Autopilot, RoverEstimator, make_model
from sitl_vehicle.codecs import DecodeError, TruthState, decode_truth, encode_pose, encode_truth
from sitl_vehicle.core.commander import MISSION_COMMANDS, Commander, Inputs, MissionItem
from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult, Motors, RefSource
from sitl_vehicle.config import DroneSitlConfig
from sitl_vehicle.core.ehgo import PC1, PC2, PC3, RHO1, RHO2, SIG_PC, SIG_RHO, VARSIGMA
from sitl_vehicle.core.fusion import BLOCK13, DelayedFusion
from sitl_vehicle.core.geometry import euler_to_quaternion, quaternion_to_euler
from sitl_vehicle.core.guidance import offset_filter_step
from sitl_vehicle.mavlink.links import Tlog, UdpLink, sign_links
from sitl_vehicle.params import BY_NAME, INT, ParamError, ParamStore
from sitl_vehicle.world.plant import N_CS, make_plant, plant_advance
from sitl_vehicle.mavlink.px4 import command_params, ftp_reply, pack_int_param, unpack_int_param
from sitl_vehicle.world.rover import EXTERNAL

EARTH_R = 6378137.0
REACQUIRE_GAP_TICKS = 5     # a rover gap this long (50 ms) restarts its estimate
# Drone samples older than this at a tick are fused at their own time and the estimate
# predicted to now (fusion.DelayedFusion); back to plain interpolation below LATE_LEAVE_S.
# Older than LATE_MAX_S is a gap (flown on the prediction, reseated after).
LATE_ENTER_S, LATE_LEAVE_S, LATE_MAX_S = 0.025, 0.015, 0.15
M = mavlink
MSG_IDS = {"heartbeat": 0, "sys_status": 1, "system_time": 2, "attitude": 30,
           "attitude_quaternion": 31, "local_position_ned": 32, "global_position_int": 33,
           "vfr_hud": 74, "home_position": 242, "battery_status": 147,
           "extended_sys_state": 245, "mission_current": 42, "ehgo": 250}
ID_TO_STREAM = {v: k for k, v in MSG_IDS.items()}
SEVERITY = {"info": M.MAV_SEVERITY_INFO, "warning": M.MAV_SEVERITY_WARNING,
            "critical": M.MAV_SEVERITY_CRITICAL, "notice": M.MAV_SEVERITY_NOTICE}


def local_to_global(origin, p_ned):
    lat0 = math.radians(origin.lat_deg)
    lat = origin.lat_deg + math.degrees(p_ned[0] / EARTH_R)
    lon = origin.lon_deg + math.degrees(p_ned[1] / (EARTH_R * math.cos(lat0)))
    return lat, lon, origin.alt_m - p_ned[2]


def global_to_local(origin, lat_deg, lon_deg, alt_m):
    lat0 = math.radians(origin.lat_deg)
    n = math.radians(lat_deg - origin.lat_deg) * EARTH_R
    e = math.radians(lon_deg - origin.lon_deg) * EARTH_R * math.cos(lat0)
    return np.array([n, e, -(alt_m - origin.alt_m)])


def _i16(x: float) -> int:
    return int(min(32767, max(-32768, x))) if math.isfinite(x) else 0


def _i32(x: float) -> int:
    return int(min(2**31 - 1, max(-2**31, x))) if math.isfinite(x) else 0


@dataclass
class MocapSample:
    t_s: float
    p: np.ndarray


class SampledTrack:
    """Position samples that arrive out of step with the 100 Hz loop, resampled to
    the tick times. Capture timestamps (the sender's clock) are mapped to vehicle
    time by the smallest receive-minus-capture offset seen (the least delayed
    sample), which is taken to be ``delay_s`` late (EHGO_EV_DELAY, as PX4's
    EKF2_EV_DELAY: a latency there from the first sample on cannot be measured). The value at a tick is interpolated between the samples around it (the
    loop may run late, after a stall, and then be behind its newest samples), or
    extrapolated from the last two at most ``horizon_s`` ahead; past that it is a gap
    (None), which the caller bridges with the observer's prediction. A held or
    stretched sample would be read as a jerk by the high-gain observer."""

    WARMUP = 100          # samples during which the offset is the plain minimum
    SLEW_S = 1e-5         # afterwards it moves at most this much per sample

    def __init__(self, horizon_s: float = 0.025, keep: int = 64):
        self.horizon_s = horizon_s
        self.delay_s = 0.0            # latency known a priori (EHGO_EV_DELAY)
        self.offset: float | None = None
        self.lag = 0.0
        self.n = 0
        self.t = np.full(keep, -np.inf)
        self.p = np.zeros((keep, 3))
        self.count = 0

    def shift_offset(self, delta_s: float) -> None:
        """Our clock paused (a stall) while the sender's ran on: move the mapping by
        the pause, so new samples continue the old ones without a step."""
        if self.offset is not None:
            self.offset += delta_s

    @property
    def last(self) -> MocapSample | None:
        if self.count == 0:
            return None
        i = (self.count - 1) % len(self.t)
        return MocapSample(float(self.t[i]), self.p[i].copy())

    def add(self, t_capture_s: float | None, t_rx_s: float, p: np.ndarray) -> None:
        if t_capture_s is None:
            t_v = t_rx_s
        else:
            d = t_rx_s - t_capture_s
            if self.offset is None or abs(d - self.offset) > 0.5:
                # the first sample, or a restarted sender: learn anew
                self.offset, self.n = d, 0
            elif d < self.offset:
                # A step in the offset is a step in the resampled position, which the
                # high-gain observer turns into a jerk: after the warm-up, slew it.
                self.offset = d if self.n < self.WARMUP else max(d, self.offset - self.SLEW_S)
            self.n += 1
            t_v = t_capture_s + self.offset - self.delay_s
            # how late samples arrive past their mapped time (a latency that grew after
            # the offset was learned): the extrapolation horizon stretches by it
            # (slowly, and clipped: the burst of late samples after a stall is not latency)
            lag = min(max(t_rx_s - t_v, 0.0), 0.1)
            self.lag += 0.02 * (lag - self.lag)
        last = self.last
        if last is not None and t_v <= last.t_s:
            return                       # out of order or repeated
        i = self.count % len(self.t)
        self.t[i], self.p[i] = t_v, p
        self.count += 1

    def expected(self, t_capture_s: float | None, t_rx_s: float) -> np.ndarray | None:
        """Where the stream's own last samples put a sample captured at t_capture_s
        (None without a recent basis): the reference of the jump gate."""
        if t_capture_s is None or self.offset is None:
            return self.at(t_rx_s)
        return self.at(t_capture_s + self.offset - self.delay_s)

    def clear(self) -> None:
        """Forget the samples (not the clock mapping): the stream jumped for good."""
        self.t[:] = -np.inf
        self.count = 0

    def age(self, t: float) -> float:
        last = self.last
        return math.inf if last is None else max(0.0, t - last.t_s)

    def at(self, t: float) -> np.ndarray | None:
        n = min(self.count, len(self.t))
        if n == 0:
            return None
        idx = [(self.count - n + j) % len(self.t) for j in range(n)]
        ts, ps = self.t[idx], self.p[idx]
        if t - ts[-1] > self.horizon_s + self.lag:
            return None
        if n == 1:
            return ps[-1].copy()
        if t >= ts[-1]:
            rate = (ps[-1] - ps[-2]) / (ts[-1] - ts[-2])
            return ps[-1] + rate * (t - ts[-1])
        j = int(np.searchsorted(ts, t))
        if j == 0:
            return ps[0].copy()
        w = (t - ts[j - 1]) / (ts[j] - ts[j - 1])
        return ps[j - 1] + w * (ps[j] - ps[j - 1])


class JumpGate:
    """The innovation gate of a sample stream: a sample further than the limit from
    where the stream's own last samples put it is a glitch and is dropped (fed to a
    high-gain observer, one 0.5 m outlier is a kick of metres per second). After
    ``run_max`` rejections in a row it is the stream that has moved, not a glitch:
    the samples are taken again (a gate must never lock an observer out of its only
    source), and the caller restarts its estimate from them."""

    def __init__(self, run_max: int = 20):
        self.run_max = run_max
        self.run = 0

    def check(self, jump_m: float, limit_m: float) -> str:
        """'ok', 'reject' (the first of a run is 'reject_first') or 'reopen'."""
        if not jump_m > limit_m:
            self.run = 0
            return "ok"
        self.run += 1
        if self.run <= self.run_max:
            return "reject_first" if self.run == 1 else "reject"
        return "reopen" if self.run == self.run_max + 1 else "ok"


class DroneVehicle:
    def __init__(self, cfg: DroneSitlConfig, speed: float = 1.0, log_dir: str | None = None,
                 seed: int = 0, params_file: str | None = None, run_for_s: float | None = None):
        self.cfg = cfg
        self.speed = speed
        self.run_for_s = run_for_s
        self.rng = np.random.default_rng(seed)
        self.dt = 1.0 / cfg.control_hz
        self.tpc = cfg.physics_hz // cfg.control_hz
        self.h = 1.0 / cfg.physics_hz
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.log_dir = Path(log_dir or Path(cfg.log_dir) / stamp)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.params_file = Path(params_file) if params_file else self.log_dir / "params.txt"
        self.params = ParamStore(cfg.gains, cfg.guidance, cfg.settings)
        if params_file and Path(params_file).exists():
            self.params.load(params_file)
        self._params_version = self.params.version
        self.model = make_model(cfg.vehicle, self.params.gains())
        self.ap = Autopilot(self.model)
        self.rover_est = RoverEstimator(self.model.mats, self.dt)
        self.cmdr = Commander(self.params.settings(), self.params.guidance())
        self.plant = make_plant(cfg.vehicle, cfg.disturbance, 0.0, cfg.platform_half_size_m)
        self.x = np.zeros(18)
        self.x[0:3] = cfg.initial_position_ned_m
        self.cs = np.zeros(N_CS)
        self.cs[0] = 1.0 if cfg.initial_position_ned_m[2] >= -1e-6 else 0.0
        if self.cs[0] == 0.0:
            self.x[12:18] = cfg.vehicle.hover_speed_radps
        self.rover_prm = np.array([1e6, 1e6, 0.0, 0.0, 0.0])
        self.rover_truth_z = 0.0
        self.off = np.zeros(12)
        self.source = RefSource.ANCHOR
        self.mocap = SampledTrack()
        self.rover_meas = SampledTrack()
        self.mocap.delay_s = self.rover_meas.delay_s = self.cmdr.settings.mocap_delay_s
        self.t0_ns = time.monotonic_ns()
        self.mocap_rejected = 0
        self.rover_gap_ticks = 0
        self.rover_reacquired = 0
        self.mocap_gap_ticks = 0
        self.mocap_reseats = 0
        self.mocap_frozen = 0
        self.frozen_runs = {"motion capture": 0, "rover": 0}
        self.ap_started = False
        self._rover_c_at_gap = np.zeros((4, 3))
        self._rover_gap_since = 0.0
        self.mocap_gate = JumpGate()
        self.fusion = DelayedFusion()
        self.late_ticks = 0
        self.rover_gate = JumpGate()
        self.gcs_last: float | None = None
        self.k = 0
        self.t = 0.0
        self.overruns = 0
        self.jitter_us: list[float] = []
        self.stop = False
        self.streams = {name: (1.0 / r if r > 0 else None) for name, r in cfg.rates.items()}
        self.next_send = {name: 0.0 for name in self.streams}
        self.upload = None          # mission upload in progress
        self.mission_current_sent = -1
        self.statustext_queue: list[tuple[str, str]] = []
        self.p_meas = np.array(cfg.initial_position_ned_m, float)
        self.eul_meas = np.zeros(3)
        self.acc_meas = np.zeros(3)
        self._dr = None              # dead reckoning through a gap: (position, velocity)
        self._v_prev = self.x[3:6].copy()
        from sitl_vehicle.world.mocap import MocapEmulator
        self.emulator = MocapEmulator(cfg.mocap, np.random.default_rng(seed + 500))
        self.mocap_every = max(1, int(round(cfg.control_hz / cfg.mocap_rate_hz)))
        self.mocap_latency: list[float] = []
        self.battery_j = 0.0
        self._warn_window, self._warn_count, self._warn_suppressed = 0.0, 0, 0
        self.zenoh_decode_errors = 0

    # ------------------------------------------------------------------ setup
    def open(self) -> None:
        c = self.cfg
        sysid = c.system_id
        self.tlog = Tlog(self.log_dir / f"drone{sysid}.tlog")
        self.links = [
            UdpLink("gcs", c.ports["gcs_local_port"], c.ports["gcs_port"], sysid, tlog=self.tlog),
            UdpLink("api", c.ports["api_local_port"], c.ports["api_port"], sysid, tlog=self.tlog),
            UdpLink("bridge", c.ports["bridge_port"], None, sysid, tlog=self.tlog),
        ]
        sign_links(self.links, c.signing_key)
        self.truth_f = open(self.log_dir / f"drone{sysid}_truth.csv", "w", buffering=1 << 16)
        self.truth_f.write("t_s,x,y,z,vx,vy,vz,roll,pitch,yaw,p,q,r,w1,w2,w3,w4,w5,w6,"
                           "contact,mode,armed\n")
        from sitl_vehicle.zenoh_io import Inbox, open_session
        self.zs = open_session(c.zenoh.listen, c.zenoh.connect)
        ns = c.namespace
        self.pub_mocap = self.zs.declare_publisher(f"{ns}/mocap/drone/pose")
        self.pub_truth = self.zs.declare_publisher(f"{ns}/truth/drone/state")
        self.inbox = Inbox()
        self.sub_rover = self.zs.declare_subscriber(f"{ns}/truth/{c.rover_body}/state",
                                                    self.inbox.callback("rover_truth"))

    def close(self) -> None:
        for ln in getattr(self, "links", []):
            ln.close()
        if hasattr(self, "truth_f"):
            self.truth_f.flush()
            os.fsync(self.truth_f.fileno())
            self.truth_f.close()
        if hasattr(self, "tlog"):
            self.tlog.close()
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
                f"zenoh={','.join(c.zenoh.listen) or '-'} speed={self.speed:g} log={self.log_dir}")

    # ------------------------------------------------------------------ loop
    def run(self) -> int:
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)
        self.open()
        try:
            self._warm_up()
            print(self.ready_line(), flush=True)
            self.say("sitl-vehicle ready", "info")
            period_ns = int(round(self.dt / self.speed * 1e9))
            t0 = time.monotonic_ns()
            self.t0_ns = t0
            k0 = 0
            self.clock_slips = 0
            while not self.stop:
                deadline = t0 + (self.k - k0) * period_ns
                now = time.monotonic_ns()
                if now < deadline:
                    self._wait(deadline)
                    now = time.monotonic_ns()
                late = now - deadline
                self.jitter_us.append(late / 1e3)
                if late > period_ns:
                    self.overruns += 1
                if late > max(5 * period_ns, 500_000_000):
                    # A long stall (half a second or more): do not race through the missed ticks,
                    # whose motion capture would not arrive in time (it goes through the
                    # bridge in wall time) and leave the observer running blind. Vehicle
                    # time pauses instead; the slip is counted and reported.
                    self.clock_slips += 1
                    t0, k0 = now, self.k
                    self.t0_ns = now - int(self.k * self.dt / self.speed * 1e9)
                    # the rover's clock ran on while ours paused: its samples now map
                    # `late` earlier (our own world's motion capture paused with us)
                    self.rover_meas.shift_offset(-late / 1e9 * self.speed)
                    if self.clock_slips <= 5 or self.clock_slips % 100 == 0:
                        self.say(f"loop stalled {late / 1e6:.0f} ms: vehicle time paused "
                                 f"({self.clock_slips} slips)", "warning")
                self.tick()
                if self.run_for_s is not None and self.t >= self.run_for_s:
                    break
        finally:
            self.close()
            if self.cfg.signing_key is not None:
                counts = [ln.signing_counts() for ln in getattr(self, "links", [])]
                print("signing: " + ", ".join(f"{k} {sum(c[k] for c in counts)}"
                                              for k in ("good", "bad", "rejected",
                                                        "unsigned_allowed")), flush=True)
            if self.mocap_latency:
                lat = np.array(self.mocap_latency) / self.speed * 1e3
                print(f"motion capture: {len(lat)} samples, capture to arrival p50 "
                      f"{np.percentile(lat[:, 0], 50):.2f} ms p99 "
                      f"{np.percentile(lat[:, 0], 99):.2f} ms, capture to use p50 "
                      f"{np.percentile(lat[:, 1], 50):.2f} ms p99 "
                      f"{np.percentile(lat[:, 1], 99):.2f} ms (wall)", flush=True)
            n = len(self.jitter_us)
            if n:
                j = np.array(self.jitter_us)
                print(f"sitl-vehicle stopped at t = {self.t:.2f} s: {n} ticks, "
                      f"{self.overruns} overruns, jitter p50 {np.percentile(j, 50):.0f} us "
                      f"p99 {np.percentile(j, 99):.0f} us, {getattr(self, 'clock_slips', 0)} "
                      "clock slips", flush=True)
        return 0

    def _warm_up(self) -> None:
        """Load (or compile) the flight core before the clock starts."""
        ap = Autopilot(self.model)
        ap.reset(np.zeros(3), np.zeros(3), np.zeros(3), rotors_spinning=True)
        ap.tick(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(12))
        x, cs = self.x.copy(), self.cs.copy()
        plant_advance(x, cs, np.zeros(6), 0.0, 1, self.h, self.plant.pp, self.plant.alloc,
                      self.plant.dist, self.plant.gusts, EXTERNAL, self.rover_prm)
        offset_filter_step(np.zeros(12), np.zeros(3), np.ones(3), 1.0, 1.0, self.dt)
        for _ in range(3):                    # the third update runs the compiled step
            self.rover_est.update(np.zeros(3))
        self.rover_est = RoverEstimator(self.model.mats, self.dt)

    def now_vehicle_s(self) -> float:
        """Vehicle time now, between ticks (for receive timestamps)."""
        return max(self.t, (time.monotonic_ns() - self.t0_ns) / 1e9 * self.speed)

    def _on_signal(self, signum, frame) -> None:
        self.stop = True

    def _wait(self, deadline_ns: int) -> None:
        while True:
            rem = (deadline_ns - time.monotonic_ns()) / 1e9
            if rem <= 0:
                return
            try:
                r, _, _ = select.select(self.links, [], [], rem)
            except (InterruptedError, ValueError):
                return
            if r:
                for ln in r:
                    for msg, addr in ln.recv():
                        self.handle(msg, ln, addr)

    # ------------------------------------------------------------------ one tick
    def tick(self) -> None:
        for ln in self.links:
            for msg, addr in ln.recv():
                self.handle(msg, ln, addr)
        self._drain_zenoh()
        if self.params.version != self._params_version:
            self._apply_params()
        self.t = self.k * self.dt
        t = self.t
        self._world_outputs(t)
        # measurements as the autopilot sees them
        att = self.cfg.attitude_estimate
        self.eul_meas = self.x[6:9] + np.radians(att.bias_deg) + \
            self.rng.normal(0.0, math.radians(att.noise_std_deg), 3)
        # the IMU's acceleration over the last period (NED), as the EKF would give it
        self.acc_meas = (self.x[3:6] - self._v_prev) / self.dt + \
            np.asarray(att.accel_bias_mps2) + \
            self.rng.normal(0.0, att.accel_noise_std_mps2, 3)
        self._v_prev = self.x[3:6].copy()
        mocap_age = self.mocap.age(t)
        st = self.cmdr.settings
        fz = self.fusion
        rover_age = self.rover_meas.age(t)
        late_s = LATE_LEAVE_S if fz.active else LATE_ENTER_S
        rover_late = self.source is RefSource.ROVER and \
            late_s < rover_age <= min(LATE_MAX_S, st.rover_timeout_s)
        late = st.late_fusion and self.ap_started and \
            mocap_age <= min(LATE_MAX_S, st.mocap_timeout_s) and \
            (mocap_age > late_s or rover_late)
        if late:
            self._fuse_late()
        else:
            if fz.active:
                self._leave_late()
            p_now = self.mocap.at(t) if mocap_age <= st.mocap_timeout_s else None
            if p_now is not None:
                if self.mocap_gap_ticks > 0 and self.ap_started:
                    self._reseat(p_now)
                self._dr = None
                self.mocap_gap_ticks = 0
                self.p_meas = p_now
            else:
                self.mocap_gap_ticks += 1
                # a gap: dead-reckoned on the IMU (next to no innovation)
                self.p_meas = self._dead_reckon()
        r_meas = self.rover_meas.at(t) if rover_age <= st.rover_timeout_s else None
        reacquired = False
        rover_fused = late and self.source is RefSource.ROVER and self.rover_gap_ticks == 0 \
            and rover_age <= LATE_MAX_S and self.rover_est.n_samples >= 2
        if rover_fused:
            # fused with the drone's samples at their own time (fusion.DelayedFusion):
            # the standalone estimate is the EHGO's block 3 meanwhile, the same filter
            # on the same samples (fed the late samples as current, or counting them as
            # a gap and restarting on them, it would be off by centimetres). After a
            # real gap (past LATE_MAX_S) the estimate restarts on the samples as before.
            self._rover_before = (self.rover_est.c.copy(), self.rover_est.y_prev.copy(),
                                  self.rover_est.n_samples)
            self.rover_est.restart(self.ap.chi[PC1:PC1 + 12].reshape(4, 3))
            c = self.rover_est.c
            r_meas = c[0] + c[1] * self.dt
        elif r_meas is None and self.rover_est.n_samples >= 2:
            # a gap: position and velocity of the estimate only; extrapolating its own
            # acceleration and jerk open loop would let a kicked estimate run away
            if self.rover_gap_ticks == 0:
                self._rover_c_at_gap = self.rover_est.c.copy()
                self._rover_gap_since = t - rover_age      # its newest sample's time
            self.rover_gap_ticks += 1
            c = self.rover_est.c
            r_meas = c[0] + c[1] * self.dt
        elif r_meas is not None:
            # unseen for REACQUIRE_GAP_TICKS or more, counting the time it was late
            # before the gap (predicted then, not fed): a restart, not a step
            if self.rover_gap_ticks > 0 and self.rover_est.n_samples >= 2 and \
                    t - self._rover_gap_since >= REACQUIRE_GAP_TICKS * self.dt - 1e-9:
                self._reacquire_rover(t)
                reacquired = True
            self.rover_gap_ticks = 0
        if not rover_fused:
            self._rover_before = (self.rover_est.c.copy(), self.rover_est.y_prev.copy(),
                                  self.rover_est.n_samples)
            if r_meas is not None:
                self.rover_est.update(r_meas)
        rc = self.rover_est.c if self.rover_est.n_samples >= 2 else None
        rel = self.ap.chi[RHO1:RHO1 + 3]
        resid = fz.horizon_residual() if late else \
            float(np.linalg.norm(self.p_meas - self.ap.p_hat()))
        inp = Inputs(
            t_s=t, p_ned=self.ap.p_hat().copy(),
            v_ned=self.ap.chi[RHO2:RHO2 + 3] + self.ap.chi[PC2:PC2 + 3],
            mocap_age_s=mocap_age, rover_p_ned=None if rc is None else rc[0].copy(),
            rover_v_ned=None if rc is None else rc[1].copy(), rover_age_s=rover_age,
            observer_ok=resid < 0.05 and math.isfinite(resid),
            gcs_age_s=None if self.gcs_last is None else t - self.gcs_last,
            rel_z_m=float(rel[2]), rel_vz_mps=float(self.ap.chi[RHO2 + 2]),
            offset_z_m=float(self.off[2]))
        self._inputs = inp
        was_armed, was_mode = self.cmdr.armed, self.cmdr.mode
        gd = self.cmdr.tick(inp)
        if reacquired and self.source is RefSource.ROVER:
            # the rover estimate was restarted: a change of coordinates for the EHGO
            self._rebase(*self._rover_before[0:2])
        self._switch_source(gd.source, r_meas)
        yc = r_meas if self.source is RefSource.ROVER and r_meas is not None else np.zeros(3)
        if gd.motors is Motors.FLY:
            if gd.snap_z:
                self.off[2] = gd.target[2]
                self.off[5] = self.off[8] = self.off[11] = 0.0
            offset_filter_step(self.off, gd.target, gd.vmax, self.cmdr.guidance.max_accel_mps2,
                               self.cmdr.guidance.bandwidth_radps, self.dt)
            u0 = self.ap.mem[MEM_URHO:MEM_URHO + 3].copy()
            w_des = self.ap.tick(self.p_meas, self.eul_meas, yc, self.off, predict=late).copy()
            fz.record(self.k, u0, self.ap.diag[D_URHO1:D_URHO1 + 3])
            self.ap_started = True
            if os.environ.get("SITL_DEBUG") and (self.k % 40 == 0 or
                                                 abs(self.k - getattr(self, "_k_switch", -99)) < 6):
                print(f"DBG t={t:.2f} src={self.source.value} tgt={np.round(gd.target, 2)} "
                      f"off={np.round(self.off[0:3], 2)} od={np.round(self.off[3:6], 2)} "
                      f"rho1={np.round(self.ap.chi[0:3], 2)} pc1={np.round(self.ap.chi[18:21], 2)} "
                      f"pc3={np.round(self.ap.chi[24:27], 2)} sig={np.round(self.ap.chi[6:9], 2)} "
                      f"thr={np.round(np.degrees(self.ap.diag[0:2]), 1)} vfd={self.ap.diag[6]:.1f} "
                      f"ut={np.round(self.ap.diag[7:10], 2)} e1={np.round(self.ap.diag[10:13], 2)} "
                      f"odd={np.round(self.off[6:9], 2)} c2={np.round(self.ap.chi[21:24], 2)} "
                      f"c4={np.round(self.ap.chi[27:30], 1)} rc4={np.round(self.rover_est.c[3], 1)} "
                      f"rc3={np.round(self.rover_est.c[2], 2)} rho2={np.round(self.ap.chi[3:6], 2)}",
                      flush=True)
        else:
            # on the ground: keep the observer at rest on the measurements, the
            # offset on the drone, the rotors at idle (armed) or stopped
            w0 = self.cfg.vehicle.motor_speed_min_radps if gd.motors is Motors.IDLE else 0.0
            self._rest(yc, w0)
            self.ap_started = False
            w_des = np.full(6, w0)
        if late:
            fz.active = True
        else:
            fz.follow(self.ap.chi, self.k, self.p_meas, yc)
        plant_advance(self.x, self.cs, w_des, t, self.tpc, self.h, self.plant.pp,
                      self.plant.alloc, self.plant.dist, self.plant.gusts, EXTERNAL,
                      self.rover_prm)
        if not np.all(np.isfinite(self.x)):
            self.say("plant diverged: resetting on the ground", "critical")
            self.x[:] = 0.0
            self.cs[0] = 1.0
        for text in self.cmdr.take_events():
            self.say(text, "warning" if "failsafe" in text or "refused" in text else "info")
        if self.cmdr.armed != was_armed or self.cmdr.mode is not was_mode:
            self.send_all(self.msg_heartbeat())
        self._telemetry(t)
        self._log_truth(t)
        self.k += 1

    def _rest(self, yc: np.ndarray, w0: float) -> None:
        anchor = self.source is RefSource.ANCHOR
        self.ap.reset(self.p_meas, self.eul_meas, yc if not anchor else np.zeros(3),
                      rotors_spinning=False,
                      c_init=None if anchor else self.rover_est.c.copy(), w_init=w0)
        rel = self.ap.chi[RHO1:RHO1 + 3]
        self.off[:] = 0.0
        self.off[0:3] = rel

    def _switch_source(self, source: RefSource, r_meas) -> None:
        if source is self.source:
            return
        c_before, y_before, n_before = self._rover_before
        if source is RefSource.ROVER and (r_meas is None or n_before < 2):
            return
        if source is RefSource.ROVER:
            # the rover estimate at the previous tick, like the EHGO state it joins
            self._rebase(c_before, y_before)
        else:
            self._rebase(np.zeros((4, 3)), np.zeros(3))
        self.source = source

    def _rebase(self, c_new: np.ndarray, y_prev: np.ndarray) -> None:
        """A new reference system for the EHGO (ehgo.rebase), with the offset shifted
        by the difference, so that the reference in the world does not jump: the offset
        filter then takes the drone to the new reference at its speed limits."""
        c_new = np.array(c_new, float)
        c_old = self.ap.chi[PC1:PC1 + 12].reshape(4, 3).copy()
        self._k_switch = self.k
        self.ap.rebase(c_new, np.array(y_prev, float))
        if self.fusion.active:
            self.fusion.resync(self.ap.chi, self.k - 1)
        for j in range(3):
            self.off[3 * j:3 * j + 3] += c_old[j] - c_new[j]

    def _fuse_late(self) -> None:
        """This tick's motion capture (of the drone, or of the rover it tracks) has not
        arrived: it is LATE_ENTER_S late or more. The samples that have are fused at
        their own ticks, and blocks 1 and 3 of the estimate are predicted from there
        to now (fusion.DelayedFusion)."""
        fz, dt = self.fusion, self.dt
        if self.mocap_gap_ticks > 0:
            fz.reseat_pending = True        # a gap ended with late samples
            self.mocap_gap_ticks = 0
            self._dr = None
        k_to = min(self.k - 1, int(math.floor(self.mocap.last.t_s / dt + 1e-9)))
        if self.source is RefSource.ROVER and self.rover_meas.last is not None:
            k_to = min(k_to, int(math.floor(self.rover_meas.last.t_s / dt + 1e-9)))
        moved = fz.catch_up(self._sample_at, k_to, self.ap.model.mats, dt)
        if moved is not None:
            self._note_reseat(moved)
        self.ap.chi[BLOCK13] = fz.predict(self.k, self.ap.model.mats)[BLOCK13]
        self.p_meas = self.ap.p_hat().copy()      # only the first-order hold's memory
        self.late_ticks += 1
        if self.late_ticks == 1 or self.late_ticks % 6000 == 0:
            self.say(f"motion capture late (drone {1000 * self.mocap.age(self.t):.0f} ms, rover "
                     f"{1000 * self.rover_meas.age(self.t):.0f} ms): fused at its own time, "
                     f"estimate predicted to now", "notice")

    def _sample_at(self, j: int):
        """The measurements of tick j as they are known now: the drone's, and the
        reference's (the rover's, interpolated; None where its track has nothing, for
        the fusion's own prediction; zero for the anchor)."""
        tj = j * self.dt
        p = self.mocap.at(tj)
        if p is None:
            return None
        if self.source is not RefSource.ROVER:
            return p, np.zeros(3)
        return p, self.rover_meas.at(tj)

    def _leave_late(self) -> None:
        """Samples are current again: the horizon is brought up to the last tick and
        the estimate taken from it (no prediction left), then the tick runs normally."""
        fz = self.fusion
        fz.catch_up(self._sample_at, self.k - 1, self.ap.model.mats, self.dt)
        if fz.k == self.k - 1:
            self.ap.chi[BLOCK13] = fz.z[BLOCK13]
            self.ap.mem[MEM_P:MEM_P + 3] = fz.p
            self.ap.mem[MEM_YC:MEM_YC + 3] = fz.p_c
        if self.source is RefSource.ROVER and self.rover_est.n_samples >= 2:
            # the standalone rover estimate was the EHGO's block 3: it goes on from it
            # (into a rover gap, its prediction then matches the block's)
            self.rover_est.restart(self.ap.chi[PC1:PC1 + 12].reshape(4, 3))
        fz.active = False

    def _dead_reckon(self) -> np.ndarray:
        """Where the drone is at this tick, dead-reckoned through a motion-capture gap:
        from the estimate when the gap began, integrating the IMU's acceleration (as
        PX4's EKF propagates on the IMU alone). Fed to the observer as its measurement,
        this keeps the innovation near zero while the estimate follows the real motion.
        The model's acceleration instead (u_rho plus sigma_rho, (30)) let the model's
        error in a blind descent integrate twice: the drone hit the ground at 2.8-5.4
        m/s (measured); a constant velocity was worse (the disturbance estimate learned
        to cancel the commanded acceleration)."""
        if self._dr is None:
            c = self.ap.chi
            self._dr = (self.ap.p_hat().copy(), c[RHO2:RHO2 + 3] + c[PC2:PC2 + 3])
        p, v = self._dr
        a, dt = self.acc_meas, self.dt
        p += v * dt + 0.5 * a * dt * dt
        v += a * dt
        return p.copy()

    def _reseat(self, p_now: np.ndarray) -> None:
        """Motion capture is back after a gap flown on the observer's prediction.
        The difference between the prediction and the sample is real (the drone
        drifted), but fed to the high-gain observer as one step it peaks: a 2 cm step
        estimates a disturbance of hundreds of m/s^2 and the drone is kicked by a metre
        (measured). The estimate is moved onto the sample instead (with the
        first-order hold's previous sample, so the innovation is that of one normal
        tick), and the controller sees the drift as a position error, which (51)
        bounds."""
        delta = p_now - self._dead_reckon()
        self._dr = None
        self.ap.reseat(delta)
        self._note_reseat(delta)

    def _note_reseat(self, delta: np.ndarray) -> None:
        self.mocap_reseats += 1
        if self.mocap_reseats <= 5 or self.mocap_reseats % 100 == 0:
            self.say(f"motion capture back after {self.mocap_gap_ticks * self.dt:.2f} s: "
                     f"estimate moved {100 * float(np.linalg.norm(delta)):.1f} cm onto it",
                     "notice")

    def _reacquire_rover(self, t: float) -> None:
        """The rover's samples are back after a gap bridged by prediction. Where the
        rover really is now differs from the prediction by a step, which the high-gain
        rover block (lightly damped, PAPER_NOTES item 8) would turn into a jerk estimate
        of hundreds of m/s^3, kicking the drone. Instead the estimate restarts from the
        samples, as at the first contact: position and velocity at the previous tick
        from the newest samples, the acceleration it had when the gap began, no jerk. If the drone is tracking the
        rover, the EHGO is rebased onto it (a change of coordinates, no kick)."""
        tp, w = t - self.dt, 0.05
        # from the samples at their own time (the newest, and 50 ms before it), then
        # on to the previous tick at that velocity: after a stall the first samples
        # back are a burst from the past, and the track's own two-sample extrapolation
        # over that age put the restart centimetres off (a kick of metres, measured)
        last = self.rover_meas.last
        p1 = last.p.copy()
        p0 = self.rover_meas.at(last.t_s - w)
        c = np.zeros((4, 3))
        c[1] = (p1 - p0) / w if p0 is not None else self._rover_c_at_gap[1]
        c[0] = p1 + c[1] * (tp - last.t_s)
        c[2] = self._rover_c_at_gap[2]
        self.rover_est.restart(c)
        self.rover_reacquired += 1
        if self.rover_reacquired <= 5 or self.rover_reacquired % 100 == 0:
            self.say(f"rover track back after {self.rover_gap_ticks * self.dt:.2f} s: rover "
                     f"estimate restarted ({self.rover_reacquired} times)", "notice")

    def _apply_params(self) -> None:
        self._params_version = self.params.version
        self.model = make_model(self.cfg.vehicle, self.params.gains())
        self.ap.set_model(self.model)
        self.rover_est.mats = self.model.mats
        self.cmdr.settings = self.params.settings()
        self.cmdr.guidance = self.params.guidance()
        self.mocap.delay_s = self.rover_meas.delay_s = self.cmdr.settings.mocap_delay_s

    # ------------------------------------------------------------------ world side
    def _drain_zenoh(self) -> None:
        for key, _, data in self.inbox.drain():
            if key == "rover_truth":
                try:
                    s = decode_truth(data)
                except DecodeError:
                    self.zenoh_decode_errors += 1
                    continue
                self.rover_prm[:] = [s.p_ned_m[0], s.p_ned_m[1], s.v_ned_mps[0],
                                     s.v_ned_mps[1], self.t]
                if self.rover_truth_z != s.p_ned_m[2]:
                    self.rover_truth_z = s.p_ned_m[2]
                    self.plant.pp[12] = s.p_ned_m[2]

    def _world_outputs(self, t: float) -> None:
        t_us = int(t * 1e6)
        if self.k % self.mocap_every == 0:
            self.emulator.capture(t, self.x[0:3], self.x[6:9])
        try:
            for pose in self.emulator.due(t):
                self.pub_mocap.put(encode_pose(pose))
            self.pub_truth.put(encode_truth(TruthState(t_us, tuple(self.x[0:3]),
                                                       tuple(self.x[3:6]))))
        except Exception:
            pass

    def _log_truth(self, t: float) -> None:
        x = self.x
        self.truth_f.write(f"{t:.3f}," + ",".join(f"{v:.6g}" for v in x) +
                           f",{int(self.cs[0])},{self.cmdr.mode.px4_name},{int(self.cmdr.armed)}\n")

    # ------------------------------------------------------------------ MAVLink in
    def handle(self, msg, link: UdpLink, addr) -> None:
        try:
            self._handle(msg, link, addr)
        except Exception as e:      # a bad message never takes the vehicle down
            self.say(f"rejected {msg.get_type()}: {type(e).__name__}: {e}"[:200], "warning")

    def _ours(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        return ts in (0, self.cfg.system_id)

    def _handle(self, msg, link, addr) -> None:
        typ = msg.get_type()
        t = self.t
        if typ == "HEARTBEAT":
            if msg.type == M.MAV_TYPE_GCS:
                self.gcs_last = t
        elif typ in ("ODOMETRY", "ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE"):
            self._mocap_in(msg)
        elif typ == "LANDING_TARGET":
            if msg.position_valid == 1 and msg.frame == M.MAV_FRAME_LOCAL_NED:
                p = np.array([msg.x, msg.y, msg.z], float)
                if np.all(np.isfinite(p)) and np.all(np.abs(p) < 1e4):
                    tc = msg.time_usec / 1e6 if msg.time_usec else None
                    now = self.now_vehicle_s()
                    est = self.rover_est.c[0] if self.rover_est.n_samples >= 2 else None
                    moving = est is not None and float(np.linalg.norm(self.rover_est.c[1])) > 0.02
                    if self._frozen("rover", self.rover_meas, p, moving):
                        return
                    verdict = self._gated("rover", self.rover_meas, self.rover_gate, p, tc,
                                          now, est)
                    if verdict == "reject":
                        return
                    if verdict == "reopen":      # restart the rover estimate from them
                        self.rover_gap_ticks = max(self.rover_gap_ticks, REACQUIRE_GAP_TICKS)
                        self._rover_gap_since = -math.inf
                    self.rover_meas.add(tc, now, p)
                else:
                    self.mocap_rejected += 1
        elif typ in ("COMMAND_LONG", "COMMAND_INT"):
            if self._ours(msg):
                self._command(msg, link, addr)
        elif typ == "PARAM_REQUEST_LIST":
            if self._ours(msg):
                for i, name in enumerate(self.params.names):
                    link.send(self.msg_param_value(name, i), addr)
        elif typ == "PARAM_REQUEST_READ":
            if self._ours(msg):
                self._param_read(msg, link, addr)
        elif typ == "PARAM_SET":
            if self._ours(msg):
                self._param_set(msg, link, addr)
        elif typ.startswith("MISSION_"):
            if self._ours(msg):
                self._mission_msg(msg, link, addr)
        elif typ == "TIMESYNC":
            if msg.tc1 == 0:
                link.send(M.MAVLink_timesync_message(int(time.time() * 1e9), msg.ts1), addr)
        elif typ == "SET_MESSAGE_INTERVAL":
            pass
        elif typ == "FILE_TRANSFER_PROTOCOL":
            if msg.target_system in (0, self.cfg.system_id):
                reply = ftp_reply(bytes(msg.payload))
                if reply is not None:
                    link.send(M.MAVLink_file_transfer_protocol_message(
                        0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)), addr)

    def _mocap_in(self, msg) -> None:
        typ = msg.get_type()
        if typ == "ODOMETRY":
            if msg.frame_id not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
                self.mocap_rejected += 1
                return
        p = np.array([msg.x, msg.y, msg.z], float)
        if not np.all(np.isfinite(p)) or np.any(np.abs(p) > 1e4):
            self.mocap_rejected += 1
            return
        t_cap = {"ODOMETRY": "time_usec", "ATT_POS_MOCAP": "time_usec",
                 "VISION_POSITION_ESTIMATE": "usec"}[typ]
        tc = getattr(msg, t_cap, 0)
        now = self.now_vehicle_s()
        if self._frozen("motion capture", self.mocap, p, self.cmdr.in_air):
            return
        if self.cmdr.armed and self._gated("motion capture", self.mocap, self.mocap_gate, p,
                                           tc / 1e6 if tc else None, now,
                                           self.ap.p_hat()) == "reject":
            return
        if tc and len(self.mocap_latency) < 200000:
            # capture (our own world's clock) to arrival, and to the tick that uses it
            self.mocap_latency.append((now - tc / 1e6, self.k * self.dt - tc / 1e6))
        self.mocap.add(tc / 1e6 if tc else None, now, p)

    def _frozen(self, what: str, track: SampledTrack, p: np.ndarray, moving: bool) -> bool:
        """A frozen tracker repeats the same pose with fresh timestamps; a real one
        never repeats to the last bit a body that moves (the drone in flight, the
        rover at speed). Such a sample is dropped: stale data is a gap (flown on the
        prediction, then reseated), not a body that stopped dead. Even the first
        repeat is: one 10 ms standstill in the samples reads as a 50 m/s^2
        deceleration to the high-gain observer (it kicked the drone by 0.5-0.9 m, and
        a frozen rover by metres). Returns True to drop."""
        last = track.last
        if not (moving and last is not None and np.array_equal(p, last.p)):
            self.frozen_runs[what] = 0
            return False
        self.frozen_runs[what] += 1
        if self.frozen_runs[what] == 1:
            self.mocap_frozen += 1
            if self.mocap_frozen <= 5 or self.mocap_frozen % 100 == 0:
                self.say(f"{what} frozen (the same pose repeated): ignored", "warning")
        return True

    def _gated(self, what: str, track: SampledTrack, gate: JumpGate, p: np.ndarray,
               t_capture_s: float | None, now: float, estimate: np.ndarray | None) -> str:
        """The jump gate of one sample stream: 'ok', 'reject' (counted, the first of a
        run reported) or 'reopen' (the track forgotten, so it restarts from the new
        samples). Where the stream has no recent samples around the sample's time (a
        gap, or a timestamp from elsewhere) the reference is the estimate, with a
        coarser limit."""
        limit = self.cmdr.settings.max_position_jump_m
        ref = track.expected(t_capture_s, now)
        if ref is None:
            ref, limit = estimate, max(1.0, 5.0 * limit)
        jump = 0.0 if ref is None else float(np.linalg.norm(p - ref))
        verdict = gate.check(jump, limit)
        if verdict.startswith("reject"):
            self.mocap_rejected += 1
            if verdict == "reject_first":
                self.say(f"{what} sample rejected: {jump:.2f} m from the stream", "warning")
            return "reject"
        if verdict == "reopen":
            self.say(f"{what} accepted again after {gate.run_max} rejected samples "
                     f"({jump:.2f} m off): estimate restarted on it", "warning")
            track.clear()
        return verdict

    # ------------------------------------------------------------------ commands
    def _ack(self, link, addr, msg, result: MavResult, text: str = "") -> None:
        # the reason first, so a client that stops reading at the ACK has it already
        if text and result is not MavResult.ACCEPTED:
            self.say(text, "warning")
        link.send(M.MAVLink_command_ack_message(msg.command, int(result), 0, 0,
                                                msg.get_srcSystem(), msg.get_srcComponent()),
                  addr)

    def _command(self, msg, link, addr) -> None:
        c = msg.command
        is_int = msg.get_type() == "COMMAND_INT"
        p = command_params(msg)
        inp = self._inputs if hasattr(self, "_inputs") else None
        if inp is None:
            self._ack(link, addr, msg, MavResult.TEMPORARILY_REJECTED, "vehicle starting")
            return
        fin = [math.isfinite(v) for v in p]
        res, text = MavResult.UNSUPPORTED, f"command {c} is not supported"
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if not fin[0] or p[0] not in (0.0, 1.0):
                res, text = MavResult.DENIED, "arm/disarm: param1 must be 0 or 1"
            else:
                res, text = self.cmdr.cmd_arm(inp, p[0] == 1.0, force=fin[1] and int(p[1]) == 21196)
        elif c == M.MAV_CMD_NAV_TAKEOFF:
            h = None
            # PX4: param7 is the altitude AMSL (NaN: MIS_TAKEOFF_ALT above where it is);
            # as a climb from the current height
            if fin[6] and not is_int:
                h = p[6] - self.cfg.origin.alt_m + inp.p_ned[2]
            elif is_int and fin[6]:
                h = (p[6] if msg.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
                     else p[6] - self.cfg.origin.alt_m) + inp.p_ned[2]
            res, text = self.cmdr.cmd_takeoff(inp, h)
        elif c == M.MAV_CMD_NAV_LAND:
            res, text = self.cmdr.cmd_land(inp, on_rover=fin[1] and int(p[1]) == 2)
        elif c == M.MAV_CMD_DO_SET_MODE:
            if not fin[0] or not (int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                res, text = MavResult.DENIED, "set mode: only PX4 custom modes (param1 = 1)"
            else:
                try:
                    mode = FlightMode.from_main_sub(int(p[1]) if fin[1] else 0,
                                                    int(p[2]) if fin[2] else 0)
                    res, text = self.cmdr.cmd_set_mode(inp, mode)
                except ValueError as e:
                    res, text = MavResult.DENIED, str(e)
        elif c == M.MAV_CMD_DO_REPOSITION:
            target = self._reposition_target(msg, p, is_int, inp)
            if target is None:
                res, text = MavResult.DENIED, "reposition: invalid or missing position"
            else:
                res, text = self.cmdr.cmd_reposition(inp, target)
        elif c == M.MAV_CMD_DO_FOLLOW:
            res, text = self.cmdr.cmd_follow(inp, p[1] if fin[1] else None)
        elif c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            res, text = self.cmdr.cmd_set_mode(inp, FlightMode.AUTO_RTL)
        elif c == M.MAV_CMD_MISSION_START:
            res, text = self.cmdr.cmd_set_mode(inp, FlightMode.AUTO_MISSION)
        elif c == M.MAV_CMD_DO_PAUSE_CONTINUE:
            res, text = self.cmdr.cmd_set_mode(inp, FlightMode.AUTO_LOITER if p[0] == 0
                                               else FlightMode.AUTO_MISSION)
        elif c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            res, text = self._set_interval(p)
        elif c == M.MAV_CMD_REQUEST_MESSAGE:
            res, text = self._request_message(p, link, addr)
        elif c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            link.send(self.msg_autopilot_version(), addr)
            res, text = MavResult.ACCEPTED, ""
        elif c == M.MAV_CMD_GET_HOME_POSITION:
            link.send(self.msg_home(), addr)
            res, text = MavResult.ACCEPTED, ""
        elif c == M.MAV_CMD_PREFLIGHT_STORAGE:
            res, text = self._storage(p)
        elif c == M.MAV_CMD_INJECT_FAILURE:
            res, text = self._inject_failure(p)
        if res is MavResult.UNSUPPORTED and c != M.MAV_CMD_REQUEST_MESSAGE:
            text = text or f"command {c} is not supported"
        self._ack(link, addr, msg, res, text)

    def _inject_failure(self, p):
        """MAV_CMD_INJECT_FAILURE on the world side (failures.py): this drone's motion
        capture or one of its rotors."""
        from sitl_vehicle.world.failures import UNIT_MOTOR, UNIT_VIO, inject_mocap, inject_motor
        if not self.cmdr.settings.failure_injection:
            return MavResult.DENIED, "failure injection is off: set SYS_FAILURE_EN to 1"
        if p[0] == UNIT_VIO:
            faults, res, text = inject_mocap(self.emulator.faults, self.cfg.mocap, self.t, p)
            if res is MavResult.ACCEPTED:
                self.emulator.faults = faults
        elif p[0] == UNIT_MOTOR:
            eff, res, text = inject_motor(self.plant.dist[27:33], p)
            if res is MavResult.ACCEPTED:
                self.plant.dist[27:33] = eff
        else:
            return MavResult.UNSUPPORTED, (f"inject failure: unit {p[0]:g} not simulated "
                                           "(6 motion capture, 101 motor)")
        if res is MavResult.ACCEPTED:
            self.say(f"failure injected: {text}", "warning")
        return res, text

    def _reposition_target(self, msg, p, is_int, inp):
        cur = inp.p_ned
        if is_int and msg.frame in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED):
            x, y = msg.x / 1e4, msg.y / 1e4
            z = msg.z if math.isfinite(msg.z) else cur[2]
            tgt = np.array([x, y, z])
            return tgt + (cur if msg.frame == M.MAV_FRAME_LOCAL_OFFSET_NED else 0.0)
        lat, lon, alt = p[4], p[5], p[6]
        if is_int:
            lat, lon = msg.x / 1e7, msg.y / 1e7
        if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
            return None
        if not math.isfinite(alt):
            alt = self.cfg.origin.alt_m - cur[2]
        elif is_int and msg.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                      M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            alt = alt + self.cfg.origin.alt_m
        return global_to_local(self.cfg.origin, lat, lon, alt)

    def _set_interval(self, p):
        if not math.isfinite(p[0]) or int(p[0]) not in ID_TO_STREAM:
            return MavResult.DENIED, f"message interval: message {p[0]} not streamed here"
        name = ID_TO_STREAM[int(p[0])]
        us = p[1]
        if not math.isfinite(us):
            return MavResult.DENIED, "message interval: interval is not a number"
        if us == -1:
            self.streams[name] = None
        elif us == 0:
            r = self.cfg.rates[name]
            self.streams[name] = 1.0 / r if r > 0 else None
        elif us > 0:
            self.streams[name] = max(us / 1e6, 0.001)
        else:
            return MavResult.DENIED, "message interval: negative interval"
        self.next_send[name] = self.t
        return MavResult.ACCEPTED, ""

    def _request_message(self, p, link, addr):
        if not math.isfinite(p[0]):
            return MavResult.DENIED, "request message: id is not a number"
        mid = int(p[0])
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            link.send(self.msg_autopilot_version(), addr)
        elif mid in ID_TO_STREAM:
            m = self._stream_msg(ID_TO_STREAM[mid])
            if m is None:
                return MavResult.TEMPORARILY_REJECTED, ""
            for one in (m if isinstance(m, list) else [m]):
                link.send(one, addr)
        else:
            return MavResult.UNSUPPORTED, f"request message: {mid} not available"
        return MavResult.ACCEPTED, ""

    def _storage(self, p):
        try:
            if p[0] == 0:
                if not self.params_file.exists():
                    return MavResult.FAILED, f"no parameter file {self.params_file}"
                changed = self.params.load(self.params_file)
                self.say(f"parameters loaded from {self.params_file} ({len(changed)} changed)")
                return MavResult.ACCEPTED, ""
            if p[0] == 1:
                self.params.save(self.params_file)
                self.say(f"parameters saved to {self.params_file}")
                return MavResult.ACCEPTED, ""
        except (ParamError, OSError) as e:
            return MavResult.FAILED, f"parameter storage: {e}"
        return MavResult.DENIED, "storage: param1 must be 0 (load) or 1 (save)"

    # ------------------------------------------------------------------ parameters
    def msg_param_value(self, name: str, index: int | None = None):
        spec = BY_NAME[name]
        v = self.params.values[name]
        if spec.kind == INT:
            val, typ = pack_int_param(int(v)), M.MAV_PARAM_TYPE_INT32
        else:
            val, typ = float(v), M.MAV_PARAM_TYPE_REAL32
        idx = self.params.index(name) if index is None else index
        return M.MAVLink_param_value_message(name.encode(), val, typ, len(self.params.names), idx)

    def _param_id(self, raw) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", "replace")
        return raw.split("\x00", 1)[0].strip()

    def _param_read(self, msg, link, addr) -> None:
        name = self._param_id(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(self.params.names):
                link.send(self.msg_param_value(self.params.names[msg.param_index]), addr)
                return
            name = f"#{msg.param_index}"
        if name in BY_NAME:
            link.send(self.msg_param_value(name), addr)
        else:
            link.send(M.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                    name[:16].encode(), msg.param_index,
                                                    M.MAV_PARAM_ERROR_DOES_NOT_EXIST), addr)

    def _param_set(self, msg, link, addr) -> None:
        name = self._param_id(msg.param_id)
        if name not in BY_NAME:
            link.send(M.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                    name[:16].encode(), -1,
                                                    M.MAV_PARAM_ERROR_DOES_NOT_EXIST), addr)
            self.say(f"param set refused: unknown parameter {name!r}", "warning")
            return
        spec = BY_NAME[name]
        value = msg.param_value
        try:
            if spec.kind == INT:
                if msg.param_type != M.MAV_PARAM_TYPE_INT32 and msg.param_type != 0:
                    raise ParamError(f"{name} is INT32, got type {msg.param_type}")
                value = unpack_int_param(value) if msg.param_type == M.MAV_PARAM_TYPE_INT32 \
                    else value
            elif msg.param_type not in (M.MAV_PARAM_TYPE_REAL32, 0):
                raise ParamError(f"{name} is REAL32, got type {msg.param_type}")
            self.params.set(name, float(value))
            self._apply_params()          # in force for whatever comes next, not next tick
            self.say(f"param {name} = {self.params.values[name]:g}", "info")
        except ParamError as e:
            link.send(M.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                    name.encode(), self.params.index(name),
                                                    M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE), addr)
            self.say(f"param set refused: {e}", "warning")
        self.send_all(self.msg_param_value(name))

    # ------------------------------------------------------------------ missions
    def _mission_item_to_local(self, m) -> MissionItem:
        frame = m.frame
        cmd = m.command
        if cmd not in MISSION_COMMANDS:
            raise ValueError(f"mission command {cmd} not supported")
        is_int = m.get_type() == "MISSION_ITEM_INT"
        x, y, z = m.x, m.y, m.z
        p = None
        if frame in (M.MAV_FRAME_LOCAL_NED,):
            p = (x / 1e4, y / 1e4, z) if is_int else (x, y, z)
        elif frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                       M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            lat, lon = (x / 1e7, y / 1e7) if is_int else (x, y)
            alt = z + (self.cfg.origin.alt_m if frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                          M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
                       else 0.0)
            if lat == 0 and lon == 0:
                p = (math.nan, math.nan, -(alt - self.cfg.origin.alt_m))
            else:
                p = tuple(global_to_local(self.cfg.origin, lat, lon, alt))
        elif frame == M.MAV_FRAME_MISSION:
            p = None
        else:
            raise KeyError(f"frame {frame}")
        if p is not None and not all(math.isfinite(v) for v in p):
            if cmd in (16,):
                raise ValueError("waypoint without a position")
            p = None if cmd != 22 else (0.0, 0.0, p[2])
        if p is not None:
            lo, hi = self.cmdr.settings.fence_min_ned_m, self.cmdr.settings.fence_max_ned_m
            if cmd in (16, 19) and any(not lo[i] <= p[i] <= hi[i] for i in range(3)):
                raise ValueError("mission item outside the geofence")
        raw = (m.frame, m.command, m.current, m.autocontinue, m.param1, m.param2, m.param3,
               m.param4, int(x) if is_int else int(x * 1e7), int(y) if is_int else int(y * 1e7),
               m.z)
        return MissionItem(m.seq, cmd, p, float(m.param1), float(m.param2), frame, raw)

    def _mission_msg(self, msg, link, addr) -> None:
        typ = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mt = getattr(msg, "mission_type", 0)
        if mt != 0 and typ != "MISSION_ACK":
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_UNSUPPORTED, mt), addr)
            return
        if typ == "MISSION_COUNT":
            if msg.count == 0:
                self.cmdr.set_mission([])
                link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0), addr)
                return
            if msg.count > 500:
                link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_NO_SPACE, 0), addr)
                return
            self.upload = {"count": msg.count, "items": [], "addr": addr, "link": link,
                           "t": self.t, "src": src}
            link.send(M.MAVLink_mission_request_int_message(*src, 0, 0), addr)
        elif typ in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self.upload
            if up is None:
                return
            if msg.seq != len(up["items"]):
                link.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), 0), addr)
                return
            try:
                item = self._mission_item_to_local(msg)
            except KeyError:
                self.upload = None
                link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_UNSUPPORTED_FRAME, 0),
                          addr)
                self.say(f"mission refused: item {msg.seq} frame {msg.frame} unsupported",
                         "warning")
                return
            except ValueError as e:
                self.upload = None
                link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_UNSUPPORTED
                                                        if "command" in str(e)
                                                        else M.MAV_MISSION_DENIED, 0), addr)
                self.say(f"mission refused: item {msg.seq}: {e}", "warning")
                return
            up["items"].append(item)
            up["t"] = self.t
            if len(up["items"]) == up["count"]:
                self.cmdr.set_mission(up["items"])
                self.upload = None
                link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0), addr)
                self.say(f"mission uploaded: {len(self.cmdr.mission)} items", "info")
            else:
                link.send(M.MAVLink_mission_request_int_message(*src, len(up["items"]), 0), addr)
        elif typ == "MISSION_REQUEST_LIST":
            link.send(M.MAVLink_mission_count_message(*src, len(self.cmdr.mission), 0), addr)
        elif typ in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if 0 <= msg.seq < len(self.cmdr.mission):
                it = self.cmdr.mission[msg.seq]
                fr, cmd, cur, ac, p1, p2, p3, p4, x, y, z = it.raw
                link.send(M.MAVLink_mission_item_int_message(
                    *src, it.seq, fr, cmd, int(it.seq == self.cmdr.mission_seq), ac, p1, p2, p3,
                    p4, x, y, z, 0), addr)
            else:
                link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_INVALID_SEQUENCE, 0),
                          addr)
        elif typ == "MISSION_CLEAR_ALL":
            self.cmdr.set_mission([])
            link.send(M.MAVLink_mission_ack_message(*src, M.MAV_MISSION_ACCEPTED, 0), addr)
        elif typ == "MISSION_SET_CURRENT":
            if 0 <= msg.seq < max(1, len(self.cmdr.mission)):
                self.cmdr.mission_seq = msg.seq
                self.cmdr.mission_t0 = None
            self.send_all(self.msg_mission_current())

    # ------------------------------------------------------------------ MAVLink out
    def say(self, text: str, severity: str = "info") -> None:
        """STATUSTEXT to every link (and the console). Warnings are rate-limited to 10
        a second, so a flood of bad input cannot flood the ground station; what is
        held back is counted and reported once a second."""
        if severity == "warning":
            now = time.monotonic()
            if now - self._warn_window >= 1.0:
                if self._warn_suppressed:
                    n, self._warn_suppressed = self._warn_suppressed, 0
                    self._warn_window = now
                    self._warn_count = 0
                    self.say(f"{n} more warnings suppressed in the last second", "notice")
                self._warn_window, self._warn_count = now, 0
            self._warn_count += 1
            if self._warn_count > 10:
                self._warn_suppressed += 1
                return
        text = text[:200]
        print(f"[{self.t:8.2f}] {severity.upper()}: {text}", flush=True)
        if hasattr(self, "links"):
            sev = SEVERITY[severity]
            chunks = [text[i:i + 50] for i in range(0, len(text), 50)] or [""]
            sid = (self.k % 65535) + 1 if len(chunks) > 1 else 0
            for i, ch in enumerate(chunks):
                self.send_all(M.MAVLink_statustext_message(sev, ch.encode(), sid, i))

    def send_all(self, msg) -> None:
        for ln in self.links:
            if ln.name != "bridge" or ln.remotes:
                ln.send(msg)

    def _telemetry(self, t: float) -> None:
        for name, interval in self.streams.items():
            if interval is None or t + 1e-9 < self.next_send[name]:
                continue
            self.next_send[name] = t + interval
            m = self._stream_msg(name)
            if m is None:
                continue
            for one in (m if isinstance(m, list) else [m]):
                self.send_all(one)
        if self.cmdr.mission_reached:
            for seq in self.cmdr.mission_reached:
                self.send_all(M.MAVLink_mission_item_reached_message(seq))
            self.cmdr.mission_reached = []
            self.send_all(self.msg_mission_current())

    def _stream_msg(self, name: str):
        return getattr(self, f"msg_{name}")()

    def _time_ms(self) -> int:
        return int(self.t * 1000) & 0xFFFFFFFF

    def msg_heartbeat(self):
        c = self.cmdr
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | \
            M.MAV_MODE_FLAG_GUIDED_ENABLED
        if c.mode.value[0] == 4:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        if c.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_CRITICAL if c.failsafe else (
            M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_HEXAROTOR, M.MAV_AUTOPILOT_PX4, base,
                                           c.mode.custom_mode, status, 3)

    def _sensor_bits(self):
        S = M
        present = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL |
                   S.MAV_SYS_STATUS_SENSOR_3D_MAG | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE |
                   S.MAV_SYS_STATUS_SENSOR_GPS | S.MAV_SYS_STATUS_SENSOR_VISION_POSITION |
                   S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL |
                   S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION |
                   S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL |
                   S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL |
                   S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | S.MAV_SYS_STATUS_GEOFENCE |
                   S.MAV_SYS_STATUS_AHRS | S.MAV_SYS_STATUS_SENSOR_BATTERY |
                   S.MAV_SYS_STATUS_PREARM_CHECK)
        health = present
        inp = getattr(self, "_inputs", None)
        mocap_ok = inp is not None and inp.mocap_age_s <= self.cmdr.settings.mocap_timeout_s
        if not mocap_ok:
            # the global position is motion capture on the origin: no mocap, no GPS either
            health &= ~(S.MAV_SYS_STATUS_SENSOR_VISION_POSITION | S.MAV_SYS_STATUS_SENSOR_GPS)
        if inp is None or self.cmdr.prearm_failures(inp):
            health &= ~S.MAV_SYS_STATUS_PREARM_CHECK
        if self.cmdr.fence_breached:
            health &= ~S.MAV_SYS_STATUS_GEOFENCE
        return present, health

    def msg_sys_status(self):
        present, health = self._sensor_bits()
        v_mv, i_ca, pct = self._battery()
        drop = 0
        return M.MAVLink_sys_status_message(present, present, health, 250, v_mv, i_ca, pct, drop,
                                            sum(ln.rx_errors for ln in self.links),
                                            self.mocap_rejected & 0xFFFF, self.overruns & 0xFFFF,
                                            0, 0)

    def _battery(self):
        # 4S 5000 mAh: energy drawn in proportion to the rotor power, C_T w^3
        ws = self.x[12:18]
        p_w = float(np.sum(ws ** 3)) * 1.2e-7
        self.battery_j += p_w * self.dt
        cap_j = 5.0 * 3600 * 14.8
        frac = max(0.0, 1.0 - self.battery_j / cap_j)
        v = 13.6 + 3.2 * frac
        return int(v * 1000), int(p_w / v * 100), int(round(100 * frac))

    def msg_battery_status(self):
        v_mv, i_ca, pct = self._battery()
        cells = [v_mv // 4] * 4 + [65535] * 6
        return M.MAVLink_battery_status_message(0, M.MAV_BATTERY_FUNCTION_ALL,
                                                M.MAV_BATTERY_TYPE_LIPO, 2500, cells, i_ca,
                                                int(self.battery_j / 14.8 / 3.6), -1, pct)

    def msg_extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, int(self.cmdr.landed))

    def _est(self):
        p = self.ap.p_hat()
        v = self.ap.chi[RHO2:RHO2 + 3] + self.ap.chi[PC2:PC2 + 3]
        return p, v

    def msg_attitude(self):
        e = self.eul_meas
        om = self.x[9:12]
        return M.MAVLink_attitude_message(self._time_ms(), e[0], e[1], e[2], om[0], om[1], om[2])

    def msg_attitude_quaternion(self):
        q = euler_to_quaternion(self.eul_meas)
        om = self.x[9:12]
        return M.MAVLink_attitude_quaternion_message(self._time_ms(), *map(float, q), om[0],
                                                     om[1], om[2], (0, 0, 0, 0))

    def msg_local_position_ned(self):
        p, v = self._est()
        return M.MAVLink_local_position_ned_message(self._time_ms(), *map(float, p),
                                                    *map(float, v))

    def msg_global_position_int(self):
        p, v = self._est()
        lat, lon, alt = local_to_global(self.cfg.origin, p)
        hdg = int(round(math.degrees(self.eul_meas[2]) % 360 * 100)) % 36000
        return M.MAVLink_global_position_int_message(
            self._time_ms(), int(lat * 1e7), int(lon * 1e7), _i32(alt * 1000), _i32(-p[2] * 1000),
            _i16(v[0] * 100), _i16(v[1] * 100), _i16(v[2] * 100), hdg)

    def msg_home(self):
        o = self.cfg.origin
        return M.MAVLink_home_position_message(int(o.lat_deg * 1e7), int(o.lon_deg * 1e7),
                                               int(o.alt_m * 1000), 0.0, 0.0, 0.0,
                                               (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0,
                                               int(self.t * 1e6))

    msg_home_position = msg_home

    def msg_system_time(self):
        return M.MAVLink_system_time_message(int(time.time() * 1e6), self._time_ms())

    def msg_vfr_hud(self):
        p, v = self._est()
        thr = int(100 * np.mean(self.x[12:18]) / self.cfg.vehicle.motor_speed_max_radps)
        hdg = int(math.degrees(self.eul_meas[2]) % 360)
        return M.MAVLink_vfr_hud_message(0.0, float(np.hypot(v[0], v[1])), hdg, thr,
                                         float(self.cfg.origin.alt_m - p[2]), float(-v[2]))

    def msg_mission_current(self):
        n = len(self.cmdr.mission)
        state = (M.MISSION_STATE_NO_MISSION if n == 0 else
                 M.MISSION_STATE_ACTIVE if self.cmdr.mode is FlightMode.AUTO_MISSION else
                 M.MISSION_STATE_COMPLETE if self.cmdr.mission_seq >= n else
                 M.MISSION_STATE_NOT_STARTED)
        return M.MAVLink_mission_current_message(min(self.cmdr.mission_seq, max(n - 1, 0)), n,
                                                 state, int(self.cmdr.mode is
                                                            FlightMode.AUTO_MISSION))

    def msg_ehgo(self):
        """The EHGO's own estimates as DEBUG_VECT and NAMED_VALUE_FLOAT (README)."""
        c = self.ap.chi
        us = int(self.t * 1e6)
        out = [M.MAVLink_debug_vect_message(b"SIG_RHO", us, *map(float, c[SIG_RHO:SIG_RHO + 3])),
               M.MAVLink_debug_vect_message(b"VSIG_XI", us, *map(float, c[VARSIGMA:VARSIGMA + 3])),
               M.MAVLink_debug_vect_message(b"ROV_VEL", us, *map(float, c[PC2:PC2 + 3])),
               M.MAVLink_debug_vect_message(b"ROV_ACC", us, *map(float, c[PC3:PC3 + 3])),
               M.MAVLink_debug_vect_message(b"ROV_JERK", us, *map(float, c[SIG_PC:SIG_PC + 3]))]
        inp = getattr(self, "_inputs", None)
        ms = self._time_ms()
        resid = float(np.linalg.norm(self.p_meas - self.ap.p_hat()))
        out.append(M.MAVLink_named_value_float_message(ms, b"EHGO_RES", resid))
        out.append(M.MAVLink_named_value_float_message(ms, b"EHGO_SAT", float(self.ap.diag[16])))
        if inp is not None:
            out.append(M.MAVLink_named_value_float_message(
                ms, b"MOCAP_AGE", float(min(inp.mocap_age_s, 1e6))))
            out.append(M.MAVLink_named_value_float_message(
                ms, b"ROVER_AGE", float(min(inp.rover_age_s, 1e6))))
        out.append(M.MAVLink_named_value_float_message(ms, b"MOCAP_REJ", float(self.mocap_rejected)))
        out.append(M.MAVLink_named_value_float_message(ms, b"ZENOH_BAD",
                                                       float(self.zenoh_decode_errors)))
        if self.cfg.signing_key is not None:
            counts = [ln.signing_counts() for ln in self.links]
            out.append(M.MAVLink_named_value_float_message(
                ms, b"SIGN_OK", float(sum(c["good"] for c in counts))))
            out.append(M.MAVLink_named_value_float_message(
                ms, b"SIGN_REJ", float(sum(c["bad"] + c["rejected"] for c in counts))))
        return out

    def msg_autopilot_version(self):
        caps = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT |
                M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 |
                M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
        ver = (1 << 24) | (15 << 16) | (0 << 8) | 255     # reported as PX4 1.15.0 release
        return M.MAVLink_autopilot_version_message(caps, ver, ver, 0, 0, bytes(8), bytes(8),
                                                   bytes(8), 0x26AC, 0x0011,
                                                   0xE46F00 + self.cfg.system_id)


def main_drone(args) -> int:
    from sitl_vehicle.config import ConfigError, load_drone_sitl
    try:
        cfg = load_drone_sitl(args.config, args.set)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        v = DroneVehicle(cfg, speed=args.speed, log_dir=args.log_dir, seed=args.seed,
                         params_file=args.params, run_for_s=args.duration)
    except Exception as e:
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    try:
        return v.run()
    except OSError as e:
        print(f"error: {e} (is another sitl-vehicle using the same ports?)", file=sys.stderr)
        return 1
