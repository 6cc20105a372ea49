"""The commander (sitl_vehicle/core/commander.py) as pure logic: arming, takeoff, mode
changes, the land detector, failsafes, missions and its events. Built from the real
defaults as sitl_vehicle/processes/drone.py builds it (ParamStore of
configs/sitl/drone.toml, then .settings() and .guidance()) and driven tick by tick at
100 Hz with hand-built Inputs: no sockets, no processes, no clocks."""
import math

import numpy as np
import pytest

from sitl_vehicle.config import load_drone_sitl
from sitl_vehicle.core.commander import (MAV_CMD_NAV_LAND, MAV_CMD_NAV_LOITER_TIME,
                                         MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, Commander,
                                         Inputs, MissionItem)
from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult, Motors, RefSource
from sitl_vehicle.params import ParamStore

from conftest import ROOT

CFG = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")
DT = 0.01

ACC, TEMP, DENIED, UNSUP = (MavResult.ACCEPTED, MavResult.TEMPORARILY_REJECTED,
                            MavResult.DENIED, MavResult.UNSUPPORTED)
M = FlightMode


class Sim:
    """The commander and a hand-driven world: the drone's estimate, the motion
    capture, rover and ground-station streams (each on or off; an age grows from the
    last tick it was on), ticked at 100 Hz. ``params`` are set on the ParamStore first."""

    def __init__(self, **params):
        ps = ParamStore(CFG.gains, CFG.guidance, CFG.settings)
        for name, value in params.items():
            ps.set(name, value)
        self.c = Commander(ps.settings(), ps.guidance())
        self.k = 0
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.observer_ok = True
        self.mocap, self.mocap_last = True, 0.0
        self.rover = None                      # rover estimate (NED) or None: no rover
        self.rover_v = np.zeros(3)
        self.rover_on, self.rover_last = True, None
        self.gcs, self.gcs_last = True, 0.0
        self.offset_z = 0.0
        self.source = RefSource.ANCHOR
        self.g = None

    @property
    def t(self) -> float:
        return round(self.k * DT, 9)

    def now(self) -> Inputs:
        t = self.t
        if self.mocap:
            self.mocap_last = t
        if self.rover is not None and self.rover_on:
            self.rover_last = t
        if self.gcs:
            self.gcs_last = t
        age = lambda last: math.inf if last is None else round(t - last, 9)   # noqa: E731
        rover = None if self.rover is None else np.array(self.rover, float)
        ref_z = rover[2] if self.source is RefSource.ROVER and rover is not None else 0.0
        return Inputs(t_s=t, p_ned=self.p.copy(), v_ned=self.v.copy(),
                      mocap_age_s=age(self.mocap_last), rover_p_ned=rover,
                      rover_v_ned=None if rover is None else self.rover_v.copy(),
                      rover_age_s=age(self.rover_last), observer_ok=self.observer_ok,
                      gcs_age_s=None if self.gcs_last is None else age(self.gcs_last),
                      rel_z_m=float(self.p[2] - ref_z), rel_vz_mps=float(self.v[2]),
                      offset_z_m=self.offset_z)

    def tick(self, n: int = 1):
        for _ in range(n):
            self.k += 1
            self.g = self.c.tick(self.now())
            self.source = self.g.source
        return self.g

    def until(self, pred, max_s: float) -> float:
        """Tick until pred() holds; the time it took (fails past max_s)."""
        t0 = self.t
        while not pred():
            assert self.t - t0 <= max_s + 1e-9, f"not within {max_s} s"
            self.tick()
        return round(self.t - t0, 9)

    def events(self) -> list[str]:
        return self.c.take_events()

    # the commands, at the current time
    def arm(self, arm=True, force=False):
        return self.c.cmd_arm(self.now(), arm, force)

    def takeoff(self, h=None):
        return self.c.cmd_takeoff(self.now(), h)

    def set_mode(self, mode):
        return self.c.cmd_set_mode(self.now(), mode)


def airborne(s: Sim, h: float = 1.5) -> Sim:
    """Arm, take off and be at height (the estimate put there): AUTO.LOITER, in air."""
    assert s.arm() == (ACC, "armed")
    assert s.takeoff(h) == (ACC, "taking off")
    s.p[2] -= h
    s.tick()
    assert s.c.mode is M.AUTO_LOITER and s.c.landed is LandedState.IN_AIR
    s.events()
    return s


def following(s: Sim, rover=(3.0, 0.0, -0.3)) -> Sim:
    s.rover = np.array(rover, float)
    airborne(s)
    s.tick()
    assert s.c.cmd_follow(s.now(), None) == (ACC, "mode AUTO.FOLLOW_TARGET")
    s.tick()
    s.events()
    return s


# ====================================================================== arming
def test_arming_refused_without_motion_capture():
    s = Sim()
    s.mocap, s.mocap_last = False, None
    assert s.arm() == (DENIED, "arming refused: no motion capture received")
    s.mocap_last = s.t - 0.5                      # received once, half a second ago
    assert s.arm() == (DENIED, "arming refused: motion capture is stale")
    assert s.c.armed is False
    assert s.tick().motors is Motors.OFF


