"""The EHGO (27)-(32) discretization: stable at the configured epsilon and rate,
unbiased for a moving reference, convergent in closed loop."""
import numpy as np
from numpy.testing import assert_allclose

from sitl_vehicle.config import load_scenario
from sitl_vehicle.core.ehgo import (PC1, PC2, RHO1, RHO2, discretize, expm, foh_discretize,
                               rebase, rotational_system, rover_system, spectral_radius,
                               translational_rover_system, update_rover_estimator)

from conftest import SCENARIOS

SC = load_scenario(SCENARIOS / "paper_sec5.toml")
G = SC.gains
DT = 1.0 / G.observer_rate_hz


def test_expm_matches_series_and_known_values():
    a = np.array([[0.0, 1.0], [-4.0, 0.0]])          # harmonic oscillator, w = 2
    t = 0.3
    assert_allclose(expm(a * t), [[np.cos(2 * t), np.sin(2 * t) / 2],
                                  [-2 * np.sin(2 * t), np.cos(2 * t)]], atol=1e-13)
    big = np.array([[-466.0, 1.0], [0.0, -3.0]]) * 0.01
    assert_allclose(expm(big) @ expm(-big), np.eye(2), atol=1e-10)


def test_discrete_error_dynamics_stable_at_configured_eps_and_rate():
    m = discretize(G.alpha3, G.alpha4, G.eps_translational, G.eps_rotational, G.eps_rover, DT)
    for phi in (m.phi_t, m.phi_r, m.phi_c):
        assert spectral_radius(phi) < 1.0
    # ... while forward Euler at the same rate is unstable (docs/paper_notes.md P1): the test
    # would catch a discretization that is not
    f, _ = translational_rover_system(G.alpha3, G.alpha4, G.eps_translational, G.eps_rover)
    assert spectral_radius(np.eye(7) + DT * f) > 1.0
    f, _ = rotational_system(G.alpha3, G.eps_rotational)
    assert spectral_radius(np.eye(3) + DT * f) > 1.0
    # fastest continuous pole ~ -466 rad/s at eps = 0.02 (P1)
    assert np.min(np.linalg.eigvals(f).real) < -400


def test_stable_over_the_documented_epsilon_range():
    for eps in (0.005, 0.01, 0.02, 0.05, 0.1):
        m = discretize(G.alpha3, G.alpha4, eps, eps, eps, DT)
        assert max(spectral_radius(m.phi_t), spectral_radius(m.phi_r),
                   spectral_radius(m.phi_c)) < 1.0


def _track(y_of_t, n=400, hold=False):
    f, g = rover_system(G.alpha4, G.eps_rover)
    phi, q0, q1 = foh_discretize(f, g, DT)
    if hold:   # zero-order hold of the newest sample, for comparison (P2)
        from sitl_vehicle.core.ehgo import expm as _e
        aug = np.zeros((5, 5))
        aug[:4, :4], aug[:4, 4:] = f * DT, g * DT
        e = _e(aug)
        phi, q0, q1 = e[:4, :4], np.zeros((4, 1)), e[:4, 4:]
    c = np.zeros((4, 3))
    c[0] = y_of_t(0.0)
    for k in range(1, n + 1):
        update_rover_estimator(c, phi, q0, q1, y_of_t((k - 1) * DT), y_of_t(k * DT))
    return c, n * DT


def test_ramp_reference_tracked_without_bias():
    v = np.array([1.0, -2.0, 0.5])
    c, t = _track(lambda t: np.array([2.0, 1.0, -0.5]) + v * t, n=1500)
    # exact for a ramp: the first-order hold reproduces it; only round-off remains
    assert_allclose(c[0], [2.0, 1.0, -0.5] + v * t, atol=1e-9)
    assert_allclose(c[1], v, atol=1e-7)
    assert_allclose(c[2], 0.0, atol=1e-5)
    # a held measurement is biased in proportion to the speed (docs/paper_notes.md P2)
    ch, _ = _track(lambda t: np.array([2.0, 1.0, -0.5]) + v * t, hold=True)
    assert np.max(np.abs(ch[2])) > 1.0


def test_parabola_reference_tracked_without_bias():
    a = np.array([0.8, -0.4, 0.0])
    c, t = _track(lambda t: 0.5 * a * t * t)
    # linear interpolation of a parabola over one tick is off by at most a h^2 / 8
    # (1e-5 m here); velocity and acceleration estimates carry no bias beyond it
    assert_allclose(c[0], 0.5 * a * t * t, atol=2e-5)
    assert_allclose(c[1], a * t, atol=2e-4)
    assert_allclose(c[2], a, atol=2e-3)
    assert_allclose(c[3], 0.0, atol=5e-2)


def test_rebase_keeps_the_drone_estimate():
    rng = np.random.default_rng(2)
    chi = rng.normal(size=30)
    c_new = rng.normal(size=(4, 3))
    out = rebase(chi, c_new)
    assert_allclose(out[RHO1:RHO1 + 3] + out[PC1:PC1 + 3], chi[RHO1:RHO1 + 3] + chi[PC1:PC1 + 3])
    assert_allclose(out[RHO2:RHO2 + 3] + out[PC2:PC2 + 3], chi[RHO2:RHO2 + 3] + chi[PC2:PC2 + 3])
    assert_allclose(out[PC1:], c_new.ravel())


def test_observer_converges_to_truth_in_closed_loop():
    from sitl_vehicle.lockstep.sim import cols, run
    sc = load_scenario(SCENARIOS / "paper_sec5.toml",
                       ["mocap.position_std_m=0", "attitude_estimate.noise_std_deg=0",
                        "rover.mocap.position_std_m=0"])
    res = run(sc, 1)
    s = res.series
    k0, k1 = int(4.0 / DT), int(9.0 / DT)       # tracking, before the handoff
    chi = s[k0:k1, cols("chi", 30)]
    p = s[k0:k1, cols("x", 3)]
    v = s[k0:k1, cols("x", 6)][:, 3:6]
    rover = s[k0:k1, cols("rover", 9)]
    # rho1, rho2 and the rover states, against the truth (O(eps) accuracy, Theorem 2)
    assert_allclose(chi[:, 0:3], p - rover[:, 0:3], atol=1e-3)
    assert_allclose(chi[:, 3:6], v - rover[:, 3:6], atol=2e-2)
    assert_allclose(chi[:, 21:24], rover[:, 3:6], atol=2e-2)
    assert_allclose(chi[:, 24:27], rover[:, 6:9], atol=0.15)
    # sigma_rho estimate against the applied [cos t, sin t, cos t]
    assert np.sqrt(np.mean((chi[:, 6:9] - s[k0:k1, cols("sigrho_true", 3)]) ** 2)) < 0.08
