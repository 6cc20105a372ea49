"""The vehicle's parameter store (sitl_vehicle/params.py), pure: names and indices,
ranges and kinds, the version counter, the files, and the configuration views the
vehicle takes its settings, guidance and gains from. Built from the real drone
configuration, as sitl_vehicle/processes/drone.py builds it."""
import math

import pytest

from sitl_vehicle.config import load_drone_sitl
from sitl_vehicle.params import BY_NAME, FLOAT, INT, SPECS, ParamError, ParamStore

from conftest import ROOT

CFG = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")


@pytest.fixture()
def ps():
    return ParamStore(CFG.gains, CFG.guidance, CFG.settings)


# ---------------------------------------------------------------- names and indices
def test_names_are_the_spec_order_and_unique(ps):
    assert len(ps.names) == 67
    assert ps.names == [s.name for s in SPECS]
    assert len(set(ps.names)) == len(ps.names)
    assert set(ps.values) == set(ps.names)
    assert ps.names[0:3] == ["EHGO_EPS_T", "EHGO_EPS_R", "EHGO_EPS_C"]
    assert ps.names[-5:] == ["COM_OBL_RC_ACT", "EHGO_EV_SYNC", "EHGO_EPS_AUTO", "COM_ENVELOPE",
                             "CTL_GAMMA_AUTO"]


def test_indices_are_stable_across_stores_and_changes(ps):
    # PARAM_VALUE carries param_index: a client's cache relies on it not moving
    fixed = {"EHGO_EPS_T": 0, "EHGO_ACT_MDL": 7, "LND_RULE": 35, "MIS_TAKEOFF_ALT": 40,
             "FS_GCS_ACT": 49, "GF_ACTION": 52, "FS_ROVER_TO": 60}
    other = ParamStore(CFG.gains, CFG.guidance, CFG.settings)
    other.set("MIS_TAKEOFF_ALT", 3.0)
    for name, i in fixed.items():
        assert ps.index(name) == i and other.index(name) == i, name
        assert ps.names[i] == name
    assert other.names == ps.names


def test_kinds_follow_the_specs():
    ints = sorted(s.name for s in SPECS if s.kind == INT)
    assert ints == ["COM_DLL_EXCEPT", "COM_ENVELOPE", "COM_OBL_RC_ACT", "CTL_GAMMA_AUTO", "EHGO_ACT_MDL",
                    "EHGO_EPS_AUTO", "EHGO_EV_SYNC",
                    "EHGO_LATE_FUSE", "FS_GCS_ACT",
                    "GF_ACTION", "LND_RULE", "SYS_FAILURE_EN"]
    assert all(s.kind in (INT, FLOAT) for s in SPECS)
    assert BY_NAME["MIS_TAKEOFF_ALT"].kind == FLOAT == "REAL32" and INT == "INT32"


# ---------------------------------------------------------------- defaults
def test_defaults_come_from_the_configuration(ps):
    assert ps.get("MIS_TAKEOFF_ALT") == 1.5
    assert ps.get("MPC_LAND_SPEED") == 0.5
    assert ps.get("COM_DISARM_LAND") == 1.0
    assert ps.get("FS_MOCAP_TO") == 0.2
    assert ps.get("FS_GCS_ACT") == 1            # hold
    assert ps.get("GF_ACTION") == 2             # land
    assert ps.get("LND_RULE") == 0              # shaped
    assert ps.get("EHGO_ALPHA4") == 2.0
    assert ps.get("GF_Z_MIN") == -30.0 and ps.get("GF_Z_MAX") == 1.0
    assert ps.get("EHGO_EV_DELAY") == 0.0       # ms: failsafe.mocap_delay_ms = 0
    assert ps.version == 0


def test_views_of_the_defaults_equal_the_configuration(ps):
    assert ps.settings() == CFG.settings
    assert ps.guidance() == CFG.guidance
    assert ps.gains() == CFG.gains


