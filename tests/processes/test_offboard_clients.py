"""Offboard mode, PX4's takeoff minimum and the reposition refusals on the real
processes (drone, rover, bridge; one stack for the module, lockstep at speed 2), as
the clients send them: pymavlink streaming SET_POSITION_TARGET_LOCAL_NED, MAVProxy's
`takeoff 1.5` (COMMAND_LONG NAV_TAKEOFF param7 = 1.5), and MAVSDK's Offboard plugin
flying a square. The tests run in order on the same flight."""
import math
import time

import pytest
from pymavlink.dialects.v20 import common as MAV

from harness import Gcs, mavsdk_autopilot, running_stack

pytestmark = pytest.mark.processes

SPEED = 2.0
NAN = math.nan
OFFBOARD = 6 << 16
HOLD = 4 << 16 | 3 << 24
VEL_ONLY_Z_POS = 0b0000_1101_1110_0011       # vx, vy and z; the rest ignored
ALT = 2.0                                    # MIS_TAKEOFF_ALT of this module


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    with running_stack(tmp_path_factory.mktemp("offboard"), SPEED) as st:
        yield st


@pytest.fixture(scope="module")
def g(stack):
    link = Gcs(stack)
    yield link
    link.close()


def _texts_since(g, n):
    return g.texts[n:]


def _stream(g, seconds, x=0.0, y=0.0, z=-ALT, vx=0.0, vy=0.0, mask=VEL_ONLY_Z_POS,
            until=None):
    """SET_POSITION_TARGET_LOCAL_NED at 20 Hz (wall; 10 Hz of vehicle time) for
    ``seconds`` of wall time, reading the vehicle meanwhile; stops early when
    ``until(msg)`` holds for a LOCAL_POSITION_NED (returned)."""
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        g.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, mask,
                                                   x, y, z, vx, vy, 0, 0, 0, 0, 0, 0)
        t_next = time.monotonic() + 0.05
        while time.monotonic() < t_next:
            msg = g.pump(max(0.0, t_next - time.monotonic()))
            if until is not None and msg is not None and \
                    msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == 1 \
                    and until(msg):
                return msg
    return None


def test_switch_to_offboard_without_a_stream_is_refused_with_the_reason(g):
    assert g.wait(lambda m: m.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_PREARM_CHECK,
                  30, types=("SYS_STATUS",)) is not None, g.texts
    n = len(g.texts)
    assert g.set_mode(6) == MAV.MAV_RESULT_TEMPORARILY_REJECTED
    assert any(t.startswith("OFFBOARD refused: no setpoint received") for t in g.texts[n:])
    # the SET_MODE message too: answered as DO_SET_MODE
    g.m.mav.set_mode_send(1, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, OFFBOARD)
    ack = g.recv(["COMMAND_ACK"], 5, cond=lambda a: a.command == MAV.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == MAV.MAV_RESULT_TEMPORARILY_REJECTED
    assert g.latest("HEARTBEAT").custom_mode != OFFBOARD


def test_mavproxy_takeoff_1_5_flies_to_mis_takeoff_alt_with_a_warning(g):
    g.m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", ALT, MAV.MAV_PARAM_TYPE_REAL32)
    assert g.recv(["PARAM_VALUE"], 5, cond=lambda m: m.param_id == "MIS_TAKEOFF_ALT" and
                  abs(m.param_value - ALT) < 1e-6) is not None
    assert g.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED, g.texts
    n = len(g.texts)
    # MAVProxy's `takeoff 1.5`: param7 = 1.5, which PX4 reads as AMSL (home is 488 m)
    assert g.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 1.5) == \
        MAV.MAV_RESULT_ACCEPTED, g.texts
    hov = g.wait(lambda m: abs(m.z + ALT) < 0.05 and abs(m.vz) < 0.05, 30 / SPEED)
    assert hov is not None, g.texts
    assert any(t.startswith("takeoff altitude -486.50 m is below the minimum: "
                            f"taking off to MIS_TAKEOFF_ALT {ALT:.2f} m") for t in g.texts[n:]), \
        g.texts[n:]


def test_reposition_below_the_ground_is_refused_with_z_is_down(g):
    n = len(g.texts)
    # `gcs goto 0 0 0.5`, a user thinking z is up
    assert g.command_int(MAV.MAV_CMD_DO_REPOSITION, MAV.MAV_FRAME_LOCAL_NED, 0, 0, 0.5,
                         -1, 0, 0, NAN) == MAV.MAV_RESULT_DENIED
    assert "reposition refused: z is down in NED: 0.50 m is below the ground; did you mean " \
        "-0.50?" in g.texts[n:]
    assert g.command_int(MAV.MAV_CMD_DO_REPOSITION, MAV.MAV_FRAME_LOCAL_NED, 600000, 0, -ALT,
                         -1, 0, 0, NAN) == MAV.MAV_RESULT_DENIED
    assert "reposition refused: target outside the geofence" in g.texts[n:]


