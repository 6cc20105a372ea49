"""MAVLink decoding of commands and mission items (mavlink/decode.py), pure."""
import math
import os

os.environ.setdefault("MAVLINK20", "1")
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pymavlink.dialects.v20 import common as M  # noqa: E402

from sitl_vehicle.config import Origin  # noqa: E402
from sitl_vehicle.core.modes import FlightMode, MavResult  # noqa: E402
from sitl_vehicle.mavlink.decode import (CoreCommand, Refused, decode_command,  # noqa: E402
                                         mission_item_to_local)
from sitl_vehicle.mavlink.geodesy import global_to_local, local_to_global  # noqa: E402

ORIGIN = Origin(47.397742, 8.545594, 488.0)
NAN = math.nan
HERE = np.array([1.0, 2.0, -1.5])
FENCE = ((-50.0, -50.0, -30.0), (50.0, 50.0, 1.0))


def long(cmd, *p):
    p = list(p) + [NAN] * (7 - len(p))
    return M.MAVLink_command_long_message(1, 1, cmd, 0, *p)


def cint(cmd, frame, p1=NAN, p2=NAN, p3=NAN, p4=NAN, x=0, y=0, z=NAN):
    return M.MAVLink_command_int_message(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z)


def test_arm_disarm_and_force():
    assert decode_command(long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), HERE, ORIGIN) == \
        CoreCommand("arm", (True, False))
    assert decode_command(long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196), HERE, ORIGIN) == \
        CoreCommand("arm", (False, True))
    bad = decode_command(long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5), HERE, ORIGIN)
    assert isinstance(bad, Refused) and bad.result is MavResult.DENIED


def test_takeoff_altitude_is_amsl_for_long_and_relative_for_int_relative_frames():
    # PX4: param7 AMSL; the climb is from where the drone is (z = -1.5: 1.5 m up)
    c = decode_command(long(M.MAV_CMD_NAV_TAKEOFF, *[NAN] * 6, ORIGIN.alt_m + 3.0), HERE, ORIGIN)
    assert c.name == "takeoff" and c.args[0] == pytest.approx(3.0 - 1.5)
    c = decode_command(long(M.MAV_CMD_NAV_TAKEOFF), HERE, ORIGIN)
    assert c == CoreCommand("takeoff", (None,))          # NaN: MIS_TAKEOFF_ALT
    c = decode_command(cint(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, z=2.0),
                       HERE, ORIGIN)
    assert c.args[0] == pytest.approx(2.0 - 1.5)
    c = decode_command(cint(M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_INT,
                            z=ORIGIN.alt_m + 2.0), HERE, ORIGIN)
    assert c.args[0] == pytest.approx(2.0 - 1.5)


def test_land_on_rover_is_param2_two():
    assert decode_command(long(M.MAV_CMD_NAV_LAND, NAN, 2), HERE, ORIGIN) == \
        CoreCommand("land", (True,))
    assert decode_command(long(M.MAV_CMD_NAV_LAND), HERE, ORIGIN) == CoreCommand("land", (False,))


def test_set_mode_px4_custom_modes_only():
    c = decode_command(long(M.MAV_CMD_DO_SET_MODE, 1, 4, 3), HERE, ORIGIN)
    assert c == CoreCommand("set_mode", (FlightMode.AUTO_LOITER,))
    c = decode_command(long(M.MAV_CMD_DO_SET_MODE, 1, 4, 9), HERE, ORIGIN)
    assert c.args[0] is FlightMode.AUTO_PRECLAND
    r = decode_command(long(M.MAV_CMD_DO_SET_MODE, 0, 4, 3), HERE, ORIGIN)
    assert isinstance(r, Refused) and "custom" in r.text
    r = decode_command(long(M.MAV_CMD_DO_SET_MODE, 1, 9, 9), HERE, ORIGIN)
    assert isinstance(r, Refused) and r.result is MavResult.DENIED and "main=9" in r.text