# ---------------------------------------------------------------- set
def test_set_within_bounds_returns_and_stores_the_value(ps):
    assert ps.set("MIS_TAKEOFF_ALT", 2.5) == 2.5
    assert ps.get("MIS_TAKEOFF_ALT") == 2.5
    # the bounds themselves are allowed
    assert ps.set("MIS_TAKEOFF_ALT", 0.2) == 0.2
    assert ps.set("MIS_TAKEOFF_ALT", 100.0) == 100.0
    assert ps.set("FS_GCS_ACT", 3) == 3 and ps.set("FS_GCS_ACT", 0) == 0


@pytest.mark.parametrize("name,value", [("MIS_TAKEOFF_ALT", 0.19), ("MIS_TAKEOFF_ALT", 100.01),
                                        ("FS_GCS_ACT", 4), ("FS_GCS_ACT", -1),
                                        ("LND_RULE", 4), ("FS_MOCAP_TO", 0.0),
                                        ("EHGO_EV_DELAY", 150.5)])
def test_set_outside_bounds_raises_and_keeps_the_old_value(ps, name, value):
    old = ps.get(name)
    with pytest.raises(ParamError, match="out of range"):
        ps.set(name, value)
    assert ps.get(name) == old
    assert ps.version == 0


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, "1.5", None])
def test_set_rejects_non_finite_and_non_numbers(ps, value):
    with pytest.raises(ParamError, match="not a finite number"):
        ps.set("MIS_TAKEOFF_ALT", value)
    assert ps.get("MIS_TAKEOFF_ALT") == 1.5 and ps.version == 0


def test_int_parameters_take_whole_numbers_only_and_are_stored_as_int(ps):
    assert ps.set("FS_GCS_ACT", 2.0) == 2
    assert type(ps.get("FS_GCS_ACT")) is int
    with pytest.raises(ParamError, match="not an integer"):
        ps.set("FS_GCS_ACT", 2.5)
    assert ps.get("FS_GCS_ACT") == 2


def test_real_parameters_are_stored_as_float(ps):
    assert ps.set("MIS_TAKEOFF_ALT", 3) == 3.0
    assert type(ps.get("MIS_TAKEOFF_ALT")) is float


def test_version_counts_accepted_changes_only(ps):
    assert ps.version == 0
    ps.set("MIS_TAKEOFF_ALT", 2.0)
    assert ps.version == 1
    ps.set("MIS_TAKEOFF_ALT", 2.0)          # the same value again is still a set
    assert ps.version == 2
    with pytest.raises(ParamError):
        ps.set("MIS_TAKEOFF_ALT", 500.0)
    with pytest.raises(ParamError):
        ps.set("NO_SUCH_PARAM", 1.0)
    assert ps.version == 2
    ps.set("FS_GCS_ACT", 3)
    assert ps.version == 3


def test_cross_checks_reject_inconsistent_sets(ps):
    with pytest.raises(ParamError, match="GF_X_MIN must be below GF_X_MAX"):
        ps.set("GF_X_MIN", 50.0)            # equal to the max
    with pytest.raises(ParamError, match="GF_Z_MIN must be below GF_Z_MAX"):
        ps.set("GF_Z_MAX", -40.0)
    with pytest.raises(ParamError, match="LND_PAUSE_R must be at least LND_RADIUS"):
        ps.set("LND_RADIUS", 0.1)            # the pause radius is 0.08
    with pytest.raises(ParamError, match="Hurwitz"):
        ps.set("EHGO_ALPHA3", 100.0)         # s^3 + 10 s^2 + 6.75 s + 100: unstable
    assert (ps.get("GF_X_MIN"), ps.get("GF_Z_MAX"), ps.get("LND_RADIUS"),
            ps.get("EHGO_ALPHA3")) == (-50.0, 1.0, 0.04, 4.5)
    assert ps.version == 0


