"""The ground station's files, without a vehicle: mission TOML validation
(gcs/files/mission_check.py: every bad or missing key named by its step before anything
flies), QGroundControl's parameter file (gcs/files/paramfile.py), the fence TOML
(gcs/commands/fence.py), and the exit codes of bad input."""
import subprocess
import sys
import tomllib

import pytest

from gcs.common import CliError
from gcs.commands.fence import fence_from_toml
from gcs.commands.mission import load_mission
from gcs.files.mission_check import check_mission
from gcs.files.paramfile import ParamFileError, format_qgc, parse_param_file
from gcs.commands.rover import PATHS

from conftest import ROOT


@pytest.mark.parametrize("path", sorted((ROOT / "configs" / "missions").glob("*.toml")))
def test_the_shipped_missions_are_valid(path):
    assert check_mission(tomllib.loads(path.read_text()), tuple(PATHS)) == []


@pytest.mark.parametrize("toml,why", [
    ('[[step]]\ndo = "rover_path"\nname = "spiral"', "step 1 (rover_path): 'name' = 'spiral' "
                                                     "must be one of"),
    ('[[step]]\ndo = "wait"\nuntil = "time"', "step 1 (wait until time): missing key 'value'"),
    ('[[step]]\ndo = "wait"', "step 1 (wait): 'until' must be one of"),
    ('[[step]]\ndo = "arm"\n[[step]]\ndo = "goto"', "step 2 (goto): missing key 'ned_m'"),
    ('[[step]]\ndo = "goto"\nned_m = [1, 2]', "'ned_m' = [1, 2] must be [x, y, z]"),
    ('[[step]]\ndo = "param"\nname = "GF_ACTION"\nvalue = "hold"', "'value' = 'hold' must be a number"),
    ('[[step]]\ndo = "takeoff"\nalt = 2', "step 1 (takeoff): unknown key 'alt'"),
    ('[[step]]\ndo = "wait"\nuntil = "mode"\nvalue = "LOITER"', "'value' = 'LOITER' must be one of"),
    ('[[check]]\nkind = "landed_on_rover_within_m"', "check 1 (landed_on_rover_within_m): "
                                                     "missing key 'value'"),
    ('[[item]]\nkind = "waypoint"', "item 1 (waypoint): missing key 'ned_m'"),
    ('timeout = 5', "unknown top-level key 'timeout'"),
    ('step = 3', "'step' must be an array of tables")])
def test_bad_mission_keys_are_named(toml, why):
    errs = check_mission(tomllib.loads(toml), tuple(PATHS))
    assert any(why in e for e in errs), errs


def test_every_problem_is_listed_before_anything_flies(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('[[step]]\ndo = "takeoff"\n[[step]]\ndo = "wait"\nuntil = "time"\n'
                 '[[step]]\ndo = "rover_path"\nname = "nope"\n')
    with pytest.raises(CliError) as e:
        load_mission(str(f))
    text = str(e.value)
    assert "step 2 (wait until time): missing key 'value'" in text and "step 3 (rover_path)" in text
    # the command line: exit 1 with both, no traceback, and no vehicle contacted
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "--session", str(tmp_path / "no.json"),
                        "mission", "run", str(f)], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "missing key 'value'" in r.stderr and "Traceback" not in r.stderr
    assert "gcs up" not in r.stderr                        # failed before looking for one


def test_qgc_param_file_round_trip():
    rows = [("LND_DWELL", 0.20000000298023224, 9), ("LND_RULE", 1, 6), ("EHGO_EPS_T", 0.02, 9)]
    text = format_qgc(rows, 1, 1)
    assert text.startswith("# Onboard parameters for Vehicle 1\n")
    assert "1\t1\tLND_DWELL\t0.200000002980232239\t9\n" in text
    assert "1\t1\tLND_RULE\t1\t6\n" in text
    back = parse_param_file(text)
    assert [(n, float(v), t) for n, v, t in back] == [(n, float(v), t) for n, v, t in rows]


def test_old_param_format_still_reads_and_bad_lines_are_named():
    assert parse_param_file("# x\nLND_DWELL\t0.2\n\nLND_RULE 1\n") == \
        [("LND_DWELL", "0.2", None), ("LND_RULE", "1", None)]
    for text, why in [("1\t1\tA\tabc\t9", "line 1: value 'abc' is not a number"),
                      ("1\t1\tA\t1\t99", "type 99"), ("A 1 2", "line 1: expected"),
                      ("A\tnan", "not a finite number"),
                      ("1\t1\tA\t1\t9\nB\t2", "mixes QGroundControl lines")]:
        with pytest.raises(ParamFileError, match=why):
            parse_param_file(text, "p.params")


def _deg(n, e):
    return 47.0 + n * 1e-5, 8.0 + e * 1e-5


def test_fence_toml():
    d = tomllib.loads('[[polygon]]\nned_m = [[-4, -4], [-4, 4], [4, 4]]\n'
                      '[[circle]]\ninclusion = false\ncenter_lat_lon_deg = [47.1, 8.1]\n'
                      'radius_m = 0.5\n')
    p = fence_from_toml(d, "f.toml", _deg)
    assert p.polygons[0].inclusion and p.polygons[0].vertices_deg[1] == _deg(-4, 4)
    assert p.circles[0].center_deg == (47.1, 8.1) and not p.circles[0].inclusion
    for toml, why in [('[[polygon]]\nned_m = [[0, 0], [1, 1]]', "polygon 1: 'ned_m': expected at"),
                      ('[[circle]]\ncenter_ned_m = [0, 0]', "circle 1: 'radius_m' must be"),
                      ('[[circle]]\nradius_m = 1', "give one of 'center_ned_m'"),
                      ('[[polygon]]\nned = 1', "polygon 1: unknown key 'ned'"),
                      ('[[square]]\nx = 1', "unknown key 'square'"), ('', "no [[polygon]]")]:
        with pytest.raises(CliError) as e:
            fence_from_toml(tomllib.loads(toml), "f.toml", _deg)
        assert why in str(e.value)


@pytest.mark.parametrize("argv,code,why", [
    (["param", "set", "LND_DWELL", "abc"], 2, "'abc' is not a number"),
    (["param", "set", "LND_DWELL", "inf"], 2, "not a finite number"),
    (["param", "load", "BAD"], 2, "line 1: expected")])
def test_bad_param_input_exits_2_before_the_link(tmp_path, argv, code, why):
    if argv[1] == "load":
        (tmp_path / "BAD").write_text("1 2 3\n")
        argv = argv[:2] + [str(tmp_path / "BAD")]
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "--session", str(tmp_path / "no.json"),
                        *argv], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == code and why in r.stderr and "Traceback" not in r.stderr