def test_pymavlink_velocity_setpoints_fly_and_the_loss_failsafe_holds(g):
    _stream(g, 0.3)                                    # a stream first (as PX4 asks)
    assert g.set_mode(6) == MAV.MAV_RESULT_ACCEPTED, g.texts
    assert g.wait(lambda m: m.custom_mode == OFFBOARD, 3, types=("HEARTBEAT",)) is not None
    x0 = g.local_position().x
    # 0.5 m/s north at the height: after the reference has caught up, the speed holds
    _stream(g, 1.5, vx=0.5)
    fast = _stream(g, 3.0, vx=0.5, until=lambda m: m.x - x0 > 1.5)
    assert fast is not None, g.texts
    assert abs(fast.vx - 0.5) < 0.05 and abs(fast.vy) < 0.05 and abs(fast.z + ALT) < 0.05
    # the stream stops: COM_OF_LOSS_T (1 s) later, the failsafe holds where it is
    n = len(g.texts)
    hb = g.wait(lambda m: m.custom_mode == HOLD, 3.0, types=("HEARTBEAT",))
    assert hb is not None, g.texts[n:]
    assert any(t.startswith("failsafe: offboard setpoints lost") for t in g.texts[n:]), g.texts[n:]
    still = g.wait(lambda m: abs(m.vx) < 0.05, 10 / SPEED)
    assert still is not None


def test_mavsdk_offboard_flies_a_square(stack, g):
    from mavsdk.plugins.offboard import Offboard, PositionGlobalYaw, PositionNedYaw
    from mavsdk.plugins.telemetry import Telemetry
    with mavsdk_autopilot(stack.ports["api"]) as (_m, system):
        off, tel = Offboard(system), Telemetry(system)

        def at(n, e, tol, timeout):
            t_end = time.monotonic() + timeout
            while time.monotonic() < t_end:
                g.pump(0.02)                          # our heartbeat, and the texts
                p = tel.position_velocity_ned().position
                if abs(p.north_m - n) < tol and abs(p.east_m - e) < tol and \
                        abs(p.down_m + ALT) < tol:
                    return p
            raise AssertionError(f"not within {tol} m of ({n}, {e}): {p}; {g.texts[-5:]}")
        t_end = time.monotonic() + 10
        p0 = tel.position_velocity_ned().position
        while not math.isfinite(p0.north_m) and time.monotonic() < t_end:
            time.sleep(0.05)                  # MAVSDK's first LOCAL_POSITION_NED
            p0 = tel.position_velocity_ned().position
        n0, e0 = round(p0.north_m, 1), round(p0.east_m, 1)
        off.set_position_ned(PositionNedYaw(n0, e0, -ALT, 0.0))
        off.start()                         # one setpoint, the switch, then 20 Hz
        t_end = time.monotonic() + 5
        while tel.flight_mode().name != "OFFBOARD" and time.monotonic() < t_end:
            time.sleep(0.05)
        assert tel.flight_mode().name == "OFFBOARD"
        def facing(yaw_deg, timeout):
            t_end = time.monotonic() + timeout
            while time.monotonic() < t_end:
                g.pump(0.02)
                y = tel.attitude_euler().yaw_deg
                if abs(math.remainder(y - yaw_deg, 360.0)) < 2.0:
                    return
            raise AssertionError(f"heading {y:.1f} deg, asked {yaw_deg}")
        # each side flown facing along it (the heading turns at 45 deg/s)
        for dn, de, yaw in ((1.0, 0.0, 0.0), (1.0, 1.0, 90.0), (0.0, 1.0, 180.0),
                            (0.0, 0.0, -90.0)):
            off.set_position_ned(PositionNedYaw(n0 + dn, e0 + de, -ALT, yaw))
            at(n0 + dn, e0 + de, 0.03, 30 / SPEED)
            facing(yaw, 30 / SPEED)
            at(n0 + dn, e0 + de, 0.03, 5)           # still there, facing the next side
            assert tel.flight_mode().name == "OFFBOARD"
        # MAVSDK's set_position_global (SET_POSITION_TARGET_GLOBAL_INT, above home)
        from sitl_vehicle.config import load_drone_sitl
        from sitl_vehicle.mavlink.geodesy import local_to_global
        from conftest import ROOT
        origin = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml").origin
        lat, lon, _ = local_to_global(origin, (n0 + 0.5, e0 + 0.5, -ALT))
        off.set_position_global(PositionGlobalYaw(lat, lon, ALT, 0.0,
                                                  PositionGlobalYaw.AltitudeType.REL_HOME))
        at(n0 + 0.5, e0 + 0.5, 0.03, 30 / SPEED)
        facing(0.0, 30 / SPEED)
        off.stop()                          # back to HOLD
        t_end = time.monotonic() + 5
        while tel.flight_mode().name != "HOLD" and time.monotonic() < t_end:
            time.sleep(0.05)
        assert tel.flight_mode().name == "HOLD"
        at(n0 + 0.5, e0 + 0.5, 0.05, 5)
