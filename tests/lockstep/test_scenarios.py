"""Seeded lockstep scenarios asserting on metrics and exit reasons."""
import math

import numpy as np
import pytest

from sitl_vehicle.config import load_scenario
from sitl_vehicle.lockstep.record import ExitReason
from sitl_vehicle.lockstep.sim import run

from conftest import SCENARIOS


@pytest.fixture(scope="module")
def sec5():
    return load_scenario(SCENARIOS / "paper_sec5.toml")


def test_paper_sec5_lands_on_the_moving_rover(sec5):
    m = run(sec5, 1).metrics
    assert m["success"] and m["exit_reason"] == ExitReason.LANDED_ON_ROVER.value
    assert m["touchdown_horizontal_error_m"] <= 0.06          # issue target
    assert 0.0 < m["touchdown_speed_mps"] < 1.0
    assert m["tracking_rms_m"] <= 0.08
    assert m["t_request_s"] < m["t_handoff_s"] < m["t_touchdown_s"]
    assert m["sigma_rho_err_rms"] < 0.1


def test_same_seed_same_numbers(sec5):
    a, b = run(sec5, 3), run(sec5, 3)
    for k in a.metrics:
        if k not in ("wall_time_s", "realtime_factor"):
            assert a.metrics[k] == b.metrics[k], k
    assert np.array_equal(a.series, b.series, equal_nan=True)
    c = run(sec5, 4)
    assert c.metrics["touchdown_error_m"] != a.metrics["touchdown_error_m"]


def test_hover_holds_within_a_centimetre_without_disturbances():
    # the default gains schedule epsilon on the measured noise: an airborne start flies
    # its first 0.3 s at the prior's (1 mm, eps 0.07) before the noise is measured, and
    # that start moves it 1.2 cm; the paper's fixed epsilon holds within 1 cm
    sc = load_scenario(SCENARIOS / "hover.toml")
    m = run(sc, 1).metrics
    assert m["exit_reason"] == "completed" and m["success"]
    assert m["hover_max_error_m"] < 0.015
    assert m["tracking_rms_m"] < 0.01
    m = run(load_scenario(SCENARIOS / "hover.toml", ["gains.observer.eps_schedule=false"]), 1).metrics
    assert m["hover_max_error_m"] < 0.01


@pytest.mark.parametrize("noise_m", [3e-4, 1e-3])
def test_hover_holds_at_a_lab_motion_captures_noise_by_default(noise_m):
    # issue 'Robust by default': within 5 cm at every noise up to 1 mm
    sc = load_scenario(SCENARIOS / "hover.toml", [f"mocap.position_std_m={noise_m}"])
    m = run(sc, 2).metrics
    assert m["exit_reason"] == "completed", m["exit_reason"]
    assert m["hover_max_error_m"] < 0.05


def test_a_hover_that_leaves_its_hold_point_has_failed():
    # the paper's fixed epsilon (and gamma) at 1 mm: a flyaway, reported as such, never
    # 'completed'
    sc = load_scenario(SCENARIOS / "hover.toml", ["mocap.position_std_m=1e-3",
                                                   "gains.observer.eps_schedule=false",
                                                   "gains.translational.gamma_schedule=false"])
    m = run(sc, 1).metrics
    assert m["hover_max_error_m"] > 0.5
    assert m["exit_reason"] == "left_hold" and not m["success"]


def test_experiment_like_lands_within_two_centimetres():
    sc = load_scenario(SCENARIOS / "experiment_like.toml")
    m = run(sc, 1).metrics
    assert m["exit_reason"] == "landed_on_rover"
    assert m["touchdown_horizontal_error_m"] <= 0.02


def test_without_actuator_model_the_observer_fights_its_bound():
    # Fig. 1 ablation with a slow ESC (tau_m = 0.15 s): w_hat = w_des makes the
    # disturbance estimates sit at their bounds far more often
    base = ["vehicle.motor_tau_s=0.15", "gains.observer.motor_tau_s=0.15",
            "gains.actuator.lag_compensation_tau_s=0"]
    with_model = run(load_scenario(SCENARIOS / "hover.toml", base), 1).metrics
    without = run(load_scenario(SCENARIOS / "hover.toml",
                                base + ["gains.observer.actuator_model=false"]), 1).metrics
    assert with_model["estimate_saturation_fraction"] < 0.01
    assert without["estimate_saturation_fraction"] > 10 * max(
        with_model["estimate_saturation_fraction"], 0.005)


