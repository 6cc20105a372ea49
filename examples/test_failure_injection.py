"""Failure injection (MAV_CMD_INJECT_FAILURE, as PX4's `failure` command): what the
vehicle does when its motion capture goes, told by its own STATUSTEXT and the truth."""
import math

import pytest

from gcs.api import Refused


@pytest.mark.sitl(seed=2)
def test_injection_is_refused_until_enabled(sitl):
    with pytest.raises(Refused) as e:
        sitl.inject_failure("mocap", "off")
    assert "SYS_FAILURE_EN" in e.value.reason


@pytest.mark.sitl(seed=2)
def test_a_short_dropout_is_flown_through(sitl):
    sitl.set_param("SYS_FAILURE_EN", 1)
    sitl.takeoff(1.5)
    sitl.inject_failure("mocap", "off", duration_s=0.05)   # 50 ms: under FS_MOCAP_TO
    sitl.fly(2.0)
    t = sitl.telemetry()
    assert t.mode == "AUTO.LOITER" and t.armed
    assert math.dist(sitl.truth().drone_ned_m, (0.0, 0.0, -1.5)) < 0.02


@pytest.mark.sitl(seed=2)
def test_losing_motion_capture_for_good_lands_blind(sitl):
    sitl.set_param("SYS_FAILURE_EN", 1)
    sitl.takeoff(1.5)
    sitl.inject_failure("mocap", "off")                    # until cleared
    sitl.wait_until(landed=True, timeout_s=60)
    drone = sitl.truth().drone_ned_m
    assert math.hypot(drone[0], drone[1]) < 0.15, drone     # down near where it hovered
    assert any("motion capture" in m.lower() for m in sitl.messages(40))
