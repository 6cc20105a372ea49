"""gcs.api against the real stack (link, vehicle, rover, bridge as processes; MAVLink on
loopback; zenoh): every call is one of gcs's own functions, every failure one type with
the vehicle's reason, every wait in vehicle time. The stacks come from the plugin's own
`sitl` fixture (gcs/pytest_plugin.py), seeded."""
import math

import pytest

from gcs.api import (BadInput, CheckFailed, NotRunning, Refused, Session, SitlError, Timeout)

pytestmark = pytest.mark.processes


@pytest.mark.sitl(seed=4)
def test_fly_track_and_land_on_the_rover_with_typed_failures(sitl):
    t0 = sitl.telemetry()
    assert t0.armed is False and t0.landed_state == "on ground", t0
    assert t0.rover_position_ned_m is not None and t0.mode == "AUTO.LOITER", t0
    # refusals: the vehicle's own reason, one type; bad input before anything is sent
    with pytest.raises(Refused) as e:
        sitl.set_param("MIS_TAKEOFF_ALT", 1000)
    assert "out of range [0.2, 100]" in e.value.reason, e.value
    with pytest.raises(Refused) as e:
        sitl.get_param("MIS_TAKEOF_ALT")
    assert "did you mean MIS_TAKEOFF_ALT" in str(e.value)
    with pytest.raises(Refused) as e:
        sitl.inject_failure("mocap", "off")          # SYS_FAILURE_EN = 0: denied
    assert e.value.reason and "failure" in str(e.value)
    for bad in (lambda: sitl.takeoff(500), lambda: sitl.takeoff("x"),
                lambda: sitl.wait_until(), lambda: sitl.wait_until(landed=True, hover=True),
                lambda: sitl.rover_path("spiral"), lambda: sitl.set_mode("FLY")):
        with pytest.raises(BadInput):
            bad()
    assert issubclass(Refused, SitlError) and issubclass(Timeout, SitlError)
    assert sitl.telemetry().armed is False, "bad input armed nothing"

    assert sitl.set_param("MIS_TAKEOFF_ALT", 1.0) == pytest.approx(1.0)
    assert sitl.get_param("mis_takeoff_alt") == pytest.approx(1.0)
    sitl.rover_path("figure8", speed_mps=0.3, size_m=1.2)
    hover = sitl.takeoff(1.5)
    assert abs(hover.altitude_m - 1.5) < 0.03 and abs(hover.vz_mps) < 0.03, hover
    waited = sitl.wait_until(altitude_above=1.4, timeout_s=5)
    assert waited < 0.5
    v0 = sitl.vehicle_time_s()
    with pytest.raises(Timeout):
        sitl.wait_until(altitude_above=10.0, timeout_s=1.5)
    assert 1.5 <= sitl.vehicle_time_s() - v0 < 3.0, "a wait of 1.5 s of vehicle time"
    at = sitl.goto(0.5, 0.5, -1.5)
    assert math.dist(at.position_ned_m, (0.5, 0.5, -1.5)) < 0.06, at
    sitl.track(1.0)
    sitl.wait_until(lambda t: t.mode == "AUTO.FOLLOW_TARGET" and
                    t.distance_to_rover_m is not None and t.distance_to_rover_m < 0.1,
                    timeout_s=30)
    tr = sitl.truth()
    assert tr.horizontal_to_rover_m < 0.1 and 0.9 < -tr.relative_ned_m[2] < 1.1, tr
    td = sitl.land_on_rover(timeout_s=120)
    assert td.source == "truth" and td.horizontal_m < 0.05, td
    assert td.text.startswith("landed on the rover: touchdown error"), td
    sitl.check_landed_on_rover(within_m=0.05)
    with pytest.raises(CheckFailed):
        sitl.check_landed_on_rover(within_m=td.horizontal_m / 2)
    sitl.wait_until(disarmed=True, timeout_s=10)
    assert any("landed on the rover" in m for m in sitl.messages()), sitl.messages()
    assert "arrived" in sitl.transcript


@pytest.mark.sitl(seed=5)
def test_missions_pass_fail_and_a_failure_injected_in_flight(sitl):
    with pytest.raises(BadInput):
        sitl.run_mission("no_such_mission")
    with pytest.raises(CheckFailed) as e:
        sitl.run_mission("failing_check")            # a shipped mission, by name
    res = e.value.result
    assert not res.passed and res.exit_code == 1, res
    assert [c["name"] for c in res.failed_checks()] == ["landed"], res
    assert res.vehicle_time_s >= 1.0 and res.touchdown_error_m is None, res
    # hovering now: the drone's motion capture off for good, with SYS_FAILURE_EN on
    assert sitl.set_param("SYS_FAILURE_EN", 1) == 1
    ack = sitl.inject_failure("mocap", "off")
    assert ack.what == "failure mocap off"
    sitl.wait_until(landed=True, timeout_s=60)       # it lands blind (FS_MOCAP_HOLD)
    t = sitl.telemetry()
    assert t.landed_state == "on ground", t
    assert any("motion capture" in m.lower() for m in sitl.messages(40)), sitl.messages(40)
    d = sitl.truth().drone_ned_m
    assert math.hypot(d[0], d[1]) < 0.15 and d[2] > -0.05, d   # down near where it was


def _landing(run_dir) -> tuple:
    with Session.up(seed=6, speed="max", run_dir=run_dir) as s:
        s.rover_path("figure8", speed_mps=0.3, size_m=1.2)
        hover = s.takeoff(1.5)
        s.goto(0.5, 0.5, -1.5)
        td = s.land_on_rover()
        t = s.vehicle_time_s()
    with pytest.raises(NotRunning):
        s.telemetry()                       # closed: the processes are gone
    return hover, td, t


def test_the_same_seed_and_calls_fly_the_same_flight(tmp_path):
    (h1, td1, t1), (h2, td2, t2) = _landing(tmp_path / "a"), _landing(tmp_path / "b")
    assert h1 == h2, (h1, h2)               # the settled hover: same tick, same state
    # the touchdown: tests/processes/test_lockstep.py's bound (one residual of 0.02 mm)
    assert max(abs(a - b) for a, b in zip(td1.error_m, td2.error_m)) <= 5e-5, (td1, td2)
    assert td1.horizontal_m < 0.05 and t1 == t2, (td1, t1, t2)


def test_a_closed_or_missing_session_is_not_running(tmp_path):
    with pytest.raises(NotRunning):
        Session.attach(tmp_path / "no-session.json")
    with pytest.raises(BadInput):
        Session.up(scenario=tmp_path / "missing.toml")
