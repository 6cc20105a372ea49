"""Offboard mode as pure logic (sitl_vehicle/core/offboard.py, its decoding in
mavlink/decode.py and its modes in core/commander.py), and flown by the flight core
in the lockstep runner's world: no sockets, no processes."""
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as MAV

from sitl_vehicle.config import load_scenario
from sitl_vehicle.core.guidance import offset_filter_step
from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult, Motors
from sitl_vehicle.core.offboard import (YAW_RATE_MAX, OffboardState, Setpoint,
                                        offboard_reference, yaw_reference_step,
                                        tracking_filter_step)
from sitl_vehicle.lockstep.sim import Lockstep
from sitl_vehicle.mavlink.decode import Refused, decode_setpoint
from sitl_vehicle.params import ParamError, ParamStore

from conftest import ROOT
from test_commander import ACC, CFG, TEMP, Sim, airborne

M = FlightMode
NAN = math.nan
# type masks: position only (MAVSDK's set_position_ned, yaw used), velocity only
POS_ONLY = 0b0000_1001_1111_1000          # ignore v, a, yaw rate
VEL_ONLY = 0b0000_1101_1100_0111          # ignore p, a, yaw, yaw rate


def msg(mask, frame=MAV.MAV_FRAME_LOCAL_NED, p=(0, 0, 0), v=(0, 0, 0), a=(0, 0, 0), yaw=0.0,
        yaw_rate=0.0):
    return MAV.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *p, *v, *a,
                                                              yaw, yaw_rate)


def same(a, b):
    return all((math.isnan(x) and math.isnan(y)) or x == pytest.approx(y) for x, y in zip(a, b))


# ====================================================================== decoding
def test_decode_position_only_is_mavsdks_set_position_ned():
    sp = decode_setpoint(msg(POS_ONLY, p=(1.0, -2.0, -1.5)), np.zeros(3), 0.0)
    assert sp.p == (1.0, -2.0, -1.5) and same(sp.v, (NAN,) * 3) and same(sp.a, (NAN,) * 3)
    assert sp.yaw == 0.0 and math.isnan(sp.yaw_rate)


def test_decode_per_axis_velocity_xy_with_a_height():
    mask = 0b0000_1101_1110_0011          # x, y ignored; vz, a, yaw, yaw rate ignored
    sp = decode_setpoint(msg(mask, p=(9, 9, -2.0), v=(0.5, -0.25, 9)), np.zeros(3), 0.0)
    assert same(sp.p, (NAN, NAN, -2.0)) and same(sp.v, (0.5, -0.25, NAN))


def test_decode_offset_and_body_frames_are_relative_to_the_drone():
    here = np.array([1.0, 2.0, -1.0])
    sp = decode_setpoint(msg(POS_ONLY, MAV.MAV_FRAME_LOCAL_OFFSET_NED, p=(1, 0, -0.5)), here, 0.0)
    assert same(sp.p, (2.0, 2.0, -1.5))
    # body: turned by the yaw (90 deg: body x is east)
    sp = decode_setpoint(msg(0b0000_1001_1100_0000, MAV.MAV_FRAME_BODY_NED, p=(1, 0, 0),
                             v=(0.5, 0, 0)), here, math.pi / 2)
    assert same(sp.p, (1.0, 3.0, -1.0)) and same(sp.v, (0.0, 0.5, 0.0))


def test_decode_global_int_setpoint_is_mavsdks_set_position_global():
    from sitl_vehicle.config import load_drone_sitl
    from sitl_vehicle.mavlink.decode import decode_setpoint_global
    from sitl_vehicle.mavlink.geodesy import global_to_local
    o = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml").origin
    lat, lon = int(o.lat_deg * 1e7) + 90, int(o.lon_deg * 1e7) - 130
    want = global_to_local(o, lat / 1e7, lon / 1e7, o.alt_m + 2.0)
    for frame, alt in ((MAV.MAV_FRAME_GLOBAL_INT, o.alt_m + 2.0),
                       (MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 2.0)):
        m = MAV.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, POS_ONLY, lat, lon,
                                                               alt, 0, 0, 0, 0, 0, 0, 0, 0)
        sp = decode_setpoint_global(m, o)
        assert same(sp.p, want) and sp.p[2] == pytest.approx(-2.0) and 0.5 < sp.p[0] < 1.5
    m = MAV.MAVLink_set_position_target_global_int_message(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED,
                                                           POS_ONLY, lat, lon, 2, 0, 0, 0, 0, 0,
                                                           0, 0, 0)
    assert "frame 1 not supported" in decode_setpoint_global(m, o).text


