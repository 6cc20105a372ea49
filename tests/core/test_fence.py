"""The geofence plan (sitl_vehicle/core/fence.py): point in polygon and circle, PX4's
inclusion/exclusion rule, the plan read from fence items (with latitude and longitude
through geodesy.py as the MAVLink edge converts them), the Commander's GF_ACTION on a
breach of a polygon, and set_fence recorded and replayed as a flight-core input."""
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as MAV

from sitl_vehicle.config import Origin, load_drone_sitl
from sitl_vehicle.core.fence import (CIRCLE_EXCLUSION, CIRCLE_INCLUSION, POLYGON_EXCLUSION,
                                     POLYGON_INCLUSION, FenceZone, breached, inside_polygon,
                                     zones_from_items)
from sitl_vehicle.core.flight_core import CoreSetup, FlightCore
from sitl_vehicle.core.modes import FlightMode
from sitl_vehicle.mavlink.geodesy import local_to_global
from sitl_vehicle.mavlink.missions import fence_item_to_local
from sitl_vehicle.params import ParamStore
from sitl_vehicle.recording import Recorder, read_recording, replay

from conftest import ROOT
from test_commander import Sim, following

SQUARE = ((-2.0, -2.0), (-2.0, 2.0), (2.0, 2.0), (2.0, -2.0))
L_SHAPE = ((0.0, 0.0), (0.0, 4.0), (1.0, 4.0), (1.0, 1.0), (4.0, 1.0), (4.0, 0.0))


@pytest.mark.parametrize("n,e,inside", [(0, 0, True), (1.9, -1.9, True), (2.1, 0, False),
                                        (0, -2.5, False), (10, 10, False)])
def test_point_in_a_square(n, e, inside):
    assert inside_polygon(n, e, SQUARE) is inside


def test_point_in_a_concave_polygon():
    assert inside_polygon(0.5, 3.5, L_SHAPE) and inside_polygon(3.5, 0.5, L_SHAPE)
    assert not inside_polygon(2.0, 2.0, L_SHAPE)        # the notch of the L
    assert not inside_polygon(-0.1, 0.5, L_SHAPE)


def test_inclusion_union_and_exclusion_as_px4():
    a = FenceZone(True, vertices_ne_m=SQUARE)
    b = FenceZone(True, center_ne_m=(10.0, 0.0), radius_m=3.0)
    hole = FenceZone(False, center_ne_m=(0.0, 0.0), radius_m=0.5)
    zones = (a, b, hole)
    assert not breached((1.0, 1.0, -1.0), zones)       # in the square
    assert not breached((12.0, 0.0, -1.0), zones)      # in the circle: either inclusion
    assert breached((6.0, 0.0, -1.0), zones)           # in neither
    assert breached((0.2, 0.2, -1.0), zones)           # in the exclusion hole
    assert breached((0.0, 0.0, 0.0), (hole,))          # only an exclusion: outside it is fine
    assert not breached((5.0, 5.0, 0.0), (hole,))
    assert not breached((math.nan, 0.0, 0.0), zones)   # no estimate, no breach
    assert not breached((99.0, 99.0, 0.0), ())


def test_zones_from_items():
    items = [(POLYGON_INCLUSION, 4, n, e) for n, e in SQUARE] + \
        [(CIRCLE_EXCLUSION, 0.5, 0.0, 0.0), (5000, 0, 1.0, 1.0),
         (POLYGON_EXCLUSION, 3, 0.0, 0.0), (POLYGON_EXCLUSION, 3, 0.0, 1.0),
         (POLYGON_EXCLUSION, 3, 1.0, 0.0), (CIRCLE_INCLUSION, 3.0, 10.0, 0.0)]
    z = zones_from_items(items)
    assert [zz.inclusion for zz in z] == [True, False, False, True]
    assert z[0].vertices_ne_m == SQUARE and z[1].radius_m == 0.5
    assert z[2].vertices_ne_m == ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0))


@pytest.mark.parametrize("items,why", [
    ([(POLYGON_INCLUSION, 2, 0, 0), (POLYGON_INCLUSION, 2, 1, 1)], "item 0: polygon vertex count"),
    ([(POLYGON_INCLUSION, 3, 0, 0), (POLYGON_INCLUSION, 3, 1, 1)], "not followed by 2 more"),
    ([(POLYGON_INCLUSION, 3, 0, 0), (POLYGON_EXCLUSION, 3, 1, 1), (POLYGON_INCLUSION, 3, 1, 0)],
     "not followed"),
    ([(CIRCLE_INCLUSION, 0.0, 0, 0)], "item 0: circle radius 0.0"),
    ([(CIRCLE_INCLUSION, 1.0, math.nan, 0)], "item 0: no position"),
    ([(16, 0, 0, 0)], "item 0: command 16 is no fence item")])