def test_unknown_names_are_param_errors(ps):
    with pytest.raises(ParamError, match="unknown parameter 'NOPE'"):
        ps.get("NOPE")
    with pytest.raises(ParamError, match="unknown parameter 'NOPE'"):
        ps.set("NOPE", 1.0)
    with pytest.raises(ParamError):
        ps.get("mis_takeoff_alt")            # names are case-sensitive
    with pytest.raises(ValueError):
        ps.index("NOPE")
    assert "NOPE" not in ps.values


# ---------------------------------------------------------------- views
def test_settings_reflect_set_values(ps):
    ps.set("MIS_TAKEOFF_ALT", 2.5)
    ps.set("COM_DISARM_LAND", 3.0)
    ps.set("FS_GCS_ACT", 3)
    ps.set("GF_ACTION", 0)
    ps.set("GF_Z_MIN", -12.0)
    ps.set("GF_Y_MAX", 7.0)
    ps.set("EHGO_EV_DELAY", 50.0)
    ps.set("COM_DLL_EXCEPT", 1)
    ps.set("SYS_FAILURE_EN", 1)
    ps.set("EHGO_LATE_FUSE", 0)
    ps.set("FS_ROVER_TO", 0.7)
    s = ps.settings()
    assert s.takeoff_alt_m == 2.5 and s.disarm_land_s == 3.0
    assert s.gcs_action == "rtl" and s.fence_action == "none"
    assert s.fence_min_ned_m == (-50.0, -50.0, -12.0)
    assert s.fence_max_ned_m == (50.0, 7.0, 1.0)
    assert s.mocap_delay_s == pytest.approx(0.05)
    assert s.gcs_except_mission is True and s.failure_injection is True
    assert s.late_fusion is False and s.rover_timeout_s == 0.7
    # what was not set is the configuration's
    assert s.land_speed_mps == 0.5 and s.mocap_hold_s == 2.0


@pytest.mark.parametrize("code,action", [(0, "none"), (1, "hold"), (2, "land"), (3, "rtl")])
def test_failsafe_action_codes(ps, code, action):
    ps.set("FS_GCS_ACT", code)
    ps.set("GF_ACTION", code)
    assert ps.settings().gcs_action == action and ps.settings().fence_action == action


def test_guidance_reflects_set_values(ps):
    ps.set("REF_VXY_MAX", 1.2)
    ps.set("REF_VZ_MAX", 0.7)
    ps.set("REF_BW", 3.0)
    ps.set("LND_RULE", 1)
    ps.set("LND_Z_OFF", 2.0)
    ps.set("LND_DWELL", 0.5)
    g = ps.guidance()
    assert g.max_speed_mps == (1.2, 1.2, 0.7)
    assert g.bandwidth_radps == 3.0
    assert g.landing.rule == "ramp" and g.landing.z_offset_m == 2.0
    assert g.landing.dwell_s == 0.5
    assert g.max_accel_mps2 == 2.0 and g.landing.handoff_radius_m == 0.04
    ps.set("LND_RULE", 2)
    assert ps.guidance().landing.rule == "paper_step"


def test_gains_reflect_set_values(ps):
    ps.set("CTL_BETA1", 20.0)
    ps.set("CTL_GAMMA2", 2.5)
    ps.set("EHGO_ALPHA1", 12.0)
    ps.set("EHGO_ACT_MDL", 0)
    ps.set("SAT_PC1", 150.0)
    ps.set("CTL_TILT_MAX", 30.0)
    g = ps.gains()
    assert g.beta == (20.0, 8.0) and g.gamma == (3.0, 2.5)
    # EHGO_ALPHA1..4 are the rover block's alpha4; alpha3 stays the gains file's
    assert g.alpha3 == (10.0, 6.75, 4.5) and g.alpha4 == (12.0, 6.75, 4.5, 2.0)
    assert g.actuator_model is False
    assert g.saturation.pc1_m == 150.0 and g.saturation.rho1_m == 30.0
    assert g.max_tilt_deg == 30.0
    assert g.observer_rate_hz == CFG.gains.observer_rate_hz      # not a parameter: kept


