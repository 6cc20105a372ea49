"""The safety envelope of the flight core: a monitor that sees the loop leaving it, and
the rover motion a landing can follow. Pure: numbers in, verdicts out.

A high-gain loop does not fail gradually: once the motors sit at a limit or the tilt
leaves its bound, the feedback linearization (23)-(26) no longer cancels what it
assumes, the position error grows, the estimates run into their (32) bounds, and
within a second the drone flips (measured: tilt 70-85 deg in every diverged sweep
run). PX4 keeps the reference inside what the vehicle can fly (MPC_TILTMAX_AIR,
MPC_ACC_HOR_MAX); here the reference rides on the rover's estimate, so the vehicle
instead (1) refuses to follow or land on a rover whose motion asks for more
acceleration than its tilt limit can give, and (2) watches the loop and leaves the
landing for a hold at the stopping point, with the reason, before it diverges.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sitl_vehicle.core.adapt import SOFT_MOTOR_FRAC, SOFT_TILT_SHARE
from sitl_vehicle.core.autopilot import D_NSAT
from sitl_vehicle.core.controller import SC_TILT
from sitl_vehicle.core.modes import FlightMode

# the loop is leaving its envelope when, over a WINDOW_S moving average, the motors
# sit at a limit more than MOTOR_FRAC of the ticks with the tilt past its bound (either
# alone is a hard manoeuvre: a reacquisition after a blind hold saturates the motors
# half the time for half a second, and lands), or the tilt stays past its bound
# plus TILT_MARGIN for TILT_HOLD_S, or estimates sit at their (32) bounds for SAT_HOLD_S
# with the tilt past its bound (alone, the rover estimate's restart after a gap puts the
# jerk estimate at its bound for a moment, and the flight goes on well)
WINDOW_S, MOTOR_FRAC = 0.5, 0.8
TILT_MARGIN_DEG, TILT_HOLD_S = 15.0, 0.15
SAT_HOLD_S = 0.2
# after the vehicle's own reseat of the estimate or restart of the rover estimate (a
# gap's end, a glitch), the loop is not judged for this long: the reacquisition after a
# 3.5 s blind hold tilts past 45 deg with 5 estimates at their bounds, and follows on
GRACE_S = 2.0
# a rover whose RMS horizontal acceleration (over ~ROVER_TAU_S) is past this share of
# g tan(tilt limit) is not followed (the drone must match it and still correct)
ROVER_ACC_SHARE, ROVER_TAU_S = 0.4, 3.0
# ... or whose RMS speed times the measured latency is past this: envelope.toml landed
# within 4.4 cm up to 4 cm of it (2 m/s at 20 ms), 10-20 cm off at 10 cm (2 m/s at 50 ms)
LAG_MAX_M = 0.05


class LoopMonitor:
    """Per tick ``update`` while flying; returns the reason when the loop leaves the
    envelope (once: then quiet for ``cooldown_s``), else None."""

    def __init__(self, dt_s: float, cooldown_s: float = 3.0):
        self.dt = dt_s
        self.cooldown_s = cooldown_s
        self.motor_avg = 0.0
        self.t_tilt = 0.0
        self.t_sat = 0.0
        self.quiet_s = 0.0
        self.tilt = 0.0                # the tilt of the last update (rad)

    def reset(self) -> None:
        self.motor_avg = self.t_tilt = self.t_sat = 0.0

    def grace(self, seconds: float) -> None:
        """A transient the vehicle made itself (the estimate reseated after a gap, the
        rover estimate restarted): not judged for ``seconds`` (it flies on, measured)."""
        self.quiet_s = max(self.quiet_s, seconds)
        self.reset()

    def update(self, eul: np.ndarray, tilt_max_rad: float, motors_at_limit: bool,
               n_saturated: int) -> str | None:
        dt = self.dt
        self.motor_avg += dt / WINDOW_S * (float(motors_at_limit) - self.motor_avg)
        self.tilt = tilt = math.acos(max(-1.0, min(1.0, math.cos(eul[0]) * math.cos(eul[1]))))
        over = tilt > tilt_max_rad + math.radians(TILT_MARGIN_DEG)
        self.t_tilt = self.t_tilt + dt if over else 0.0
        self.t_sat = self.t_sat + dt if n_saturated > 0 else 0.0
        if self.quiet_s > 0.0:
            self.quiet_s -= dt
            return None
        why = None
        if self.motor_avg > MOTOR_FRAC and tilt > tilt_max_rad:
            why = f"motors at a limit {100 * self.motor_avg:.0f} % of the last {WINDOW_S} s, " \
                f"tilt {math.degrees(tilt):.0f} deg"
        elif self.t_tilt >= TILT_HOLD_S:
            why = f"tilt {math.degrees(tilt):.0f} deg, past the {math.degrees(tilt_max_rad):.0f}" \
                " deg limit"
        elif self.t_sat >= SAT_HOLD_S and tilt > tilt_max_rad:
            why = f"{n_saturated} estimates at their (32) bounds"
        if why is not None:
            self.quiet_s = self.cooldown_s
            self.reset()
        return why


class RoverMotion:
    """The RMS horizontal speed and acceleration of the rover estimate, over about
    ROVER_TAU_S, against what a landing can follow."""

    def __init__(self, dt_s: float):
        self.dt = dt_s
        self.vel2 = 0.0
        self.acc2 = 0.0

    def update(self, c: np.ndarray | None) -> None:
        """``c``: the rover estimate (4, 3: p, v, a, jerk), or None."""
        if c is None:
            return
        k = self.dt / ROVER_TAU_S
        (vx, vy, _), (ax, ay, _) = c[1:3].tolist()   # floats: ** is libm's pow either way
        v2 = vx ** 2 + vy ** 2
        a2 = ax ** 2 + ay ** 2
        self.vel2 += k * (min(v2, 1e4) - self.vel2)
        self.acc2 += k * (min(a2, 1e4) - self.acc2)

    def too_fast(self, tilt_max_deg: float, g: float = 9.81) -> str | None:
        """Why the rover cannot be followed: its acceleration against the tilt limit."""
        limit = ROVER_ACC_SHARE * g * math.tan(math.radians(tilt_max_deg))
        rms = math.sqrt(self.acc2)
        if rms > limit:
            return (f"the rover accelerates at {rms:.1f} m/s^2 RMS; following it within the "
                    f"{tilt_max_deg:.0f} deg tilt limit holds up to {limit:.1f}")
        return None

    def too_far_to_land(self, latency_s: float) -> str | None:
        """Why a landing on the rover cannot start: how far it moves within the motion
        capture's latency (LAG_MAX_M; following it is still allowed)."""
        lag = math.sqrt(self.vel2) * latency_s
        if lag > LAG_MAX_M:
            return (f"the rover moves {100 * lag:.1f} cm within the motion capture's "
                    f"{1e3 * latency_s:.0f} ms latency; a landing holds up to "
                    f"{100 * LAG_MAX_M:.0f} cm")
        return None


