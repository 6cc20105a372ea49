"""Missions, geofence and parameter files through the gcs command line against a real
`gcs up` stack (one for the module, the tests run in order on it): parameters by a
lower-case name, saved and loaded in QGroundControl's format, the mission `param` step
on an INT32 parameter; a QGroundControl plan uploaded with --start, paused, downloaded
into a .plan that matches it, cleared; the plan's geofence refusing a goto outside it
and a fence uploaded around the drone's position breached with GF_ACTION (RTL)."""
import json
import math
import subprocess
import sys
import time

import pytest

from gcs.files.plan import read_plan
from harness import gcs_system, mavsdk_autopilot, run_gcs as gcs

from conftest import ROOT

pytestmark = pytest.mark.processes
PLAN = ROOT / "tests" / "data" / "qgc_square.plan"


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    with gcs_system(tmp_path_factory.mktemp("toolbox")) as session:
        yield session


def ok(r):
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def watch_until(session, pred, wall_s: float = 90.0) -> dict:
    """`gcs watch --json` until a snapshot satisfies pred (then stopped); the snapshot."""
    p = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--session", str(session), "watch",
                          "--json", "--duration", str(wall_s)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    last = {}
    try:
        for line in p.stdout:
            last = json.loads(line)
            if pred(last):
                return last
    finally:
        p.terminate()
        p.wait(timeout=20)
    raise AssertionError(f"not within {wall_s} s; last: {last}")


def near(s, target, tol):
    p = s.get("position_ned_m")
    return p is not None and math.dist(p, target) <= tol


def test_params_by_any_case_qgc_file_and_the_int32_mission_step(system, tmp_path):
    f = tmp_path / "vehicle.params"
    ok(gcs(system, "param", "save", str(f)))
    text = f.read_text()
    assert text.startswith("# Onboard parameters for Vehicle 1")
    assert "\n1\t1\tGF_ACTION\t2\t6\n" in text and "\tLND_DWELL\t" in text
    lines = [ln.split("\t") for ln in text.splitlines() if "\tLND_DWELL\t" in ln]
    assert len(lines) == 1 and lines[0][4] == "9"
    f.write_text(text.replace("\t".join(lines[0]), "1\t1\tLND_DWELL\t0.7\t9"))
    assert "1 changed" in ok(gcs(system, "param", "load", str(f)))
    assert "LND_DWELL = 0.7" in ok(gcs(system, "param", "get", "lnd_dwell"))
    # the mission step: GF_ACTION is INT32 (sent as REAL32 it was refused, and the echoed
    # old value taken as success); a refused value fails the mission with the reason
    m = tmp_path / "p.toml"
    m.write_text('[[step]]\ndo = "param"\nname = "GF_ACTION"\nvalue = 3\n'
                 '[[step]]\ndo = "param"\nname = "EHGO_EPS_T"\nvalue = 7\n')
    r = gcs(system, "mission", "run", str(m))
    assert r.returncode == 1 and "refused EHGO_EPS_T = 7" in r.stderr, r.stdout + r.stderr
    assert "out of range" in r.stderr and "step 2: param" in r.stdout
    assert "GF_ACTION = 3" in ok(gcs(system, "param", "get", "gf_action"))


def test_qgc_plan_upload_start_pause_download_clear(system, tmp_path):
    out = ok(gcs(system, "mission", "upload", str(PLAN), "--start"))
    assert "uploaded 4 mission items" in out and "1 polygon(s), 1 circle(s)" in out
    assert "1 rally point(s) ignored" in out and "start the mission: accepted" in out
    # the third item holds 30 s at (1, 1) 1.5 m up: pause there
    watch_until(system, lambda s: s.get("mode") == "AUTO.MISSION" and
                near(s, (1.0, 1.0, -1.5), 0.15))
    assert "pause the mission: accepted" in ok(gcs(system, "mission", "pause"))
    s = watch_until(system, lambda s: s.get("mode") == "AUTO.LOITER", 30)
    assert near(s, (1.0, 1.0, -1.5), 0.3)
    back = tmp_path / "back.plan"
    out = ok(gcs(system, "mission", "download", str(back)))
    assert "  2* NAV_WAYPOINT" in out and "4 mission items, current 2" in out
    a, b = read_plan(PLAN.read_text()), read_plan(back.read_text())
    assert [(i.command, i.frame) for i in a.items] == [(i.command, i.frame) for i in b.items]
    for x, y in zip(a.items, b.items):
        for u, v in zip(x.params, y.params):
            assert (math.isnan(u) and math.isnan(v)) or math.isclose(u, v, abs_tol=1e-7)
    assert len(b.polygons) == 1 and len(b.circles) == 1 and not b.circles[0].inclusion
    for u, v in zip(a.polygons[0].vertices_deg, b.polygons[0].vertices_deg):
        assert math.dist(u, v) < 2e-7
    ok(gcs(system, "mission", "clear"))
    r = gcs(system, "mission", "start")
    assert r.returncode == 1 and "no mission uploaded" in r.stderr, r.stdout + r.stderr


