"""Landing logic (Sec. 6.2) and the offset filter, as pure functions."""
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from sitl_vehicle.config import load_guidance
from sitl_vehicle.core.guidance import (LandingPhase, LandingState, landing_start, landing_step,
                                   offset_filter_step, reference_step)

from conftest import ROOT

P = load_guidance(ROOT / "configs" / "guidance.toml").landing


def run_rule(p, dists, dt=0.01):
    st = landing_start(0.0)
    out = []
    for k, d in enumerate(dists):
        st, cmd = landing_step(st, p, k * dt, d, -1.0)
        out.append((st, cmd))
    return out


def test_shaped_rule_needs_the_dwell_inside_the_radius():
    p = replace(P, rule="shaped", dwell_s=0.3, handoff_radius_m=0.04)
    # inside for 0.2 s, out, then inside for 0.4 s
    d = [0.1] * 10 + [0.03] * 20 + [0.06] * 5 + [0.03] * 40
    out = run_rule(p, d)
    phases = [s.phase for s, _ in out]
    assert LandingPhase.DESCEND not in phases[:35]
    k = phases.index(LandingPhase.DESCEND)
    assert 35 + 29 <= k <= 35 + 31         # 0.3 s of dwell at 100 Hz
    st, cmd = out[k]
    assert st.t_handoff_s is not None
    assert cmd.target_z_offset_m == p.final_offset_m and not cmd.snap_z
    assert cmd.z_speed_mps == p.descent_speed_mps


def test_shaped_rule_pauses_outside_and_resumes_inside():
    p = replace(P, rule="shaped", dwell_s=0.0, pause_radius_m=0.08)
    st = landing_start(0.0)
    st, cmd = landing_step(st, p, 0.0, 0.01, -1.0)
    assert st.phase is LandingPhase.DESCEND
    st, cmd = landing_step(st, p, 0.01, 0.10, -0.6)
    assert st.phase is LandingPhase.PAUSED and cmd.target_z_offset_m == -0.6
    st, cmd = landing_step(st, p, 0.02, 0.05, -0.6)      # between radii: still paused
    assert st.phase is LandingPhase.PAUSED
    st, cmd = landing_step(st, p, 0.03, 0.03, -0.6)
    assert st.phase is LandingPhase.DESCEND and cmd.target_z_offset_m == p.final_offset_m


def test_paper_step_rule_removes_the_offset_at_once():
    p = replace(P, rule="paper_step")
    out = run_rule(p, [0.2, 0.1, 0.035, 0.2])
    st, cmd = out[2]
    assert st.phase is LandingPhase.DESCEND and cmd.snap_z and cmd.target_z_offset_m == 0.0
    assert out[1][1].target_z_offset_m == -p.z_offset_m
    assert out[3][0].phase is LandingPhase.DESCEND        # no pause in the paper's rule


def test_ramp_rule_hands_off_at_first_crossing():
    p = replace(P, rule="ramp")
    out = run_rule(p, [0.2, 0.039, 0.3])
    assert out[1][0].phase is LandingPhase.DESCEND
    assert out[1][1].z_speed_mps == p.descent_speed_mps and not out[1][1].snap_z


def test_abort_and_rover_loss_climb_back_and_hold():
    st = landing_start(0.0)
    st, cmd = landing_step(st, P, 0.0, 0.01, -0.5, abort=True)
    assert st.phase is LandingPhase.ABORTED and st.abort_reason == "abort requested"
    assert cmd.target_z_offset_m == -P.z_offset_m
    st, _ = landing_step(st, P, 0.1, 0.0, -0.5)           # stays aborted
    assert st.phase is LandingPhase.ABORTED
    st2, cmd = landing_step(landing_start(0.0), P, 0.0, 0.01, -0.5, rover_fresh=False)
    assert st2.phase is LandingPhase.ABORTED and st2.abort_reason == "rover lost"


def test_touchdown_ends_the_landing():
    st = LandingState(LandingPhase.DESCEND)
    st, cmd = landing_step(st, P, 1.0, 0.01, 0.1, touched_down=True)
    assert st.phase is LandingPhase.LANDED


