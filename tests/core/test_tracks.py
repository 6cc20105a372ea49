"""Motion-capture tracks, the jump gate and the flight core's sample verdicts (pure)."""
import math

import numpy as np
import pytest

from sitl_vehicle.config import load_drone_sitl
from sitl_vehicle.core.flight_core import CoreSetup, FlightCore
from sitl_vehicle.core.geometry import norm
from sitl_vehicle.core.tracks import JumpGate, SampledTrack
from sitl_vehicle.params import ParamStore

from conftest import ROOT


def test_offset_is_the_least_delayed_sample_and_delay_shifts_it():
    tr = SampledTrack()
    tr.add(1.000, 1.004, np.array([0.0, 0, 0]))     # 4 ms late
    tr.add(1.010, 1.012, np.array([0.1, 0, 0]))     # 2 ms late: the new minimum
    assert tr.offset == pytest.approx(0.002)
    assert tr.last.t_s == pytest.approx(1.012)
    tr2 = SampledTrack()
    tr2.delay_s = 0.05                              # EHGO_EV_DELAY: 50 ms known a priori
    tr2.add(1.0, 1.0, np.zeros(3))
    assert tr2.last.t_s == pytest.approx(0.95)



def test_a_late_first_sample_moves_with_the_warm_up_mapping():
    """The first sample 50 ms late, the next 41 ms: mapped on the first offset they sat
    1 ms apart for 10 ms of motion (a tenfold velocity; at a process start the jump gate
    then refused 20 rover samples '1e11 m from the stream'). Moved with the mapping, they
    stay 10 ms apart."""
    tr = SampledTrack(horizon_s=0.025)
    tr.add(1.00, 1.050, np.array([0.00, 0.0, 0.0]))        # 1 m/s north
    tr.add(1.01, 1.051, np.array([0.01, 0.0, 0.0]))
    assert tr.offset == pytest.approx(0.041)
    np.testing.assert_allclose(tr.at(1.061), [0.02, 0, 0], atol=1e-9)


def test_a_sender_clock_jump_starts_a_new_time_base():
    """A sender whose clock jumped 1 s ahead (a realtime rover after a SIGSTOP): the
    samples of the old time base go, and the stream goes on from the new one."""
    tr = SampledTrack(horizon_s=0.025)
    for i in range(6):
        tr.add(1.0 + 0.01 * i, 1.1 + 0.01 * i, np.array([0.01 * i, 0.0, 0.0]))
    tr.add(2.06, 1.16, np.array([0.7, 0.0, 0.0]))           # d -0.9: learned anew
    assert tr.offset == pytest.approx(-0.9)
    assert tr.last.t_s == pytest.approx(1.16)
    np.testing.assert_allclose(tr.at(1.17), [0.7, 0, 0])   # one sample: held, no chord

def test_interpolates_extrapolates_within_the_horizon_then_gap():
    tr = SampledTrack(horizon_s=0.025)
    for i in range(3):
        tr.add(None, 0.01 * i, np.array([0.01 * i, 0.0, 0.0]))   # 1 m/s north
    np.testing.assert_allclose(tr.at(0.015), [0.015, 0, 0])     # between samples
    np.testing.assert_allclose(tr.at(0.040), [0.040, 0, 0])     # 20 ms ahead
    assert tr.at(0.050) is None                                 # past the horizon: a gap
    assert tr.age(0.05) == pytest.approx(0.03)
    tr.add(None, 0.015, np.ones(3))                             # out of order: dropped
    assert tr.last.t_s == pytest.approx(0.02)
    tr.clear()
    assert tr.last is None and math.isinf(tr.age(1.0)) and tr.offset is None


def test_jump_gate_rejects_a_run_then_reopens():
    g = JumpGate(run_max=3)
    assert g.check(0.1, 0.2) == "ok"
    assert [g.check(0.5, 0.2) for _ in range(5)] == \
        ["reject_first", "reject", "reject", "reopen", "ok"]
    assert g.check(0.0, 0.2) == "ok" and g.run == 0