def test_mode_commands_and_edge_commands():
    assert decode_command(long(M.MAV_CMD_NAV_RETURN_TO_LAUNCH), HERE, ORIGIN).args == \
        (FlightMode.AUTO_RTL,)
    assert decode_command(long(M.MAV_CMD_MISSION_START), HERE, ORIGIN).args == \
        (FlightMode.AUTO_MISSION,)
    assert decode_command(long(M.MAV_CMD_DO_PAUSE_CONTINUE, 0), HERE, ORIGIN).args == \
        (FlightMode.AUTO_LOITER,)
    assert decode_command(long(M.MAV_CMD_DO_FOLLOW, NAN, 2.5), HERE, ORIGIN) == \
        CoreCommand("follow", (2.5,))
    # the server's own, or unknown: not for the flight core
    for cmd in (M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_SET_MESSAGE_INTERVAL, 31999):
        assert decode_command(long(cmd, 1), HERE, ORIGIN) is None


def test_reposition_local_offset_and_global():
    c = decode_command(cint(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_LOCAL_OFFSET_NED,
                            x=10000, y=-20000, z=0.5), HERE, ORIGIN)
    np.testing.assert_allclose(c.args[0], HERE + [1.0, -2.0, 0.5])
    lat, lon, alt = local_to_global(ORIGIN, [3.0, -4.0, -2.0])
    c = decode_command(long(M.MAV_CMD_DO_REPOSITION, NAN, NAN, NAN, NAN, lat, lon, alt),
                       HERE, ORIGIN)
    np.testing.assert_allclose(c.args[0], [3.0, -4.0, -2.0], atol=1e-6)
    r = decode_command(long(M.MAV_CMD_DO_REPOSITION), HERE, ORIGIN)
    assert isinstance(r, Refused)


def item(seq, cmd, frame, x, y, z, p1=0.0, p2=0.0):
    return M.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, NAN,
                                              x, y, z, 0)


def test_mission_items_to_local():
    it = mission_item_to_local(item(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_LOCAL_NED,
                                    15000, -5000, -2.0, p1=1.5), ORIGIN, *FENCE)
    assert it.p_ned == pytest.approx((1.5, -0.5, -2.0)) and it.param1 == 1.5
    lat, lon, alt = local_to_global(ORIGIN, [5.0, 6.0, -3.0])
    it = mission_item_to_local(item(1, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    int(lat * 1e7), int(lon * 1e7), 3.0), ORIGIN, *FENCE)
    assert it.p_ned == pytest.approx((5.0, 6.0, -3.0), abs=0.02)
    it = mission_item_to_local(item(2, M.MAV_CMD_NAV_TAKEOFF, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    0, 0, 1.2), ORIGIN, *FENCE)
    assert it.p_ned == pytest.approx((0.0, 0.0, -1.2))    # no position: here, 1.2 m up
    it = mission_item_to_local(item(3, M.MAV_CMD_NAV_LAND, M.MAV_FRAME_MISSION, 0, 0, 0,
                                    p2=2), ORIGIN, *FENCE)
    assert it.p_ned is None and it.param2 == 2.0


def test_mission_items_refused():
    with pytest.raises(ValueError, match="not supported"):
        mission_item_to_local(item(0, M.MAV_CMD_DO_SET_SERVO, M.MAV_FRAME_LOCAL_NED, 0, 0, 0),
                              ORIGIN, *FENCE)
    with pytest.raises(KeyError):
        mission_item_to_local(item(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_BODY_FRD, 0, 0, 0),
                              ORIGIN, *FENCE)
    with pytest.raises(ValueError, match="geofence"):
        mission_item_to_local(item(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_LOCAL_NED,
                                   900000, 0, -2.0), ORIGIN, *FENCE)
    with pytest.raises(ValueError, match="without a position"):
        mission_item_to_local(item(0, M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_INT, 0, 0,
                                   ORIGIN.alt_m + 2), ORIGIN, *FENCE)


def test_geodesy_round_trip():
    lat, lon, alt = local_to_global(ORIGIN, [12.0, -7.0, -3.0])
    np.testing.assert_allclose(global_to_local(ORIGIN, lat, lon, alt), [12.0, -7.0, -3.0],
                               atol=1e-6)
