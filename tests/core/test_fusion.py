"""Late motion capture fused at its own time (fusion.DelayedFusion), on blocks 1 and
3 of the EHGO with a known model input: without noise the fused-and-predicted
estimate is exact for any delay (the blocks are linear, the replay is the same
arithmetic), where feeding the late samples as if current, or extrapolated, is off
by centimetres or millimetres; with 0.1 mm of noise (a good motion-capture system)
it stays better than the extrapolation, by a margin that shrinks with the delay
(the prediction carries the high-gain observer's noisy derivative estimates)."""
import numpy as np
import pytest

from sitl_vehicle.config import load_scenario
from sitl_vehicle.core.ehgo import PC1, RHO1, discretize, update_translational_rover
from sitl_vehicle.core.fusion import BLOCK13, DelayedFusion

from conftest import SCENARIOS

G = load_scenario(SCENARIOS / "paper_sec5.toml").gains
DT = 1.0 / G.observer_rate_hz
MATS = discretize(G.alpha3, G.alpha4, G.eps_translational, G.eps_rotational, G.eps_rover, DT)


def truth(t):
    """Drone and rover positions and the drone's acceleration (the model input)."""
    w = 1.3
    p = np.array([0.8 * np.sin(w * t), 0.5 * np.cos(0.7 * t), -1.0 - 0.2 * np.sin(2 * t)])
    a = np.array([-0.8 * w * w * np.sin(w * t), -0.5 * 0.49 * np.cos(0.7 * t),
                  0.8 * np.sin(2 * t)])
    r = np.array([0.4 * t, -0.3 * t, 0.0])     # the predictor holds its velocity
    return p, a, r


def init_chi(t):
    p, _, r = truth(t)
    chi = np.zeros(30)
    chi[PC1:PC1 + 3] = r
    chi[RHO1:RHO1 + 3] = p - r
    chi[21:24] = [0.4, -0.3, 0.0]
    return chi


def fly(delay_ticks: int, mode: str, noise_m: float = 0.0, n_ticks: int = 600, seed: int = 1):
    """Worst position error of the estimate (m) over the last half, drone and rover,
    with measurements ``delay_ticks`` late, handled by ``mode``: 'fusion',
    'as-current' (the late sample fed as now) or 'extrapolate' (from the last two)."""
    rng = np.random.default_rng(seed)
    meas = {}
    chi = init_chi(0.0)
    fz = DelayedFusion()
    p0, a0, r0 = truth(0.0)
    mem_p, mem_yc, u_prev = p0.copy(), r0.copy(), a0.copy()
    fz.follow(chi, 0, p0, r0)
    worst = 0.0
    for n in range(1, n_ticks):
        t = n * DT
        p, a, r = truth(t)
        meas[n] = (p + rng.normal(0, noise_m, 3), r + rng.normal(0, noise_m, 3))
        k_avail = n - delay_ticks
        if mode == "fusion" and delay_ticks > 0:
            fz.catch_up(lambda j: meas.get(j), k_avail, MATS, DT)
            chi[BLOCK13] = fz.predict(n, MATS)[BLOCK13]
            w0 = np.stack((mem_p - mem_yc, mem_yc, u_prev))
            w1 = np.stack((np.zeros(3), np.zeros(3), a))
            update_translational_rover(chi, MATS.phi_p, MATS.q0_p, MATS.q1_p, w0, w1)
            fz.record(n, u_prev, a)
            mem_p, mem_yc = chi[RHO1:RHO1 + 3] + chi[PC1:PC1 + 3], chi[PC1:PC1 + 3].copy()
        else:
            if k_avail in meas:
                pm, ym = meas[k_avail]
                if mode == "extrapolate" and k_avail - 1 in meas:
                    pq, yq = meas[k_avail - 1]
                    pm = pm + (pm - pq) * delay_ticks
                    ym = ym + (ym - yq) * delay_ticks
            else:
                pm, ym = mem_p, mem_yc
            w0 = np.stack((mem_p - mem_yc, mem_yc, u_prev))
            w1 = np.stack((pm - ym, ym, a))
            update_translational_rover(chi, MATS.phi_t, MATS.q0_t, MATS.q1_t, w0, w1)
            fz.record(n, u_prev, a)
            mem_p, mem_yc = pm, ym
        u_prev = a
        if not np.all(np.isfinite(chi)):
            return np.inf
        if n > n_ticks // 2:
            est = chi[RHO1:RHO1 + 3] + chi[PC1:PC1 + 3]
            worst = max(worst, float(np.abs(est - p).max()),
                        float(np.abs(chi[PC1:PC1 + 3] - r).max()))
    return worst


@pytest.mark.parametrize("delay", [2, 5, 10])
def test_late_samples_fused_at_their_time_are_exact_without_noise(delay):
    assert fly(0, "as-current") < 1e-4
    fused = fly(delay, "fusion")
    assert fused < 1e-4, fused
    assert fly(delay, "as-current") > 0.01               # 20-100 mm, measured
    assert fly(delay, "extrapolate") > 10 * fused + 3e-4  # 0.4-7 mm


@pytest.mark.parametrize("delay", [5, 10])
def test_late_samples_fused_beat_the_extrapolation_with_noise(delay):
    fused = fly(delay, "fusion", noise_m=1e-4)           # 1.6 / 4.2 mm, measured
    assert fused < 0.7 * fly(delay, "extrapolate", noise_m=1e-4)   # 3.9 / 10.9 mm
    assert fused < 0.2 * fly(delay, "as-current", noise_m=1e-4)