@pytest.fixture
def core():
    cfg = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")
    params = ParamStore(cfg.gains, cfg.guidance, cfg.settings)
    setup = CoreSetup(cfg.vehicle, dict(params.values), cfg.control_hz, (0.0, 0.0, -1.0),
                      airborne=True)
    return FlightCore(setup, params)


def fly(core, n, p=(0.0, 0.0, -1.0), v=(0.0, 0.0, 0.0)):
    rng = np.random.default_rng(1)      # a real tracker never repeats a pose to the bit
    for _ in range(n):
        t = core.tick * core.dt
        core.mocap_in(np.array(p) + np.array(v) * t + rng.normal(0, 1e-5, 3), t, t)
        core.step(np.zeros(3), np.zeros(3))


def test_frozen_pose_in_flight_is_dropped_and_reported(core):
    fly(core, 20, v=(0.2, 0.0, 0.0))
    t = core.tick * core.dt
    last = core.mocap.last.p.copy()
    assert core.mocap_in(last, t, t) == "frozen"
    assert core.counts["frozen"] == 1
    ev = core.take_events()
    assert any(sev == "warning" and "frozen" in text for sev, text in ev)


def test_jump_gate_in_the_core_rejects_a_glitch_then_reopens(core):
    fly(core, 30)
    t = core.tick * core.dt
    assert core.mocap_in(np.array([0.5, 0.0, -1.0]), t, t) == "reject"
    assert core.counts["rejected"] == 1
    assert any("rejected" in text for _, text in core.take_events())
    # the stream itself moved: after run_max rejections the samples are taken again
    for i in range(core.mocap_gate.run_max):
        t += 0.01
        core.mocap_in(np.array([2.0, 0.0, -1.0]), t, t)
    assert core.mocap_gate.run == core.mocap_gate.run_max + 1
    assert any("accepted again" in text for _, text in core.take_events())


def test_airborne_core_holds_and_reports_modes(core):
    fly(core, 100)
    assert core.commander.armed and core.commander.mode.px4_name == "AUTO.LOITER"
    w = core.w_des
    hover = core.vehicle.hover_speed_radps
    assert np.all(np.abs(w - hover) < 0.05 * hover)      # about hover speed
    assert core.mocap_ok() and core.residual_m() < 1e-3


def test_a_burst_of_old_samples_is_stale_and_a_restarted_sender_is_learned_anew():
    tr = SampledTrack()
    tr.max_age_s = 0.15
    for i in range(50):                                  # current: 2 ms on the way
        assert tr.admit(0.01 * i, 0.01 * i + 0.002)
        tr.add(0.01 * i, 0.01 * i + 0.002, np.zeros(3))
    now = 2.5
    # the backlog of a stall, all arriving at once, up to 0.21 s old: all stale
    assert not any(tr.admit(0.3 + 0.01 * i, now) for i in range(200))
    assert tr.arrival_age_s == pytest.approx(now - 2.29 - 0.002)
    assert tr.admit(now - 0.001, now)                    # a current one is taken
    # a sender whose clock went back 10 s (restarted) and runs on at our pace:
    # dropped while its offset has held for less than RELEARN_S, then learned anew
    verdicts = [tr.admit(0.01 * i, now + 0.01 * i) for i in range(80)]
    first = verdicts.index(True)
    assert not any(verdicts[:first]) and all(verdicts[first:])
    assert first * 0.01 == pytest.approx(tr.RELEARN_S, abs=0.015)
    assert tr.offset == pytest.approx(now)


def _gap_then_burst(core, offset_m):
    """Hover, lose the motion capture for 2 s (flown blind, dead-reckoned), then get
    200 samples queued meanwhile (0.21-2.2 s old) at once, ``offset_m`` off, then
    current ones."""
    fly(core, 100)
    for _ in range(200):
        core.step(np.zeros(3), np.zeros(3))
    t = core.tick * core.dt
    p_old = np.array([offset_m, 0.0, -1.0])
    verdicts = {core.mocap_in(p_old + 1e-6 * i, t - 2.2 + 0.01 * i, t) for i in range(200)}
    core.take_events()
    fly(core, 50)
    return verdicts


