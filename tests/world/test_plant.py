"""Plant: hover trim, ESC lag (16), disturbances and contact."""
import math

import numpy as np
from numpy.testing import assert_allclose

from sitl_vehicle.config import load_scenario
from sitl_vehicle.world.plant import (CS_EVENT, CS_EVENT_REL, CS_MODE, N_CS, TouchdownEvent,
                                plant_advance, plant_deriv, plant_from_scenario)
from sitl_vehicle.world.rover import make_path

from conftest import SCENARIOS


def _setup(name="hover", overrides=()):
    sc = load_scenario(SCENARIOS / f"{name}.toml", list(overrides))
    return sc, plant_from_scenario(sc), make_path(sc.rover, np.random.default_rng(0))


def test_hover_trim_gives_zero_acceleration():
    sc, pl, _ = _setup()
    x = np.zeros(18)
    x[2] = -2.0
    x[12:18] = sc.vehicle.hover_speed_radps
    dx = plant_deriv(x, x[12:18].copy(), 0.0, pl.pp, pl.alloc, pl.dist, pl.gusts)
    assert_allclose(dx, np.zeros(18), atol=1e-12)


def test_esc_lag_matches_first_order_solution():
    sc, pl, path = _setup()
    x = np.zeros(18)
    x[2] = -50.0
    x[12:18] = 400.0
    cs = np.zeros(N_CS)
    w_des = np.full(6, 500.0)
    plant_advance(x, cs, w_des, 0.0, 100, 1e-3, pl.pp, pl.alloc, pl.dist, pl.gusts,
                  path.code, path.params)
    expect = 500.0 + (400.0 - 500.0) * math.exp(-0.1 / sc.vehicle.motor_tau_s)
    # RK4 at 1 ms on a 59 ms time constant: error ~ (h/tau)^5/120, far below 1e-6
    assert_allclose(x[12:18], expect, rtol=1e-9)


def test_motor_limits_clip_commands():
    sc, pl, path = _setup()
    x = np.zeros(18)
    x[2] = -50.0
    x[12:18] = 400.0
    cs = np.zeros(N_CS)
    plant_advance(x, cs, np.full(6, 1e5), 0.0, 2000, 1e-3, pl.pp, pl.alloc, pl.dist,
                  pl.gusts, path.code, path.params)
    assert np.all(x[12:18] <= sc.vehicle.motor_speed_max_radps + 1e-9)


def test_paper_disturbance_enters_as_configured():
    sc, pl, _ = _setup("paper_sec5")
    x = np.zeros(18)
    x[2] = -3.0
    x[12:18] = sc.vehicle.hover_speed_radps
    t = 0.7
    dx = plant_deriv(x, x[12:18].copy(), t, pl.pp, pl.alloc, pl.dist, pl.gusts)
    # at level attitude with trim thrust: v_dot = sigma_rho = [cos t, sin t, cos t]
    assert_allclose(dx[3:6], [math.cos(t), math.sin(t), math.cos(t)], atol=1e-12)
    # and with zero rates, Psi = I: omega_dot = sigma_xi = [sin t, cos t, sin t]
    assert_allclose(dx[9:12], [math.sin(t), math.cos(t), math.sin(t)], atol=1e-12)


def _drop(sc, pl, path, p0, v0):
    x = np.zeros(18)
    x[0:3], x[3:6] = p0, v0
    cs = np.zeros(N_CS)
    plant_advance(x, cs, np.zeros(6), 0.0, 3000, 1e-3, pl.pp, pl.alloc, pl.dist,
                  pl.gusts, path.code, path.params)
    return x, cs


def test_soft_touchdown_on_platform_rides_with_rover():
    sc, pl, path = _setup("hover")      # static rover at [3, 0], platform z = -0.5
    x, cs = _drop(sc, pl, path, [3.1, -0.05, -0.52], [0, 0, 0.3])
    assert cs[CS_EVENT] == TouchdownEvent.LANDED_ON_ROVER
    assert cs[CS_MODE] == 2
    assert_allclose(cs[CS_EVENT_REL:CS_EVENT_REL + 2], [0.1, -0.05], atol=1e-3)
    assert_allclose(x[2], -0.5)


def test_moving_platform_carries_the_drone():
    sc, pl, path = _setup("paper_sec5")  # p_c1(t) = [t + 2, 2 cos t, -0.5]
    x = np.zeros(18)
    x[0:3] = [2.0, 2.0, -0.51]
    x[3:6] = [1.0, 0.0, 0.3]
    cs = np.zeros(N_CS)
    plant_advance(x, cs, np.zeros(6), 0.0, 2000, 1e-3, pl.pp, pl.alloc, pl.dist,
                  pl.gusts, path.code, path.params)
    assert cs[CS_EVENT] == TouchdownEvent.LANDED_ON_ROVER
    rv = path.pva(2.0)
    assert_allclose(x[0:2] - rv[0:2], cs[CS_EVENT_REL:CS_EVENT_REL + 2], atol=1e-9)
    assert_allclose(x[3:5], rv[3:5], atol=1e-9)


def test_hard_touchdown_is_a_crash_and_edge_hit_is_a_miss():
    sc, pl, path = _setup("hover")
    _, cs = _drop(sc, pl, path, [3.0, 0.0, -0.6], [0, 0, 2.5])
    assert cs[CS_EVENT] == TouchdownEvent.CRASHED
    _, cs = _drop(sc, pl, path, [3.45, 0.0, -0.6], [0, 0, 0.3])   # centre off the platform
    assert cs[CS_EVENT] == TouchdownEvent.MISSED_PLATFORM
    _, cs = _drop(sc, pl, path, [0.0, 0.0, -0.02], [0, 0, 0.2])   # far from the rover
    assert cs[CS_EVENT] == TouchdownEvent.LANDED_ON_GROUND


def test_rover_paths_are_continuous():
    sc = load_scenario(SCENARIOS / "hover.toml")
    from dataclasses import replace
    for traj, shape in (("paper", {}), ("line", {"start_ned_m": (0, 0), "heading_deg": 30,
                                                   "speed_mps": 1.0}),
                        ("circle", {"center_ned_m": (0, 0), "radius_m": 2.0, "period_s": 10}),
                        ("figure8", {"center_ned_m": (0, 0), "size_m": 1.0, "period_s": 20}),
                        ("random", {"center_ned_m": (0, 0), "extent_m": 1.0,
                                    "speed_mps": 0.5})):
        rp = replace(sc.rover, trajectory=traj, shape=shape)
        path = make_path(rp, np.random.default_rng(3))
        ts = np.linspace(0, 20, 4001)
        pva = np.array([path.pva(t) for t in ts])
        dt = ts[1] - ts[0]
        # velocity is the derivative of position, acceleration of velocity
        assert_allclose(np.gradient(pva[:, 0:2], dt, axis=0)[2:-2], pva[2:-2, 3:5], atol=2e-3)
        assert_allclose(np.gradient(pva[:, 3:5], dt, axis=0)[2:-2], pva[2:-2, 6:8], atol=5e-3)
        assert np.max(np.abs(np.diff(pva[:, 0:2], axis=0))) < 0.05
