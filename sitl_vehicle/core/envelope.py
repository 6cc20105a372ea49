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

from sitl_vehicle.core.autopilot import D_NSAT
from sitl_vehicle.core.controller import SC_TILT
from sitl_vehicle.core.modes import FlightMode

# the loop is leaving its envelope when, over a WINDOW_S moving average, the motors
# sit at a limit more than MOTOR_FRAC of the ticks, or the tilt stays past its bound
# plus TILT_MARGIN for TILT_HOLD_S, or estimates sit at their (32) bounds for SAT_HOLD_S
WINDOW_S, MOTOR_FRAC = 0.5, 0.5
TILT_MARGIN_DEG, TILT_HOLD_S = 15.0, 0.15
SAT_HOLD_S = 0.2
# a rover whose RMS horizontal acceleration (over ~ROVER_TAU_S) is past this share of
# g tan(tilt limit) is not followed (the drone must match it and still correct)
ROVER_ACC_SHARE, ROVER_TAU_S = 0.4, 3.0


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

    def reset(self) -> None:
        self.motor_avg = self.t_tilt = self.t_sat = 0.0

    def update(self, eul: np.ndarray, tilt_max_rad: float, motors_at_limit: bool,
               n_saturated: int) -> str | None:
        dt = self.dt
        self.motor_avg += dt / WINDOW_S * (float(motors_at_limit) - self.motor_avg)
        tilt = math.acos(max(-1.0, min(1.0, math.cos(eul[0]) * math.cos(eul[1]))))
        over = tilt > tilt_max_rad + math.radians(TILT_MARGIN_DEG)
        self.t_tilt = self.t_tilt + dt if over else 0.0
        self.t_sat = self.t_sat + dt if n_saturated > 0 else 0.0
        if self.quiet_s > 0.0:
            self.quiet_s -= dt
            return None
        why = None
        if self.motor_avg > MOTOR_FRAC:
            why = f"motors at a limit {100 * self.motor_avg:.0f} % of the last {WINDOW_S} s"
        elif self.t_tilt >= TILT_HOLD_S:
            why = f"tilt {math.degrees(tilt):.0f} deg, past the {math.degrees(tilt_max_rad):.0f}" \
                " deg limit"
        elif self.t_sat >= SAT_HOLD_S:
            why = f"{n_saturated} estimates at their (32) bounds"
        if why is not None:
            self.quiet_s = self.cooldown_s
            self.reset()
        return why


class RoverMotion:
    """The RMS horizontal acceleration of the rover estimate, over about ROVER_TAU_S."""

    def __init__(self, dt_s: float):
        self.dt = dt_s
        self.acc2 = 0.0

    def update(self, acc_ned: np.ndarray | None) -> None:
        if acc_ned is None:
            return
        a2 = float(acc_ned[0] ** 2 + acc_ned[1] ** 2)
        self.acc2 += self.dt / ROVER_TAU_S * (min(a2, 1e4) - self.acc2)

    def too_fast(self, tilt_max_deg: float, g: float = 9.81) -> str | None:
        """Why the rover cannot be followed (its acceleration against the tilt limit)."""
        limit = ROVER_ACC_SHARE * g * math.tan(math.radians(tilt_max_deg))
        rms = math.sqrt(self.acc2)
        if rms > limit:
            return (f"the rover accelerates at {rms:.1f} m/s^2 RMS; following it within the "
                    f"{tilt_max_deg:.0f} deg tilt limit holds up to {limit:.1f}")
        return None


class EnvelopeWatch:
    """The flight core's part (a mixin of flight_core.FlightCore): the rover's motion
    against the envelope for the Commander's checks, and the loop monitor's action."""

    def _rover_envelope(self, rc) -> str | None:
        self.rover_motion.update(None if rc is None else rc[2])
        return self.rover_motion.too_fast(self.params.values["CTL_TILT_MAX"])

    def _watch_envelope(self, inp, w_des: np.ndarray) -> None:
        """The loop monitor (core/envelope.py): a landing or a follow that takes the loop
        out of its envelope is left for a hold at the stopping point, with the reason;
        with the epsilon schedule on, the observer is slowed down too."""
        v = self.vehicle
        at_limit = bool(np.any(w_des >= v.motor_speed_max_radps - 1e-6) or
                        np.any(w_des <= v.motor_speed_min_radps + 1e-6))
        why = self.monitor.update(self.eul_meas, self.autopilot.model.sc[SC_TILT], at_limit,
                                  int(self.autopilot.diag[D_NSAT]))
        if why is None:
            return
        self._slow_observer()
        cmdr = self.commander
        if cmdr.mode in (FlightMode.AUTO_PRECLAND, FlightMode.AUTO_FOLLOW_TARGET):
            cmdr.abort_landing(inp, f"the loop is leaving its envelope ({why})")
        else:
            self._event("warning", f"the loop is leaving its envelope: {why}")
