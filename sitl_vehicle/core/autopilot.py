"""One 100 Hz autopilot tick: simulated rotors (17), EHGO (29)-(32), control
(33)-(36); and the small stateful wrappers that the lockstep runner and the
real-time vehicle share.

The autopilot sees only what a flight controller would: the drone's measured
position and attitude, the measured position of its reference system (the rover
platform, or a fixed anchor), and the guidance offset. It never reads the plant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from sitl_vehicle.config import GainParams, VehicleParams
from sitl_vehicle.core.controller import (N_SC, N_TC, SC_ACT_MODEL, SC_AOBS, SC_B1, SC_B2,
                                          SC_CT, SC_DEFICIT_T, SC_DRHO, SC_DT, SC_G, SC_G1,
                                          SC_G1Z, SC_G2, SC_G2Z, SC_LAG_TAU, SC_M, SC_TAU_OBS, SC_TILT,
                                          SC_WMAX, SC_WMIN, TC_E1, TC_THETA_R,
                                          TC_THETA_R_DOT, TC_UT, TC_VFD, allocate,
                                          rotational_control, translational_control)
from sitl_vehicle.core.ehgo import (PC1, RHO1, XI1, XI2, EhgoMatrices, discretize, rebase,
                                    saturate, update_rotational, update_rover_estimator,
                                    update_translational_rover)
from sitl_vehicle.core.geometry import (allocation_matrix, euler_rate_drift, mv, psi_matrix,
                                        pseudo_inverse, r3, wrap_pi)

# the memory vector ``mem`` (N_MEM,) between ticks: the previous samples and the model
# inputs at the start of the current period (the first-order holds), by index:
MEM_P = 0             # the drone's last position measurement (3)
MEM_YC = 3            # the reference system's last position measurement (3)
MEM_URHO = 6          # u_rho at the start of the period (3)
MEM_YXI = 9           # the rotational block's last measurement theta1 - theta_r (3)
MEM_UXI = 12          # u_xi = f + G tau at the start of the period (3)
MEM_F = 15            # f of (8) at the start of the period (3)
MEM_DEFICIT = 18      # the low-passed thrust deficit (N)
MEM_VTARGET = 19      # the thrust the last allocation asked the rotors for (N)
# the heading reference psi_r and its rate (set by the caller before each tick; 0: the
# paper's psi_r = 0)
MEM_PSI, MEM_PSI_DOT = 20, 21
N_MEM = 22
# the diagnostics vector ``diag`` (N_DIAG,) each tick writes, by index (the lockstep
# series logs it as columns diag0...):
D_THETA_R = 0         # theta_r of (34) (3, rad)
D_THETA_R_DOT = 3     # its rate (25) (3, rad/s)
D_VFD = 6             # v_fd_hat, the collective thrust asked for (N)
D_UT = 7              # u_t_hat of (34) (3, m/s^2)
D_E1 = 10             # the position error rho1_hat - o, before the bound (51) (3, m)
D_TAU = 13            # tau_d_hat of (33) (3, N m)
D_NSAT = 16           # how many of the 30 estimates are at their bound (32)
D_WHAT = 17           # w_hat, the simulated rotor speeds (17) (6, rad/s)
D_URHO1 = 23          # u_rho = -v_f/m R3 + g e_z at the end of the period (3, m/s^2)
N_DIAG = 26


@dataclass(frozen=True)
class AutopilotModel:
    """Everything the compiled tick needs, derived once from the parameters."""
    mats: EhgoMatrices
    sc: np.ndarray
    inertia: np.ndarray
    alloc: np.ndarray
    alloc_pinv: np.ndarray
    sat: np.ndarray
    hover_speed_radps: float


def make_model(v: VehicleParams, g: GainParams) -> AutopilotModel:
    dt = 1.0 / g.observer_rate_hz
    sc = np.zeros(N_SC)
    sc[SC_M], sc[SC_G], sc[SC_CT] = v.mass_kg, v.gravity_mps2, v.thrust_coeff_N_per_radps2
    sc[SC_B1], sc[SC_B2] = g.beta
    sc[SC_G1], sc[SC_G2] = g.gamma
    sc[SC_G1Z], sc[SC_G2Z] = g.gamma if g.gamma_z is None else g.gamma_z
    sc[SC_DRHO], sc[SC_TILT] = g.position_error_bound_m, math.radians(g.max_tilt_deg)
    sc[SC_WMIN], sc[SC_WMAX] = v.motor_speed_min_radps, v.motor_speed_max_radps
    sc[SC_AOBS] = math.exp(-dt / g.observer_motor_tau_s)
    sc[SC_ACT_MODEL] = 1.0 if g.actuator_model else 0.0
    sc[SC_LAG_TAU], sc[SC_TAU_OBS], sc[SC_DT] = (g.lag_compensation_tau_s,
                                                 g.observer_motor_tau_s, dt)
    sc[SC_DEFICIT_T] = g.thrust_deficit_filter_s
    alloc = allocation_matrix(v.arm_length_m, v.drag_coeff_m, v.rotor_angles_deg,
                              v.rotor_spin)
    mats = discretize(g.alpha3, g.alpha4, g.eps_translational, g.eps_rotational,
                      g.eps_rover, dt)
    return AutopilotModel(mats, sc, np.array(v.inertia_diag_kgm2, float), alloc,
                          pseudo_inverse(alloc), g.saturation.as_array(),
                          v.hover_speed_radps)


@njit(cache=True)
def model_inputs(w_hat: np.ndarray, eul: np.ndarray, alloc: np.ndarray, sc: np.ndarray,
                 f_rot: np.ndarray, inertia: np.ndarray, u_rho: np.ndarray,
                 u_xi: np.ndarray) -> float:
    """Model inputs of the observer for simulated rotor speeds w_hat: the
    translational acceleration -v_f/m R3 + g e_z and the rotational f + G tau
    (rows of (30e)). Returns the collective thrust."""
    ws = w_hat * w_hat
    ft = sc[SC_CT] * mv(alloc, ws)
    rv = r3(eul[0], eul[1], eul[2])
    for i in range(3):
        u_rho[i] = -ft[0] / sc[SC_M] * rv[i]
    u_rho[2] += sc[SC_G]
    u_xi[:] = f_rot + mv(psi_matrix(eul[0], eul[1]), ft[1:4] / inertia)
    return ft[0]


@njit(cache=True)
def autopilot_tick(chi: np.ndarray, w_hat: np.ndarray, w_des: np.ndarray, mem: np.ndarray,
                   p_meas: np.ndarray, eul_meas: np.ndarray, yc_meas: np.ndarray,
                   offset: np.ndarray, phi_t: np.ndarray, q0_t: np.ndarray,
                   q1_t: np.ndarray, phi_r: np.ndarray, q0_r: np.ndarray,
                   q1_r: np.ndarray, alloc: np.ndarray, alloc_pinv: np.ndarray,
                   inertia: np.ndarray, sat: np.ndarray, sc: np.ndarray,
                   diag: np.ndarray) -> None:
    """One control period, in place on chi (30), w_hat (6), w_des (6), mem.

    Order (docs/paper_notes.md item 7): simulated rotors, translational and rover blocks,
    theta_r, rotational block, torques, allocation. ``w_des`` holds the previous
    command on entry and the new one on return.

    The arguments: the state it carries (``chi`` the EHGO estimate, layout in ehgo.py;
    ``w_hat`` the simulated rotor speeds (17); ``w_des`` the rotor command; ``mem``
    (N_MEM,) at MEM_*); this tick's measurements (``p_meas`` the drone's position,
    ``eul_meas`` its attitude, ``yc_meas`` the reference system's position) and
    ``offset`` (12,): o and its first three derivatives (controller.py); the discrete
    blocks (``phi_t``, ``q0_t``, ``q1_t``: translational + rover, ``phi_r``, ``q0_r``,
    ``q1_r``: rotational; ehgo.discretize); the model (``alloc`` M of (15),
    ``alloc_pinv`` M^+ of (35), ``inertia`` diag(J), ``sat`` the bounds k_chi of (32),
    ``sc`` the scalars at controller.SC_*); and ``diag`` (N_DIAG,), written at D_*.
    """
    v_asked = mem[MEM_VTARGET]    # thrust the last allocation asked the rotors for
    # (17): the simulated rotors over the last period (exact for the held command)
    if sc[SC_ACT_MODEL] > 0.5:
        a = sc[SC_AOBS]
        for i in range(6):
            w_hat[i] = w_des[i] + (w_hat[i] - w_des[i]) * a
    else:
        w_hat[:] = w_des                      # Fig. 1 ablation: w_hat = w_des
    u_rho_end = np.empty(3)
    u_xi_end = np.empty(3)
    thrust = model_inputs(w_hat, eul_meas, alloc, sc, mem[MEM_F:MEM_F + 3], inertia,
                          u_rho_end, u_xi_end)
    # blocks 1 and 3 with first-order-hold inputs
    w0 = np.empty((3, 3))
    w1 = np.empty((3, 3))
    for i in range(3):
        w0[0, i] = mem[MEM_P + i] - mem[MEM_YC + i]
        w0[1, i] = mem[MEM_YC + i]
        w0[2, i] = mem[MEM_URHO + i]
        w1[0, i] = p_meas[i] - yc_meas[i]
        w1[1, i] = yc_meas[i]
        w1[2, i] = u_rho_end[i]
    update_translational_rover(chi, phi_t, q0_t, q1_t, w0, w1)
    chis = saturate(chi, sat)
    tc = np.empty(N_TC)
    translational_control(chis, offset, thrust, eul_meas, sc, tc, mem[MEM_PSI],
                          mem[MEM_PSI_DOT])
    # block 2: its measurement is theta1 - theta_r with the new theta_r
    r0 = np.empty((2, 3))
    r1 = np.empty((2, 3))
    for i in range(3):
        r0[0, i] = mem[MEM_YXI + i]
        r0[1, i] = mem[MEM_UXI + i]
        r1[0, i] = wrap_pi(eul_meas[i] - tc[TC_THETA_R + i])
        r1[1, i] = u_xi_end[i]
    update_rotational(chi, phi_r, q0_r, q1_r, r0, r1)
    chis = saturate(chi, sat)
    theta_r_dot = tc[TC_THETA_R_DOT:TC_THETA_R_DOT + 3].copy()
    tau_d = rotational_control(chis, eul_meas, theta_r_dot, inertia, sc)
    # Thrust-deficit compensation: rotor-speed noise through the ESC lag delivers less
    # mean thrust (mean of w^2 after a low-pass < mean of the commanded w^2); the rotor
    # model shows the deficit, which is low-passed and added to the collective.
    if sc[SC_DEFICIT_T] > 0.0:
        k_f = min(1.0, sc[SC_DT] / sc[SC_DEFICIT_T])
        mem[MEM_DEFICIT] += k_f * (v_asked - thrust - mem[MEM_DEFICIT])
    ws = allocate(tc[TC_VFD] + mem[MEM_DEFICIT], tau_d, alloc_pinv, sc)
    mem[MEM_VTARGET] = sc[SC_CT] * ws.sum()
    lag = sc[SC_LAG_TAU]
    for i in range(6):
        target = math.sqrt(ws[i])
        if lag > 0.0:   # lag compensation through the rotor model (gains file)
            target = w_hat[i] + sc[SC_TAU_OBS] / lag * (target - w_hat[i])
        w_des[i] = min(max(target, sc[SC_WMIN]), sc[SC_WMAX])
    # inputs at the start of the next period
    f_rot = euler_rate_drift(eul_meas, chis[XI2:XI2 + 3] + theta_r_dot, inertia)
    w_start = w_hat if sc[SC_ACT_MODEL] > 0.5 else w_des
    u_rho0 = np.empty(3)
    u_xi0 = np.empty(3)
    model_inputs(w_start, eul_meas, alloc, sc, f_rot, inertia, u_rho0, u_xi0)
    for i in range(3):
        mem[MEM_P + i] = p_meas[i]
        mem[MEM_YC + i] = yc_meas[i]
        mem[MEM_URHO + i] = u_rho0[i]
        mem[MEM_YXI + i] = r1[0, i]
        mem[MEM_UXI + i] = u_xi0[i]
        mem[MEM_F + i] = f_rot[i]
    diag[D_THETA_R:D_THETA_R + 3] = tc[TC_THETA_R:TC_THETA_R + 3]
    diag[D_THETA_R_DOT:D_THETA_R_DOT + 3] = tc[TC_THETA_R_DOT:TC_THETA_R_DOT + 3]
    diag[D_VFD] = tc[TC_VFD]
    diag[D_UT:D_UT + 3] = tc[TC_UT:TC_UT + 3]
    diag[D_E1:D_E1 + 3] = tc[TC_E1:TC_E1 + 3]
    diag[D_TAU:D_TAU + 3] = tau_d
    n = 0
    for i in range(30):
        if abs(chi[i]) >= sat[i]:
            n += 1
    diag[D_NSAT] = n
    diag[D_WHAT:D_WHAT + 6] = w_hat
    diag[D_URHO1:D_URHO1 + 3] = u_rho_end    # the model input at the end of the period


class Autopilot:
    """The EHGO-based output-feedback autopilot with its memory between ticks."""

    def __init__(self, model: AutopilotModel):
        self.model = model
        self.chi = np.zeros(30)
        self.w_hat = np.zeros(6)
        self.w_des = np.zeros(6)
        self.mem = np.zeros(N_MEM)
        self.diag = np.zeros(N_DIAG)

    def reset(self, p_meas, eul_meas, yc_meas, rotors_spinning: bool,
              c_init: np.ndarray | None = None, w_init: float | None = None) -> None:
        """Initialise the estimate from the first measurements (at rest). The rotors
        start at hover speed (``rotors_spinning``), at ``w_init``, or stopped."""
        chi = np.zeros(30)
        if c_init is not None:
            chi[PC1:PC1 + 12] = np.asarray(c_init, float).ravel()
        chi[RHO1:RHO1 + 3] = np.asarray(p_meas) - chi[PC1:PC1 + 3]
        chi[XI1:XI1 + 3] = np.asarray(eul_meas)
        self.chi = chi
        w0 = self.model.hover_speed_radps if rotors_spinning else (w_init or 0.0)
        self.w_hat[:] = w0
        self.w_des[:] = w0
        mem = np.zeros(N_MEM)
        mem[MEM_P:MEM_P + 3] = p_meas
        mem[MEM_YC:MEM_YC + 3] = yc_meas
        mem[MEM_YXI:MEM_YXI + 3] = eul_meas
        u_rho, u_xi = np.empty(3), np.empty(3)
        model_inputs(self.w_hat, np.asarray(eul_meas, float), self.model.alloc,
                     self.model.sc, np.zeros(3), self.model.inertia, u_rho, u_xi)
        mem[MEM_URHO:MEM_URHO + 3], mem[MEM_UXI:MEM_UXI + 3] = u_rho, u_xi
        mem[MEM_VTARGET] = 6 * self.model.sc[SC_CT] * w0 * w0
        self.mem = mem

    def tick(self, p_meas: np.ndarray, eul_meas: np.ndarray, yc_meas: np.ndarray,
             offset: np.ndarray, predict: bool = False) -> np.ndarray:
        """One period. ``predict``: the drone's position measurement of this tick has
        not arrived (it is late): blocks 1 and 3 run as the predictor (ehgo.
        predictor_system), and ``p_meas`` only fills the first-order hold's memory."""
        m = self.model
        mt = m.mats
        phi, q0, q1 = (mt.phi_p, mt.q0_p, mt.q1_p) if predict else (mt.phi_t, mt.q0_t, mt.q1_t)
        autopilot_tick(self.chi, self.w_hat, self.w_des, self.mem, p_meas, eul_meas,
                       yc_meas, offset, phi, q0, q1, mt.phi_r, mt.q0_r,
                       mt.q1_r, m.alloc, m.alloc_pinv, m.inertia, m.sat, m.sc, self.diag)
        return self.w_des

    def rebase(self, c_new: np.ndarray, yc_prev: np.ndarray) -> None:
        """Switch the reference system (see ehgo.rebase); ``yc_prev`` is the new
        reference's previous measurement, for the first-order hold."""
        self.chi = rebase(self.chi, c_new)
        self.mem[MEM_YC:MEM_YC + 3] = yc_prev

    def set_yaw_error(self, xi_psi: float) -> None:
        """The rotational block's yaw error and its last yaw measurement (theta1 -
        theta_r of block 2), after a reset, for a heading reference other than 0."""
        self.chi[XI1 + 2] = xi_psi
        self.mem[MEM_YXI + 2] = xi_psi

    def reseat(self, delta: np.ndarray) -> None:
        """Move the position estimate by ``delta`` (and the first-order hold's last
        sample with it): after a measurement gap, so the next innovation is a normal
        one, not the gap's accumulated drift (which would peak the observer)."""
        self.chi[RHO1:RHO1 + 3] += delta
        self.mem[MEM_P:MEM_P + 3] += delta

    def set_model(self, model: AutopilotModel) -> None:
        """New gains from the next tick on; the estimate is kept, so the motor
        commands do not jump (the discrete matrices are rebuilt here, once)."""
        self.model = model

    def p_hat(self) -> np.ndarray:
        """The drone's own position estimate, rho1_hat + p_c1_hat (NED, m)."""
        return self.chi[0:3] + self.chi[PC1:PC1 + 3]