def test_arming_refused_while_the_observer_has_not_converged():
    s = Sim()
    s.observer_ok = False
    assert s.arm() == (DENIED, "arming refused: observer not converged")
    assert s.c.armed is False


@pytest.mark.parametrize("p", [(50.5, 0.0, 0.0), (0.0, -50.5, 0.0), (0.0, 0.0, 1.2),
                               (0.0, 0.0, -30.5)])
def test_arming_refused_outside_the_geofence(p):
    s = Sim()
    s.p[:] = p
    assert s.arm() == (DENIED, "arming refused: outside the geofence")
    s.mocap, s.mocap_last = False, None             # every failure is listed
    assert s.arm() == (DENIED, "arming refused: no motion capture received, "
                               "outside the geofence")
    assert s.c.armed is False


def test_arming_accepted_holds_where_it_is_and_idles():
    s = Sim()
    s.p[:] = (1.0, 2.0, -0.3)
    s.tick(5)
    assert s.arm() == (ACC, "armed")
    assert s.c.armed and s.c.t_armed == pytest.approx(0.05)
    assert s.c.hold_ned.tolist() == [1.0, 2.0, -0.3]
    assert s.events() == ["armed"]
    g = s.tick()
    assert g.motors is Motors.IDLE and g.source is RefSource.ANCHOR
    assert s.c.landed is LandedState.ON_GROUND and s.c.mode is M.AUTO_LOITER
    assert s.arm() == (ACC, "already armed")
    assert s.events() == []


def test_force_arming_skips_the_prearm_checks():
    s = Sim()
    s.mocap, s.mocap_last = False, None
    s.p[:] = (60.0, 0.0, 0.0)
    assert s.arm(force=True) == (ACC, "armed")
    assert s.c.armed


def test_disarm_on_the_ground_refused_in_air_unless_forced():
    s = Sim()
    assert s.arm(False) == (ACC, "already disarmed")
    s.arm()
    s.events()
    assert s.arm(False) == (ACC, "disarmed")
    assert s.c.armed is False and s.events() == ["disarmed by command"]
    airborne(s)
    assert s.arm(False) == (DENIED, "disarm refused: in air (land first, or force)")
    assert s.c.armed
    assert s.arm(False, force=True) == (ACC, "disarmed")
    assert s.c.armed is False and s.c.landed is LandedState.ON_GROUND
    assert s.tick().motors is Motors.OFF


def test_armed_on_the_ground_disarms_after_com_disarm_prflt():
    s = Sim()
    s.arm()
    s.events()
    waited = s.until(lambda: not s.c.armed, 11.0)
    assert 10.0 <= waited <= 10.01 + 1e-9               # COM_DISARM_PRFLT = 10 s
    assert s.events() == ["auto-disarmed: no takeoff within 10 s"]


# ====================================================================== takeoff
def test_takeoff_refused_when_not_armed():
    s = Sim()
    assert s.takeoff(1.5) == (DENIED, "takeoff refused: not armed")
    assert s.c.mode is M.AUTO_LOITER and s.c.landed is LandedState.ON_GROUND


@pytest.mark.parametrize("h,flies_to,warned", [
    (0.19, 1.5, True), (-486.5, 1.5, True), (math.nan, 1.5, False), (1.46, 1.46, False),
    (2.0, 2.0, False), (30.0, 30.0, False), (30.01, None, False), (100.01, None, False)])
def test_takeoff_below_the_minimum_flies_to_mis_takeoff_alt(h, flies_to, warned):
    """PX4: below MIS_TAKEOFF_ALT (MAVProxy's `takeoff 1.5` is 486.5 m below home AMSL)
    takes off to MIS_TAKEOFF_ALT with a warning; above the fence's top it is refused."""
    s = Sim()
    s.arm()
    s.events()
    res, text = s.takeoff(h)
    if flies_to is None:
        assert res is DENIED and text == (f"takeoff refused: {h:.2f} m up is above the limit "
                                          "(100 m, geofence 30 m up)")
        assert s.c.mode is M.AUTO_LOITER and s.c.landed is LandedState.ON_GROUND
        return
    assert (res, text) == (ACC, "taking off")
    assert s.c.mode is M.AUTO_TAKEOFF and s.c.takeoff_z == pytest.approx(-flies_to)
    ev = s.events()
    assert (ev[0] == f"warning: takeoff altitude {h:.2f} m is below the minimum: taking off "
            "to MIS_TAKEOFF_ALT 1.50 m") is warned
    assert ev[-1] == f"mode AUTO.TAKEOFF: to {flies_to:.2f} m"


def test_takeoff_default_height_is_mis_takeoff_alt():
    s = Sim(MIS_TAKEOFF_ALT=2.5)
    s.arm()
    s.events()
    assert s.takeoff(None) == (ACC, "taking off")
    assert s.c.takeoff_z == -2.5
    assert s.events() == ["mode AUTO.TAKEOFF: to 2.50 m"]


