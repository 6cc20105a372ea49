"""QGroundControl's .plan format (gcs/files/plan.py): a plan as QGroundControl 4.x writes it
(tests/data/qgc_square.plan: takeoff, two waypoints, land, an inclusion polygon, an
exclusion circle, a rally point) read, written and read again; its items through the
MAVLink mission item fields and back; bad files named."""
import json
import math

import pytest

from gcs.files.plan import (CIRCLE_EXCLUSION, GLOBAL, POLYGON_INCLUSION, RELATIVE, Plan, PlanError,
                      PlanItem, fence_fields, fence_from_fields, item_fields, item_from_fields,
                      read_plan, write_plan)

from conftest import ROOT

FIXTURE = ROOT / "tests" / "data" / "qgc_square.plan"


def close(a, b, tol=1e-7):
    """1e-7 deg: the resolution of MISSION_ITEM_INT's x and y."""
    return all(math.isclose(x, y, abs_tol=tol) or (math.isnan(x) and math.isnan(y))
               for x, y in zip(a, b))


def test_reads_a_qgc_plan():
    p = read_plan(FIXTURE.read_text())
    assert [it.command for it in p.items] == [22, 16, 16, 21]
    assert all(it.frame == RELATIVE and it.autocontinue for it in p.items)
    assert math.isnan(p.items[0].params[3]) and p.items[0].params[6] == 1.5   # null yaw
    assert p.items[2].params[0] == 30                                         # hold 30 s
    assert p.home == (47.397742, 8.545594, 488.0)
    assert len(p.polygons) == 1 and p.polygons[0].inclusion and len(p.polygons[0].vertices_deg) == 4
    assert len(p.circles) == 1 and not p.circles[0].inclusion and p.circles[0].radius_m == 0.5
    assert p.notes == ("1 rally point(s) ignored: the vehicle has none",)


def test_write_then_read_is_the_same_plan():
    p = read_plan(FIXTURE.read_text())
    text = write_plan(p)
    assert read_plan(text) == p
    d = json.loads(text)
    assert d["fileType"] == "Plan" and d["version"] == 1
    assert d["mission"]["version"] == 2 and d["geoFence"]["version"] == 2
    assert d["mission"]["items"][0]["params"][3] is None                  # NaN as null
    assert d["mission"]["items"][0]["AltitudeMode"] == 1
    assert [i["doJumpId"] for i in d["mission"]["items"]] == [1, 2, 3, 4]
    # the fixture's own layout (what QGC wrote) survives: same keys at every level
    orig = json.loads(FIXTURE.read_text())
    assert set(d) == set(orig) and set(d["mission"]) == set(orig["mission"])
    assert set(d["mission"]["items"][1]) == set(orig["mission"]["items"][1])


def test_items_through_mavlink_fields_and_back():
    p = read_plan(FIXTURE.read_text())
    for it in p.items:
        back = item_from_fields(item_fields(it))
        assert back.command == it.command and back.frame == it.frame
        assert close(back.params, it.params)
    polys, circles = fence_from_fields(fence_fields(p))
    assert len(polys) == 1 and polys[0].inclusion
    assert all(close(a, b) for a, b in zip(polys[0].vertices_deg, p.polygons[0].vertices_deg))
    assert close(circles[0].center_deg, p.circles[0].center_deg) and circles[0].radius_m == 0.5
    rows = fence_fields(p)
    assert [r[1] for r in rows] == [POLYGON_INCLUSION] * 4 + [CIRCLE_EXCLUSION]
    assert all(r[0] == GLOBAL and r[3] in (4.0, 0.5) for r in rows)


def test_a_local_item_is_written_relative_to_home():
    row = (1, 16, 1, 0.0, 0.0, 0.0, math.nan, 10000, -20000, -1.5)      # N 1 m, E -2 m, 1.5 up
    it = item_from_fields(row, lambda n, e, d: (47.0 + n, 8.0 + e, -d))
    assert it.frame == RELATIVE and it.params[4:] == (48.0, 6.0, 1.5)
    assert item_from_fields(row).params[4:] == (1.0, -2.0, -1.5)


def _plan(**mission):
    return json.dumps({"fileType": "Plan", "version": 1, "mission": {"version": 2, **mission}})


@pytest.mark.parametrize("text,why", [
    ("{", "not JSON"),
    (json.dumps({"fileType": "Mission"}), 'fileType must be "Plan"'),
    (_plan(items=[{"type": "ComplexItem", "complexItemType": "survey"}]),
     "mission item 1: type 'ComplexItem'"),
    (_plan(items=[{"type": "SimpleItem", "command": 16, "frame": 3}]),
     "mission item 1: missing key 'params'"),
    (_plan(items=[{"type": "SimpleItem", "command": 16, "frame": 3, "params": [0] * 6}]),
     "list of 7"),
    (_plan(items=[{"type": "SimpleItem", "command": 16, "frame": 3,
                   "params": [0, 0, 0, 0, "a", 0, 0]}]), "'a' is not a number"),
    (_plan(items=[], plannedHomePosition=[95, 0, 0]), "no latitude and longitude")])
def test_bad_plans_are_named(text, why):
    with pytest.raises(PlanError, match=why):
        read_plan(text)


def test_a_version_1_geofence_and_a_short_polygon():
    old = {"fileType": "Plan", "geoFence": {"version": 1, "polygon": [[1, 2], [1, 3], [2, 3]]}}
    p = read_plan(json.dumps(old))
    assert p.polygons[0].inclusion and p.polygons[0].vertices_deg[2] == (2.0, 3.0)
    bad = {"fileType": "Plan", "geoFence": {"version": 2, "polygons": [
        {"inclusion": True, "polygon": [[1, 2], [1, 3]], "version": 1}]}}
    with pytest.raises(PlanError, match="geoFence polygon 1: 2 vertices"):
        read_plan(json.dumps(bad))
    assert Plan(items=(PlanItem(16, 3, (0,) * 7),)).has_fence is False
