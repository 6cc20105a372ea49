"""The 30-state extended high-gain observer, eqs. (27)-(32), discretized for 100 Hz.

Estimate layout ``chi`` (30,), as in (28):
rho1(0:3) rho2(3:6) sigma_rho(6:9) | xi1(9:12) xi2(12:15) varsigma_xi(15:18) |
p_c1(18:21) p_c2(21:24) p_c3(24:27) sigma_pc(27:30).

Discretization (docs/paper_notes.md P1, P2). Each block is linear in its states once the
model input is known, and the three axes share the same scalar matrices, so per axis

    translational + rover block (7 states, coupled by the -p_c3 term of (30d)):
        z = [rho1, rho2, sigma_rho, p_c1, p_c2, p_c3, sigma_pc]
        inputs w = [y_rho, y_c, u_rho],  u_rho = -v_f/m R3(theta1) + g e_z
    rotational block (3 states):
        z = [xi1, xi2, varsigma],  inputs w = [y_xi, u_xi],  u_xi = f + G tau_hat

    dz/dt = F z + Gw w(t),  F = A - H C  (Hurwitz by (31)).

We use the *exact* discretization of this linear system with every input treated as
a first-order hold between the previous and the newest sample:

    z_k = Phi z_{k-1} + (Gamma1 - Gamma2) w_{k-1} + Gamma2 w_k,

with Phi = exp(F h) and Gamma1, Gamma2 from one matrix exponential of an augmented
matrix. It is stable for any epsilon (the eigenvalues of Phi are exp(lambda h), so
|.| < 1 whenever F is Hurwitz, while forward Euler needs h < 2 eps / 9.33), and it is
exact for measurements that are linear in time over a tick, so a rover moving at
constant speed is estimated without the bias that a held measurement causes (P2).
The p_c3 coupling stays inside F (docs/paper_notes.md item 6).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from sitl_vehicle.core.geometry import mm

RHO1, RHO2, SIG_RHO, XI1, XI2, VARSIGMA, PC1, PC2, PC3, SIG_PC = range(0, 30, 3)


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a degree-24 Taylor series
    (double precision for the small matrices used here)."""
    norm = np.linalg.norm(a, 1)
    s = max(0, int(np.ceil(np.log2(norm / 0.5))) if norm > 0.5 else 0)
    b = a / (2.0 ** s)
    out = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 25):
        term = term @ b / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def foh_discretize(f: np.ndarray, g: np.ndarray, h: float):
    """Exact discretization of dz/dt = F z + G w with w linear over [0, h].

    Returns (Phi, Q0, Q1) with z(h) = Phi z(0) + Q0 w(0) + Q1 w(h)."""
    n, m = g.shape
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n] = f * h
    aug[:n, n:n + m] = g * h
    aug[n:n + m, n + m:] = np.eye(m)
    e = expm(aug)
    phi, gam1, gam2 = e[:n, :n], e[:n, n:n + m], e[:n, n + m:]
    return phi, gam1 - gam2, gam2


def hgo_gains(alpha, eps: float) -> np.ndarray:
    """H of (30b)/(30c), per axis: alpha_j / eps^j."""
    return np.array([a / eps ** (j + 1) for j, a in enumerate(alpha)])


def translational_rover_system(alpha3, alpha4, eps_t: float, eps_c: float):
    """Continuous (F, G) of the coupled translational + rover block, per axis."""
    h = hgo_gains(alpha3, eps_t)
    k = hgo_gains(alpha4, eps_c)
    f = np.zeros((7, 7))
    f[0, 1] = f[1, 2] = 1.0
    f[1, 5] = -1.0                     # rho2_dot contains -p_c3 (30d)
    f[0:3, 0] = -h
    f[3, 4] = f[4, 5] = f[5, 6] = 1.0
    f[3:7, 3] = -k
    g = np.zeros((7, 3))
    g[0:3, 0] = h
    g[3:7, 1] = k
    g[1, 2] = 1.0
    return f, g


def predictor_system(alpha3, alpha4, eps_t: float, eps_c: float):
    """The translational + rover block with its measurements taken out, for the
    ticks whose motion capture has not arrived yet (fusion.DelayedFusion): the
    innovation terms of y_rho and y_c are zero, the drone runs on its model (30a-c:
    u_rho and the held disturbance sigma_rho), and the reference at constant
    velocity. Its acceleration and jerk estimates (the lightly damped block,
    docs/paper_notes.md item 8) are held, not integrated: open loop over 150 ms they moved a
    stalled rover's estimate by 10+ cm (measured). The -p_c3 coupling of (30d) goes
    with them, so the drone's own prediction p = rho1 + p_c1 still accelerates at
    u_rho + sigma_rho exactly."""
    f, g = translational_rover_system(alpha3, alpha4, eps_t, eps_c)
    f[0:3, 0] = 0.0          # no drone innovation
    f[3:7, 3] = 0.0          # no rover innovation
    g[:, 0:2] = 0.0
    f[1, 5] = 0.0            # rho2_dot without -p_c3 ...
    f[4, 5] = f[5, 6] = 0.0  # ... and p_c2, p_c3 held
    return f, g


