"""Every config file loads; bad configs name the file and the key."""
import math
from dataclasses import replace
from pathlib import Path

import pytest

from sitl_vehicle.config import (DEFAULT_ATTITUDE_ESTIMATE, DEFAULT_MOCAP, DEFAULT_MOCAP_RATE_HZ,
                                 AttitudeEstimate, ConfigError, Glitch, MocapFaults, Window,
                                 load_drone_sitl, load_gains, load_guidance, load_rover_sitl,
                                 load_scenario, load_vehicle)

from conftest import ROOT

CONFIGS = ROOT / "configs"


@pytest.mark.parametrize("path", sorted((CONFIGS / "scenarios").glob("*.toml")),
                         ids=lambda p: p.name)
def test_every_scenario_loads(path):
    sc = load_scenario(path)
    assert sc.physics_hz % sc.control_hz == 0
    assert sc.ticks_per_control == sc.physics_hz // sc.control_hz


@pytest.mark.parametrize("path", sorted((CONFIGS / "gains").glob("*.toml")), ids=lambda p: p.name)
def test_every_gains_file_loads(path):
    g = load_gains(path)
    assert len(g.alpha4) == 4


def test_vehicle_and_guidance_load():
    v = load_vehicle(CONFIGS / "vehicle" / "hexrotor.toml")
    assert v.mass_kg == 1.824 and v.n_rotors == 6
    assert 400 < v.hover_speed_radps < 410
    load_guidance(CONFIGS / "guidance.toml")
    assert load_guidance(CONFIGS / "guidance_paper.toml").approach == "paper"


def test_paper_gains_are_table_2():
    g = load_gains(CONFIGS / "gains" / "paper.toml")
    assert g.beta == (5.0, 2.0) and g.gamma == (3.0, 1.8)
    assert g.alpha4 == (10.0, 6.75, 4.5, 2.0) and g.eps_rover == 0.02


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _scenario_with(tmp_path, old, new):
    src = (CONFIGS / "scenarios" / "hover.toml").read_text()
    assert old in src
    text = src.replace(old, new).replace('"../', f'"{CONFIGS}/')
    return _write(tmp_path, "bad.toml", text)


@pytest.mark.parametrize("old,new,key", [
    ("duration_s = 10.0", "duration_s = -1.0", "sim.duration_s"),
    ("duration_s = 10.0", 'duration_s = "ten"', "sim.duration_s"),
    ("duration_s = 10.0", "", "sim.duration_s"),
    ("duration_s = 10.0", "duration_s = 10.0\nduration_min = 3", "sim.duration_min"),
    ('kind = "hover"', 'kind = "loop"', "mission.kind"),
    ("airborne = true", "airborne = 1", "initial.airborne"),
    ("physics_hz = 1000", "physics_hz = 1050", "sim.physics_hz"),
    ("position_std_m = 1.0e-5", "position_std_m = nan", "mocap.position_std_m"),
    ('trajectory = "static"', 'trajectory = "warp"', "rover.trajectory"),
])
def test_bad_scenario_names_file_and_key(tmp_path, old, new, key):
    bad = _scenario_with(tmp_path, old, new)
    with pytest.raises(ConfigError) as e:
        load_scenario(bad)
    assert str(bad) in str(e.value) and key in str(e.value)


def test_bad_gains_and_vehicle_name_file_and_key(tmp_path):
    src = (CONFIGS / "gains" / "paper.toml").read_text()
    bad = _write(tmp_path, "g.toml", src.replace("eps_rover = 0.02", "eps_rover = 0"))
    with pytest.raises(ConfigError, match=r"g\.toml: key 'observer\.eps_rover'"):
        load_gains(bad)
    bad = _write(tmp_path, "g2.toml", src.replace("alpha3 = [10.0, 6.75, 4.5]",
                                                  "alpha3 = [1.0, 1.0, 5.0]"))
    with pytest.raises(ConfigError, match="not Hurwitz"):
        load_gains(bad)
    vsrc = (CONFIGS / "vehicle" / "hexrotor.toml").read_text()
    bad = _write(tmp_path, "v.toml", vsrc.replace("motor_speed_max_radps = 820.0",
                                                  "motor_speed_max_radps = 300.0"))
    with pytest.raises(ConfigError, match=r"v\.toml: key 'vehicle\.motor_speed_max_radps'"):
        load_vehicle(bad)
    bad = _write(tmp_path, "v2.toml", vsrc.replace("mass_kg = 1.824", "mass_kg = [1]"))
    with pytest.raises(ConfigError, match="vehicle.mass_kg"):
        load_vehicle(bad)