def test_takeoff_is_relative_to_where_it_is():
    s = Sim()
    s.p[:] = (1.0, -2.0, -0.4)                      # on a platform 0.4 m up
    s.arm()
    assert s.takeoff(2.0) == (ACC, "taking off")
    assert s.c.hold_ned == pytest.approx([1.0, -2.0, -2.4])
    assert s.c.landed is LandedState.TAKEOFF
    g = s.tick()
    assert g.source is RefSource.ANCHOR and g.motors is Motors.FLY
    assert g.target == pytest.approx([1.0, -2.0, -2.4])
    assert g.vmax.tolist() == [2.5, 2.5, 1.0]        # REF_VXY_MAX, REF_VZ_MAX


def test_takeoff_becomes_loiter_on_reaching_the_height():
    s = Sim()
    s.arm()
    s.takeoff(1.5)
    s.events()
    s.tick(10)
    assert s.c.mode is M.AUTO_TAKEOFF and s.c.landed is LandedState.TAKEOFF
    s.p[2] = -0.35                                  # off the ground: in air
    s.tick()
    assert s.c.mode is M.AUTO_TAKEOFF and s.c.landed is LandedState.IN_AIR
    s.p[2] = -1.35                                  # 15 cm short
    s.tick(20)
    assert s.c.mode is M.AUTO_TAKEOFF
    s.p[2] = -1.42                                  # within 10 cm
    s.tick()
    assert s.c.mode is M.AUTO_LOITER and s.c.landed is LandedState.IN_AIR
    assert s.events() == ["mode AUTO.LOITER: takeoff complete"]
    assert s.c.hold_ned.tolist() == [0.0, 0.0, -1.5]   # it holds the takeoff height
    assert s.tick().target.tolist() == [0.0, 0.0, -1.5]
    assert s.takeoff(1.0) == (TEMP, "takeoff refused: already flying")


def test_set_mode_takeoff_takes_off_to_the_default_height():
    s = Sim()
    s.arm()
    assert s.set_mode(M.AUTO_TAKEOFF) == (ACC, "taking off")
    assert s.c.mode is M.AUTO_TAKEOFF and s.c.takeoff_z == -1.5


# ====================================================================== modes
@pytest.mark.parametrize("mode", [M.MANUAL, M.ALTCTL, M.AUTO_READY])
def test_unsupported_modes(mode):
    s = airborne(Sim())
    assert s.set_mode(mode) == (UNSUP, f"mode {mode.px4_name} is not supported here")
    assert s.c.mode is M.AUTO_LOITER and s.events() == []


@pytest.mark.parametrize("mode", [M.AUTO_FOLLOW_TARGET, M.AUTO_PRECLAND])
def test_follow_and_precland_refused_without_a_rover(mode):
    s = airborne(Sim())
    assert s.set_mode(mode) == (TEMP, f"{mode.px4_name} refused: no rover position "
                                      "(LANDING_TARGET)")
    s.rover = np.array([1.0, 0.0, -0.3])
    s.rover_on = False
    s.rover_last = s.t - 0.51                       # past FS_ROVER_TO = 0.5 s
    assert s.set_mode(mode)[0] is TEMP
    assert s.c.mode is M.AUTO_LOITER


@pytest.mark.parametrize("mode", [M.AUTO_FOLLOW_TARGET, M.AUTO_PRECLAND])
def test_follow_and_precland_refused_when_not_flying(mode):
    s = Sim()
    s.rover = np.array([1.0, 0.0, -0.3])
    s.tick()
    assert s.set_mode(mode) == (TEMP, f"{mode.px4_name} refused: not flying")
    s.arm()
    assert s.set_mode(mode) == (TEMP, f"{mode.px4_name} refused: not flying")
    assert s.c.mode is M.AUTO_LOITER


def test_follow_refused_while_the_rover_estimate_is_not_settled():
    s = airborne(Sim())
    s.rover = np.array([1.0, 0.0, -0.3])
    s.rover_v = np.array([4.0, 3.5, 0.0])            # 5.3 m/s
    s.tick()
    assert s.set_mode(M.AUTO_FOLLOW_TARGET) == \
        (TEMP, "AUTO.FOLLOW_TARGET refused: the rover estimate is not settled")


def test_follow_tracks_the_rover_at_the_asked_height():
    s = following(Sim())
    g = s.tick()
    assert s.c.mode is M.AUTO_FOLLOW_TARGET
    assert g.source is RefSource.ROVER and g.motors is Motors.FLY
    assert g.target.tolist() == [0.0, 0.0, -1.0]     # FLW_TGT_HT = 1 m above the rover
    assert s.c.cmd_follow(s.now(), 2.0)[0] is ACC
    assert s.tick().target.tolist() == [0.0, 0.0, -2.0]
    assert s.c.cmd_follow(s.now(), 21.0) == (DENIED, "follow refused: height 21.0 out of "
                                                     "[0, 20] m")
    assert s.tick().target.tolist() == [0.0, 0.0, -2.0]


def test_follow_holds_when_the_rover_is_lost():
    s = following(Sim(), rover=(3.0, 0.0, -0.3))
    s.p[:] = (3.0, 0.0, -1.0)
    s.rover_on = False
    waited = s.until(lambda: s.c.mode is M.AUTO_LOITER, 1.0)
    assert 0.5 < waited <= 0.52                                   # FS_ROVER_TO = 0.5 s
    assert s.events() == ["mode AUTO.LOITER: landing aborted: rover lost"]
    # it holds where it is, at least the approach height (LND_Z_OFF) over the rover
    assert s.c.hold_ned == pytest.approx([3.0, 0.0, -1.3])
    g = s.tick()
    assert g.source is RefSource.ANCHOR and g.target == pytest.approx([3.0, 0.0, -1.3])



