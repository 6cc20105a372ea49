"""Every config file loads; bad configs name the file and the key."""
from pathlib import Path

import pytest

from sitl_vehicle.config import (ConfigError, load_gains, load_guidance, load_scenario,
                                 load_vehicle)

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