def test_bad_fence_plans_name_the_item(items, why):
    with pytest.raises(ValueError, match=why):
        zones_from_items(items)


class _Item:
    """A MISSION_ITEM_INT as the vehicle's edge reads it."""
    def __init__(self, cmd, p1, frame, x, y):
        self.command, self.param1, self.frame, self.x, self.y = cmd, p1, frame, x, y

    def get_type(self):
        return "MISSION_ITEM_INT"


def test_fence_vertices_from_latitude_and_longitude():
    """Vertices sent as QGC sends them (MAV_FRAME_GLOBAL, 1e7 deg) land at their local
    NED positions (to the 1e-7 deg resolution: about 1 cm)."""
    origin = Origin(47.397742, 8.545594, 488.0)
    for n, e in SQUARE + ((30.0, -40.0),):
        lat, lon, _ = local_to_global(origin, (n, e, 0.0))
        it = _Item(POLYGON_INCLUSION, 4, MAV.MAV_FRAME_GLOBAL, round(lat * 1e7), round(lon * 1e7))
        cmd, p1, n2, e2 = fence_item_to_local(it, origin)
        assert cmd == POLYGON_INCLUSION and p1 == 4
        np.testing.assert_allclose((n2, e2), (n, e), atol=0.012)
    local = _Item(CIRCLE_INCLUSION, 2.5, MAV.MAV_FRAME_LOCAL_NED, 12500, -5000)
    assert fence_item_to_local(local, origin) == (CIRCLE_INCLUSION, 2.5, 1.25, -0.5)
    with pytest.raises(KeyError):
        fence_item_to_local(_Item(CIRCLE_INCLUSION, 2.5, MAV.MAV_FRAME_BODY_FRD, 0, 0), origin)


@pytest.mark.parametrize("code,mode", [(1, FlightMode.AUTO_LOITER), (2, FlightMode.AUTO_LAND)])
def test_polygon_breach_runs_gf_action(code, mode):
    s = following(Sim(GF_ACTION=code))
    s.c.fence = (FenceZone(True, vertices_ne_m=SQUARE),)
    s.v[2] = 0.5
    s.p[:] = (1.9, 0.0, -1.3)
    s.tick(5)
    assert not s.c.fence_breached
    s.p[0] = 2.1
    s.tick()
    ev = s.events()
    assert s.c.fence_breached and s.c.mode is mode
    assert ev[0].startswith("failsafe: geofence breach at [2.1, 0.0, -1.3]")
    # a reposition outside the polygon is refused, inside it accepted
    assert s.c.cmd_reposition(s.now(), np.array([3.0, 0.0, -1.0]))[1] == \
        "reposition refused: target outside the geofence"


def test_set_fence_is_recorded_and_replayed(tmp_path):
    cfg = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")

    def make():
        params = ParamStore(cfg.gains, cfg.guidance, cfg.settings)
        setup = CoreSetup(cfg.vehicle, dict(params.values), cfg.control_hz, (0.0, 0.0, -1.0),
                          airborne=True)
        return FlightCore(setup, params)

    core = make()
    core.recorder = Recorder(tmp_path / "core.rec", core.setup)
    zones = (FenceZone(True, vertices_ne_m=((-1.0, -1.0), (-1.0, 1.0), (0.5, 1.0), (0.5, -1.0))),)
    for k in range(60):
        if k == 10:
            core.set_fence(zones)
        t = k * core.dt
        core.mocap_in(np.array([0.02 * k, 0.0, -1.0]), t, t)    # flies out at 2 m/s
        core.step(np.zeros(3), np.zeros(3))
    core.recorder.close()
    assert core.commander.fence_breached
    setup, records = read_recording(tmp_path / "core.rec")
    assert [r[2] for r in records if r[1] == "set_fence"] == [(zones,)]
    other = FlightCore(setup, ParamStore(cfg.gains, cfg.guidance, cfg.settings))
    recorded, ours = replay(other, records)
    assert len(ours) == 60 and np.array_equal(recorded, ours)
    assert other.commander.fence == zones and other.commander.fence_breached


# ---------------------------------------------------------------------- the protocol
class _Link:
    def __init__(self):
        self.out = []

    def send(self, msg, addr):
        self.out.append(msg)