def test_the_rover_lost_hold_is_where_the_drone_can_stop_not_where_it_was():
    """Moving at the rover's speed, a hold where the failsafe fired is overshot by the
    braking and flown back to: it holds at p + v |v| / (2 REF_ACC_MAX) per axis, the
    speed bounded by REF_VXY_MAX / REF_VZ_MAX, not past the geofence box."""
    s = following(Sim(), rover=(3.0, 0.0, -0.3))
    s.p[:] = (3.0, 0.0, -1.3)
    s.v[:] = (1.2, -0.8, 0.0)
    s.rover_on = False
    s.until(lambda: s.c.mode is M.AUTO_LOITER, 1.0)
    a = s.c.guidance.max_accel_mps2                                # 2 m/s^2
    assert s.c.hold_ned == pytest.approx([3.0 + 1.44 / (2 * a), -0.64 / (2 * a), -1.3])
    assert s.tick().target == pytest.approx(s.c.hold_ned)
    fast = following(Sim(REF_VXY_MAX=1.0, GF_Y_MAX=0.2))
    fast.p[:] = (3.0, 0.0, -1.3)
    fast.v[:] = (-30.0, 30.0, float("nan"))      # 1 m/s at most; past the fence: at it
    fast.rover_on = False
    fast.until(lambda: fast.c.mode is M.AUTO_LOITER, 1.0)
    assert fast.c.hold_ned == pytest.approx([3.0 - 1 / (2 * a), 0.2, -1.3])

def test_mission_mode_refusals():
    s = Sim()
    assert s.set_mode(M.AUTO_MISSION) == (DENIED, "mission refused: no mission uploaded")
    s.c.set_mission([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5))])
    assert s.set_mode(M.AUTO_MISSION) == (DENIED, "mission refused: not armed")
    assert s.c.mode is M.AUTO_LOITER


@pytest.mark.parametrize("mode", [M.AUTO_LAND, M.AUTO_RTL, M.POSCTL, M.AUTO_LOITER])
def test_disarmed_mode_changes_are_accepted_and_only_set_the_mode(mode):
    s = Sim()
    assert s.set_mode(mode) == (ACC, f"mode {mode.px4_name}")
    assert s.c.mode is mode and s.c.landed is LandedState.ON_GROUND
    assert s.events() == ([] if mode is M.AUTO_LOITER else [f"mode {mode.px4_name}"])
    assert s.tick().motors is Motors.OFF


def test_land_and_reposition_refused_when_not_flying():
    s = Sim()
    assert s.c.cmd_land(s.now(), on_rover=False) == (DENIED, "land refused: not flying")
    assert s.c.cmd_reposition(s.now(), np.array([1.0, 0.0, -1.0])) == \
        (DENIED, "reposition refused: not flying")


def test_reposition_inside_the_fence_only():
    s = airborne(Sim())
    assert s.c.cmd_reposition(s.now(), np.array([60.0, 0.0, -1.5])) == \
        (DENIED, "reposition refused: target outside the geofence")
    assert s.c.cmd_reposition(s.now(), np.array([2.0, 1.0, -2.0])) == (ACC, "repositioning")
    assert s.tick().target.tolist() == [2.0, 1.0, -2.0]


@pytest.mark.parametrize("z,text", [
    (0.5, "z is down in NED: 0.50 m is below the ground; did you mean -0.50?"),
    (-0.05, "z is down in NED: -0.05 m is at the ground")])
def test_reposition_at_or_below_the_ground_refused_with_z_is_down(z, text):
    s = airborne(Sim())
    assert s.c.cmd_reposition(s.now(), np.array([1.0, 0.0, z])) == \
        (DENIED, "reposition refused: " + text)
    assert s.c.mode is M.AUTO_LOITER and s.tick().target.tolist() == [0.0, 0.0, -1.5]


# ====================================================================== land detector
def test_land_touches_down_then_disarms_after_com_disarm_land():
    s = airborne(Sim())
    s.p[0:2] = (0.5, -0.5)
    assert s.c.cmd_land(s.now(), on_rover=False) == (ACC, "mode AUTO.LAND")
    assert s.c.landed is LandedState.LANDING
    g = s.tick()
    assert g.source is RefSource.ANCHOR and g.motors is Motors.FLY
    assert g.target.tolist() == [0.5, -0.5, 0.3]      # 30 cm into the ground
    assert g.vmax[2] == 0.5                           # MPC_LAND_SPEED
    s.events()
    s.v[2] = 0.5
    s.p[2] = -0.5
    s.tick(20)
    s.p[2] = -0.05                                    # 5 cm up, descending
    s.v[2] = 0.3
    s.tick(20)
    assert s.c.landed is LandedState.LANDING and s.events() == []
    s.p[2] = -0.02                                    # on the surface
    s.tick()
    assert s.c.landed is LandedState.ON_GROUND and s.c.armed
    assert s.events() == ["landed"] and s.c.landed_on_rover is False
    t_down = s.t
    s.v[2] = 0.0
    assert s.tick().motors is Motors.IDLE
    s.until(lambda: not s.c.armed, 2.0)
    assert s.t - t_down == pytest.approx(1.0, abs=0.011)          # COM_DISARM_LAND
    assert s.events() == ["disarmed after landing"]
    assert s.tick().motors is Motors.OFF


