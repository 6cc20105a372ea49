"""Kinematics and the rotor allocation of the hexrotor (paper eqs. 2, 8, 11, 15, 35).

Frames: NED world, FRD body, ZYX Euler angles ``eul = [phi, theta, psi]`` in rad.
All functions are pure and compiled with numba (``cache=True``): the lockstep
simulation and the real-time vehicle call the same machine code.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def mv(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a @ x for small matrices (loops: no BLAS call overhead, no scipy needed)."""
    n, m = a.shape
    out = np.zeros(n)
    for i in range(n):
        s = 0.0
        for j in range(m):
            s += a[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True)
def mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for small matrices."""
    n, m = a.shape
    p = b.shape[1]
    out = np.zeros((n, p))
    for i in range(n):
        for k in range(m):
            aik = a[i, k]
            for j in range(p):
                out[i, j] += aik * b[k, j]
    return out


@njit(cache=True)
def psi_matrix(phi: float, theta: float) -> np.ndarray:
    """Psi of eq. (2): Euler-angle rates = Psi @ body rates. Shape (3, 3)."""
    sp, cp = math.sin(phi), math.cos(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = 1.0, sp * tt, cp * tt
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cp, -sp
    out[2, 0], out[2, 1], out[2, 2] = 0.0, sp / ct, cp / ct
    return out


@njit(cache=True)
def psi_inverse(phi: float, theta: float) -> np.ndarray:
    """Psi^-1 of eq. (2): body rates = Psi^-1 @ Euler-angle rates. Shape (3, 3)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, -st
    out[1, 0], out[1, 1], out[1, 2] = 0.0, cp, sp * ct
    out[2, 0], out[2, 1], out[2, 2] = 0.0, -sp, cp * ct
    return out


@njit(cache=True)
def psi_dot(phi: float, theta: float, phi_dot: float, theta_dot: float) -> np.ndarray:
    """Time derivative of Psi (used in eqs. 3 and 8). Shape (3, 3)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct, tt = math.sin(theta), math.cos(theta), math.tan(theta)
    sec2 = 1.0 / (ct * ct)
    out = np.zeros((3, 3))
    out[0, 1] = cp * tt * phi_dot + sp * sec2 * theta_dot
    out[0, 2] = -sp * tt * phi_dot + cp * sec2 * theta_dot
    out[1, 1] = -sp * phi_dot
    out[1, 2] = -cp * phi_dot
    out[2, 1] = cp / ct * phi_dot + sp * st * sec2 * theta_dot
    out[2, 2] = -sp / ct * phi_dot + cp * st * sec2 * theta_dot
    return out


@njit(cache=True)
def r3(phi: float, theta: float, psi: float) -> np.ndarray:
    """Third column of the body-to-NED rotation, eq. (11). Shape (3,)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    out = np.empty(3)
    out[0] = cp * st * cs + sp * ss
    out[1] = cp * st * ss - sp * cs
    out[2] = cp * ct
    return out


@njit(cache=True)
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True)
def euler_rate_drift(eul: np.ndarray, eul_rate: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """f of eq. (8) with theta2 = xi2 + theta_r_dot given as ``eul_rate``:

    f = Psi_dot Psi^-1 theta2 - Psi J^-1 (Omega x J Omega),  Omega = Psi^-1 theta2.
    ``inertia`` is diag(J) (3,). Returns (3,) in rad/s^2.
    """
    pinv = psi_inverse(eul[0], eul[1])
    omega = mv(pinv, eul_rate)
    jw = inertia * omega
    gyro = cross(omega, jw) / inertia
    return mv(psi_dot(eul[0], eul[1], eul_rate[0], eul_rate[1]), omega) \
        - mv(psi_matrix(eul[0], eul[1]), gyro)


@njit(cache=True)
def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


def allocation_matrix(arm_length_m: float, drag_coeff_m: float,
                      rotor_angles_deg, rotor_spin) -> np.ndarray:
    """M of eq. (15), rebuilt from the geometry (docs/paper_notes.md item 5), shape (4, n).

    Rotor i sits at (r cos a_i, r sin a_i) in the body FRD plane. Rows: collective
    thrust [1 ... 1], roll -y_i, pitch +x_i, yaw C_D * spin_i; so that
    [v_f; tau] = C_T M w_s with w_s the squared rotor speeds.
    """
    a = np.deg2rad(np.asarray(rotor_angles_deg, dtype=float))
    x, y = arm_length_m * np.cos(a), arm_length_m * np.sin(a)
    return np.vstack([np.ones_like(a), -y, x, drag_coeff_m * np.asarray(rotor_spin, float)])


def pseudo_inverse(m: np.ndarray) -> np.ndarray:
    """Minimum-energy right inverse M^T (M M^T)^-1 of eq. (35), shape (n, 4)."""
    return m.T @ np.linalg.inv(m @ m.T)


def norm(v: np.ndarray) -> float:
    """float(np.linalg.norm(v)) of a float64 vector, to the last bit (the same square
    root of the same dot product), without numpy's dispatch: the core's per-tick norms."""
    x = np.asarray(v)
    if x.dtype is not _FLOAT64:
        return float(np.linalg.norm(x))
    x = x.ravel(order="K")                   # as np.linalg.norm does, for any ndim
    return math.sqrt(x.dot(x))


_FLOAT64 = np.dtype(np.float64)


@njit(cache=True)
def hypot_xy(a: np.ndarray, b: np.ndarray) -> float:
    """float(np.hypot(*(a[0:2] - b[0:2]))): the horizontal distance (numba's np.hypot
    calls the same libm hypot as numpy's)."""
    return np.hypot(a[0] - b[0], a[1] - b[1])


def euler_to_quaternion(eul) -> np.ndarray:
    """ZYX Euler angles -> quaternion [w, x, y, z] (body FRD to NED)."""
    return np.array(euler_to_quaternion_tuple(*map(float, eul)))


def euler_to_quaternion_tuple(phi: float, theta: float, psi: float) -> tuple:
    """euler_to_quaternion on plain floats, as a tuple (w, x, y, z)."""
    phi, theta, psi = 0.5 * phi, 0.5 * theta, 0.5 * psi
    cr, sr = math.cos(phi), math.sin(phi)
    cp, sp = math.cos(theta), math.sin(theta)
    cy, sy = math.cos(psi), math.sin(psi)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quaternion_to_euler(q) -> np.ndarray:
    """Quaternion [w, x, y, z] -> ZYX Euler angles [phi, theta, psi]."""
    w, x, y, z = (float(v) for v in q)
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([phi, theta, psi])