class _Edge:
    """What MissionServer uses of the drone process: its core and a say()."""
    def __init__(self, core):
        self.core, self.texts = core, []

    def say(self, text, severity):
        self.texts.append(text)


def _msg(m):
    """A message as it arrives (source system and component set)."""
    m.pack(MAV.MAVLink(None, 255, 190))
    return m


def _fence_upload(ms, link, rows):
    ms.handle(_msg(MAV.MAVLink_mission_count_message(1, 1, len(rows), MAV.MAV_MISSION_TYPE_FENCE)),
              link, None)
    while link.out[-1].get_type() == "MISSION_REQUEST_INT":
        req = link.out[-1]
        assert req.mission_type == MAV.MAV_MISSION_TYPE_FENCE
        cmd, p1, frame, x, y = rows[req.seq]
        ms.handle(_msg(MAV.MAVLink_mission_item_int_message(
            1, 1, req.seq, frame, cmd, 0, 1, p1, 0, 0, 0, x, y, 0.0,
            MAV.MAV_MISSION_TYPE_FENCE)), link, None)
    ack = link.out[-1]
    assert ack.get_type() == "MISSION_ACK" and ack.mission_type == MAV.MAV_MISSION_TYPE_FENCE
    return ack.type


def test_fence_plan_over_the_mission_protocol():
    from sitl_vehicle.mavlink.missions import MissionServer
    cfg = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")
    params = ParamStore(cfg.gains, cfg.guidance, cfg.settings)
    core = FlightCore(CoreSetup(cfg.vehicle, dict(params.values), cfg.control_hz,
                                (0.0, 0.0, -1.0), airborne=True), params)
    edge, link = _Edge(core), _Link()
    ms = MissionServer(edge, cfg)
    LOCAL, FENCE = MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_MISSION_TYPE_FENCE
    square = [(POLYGON_INCLUSION, 4, LOCAL, int(n * 1e4), int(e * 1e4)) for n, e in SQUARE]
    lat, lon, _ = local_to_global(cfg.origin, (1.0, 1.0, 0.0))
    circle = [(CIRCLE_EXCLUSION, 0.5, MAV.MAV_FRAME_GLOBAL, round(lat * 1e7), round(lon * 1e7))]
    assert _fence_upload(ms, link, square + circle) == MAV.MAV_MISSION_ACCEPTED
    assert len(core.commander.fence) == 2 and edge.texts[-1] == "geofence uploaded: 2 zones"
    np.testing.assert_allclose(core.commander.fence[1].center_ne_m, (1.0, 1.0), atol=0.012)
    # download: the items as uploaded, with their mission type
    ms.handle(_msg(MAV.MAVLink_mission_request_list_message(1, 1, FENCE)), link, None)
    assert link.out[-1].get_type() == "MISSION_COUNT" and link.out[-1].count == 5
    ms.handle(_msg(MAV.MAVLink_mission_request_int_message(1, 1, 4, FENCE)), link, None)
    it = link.out[-1]
    assert (it.command, it.param1, it.x, it.mission_type) == (CIRCLE_EXCLUSION, 0.5,
                                                              round(lat * 1e7), FENCE)
    # the main mission is apart: empty; a waypoint outside the plan is refused
    ms.handle(_msg(MAV.MAVLink_mission_request_list_message(1, 1, 0)), link, None)
    assert link.out[-1].count == 0
    ms.handle(_msg(MAV.MAVLink_mission_count_message(1, 1, 1, 0)), link, None)
    ms.handle(_msg(MAV.MAVLink_mission_item_int_message(
        1, 1, 0, LOCAL, 16, 0, 1, 0, 0, 0, math.nan, 30000, 0, -1.0, 0)), link, None)
    assert link.out[-1].type == MAV.MAV_MISSION_DENIED
    assert edge.texts[-1] == "mission refused: item 0: mission item outside the geofence plan"
    # a polygon short of its count is refused whole, the plan in force stays
    assert _fence_upload(ms, link, square[:3]) == MAV.MAV_MISSION_INVALID
    assert "polygon of 4 vertices" in edge.texts[-1] and len(core.commander.fence) == 2
    # rally points are not supported; CLEAR_ALL(FENCE) clears the plan
    ms.handle(_msg(MAV.MAVLink_mission_request_list_message(1, 1, 2)), link, None)
    assert link.out[-1].type == MAV.MAV_MISSION_UNSUPPORTED
    ms.handle(_msg(MAV.MAVLink_mission_clear_all_message(1, 1, FENCE)), link, None)
    assert link.out[-1].type == MAV.MAV_MISSION_ACCEPTED and core.commander.fence == ()