def test_fence_refuses_a_goto_outside_and_a_breach_runs_gf_action(system, tmp_path):
    r = gcs(system, "goto", "6", "0", "-1.5")
    assert r.returncode == 1 and "outside the geofence" in r.stderr, r.stdout + r.stderr
    out = ok(gcs(system, "fence", "download"))
    assert "polygon (inclusion)" in out and "circle (exclusion)" in out
    # a fence that leaves the drone (at 1, 1) outside: GF_ACTION = 3 (set above) returns
    f = tmp_path / "fence.toml"
    f.write_text("[[polygon]]\nned_m = [[2, 2], [2, 5], [5, 5], [5, 2]]\n")
    ok(gcs(system, "fence", "upload", str(f)))
    watch_until(system, lambda s: s.get("mode") != "AUTO.LOITER", 30)   # RTL, then its landing
    log = system.parent / "run" / "vehicle.log"
    t_end = time.monotonic() + 10
    while "mode AUTO.RTL: geofence breach" not in log.read_text():
        assert time.monotonic() < t_end, log.read_text()[-2000:]
        time.sleep(0.2)
    assert "failsafe: geofence breach at [1.0" in log.read_text()
    ok(gcs(system, "fence", "clear"))


def test_mavsdk_reads_our_plans_and_uploads_a_fence_we_download(system, tmp_path):
    """A second implementation of both formats: MAVSDK's QGroundControl plan importer
    reads what `gcs mission download` and `gcs fence download` write, and its Geofence
    plugin uploads a fence over MISSION_TYPE_FENCE that gcs downloads."""
    from mavsdk.plugins.geofence import Circle, FenceType, Geofence, GeofenceData, Point, Polygon
    from mavsdk.plugins.mission_raw import MissionRaw

    ports = json.loads(system.read_text())["ports"]
    with mavsdk_autopilot(ports["api"]) as (_m, vehicle):
        raw = MissionRaw(vehicle)
        ok(gcs(system, "mission", "upload", str(PLAN)))
        back = tmp_path / "back.plan"
        ok(gcs(system, "mission", "download", str(back)))
        imp = raw.import_qgroundcontrol_mission_from_string(back.read_text())
        assert [it.command for it in imp.mission_items] == [22, 16, 16, 21]
        assert [it.command for it in imp.geofence_items] == [5001] * 4 + [5004]
        home = (47.397742, 8.545594)
        square = [Point(home[0] + dn * 2e-5, home[1] + de * 3e-5) for dn, de in
                  ((-1, -1), (-1, 1), (1, 1), (1, -1))]
        Geofence(vehicle).upload_geofence(GeofenceData(
            [Polygon(square, FenceType.INCLUSION)],
            [Circle(Point(home[0] + 1e-5, home[1]), 0.8, FenceType.EXCLUSION)]))
        f = tmp_path / "fence.plan"
        out = ok(gcs(system, "fence", "download", str(f)))
        assert "1 polygon(s), 1 circle(s)" in out
        imp = raw.import_qgroundcontrol_mission_from_string(f.read_text())
        assert [it.command for it in imp.geofence_items] == [5001] * 4 + [5004]
        for it, p in zip(imp.geofence_items, square):
            assert abs(it.x - round(p.latitude_deg * 1e7)) <= 1
            assert abs(it.y - round(p.longitude_deg * 1e7)) <= 1
        ok(gcs(system, "fence", "clear"))
        ok(gcs(system, "mission", "clear"))