def test_the_backlog_after_an_outage_is_dropped_and_the_estimate_reseated_once(core):
    verdicts = _gap_then_burst(core, 0.6)
    assert verdicts == {"stale"} and core.counts["stale"] == 200
    assert core.counts["reseats"] == 1 and core.counts["rejected"] == 0
    assert core.residual_m() < 1e-3 and norm(core.p_hat() - [0.0, 0.0, -1.0]) < 0.01
    texts = [text for _, text in core.take_events()]
    assert any("200 stale samples dropped" in x for x in texts), texts
    assert not any("accepted again" in x or "rejected" in x for x in texts), texts


def test_stale_samples_are_reported_when_the_run_begins_and_ends(core):
    fly(core, 20)
    t = core.tick * core.dt
    for i in range(5):
        assert core.mocap_in(np.array([0.0, 0.0, -1.0]), t - 1.0 + 0.01 * i, t) == "stale"
    assert core.rover_in(np.array([1.0, 0.0, -0.3]), t - 1.0, t) == "ok"     # its first
    texts = [text for _, text in core.take_events()]
    assert sum("older than the fusion horizon" in x for x in texts) == 1, texts
    assert core.mocap_in(np.array([0.0, 0.0, -1.0 + 1e-6]), t, t) == "ok"
    assert any("5 stale samples dropped" in x for _, x in core.take_events())


def test_a_clock_slip_carries_the_rover_forward(core):
    """The vehicle's loop stalled 0.5 s (real time: vehicle time paused) while the rover
    drove on at 0.45 m/s: its samples continue the old ones in time but 0.23 m further
    on. Carried forward by the pause (shift_rover_clock), the stream and the estimate
    continue them: no sample is refused, the estimate stays within a centimetre, and
    following is not refused. Left in place, the step was refused by the jump gate, the
    restarted estimate read it as 56 m/s^2, and following was refused for 10 s."""
    rng = np.random.default_rng(2)
    w, ahead = 0.225, 0.0                   # a 2 m circle at 0.45 m/s

    def rover(tr):
        return np.array([2 * math.cos(w * tr), 2 * math.sin(w * tr), -0.3])

    worst = 0.0
    for k in range(600):
        t = core.tick * core.dt
        if k == 300:
            ahead = 0.5                     # the rover's clock ran on while ours paused
            core.shift_rover_clock(-ahead)
        core.mocap_in(np.array([0, 0, -1.0]) + rng.normal(0, 1e-5, 3), t, t)
        tr = t + ahead
        assert core.rover_in(rover(tr) + rng.normal(0, 1e-4, 3), tr + 100.0, t + 0.005) == "ok"
        core.step(np.zeros(3), np.zeros(3))
        if k >= 300:
            worst = max(worst, norm(core.rover_est.c[0, :2] - rover(tr)[:2]))
            assert core.inputs.envelope is None, (k, core.inputs.envelope)
    assert worst < 0.01, worst
    assert core.counts["rejected"] == 0


def test_a_sample_within_a_millisecond_of_the_last_is_not_kept():
    """Mapped microseconds after the last one (a clock mapping that stepped), a sample
    made the two-point extrapolation put the stream 921 m off: it is not kept."""
    tr = SampledTrack()
    tr.sync = True
    for i in range(5):
        assert tr.add(0.01 * i, 0.01 * i, np.array([0.01 * i, 0, 0]))
    assert not tr.add(0.0405, 0.0405, np.array([0.05, 0, 0]))     # 0.5 ms on
    assert abs(tr.at(0.05)[0] - 0.05) < 1e-9
    tr.translate(np.array([1.0, 0, 0]), 0.1)                      # a pause: carried on
    assert tr.last.p[0] == pytest.approx(1.04)
    assert not tr.add(0.08, 0.09, np.array([1.08, 0, 0]))          # sent during it
    assert tr.add(0.11, 0.11, np.array([1.11, 0, 0]))