def test_overrides_are_validated_like_files():
    sc = load_scenario(CONFIGS / "scenarios" / "hover.toml",
                       ["gains.observer.eps_rover=0.1", "vehicle.mass_kg=2.0",
                        "mocap.position_std_m=1e-3", "rover.mocap.position_std_m=2e-3",
                        "attitude_estimate.noise_std_deg=0.3", "guidance.landing.rule=ramp"])
    assert sc.gains.eps_rover == 0.1 and sc.vehicle.mass_kg == 2.0
    assert sc.mocap.position_std_m == 1e-3 and sc.rover_mocap.position_std_m == 2e-3
    assert sc.attitude_estimate.noise_std_deg == 0.3 and sc.guidance.landing.rule == "ramp"
    with pytest.raises(ConfigError, match="eps_rover"):
        load_scenario(CONFIGS / "scenarios" / "hover.toml", ["gains.observer.eps_rover=-1"])
    with pytest.raises(ConfigError, match="unknown key 'gains.observer.nope'"):
        load_scenario(CONFIGS / "scenarios" / "hover.toml", ["gains.observer.nope=1"])
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        load_scenario(CONFIGS / "scenarios" / "hover.toml", ["noise"])


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(tmp_path / "nope.toml")
    bad = _write(tmp_path, "broken.toml", "[sim\nx=")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(bad)


def test_param_store_keeps_the_gains_files_alpha3(tmp_path):
    """The real-time vehicle's gains view (ParamStore.gains) uses the gains file's
    alpha3, not alpha4[:3]; EHGO_ALPHA1..4 are the rover block's alpha4."""
    from sitl_vehicle.config import VehicleSettings
    from sitl_vehicle.params import ParamStore
    src = (CONFIGS / "gains" / "paper.toml").read_text()
    old = "alpha3 = [10.0, 6.75, 4.5]"
    assert old in src
    g = load_gains(_write(tmp_path, "g.toml", src.replace(old, "alpha3 = [6.0, 11.0, 6.0]")))
    assert g.alpha3 == (6.0, 11.0, 6.0) and g.alpha4 == (10.0, 6.75, 4.5, 2.0)
    store = ParamStore(g, load_guidance(CONFIGS / "guidance.toml"), VehicleSettings())
    assert store.gains() == g
    store.set("EHGO_ALPHA1", 9.0)
    assert store.gains().alpha4 == (9.0, 6.75, 4.5, 2.0)
    assert store.gains().alpha3 == (6.0, 11.0, 6.0)


# --------------------------------------------------------------------------- scenario
# motion capture and attitude estimate: the processes' tables in scenario files
def _table_span(lines: list[str], header: str) -> tuple[int, int]:
    """The line range of table ``[header]``: its header line up to the next table."""
    start = next(i for i, ln in enumerate(lines) if ln.split("#")[0].strip() == f"[{header}]")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")),
               len(lines))
    return start, end


def _set_in_table(text: str, header: str, key: str, value: str | None) -> str:
    """``key = value`` in table ``[header]`` of a TOML text (None: the key removed)."""
    lines = text.splitlines()
    start, end = _table_span(lines, header)
    i = next(i for i in range(start, end) if lines[i].startswith(f"{key} ="))
    lines[i:i + 1] = [] if value is None else [f"{key} = {value}"]
    return "\n".join(lines) + "\n"


def _without_tables(text: str, *headers: str) -> str:
    lines = text.splitlines()
    for h in headers:
        start, end = _table_span(lines, h)
        del lines[start:end]
    return "\n".join(lines) + "\n"


def _hover(tmp_path, text=None, name="sc.toml") -> Path:
    if text is None:
        text = (CONFIGS / "scenarios" / "hover.toml").read_text()
    return _write(tmp_path, name, text.replace('"../', f'"{CONFIGS}/'))


def test_scenarios_carry_the_processes_mocap_model():
    """[noise] values went to [mocap], [rover.mocap] and [attitude_estimate]."""
    sc = load_scenario(CONFIGS / "scenarios" / "paper_sec5.toml")
    assert sc.mocap == MocapFaults(position_std_m=1e-5, attitude_std_deg=0.0)
    assert sc.rover_mocap == MocapFaults(position_std_m=1e-5, attitude_std_deg=0.0)
    assert sc.mocap_rate_hz == sc.rover_mocap_rate_hz == 100.0
    assert sc.attitude_estimate == AttitudeEstimate(0.2, (0.0, 0.0, 0.0), 0.05, (0.0, 0.0, 0.0))
    sc = load_scenario(CONFIGS / "scenarios" / "realistic_mocap.toml")
    assert sc.mocap.position_std_m == sc.rover_mocap.position_std_m == 1e-3
    assert sc.attitude_estimate.noise_std_deg == 0.5
    assert not hasattr(sc, "noise")


