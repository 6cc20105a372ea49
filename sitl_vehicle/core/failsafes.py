"""The Commander's failsafes, as pure logic (no sockets, clocks or files): motion
capture lost (hold on the prediction, then land in place), ground station lost, the
geofence (box and uploaded plan), and the landing abort that a lost rover or an abort
request ends in (hold at the stopping point, at least the approach height).

``Failsafes`` is mixed into ``commander.Commander``, which holds the state these
decisions read and change (settings, guidance, armed, mode, in_air, failsafes,
t_mocap_lost, fence, hold_ned) and the moves they make (``_enter``, ``_set_mode``,
``_say``); ``inp`` is the tick's ``commander.Inputs``.
"""
from __future__ import annotations

import math

import numpy as np

from sitl_vehicle.config import VehicleSettings
from sitl_vehicle.core.fence import breached
from sitl_vehicle.core.modes import FlightMode


def outside_fence(p, st: VehicleSettings, zones=()) -> bool:
    """Whether ``p`` (NED) is beyond the geofence box on an axis, compared as numpy
    compares (a NaN is inside), on plain floats: this runs every tick; or outside the
    uploaded fence plan ``zones`` (fence.breached)."""
    lo, hi = st.fence_min_ned_m, st.fence_max_ned_m
    x, y, z = p.tolist() if isinstance(p, np.ndarray) else map(float, p)
    return x < lo[0] or y < lo[1] or z < lo[2] or x > hi[0] or y > hi[1] or z > hi[2] or \
        breached((x, y), zones)


def stopping_point(p, v, vmax, a_max: float) -> np.ndarray:
    """Where a body at ``p`` moving at ``v`` (NED) stops braking at ``a_max`` on each
    axis: p + v |v| / (2 a_max), the speed first bounded by the guidance's limit
    ``vmax`` per axis (the reference never moves faster); a velocity that is not finite
    adds nothing."""
    v = np.asarray(v, float)
    v = np.clip(np.where(np.isfinite(v), v, 0.0), -np.asarray(vmax), np.asarray(vmax))
    return np.asarray(p, float) + v * np.abs(v) / (2.0 * a_max)


class Failsafes:
    """The failsafe decisions of the Commander (a mixin: see the module's docstring)."""

    # Each failsafe has its own flag (they can be active together: a blind drone that
    # has also lost its ground station must still land), and an action never
    # downgrades a landing: hold or return do not interrupt AUTO.LAND or AUTO.PRECLAND
    # (as PX4's data-link loss action does not), a fence "land" does.
    LANDINGS = (FlightMode.AUTO_LAND, FlightMode.AUTO_PRECLAND)

    def _failsafe_action(self, inp, action: str, why: str) -> None:
        if not self.armed or not self.in_air or action == "none":
            return
        target = {"hold": FlightMode.AUTO_LOITER, "land": FlightMode.AUTO_LAND,
                  "rtl": FlightMode.AUTO_RTL}[action]
        if self.mode is not target and not (target is not FlightMode.AUTO_LAND and
                                             self.mode in self.LANDINGS):
            self._enter(inp, target, why)

    def _failsafes(self, inp) -> None:
        self._mocap_failsafe(inp)
        self._gcs_failsafe(inp)
        self._fence_failsafe(inp)

    def _mocap_failsafe(self, inp) -> None:
        """Motion capture lost: hold on the prediction, then land in place."""
        st, fs = self.settings, self.failsafes
        if inp.mocap_age_s > st.mocap_timeout_s:
            if self.t_mocap_lost is None:
                self.t_mocap_lost = inp.t_s
                if not math.isfinite(inp.mocap_age_s):
                    self._say("waiting for motion capture")
                elif self.armed and self.in_air:
                    self._say(f"failsafe: motion capture lost for {inp.mocap_age_s:.2f} s, "
                              "holding on the observer's prediction")
                    if self.mode is not FlightMode.AUTO_LAND:    # blind: no precland
                        self._enter(inp, FlightMode.AUTO_LOITER, "motion capture lost")
                else:
                    self._say("motion capture lost")
            elif "mocap_land" not in fs and \
                    inp.t_s - self.t_mocap_lost > st.mocap_hold_s and self.in_air:
                fs.add("mocap_land")
                if self.mode is not FlightMode.AUTO_LAND:
                    self._enter(inp, FlightMode.AUTO_LAND, "motion capture still lost")
        elif self.t_mocap_lost is not None:
            self._say("motion capture back")
            self.t_mocap_lost = None
            fs.discard("mocap_land")

    def _gcs_failsafe(self, inp) -> None:
        st, fs = self.settings, self.failsafes
        if inp.gcs_age_s is not None and inp.gcs_age_s > st.gcs_timeout_s:
            if "gcs" not in fs:
                fs.add("gcs")
                if st.gcs_except_mission and self.mode is FlightMode.AUTO_MISSION:
                    self._say("failsafe: ground station lost; the mission flies on "
                              "(COM_DLL_EXCEPT)")
                else:
                    self._say(f"failsafe: ground station lost, action {st.gcs_action}")
                    self._failsafe_action(inp, st.gcs_action, "ground station lost")
        elif "gcs" in fs:
            fs.discard("gcs")
            self._say("ground station back")

    def _fence_failsafe(self, inp) -> None:
        st, fs = self.settings, self.failsafes
        out = outside_fence(inp.p_ned, st, self.fence)
        if out and "fence" not in fs:
            fs.add("fence")
            self._say(f"failsafe: geofence breach at {np.round(inp.p_ned, 2).tolist()}, "
                      f"action {st.fence_action}")
            self._failsafe_action(inp, st.fence_action, "geofence breach")
        elif not out:
            fs.discard("fence")

    @property
    def failsafe(self) -> str:
        """The active failsafes, comma-separated ('' when none)."""
        return ",".join(sorted(self.failsafes))

    @property
    def fence_breached(self) -> bool:
        return "fence" in self.failsafes

    def abort_landing(self, inp, why: str) -> None:
        """Hold where the drone can stop (stopping_point: moving at the rover's speed,
        a hold where it is was overshot and flown back to), at least the approach height
        over the rover, never further past the geofence box than it is."""
        g, st = self.guidance, self.settings
        stop = stopping_point(inp.p_ned, inp.v_ned, g.max_speed_mps, g.max_accel_mps2)
        lo = np.minimum(st.fence_min_ned_m, inp.p_ned)
        self.hold_ned = np.clip(stop, lo, np.maximum(st.fence_max_ned_m, inp.p_ned))
        if inp.rover_p_ned is not None:
            self.hold_ned[2] = min(self.hold_ned[2],
                                   inp.rover_p_ned[2] - g.landing.z_offset_m)
        self._set_mode(FlightMode.AUTO_LOITER, f"landing aborted: {why}")
