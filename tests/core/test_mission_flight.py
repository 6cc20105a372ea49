"""Mission items as MAVSDK's Mission plugin and QGroundControl's planner write them
(sitl_vehicle/core/mission_flight.py), and a refused command changing nothing: the
commander as pure logic, driven as in test_commander.py."""
import math

from pymavlink.dialects.v20 import common as MAV

from sitl_vehicle.config import load_drone_sitl
from sitl_vehicle.core.commander import MissionItem
from sitl_vehicle.core.mission_flight import MISSION_COMMANDS
from sitl_vehicle.core.modes import FlightMode as M
from sitl_vehicle.core.modes import MavResult
from sitl_vehicle.mavlink.decode import mission_item_to_local

from conftest import ROOT
from test_commander import Sim, _mission_sim, airborne

TKO, WP, RTL, DELAY, YAW, JUMP, SPEED = 22, 16, 20, 93, 115, 177, 178
CFG = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")


def _item(seq, cmd, p=None, p1=0.0, p2=0.0, p3=0.0, p4=0.0):
    return MissionItem(seq, cmd, p, p1, p2, 1, (), p3, p4)


def _climb(s, z=-1.5):
    s.p[2] = z
    s.tick()
    s.events()


def test_do_change_speed_sets_the_cruise_speed_then_rtl():
    s = _mission_sim([_item(0, TKO, (0.0, 0.0, -1.5)), _item(1, SPEED, None, 1.0, 0.4),
                      _item(2, WP, (2.0, 0.0, -1.5)), _item(3, RTL)])
    _climb(s)
    g = s.tick()                                  # the speed item at once, then the waypoint
    assert s.c.mission_seq == 2 and g.target.tolist() == [2.0, 0.0, -1.5]
    assert g.vmax[0] == 0.4 and g.vmax[1] == 0.4 and g.vmax[2] == 1.0
    assert "mission: cruise speed 0.40 m/s" in s.events()
    s.p[0] = 2.0
    s.tick(2)
    assert s.c.mode is M.AUTO_RTL                  # return at its own (default) speed
    assert s.c.mission_reached == [0, 1, 2, 3]


def test_do_change_speed_is_limited_by_ref_vxy_max_and_minus_2_restores():
    s = _mission_sim([_item(0, TKO, (0.0, 0.0, -1.5)), _item(1, SPEED, None, 1.0, 9.0),
                      _item(2, WP, (2.0, 0.0, -1.5)), _item(3, SPEED, None, 1.0, -2.0),
                      _item(4, WP, (0.0, 0.0, -1.5))])
    _climb(s)
    assert s.tick().vmax[0] == 2.5
    assert "mission: cruise speed 2.50 m/s (limited by REF_VXY_MAX 2.5)" in s.events()
    s.p[0] = 2.0
    s.tick()
    assert s.tick().vmax[0] == 2.5 and s.c.mission_seq == 4


def test_do_jump_repeats_then_goes_on_and_a_loop_without_navigation_holds():
    s = _mission_sim([_item(0, TKO, (0.0, 0.0, -1.5)), _item(1, WP, (1.0, 0.0, -1.5)),
                      _item(2, WP, (0.0, 0.0, -1.5)), _item(3, JUMP, None, 1.0, 2.0),
                      _item(4, DELAY, None, 0.5)])
    _climb(s)
    seen = []
    for _ in range(2000):
        if s.c.mission_seq == 4:
            break
        s.tick()
        if s.c.mission_seq in (1, 2):
            s.p[0] = 1.0 if s.c.mission_seq == 1 else 0.0
        seen.append(s.c.mission_seq)
    assert [a for a, b in zip(seen, seen[1:] + [None]) if a != b].count(1) == 3   # 1 + 2
    waited = s.until(lambda: s.c.mode is not M.AUTO_MISSION, 1.0)
    assert 0.49 <= waited <= 0.52                      # NAV_DELAY param1 s, then complete
    loop = _mission_sim([_item(0, TKO, (0.0, 0.0, -1.5)), _item(1, JUMP, None, 1.0, -1.0)])
    _climb(loop)
    loop.tick()
    assert loop.c.mode is M.AUTO_LOITER


def test_condition_yaw_and_roi_point_the_nose_then_loiter_turns_back():
    s = _mission_sim([_item(0, TKO, (0.0, 0.0, -1.5)), _item(1, YAW, None, 90.0),
                      _item(2, DELAY, None, 0.2), _item(3, YAW, None, 45.0, 0.0, -1.0, 1.0),
                      _item(4, DELAY, None, 0.2),
                      _item(5, 195, (0.0, -3.0, -1.5)), _item(6, DELAY, None, 0.2)])
    _climb(s)
    assert math.isclose(s.tick().yaw, math.pi / 2)
    s.until(lambda: s.c.mission_seq == 4, 1.0)
    assert math.isclose(s.tick().yaw, math.pi / 4)       # relative, counter-clockwise
    s.until(lambda: s.c.mission_seq == 6, 1.0)
    assert math.isclose(s.tick().yaw, -math.pi / 2)      # toward the ROI, to the west
    s.until(lambda: s.c.mode is M.AUTO_LOITER, 1.0)
    assert s.tick().yaw == 0.0