@pytest.mark.parametrize("m,text", [
    (msg(POS_ONLY, frame=MAV.MAV_FRAME_GLOBAL_INT), "frame 5 not supported"),
    (msg(POS_ONLY | 512), "force setpoints"),
    (msg(0b0000_1101_1111_1111), "ignores every position"),
    (msg(POS_ONLY, p=(math.inf, 0, 0)), "infinite value")])
def test_decode_refusals_say_why(m, text):
    r = decode_setpoint(m, np.zeros(3), 0.0)
    assert isinstance(r, Refused) and text in r.text


# ====================================================================== the stream
def test_stream_check_before_the_switch():
    ob = OffboardState()
    assert "no setpoint received" in ob.stream_problem(0.0)
    ob.receive(Setpoint(p=(0, 0, -1)), 1.0)
    assert ob.stream_problem(1.0) is None          # MAVSDK: one setpoint, then the switch
    assert ob.stream_problem(1.5) is None
    assert "no setpoint for 0.60 s" in ob.stream_problem(1.6)
    for t in (2.0, 2.4, 3.1):                      # a 0.7 s gap inside the last second
        ob.receive(Setpoint(p=(0, 0, -1)), t)
    assert "0.70 s apart" in ob.stream_problem(3.2)
    for t in (3.5, 3.9, 4.3):
        ob.receive(Setpoint(p=(0, 0, -1)), t)
    assert ob.stream_problem(4.4) is None          # the gap left the window
    assert not ob.lost(5.3, 1.0) and ob.lost(5.31, 1.0)


def test_yaw_reference_turns_the_short_way_within_the_rate_then_settles():
    st = np.array([math.radians(170.0), 0.0])
    rates = []
    for _ in range(600):                               # 6 s at 100 Hz
        yaw_reference_step(st, math.radians(-170.0), NAN, 0.01)
        rates.append(st[1])
    assert max(rates) <= YAW_RATE_MAX + 1e-12          # +20 deg across +-180, not -340
    assert min(rates) > -1e-3
    assert abs(math.remainder(st[0] - math.radians(-170.0), 2 * math.pi)) < 1e-3
    st = np.array([0.0, 0.0])
    for _ in range(300):
        yaw_reference_step(st, NAN, math.radians(90.0), 0.01)   # a rate: capped
    assert st[1] == pytest.approx(YAW_RATE_MAX, abs=1e-3)
    for _ in range(300):
        yaw_reference_step(st, NAN, NAN, 0.01)        # neither: the heading is held
    assert abs(st[1]) < 1e-3


# ====================================================================== the reference
VMAX = np.array([2.5, 2.5, 1.0])
BOX = ((-50, -50, -30), (50, 50, 1))


def test_reference_position_with_feedforward_and_velocity_integrated():
    ob = OffboardState()
    ob.receive(Setpoint(p=(1, 2, -3), v=(0.1, NAN, NAN), a=(NAN, NAN, 0.2)), 0.0)
    tgt, v, a, held = offboard_reference(ob, np.zeros(3), np.zeros(3), 0.0, VMAX, *BOX)
    assert tgt.tolist() == [1, 2, -3] and v.tolist() == [0.1, 0, 0] and a.tolist() == [0, 0, 0.2]
    assert not held
    ob.receive(Setpoint(v=(0.5, 0, NAN)), 0.0)          # velocity xy, nothing on z: hold z
    p_now = np.array([0.3, 0.0, -1.0])
    for k in range(101):
        tgt, v, a, _ = offboard_reference(ob, p_now, np.zeros(3), k * 0.01, VMAX, *BOX)
    assert tgt == pytest.approx([0.8, 0.0, -1.0]) and v.tolist() == [0.5, 0, 0]


