"""The flight core: everything the simulated Pixhawk computes between its inputs and
its outputs, pure and clocked from outside.

Inputs, between ticks: motion-capture samples of the drone and of the rover with
their capture and receive times (``mocap_in``, ``rover_in``), ground-station
heartbeats, commands, missions and parameters. Each tick (``step``): the attitude
estimate and the IMU's acceleration; out come the rotor commands. In between it holds
the motion-capture tracks and their jump gates, frozen-pose detection, late-sample
fusion (fusion.DelayedFusion), dead reckoning through gaps, the rover estimate, the
Commander (modes, failsafes, land detector), the EHGO (29)-(32) and the controller
(33)-(36). No sockets, no wall clock, no environment: what it has to say comes back
as values (``take_events``). The lockstep runner (lockstep/sim.py) and the drone
process (processes/drone.py) run this same class; recording.py records what a core
was fed and feeds it to another, to show that they do, to the last bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_vehicle.config import VehicleParams
from sitl_vehicle.core.adapt import AdaptiveObserver, NoiseMeter
from sitl_vehicle.core.autopilot import (D_URHO1, MEM_P, MEM_PSI, MEM_PSI_DOT, MEM_URHO, MEM_YC,
                                         Autopilot, make_model)
from sitl_vehicle.core.commander import Commander, Inputs, MissionItem
from sitl_vehicle.core.ehgo import PC1, PC2, RHO1, RHO2
from sitl_vehicle.core.envelope import EnvelopeWatch, LoopMonitor, RoverMotion
from sitl_vehicle.core.fusion import BLOCK13, DelayedFusion
from sitl_vehicle.core.geometry import hypot_xy, norm, wrap_pi
from sitl_vehicle.core.guidance import reference_step
from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult, Motors, RefSource
from sitl_vehicle.core.offboard import (YAW_SNAP_RAD, Setpoint, tracking_filter_step,
                                        yaw_reference_step)
from sitl_vehicle.core.rover_track import RoverTrack
from sitl_vehicle.core.tracks import JumpGate, SampledTrack, StaleRun
from sitl_vehicle.core.verdicts import SampleVerdicts
from sitl_vehicle.params import ParamStore

# Drone samples older than this at a tick are fused at their own time and the estimate
# predicted to now (fusion.DelayedFusion); back to plain interpolation below LATE_LEAVE_S.
# Older than LATE_MAX_S is a gap (flown on the prediction, reseated after), or than
# EHGO_EV_DELAY and LATE_MARGIN_S if that is more: with 150 ms known and 150 the limit,
# a sample one tick late was stale, half were dropped and the drone crashed (measured).
LATE_ENTER_S, LATE_LEAVE_S, LATE_MAX_S, LATE_MARGIN_S = 0.025, 0.015, 0.15, 0.05
# An upward acceleration past this (NED z, m/s^2) in one tick is a touchdown's impact:
# a descent stops within a tick on contact (0.1 m/s in 10 ms is 10 m/s^2), while the
# reference filter asks at most MPC_ACC_UP_MAX-like 2 m/s^2 and the IMU's noise is 0.05.
IMPACT_MPS2 = 5.0


@dataclass(frozen=True)
class CoreSetup:
    """What builds a flight core: the same values give the same core."""
    vehicle: VehicleParams
    param_values: dict            # ParamStore.values
    control_hz: int
    initial_position_ned_m: tuple
    airborne: bool = False        # start armed and hovering in AUTO.LOITER


class FlightCore(AdaptiveObserver, EnvelopeWatch, SampleVerdicts):
    def __init__(self, setup: CoreSetup, params: ParamStore):
        self.setup = setup
        self.vehicle = setup.vehicle
        self.params = params
        for name, value in setup.param_values.items():
            if params.values.get(name) != value:
                params.set(name, value)
        self._params_version = params.version
        self.dt = 1.0 / setup.control_hz
        self.noise = {"drone": NoiseMeter(), "rover": NoiseMeter()}
        self.monitor, self.rover_motion = LoopMonitor(self.dt), RoverMotion(self.dt)
        self._restarts_seen = 0
        self.eps_sched: EpsSchedule | None = None
        self.gamma_soft_until = -1.0      # the loop monitor's softened gamma (adapt.py)
        self.model = self._make_model()
        self.autopilot = Autopilot(self.model)
        self.rover = RoverTrack(self.model.mats, self.dt)
        self.rover_est = self.rover.est
        self.commander = Commander(params.settings(), params.guidance())
        self.offset = np.zeros(12)
        self.yaw_ref = np.zeros(2)      # the heading reference psi_r and its rate
        self.source = RefSource.ANCHOR
        self.mocap, self.rover_meas = SampledTrack(), SampledTrack()
        self._set_delay()
        self.mocap_gate, self.rover_gate = JumpGate(), JumpGate()
        self.stale_runs = {w: StaleRun(w) for w in ("motion capture", "rover")}
        self.fusion = DelayedFusion()
        self.counts = dict(rejected=0, stale=0, frozen=0, reseats=0, rover_reacquired=0, late_ticks=0)
        self.frozen_runs = {"motion capture": 0, "rover": 0}
        self.mocap_gap_ticks = 0
        self.dead_reckoning = None              # dead reckoning through a gap: (position, velocity)
        self.autopilot_started = False
        self.gcs_last: float | None = None
        self.tick, self.t = 0, 0.0
        self.p_meas = np.array(setup.initial_position_ned_m, float)
        self.eul_meas, self.acc_meas = np.zeros(3), np.zeros(3)
        self.w_des = np.zeros(6)
        self.r_meas = np.full(3, np.nan)      # the reference's measurement of the last tick
        self.inputs: Inputs | None = None
        self.guidance = None                 # the Commander's Guidance of the last tick
        self.events: list[tuple[str, str]] = []
        self.recorder = None                 # recording.Recorder, if recording
        self._airborne_pending = setup.airborne
        if setup.airborne:
            c = self.commander
            c.armed, c.landed, c.mode = True, LandedState.IN_AIR, FlightMode.AUTO_LOITER
            c.hold_ned = self.p_meas.copy()
            self.offset[0:3] = self.p_meas

    # ------------------------------------------------------------------ events
    def _event(self, severity: str, text: str) -> None:
        self.events.append((severity, text))

    def take_events(self) -> list[tuple[str, str]]:
        """(severity, text) of what happened since the last call, the Commander's too."""
        if not self.events and not self.commander.events:
            return []
        for text in self.commander.take_events():
            warn = text.startswith("warning: ")       # the Commander's mark: the severity
            sev = "warning" if warn or "failsafe" in text or "refused" in text else "info"
            self.events.append((sev, text[len("warning: "):] if warn else text))
        ev, self.events = self.events, []
        return ev

    def _record(self, name: str, *args) -> None:
        if self.recorder is not None:
            self.recorder.input(self.tick, name, args)

    # ------------------------------------------------------------------ estimates
    def p_hat(self) -> np.ndarray:
        return self.autopilot.p_hat()

    def v_hat(self) -> np.ndarray:
        c = self.autopilot.chi
        return c[RHO2:RHO2 + 3] + c[PC2:PC2 + 3]

    def residual_m(self) -> float:
        return norm(self.p_meas - self.autopilot.p_hat())

    def mocap_ok(self) -> bool:
        inp = self.inputs
        return inp is not None and inp.mocap_age_s <= self.commander.settings.mocap_timeout_s

    # ------------------------------------------------------------------ inputs
    def gcs_heartbeat(self) -> None:
        """A ground-station heartbeat, heard now (between ticks: at the last tick's time)."""
        self._record("gcs_heartbeat")
        self.gcs_last = self.t

    def mocap_in(self, p: np.ndarray, t_capture_s: float | None, t_rx_s: float) -> str:
        """A motion-capture position of the drone (NED, m), captured at t_capture_s on
        the sender's clock (None: unknown), received at vehicle time t_rx_s. Returns
        'ok', 'stale' (older than the fusion horizon), 'frozen' or 'reject' (the jump
        gate)."""
        self._record("mocap_in", p, t_capture_s, t_rx_s)
        if self._stale("motion capture", self.mocap, t_capture_s, t_rx_s):
            return "stale"
        if self._frozen("motion capture", self.commander.in_air and self.mocap.repeats(p)):
            return "frozen"
        if self.commander.armed and self.inputs is not None and \
                self._gated("motion capture", self.mocap, self.mocap_gate, p, t_capture_s,
                            t_rx_s, self.autopilot.p_hat) == "reject":
            return "reject"
        if self.mocap.add(t_capture_s, t_rx_s, p) and self.eps_sched is not None:
            self.noise["drone"].add(self.mocap.last_t, p)
        return "ok"

    def rover_in(self, p: np.ndarray, t_capture_s: float | None, t_rx_s: float) -> str:
        """A position of the rover's platform (LANDING_TARGET), as ``mocap_in``."""
        self._record("rover_in", p, t_capture_s, t_rx_s)
        if self._stale("rover", self.rover_meas, t_capture_s, t_rx_s):
            return "stale"
        est = self.rover_est.c[0] if self.rover_est.n_samples >= 2 else None
        # a repeat counts only while the rover moves (its estimate faster than 2 cm/s)
        if self._frozen("rover", est is not None and self.rover_meas.repeats(p) and
                        norm(self.rover_est.c[1]) > 0.02):
            return "frozen"
        # past FS_ROVER_TO the prediction is no basis for a gate (the rover turned
        # meanwhile): the samples restart the estimate
        lost = self.rover_meas.age(t_rx_s) > self.commander.settings.rover_timeout_s
        verdict = self._gated("rover", self.rover_meas, self.rover_gate, p, t_capture_s,
                              t_rx_s, lambda: None if lost else est)
        if verdict == "reject":
            return "reject"
        if verdict == "reopen":      # restart the rover estimate from them
            self.rover.restart_on_next()
        if self.rover_meas.add(t_capture_s, t_rx_s, p) and self.eps_sched is not None:
            self.noise["rover"].add(self.rover_meas.last_t, p)
        return "ok"

    def command(self, name: str, *args) -> tuple[MavResult, str]:
        """A Commander command (``cmd_<name>``) with the inputs of the last tick."""
        self._record("command", name, *args)
        if self.inputs is None:
            return MavResult.TEMPORARILY_REJECTED, "vehicle starting"
        return getattr(self.commander, f"cmd_{name}")(self.inputs, *args)

    def offboard_setpoint(self, sp: Setpoint) -> None:
        """An offboard setpoint (SET_POSITION_TARGET_LOCAL_NED, decoded in absolute NED),
        heard now (between ticks: at the last tick's time)."""
        self._record("offboard_setpoint", sp)
        text = self.commander.offboard.receive(sp, self.t)
        if text:
            self._event("warning", text)

    def set_mission(self, items: list[MissionItem]) -> None:
        self._record("set_mission", items)
        self.commander.set_mission(items)

    def set_fence(self, zones: tuple) -> None:
        """The uploaded fence plan (core.fence.FenceZone, local NED), enforced beside
        the GF_* box with GF_ACTION; () clears it."""
        self._record("set_fence", tuple(zones))
        self.commander.fence = tuple(zones)

    def take_mission_reached(self) -> list[int]:
        """The mission items reached since the last call (MISSION_ITEM_REACHED)."""
        out, self.commander.mission_reached = self.commander.mission_reached, []
        return out

    def set_mission_current(self, seq: int) -> None:
        self._record("set_mission_current", seq)
        if 0 <= seq < max(1, len(self.commander.mission)):
            self.commander.mission_seq = seq
            self.commander.mission_t0 = None

    def set_params(self, values: dict) -> None:
        """Parameter values (ParamStore names), in force for whatever comes next.
        Raises ParamError (nothing set) for a bad value."""
        for name, value in values.items():
            self.params.set(name, value)
        self._record("set_params", {n: self.params.values[n] for n in values})
        self.apply_params()

    def apply_params(self) -> None:
        self._params_version = self.params.version
        self.model = self._make_model()
        self.autopilot.set_model(self.model)
        self.rover_est.mats = self.model.mats
        self.commander.settings = self.params.settings()
        self.commander.guidance = self.params.guidance()
        self._set_delay()

    def _set_delay(self) -> None:
        st = self.commander.settings
        self.mocap.sync = st.mocap_clock_sync
        d = self.mocap.delay_s = st.mocap_delay_s
        # the rover is seen by the same motion capture: its samples are as late as the
        # drone's, measured where the drone's stream is on our clock
        self.rover_meas.set_delay(self.mocap.latency_s)
        d = max(d, self.mocap.latency_s)
        # older on arrival than the fusion can use: dropped, counted (tracks.admit)
        self.late_max_s = self.mocap.max_age_s = self.rover_meas.max_age_s = \
            max(LATE_MAX_S, d + LATE_MARGIN_S)

    def shift_rover_clock(self, delta_s: float) -> None:
        """Our clock paused (a stall) for -delta_s while the rover's ran on: its samples
        map that much earlier from now on (tracks.SampledTrack), and our picture of the
        rover is carried forward by the pause (rover_track.RoverTrack.carry_forward),
        with the EHGO's reference when it tracks the rover (_rebase: the offset takes up
        the step). A drone following the rover or landing on it holds where it is: the
        picture carried over a 1 s pause was centimetres off the samples that resumed,
        a step the high-gain rover block read as 100 m/s^3, and the drone following it
        flew 16 m away at 7 m/s (measured, SIGSTOP of the vehicle)."""
        self._record("shift_rover_clock", delta_s)
        if self.inputs is not None and self.commander.mode in (
                FlightMode.AUTO_FOLLOW_TARGET, FlightMode.AUTO_PRECLAND):
            self.commander._enter(self.inputs, FlightMode.AUTO_LOITER,
                                  "the vehicle's loop paused: holding")
        self.rover_meas.shift_offset(delta_s)
        y_prev = self.rover.carry_forward(-delta_s, self.rover_meas, self.t)
        if y_prev is not None and self.source is RefSource.ROVER:
            self._rebase(self.rover_est.c, y_prev)

    # ------------------------------------------------------------------ the tick
    def step(self, eul_meas: np.ndarray, acc_meas: np.ndarray) -> np.ndarray:
        """One control period at t = k / control_hz: the attitude estimate (rad) and
        the IMU's acceleration over the last period (NED, m/s^2) in, the rotor speed
        commands (rad/s, 6) out."""
        self._record("step", eul_meas, acc_meas)
        if self.params.version != self._params_version:
            self.apply_params()
        self.t = t = self.tick * self.dt
        self.eul_meas, self.acc_meas = np.asarray(eul_meas, float), np.asarray(acc_meas, float)
        if self._airborne_pending:
            self._start_airborne()
        if self.eps_sched is not None:
            self._schedule_eps()
        if self.gamma_soft_until >= 0.0 and t >= self.gamma_soft_until:
            self._unsoften_gamma()
        if self.rover_meas.delay_s != self.mocap.latency_s:
            self._set_delay()
        # nothing in a tick adds to the tracks: their ages are taken once
        mocap_age, rover_age = self.mocap.age(t), self.rover_meas.age(t)
        late = self._drone_measurement(t, mocap_age, rover_age)
        r_meas, reacquired, rover_fused = self._rover_measurement(t, late, rover_age)
        inp = self._commander_inputs(t, late, r_meas, mocap_age, rover_age)
        gd = self.guidance = self.commander.tick(inp)
        if reacquired and self.source is RefSource.ROVER:
            # the rover estimate was restarted: a change of coordinates for the EHGO
            self._rebase(*self.rover.before[0:2])
        self._switch_source(gd.source, r_meas)
        yc = r_meas if self.source is RefSource.ROVER and r_meas is not None else np.zeros(3)
        w_des = self._control(gd, yc, late)
        if gd.motors is Motors.FLY:
            self._watch_envelope(inp, w_des)
        self.r_meas = np.full(3, np.nan) if r_meas is None else np.asarray(r_meas, float)
        if late:
            self.fusion.active = True
        else:
            self.fusion.follow(self.autopilot.chi, self.tick, self.p_meas, yc)
        self.w_des = w_des
        if self.recorder is not None:
            self.recorder.output(self.tick, w_des)
        self.tick += 1
        return w_des

    def _seat_heading(self) -> None:
        """After a reset of the autopilot: the heading reference at the heading it has
        (near 0, within the attitude estimate's noise and bias, the paper's psi_r = 0
        exactly), and the reset's yaw error against it (the reset took theta_r = 0: else
        the first flying tick stepped by the whole heading, and the yaw-rate estimate
        swung to -49 rad/s at 1.5 rad)."""
        yaw = float(self.eul_meas[2])
        self.yaw_ref[:] = (yaw if abs(yaw) > YAW_SNAP_RAD else 0.0, 0.0)
        if self.yaw_ref[0] != 0.0:
            self.autopilot.set_yaw_error(wrap_pi(yaw - self.yaw_ref[0]))

    def _start_airborne(self) -> None:
        """A scenario that starts in the air: the estimate from the first measurements,
        the rotors at hover speed, holding where it is."""
        self._airborne_pending = False
        p = self.mocap.at(0.0)
        p = self.p_meas if p is None else p
        self.autopilot.reset(p, self.eul_meas, np.zeros(3), rotors_spinning=True)
        self._seat_heading()
        self.autopilot_started = True

    def _drone_measurement(self, t: float, mocap_age: float, rover_age: float) -> bool:
        """The drone's position measurement of this tick into p_meas: interpolated from
        the samples, fused late, or dead-reckoned through a gap. True when late."""
        st, fz = self.commander.settings, self.fusion
        late_s = LATE_LEAVE_S if fz.active else LATE_ENTER_S
        rover_late = self.source is RefSource.ROVER and \
            late_s < rover_age <= min(self.late_max_s, st.rover_timeout_s)
        late = st.late_fusion and self.autopilot_started and \
            mocap_age <= min(self.late_max_s, st.mocap_timeout_s) and \
            (mocap_age > late_s or rover_late)
        if late:
            self._fuse_late()
            return True
        if fz.active:
            self._leave_late()
        p_now = self.mocap.at(t) if mocap_age <= st.mocap_timeout_s else None
        if p_now is not None:
            if self.mocap_gap_ticks > 0 and self.autopilot_started:
                self._reseat(p_now)
            self.dead_reckoning = None
            self.mocap_gap_ticks = 0
            self.p_meas = p_now
        else:
            self.mocap_gap_ticks += 1
            # a gap: dead-reckoned on the IMU (next to no innovation)
            self.p_meas = self._dead_reckon()
        return False

    def _rover_measurement(self, t: float, late: bool, rover_age: float):
        """The rover's measurement of this tick and the standalone rover estimate's
        update (rover_track.RoverTrack): (r_meas or None, reacquired, fused)."""
        fusing = late and self.source is RefSource.ROVER and rover_age <= self.late_max_s
        out = self.rover.measure(t, self.rover_meas, rover_age,
                                 self.commander.settings.rover_timeout_s,
                                 self.autopilot.chi[PC1:PC1 + 12].reshape(4, 3) if fusing else None)
        if out[1]:
            n = self.counts["rover_reacquired"] = self.counts["rover_reacquired"] + 1
            if n <= 5 or n % 100 == 0:
                self._event("notice", f"rover track back after {self.rover.last_gap_s:.2f} s:"
                            f" rover estimate restarted ({n} times)")
        return out

    def _commander_inputs(self, t: float, late: bool, r_meas, mocap_age: float,
                          rover_age: float) -> Inputs:
        rc = self.rover_est.c if self.rover_est.n_samples >= 2 else None
        d_meas = None if r_meas is None or late or self.mocap_gap_ticks else \
            hypot_xy(self.p_meas, r_meas)
        rel = self.autopilot.chi[RHO1:RHO1 + 3]
        p_hat = self.autopilot.p_hat()                  # a new array (no copy needed)
        resid = self.fusion.horizon_residual() if late else norm(self.p_meas - p_hat)
        self.inputs = Inputs(
            t_s=t, p_ned=p_hat, v_ned=self.v_hat(),
            mocap_age_s=mocap_age, rover_p_ned=None if rc is None else rc[0].copy(),
            rover_v_ned=None if rc is None else rc[1].copy(),
            rover_age_s=rover_age,
            observer_ok=resid < 0.05 and math.isfinite(resid),
            gcs_age_s=None if self.gcs_last is None else t - self.gcs_last,
            rel_z_m=float(rel[2]), rel_vz_mps=float(self.autopilot.chi[RHO2 + 2]),
            offset_z_m=float(self.offset[2]), rover_dist_meas_m=d_meas,
            impact=bool(self.acc_meas[2] < -IMPACT_MPS2),
            latency_s=self.mocap.latency_s)
        self.inputs.envelope, self.inputs.landing_envelope = self._rover_envelope(rc)
        return self.inputs

    def _control(self, gd, yc: np.ndarray, late: bool) -> np.ndarray:
        """The offset filter, the EHGO and the controller when flying; at rest on the
        measurements on the ground."""
        if gd.motors is Motors.FLY:
            if gd.snap_z:
                self.offset[2] = gd.target[2]
                self.offset[5] = self.offset[8] = self.offset[11] = 0.0
            g = self.commander.guidance
            if gd.v_ff is not None:      # offboard: the setpoint's feedforward
                tracking_filter_step(self.offset, gd.target, gd.v_ff, gd.a_ff, gd.vmax,
                                     g.max_accel_mps2, g.bandwidth_radps, self.dt)
            else:
                reference_step(self.offset, gd.target, gd.vmax, g, self.dt)
            yaw_reference_step(self.yaw_ref, gd.yaw, gd.yaw_rate, self.dt)
            self.autopilot.mem[MEM_PSI], self.autopilot.mem[MEM_PSI_DOT] = self.yaw_ref
            u0 = self.autopilot.mem[MEM_URHO:MEM_URHO + 3].copy()
            w_des = self.autopilot.tick(self.p_meas, self.eul_meas, yc, self.offset, predict=late).copy()
            self.fusion.record(self.tick, u0, self.autopilot.diag[D_URHO1:D_URHO1 + 3])
            self.autopilot_started = True
            return w_des
        # on the ground: keep the observer at rest on the measurements, the offset on
        # the drone, the rotors at idle (armed) or stopped
        w0 = self.vehicle.motor_speed_min_radps if gd.motors is Motors.IDLE else 0.0
        anchor = self.source is RefSource.ANCHOR
        self.autopilot.reset(self.p_meas, self.eul_meas, yc if not anchor else np.zeros(3),
                      rotors_spinning=False,
                      c_init=None if anchor else self.rover_est.c.copy(), w_init=w0)
        self.offset[:] = 0.0
        self.offset[0:3] = self.autopilot.chi[RHO1:RHO1 + 3]
        self._seat_heading()
        self.autopilot_started = False
        return np.full(6, w0)

    # ------------------------------------------------------------------ reference system
    def _switch_source(self, source: RefSource, r_meas) -> None:
        if source is self.source:
            return
        c_before, y_before, n_before = self.rover.before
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
        c_old = self.autopilot.chi[PC1:PC1 + 12].reshape(4, 3).copy()
        self.autopilot.rebase(c_new, np.array(y_prev, float))
        if self.fusion.active:
            self.fusion.resync(self.autopilot.chi, self.tick - 1)
        for j in range(3):
            self.offset[3 * j:3 * j + 3] += c_old[j] - c_new[j]

    # ------------------------------------------------------------------ late samples, gaps
    def _fuse_late(self) -> None:
        """This tick's motion capture (of the drone, or of the rover it tracks) has not
        arrived: it is LATE_ENTER_S late or more. The samples that have are fused at
        their own ticks, and blocks 1 and 3 of the estimate are predicted from there
        to now (fusion.DelayedFusion)."""
        fz, dt = self.fusion, self.dt
        if self.mocap_gap_ticks > 0:
            fz.reseat_pending = True        # a gap ended with late samples
            self.mocap_gap_ticks = 0
            self.dead_reckoning = None
        k_to = min(self.tick - 1, int(math.floor(self.mocap.last_t / dt + 1e-9)))
        if self.source is RefSource.ROVER and self.rover_meas.last_t is not None:
            k_to = min(k_to, int(math.floor(self.rover_meas.last_t / dt + 1e-9)))
        moved = fz.catch_up(self._sample_at, k_to, self.autopilot.model.mats, dt)
        if moved is not None:
            self._note_reseat(moved)
        self.autopilot.chi[BLOCK13] = fz.predict(self.tick, self.autopilot.model.mats)[BLOCK13]
        self.p_meas = self.autopilot.p_hat().copy()      # only the first-order hold's memory
        n = self.counts["late_ticks"] = self.counts["late_ticks"] + 1
        if n == 1 or n % 6000 == 0:
            self._event("notice", f"motion capture late (drone {1000 * self.mocap.age(self.t):.0f}"
                        f" ms, rover {1000 * self.rover_meas.age(self.t):.0f} ms): fused at its "
                        "own time, estimate predicted to now")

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
        fz.catch_up(self._sample_at, self.tick - 1, self.autopilot.model.mats, self.dt)
        if fz.k == self.tick - 1:
            self.autopilot.chi[BLOCK13] = fz.z[BLOCK13]
            self.autopilot.mem[MEM_P:MEM_P + 3] = fz.p
            self.autopilot.mem[MEM_YC:MEM_YC + 3] = fz.p_c
        if self.source is RefSource.ROVER and self.rover_est.n_samples >= 2:
            # the standalone rover estimate was the EHGO's block 3: it goes on from it
            # (into a rover gap, its prediction then matches the block's)
            self.rover_est.restart(self.autopilot.chi[PC1:PC1 + 12].reshape(4, 3))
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
        if self.dead_reckoning is None:
            self.dead_reckoning = (self.autopilot.p_hat().copy(), self.v_hat())
        p, v = self.dead_reckoning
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
        self.dead_reckoning = None
        self.autopilot.reseat(delta)
        self._note_reseat(delta)

    def _note_reseat(self, delta: np.ndarray) -> None:
        n = self.counts["reseats"] = self.counts["reseats"] + 1
        if n <= 5 or n % 100 == 0:
            self._event("notice", f"motion capture back after {self.mocap_gap_ticks * self.dt:.2f}"
                        f" s: estimate moved {100 * float(np.linalg.norm(delta)):.1f} cm onto it")
