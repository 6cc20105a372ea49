"""The bridge after a stall of its own, as pure logic: the relay drops the
backlog older than the fusion horizon (and learns a restarted publisher's clock), the
supervisor restarts its dwell and does not take its own pause for a lost stream."""
import numpy as np

from bridge.relay import RELEARN_S, MocapRelay
from bridge.supervisor import Phase, Supervisor, SupervisorParams
from test_bridge import LANDING, _inp


def _relay(max_age_s=0.15):
    r = MocapRelay.__new__(MocapRelay)          # its clock logic only, no sockets
    r.max_age_s, r._offset, r._old = max_age_s, {}, {}
    return r


def test_relay_drops_the_backlog_of_a_stall_and_learns_a_restarted_clock():
    r = _relay()
    for i in range(100):                        # live: 3 ms on the way
        assert r._fresh("drone", 10_000 * i, 0.01 * i + 0.003)
    now = 3.0                                   # 2 s stalled: the queue arrives at once
    burst = [r._fresh("drone", 1_000_000 + 10_000 * i, now + 1e-5 * i) for i in range(200)]
    assert not any(burst[:185]) and all(burst[186:])     # up to 0.15 s old goes on
    # a publisher restarted (its clock back at 0), at our pace: learned after RELEARN_S
    v = [r._fresh("drone", 10_000 * i, now + 0.01 * i) for i in range(80)]
    first = v.index(True)
    assert not any(v[:first]) and all(v[first:]) and abs(first * 0.01 - RELEARN_S) < 0.015


def test_supervisor_restarts_its_dwell_after_a_stall_and_judges_ages_afresh():
    sup = Supervisor(SupervisorParams(LANDING))
    assert sup.request(_inp(0.0), z_offset_m=1.0)[0]
    t = 0.0
    for _ in range(25):                         # inside the radius for 0.25 s of 0.3
        t += 0.01
        sup.step(_inp(t, d=np.array([0.01, 0.0, -1.3]), mode=(4, 8)))
    assert sup.phase is Phase.APPROACH
    t += 2.0                                    # the bridge stalled 2 s
    sup.resumed(t)
    assert any("dwell" in e for e in sup.take_events())
    # its last samples are 2 s old: neither an abort nor a step of the rule on them
    sup.step(_inp(t, d=np.array([0.01, 0.0, -1.3]), age=2.0, rage=2.0, mode=(4, 8)))
    assert sup.phase is Phase.APPROACH
    t0 = t
    while sup.phase is Phase.APPROACH and t < t0 + 1.0:
        t += 0.01
        sup.step(_inp(t, d=np.array([0.01, 0.0, -1.3]), mode=(4, 8)))
    assert sup.phase is Phase.LANDING and t - t0 >= LANDING.dwell_s - 0.015
    # past the grace a silent stream aborts as before
    sup2 = Supervisor(SupervisorParams(LANDING))
    sup2.request(_inp(0.0), z_offset_m=1.0)
    sup2.resumed(1.0)
    sup2.step(_inp(1.0 + LANDING.dwell_s + 0.6, age=0.6, mode=(4, 8)))
    assert sup2.phase is Phase.ABORTED