def test_disarm_after_landing_follows_com_disarm_land():
    s = airborne(Sim(COM_DISARM_LAND=3.0))
    s.c.cmd_land(s.now(), on_rover=False)
    s.p[2] = -0.01
    s.tick()
    assert s.c.landed is LandedState.ON_GROUND
    waited = s.until(lambda: not s.c.armed, 4.0)
    assert waited == pytest.approx(3.0, abs=0.011)


def test_land_detector_stopped_while_asked_lower():
    # held up 20 cm (on something, or the estimate off): stopped for 0.5 s is landed
    s = airborne(Sim())
    s.c.cmd_land(s.now(), on_rover=False)
    s.p[2] = -0.2
    s.v[2] = 0.2                                       # still moving: never
    s.tick(100)
    assert s.c.landed is LandedState.LANDING
    s.v[2] = 0.05
    waited = s.until(lambda: s.c.landed is LandedState.ON_GROUND, 1.0)
    assert 0.5 <= waited <= 0.51
    assert s.events()[-1] == "landed"


def test_blind_land_detector_needs_the_vehicle_stopped():
    """Without motion capture a height at the surface is not trusted: descending
    slowly 2 cm up is not a touchdown; stopped (asked lower) for 0.5 s is."""
    s = airborne(Sim())
    s.c.cmd_land(s.now(), on_rover=False)
    s.tick()
    s.p[2] = -0.5
    s.v[2] = 0.3                                        # descending
    s.mocap = False
    s.tick(21)                                          # 0.21 s: past FS_MOCAP_TO
    assert s.c.mode is M.AUTO_LAND                      # a landing stays a landing
    s.p[2] = -0.02
    s.tick(50)
    assert s.c.landed is LandedState.LANDING
    s.v[2] = 0.0
    # asked lower by the reference itself, not only by the target: the filtered offset
    # still above the drone (a descent that has just begun) is not a touchdown
    s.tick(70)
    assert s.c.landed is LandedState.LANDING
    s.offset_z = 0.3                                    # the reference at its target
    waited = s.until(lambda: s.c.landed is LandedState.ON_GROUND, 1.0)
    assert 0.5 <= waited <= 0.51
    # the same inputs with motion capture: a touchdown at once
    t = airborne(Sim())
    t.c.cmd_land(t.now(), on_rover=False)
    t.tick()
    t.p[2], t.v[2] = -0.02, 0.3
    t.tick()
    assert t.c.landed is LandedState.ON_GROUND



def test_blind_touchdown_is_the_impact_near_the_surface_only():
    """Blind and asked lower, the IMU's impact is the touchdown within IMPACT_NEAR_M of
    the surface (by the dead-reckoned height); a jolt higher up (a gust) is not."""
    import dataclasses
    for height, landed in ((1.0, False), (0.1, True)):
        s = airborne(Sim())
        s.c.cmd_land(s.now(), on_rover=False)
        s.tick()
        s.mocap = False
        s.p[2], s.v[2] = -height, 0.3
        s.tick(21)                                      # past FS_MOCAP_TO: blind
        assert s.c.landed is LandedState.LANDING
        s.k += 1
        s.c.tick(dataclasses.replace(s.now(), impact=True))
        assert (s.c.landed is LandedState.ON_GROUND) is landed, height

# ====================================================================== failsafes
def test_motion_capture_lost_holds_on_the_prediction_then_lands():
    s = following(Sim())
    s.p[:] = (3.0, 0.0, -1.3)
    s.mocap = False
    t_off = s.t
    s.until(lambda: s.c.mode is M.AUTO_LOITER, 0.3)
    assert s.t - t_off == pytest.approx(0.21, abs=1e-6)            # FS_MOCAP_TO = 0.2 s
    assert s.events() == ["failsafe: motion capture lost for 0.21 s, holding on the "
                          "observer's prediction", "mode AUTO.LOITER: motion capture lost"]
    g = s.tick()
    assert g.source is RefSource.ANCHOR and g.target.tolist() == [3.0, 0.0, -1.3]
    t_lost = s.t - DT
    s.until(lambda: s.c.mode is M.AUTO_LAND, 2.5)
    assert s.t - t_lost == pytest.approx(2.01, abs=1e-6)           # FS_MOCAP_HOLD = 2 s
    assert s.events() == ["mode AUTO.LAND: motion capture still lost"]
    assert s.c.failsafe == "mocap_land" and s.c.landed is LandedState.LANDING
    assert s.tick().target.tolist() == [3.0, 0.0, 0.3]              # lands in place