def test_offset_filter_is_smooth_and_speed_limited():
    state = np.zeros(12)
    target = np.array([10.0, 0.0, -1.0])
    vmax = np.array([2.5, 2.5, 0.5])
    traj = []
    for _ in range(1500):
        offset_filter_step(state, target, vmax, 2.0, 2.0, 0.01)
        traj.append(state.copy())
    traj = np.array(traj)
    # the inner (acceleration) loop lags v_des a little: the speed overshoots < 1 %
    assert np.max(np.abs(traj[:, 3])) <= 2.5 * 1.01
    assert np.max(np.abs(traj[:, 5])) <= 0.5 * 1.01
    assert_allclose(traj[-1, 0:3], target, atol=1e-3)
    assert np.max(np.abs(traj[:, 6:9])) <= 2.0 * 1.001
    # continuous position, velocity and acceleration: bounded steps per tick; the jerk
    # is at most 3 w * 2 amax = 24 m/s^3, so the acceleration moves <= 0.24 per tick
    assert np.max(np.abs(np.diff(traj[:, 0:6], axis=0))) < 0.05
    assert np.max(np.abs(np.diff(traj[:, 6:9], axis=0))) <= 24.0 * 0.01 * 1.001


PAPER_G = load_guidance(ROOT / "configs" / "guidance_paper.toml")
OURS_G = load_guidance(ROOT / "configs" / "guidance.toml")


def test_guidance_files_select_the_approach():
    assert OURS_G.approach == "filter" and OURS_G.landing.rule == "shaped"
    assert PAPER_G.approach == "paper" and PAPER_G.landing.rule == "paper_step"
    assert PAPER_G.landing.handoff_radius_m == 0.04 and PAPER_G.landing.final_offset_m == 0.0


def test_paper_approach_sets_the_offset_at_once_without_feedforward():
    # the state as it is after the rebase at the request: the drone's relative position,
    # moving; the paper's reference is rover + [0, 0, -1] from this tick on
    state = np.array([-12.0, -1.0, -4.5, 1.0, 2.0, 3.0, 0.5, 0.5, 0.5, 7.0, 7.0, 7.0])
    target = np.array([0.0, 0.0, -1.0])
    reference_step(state, target, np.array([2.5, 2.5, 1.0]), PAPER_G, 0.01)
    assert_allclose(state[0:3], target, rtol=0, atol=0)
    assert_allclose(state[3:12], 0.0, rtol=0, atol=0)
    # the handoff step at 4 cm: the z offset drops to 0 in the same tick
    reference_step(state, np.zeros(3), np.ones(3), PAPER_G, 0.01)
    assert_allclose(state, 0.0, rtol=0, atol=0)


def test_filter_approach_is_the_offset_filter_bit_for_bit():
    a, b = np.zeros(12), np.zeros(12)
    target, vmax = np.array([10.0, -3.0, -1.0]), np.array([2.5, 2.5, 1.0])
    for _ in range(200):
        reference_step(a, target, vmax, OURS_G, 0.01)
        offset_filter_step(b, target, vmax, OURS_G.max_accel_mps2, OURS_G.bandwidth_radps,
                           0.01)
    assert np.array_equal(a, b)
    assert np.max(np.abs(a[3:6])) <= 2.5 * 1.01 and a[0] < 10.0      # still on its way


def test_follow_rule_never_hands_off():
    p = replace(P, rule="follow")
    out = run_rule(p, [0.2, 0.01, 0.0, 0.001] * 50)
    assert all(s.phase is LandingPhase.APPROACH for s, _ in out)
    assert all(c.target_z_offset_m == -p.z_offset_m and not c.snap_z for _, c in out)


def test_approach_key_is_checked(tmp_path):
    from sitl_vehicle.config import ConfigError
    bad = tmp_path / "g.toml"
    bad.write_text((ROOT / "configs" / "guidance_paper.toml").read_text()
                   .replace('approach = "paper"', 'approach = "teleport"'))
    with pytest.raises(ConfigError, match="reference.approach"):
        load_guidance(bad)
