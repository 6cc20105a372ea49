"""The real-time vehicle as MAVSDK 4.x sees it: connect, telemetry, arm, take off,
hold, land, disarm; parameters. Real processes on loopback; motion capture from the
vehicle's world over zenoh through the bridge's relay."""
import time

import pytest

from harness import wait_for

import mavsdk  # noqa: E402,F401  (installed: the module is skipped otherwise)
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

# the stack of the `sitl` fixture (gcs/pytest_plugin.py), not seeded: vehicle time runs
# by itself at speed 1 while MAVSDK flies it
pytestmark = [pytest.mark.processes, pytest.mark.sitl(seed=None, speed=1)]


def test_mavsdk_flies_the_vehicle(sitl):
    with sitl.mavsdk() as (_m, system):
        tel, act, par = Telemetry(system), Action(system), Param(system)
        assert system.get_system_id() == 1
        wait_for(lambda: tel.health_all_ok(), 15, "health_all_ok")
        h = tel.health()
        assert h.is_local_position_ok and h.is_global_position_ok and h.is_home_position_ok
        assert not tel.armed() and not tel.in_air()
        assert tel.landed_state().name == "ON_GROUND"
        bat = tel.battery()
        assert 90 <= bat.remaining_percent <= 100 or 0.9 <= bat.remaining_percent <= 1.0
        pos = tel.position()
        assert abs(pos.latitude_deg - 47.397742) < 1e-4
        q = tel.attitude_quaternion()
        assert abs(q.w) > 0.99
        # parameters through MAVSDK (REAL32, and INT32 packed bytewise)
        assert abs(par.get_param_float("MIS_TAKEOFF_ALT") - 1.5) < 1e-6
        par.set_param_float("MIS_TAKEOFF_ALT", 1.5)
        assert par.get_param_int("LND_RULE") == 0
        act.arm()
        wait_for(lambda: tel.armed(), 5, "armed")
        act.set_takeoff_altitude(1.5)
        act.takeoff()
        wait_for(lambda: tel.in_air(), 10, "in_air")
        wait_for(lambda: tel.flight_mode().name == "HOLD" and
                 abs(tel.position().relative_altitude_m - 1.5) < 0.05, 20, "hover at 1.5 m")
        e = tel.attitude_euler()
        assert abs(e.roll_deg) < 5 and abs(e.pitch_deg) < 5
        act.hold()
        t_hold = time.monotonic()
        alts = []
        while time.monotonic() - t_hold < 2.0:
            alts.append(tel.position().relative_altitude_m)
            time.sleep(0.1)
        assert max(abs(a - 1.5) for a in alts) < 0.05
        act.land()
        wait_for(lambda: tel.flight_mode().name == "LAND", 5, "LAND mode")
        wait_for(lambda: not tel.in_air(), 15, "on the ground")
        wait_for(lambda: not tel.armed(), 5, "disarmed after landing")
        assert abs(tel.position().relative_altitude_m) < 0.1
