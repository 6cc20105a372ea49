"""Landing logic (Sec. 6.2) and the offset filter, as pure functions."""
from dataclasses import replace

import numpy as np
from numpy.testing import assert_allclose

from sitl_vehicle.config import load_guidance
from sitl_vehicle.core.guidance import (LandingPhase, LandingState, landing_start, landing_step,
                                   offset_filter_step)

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