def test_scenario_mocap_faults_are_read_as_in_drone_toml(tmp_path):
    text = (CONFIGS / "scenarios" / "hover.toml").read_text()
    for key, value in [("latency_ms", "20.0"), ("jitter_ms", "5.0"), ("loss_fraction", "0.1"),
                       ("dropouts", '[{t_s = 2.0, duration_s = 0.5}, '
                                    '{t_s = 8.0, duration_s = "permanent"}]'),
                       ("freezes", "[{t_s = 3.0, duration_s = 1.0}]"),
                       ("glitches", "[{t_s = 4.0, offset_m = [0.5, 0.0, -0.1]}]"),
                       ("rate_hz", "50"), ("attitude_std_deg", "0.1")]:
        text = _set_in_table(text, "mocap", key, value)
    text = _set_in_table(text, "rover.mocap", "loss_fraction", "0.25")
    text = _set_in_table(text, "attitude_estimate", "bias_deg", "[0.1, -0.2, 0.3]")
    sc = load_scenario(_hover(tmp_path, text))
    assert sc.mocap == MocapFaults(
        position_std_m=1e-5, attitude_std_deg=0.1, latency_s=0.02, jitter_s=0.005,
        loss_fraction=0.1, dropouts=(Window(2.0, 0.5), Window(8.0, math.inf)),
        freezes=(Window(3.0, 1.0),), glitches=(Glitch(4.0, (0.5, 0.0, -0.1)),))
    assert sc.mocap_rate_hz == 50.0 and sc.rover_mocap_rate_hz == 100.0
    assert sc.rover_mocap.loss_fraction == 0.25 and sc.rover_mocap.dropouts == ()
    assert sc.attitude_estimate.bias_deg == (0.1, -0.2, 0.3)


def test_drone_tomls_tables_read_the_same_in_a_scenario(tmp_path):
    """One parser: drone.toml's [mocap] and [attitude_estimate], pasted into a scenario,
    give the scenario the drone's values."""
    drone_path = CONFIGS / "sitl" / "drone.toml"
    drone = load_drone_sitl(drone_path)
    dlines = drone_path.read_text().splitlines()
    lines = (CONFIGS / "scenarios" / "hover.toml").read_text().splitlines()
    for header in ("mocap", "attitude_estimate"):
        a, b = _table_span(dlines, header)
        start, end = _table_span(lines, header)
        lines[start:end] = dlines[a:b]
    sc = load_scenario(_hover(tmp_path, "\n".join(lines) + "\n"))
    assert sc.mocap == drone.mocap and sc.mocap_rate_hz == drone.mocap_rate_hz
    assert sc.attitude_estimate == drone.attitude_estimate
    assert isinstance(drone.attitude_estimate, AttitudeEstimate)


def test_missing_tables_take_drone_tomls_values(tmp_path):
    text = _without_tables((CONFIGS / "scenarios" / "hover.toml").read_text(),
                           "mocap", "rover.mocap", "attitude_estimate")
    sc = load_scenario(_hover(tmp_path, text))
    assert sc.mocap == sc.rover_mocap == DEFAULT_MOCAP
    assert sc.mocap_rate_hz == sc.rover_mocap_rate_hz == DEFAULT_MOCAP_RATE_HZ
    assert sc.attitude_estimate == DEFAULT_ATTITUDE_ESTIMATE
    # the defaults are drone.toml's (and rover.toml's) zero-fault tables
    drone = load_drone_sitl(CONFIGS / "sitl" / "drone.toml")
    rover = load_rover_sitl(CONFIGS / "sitl" / "rover.toml")
    assert drone.mocap == rover.mocap == DEFAULT_MOCAP
    assert drone.mocap_rate_hz == rover.mocap_rate_hz == DEFAULT_MOCAP_RATE_HZ
    assert drone.attitude_estimate == DEFAULT_ATTITUDE_ESTIMATE
    assert DEFAULT_MOCAP.latency_s == DEFAULT_MOCAP.jitter_s == DEFAULT_MOCAP.loss_fraction == 0
    assert not (DEFAULT_MOCAP.dropouts or DEFAULT_MOCAP.freezes or DEFAULT_MOCAP.glitches)


OLD_NOISE = """[noise]
position_std_m = 2.0e-5
attitude_std_deg = 0.3
attitude_bias_deg = [0.1, 0.0, -0.1]
rover_position_std_m = 4.0e-5
"""