def test_views_do_not_change_the_configuration(ps):
    ps.set("MIS_TAKEOFF_ALT", 4.0)
    ps.set("REF_VXY_MAX", 1.0)
    ps.set("CTL_BETA1", 20.0)
    assert CFG.settings.takeoff_alt_m == 1.5
    assert CFG.guidance.max_speed_mps[0] == 2.5
    assert CFG.gains.beta[0] == 16.0


# ---------------------------------------------------------------- files
def test_save_writes_one_tab_separated_line_per_parameter(ps, tmp_path):
    f = tmp_path / "params.txt"
    ps.save(f)
    lines = f.read_text().splitlines()
    assert lines[0].startswith("#")
    rows = [ln.split("\t") for ln in lines[1:]]
    assert [r[0] for r in rows] == ps.names
    assert rows[ps.index("MIS_TAKEOFF_ALT")] == ["MIS_TAKEOFF_ALT", "1.5", "REAL32"]
    assert rows[ps.index("FS_GCS_ACT")] == ["FS_GCS_ACT", "1", "INT32"]


def test_save_load_round_trip(ps, tmp_path):
    ps.set("MIS_TAKEOFF_ALT", 2.25)
    ps.set("FS_GCS_ACT", 3)
    ps.set("EHGO_TAU_M", 0.0612345678901)
    ps.set("GF_X_MIN", -20.0)
    f = tmp_path / "params.txt"
    ps.save(f)
    fresh = ParamStore(CFG.gains, CFG.guidance, CFG.settings)
    changed = fresh.load(f)
    assert changed == ["EHGO_TAU_M", "MIS_TAKEOFF_ALT", "FS_GCS_ACT", "GF_X_MIN"]  # file order
    assert fresh.values == ps.values
    assert type(fresh.get("FS_GCS_ACT")) is int
    assert fresh.version == 1
    assert fresh.settings() == ps.settings() and fresh.gains() == ps.gains()


def test_load_accepts_whitespace_and_comments(ps, tmp_path):
    f = tmp_path / "p.txt"
    f.write_text("# a comment\n\nMIS_TAKEOFF_ALT 3.0\n  LND_RULE\t2\tINT32\n")
    assert ps.load(f) == ["MIS_TAKEOFF_ALT", "LND_RULE"]
    assert ps.get("MIS_TAKEOFF_ALT") == 3.0 and ps.get("LND_RULE") == 2


@pytest.mark.parametrize("body,match", [
    ("MIS_TAKEOFF_ALT\t2.0\nNOPE\t1.0\n", r":2: unknown parameter 'NOPE'"),
    ("MIS_TAKEOFF_ALT\t2.0\nFS_GCS_ACT\t7\n", r":2: FS_GCS_ACT: 7 out of range"),
    ("MIS_TAKEOFF_ALT\t2.0\nLND_RULE\tone\n", r":2: 'one' is not a number"),
    ("MIS_TAKEOFF_ALT\t2.0\nLND_RULE\n", r":2: expected NAME VALUE"),
])
def test_a_bad_line_fails_the_whole_load_and_changes_nothing(ps, tmp_path, body, match):
    f = tmp_path / "bad.txt"
    f.write_text(body)
    with pytest.raises(ParamError, match=match):
        ps.load(f)
    assert ps.get("MIS_TAKEOFF_ALT") == 1.5          # the good first line was not kept
    assert ps.version == 0


@pytest.mark.parametrize("moves", [
    (("GF_X_MAX", 70.0), ("GF_X_MIN", 60.0)),          # the fence box moved north
    (("LND_PAUSE_R", 0.6), ("LND_RADIUS", 0.5)),       # both landing radii raised
])
def test_save_load_round_trip_of_moved_cross_checked_pairs(ps, tmp_path, moves):
    for name, value in moves:
        ps.set(name, value)                            # each set is valid in this order
    f = tmp_path / "params.txt"
    ps.save(f)
    fresh = ParamStore(CFG.gains, CFG.guidance, CFG.settings)
    fresh.load(f)
    assert fresh.values == ps.values