def test_motion_capture_back_before_the_hold_ends_keeps_the_hold():
    s = airborne(Sim())
    s.mocap = False
    s.tick(100)
    s.events()
    s.mocap = True
    s.tick()
    assert s.events() == ["motion capture back"]
    s.tick(300)
    assert s.c.mode is M.AUTO_LOITER and s.c.failsafe == "" and s.events() == []


def test_motion_capture_back_after_the_landing_failsafe_keeps_landing():
    s = airborne(Sim())
    s.mocap = False
    s.until(lambda: s.c.mode is M.AUTO_LAND, 2.5)
    s.events()
    s.mocap = True
    s.tick()
    assert s.events() == ["motion capture back"]
    assert s.c.failsafe == "" and s.c.mode is M.AUTO_LAND


def test_motion_capture_lost_on_the_ground_is_only_reported():
    s = Sim()
    s.arm()
    s.events()
    s.mocap = False
    s.tick(30)
    assert s.events() == ["motion capture lost"]
    assert s.c.mode is M.AUTO_LOITER and s.c.armed and s.c.failsafe == ""
    never = Sim()
    never.mocap, never.mocap_last = False, None
    never.tick()
    assert never.events() == ["waiting for motion capture"]


@pytest.mark.parametrize("code,action,mode", [(0, "none", M.AUTO_FOLLOW_TARGET),
                                              (1, "hold", M.AUTO_LOITER),
                                              (2, "land", M.AUTO_LAND),
                                              (3, "rtl", M.AUTO_RTL)])
def test_ground_station_lost_runs_fs_gcs_act(code, action, mode):
    s = following(Sim(FS_GCS_ACT=code))
    s.v[2] = 0.5                                     # moving: never taken as landed
    s.gcs = False
    t_off = s.t
    s.until(lambda: s.c.failsafe == "gcs", 6.0)
    assert s.t - t_off == pytest.approx(5.01, abs=1e-6)             # FS_GCS_TO = 5 s
    ev = s.events()
    assert ev[0] == f"failsafe: ground station lost, action {action}"
    assert ev[1:] == ([] if action == "none" else [f"mode {mode.px4_name}: ground station lost"])
    assert s.c.mode is mode
    s.tick(100)
    assert s.events() == []                                          # said once


def test_ground_station_back_clears_the_failsafe_and_keeps_the_mode():
    s = following(Sim())
    s.gcs = False
    s.until(lambda: s.c.failsafe == "gcs", 6.0)
    s.events()
    s.gcs = True
    s.tick()
    assert s.events() == ["ground station back"]
    assert s.c.failsafe == "" and s.c.mode is M.AUTO_LOITER


def test_a_ground_station_never_heard_is_not_lost():
    s = airborne(Sim())
    s.gcs, s.gcs_last = False, None
    s.tick(700)
    assert s.c.failsafe == "" and s.c.mode is M.AUTO_LOITER and s.events() == []


def test_ground_station_lost_does_not_turn_a_landing_into_a_return():
    s = airborne(Sim(FS_GCS_ACT=3))
    s.c.cmd_land(s.now(), on_rover=False)
    s.gcs = False
    s.tick(510)
    assert s.c.failsafe == "gcs" and s.c.mode is M.AUTO_LAND


@pytest.mark.parametrize("except_mission,mode", [(0, M.AUTO_LOITER), (1, M.AUTO_MISSION)])
def test_ground_station_lost_in_a_mission_com_dll_except(except_mission, mode):
    s = Sim(COM_DLL_EXCEPT=except_mission)
    s.c.set_mission([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5)),
                     MissionItem(1, MAV_CMD_NAV_WAYPOINT, (20.0, 0.0, -1.5))])
    s.arm()
    assert s.set_mode(M.AUTO_MISSION) == (ACC, "mode AUTO.MISSION")
    s.tick()
    s.p[2] = -1.5
    s.tick(2)
    assert s.c.mission_seq == 1
    s.events()
    s.gcs = False
    s.until(lambda: s.c.failsafe == "gcs", 6.0)
    ev = s.events()
    if except_mission:
        assert ev == ["failsafe: ground station lost; the mission flies on (COM_DLL_EXCEPT)"]
    else:
        assert ev == ["failsafe: ground station lost, action hold",
                      "mode AUTO.LOITER: ground station lost"]
    assert s.c.mode is mode


@pytest.mark.parametrize("code,mode", [(0, M.AUTO_FOLLOW_TARGET), (1, M.AUTO_LOITER),
                                       (2, M.AUTO_LAND), (3, M.AUTO_RTL)])
def test_geofence_breach_runs_gf_action(code, mode):
    s = following(Sim(GF_ACTION=code))
    s.v[2] = 0.5                                     # moving: never taken as landed
    action = ("none", "hold", "land", "rtl")[code]
    s.p[:] = (49.9, 0.0, -1.3)
    s.tick(10)
    assert not s.c.fence_breached
    s.p[0] = 50.5
    g = s.tick()
    assert s.c.fence_breached
    ev = s.events()
    assert ev[0] == f"failsafe: geofence breach at [50.5, 0.0, -1.3], action {action}"
    assert ev[1:] == ([] if code == 0 else [f"mode {mode.px4_name}: geofence breach"])
    assert s.c.mode is mode
    if code == 1:                                    # hold where the breach was seen
        assert g.source is RefSource.ANCHOR and g.target.tolist() == [50.5, 0.0, -1.3]
    s.tick(50)
    assert s.events() == []                                         # said once
    s.p[0] = 49.0
    s.tick()
    assert not s.c.fence_breached and s.c.failsafe == ""
    assert s.c.mode is mode                                         # no return by itself


