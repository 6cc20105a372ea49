"""Feedback-linearizing output-feedback control, eqs. (23), (25)-(26), (33)-(36), (51).

All functions are pure and compiled with numba. Sign corrections from
docs/paper_notes.md item 1 (phi_r uses +u_y, and (25) is flipped accordingly) and item 3
(u_t uses the rover's acceleration estimate p_c3) are applied.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from sitl_vehicle.core.ehgo import PC3, RHO1, RHO2, SIG_PC, SIG_RHO, VARSIGMA, XI1, XI2
from sitl_vehicle.core.geometry import euler_rate_drift, mv, psi_inverse, r3

# The autopilot's scalar parameters, one vector ``sc`` (N_SC,) for the compiled code
# (autopilot.make_model fills it from the vehicle and gains files), by index:
SC_M = 0              # m, the mass (kg)
SC_G = 1              # g (m/s^2)
SC_CT = 2             # C_T of (15) (N per (rad/s)^2)
SC_B1, SC_B2 = 3, 4   # beta1, beta2 of (18)
SC_G1, SC_G2 = 5, 6   # gamma1, gamma2 of (23)
SC_DRHO = 7           # delta_rho of (51), the position-error bound (m)
SC_TILT = 8           # the limit on |phi_r| and |theta_r| (rad)
SC_WMIN = 9           # the rotor speed limits (rad/s)
SC_WMAX = 10
SC_AOBS = 11          # exp(-dt / tau_m) of the observer's rotor model (17), per tick
SC_ACT_MODEL = 12     # 1: the observer's rotor model (17) is on; 0: w_hat = w_des (Fig. 1)
SC_LAG_TAU = 13       # tau_c of the lag compensation through the rotor model (s), 0: off
SC_TAU_OBS = 14       # tau_m of the observer's rotor model (s)
SC_DT = 15            # the control period (s)
SC_DEFICIT_T = 16     # the thrust-deficit filter's time constant (s), 0: off
SC_G1Z, SC_G2Z = 17, 18   # gamma1, gamma2 of (23) on the vertical axis (the same as
                          # SC_G1, SC_G2 but where the horizontal ones are scheduled)
N_SC = 19

# What translational_control writes into ``out`` (N_TC,), by index:
TC_THETA_R = 0        # theta_r = (phi_r, theta_r, psi_r) of (23) (3)
TC_THETA_R_DOT = 3    # its rate, (25) (3)
TC_VFD = 6            # v_fd, the collective thrust (N)
TC_UT = 7             # u_t of (23)/(34) (3)
TC_E1 = 10            # the position error rho1_hat - o before the bound (51) (3)
N_TC = 13


@njit(cache=True)
def translational_control(chis: np.ndarray, offset: np.ndarray, thrust_N: float,
                          eul: np.ndarray, sc: np.ndarray, out: np.ndarray,
                          psi_r: float = 0.0, psi_dot: float = 0.0) -> None:
    """Attitude references, their rates and the collective thrust, eqs. (23), (25),
    (26), (34) with the error bound (51).

    (23) and (25) are written for psi_r = 0. For a heading reference ``psi_r`` (rate
    ``psi_dot``) u_t and its rate are taken in the heading's frame first, u' = Rz(-psi_r)
    u_t, du'/dt = Rz(-psi_r) du_t/dt + psi_dot [u'_y, -u'_x, 0]: with r3 of (11),
    Rz(-psi) r3(phi, theta, psi) = r3(phi, theta, 0), so (23) and (25) hold on u'. At
    psi_r = 0 the rotation is the identity and the numbers are the paper's.

    ``chis``: saturated estimate (30,). ``offset`` (12,): the controller-side
    reference offset o, do/dt, d2o/dt2, d3o/dt3 (NED), so that the tracked reference
    is p_r = p_c1 + o. ``thrust_N``: the collective thrust of the simulated rotors now.
    Writes ``out`` (N_TC,): theta_r(3), theta_r_dot(3), v_fd, u_t(3), e1(3) at TC_*.
    """
    m, g, drho = sc[SC_M], sc[SC_G], sc[SC_DRHO]
    r3v = r3(eul[0], eul[1], eul[2])
    u = np.empty(3)
    ud = np.empty(3)
    for i in range(3):
        g1, g2 = (sc[SC_G1], sc[SC_G2]) if i < 2 else (sc[SC_G1Z], sc[SC_G2Z])
        e1 = chis[RHO1 + i] - offset[i]
        s = math.tanh(e1 / drho)                       # (51): bounded position error
        e2 = chis[RHO2 + i] - offset[3 + i]
        u[i] = (-g1 * drho * s - g2 * e2 - chis[SIG_RHO + i]
                + chis[PC3 + i] + offset[6 + i])
        # (26) with sigma_rho_dot = 0: d/dt of each term of u_t
        acc = -thrust_N / m * r3v[i] + chis[SIG_RHO + i] + (g if i == 2 else 0.0)
        ud[i] = (-g1 * (1.0 - s * s) * e2 - g2 * (acc - chis[PC3 + i] - offset[6 + i])
                 + chis[SIG_PC + i] + offset[9 + i])
        out[TC_E1 + i] = e1
    u[2] -= g
    # Never ask for less than a fifth of gravity upward: keeps (23) well defined.
    if u[2] > -0.2 * g:
        u[2] = -0.2 * g
        ud[2] = 0.0
    ux, uy, uz = u[0], u[1], u[2]
    ud0, ud1 = ud[0], ud[1]
    if psi_r != 0.0 or psi_dot != 0.0:               # into the heading's frame
        c, s_ = math.cos(psi_r), math.sin(psi_r)
        ux, uy = c * u[0] + s_ * u[1], -s_ * u[0] + c * u[1]
        ud0 = c * ud[0] + s_ * ud[1] + psi_dot * uy
        ud1 = -s_ * ud[0] + c * ud[1] - psi_dot * ux
    sxz = ux * ux + uz * uz
    phi_r = math.atan(uy / math.sqrt(sxz))           # sign fixed (docs/paper_notes.md item 1)
    theta_r = math.atan(ux / uz)
    phi_dot = (ud1 * sxz - uy * (ux * ud0 + uz * ud[2])) / (
        math.sqrt(sxz) * (sxz + uy * uy))              # (25), sign flipped with (23)
    theta_dot = (ud0 * uz - ux * ud[2]) / sxz
    tilt = sc[SC_TILT]
    if abs(phi_r) > tilt:
        phi_r, phi_dot = math.copysign(tilt, phi_r), 0.0
    if abs(theta_r) > tilt:
        theta_r, theta_dot = math.copysign(tilt, theta_r), 0.0
    out[TC_THETA_R], out[TC_THETA_R + 1], out[TC_THETA_R + 2] = phi_r, theta_r, psi_r
    out[TC_THETA_R_DOT], out[TC_THETA_R_DOT + 1], out[TC_THETA_R_DOT + 2] = (
        phi_dot, theta_dot, psi_dot)
    out[TC_VFD] = -m * uz / (math.cos(phi_r) * math.cos(theta_r))
    out[TC_UT], out[TC_UT + 1], out[TC_UT + 2] = u[0], u[1], uz


@njit(cache=True)
def rotational_control(chis: np.ndarray, eul: np.ndarray, theta_r_dot: np.ndarray,
                       inertia: np.ndarray, sc: np.ndarray) -> np.ndarray:
    """Desired body torque (33): tau_d = G^-1(theta1) [u_r - f(xi, theta1, theta_r_dot)],
    u_r = -beta1 xi1 - beta2 xi2 - varsigma_xi, G^-1 = J Psi^-1. Returns (3,) N m."""
    ur = np.empty(3)
    for i in range(3):
        ur[i] = (-sc[SC_B1] * chis[XI1 + i] - sc[SC_B2] * chis[XI2 + i]
                 - chis[VARSIGMA + i])
    f = euler_rate_drift(eul, chis[XI2:XI2 + 3] + theta_r_dot, inertia)
    return inertia * mv(psi_inverse(eul[0], eul[1]), ur - f)


@njit(cache=True)
def allocate(v_fd: float, tau_d: np.ndarray, alloc_pinv: np.ndarray, sc: np.ndarray
             ) -> np.ndarray:
    """Squared rotor speeds by the minimum-energy solution (35), within motor limits.

    When a limit is hit, the yaw torque is given up first (scaled down), then the
    collective is shifted along the uniform null-space-free direction to keep roll
    and pitch authority, then each rotor is clipped. Returns w_sd (6,) in rad^2/s^2.
    """
    lo, hi = sc[SC_WMIN] ** 2, sc[SC_WMAX] ** 2
    ct = sc[SC_CT]
    base = (alloc_pinv[:, 0] * v_fd + alloc_pinv[:, 1] * tau_d[0]
            + alloc_pinv[:, 2] * tau_d[1]) / ct
    yaw = alloc_pinv[:, 3] * tau_d[2] / ct
    ws = base + yaw
    if ws.min() >= lo and ws.max() <= hi:
        return ws
    k = 1.0                                    # largest yaw fraction that fits
    for i in range(6):
        if yaw[i] > 0 and base[i] + yaw[i] > hi:
            k = min(k, max(0.0, (hi - base[i]) / yaw[i]))
        elif yaw[i] < 0 and base[i] + yaw[i] < lo:
            k = min(k, max(0.0, (lo - base[i]) / yaw[i]))
    ws = base + k * yaw
    wmin, wmax = ws.min(), ws.max()
    if wmax - wmin <= hi - lo:                 # shift the collective to fit
        if wmax > hi:
            ws -= wmax - hi
        elif wmin < lo:
            ws += lo - wmin
    for i in range(6):
        ws[i] = min(max(ws[i], lo), hi)
    return ws