@njit(cache=True)
def _at_limit(w: np.ndarray, lo: float, hi: float) -> bool:
    """Any rotor command at or past a limit: np.any(w >= hi) or np.any(w <= lo), in one
    compiled pass instead of four numpy calls a tick."""
    for x in w:
        if x >= hi or x <= lo:
            return True
    return False


class EnvelopeWatch:
    """The flight core's part (a mixin of flight_core.FlightCore): the rover's motion
    against the envelope for the Commander's checks, and the loop monitor's action."""

    def _rover_envelope(self, rc) -> tuple[str | None, str | None]:
        """(why the rover cannot be followed, why it cannot be landed on), or None."""
        if not self.params.values["COM_ENVELOPE"]:
            return None, None
        rm = self.rover_motion
        rm.update(rc)
        follow = rm.too_fast(self.params.values["CTL_TILT_MAX"])
        return follow, follow or rm.too_far_to_land(self.mocap.latency_s)

    def _watch_envelope(self, inp, w_des: np.ndarray) -> None:
        """The loop monitor (core/envelope.py): a landing or a follow that takes the loop
        out of its envelope is left for a hold at the stopping point, with the reason;
        with the epsilon schedule on, the observer is slowed down too."""
        if not self.params.values["COM_ENVELOPE"]:
            return
        c = self.counts
        restarts = c["reseats"] + c["rover_reacquired"] + c["rejected"]
        if restarts != self._restarts_seen:
            self._restarts_seen = restarts
            self.monitor.grace(GRACE_S)
        v = self.vehicle
        at_limit = _at_limit(w_des, v.motor_speed_min_radps + 1e-6,
                             v.motor_speed_max_radps - 1e-6)
        why = self.monitor.update(self.eul_meas, self.autopilot.model.sc[SC_TILT], at_limit,
                                  int(self.autopilot.diag[D_NSAT]))
        if self.monitor.motor_avg > SOFT_MOTOR_FRAC and self.gamma_soft_until < 0.0 and \
                self.monitor.tilt > SOFT_TILT_SHARE * self.autopilot.model.sc[SC_TILT] and \
                self.params.values["CTL_GAMMA_AUTO"]:
            self._soften_gamma(self.monitor.motor_avg)
        if why is None:
            return
        self._slow_observer()
        cmdr = self.commander
        if cmdr.mode in (FlightMode.AUTO_PRECLAND, FlightMode.AUTO_FOLLOW_TARGET):
            cmdr.abort_landing(inp, f"the loop is leaving its envelope ({why})")
        else:
            self._event("warning", f"the loop is leaving its envelope: {why}")