def test_heavy_landing_is_reported_as_crash():
    # a descent far too fast for the landing gear must end in 'crashed'
    sc = load_scenario(SCENARIOS / "paper_sec5.toml",
                       ["guidance.landing.descent_speed_mps=3.0",
                        "guidance.landing.final_offset_m=2.0",
                        "vehicle.max_touchdown_speed_mps=0.3"])
    m = run(sc, 1).metrics
    assert m["exit_reason"] == "crashed" and not m["success"]
    assert m["touchdown_speed_mps"] > 0.3


def test_latency_jitter_and_loss_land_within_three_centimetres():
    # [mocap] and [rover.mocap]: 50 ms latency, 10 ms jitter, 5 % loss, fused at their
    # own time in the same flight core as the processes' (EHGO_EV_DELAY = 50 from [params])
    sc = load_scenario(SCENARIOS / "mocap_latency.toml")
    assert sc.mocap.latency_s == 0.05 and sc.rover_mocap.loss_fraction == 0.05
    assert dict(sc.params) == {"EHGO_EV_DELAY": 50.0}
    res = run(sc, 1)
    m = res.metrics
    assert m["exit_reason"] == "landed_on_rover", res.events
    assert m["touchdown_horizontal_error_m"] <= 0.03
    assert any("late" in text for _, text in res.events)      # the fusion path was flown


def test_scenario_params_are_checked_by_name(tmp_path):
    from sitl_vehicle.config import ConfigError
    from sitl_vehicle.world.setup import make_params
    bad = tmp_path / "bad.toml"
    bad.write_text((SCENARIOS / "hover.toml").read_text().replace(
        "vehicle = \"../vehicle", f"vehicle = \"{SCENARIOS.parent}/vehicle").replace(
        "gains = \"../", f"gains = \"{SCENARIOS.parent}/").replace(
        "guidance = \"../", f"guidance = \"{SCENARIOS.parent}/") + "\n[params]\nNO_SUCH = 1.0\n")
    sc = load_scenario(bad)
    with pytest.raises(ConfigError, match="params.NO_SUCH"):
        make_params(sc)


def test_blind_landing_cuts_the_motors_at_the_impact():
    """Motion capture lost for good in hover: the drone lands blind where it was, and
    the touchdown (the IMU's impact) is its landing at once. Waiting for it to read as
    stopped instead left the motors fighting the ground; the contact peaked the
    observer and the drone bounced about for 13 s, 1.7 m from where it was."""
    sc = load_scenario(SCENARIOS / "hover.toml", [
        'mocap.dropouts=[{t_s = 3.0, duration_s = "permanent"}]',
        "sim.duration_s=20.0", "mission.hover_s=20.0"])
    for seed in (1, 2):
        r = run(sc, seed)
        assert r.metrics["exit_reason"] == "landed_on_ground", r.metrics
        t_touch = next(t for t, e in r.events if e.startswith("touchdown"))
        t_landed = next(t for t, e in r.events if e == "landed")
        assert t_landed - t_touch <= 0.02, r.events
        xy = r.series[:, 1:3]                               # x0, x1: the truth's north, east
        assert np.nanmax(np.abs(xy)) < 0.1, "drifted while blind"


def test_a_mismatched_rotor_model_softens_gamma_and_lands():
    """The observer's tau_m twice the rotors' (reproduction claim d): the scheduled stiff
    loop saturated the motors on paper_sec5's approach and seed 1 diverged; with the
    motors at a limit 30 % of 0.5 s the file's gamma is flown for 3 s, and it lands."""
    r = run(load_scenario(SCENARIOS / "paper_sec5.toml", ["gains.observer.motor_tau_s=0.118"]), 1)
    m = r.metrics
    assert m["exit_reason"] == "landed_on_rover", m["exit_reason"]
    assert m["touchdown_horizontal_error_m"] < 0.05 and m["max_tilt_deg"] < 45.0
    assert any("gamma 3.0 / 1.8 for 3 s" in text for _, text in r.events), r.events[:10]
