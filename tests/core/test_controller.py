"""Feedback linearization (18)-(26), (33)-(36): with the exact state on the nominal
model the closed loop has the designed linear error dynamics (19) and (24)."""
import math

import numpy as np
from numpy.testing import assert_allclose

from sitl_vehicle.core.autopilot import make_model
from sitl_vehicle.config import load_scenario
from sitl_vehicle.core.controller import allocate, rotational_control, translational_control
from sitl_vehicle.core.ehgo import RHO1, RHO2, XI1, XI2, saturate
from sitl_vehicle.core.geometry import psi_dot, psi_matrix, r3

from conftest import SCENARIOS

RNG = np.random.default_rng(1)


def _model(**over):
    sc = load_scenario(SCENARIOS / "paper_sec5.toml",
                       [f"{k}={v}" for k, v in over.items()])
    return sc, make_model(sc.vehicle, sc.gains)


def test_translational_law_gives_designed_error_dynamics():
    # no tanh bound (delta_rho huge), no disturbance: rho_ddot = -g1 rho1 - g2 rho2
    sc, m = _model(**{"gains.translational.position_error_bound_m": 1e3})
    g1, g2 = sc.gains.gamma
    for _ in range(20):
        chis = np.zeros(30)
        chis[RHO1:RHO1 + 3] = RNG.uniform(-1, 1, 3)
        chis[RHO2:RHO2 + 3] = RNG.uniform(-1, 1, 3)
        out = np.empty(13)
        translational_control(chis, np.zeros(12), 0.0, np.zeros(3), m.sc, out)
        theta_r, v_fd = out[0:3], out[6]
        acc = -v_fd / sc.vehicle.mass_kg * r3(*theta_r) + np.array([0, 0, 9.81])
        # tolerance: tanh(x/1000)*1000 differs from x by ~x^3/3e6 < 1e-6
        assert_allclose(acc, -g1 * chis[RHO1:RHO1 + 3] - g2 * chis[RHO2:RHO2 + 3], atol=2e-6)


def test_phi_r_sign_is_corrected():
    # docs/paper_notes.md item 1: -v_fd/m R3(theta_r) must equal u_t (the printed -u_y
    # diverges)
    sc, m = _model()
    chis = np.zeros(30)
    chis[RHO1 + 1] = 0.3          # drone east of the reference: accelerate west
    out = np.empty(13)
    translational_control(chis, np.zeros(12), 0.0, np.zeros(3), m.sc, out)
    acc = -out[6] / sc.vehicle.mass_kg * r3(*out[0:3])
    assert_allclose(acc, out[7:10], atol=1e-12)
    assert acc[1] < 0


def test_rotational_law_gives_designed_error_dynamics():
    sc, m = _model()
    b1, b2 = sc.gains.beta
    inertia = np.array(sc.vehicle.inertia_diag_kgm2)
    for _ in range(20):
        eul = RNG.uniform(-0.5, 0.5, 3)
        deul = RNG.uniform(-1, 1, 3)           # theta_r constant: xi2 = theta2
        theta_r = eul - RNG.uniform(-0.2, 0.2, 3)
        chis = np.zeros(30)
        chis[XI1:XI1 + 3] = eul - theta_r
        chis[XI2:XI2 + 3] = deul
        tau = rotational_control(chis, eul, np.zeros(3), inertia, m.sc)
        # true Euler acceleration of the rigid body (1)-(3) under this torque
        omega = np.linalg.solve(psi_matrix(eul[0], eul[1]), deul)
        omega_dot = (tau - np.cross(omega, inertia * omega)) / inertia
        eul_ddot = (psi_dot(eul[0], eul[1], deul[0], deul[1]) @ omega
                    + psi_matrix(eul[0], eul[1]) @ omega_dot)
        assert_allclose(eul_ddot, -b1 * (eul - theta_r) - b2 * deul, atol=1e-9)


def test_theta_r_rate_matches_numerical_derivative():
    # (25)-(26): theta_r_dot from u_t_dot, checked against a finite difference along
    # the model's own trajectory (rho2 constant, sigma = 0, thrust at trim)
    sc, m = _model(**{"gains.translational.position_error_bound_m": 1e3})
    chis = np.zeros(30)
    chis[RHO1:RHO1 + 3] = [0.4, -0.3, 0.2]
    chis[RHO2:RHO2 + 3] = [0.5, 0.2, -0.1]
    eul = np.zeros(3)
    thrust = sc.vehicle.mass_kg * 9.81
    out0, out1 = np.empty(13), np.empty(13)
    translational_control(chis, np.zeros(12), thrust, eul, m.sc, out0)
    h = 1e-6
    c1 = chis.copy()
    c1[RHO1:RHO1 + 3] += h * chis[RHO2:RHO2 + 3]
    acc = -thrust / sc.vehicle.mass_kg * r3(*eul) + np.array([0, 0, 9.81])
    c1[RHO2:RHO2 + 3] += h * acc
    translational_control(c1, np.zeros(12), thrust, eul, m.sc, out1)
    assert_allclose(out0[3:5], (out1[0:2] - out0[0:2]) / h, rtol=1e-4, atol=1e-6)


def test_position_error_bound_limits_demand():
    sc, m = _model()
    chis = np.zeros(30)
    chis[RHO1:RHO1 + 3] = [-12.0, 1.0, -4.5]
    out = np.empty(13)
    translational_control(chis, np.zeros(12), 0.0, np.zeros(3), m.sc, out)
    g1 = sc.gains.gamma[0]
    drho = sc.gains.position_error_bound_m
    assert np.all(np.abs(out[7:9]) <= g1 * drho + 1e-12)      # eq. (51)


def test_saturation_holds_for_random_inputs():
    _, m = _model()
    for _ in range(100):
        chi = RNG.normal(0, 1e3, 30)
        s = saturate(chi, m.sat)
        assert np.all(np.abs(s) <= m.sat + 1e-12)
        inside = np.abs(chi) <= m.sat
        assert_allclose(s[inside], chi[inside])


def test_allocation_respects_motor_limits_and_keeps_roll_pitch():
    sc, m = _model()
    lo, hi = sc.vehicle.motor_speed_min_radps ** 2, sc.vehicle.motor_speed_max_radps ** 2
    ct = sc.vehicle.thrust_coeff_N_per_radps2
    for _ in range(200):
        v = RNG.uniform(0, 90)
        tau = RNG.uniform(-3, 3, 3)
        ws = allocate(v, tau, m.alloc_pinv, m.sc)
        assert np.all(ws >= lo - 1e-6) and np.all(ws <= hi + 1e-6)
    # inside the limits the allocation is exact (35)
    tau = np.array([0.2, -0.1, 0.02])
    ws = allocate(20.0, tau, m.alloc_pinv, m.sc)
    assert_allclose(ct * m.alloc @ ws, [20.0, *tau], atol=1e-9)
    # a yaw demand too large is given up before roll and pitch
    tau = np.array([0.5, -0.4, 5.0])
    ws = allocate(20.0, tau, m.alloc_pinv, m.sc)
    got = ct * m.alloc @ ws
    assert_allclose(got[1:3], tau[0:2], atol=1e-6)
    assert abs(got[3]) < 5.0
