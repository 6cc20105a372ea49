"""MAVSDK 4.x's Mission plugin on the vehicle (issue 25 item 9): a mission whose items
carry a speed (MAVSDK writes each as DO_CHANGE_SPEED, which the vehicle refused at
upload: "mission command 178 not supported") and return-to-launch after it flies as PX4
flies it; a goto_location outside the geofence during the takeoff (MAVSDK switches to
HOLD first, then sends DO_REPOSITION) is refused and leaves the takeoff as it was.
Real processes on loopback, as tests/processes/test_vehicle_mavsdk.py."""
import math
import time

import pytest

from harness import wait_for

import mavsdk  # noqa: E402,F401  (installed: the module is skipped otherwise)
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

# the `sitl` fixture's stack (gcs/pytest_plugin.py), not seeded, at speed 2
pytestmark = [pytest.mark.processes, pytest.mark.sitl(seed=None, speed=2)]
SPEED = 0.5          # m/s, the mission's (REF_VXY_MAX is 2.5)


def _item(lat, lon, speed):
    return MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=1.5,
                       speed_m_s=speed, is_fly_through=False, acceptance_radius_m=0.1,
                       camera_action=MissionItem.CameraAction.NONE,
                       vehicle_action=MissionItem.VehicleAction.NONE)


def test_mavsdk_mission_with_a_speed_and_rtl_after_flies(sitl):
    with sitl.mavsdk() as (_m, system):
        tel, act, mis = Telemetry(system), Action(system), Mission(system)
        wait_for(lambda: tel.health_all_ok(), 20, "health_all_ok")
        home = tel.position()
        act.arm()
        act.set_takeoff_altitude(1.5)
        act.takeoff()
        wait_for(lambda: tel.flight_mode().name == "TAKEOFF", 10, "TAKEOFF")
        with pytest.raises(Exception, match="DENIED"):      # 1.1 km north: outside
            act.goto_location(home.latitude_deg + 0.01, home.longitude_deg,
                              home.absolute_altitude_m + 2.0, 0.0)
        time.sleep(0.3)
        assert tel.flight_mode().name == "TAKEOFF"          # left it for HOLD before
        wait_for(lambda: tel.flight_mode().name == "HOLD" and
                 abs(tel.position().relative_altitude_m - 1.5) < 0.05, 30, "hover")
        dlat = 2.0 / 111_320.0                              # 2 m north, then 2 m east
        dlon = 2.0 / (111_320.0 * math.cos(math.radians(home.latitude_deg)))
        plan = MissionPlan([_item(home.latitude_deg + dlat, home.longitude_deg, SPEED),
                            _item(home.latitude_deg + dlat, home.longitude_deg + dlon,
                                  SPEED)])
        mis.set_return_to_launch_after_mission(True)
        mis.upload_mission(plan)
        mis.start_mission()
        wait_for(lambda: tel.flight_mode().name == "MISSION", 10, "MISSION")
        # MAVSDK's speed is the speed after its item (a DO_CHANGE_SPEED after the
        # waypoint): the first leg flies at the default, the second at SPEED
        first, second = [], []
        t_end = time.monotonic() + 90.0
        while time.monotonic() < t_end and tel.flight_mode().name != "RETURN_TO_LAUNCH":
            v, p = tel.velocity_ned(), tel.position()
            east = (p.longitude_deg - home.longitude_deg) / dlon * 2.0
            (second if east > 0.2 else first).append(math.hypot(v.north_m_s, v.east_m_s))
            time.sleep(0.05)
        assert tel.flight_mode().name == "RETURN_TO_LAUNCH", (first, second)
        print(f"mission: max ground speed {max(first):.2f} m/s on the first leg (the "
              f"default), {max(second):.2f} m/s on the second (asked {SPEED})")
        assert max(first) > SPEED * 1.5, first
        assert SPEED * 0.6 < max(second) < SPEED * 1.15, second
        wait_for(lambda: not tel.in_air(), 90, "landed after the return")
        wait_for(lambda: not tel.armed(), 10, "disarmed")
        p = tel.position()
        north = (p.latitude_deg - home.latitude_deg) * 111_320.0
        assert abs(north) < 0.2 and abs(p.relative_altitude_m) < 0.1, (north, p)