def test_reference_acceleration_only_integrates_a_bounded_velocity():
    ob = OffboardState()
    ob.receive(Setpoint(a=(1.0, NAN, NAN)), 0.0)
    for k in range(501):
        tgt, v, a, _ = offboard_reference(ob, np.zeros(3), np.zeros(3), k * 0.01, VMAX, *BOX)
    assert v[0] == pytest.approx(2.5) and a[0] == 1.0 and tgt[0] > 5.0


def test_reference_is_held_at_the_fence():
    ob = OffboardState()
    ob.receive(Setpoint(p=(70, 0, -1), v=(1, 0, 0)), 0.0)
    tgt, v, _, held = offboard_reference(ob, np.zeros(3), np.zeros(3), 0.0, VMAX, *BOX)
    assert held and tgt.tolist() == [50, 0, -1] and v[0] == 0.0


def test_tracking_filter_is_the_offset_filter_without_feedforward_and_follows_a_ramp():
    a, b = np.zeros(12), np.zeros(12)
    tgt = np.array([1.0, -2.0, -1.5])
    for _ in range(300):
        offset_filter_step(a, tgt, VMAX, 2.0, 2.0, 0.01)
        tracking_filter_step(b, tgt, np.zeros(3), np.zeros(3), VMAX, 2.0, 2.0, 0.01)
    assert np.array_equal(a, b)
    # a target moving at 0.5 m/s, fed forward: no lag once caught up
    s = np.zeros(12)
    for k in range(2000):
        tracking_filter_step(s, np.array([0.5 * k * 0.01, 0, 0]), np.array([0.5, 0, 0]),
                             np.zeros(3), VMAX, 2.0, 2.0, 0.01)
    assert s[0] == pytest.approx(0.5 * 2000 * 0.01, abs=0.005) and s[3] == pytest.approx(0.5)


# ====================================================================== the commander
def stream(s: Sim, sp: Setpoint, seconds: float, hz: float = 10.0):
    every = round(1 / (hz * 0.01))
    for i in range(round(seconds * 100)):
        if i % every == 0:
            s.c.offboard.receive(sp, s.t)
        s.tick()


def test_offboard_switch_refused_without_a_stream_accepted_with_one():
    s = airborne(Sim())
    res, text = s.set_mode(M.OFFBOARD)
    assert res is TEMP and text.startswith("OFFBOARD refused: no setpoint received")
    assert s.c.mode is M.AUTO_LOITER
    stream(s, Setpoint(p=(1.0, 0.0, -2.0)), 1.0)
    assert s.set_mode(M.OFFBOARD) == (ACC, "mode OFFBOARD")
    stream(s, Setpoint(p=(1.0, 0.0, -2.0)), 0.5)
    assert s.g.motors is Motors.FLY and s.g.target.tolist() == [1.0, 0.0, -2.0]
    assert s.g.v_ff is not None


@pytest.mark.parametrize("code,mode", [(0, M.AUTO_LOITER), (4, M.AUTO_LAND), (3, M.AUTO_RTL),
                                       (5, M.AUTO_LOITER)])
def test_setpoints_lost_for_com_of_loss_t_runs_com_obl_rc_act(code, mode):
    s = airborne(Sim(COM_OF_LOSS_T=0.5, COM_OBL_RC_ACT=code))
    stream(s, Setpoint(p=(0.0, 0.0, -1.5)), 1.0)
    assert s.set_mode(M.OFFBOARD)[0] is ACC
    s.events()
    s.tick(38)                      # the last setpoint was 0.1 s before the switch
    assert s.c.mode is M.OFFBOARD
    s.until(lambda: s.c.mode is not M.OFFBOARD, 0.03)
    assert s.c.mode is mode
    ev = s.events()
    assert any(e.startswith("failsafe: offboard setpoints lost for 0.5") for e in ev), ev