def test_motion_capture_and_ground_station_lost_together_still_land():
    s = airborne(Sim())
    s.v[2] = 0.5                         # descending blind: not yet landed
    s.mocap = False
    s.gcs = False
    s.tick(600)                          # 6 s: past FS_MOCAP_HOLD (2 s) and FS_GCS_TO (5 s)
    s.events()
    modes = []
    for _ in range(100):
        s.tick()
        modes.append(s.c.mode)
    assert set(modes) == {M.AUTO_LAND}
    assert s.events() == []              # each failsafe announced once, not every tick


def test_ground_station_lost_and_fence_breach_together_are_announced_once():
    s = airborne(Sim())
    s.v[2] = 0.5                         # descending: not yet landed
    s.p[0] = 50.5
    s.gcs = False
    s.tick(510)
    s.events()
    hold = s.c.hold_ned.copy()
    s.p[0] = 50.8                        # drifting on
    s.tick(20)
    assert s.c.mode is M.AUTO_LAND
    assert s.events() == []
    assert s.c.hold_ned.tolist() == hold.tolist()


# ====================================================================== missions
def _mission_sim(items, **params):
    s = Sim(**params)
    s.c.set_mission(items)
    s.arm()
    assert s.set_mode(M.AUTO_MISSION) == (ACC, "mode AUTO.MISSION")
    s.events()
    return s


def test_mission_takeoff_waypoint_with_hold_and_land():
    s = _mission_sim([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5)),
                      MissionItem(1, MAV_CMD_NAV_WAYPOINT, (2.0, 0.0, -1.5), param1=1.0),
                      MissionItem(2, MAV_CMD_NAV_LAND, None)])
    g = s.tick()
    assert s.c.landed is LandedState.TAKEOFF and g.motors is Motors.FLY
    assert g.target.tolist() == [0.0, 0.0, -1.5]
    s.p[2] = -1.0
    s.tick(10)
    assert s.c.mission_seq == 0
    s.p[2] = -1.45
    s.tick()
    assert s.c.mission_seq == 1 and s.events() == ["mission item 0 reached"]
    assert s.c.landed is LandedState.IN_AIR
    g = s.tick()
    assert g.target.tolist() == [2.0, 0.0, -1.5]
    s.p[:] = (1.0, 0.0, -1.5)                         # on the way: not there
    s.tick(150)
    assert s.c.mission_seq == 1
    s.p[:] = (2.05, 0.0, -1.5)                        # inside the default 0.1 m
    waited = s.until(lambda: s.c.mission_seq == 2, 2.0)
    assert 0.99 <= waited <= 1.01                     # the hold, param1 = 1 s
    assert s.events() == ["mission item 1 reached"]
    g = s.tick()                                      # the land item: land where it is
    assert s.c.mode is M.AUTO_LAND and s.c.landed is LandedState.LANDING
    assert s.events() == ["mode AUTO.LAND: mission: land"]
    assert g.target.tolist() == [2.05, 0.0, 0.3]
    assert s.c.mission_reached == [0, 1, 2]
    s.p[2] = -0.01
    s.tick()
    assert s.events() == ["landed"]
    s.until(lambda: not s.c.armed, 1.1)


def test_mission_waypoint_acceptance_radius_is_param2():
    s = _mission_sim([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5)),
                      MissionItem(1, MAV_CMD_NAV_WAYPOINT, (2.0, 0.0, -1.5), param2=0.5),
                      MissionItem(2, MAV_CMD_NAV_WAYPOINT, (4.0, 0.0, -1.5))])
    s.p[2] = -1.5
    s.tick(2)
    assert s.c.mission_seq == 1
    s.p[0] = 1.6                                      # 0.4 m short, inside 0.5 m
    s.tick()
    assert s.c.mission_seq == 2
    s.p[0] = 3.8                                      # 0.2 m short, outside 0.1 m
    s.tick(100)
    assert s.c.mission_seq == 2 and s.c.mode is M.AUTO_MISSION


def test_mission_complete_holds_at_the_last_item():
    s = _mission_sim([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -2.0)),
                      MissionItem(1, MAV_CMD_NAV_LOITER_TIME, None, param1=0.5)])
    s.p[2] = -2.0
    s.tick()
    assert s.events() == ["mission item 0 reached"]
    waited = s.until(lambda: s.c.mode is not M.AUTO_MISSION, 1.0)
    assert 0.5 <= waited <= 0.52
    assert s.events() == ["mission item 1 reached", "mission complete",
                          "mode AUTO.LOITER: mission complete"]
    assert s.c.mode is M.AUTO_LOITER and s.c.mission_reached == [0, 1]
    assert s.tick().target.tolist() == [0.0, 0.0, -2.0]


