"""lockstep/rotational.py: Fig. 1 in the paper's setup, the rotational subsystem alone
(no translation, no disturbance, the (32) bound SAT_VARSIG = 3 rad/s^2)."""
import numpy as np
import pytest

from conftest import ROOT
from sitl_vehicle.config import load_scenario
from sitl_vehicle.lockstep.rotational import simulate_rotational


def _run(tau, model):
    sc = load_scenario(ROOT / "configs" / "scenarios" / "fig1_rotational.toml",
                       [f"vehicle.motor_tau_s={tau}", f"gains.observer.motor_tau_s={tau}",
                        f"gains.observer.actuator_model={str(model).lower()}"])
    return simulate_rotational(sc)


def test_with_the_rotor_model_the_estimate_stays_off_its_bound_and_the_attitude_settles():
    r = _run(0.15, True)
    assert r.bound == pytest.approx(3.0)
    assert r.at_bound_fraction() == 0.0
    # no disturbance and an exact model: the disturbance estimate stays near zero
    assert np.abs(r.varsigma).max() < 0.3
    assert np.degrees(np.abs(r.eul[-100:])).max() < 0.5


def test_without_it_the_estimate_oscillates_between_its_bounds_at_tau_m_0_15():
    r = _run(0.15, False)
    assert r.at_bound_fraction(5.0) > 0.1          # still at a bound in the last 5 s
    used = r.varsigma_used[r.t >= 5.0, 0]
    assert used.max() == pytest.approx(3.0) and used.min() == pytest.approx(-3.0)
    assert np.abs(r.varsigma_used).max() <= 3.0
