"""Kinematics and allocation: Psi (2), R3 (11), M (15) and its pseudo-inverse (35)."""
import math

import numpy as np
from numpy.testing import assert_allclose

from sitl_vehicle.core.geometry import (allocation_matrix, euler_to_quaternion, psi_dot,
                                   psi_inverse, psi_matrix, pseudo_inverse,
                                   quaternion_to_euler, r3)

RNG = np.random.default_rng(0)


def rot_zyx(phi, theta, psi):
    cx, sx, cy, sy, cz, sz = (math.cos(phi), math.sin(phi), math.cos(theta),
                              math.sin(theta), math.cos(psi), math.sin(psi))
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def test_psi_inverse_is_inverse_and_maps_body_rates():
    for _ in range(50):
        phi, theta = RNG.uniform(-1.2, 1.2, 2)
        assert_allclose(psi_matrix(phi, theta) @ psi_inverse(phi, theta), np.eye(3),
                        atol=1e-12)
    # Euler rates from body rates agree with the rotation-matrix kinematics
    phi, theta, psi = 0.3, -0.4, 0.7
    om = np.array([0.2, -0.5, 0.9])
    deul = psi_matrix(phi, theta) @ om
    h = 1e-6
    r0 = rot_zyx(phi, theta, psi)
    r1 = rot_zyx(*(np.array([phi, theta, psi]) + h * deul))
    skew = r0.T @ (r1 - r0) / h              # = [omega]x in the body frame
    assert_allclose([skew[2, 1], skew[0, 2], skew[1, 0]], om, atol=1e-5)


def test_psi_dot_is_the_time_derivative_of_psi():
    phi, theta, dphi, dtheta = 0.2, 0.5, 0.7, -0.3
    h = 1e-6
    num = (psi_matrix(phi + h * dphi, theta + h * dtheta)
           - psi_matrix(phi - h * dphi, theta - h * dtheta)) / (2 * h)
    assert_allclose(psi_dot(phi, theta, dphi, dtheta), num, atol=1e-7)


def test_r3_is_third_column_of_rotation():
    for _ in range(50):
        e = RNG.uniform(-1.3, 1.3, 3)
        assert_allclose(r3(*e), rot_zyx(*e)[:, 2], atol=1e-12)


def test_allocation_matrix_rebuilt_from_geometry():
    m = allocation_matrix(0.275, 0.1, [30, 90, 150, 210, 270, 330], [1, -1, 1, -1, 1, -1])
    assert m.shape == (4, 6)
    assert_allclose(m[0], np.ones(6))
    # rotor 1 (front right, 30 deg): x = r cos 30 > 0, y = r sin 30 > 0
    assert_allclose(m[1, 0], -0.275 * 0.5)           # roll = -y
    assert_allclose(m[2, 0], 0.275 * math.sqrt(3) / 2)  # pitch = +x
    assert_allclose(m[1, 1], -0.275)                  # rotor 2 at 90 deg: pure roll
    assert_allclose(m[3], 0.1 * np.array([1, -1, 1, -1, 1, -1]))
    # a hexacopter X is balanced: equal speeds give thrust only
    assert_allclose(m @ np.ones(6), [6, 0, 0, 0], atol=1e-12)


def test_pseudo_inverse_is_minimum_energy_right_inverse():
    m = allocation_matrix(0.275, 0.1, [30, 90, 150, 210, 270, 330], [1, -1, 1, -1, 1, -1])
    mp = pseudo_inverse(m)
    assert_allclose(m @ mp, np.eye(4), atol=1e-12)
    assert_allclose(mp, np.linalg.pinv(m), atol=1e-12)
    # minimum norm: any other solution differs by a null-space vector
    b = np.array([18.0, 0.3, -0.2, 0.05])
    x0 = mp @ b
    null = np.linalg.svd(m)[2][4:]
    for v in null:
        assert np.linalg.norm(x0 + 0.1 * v) > np.linalg.norm(x0)


def test_quaternion_round_trip():
    for _ in range(50):
        e = RNG.uniform(-1.4, 1.4, 3)
        q = euler_to_quaternion(e)
        assert_allclose(np.linalg.norm(q), 1.0, atol=1e-12)
        assert_allclose(quaternion_to_euler(q), e, atol=1e-9)