def test_mission_land_on_the_rover_param2_2():
    s = Sim()
    s.rover = np.array([0.0, 0.0, -0.3])               # the platform top, 30 cm up
    s.c.set_mission([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5)),
                     MissionItem(1, MAV_CMD_NAV_LAND, None, param2=2)])
    s.tick()
    s.arm()
    s.set_mode(M.AUTO_MISSION)
    s.p[2] = -1.5
    s.tick()
    s.events()
    g = s.tick()                                       # the land item
    assert s.c.mode is M.AUTO_PRECLAND
    assert s.events() == ["mode AUTO.PRECLAND: mission: land on the rover"]
    assert g.source is RefSource.ROVER and g.motors is Motors.FLY
    assert g.target.tolist() == [0.0, 0.0, -1.0]       # LND_Z_OFF above the platform
    assert s.c.mission_reached == [0, 1]
    waited = s.until(lambda: s.events() == ["precland: descend"], 0.5)
    assert 0.29 <= waited <= 0.31                      # LND_DWELL inside LND_RADIUS
    g = s.g
    assert g.target.tolist() == [0.0, 0.0, 0.3] and g.vmax[2] == 0.4  # LND_FINAL_OFF, DESC_SPD
    assert s.c.landed is LandedState.LANDING
    s.p[2] = -0.32                                     # 2 cm above the platform
    s.v[2] = 0.3
    s.tick()
    assert s.events() == ["landed on the rover"] and s.c.landed_on_rover
    g = s.tick()
    assert g.source is RefSource.ROVER and g.motors is Motors.IDLE
    s.until(lambda: not s.c.armed, 1.1)
    assert s.events() == ["disarmed after landing"]


def test_mission_land_on_the_rover_without_a_rover_aborts_and_holds():
    s = _mission_sim([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5)),
                      MissionItem(1, MAV_CMD_NAV_LAND, None, param2=2)])
    s.p[2] = -1.5
    s.tick(2)
    assert s.c.mode is M.AUTO_LOITER
    assert s.events() == ["mission item 0 reached",
                          "mode AUTO.PRECLAND: mission: land on the rover",
                          "mode AUTO.LOITER: landing aborted: rover lost"]
    assert s.c.hold_ned.tolist() == [0.0, 0.0, -1.5]



def test_mission_land_on_the_rover_is_refused_past_the_landing_latency():
    """The check of the command (EHGO_EV_DELAY above 80 ms) holds for a mission's land
    item too: it holds where it is and says why, instead of descending onto the rover."""
    s = _mission_sim([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5)),
                      MissionItem(1, MAV_CMD_NAV_LAND, None, param2=2)], EHGO_EV_DELAY=100.0)
    s.rover = np.array([0.0, 0.0, -0.3])
    s.p[2] = -1.5
    s.tick(2)
    assert s.c.mode is M.AUTO_LOITER
    ev = s.events()
    assert ev[-1].startswith("mode AUTO.LOITER: mission: landing on the rover refused: "
                             "motion capture 100 ms late"), ev
    assert s.c.mission_reached == [0]                  # the refused item is not reached
    assert s.tick().target.tolist() == [0.0, 0.0, -1.5]

def test_mission_restarts_from_the_first_item_once_complete():
    s = _mission_sim([MissionItem(0, MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, -1.5))])
    s.p[2] = -1.5
    s.tick()
    assert s.c.mode is M.AUTO_LOITER and s.c.mission_seq == 1
    assert s.set_mode(M.AUTO_MISSION) == (ACC, "mode AUTO.MISSION")
    assert s.c.mission_seq == 0


# ====================================================================== events
def test_events_are_values_taken_once_in_order():
    s = Sim()
    assert s.c.take_events() == []
    s.arm()
    s.takeoff(2.0)
    taken = s.c.take_events()
    assert taken == ["armed", "mode AUTO.TAKEOFF: to 2.00 m"]
    assert s.c.take_events() == []
    s.arm(False, force=True)
    assert taken == ["armed", "mode AUTO.TAKEOFF: to 2.00 m"]    # a value, not a view
    assert s.c.take_events() == ["disarmed by command"]


def test_landing_on_the_rover_refused_above_the_latency_it_holds():
    """EHGO_EV_DELAY above 80 ms: AUTO.PRECLAND is DENIED with the reason (with 100 ms
    a descent was taken for a touchdown, from 125 ms it never settles: lockstep,
    measured); following the rover is still allowed, and 80 ms lands."""
    s = airborne(Sim(EHGO_EV_DELAY=150.0))
    s.rover = np.array([1.0, 0.0, -0.3])
    s.tick()
    assert s.set_mode(M.AUTO_PRECLAND) == (DENIED, "AUTO.PRECLAND refused: motion capture "
                                           "150 ms late (EHGO_EV_DELAY); a landing holds "
                                           "up to 80 ms")
    assert s.c.mode is M.AUTO_LOITER
    assert s.set_mode(M.AUTO_FOLLOW_TARGET)[0] is ACC
    s2 = airborne(Sim(EHGO_EV_DELAY=80.0))
    s2.rover = np.array([1.0, 0.0, -0.3])
    s2.tick()
    assert s2.set_mode(M.AUTO_PRECLAND)[0] is ACC
