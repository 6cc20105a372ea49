"""The vehicle's MAVLink parameters: names, types, ranges, and how they map onto
the configuration dataclasses. Pure: no I/O except ``save``/``load`` of a file the
caller names.

Names follow PX4 where PX4 has the parameter (MIS_TAKEOFF_ALT, MPC_LAND_SPEED,
RTL_RETURN_ALT, COM_DISARM_LAND, COM_DISARM_PRFLT, FLW_TGT_HT); the rest are ours,
listed in the README. INT32 values travel bytewise in PARAM_VALUE's float (px4.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from sitl_vehicle.config import (FS_ACTION_NAMES, LANDING_RULES, GainParams, GuidanceParams,
                                 SaturationBounds, VehicleSettings)

FLOAT, INT = "REAL32", "INT32"


@dataclass(frozen=True)
class ParamSpec:
    name: str
    kind: str          # FLOAT or INT
    lo: float
    hi: float
    doc: str


def _choices(names: tuple[str, ...]) -> str:
    """'0 none, 1 hold, ...': an INT parameter's values, from config's name tuple."""
    return ", ".join(f"{i} {n}" for i, n in enumerate(names))


SPECS: list[ParamSpec] = [
    ParamSpec("EHGO_EPS_T", FLOAT, 1e-3, 1.0, "epsilon of the translational block"),
    ParamSpec("EHGO_EPS_R", FLOAT, 1e-3, 1.0, "epsilon of the rotational block"),
    ParamSpec("EHGO_EPS_C", FLOAT, 1e-3, 1.0, "epsilon of the rover block"),
    # EHGO_ALPHA1..4 are alpha4 of the 4-state rover block (Table 2); the 3-state blocks'
    # alpha3 is not a parameter: it is the gains file's, carried through unchanged
    ParamSpec("EHGO_ALPHA1", FLOAT, 1e-3, 1e3, "rover-block observer gain alpha4[0] (Table 2)"),
    ParamSpec("EHGO_ALPHA2", FLOAT, 1e-3, 1e3, "rover-block observer gain alpha4[1]"),
    ParamSpec("EHGO_ALPHA3", FLOAT, 1e-3, 1e3, "rover-block observer gain alpha4[2]"),
    ParamSpec("EHGO_ALPHA4", FLOAT, 1e-3, 1e3, "rover-block observer gain alpha4[3]"),
    ParamSpec("EHGO_ACT_MDL", INT, 0, 1, "1: rotor model (17) in the observer; 0: w_hat = w_des"),
    ParamSpec("EHGO_LATE_FUSE", INT, 0, 1, "1: late motion capture fused at its own time, "
              "estimate predicted to now; 0: extrapolated and fed as current"),
    ParamSpec("EHGO_EV_DELAY", FLOAT, 0.0, 150.0, "motion-capture latency known a priori (ms, "
              "as EKF2_EV_DELAY): the fallback for a source whose clock is not ours"),
    ParamSpec("EHGO_TAU_M", FLOAT, 1e-3, 1.0, "observer's ESC time constant (s)"),
    ParamSpec("CTL_BETA1", FLOAT, 1e-3, 1e3, "rotational gain beta1"),
    ParamSpec("CTL_BETA2", FLOAT, 1e-3, 1e3, "rotational gain beta2"),
    ParamSpec("CTL_GAMMA1", FLOAT, 1e-3, 1e3, "translational gain gamma1"),
    ParamSpec("CTL_GAMMA2", FLOAT, 1e-3, 1e3, "translational gain gamma2"),
    ParamSpec("CTL_DRHO", FLOAT, 1e-2, 100.0, "position error bound delta_rho of (51) (m)"),
    ParamSpec("CTL_TILT_MAX", FLOAT, 5.0, 80.0, "attitude reference clamp (deg)"),
    ParamSpec("CTL_LAG_TAU", FLOAT, 0.0, 1.0, "ESC-lag compensation time constant (s, 0 off)"),
    ParamSpec("CTL_DEFICIT_T", FLOAT, 0.0, 100.0, "thrust-deficit filter (s, 0 off)"),
    ParamSpec("SAT_RHO1", FLOAT, 1e-3, 1e4, "bound of rho1_hat (32) (m)"),
    ParamSpec("SAT_RHO2", FLOAT, 1e-3, 1e4, "bound of rho2_hat (m/s)"),
    ParamSpec("SAT_SIGRHO", FLOAT, 1e-3, 1e4, "bound of sigma_rho_hat (m/s^2)"),
    ParamSpec("SAT_XI1", FLOAT, 1e-3, 1e4, "bound of xi1_hat (rad)"),
    ParamSpec("SAT_XI2", FLOAT, 1e-3, 1e4, "bound of xi2_hat (rad/s)"),
    ParamSpec("SAT_VARSIG", FLOAT, 1e-3, 1e4, "bound of varsigma_xi_hat (rad/s^2)"),
    ParamSpec("SAT_PC1", FLOAT, 1e-3, 1e4, "bound of p_c1_hat (m)"),
    ParamSpec("SAT_PC2", FLOAT, 1e-3, 1e4, "bound of p_c2_hat (m/s)"),
    ParamSpec("SAT_PC3", FLOAT, 1e-3, 1e4, "bound of p_c3_hat (m/s^2)"),
    ParamSpec("SAT_SIGPC", FLOAT, 1e-3, 1e4, "bound of sigma_pc_hat (m/s^3)"),
    ParamSpec("REF_BW", FLOAT, 0.05, 50.0, "reference filter bandwidth (rad/s)"),
    ParamSpec("REF_VXY_MAX", FLOAT, 0.01, 50.0, "reference horizontal speed limit (m/s)"),
    ParamSpec("REF_VZ_MAX", FLOAT, 0.01, 50.0, "reference vertical speed limit (m/s)"),
    ParamSpec("REF_ACC_MAX", FLOAT, 0.01, 50.0, "reference acceleration limit (m/s^2)"),
    ParamSpec("LND_Z_OFF", FLOAT, 0.0, 20.0, "landing approach height above the platform (m)"),
    ParamSpec("LND_RADIUS", FLOAT, 0.001, 5.0, "handoff radius (m)"),
    ParamSpec("LND_RULE", INT, 0, len(LANDING_RULES) - 1,
              f"landing rule: {_choices(LANDING_RULES)}"),
    ParamSpec("LND_DWELL", FLOAT, 0.0, 30.0, "shaped rule: dwell inside the radius (s)"),
    ParamSpec("LND_DESC_SPD", FLOAT, 0.01, 5.0, "descent speed of the offset removal (m/s)"),
    ParamSpec("LND_PAUSE_R", FLOAT, 0.001, 5.0, "shaped rule: pause radius (m)"),
    ParamSpec("LND_FINAL_OFF", FLOAT, 0.0, 2.0, "offset end below the platform top (m)"),
    ParamSpec("MIS_TAKEOFF_ALT", FLOAT, 0.2, 100.0, "takeoff height (m)"),
    ParamSpec("MPC_LAND_SPEED", FLOAT, 0.05, 5.0, "landing descent speed (m/s)"),
    ParamSpec("RTL_RETURN_ALT", FLOAT, 0.2, 100.0, "return height above home (m)"),
    ParamSpec("COM_DISARM_LAND", FLOAT, 0.0, 60.0, "disarm this long after landing (s)"),
    ParamSpec("COM_DISARM_PRFLT", FLOAT, 0.0, 600.0, "disarm if no takeoff after arming (s)"),
    ParamSpec("FLW_TGT_HT", FLOAT, 0.0, 20.0, "follow-target height above the rover (m)"),
    ParamSpec("FS_MOCAP_TO", FLOAT, 0.01, 10.0, "motion capture lost after this (s)"),
    ParamSpec("FS_MOCAP_HOLD", FLOAT, 0.0, 30.0, "hold on the prediction this long, then land (s)"),
    ParamSpec("FS_GCS_TO", FLOAT, 0.5, 600.0, "ground station lost after this (s)"),
    ParamSpec("FS_GCS_ACT", INT, 0, len(FS_ACTION_NAMES) - 1,
              f"on GCS loss: {_choices(FS_ACTION_NAMES)}"),
    ParamSpec("COM_DLL_EXCEPT", INT, 0, 1, "GCS loss exceptions: bit 0 a mission flies on"),
    ParamSpec("SYS_FAILURE_EN", INT, 0, 1, "1: failure injection (MAV_CMD_INJECT_FAILURE) on"),
    ParamSpec("GF_ACTION", INT, 0, len(FS_ACTION_NAMES) - 1,
              f"on geofence breach: {_choices(FS_ACTION_NAMES)}"),
    ParamSpec("GF_X_MIN", FLOAT, -1e4, 1e4, "geofence box, north min (m)"),
    ParamSpec("GF_X_MAX", FLOAT, -1e4, 1e4, "geofence box, north max (m)"),
    ParamSpec("GF_Y_MIN", FLOAT, -1e4, 1e4, "geofence box, east min (m)"),
    ParamSpec("GF_Y_MAX", FLOAT, -1e4, 1e4, "geofence box, east max (m)"),
    ParamSpec("GF_Z_MIN", FLOAT, -1e4, 1e4, "geofence box, down min (m; -30 = 30 m up)"),
    ParamSpec("GF_Z_MAX", FLOAT, -1e4, 1e4, "geofence box, down max (m)"),
    ParamSpec("FS_POS_JUMP", FLOAT, 0.01, 100.0, "reject mocap samples this far from the estimate (m)"),
    ParamSpec("FS_ROVER_TO", FLOAT, 0.05, 10.0, "rover (LANDING_TARGET) lost after this (s)"),
    ParamSpec("COM_OF_LOSS_T", FLOAT, 0.0, 60.0, "offboard setpoints lost after this (s)"),
    ParamSpec("COM_OBL_RC_ACT", INT, 0, 7, "on offboard loss (PX4 values): 0 position hold, "
              "3 return, 4 land, 5 hold (1, 2, 6, 7 not supported here)"),
    # appended, so that the indices of the older ones (PARAM_VALUE.param_index) stay
    ParamSpec("EHGO_EV_SYNC", INT, 0, 1, "1: capture stamps within 0.5 s of our clock are "
              "taken as our clock and the latency measured; 0: EHGO_EV_DELAY only"),
    ParamSpec("EHGO_EPS_AUTO", INT, 0, 1, "1: epsilon scheduled on the measured motion-capture "
              "noise, EHGO_EPS_* its floor (core/adapt.py); 0: EHGO_EPS_* as they are"),
    ParamSpec("COM_ENVELOPE", INT, 0, 1, "1: the safety envelope (core/envelope.py): a landing "
              "that takes the loop out of it holds, a rover too fast to follow is refused"),
    ParamSpec("CTL_GAMMA_AUTO", INT, 0, 1, "1: gamma1, gamma2 scheduled on the observer's "
              "epsilon, CTL_GAMMA* their floor (core/adapt.py); 0: CTL_GAMMA* as they are"),
]
# COM_OBL_RC_ACT (PX4's numbers) <-> the action's name
OBL_ACTIONS = {0: "hold", 3: "rtl", 4: "land", 5: "hold"}
OBL_CODES = {"hold": 0, "rtl": 3, "land": 4}
BY_NAME = {s.name: s for s in SPECS}


class ParamError(ValueError):
    pass


class ParamStore:
    """Current parameter values, built from the configuration and settable by name."""

    def __init__(self, gains: GainParams, guidance: GuidanceParams, st: VehicleSettings):
        sat = gains.saturation
        la = guidance.landing
        self.values: dict[str, float] = {
            "EHGO_EPS_T": gains.eps_translational, "EHGO_EPS_R": gains.eps_rotational,
            "EHGO_EPS_C": gains.eps_rover, "EHGO_ALPHA1": gains.alpha4[0],
            "EHGO_ALPHA2": gains.alpha4[1], "EHGO_ALPHA3": gains.alpha4[2],
            "EHGO_ALPHA4": gains.alpha4[3], "EHGO_ACT_MDL": int(gains.actuator_model),
            "EHGO_TAU_M": gains.observer_motor_tau_s,
            "CTL_BETA1": gains.beta[0], "CTL_BETA2": gains.beta[1],
            "CTL_GAMMA1": gains.gamma[0], "CTL_GAMMA2": gains.gamma[1],
            "CTL_DRHO": gains.position_error_bound_m, "CTL_TILT_MAX": gains.max_tilt_deg,
            "CTL_LAG_TAU": gains.lag_compensation_tau_s,
            "CTL_DEFICIT_T": gains.thrust_deficit_filter_s,
            "SAT_RHO1": sat.rho1_m, "SAT_RHO2": sat.rho2_mps, "SAT_SIGRHO": sat.sigma_rho_mps2,
            "SAT_XI1": sat.xi1_rad, "SAT_XI2": sat.xi2_radps,
            "SAT_VARSIG": sat.varsigma_xi_radps2, "SAT_PC1": sat.pc1_m,
            "SAT_PC2": sat.pc2_mps, "SAT_PC3": sat.pc3_mps2, "SAT_SIGPC": sat.sigma_pc_mps3,
            "REF_BW": guidance.bandwidth_radps, "REF_VXY_MAX": guidance.max_speed_mps[0],
            "REF_VZ_MAX": guidance.max_speed_mps[2], "REF_ACC_MAX": guidance.max_accel_mps2,
            "LND_Z_OFF": la.z_offset_m, "LND_RADIUS": la.handoff_radius_m,
            "LND_RULE": LANDING_RULES.index(la.rule), "LND_DWELL": la.dwell_s,
            "LND_DESC_SPD": la.descent_speed_mps, "LND_PAUSE_R": la.pause_radius_m,
            "LND_FINAL_OFF": la.final_offset_m,
            "MIS_TAKEOFF_ALT": st.takeoff_alt_m, "MPC_LAND_SPEED": st.land_speed_mps,
            "RTL_RETURN_ALT": st.rtl_alt_m, "COM_DISARM_LAND": st.disarm_land_s,
            "COM_DISARM_PRFLT": st.disarm_preflight_s, "FLW_TGT_HT": st.follow_height_m,
            "FS_MOCAP_TO": st.mocap_timeout_s, "FS_MOCAP_HOLD": st.mocap_hold_s,
            "FS_GCS_TO": st.gcs_timeout_s, "FS_GCS_ACT": FS_ACTION_NAMES.index(st.gcs_action),
            "COM_DLL_EXCEPT": int(st.gcs_except_mission),
            "SYS_FAILURE_EN": int(st.failure_injection),
            "EHGO_LATE_FUSE": int(st.late_fusion),
            "EHGO_EV_DELAY": 1000.0 * st.mocap_delay_s,
            "EHGO_EV_SYNC": int(st.mocap_clock_sync),
            "EHGO_EPS_AUTO": int(gains.eps_schedule),
            "COM_ENVELOPE": int(gains.envelope),
            "CTL_GAMMA_AUTO": int(gains.gamma_schedule),
            "GF_ACTION": FS_ACTION_NAMES.index(st.fence_action),
            "GF_X_MIN": st.fence_min_ned_m[0], "GF_Y_MIN": st.fence_min_ned_m[1],
            "GF_Z_MIN": st.fence_min_ned_m[2], "GF_X_MAX": st.fence_max_ned_m[0],
            "GF_Y_MAX": st.fence_max_ned_m[1], "GF_Z_MAX": st.fence_max_ned_m[2],
            "FS_POS_JUMP": st.max_position_jump_m, "FS_ROVER_TO": st.rover_timeout_s,
            "COM_OF_LOSS_T": st.offboard_loss_s,
            "COM_OBL_RC_ACT": OBL_CODES[st.offboard_loss_action],
        }
        assert set(self.values) == set(BY_NAME)
        self._gains, self._guidance = gains, guidance
        self.version = 0          # bumped on every accepted change

    @property
    def names(self) -> list[str]:
        return [s.name for s in SPECS]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def get(self, name: str) -> float:
        if name not in self.values:
            raise ParamError(f"unknown parameter {name!r}")
        return self.values[name]

    def set(self, name: str, value: float) -> float:
        """Set one parameter; raises ParamError (and keeps the old value) when the
        name is unknown or the value is not finite, of the wrong type or out of range."""
        trial = dict(self.values)
        trial[name] = self._coerce(name, value)
        self._check(trial)
        self.values = trial
        self.version += 1
        return self.values[name]

    @staticmethod
    def _coerce(name: str, value: float) -> float | int:
        """One value checked on its own (name, type, range), as it is stored."""
        spec = BY_NAME.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        if not isinstance(value, (int, float)) or isinstance(value, bool) or \
                not math.isfinite(value):
            raise ParamError(f"{name}: value {value!r} is not a finite number")
        if spec.kind == INT:
            if float(value) != int(value):
                raise ParamError(f"{name}: {value} is not an integer")
            value = int(value)
        if not spec.lo <= value <= spec.hi:
            raise ParamError(f"{name}: {value} out of range [{spec.lo:g}, {spec.hi:g}]")
        return float(value) if spec.kind == FLOAT else int(value)

    @staticmethod
    def _check(v: dict) -> None:
        import numpy as np
        a = [v["EHGO_ALPHA1"], v["EHGO_ALPHA2"], v["EHGO_ALPHA3"], v["EHGO_ALPHA4"]]
        if not np.all(np.roots([1.0, *a]).real < 0):
            raise ParamError("EHGO_ALPHA*: the rover block's polynomial (31) would not be "
                             "Hurwitz")
        if v["COM_OBL_RC_ACT"] not in OBL_ACTIONS:
            raise ParamError(f"COM_OBL_RC_ACT: {v['COM_OBL_RC_ACT']} not supported here "
                             "(0 position hold, 3 return, 4 land, 5 hold)")
        if v["LND_PAUSE_R"] < v["LND_RADIUS"]:
            raise ParamError("LND_PAUSE_R must be at least LND_RADIUS")
        for ax in "XYZ":
            if v[f"GF_{ax}_MIN"] >= v[f"GF_{ax}_MAX"]:
                raise ParamError(f"GF_{ax}_MIN must be below GF_{ax}_MAX")

    # --- views as configuration dataclasses
    def gains(self) -> GainParams:
        """The gains file's gains with the parameters' values; alpha3 (no parameter) and
        observer_rate_hz are the file's."""
        v = self.values
        return replace(
            self._gains, beta=(v["CTL_BETA1"], v["CTL_BETA2"]),
            gamma=(v["CTL_GAMMA1"], v["CTL_GAMMA2"]), max_tilt_deg=v["CTL_TILT_MAX"],
            position_error_bound_m=v["CTL_DRHO"],
            alpha4=(v["EHGO_ALPHA1"], v["EHGO_ALPHA2"], v["EHGO_ALPHA3"], v["EHGO_ALPHA4"]),
            eps_translational=v["EHGO_EPS_T"], eps_rotational=v["EHGO_EPS_R"],
            eps_rover=v["EHGO_EPS_C"], actuator_model=bool(v["EHGO_ACT_MDL"]),
            observer_motor_tau_s=v["EHGO_TAU_M"], lag_compensation_tau_s=v["CTL_LAG_TAU"],
            thrust_deficit_filter_s=v["CTL_DEFICIT_T"],
            eps_schedule=bool(v["EHGO_EPS_AUTO"]), envelope=bool(v["COM_ENVELOPE"]),
            gamma_schedule=bool(v["CTL_GAMMA_AUTO"]),
            saturation=SaturationBounds(v["SAT_RHO1"], v["SAT_RHO2"], v["SAT_SIGRHO"],
                                        v["SAT_XI1"], v["SAT_XI2"], v["SAT_VARSIG"],
                                        v["SAT_PC1"], v["SAT_PC2"], v["SAT_PC3"],
                                        v["SAT_SIGPC"]))

    def guidance(self) -> GuidanceParams:
        v = self.values
        la = replace(self._guidance.landing, z_offset_m=v["LND_Z_OFF"],
                     handoff_radius_m=v["LND_RADIUS"], rule=LANDING_RULES[int(v["LND_RULE"])],
                     dwell_s=v["LND_DWELL"], descent_speed_mps=v["LND_DESC_SPD"],
                     pause_radius_m=v["LND_PAUSE_R"], final_offset_m=v["LND_FINAL_OFF"])
        return replace(self._guidance, bandwidth_radps=v["REF_BW"],
                       max_speed_mps=(v["REF_VXY_MAX"], v["REF_VXY_MAX"], v["REF_VZ_MAX"]),
                       max_accel_mps2=v["REF_ACC_MAX"], landing=la)

    def settings(self) -> VehicleSettings:
        v = self.values
        return VehicleSettings(
            takeoff_alt_m=v["MIS_TAKEOFF_ALT"], land_speed_mps=v["MPC_LAND_SPEED"],
            rtl_alt_m=v["RTL_RETURN_ALT"], disarm_land_s=v["COM_DISARM_LAND"],
            disarm_preflight_s=v["COM_DISARM_PRFLT"], follow_height_m=v["FLW_TGT_HT"],
            mocap_timeout_s=v["FS_MOCAP_TO"], mocap_hold_s=v["FS_MOCAP_HOLD"],
            gcs_timeout_s=v["FS_GCS_TO"], gcs_action=FS_ACTION_NAMES[int(v["FS_GCS_ACT"])],
            fence_action=FS_ACTION_NAMES[int(v["GF_ACTION"])],
            fence_min_ned_m=(v["GF_X_MIN"], v["GF_Y_MIN"], v["GF_Z_MIN"]),
            fence_max_ned_m=(v["GF_X_MAX"], v["GF_Y_MAX"], v["GF_Z_MAX"]),
            max_position_jump_m=v["FS_POS_JUMP"], rover_timeout_s=v["FS_ROVER_TO"],
            gcs_except_mission=bool(int(v["COM_DLL_EXCEPT"]) & 1),
            failure_injection=bool(v["SYS_FAILURE_EN"]),
            late_fusion=bool(v["EHGO_LATE_FUSE"]),
            mocap_delay_s=v["EHGO_EV_DELAY"] / 1000.0,
            mocap_clock_sync=bool(v["EHGO_EV_SYNC"]),
            offboard_loss_s=v["COM_OF_LOSS_T"],
            offboard_loss_action=OBL_ACTIONS[int(v["COM_OBL_RC_ACT"])])

    # --- files
    def save(self, path: str | Path) -> None:
        """QGroundControl-style text: one 'NAME<TAB>VALUE<TAB>TYPE' line per parameter."""
        lines = [f"{n}\t{self.values[n]!r}\t{BY_NAME[n].kind}" for n in self.names]
        Path(path).write_text("# ehgo-sitl parameters\n" + "\n".join(lines) + "\n")

    def load(self, path: str | Path) -> list[str]:
        """Load a file written by save(); every line is validated on its own, then the
        cross-checks (fence box, landing radii) on the whole set, so a file that save()
        wrote always loads; nothing changes if anything is bad. Returns the names that
        changed."""
        trial, order = dict(self.values), []
        for i, line in enumerate(Path(path).read_text().splitlines(), 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split("\t") if "\t" in line else line.split()
            if len(parts) < 2:
                raise ParamError(f"{path}:{i}: expected NAME VALUE")
            try:
                val = float(parts[1])
            except ValueError:
                raise ParamError(f"{path}:{i}: {parts[1]!r} is not a number") from None
            try:
                trial[parts[0]] = self._coerce(parts[0], val)
                order.append(parts[0])
            except ParamError as e:
                raise ParamError(f"{path}:{i}: {e}") from None
        try:
            self._check(trial)
        except ParamError as e:
            raise ParamError(f"{path}: {e}") from None
        changed = [n for n in dict.fromkeys(order) if trial[n] != self.values[n]]  # file order
        self.values = trial
        self.version += 1
        return changed