@pytest.mark.parametrize("code", [1, 2, 6, 7])
def test_com_obl_rc_act_unsupported_values_are_refused(code):
    ps = ParamStore(CFG.gains, CFG.guidance, CFG.settings)
    with pytest.raises(ParamError, match="not supported here"):
        ps.set("COM_OBL_RC_ACT", code)


def test_armed_in_offboard_on_the_ground_idles_then_takes_off_to_the_setpoint():
    s = Sim()
    stream(s, Setpoint(p=(0.0, 0.0, 0.0)), 1.0)
    assert s.set_mode(M.OFFBOARD)[0] is ACC          # disarmed: the mode is set
    assert s.arm()[0] is ACC
    stream(s, Setpoint(p=(0.0, 0.0, 0.0)), 0.5)
    assert s.g.motors is Motors.IDLE and s.c.landed is LandedState.ON_GROUND
    stream(s, Setpoint(p=(0.0, 0.0, -1.0)), 0.1)
    assert s.g.motors is Motors.FLY and s.c.landed is LandedState.TAKEOFF
    s.p[2] = -0.5
    stream(s, Setpoint(p=(0.0, 0.0, -1.0)), 0.1)
    assert s.c.landed is LandedState.IN_AIR


def test_arming_in_offboard_without_setpoints_is_refused():
    s = Sim()
    stream(s, Setpoint(p=(0.0, 0.0, 0.0)), 0.5)
    assert s.set_mode(M.OFFBOARD)[0] is ACC
    s.tick(150)
    assert s.arm() == (MavResult.DENIED, "arming refused: no offboard setpoints (COM_OF_LOSS_T)")


def test_offboard_setpoint_outside_the_fence_held_with_a_warning_once():
    s = airborne(Sim())
    stream(s, Setpoint(p=(0.0, 0.0, -1.5)), 1.0)
    s.set_mode(M.OFFBOARD)
    s.events()
    stream(s, Setpoint(p=(80.0, 0.0, -1.5)), 2.0)
    assert s.g.target.tolist() == [50.0, 0.0, -1.5]
    assert s.events() == ["warning: offboard setpoint outside the geofence: held at the fence"]


# ====================================================================== flown (lockstep)
def test_flight_core_flies_offboard_velocity_and_position_setpoints():
    """The flight core in the lockstep runner's world (hover.toml, airborne at 1.5 m):
    a velocity setpoint of 0.5 m/s north for 4 s, then a position; truth from the plant."""
    sc = load_scenario(ROOT / "configs" / "scenarios" / "hover.toml",
                       ["sim.duration_s=40.0"])
    ls = Lockstep(sc, 1)
    core, k = ls.core, 0

    def run(seconds, sp=None):
        nonlocal k
        for _ in range(round(seconds * 100)):
            if sp is not None and k % 5 == 0:           # 20 Hz, as MAVSDK streams
                core.offboard_setpoint(sp)
            ls.world.advance(ls.step(k, k * ls.dt), k * ls.dt)
            k += 1
    run(2.0)
    assert core.command("set_mode", M.OFFBOARD)[0] is MavResult.TEMPORARILY_REJECTED
    vel = Setpoint(v=(0.5, 0.0, 0.0), p=(NAN, NAN, -1.5))
    run(0.1, vel)
    assert core.command("set_mode", M.OFFBOARD) == (MavResult.ACCEPTED, "mode OFFBOARD")
    x0 = ls.world.x[0]
    run(4.0, vel)
    x = ls.world.x
    assert x[3] == pytest.approx(0.5, abs=0.03) and abs(x[2] + 1.5) < 0.03
    assert x[0] - x0 == pytest.approx(0.5 * 4.0, abs=0.4)
    run(10.0, Setpoint(p=(1.0, 1.0, -2.0)))
    assert np.abs(ls.world.x[0:3] - [1.0, 1.0, -2.0]).max() < 0.03
    run(1.5)                                            # the stream stops: hold
    assert core.commander.mode is M.AUTO_LOITER
    assert any("offboard setpoints lost" in t for _, t in core.take_events())