def chain_predict(c: np.ndarray, tau_s: float) -> np.ndarray:
    """The rover block's model (30c-d: an integrator chain p, v, a, jerk with the jerk
    held) advanced by ``tau_s`` (back in time for tau_s < 0), exactly: a new (4, 3)."""
    t2, t3 = tau_s * tau_s / 2.0, tau_s ** 3 / 6.0
    out = np.empty((4, 3))
    out[0] = c[0] + tau_s * c[1] + t2 * c[2] + t3 * c[3]
    out[1] = c[1] + tau_s * c[2] + t2 * c[3]
    out[2] = c[2] + tau_s * c[3]
    out[3] = c[3]
    return out


class RoverEstimator:
    """The rover block run on its own (same matrices as block 3), always on, so
    that a switch to tracking the rover starts from a converged estimate.

    The rover block is lightly damped (damping ratio ~0.1 with Table 2's alpha,
    docs/paper_notes.md item 8) and rings for seconds after a poor start, so it is
    initialised from the first two samples: position, and velocity by a finite
    difference (P3: "initialise it well").

    With a motion-capture latency (``lead_s`` > 0) the filter runs on the samples at
    their own time, ``lead_s`` behind the tick (``c_d``), and ``c`` is its model's
    prediction to the tick (chain_predict): fed the samples extrapolated to the tick
    from the last two instead, a 50 ms latency multiplied their noise by 8 (the
    extrapolation over 5 sample periods), and with 1 mm of noise the estimate's
    acceleration stood 3 m/s^2 off when a landing started from it (a 62 deg tilt
    within 0.4 s, measured)."""

    def __init__(self, mats: EhgoMatrices, dt_s: float):
        self.mats = mats
        self.dt_s = dt_s
        self.c = np.zeros((4, 3))       # the estimate at the tick
        self.c_d = self.c               # the filter's own state (lead_s behind c)
        self.lead_s = 0.0
        self.y_prev = np.zeros(3)
        self.n_samples = 0

    def restart(self, c: np.ndarray) -> None:
        """Take ``c`` (4, 3: p, v, a, jerk, at the tick) as the estimate, its position
        as the first-order hold's last sample, so the next update has no step in it."""
        self.c[:] = c
        if self.lead_s > 0.0:
            self.c_d = chain_predict(self.c, -self.lead_s)
        self.y_prev = self.c_d[0].copy()

    def translate(self, dp: np.ndarray) -> None:
        """Move the estimate and its memory (the first-order hold's last sample) by
        ``dp``: the same filter, in a world shifted by ``dp``."""
        self.c[0] += dp
        if self.c_d is not self.c:
            self.c_d[0] += dp
        self.y_prev = self.y_prev + dp

    def set_lead(self, lead_s: float) -> None:
        """Run the filter ``lead_s`` behind the tick from now on (0: at the tick)."""
        if lead_s == self.lead_s:
            return
        if lead_s > 0.0:
            self.c_d = chain_predict(self.c, -lead_s)
            if self.n_samples:
                self.y_prev = self.c_d[0].copy()
        else:
            self.c_d = self.c
            self.y_prev = self.c[0].copy()
        self.lead_s = lead_s

    def update(self, y: np.ndarray) -> None:
        """``y``: the rover's position at the tick, or ``lead_s`` before it."""
        y = np.asarray(y, float)
        f = self.c_d
        if self.n_samples < 2:
            if self.n_samples == 1:
                f[1] = (y - self.y_prev) / self.dt_s
            f[0] = y
            f[2:] = 0.0
        else:
            update_rover_estimator(f, self.mats.phi_c, self.mats.q0_c,
                                   self.mats.q1_c, self.y_prev, y)
        self.y_prev = y.copy()
        self.n_samples += 1
        if self.lead_s > 0.0:
            self.c[:] = chain_predict(f, self.lead_s)