def rotational_system(alpha3, eps_r: float):
    """Continuous (F, G) of the rotational block, per axis."""
    h = hgo_gains(alpha3, eps_r)
    f = np.zeros((3, 3))
    f[0, 1] = f[1, 2] = 1.0
    f[:, 0] = -h
    g = np.zeros((3, 2))
    g[:, 0] = h
    g[1, 1] = 1.0
    return f, g


def rover_system(alpha4, eps_c: float):
    """Continuous (F, G) of the standalone rover estimator (same as block 3)."""
    k = hgo_gains(alpha4, eps_c)
    f = np.zeros((4, 4))
    f[0, 1] = f[1, 2] = f[2, 3] = 1.0
    f[:, 0] = -k
    return f, k.reshape(4, 1)


@dataclass(frozen=True)
class EhgoMatrices:
    """Discrete matrices of the three blocks, built once per gain set."""
    phi_t: np.ndarray
    q0_t: np.ndarray
    q1_t: np.ndarray
    phi_r: np.ndarray
    q0_r: np.ndarray
    q1_r: np.ndarray
    phi_c: np.ndarray
    q0_c: np.ndarray
    q1_c: np.ndarray
    phi_p: np.ndarray       # the predictor (block 1 without the drone's measurement)
    q0_p: np.ndarray
    q1_p: np.ndarray


def discretize(alpha3, alpha4, eps_t: float, eps_r: float, eps_c: float,
               dt_s: float) -> EhgoMatrices:
    t = foh_discretize(*translational_rover_system(alpha3, alpha4, eps_t, eps_c), dt_s)
    r = foh_discretize(*rotational_system(alpha3, eps_r), dt_s)
    c = foh_discretize(*rover_system(alpha4, eps_c), dt_s)
    p = foh_discretize(*predictor_system(alpha3, alpha4, eps_t, eps_c), dt_s)
    return EhgoMatrices(*t, *r, *c, *p)


def spectral_radius(m: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(m))))


@njit(cache=True)
def saturate(chi: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Eq. (32): each estimate clipped to +-k_chi."""
    out = np.empty(30)
    for i in range(30):
        out[i] = min(max(chi[i], -bounds[i]), bounds[i])
    return out


@njit(cache=True)
def update_translational_rover(chi: np.ndarray, phi: np.ndarray, q0: np.ndarray,
                               q1: np.ndarray, w0: np.ndarray, w1: np.ndarray) -> None:
    """One tick of blocks 1 and 3, in place. w0, w1: (3 inputs, 3 axes) at the
    previous and the newest sample: rows y_rho, y_c, u_rho."""
    z = np.empty((7, 3))
    for ax in range(3):
        for j in range(3):
            z[j, ax] = chi[3 * j + ax]
            z[3 + j, ax] = chi[PC1 + 3 * j + ax]
        z[6, ax] = chi[SIG_PC + ax]
    zn = mm(phi, z) + mm(q0, w0) + mm(q1, w1)
    for ax in range(3):
        for j in range(3):
            chi[3 * j + ax] = zn[j, ax]
            chi[PC1 + 3 * j + ax] = zn[3 + j, ax]
        chi[SIG_PC + ax] = zn[6, ax]


@njit(cache=True)
def update_rotational(chi: np.ndarray, phi: np.ndarray, q0: np.ndarray, q1: np.ndarray,
                      w0: np.ndarray, w1: np.ndarray) -> None:
    """One tick of block 2, in place. w0, w1: (2, 3): rows y_xi, u_xi."""
    z = np.empty((3, 3))
    for ax in range(3):
        for j in range(3):
            z[j, ax] = chi[XI1 + 3 * j + ax]
    zn = mm(phi, z) + mm(q0, w0) + mm(q1, w1)
    for ax in range(3):
        for j in range(3):
            chi[XI1 + 3 * j + ax] = zn[j, ax]


@njit(cache=True)
def update_rover_estimator(c: np.ndarray, phi: np.ndarray, q0: np.ndarray, q1: np.ndarray,
                           y0: np.ndarray, y1: np.ndarray) -> None:
    """One tick of the standalone rover estimator ``c`` (4, 3), in place."""
    c[:, :] = mm(phi, c) + mm(q0, y0.reshape(1, 3)) + mm(q1, y1.reshape(1, 3))


def rebase(chi: np.ndarray, c_new: np.ndarray) -> np.ndarray:
    """Change the reference system (rover, or a fixed anchor) without a jump.

    Block 3 takes the new reference's estimate ``c_new`` (4, 3: p, v, a, jerk) and
    block 1 is shifted so that the drone's own estimate p_hat = rho1_hat + p_c1_hat
    (and its velocity) is unchanged: a change of coordinates, not a kick, so nothing
    peaks (docs/paper_notes.md item 6, P3). Returns the new chi."""
    out = chi.copy()
    out[RHO1:RHO1 + 3] += chi[PC1:PC1 + 3] - c_new[0]
    out[RHO2:RHO2 + 3] += chi[PC2:PC2 + 3] - c_new[1]
    out[PC1:PC1 + 3], out[PC2:PC2 + 3] = c_new[0], c_new[1]
    out[PC3:PC3 + 3], out[SIG_PC:SIG_PC + 3] = c_new[2], c_new[3]
    return out