def test_flight_core_flies_an_offboard_heading_and_holds_its_position():
    """A yaw setpoint of 90 deg (MAVSDK's PositionNedYaw), then -135 deg across +-180:
    the drone turns at MPC_YAWRAUTO_MAX and holds its position meanwhile; out of
    OFFBOARD it turns back to the paper's psi_r = 0."""
    sc = load_scenario(ROOT / "configs" / "scenarios" / "hover.toml",
                       ["sim.duration_s=60.0"])
    ls = Lockstep(sc, 1)
    core, k, worst = ls.core, 0, 0.0

    def run(seconds, sp=None):
        nonlocal k, worst
        for _ in range(round(seconds * 100)):
            if sp is not None and k % 5 == 0:
                core.offboard_setpoint(sp)
            ls.world.advance(ls.step(k, k * ls.dt), k * ls.dt)
            worst = max(worst, float(np.abs(ls.world.x[0:3] - [0.0, 0.0, -1.5]).max()))
            k += 1
    run(2.0)
    run(0.1, Setpoint(p=(0.0, 0.0, -1.5), yaw=math.radians(90.0)))
    assert core.command("set_mode", M.OFFBOARD) == (MavResult.ACCEPTED, "mode OFFBOARD")
    run(5.0, Setpoint(p=(0.0, 0.0, -1.5), yaw=math.radians(90.0)))
    yaw = ls.world.x[8]
    assert yaw == pytest.approx(math.radians(90.0), abs=math.radians(1.0))
    run(6.0, Setpoint(p=(0.0, 0.0, -1.5), yaw=math.radians(-135.0)))
    assert abs(math.remainder(ls.world.x[8] - math.radians(-135.0), 2 * math.pi)) < \
        math.radians(1.0)
    assert worst < 0.03, worst                          # the position held through the turns
    assert not any("not flown" in t for _, t in core.take_events())
    assert core.command("set_mode", M.AUTO_LOITER)[0] is MavResult.ACCEPTED
    run(6.0)
    assert abs(ls.world.x[8]) < math.radians(1.0) and worst < 0.03


# ====================================================================== reposition, global
def test_reposition_to_a_global_altitude_below_home_is_refused_with_the_amsl_reason():
    from sitl_vehicle.config import load_drone_sitl
    from sitl_vehicle.mavlink.decode import decode_command
    origin = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml").origin
    m = MAV.MAVLink_command_int_message(1, 1, MAV.MAV_FRAME_GLOBAL_INT, MAV.MAV_CMD_DO_REPOSITION,
                                        0, 0, -1, 0, 0, NAN, int(origin.lat_deg * 1e7),
                                        int(origin.lon_deg * 1e7), origin.alt_m - 1.0)
    r = decode_command(m, np.array([0.0, 0.0, -1.5]), origin)
    assert isinstance(r, Refused) and r.result is MavResult.DENIED
    assert r.text == (f"reposition refused: altitude {origin.alt_m - 1.0:.2f} m AMSL is at or "
                      f"below the ground (home {origin.alt_m:.2f} m AMSL)")


def test_a_drone_that_stands_at_a_heading_holds_it_without_a_kick():
    """Started at 60 deg (as after landing from an OFFBOARD heading): the heading
    reference starts there, not at 0, and the rotational block's error with it; then
    it turns back to the paper's psi_r = 0 at 45 deg/s, holding its position."""
    sc = load_scenario(ROOT / "configs" / "scenarios" / "hover.toml",
                       ["sim.duration_s=10.0", "initial.euler_deg=[0.0, 0.0, 60.0]"])
    ls = Lockstep(sc, 1)
    worst, rate = 0.0, 0.0
    for k in range(800):
        ls.world.advance(ls.step(k, k * ls.dt), k * ls.dt)
        worst = max(worst, float(np.abs(ls.world.x[0:3] - [0.0, 0.0, -1.5]).max()))
        rate = max(rate, abs(float(ls.world.x[11])))          # the body yaw rate r
    assert abs(ls.world.x[8]) < math.radians(1.0)
    assert worst < 0.03 and rate < math.radians(60.0), (worst, math.degrees(rate))
