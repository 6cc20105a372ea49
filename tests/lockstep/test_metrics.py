"""The fixed tracking window (lockstep/metrics.py), on synthetic series."""
import numpy as np
from numpy.testing import assert_allclose

from sitl_vehicle.config import load_vehicle
from sitl_vehicle.lockstep.metrics import FIXED_WINDOW_S, fixed_window_metrics
from sitl_vehicle.lockstep.record import COL, COLUMNS, cols

from conftest import ROOT

V = load_vehicle(ROOT / "configs" / "vehicle" / "hexrotor.toml")
DT = 0.01


def _series(n=3000):
    s = np.zeros((n, len(COLUMNS)))
    s[:, 0] = np.arange(n) * DT
    s[:, cols("x", 18)][:, 12:18] = 400.0
    s[:, cols("wdes", 6)] = 400.0             # rotors inside their limits
    k0, k1 = (int(round(w / DT)) for w in FIXED_WINDOW_S)
    x = s[:, cols("x", 3)]
    x[:] = [0.5, 0.0, 0.0]                    # far off outside the window
    x[k0:k1] = [0.0, 0.03, 0.0]
    s[:, cols("rover", 3)] = [5.0, 0.0, -0.5]
    s[:, cols("off", 3)] = [-5.0, 0.0, 0.5]   # reference = rover + offset = origin
    s[:, cols("x", 3)] = x
    return s, k0, k1


def test_fixed_window_takes_only_the_window():
    s, k0, k1 = _series()
    sig = np.full((len(s), 3), 9.0)
    sig[k0:k1] = [0.0, 0.0, 0.2]
    vs = np.zeros((len(s), 3))
    vs[k0:k1] = [3.0, 4.0, 0.0]
    s[k0:k0 + (k1 - k0) // 4, COL["wdes0"]] = V.motor_speed_max_radps    # a quarter at the limit
    m = fixed_window_metrics(s, sig, vs, len(s), DT, V)
    assert m["fixed_window_s"] == [10.0, 30.0]
    # exact values: the series is constant in the window (float rounding only)
    assert_allclose(m["fixed_tracking_rms_m"], 0.03, rtol=1e-12)
    assert_allclose(m["fixed_sigma_rho_err_rms"], 0.2, rtol=1e-12)
    assert_allclose(m["fixed_varsigma_xi_err_rms"], 5.0, rtol=1e-12)
    assert_allclose(m["fixed_motor_saturation_fraction"], 0.25, rtol=1e-12)
    assert m["fixed_estimate_saturation_fraction"] == 0.0


def test_fixed_window_is_none_when_the_flight_ends_inside_it():
    s, k0, k1 = _series()
    e = np.zeros((len(s), 3))
    m = fixed_window_metrics(s, e, e, k1 - 1, DT, V)      # touchdown just before 30 s
    assert m["fixed_tracking_rms_m"] is None and m["fixed_varsigma_xi_err_rms"] is None
    m = fixed_window_metrics(s[:k1 - 5], e, e, k1 - 5, DT, V)
    assert m["fixed_sigma_rho_err_rms"] is None