def test_old_noise_table_says_what_to_write_instead(tmp_path):
    text = _without_tables((CONFIGS / "scenarios" / "hover.toml").read_text(),
                           "mocap", "rover.mocap", "attitude_estimate")
    old = _hover(tmp_path, text + "\n" + OLD_NOISE, "old.toml")
    with pytest.raises(ConfigError) as e:
        load_scenario(old)
    msg = str(e.value)
    assert msg.startswith(f"{old}: table [noise] is no longer read")
    for moved in ("noise.position_std_m goes to mocap.position_std_m",
                  "noise.rover_position_std_m goes to rover.mocap.position_std_m",
                  "noise.attitude_std_deg goes to attitude_estimate.noise_std_deg",
                  "noise.attitude_bias_deg to attitude_estimate.bias_deg"):
        assert moved in msg
    # what it says to write loads, with the old values where they belong
    suggested = msg.split("for this file write:\n\n", 1)[1]
    sc = load_scenario(_hover(tmp_path, text + "\n" + suggested, "new.toml"))
    assert sc.mocap == MocapFaults(position_std_m=2e-5, attitude_std_deg=0.0)
    assert sc.rover_mocap == MocapFaults(position_std_m=4e-5, attitude_std_deg=0.0)
    assert sc.mocap_rate_hz == sc.rover_mocap_rate_hz == sc.control_hz
    assert sc.attitude_estimate == replace(DEFAULT_ATTITUDE_ESTIMATE, noise_std_deg=0.3,
                                           bias_deg=(0.1, 0.0, -0.1))
    # [noise] next to the new tables is refused too
    both = _hover(tmp_path, (CONFIGS / "scenarios" / "hover.toml").read_text() + OLD_NOISE,
                  "both.toml")
    with pytest.raises(ConfigError, match=r"table \[noise\] is no longer read"):
        load_scenario(both)


@pytest.mark.parametrize("table,key,value,named", [
    ("mocap", "position_std_m", "nan", "mocap.position_std_m"),
    ("mocap", "position_std_m", "-1.0e-3", "mocap.position_std_m"),
    ("mocap", "rate_hz", "0", "mocap.rate_hz"),
    ("mocap", "latency_ms", '"ten"', "mocap.latency_ms"),
    ("mocap", "loss_fraction", "1.5", "mocap.loss_fraction"),
    ("mocap", "jitter_ms", None, "mocap.jitter_ms"),
    ("mocap", "rate_hz", "100\nrate = 5", "mocap.rate"),
    ("mocap", "dropouts", "[{t_s = -1.0, duration_s = 0.2}]", "mocap.dropouts[0].t_s"),
    ("mocap", "dropouts", "{t_s = 1.0, duration_s = 0.2}", "mocap.dropouts"),
    ("mocap", "freezes", '[{t_s = 1.0, duration_s = "forever"}]',
     "mocap.freezes[0].duration_s"),
    ("mocap", "glitches", "[{t_s = 1.0, offset_m = [0.5, 0.0]}]", "mocap.glitches[0].offset_m"),
    ("mocap", "glitches", "[{t_s = 1.0, offset_m = [0.5, 0, 0], size = 1}]",
     "mocap.glitches[0].size"),
    ("rover.mocap", "position_std_m", "2.0", "rover.mocap.position_std_m"),
    ("rover.mocap", "latency_ms", None, "rover.mocap.latency_ms"),
    ("attitude_estimate", "noise_std_deg", "25.0", "attitude_estimate.noise_std_deg"),
    ("attitude_estimate", "bias_deg", "[0.0, 0.0]", "attitude_estimate.bias_deg"),
])
def test_bad_mocap_values_name_file_and_key(tmp_path, table, key, value, named):
    text = _set_in_table((CONFIGS / "scenarios" / "hover.toml").read_text(), table, key, value)
    bad = _hover(tmp_path, text, "bad.toml")
    with pytest.raises(ConfigError) as e:
        load_scenario(bad)
    assert str(e.value).startswith(f"{bad}: ") and f"'{named}'" in str(e.value)


def test_config_is_a_leaf_of_the_package():
    """sitl_vehicle/config/ imports no other sitl_vehicle module (everyone imports it)."""
    import ast
    for path in sorted((ROOT / "sitl_vehicle" / "config").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                if name.split(".")[0] == "sitl_vehicle":
                    assert name.startswith("sitl_vehicle.config"), f"{path.name} imports {name}"


def test_bad_mocap_value_in_drone_toml_names_file_and_key(tmp_path):
    """The processes' files go through the same [mocap] parser."""
    text = _set_in_table((CONFIGS / "sitl" / "drone.toml").read_text(), "mocap",
                         "loss_fraction", "-0.1")
    bad = _hover(tmp_path, text, "drone.toml")
    with pytest.raises(ConfigError, match=r"drone\.toml: key 'mocap\.loss_fraction' = -0\.1"):
        load_drone_sitl(bad)
    text = _set_in_table((CONFIGS / "sitl" / "rover.toml").read_text(), "mocap", "rate_hz", None)
    bad = _hover(tmp_path, text, "rover.toml")
    with pytest.raises(ConfigError, match=r"rover\.toml: key 'mocap\.rate_hz' is missing"):
        load_rover_sitl(bad)
