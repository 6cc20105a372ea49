"""A MAVSDK 4.x script flown under the `sitl` fixture: MAVSDK talks to the vehicle as to
PX4 SITL (udpin://127.0.0.1:14540 + K); gcs.api checks the outcome on the world's truth.
In a seeded session vehicle time moves only while gcs reads (the lockstep), so the
script runs inside `free_running()`, where vehicle time runs by itself."""
import time

import pytest

pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402


def until(pred, wall_s: float, what: str):
    t_end = time.monotonic() + wall_s
    while not pred():
        assert time.monotonic() < t_end, f"timed out waiting for {what}"
        time.sleep(0.05)


@pytest.mark.sitl(seed=3, speed=2)
def test_mavsdk_takes_off_holds_and_lands(sitl):
    with sitl.free_running(), sitl.mavsdk() as (_mavsdk, system):
        tel, act = Telemetry(system), Action(system)
        until(tel.health_all_ok, 30, "health_all_ok")
        act.arm()
        act.set_takeoff_altitude(1.5)
        act.takeoff()
        until(lambda: tel.flight_mode().name == "HOLD" and
              abs(tel.position().relative_altitude_m - 1.5) < 0.05, 60, "the hover")
        act.land()
        until(lambda: not tel.armed(), 60, "landed and disarmed")
    t = sitl.telemetry()                    # back in the lockstep, the gcs's view
    assert t.landed_state == "on ground" and not t.armed, t
    assert abs(sitl.truth().drone_ned_m[2]) < 0.05
