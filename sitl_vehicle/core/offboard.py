"""PX4's Offboard mode as pure logic: the setpoint stream, the check before the
switch, the loss of the stream, and the reference the EHGO controller tracks.

A setpoint (SET_POSITION_TARGET_LOCAL_NED, decoded in mavlink/decode.py into
absolute NED values, NaN where the type mask ignores a field) is honoured per axis as
PX4 does: a position is the target, with the velocity and acceleration given beside
it as feedforward; a velocity without a position integrates a position target (the
target moves at that velocity from where the drone was); an acceleration alone
integrates a velocity and a position the same way; an axis with nothing holds.

The reference is shaped as every other reference of the flight core (guidance.py): the
controller tracks p_r = p_c1 + o with the anchor as reference system, so the offset o
is an absolute NED position, and o, do/dt, d2o/dt2 and d3o/dt3 are continuous for the
feedforward terms of u_t (23) and its rate (26). ``tracking_filter_step`` is the
offset filter with the setpoint's velocity and acceleration fed forward; the existing
speed (REF_VXY_MAX, REF_VZ_MAX) and acceleration (REF_ACC_MAX) limits bound it.

The heading: a yaw setpoint is flown through ``yaw_reference_step`` (a second-order
filter within PX4's MPC_YAWRAUTO_MAX of 45 deg/s), a yaw rate without a yaw as that
rate, neither as a held heading; the controller takes psi_r in (23)-(25) by rotating
u_t into the heading's frame (controller.translational_control). Every other mode
flies psi_r = 0, as the paper does, and turns back to it at the same rate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from sitl_vehicle.core.modes import FlightMode

STREAM_MIN_HZ = 2.0          # PX4: a stream of setpoints at 2 Hz or more before the switch
STREAM_WINDOW_S = 1.0        # ... over this last second
WARN_EVERY_S = 5.0           # a repeated warning about the stream, at most this often
YAW_RATE_MAX = math.radians(45.0)   # PX4's MPC_YAWRAUTO_MAX
YAW_ACC_MAX = math.radians(90.0)
YAW_OMEGA = 3.0                      # rad/s: the heading filter's bandwidth
YAW_SNAP_RAD = math.radians(5.0)     # a heading this near the target (or 0) is it
YAW_DONE_RAD, YAW_DONE_RATE = 1e-5, 1e-4   # the filter has arrived: exactly on target
NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class Setpoint:
    """One offboard setpoint in absolute NED (m, m/s, m/s^2, rad, rad/s); NaN where
    it sets nothing. Plain tuples: recorded and replayed as it is (recording.py)."""
    p: tuple = NAN3
    v: tuple = NAN3
    a: tuple = NAN3
    yaw: float = math.nan
    yaw_rate: float = math.nan

    @property
    def empty(self) -> bool:
        return not any(math.isfinite(x) for x in (*self.p, *self.v, *self.a))


@njit(cache=True)
def tracking_filter_step(state: np.ndarray, target: np.ndarray, v_ff: np.ndarray,
                         a_ff: np.ndarray, vmax: np.ndarray, amax: float, omega: float,
                         dt: float) -> None:
    """Advance the offset ``state`` (12,): o, do, d2o, d3o, in place, toward a moving
    target: guidance.offset_filter_step with feedforward,
    v_des = clip(v_ff + w/3 (target - o), +-vmax),
    a_des = clip(a_ff + w (v_des - do), +-amax), d3o = 3 w (a_des - d2o).
    A target moving at v_ff is followed without a lag once the filter has caught up
    (the error obeys e' = -w/3 e); with v_ff = a_ff = 0 this is the offset filter."""
    n = 4
    h = dt / n
    for _ in range(n):
        for i in range(3):
            v_des = min(max(v_ff[i] + omega / 3.0 * (target[i] - state[i]), -vmax[i]), vmax[i])
            a_des = min(max(a_ff[i] + omega * (v_des - state[3 + i]), -amax), amax)
            j = 3.0 * omega * (a_des - state[6 + i])
            state[9 + i] = j
            state[6 + i] += h * j
            state[3 + i] += h * state[6 + i]
            state[i] += h * state[3 + i]


def yaw_reference_step(state: np.ndarray, yaw: float, yaw_rate: float, dt: float) -> None:
    """Advance the heading reference ``state`` = [psi_r, dpsi_r/dt] (rad, rad/s) in place
    toward ``yaw`` (the shorter way round), or at ``yaw_rate`` when yaw is NaN, or to a
    stop when both are: rate within YAW_RATE_MAX, its change within YAW_ACC_MAX, so that
    psi_r and its rate, which (25) and the rotational block take, are continuous."""
    if math.isfinite(yaw):
        err = math.remainder(yaw - state[0], 2.0 * math.pi)
        if abs(err) < YAW_DONE_RAD and abs(state[1]) < YAW_DONE_RATE:
            state[0], state[1] = math.remainder(yaw, 2.0 * math.pi), 0.0   # arrived: exactly
            return
        r_des = YAW_OMEGA / 3.0 * err
    elif math.isfinite(yaw_rate):
        r_des = yaw_rate
    else:
        r_des = 0.0
    r_des = min(max(r_des, -YAW_RATE_MAX), YAW_RATE_MAX)
    acc = min(max(YAW_OMEGA * (r_des - state[1]), -YAW_ACC_MAX), YAW_ACC_MAX)
    state[1] += acc * dt
    state[0] = math.remainder(state[0] + state[1] * dt, 2.0 * math.pi)


@dataclass
class OffboardState:
    """The setpoint stream as the vehicle heard it, and the integrators of the
    velocity and acceleration setpoints."""
    sp: Setpoint | None = None
    times: list = field(default_factory=list)   # receive times, the last ~2 s
    p_int: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    v_int: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    warned: dict = field(default_factory=dict)  # warning kind -> time last said
    t_ref: float | None = None                  # the time of the last reference

    @property
    def t_last(self) -> float | None:
        return self.times[-1] if self.times else None

    def receive(self, sp: Setpoint, t_s: float) -> str | None:
        """A setpoint heard at t_s. Returns a warning to report (rate-limited), if any."""
        self.sp = sp
        self.times.append(t_s)
        while self.times and self.times[0] < t_s - 2.0 * STREAM_WINDOW_S:
            self.times.pop(0)
        return None

    def warn(self, kind: str, t_s: float, text: str) -> str | None:
        """``text`` unless the same kind was said less than WARN_EVERY_S ago."""
        last = self.warned.get(kind)
        if last is not None and t_s - last < WARN_EVERY_S:
            return None
        self.warned[kind] = t_s
        return text

    def stream_problem(self, t_s: float) -> str | None:
        """Why the stream does not allow the switch to OFFBOARD (None: it does): a
        setpoint within the last 1/STREAM_MIN_HZ s, and no gap longer than that
        between the setpoints of the last STREAM_WINDOW_S (a stream that starts
        afresh is a stream: MAVSDK's Offboard.start() sends one setpoint, switches,
        and streams on; PX4 too takes the switch on a setpoint that is recent)."""
        gap_max = 1.0 / STREAM_MIN_HZ
        hint = "stream SET_POSITION_TARGET_LOCAL_NED at 2 Hz or more first"
        if not self.times:
            return f"no setpoint received ({hint})"
        age = t_s - self.times[-1]
        if age > gap_max + 1e-9:
            return f"no setpoint for {age:.2f} s ({hint})"
        seq = [x for x in self.times if x >= t_s - STREAM_WINDOW_S]
        gaps = [b - a for a, b in zip(seq, seq[1:])]
        if gaps and max(gaps) > gap_max + 1e-9:
            return f"setpoints {max(gaps):.2f} s apart in the last second ({hint})"
        return None

    def lost(self, t_s: float, loss_s: float) -> bool:
        """No setpoint for longer than COM_OF_LOSS_T."""
        return self.t_last is None or t_s - self.t_last > loss_s + 1e-9

    def loss_failsafe(self, t_s: float, loss_s: float, action: str
                      ) -> tuple[FlightMode, str] | None:
        """None while setpoints come; else the mode COM_OBL_RC_ACT's ``action``
        ('hold', 'land', 'rtl') asks for and the failsafe's text."""
        if not self.lost(t_s, loss_s):
            return None
        age = math.inf if self.t_last is None else t_s - self.t_last
        mode = {"land": FlightMode.AUTO_LAND, "rtl": FlightMode.AUTO_RTL}.get(
            action, FlightMode.AUTO_LOITER)
        return mode, (f"failsafe: offboard setpoints lost for {age:.2f} s (COM_OF_LOSS_T "
                      f"{loss_s:g} s), action {action}")

    def start(self) -> None:
        """Entering OFFBOARD: the integrators start again from the drone."""
        self.p_int[:] = np.nan
        self.v_int[:] = np.nan
        self.t_ref = None


def offboard_reference(ob: OffboardState, p_now: np.ndarray, v_now: np.ndarray, t_s: float,
                       vmax: np.ndarray, fence_lo, fence_hi
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The target position, velocity and acceleration feedforward (NED) at t_s from
    the last setpoint, per axis (see the module's docstring), and whether the target
    was held at the geofence box. The integrators advance from the last call's time."""
    sp = ob.sp if ob.sp is not None else Setpoint()
    dt = 0.0 if ob.t_ref is None else max(0.0, t_s - ob.t_ref)
    ob.t_ref = t_s
    target, v_ff, a_ff = np.empty(3), np.zeros(3), np.zeros(3)
    for i in range(3):
        p, v, a = sp.p[i], sp.v[i], sp.a[i]
        a_i = a if math.isfinite(a) else 0.0
        if math.isfinite(p):
            target[i], ob.p_int[i], ob.v_int[i] = p, math.nan, math.nan
            v_ff[i], a_ff[i] = (v if math.isfinite(v) else 0.0), a_i
            continue
        if math.isnan(ob.p_int[i]):
            ob.p_int[i] = p_now[i]
        if math.isfinite(v):
            ob.v_int[i] = math.nan
            v_ff[i], a_ff[i] = v, a_i
        elif math.isfinite(a):
            v0 = v_now[i] if math.isnan(ob.v_int[i]) else ob.v_int[i]
            ob.v_int[i] = min(max(v0 + a * dt, -vmax[i]), vmax[i])
            v_ff[i], a_ff[i] = ob.v_int[i], a
        else:
            ob.v_int[i] = math.nan
        ob.p_int[i] += v_ff[i] * dt
        target[i] = ob.p_int[i]
    lo, hi = np.asarray(fence_lo, float), np.asarray(fence_hi, float)
    clipped = np.clip(target, lo, hi)
    held = bool(np.any(clipped != target))
    if held:
        at = clipped != target
        v_ff[at] = a_ff[at] = 0.0
        ob.p_int[at & np.isfinite(ob.p_int)] = clipped[at & np.isfinite(ob.p_int)]
        ob.v_int[at] = np.nan
    return clipped, np.clip(v_ff, -vmax, vmax), a_ff, held
