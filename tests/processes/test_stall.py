"""On wall-clock time (--realtime), a stalled bridge is a motion-capture outage,
never a flyaway. One realtime stack for the module (tests/stalllib.py): the
bridge SIGSTOPped for 0.5, 2 and 5 s in hover and while following the rover, the rover
process for 2 s, and a burst of 200 old samples on the vehicle's motion-capture port.
The drone moves at most 0.5 m from where the outage began (truth) and follows the rover
again within 10 cm when asked. FS_MOCAP_HOLD is 8 s here, so that a 5 s outage is a
hold throughout (2 s by default: it would then land in place, blind)."""
import pytest

import stalllib as S

# SIGSTOP stalls measured on the wall clock, after the rest of the suite (realtime). They
# held beside the other workers in three whole runs once the wall-clock processes ran at
# nice -10 (sitl_vehicle/priority.py), and failed in the fourth: the motion capture came
# 0.4 s late once even so, and the stack at nice -10 took the CPU from the lockstep
# tests beside it (a gcs watch froze for 4.9 s, a mission's wall-clock wait ran short)
pytestmark = [pytest.mark.processes, pytest.mark.realtime]

MOVED_M, FOLLOW_M = 0.5, 0.10


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    f = S.start(tmp_path_factory.mktemp("stall"))
    try:
        f.takeoff(1.5)
        yield f
    finally:
        f.close()


@pytest.mark.parametrize("wall_s", [0.5, 2.0, 5.0])
def test_bridge_stall_in_hover_is_a_hold(flight, wall_s):
    r = S.stall_case(flight, "bridge", wall_s, following=False)
    assert r["moved"] <= MOVED_M and r["mode"] == "AUTO.LOITER", flight.logs()


@pytest.mark.parametrize("wall_s", [0.5, 2.0, 5.0])
def test_bridge_stall_while_following_holds_then_follows_again(flight, wall_s):
    if flight.mode() != "AUTO.FOLLOW_TARGET":
        S.refollow(flight)
    r = S.stall_case(flight, "bridge", wall_s, following=True)
    assert r["moved"] <= MOVED_M and r["refollow"] <= FOLLOW_M, flight.logs()
    if wall_s >= 2.0:     # the bridge said what it dropped
        assert any("stalled" in t and "older than" in t for t in flight.g.texts), flight.logs()


def test_rover_stall_while_following_holds_then_follows_again(flight):
    if flight.mode() != "AUTO.FOLLOW_TARGET":
        S.refollow(flight)
    r = S.stall_case(flight, "rover", 2.0, following=True)
    assert r["moved"] <= MOVED_M and r["refollow"] <= FOLLOW_M, flight.logs()


def test_a_burst_of_old_samples_is_dropped_while_following(flight):
    if flight.mode() != "AUTO.FOLLOW_TARGET":
        S.refollow(flight)
    r = S.burst_case(flight)
    assert r["mode"] == "AUTO.FOLLOW_TARGET" and r["worst"] <= MOVED_M, flight.logs()
    assert r["refollow"] <= FOLLOW_M, flight.logs()
    assert any("stale samples dropped" in t for t in flight.g.texts), flight.logs()