def test_camera_and_gimbal_items_are_accepted_and_say_nothing_to_do():
    s = _mission_sim([_item(0, TKO, (0.0, 0.0, -1.5)), _item(1, 2000), _item(2, 1000),
                      _item(3, 206), _item(4, DELAY, None, 0.1)])
    _climb(s)
    s.tick()
    ev = s.events()
    assert "mission item 1: IMAGE_START_CAPTURE: no camera or gimbal here, nothing to do" in ev
    assert "mission item 2: DO_GIMBAL_MANAGER_PITCHYAW: no camera or gimbal here, " \
           "nothing to do" in ev
    assert s.c.mission_seq == 4


def _mi(cmd, frame=MAV.MAV_FRAME_MISSION, p1=0.0, x=0, y=0, z=0.0):
    return MAV.MAVLink_mission_item_int_message(1, 1, 1, frame, cmd, 0, 1, p1, 0, 0,
                                                math.nan, x, y, z, 0)


def test_the_uploads_mavsdk_and_qgc_write_are_taken():
    f0, f1 = CFG.settings.fence_min_ned_m, CFG.settings.fence_max_ned_m
    for cmd in (SPEED, JUMP, DELAY, YAW, 201, 197, 2000, 2001, 2500, 1000, 205, 206, 530):
        assert cmd in MISSION_COMMANDS
        it = mission_item_to_local(_mi(cmd, p1=1.0), CFG.origin, f0, f1)
        assert it.command == cmd and it.p_ned is None
    roi = mission_item_to_local(_mi(195, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    x=int(CFG.origin.lat_deg * 1e7) + 100,
                                    y=int(CFG.origin.lon_deg * 1e7), z=1.0),
                                CFG.origin, f0, f1)
    assert 1.0 < roi.p_ned[0] < 1.2 and abs(roi.p_ned[2] + 1.0) < 1e-6
    try:
        mission_item_to_local(_mi(DELAY, p1=-1.0), CFG.origin, f0, f1)
        raise AssertionError("a NAV_DELAY to a time of day was taken")
    except ValueError as e:
        assert "time of day" in str(e)


def test_a_refused_goto_during_takeoff_changes_nothing():
    """MAVSDK's goto_location switches to HOLD first, then sends DO_REPOSITION: the
    refusal (outside the geofence) left AUTO.TAKEOFF for AUTO.LOITER 1 s into the
    climb."""
    s = Sim()
    assert s.arm()[0] is MavResult.ACCEPTED
    assert s.takeoff(1.5)[0] is MavResult.ACCEPTED
    s.p[2] = -0.5
    s.tick(20)
    s.events()
    hold = s.c.hold_ned.copy()
    assert s.set_mode(M.AUTO_LOITER) == (MavResult.ACCEPTED, "mode AUTO.LOITER")
    res, text = s.c.cmd_reposition(s.now(), [500.0, 0.0, -2.0])
    assert res is MavResult.DENIED and "outside the geofence" in text
    assert s.c.mode is M.AUTO_TAKEOFF and s.c.hold_ned.tolist() == hold.tolist()
    assert s.events() == ["mode AUTO.LOITER", "mode AUTO.TAKEOFF: the goto was refused"]
    s.p[2] = -1.5
    s.tick()
    assert s.c.mode is M.AUTO_LOITER                  # the takeoff completes as asked
    # the two can arrive ticks apart (a busy machine): a refused goto within
    # LOITER_UNDO_S of the switch undoes it; a switch to HOLD on its own, or a refused
    # goto later than that, stays as it is
    s3 = airborne(Sim())
    assert s3.set_mode(M.POSCTL)[0] is MavResult.ACCEPTED
    assert s3.set_mode(M.AUTO_LOITER)[0] is MavResult.ACCEPTED
    s3.tick(3)
    assert s3.c.cmd_reposition(s3.now(), [500.0, 0.0, -2.0])[0] is MavResult.DENIED
    assert s3.c.mode is M.POSCTL
    s2 = airborne(Sim())
    assert s2.set_mode(M.POSCTL)[0] is MavResult.ACCEPTED
    assert s2.set_mode(M.AUTO_LOITER)[0] is MavResult.ACCEPTED
    s2.tick(60)
    assert s2.c.cmd_reposition(s2.now(), [500.0, 0.0, -2.0])[0] is MavResult.DENIED
    assert s2.c.mode is M.AUTO_LOITER


def test_a_mission_started_on_the_ground_climbs_to_its_first_waypoint():
    """MAVSDK's mission example arms and starts a mission of waypoints, no takeoff item:
    PX4 climbs to the first; the landed state goes TAKEOFF, then IN_AIR."""
    from sitl_vehicle.core.modes import LandedState, Motors
    s = _mission_sim([_item(0, WP, (1.0, 0.0, -1.5)), _item(1, RTL)])
    g = s.tick()
    assert g.motors is Motors.FLY and g.target.tolist() == [1.0, 0.0, -1.5]
    assert s.c.landed is LandedState.TAKEOFF
    s.p[:] = (0.5, 0.0, -0.8)
    s.tick()
    assert s.c.landed is LandedState.IN_AIR and s.c.mode is M.AUTO_MISSION
    s.p[:] = (1.0, 0.0, -1.5)
    s.tick(2)
    assert s.c.mode is M.AUTO_RTL
