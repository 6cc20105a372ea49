"""A lockstep scenario file (``configs/scenarios/``) and the vehicle, gains and
guidance files it names by paths relative to itself. ``overrides`` (``"section.key=value"``
strings, as given to ``--set``) are applied to the merged tables before validation, so
a bad override is reported like a bad file entry."""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sitl_vehicle.config.model import (GainParams, GuidanceParams, VehicleParams, _gains,
                                       _guidance, _vehicle)
from sitl_vehicle.config.tables import ConfigError, _Table, _apply_overrides, _read_toml
from sitl_vehicle.config.world import DisturbanceParams, RoverParams, _disturbance, _rover

MISSION_KINDS = ("land_on_rover", "hover")


@dataclass(frozen=True)
class NoiseParams:
    position_std_m: float
    attitude_std_deg: float
    attitude_bias_deg: tuple[float, float, float]
    rover_position_std_m: float


@dataclass(frozen=True)
class Scenario:
    name: str
    file: str
    vehicle: VehicleParams
    gains: GainParams
    guidance: GuidanceParams
    physics_hz: int
    control_hz: int
    duration_s: float
    initial_position_ned_m: tuple[float, float, float]
    initial_euler_deg: tuple[float, float, float]
    airborne: bool
    mission_kind: str
    hover_s: float
    rover: RoverParams
    disturbance: DisturbanceParams
    noise: NoiseParams

    @property
    def ticks_per_control(self) -> int:
        return self.physics_hz // self.control_hz


def _noise(t: _Table) -> NoiseParams:
    n = NoiseParams(
        position_std_m=t.num("position_std_m", 0.0, 1.0),
        attitude_std_deg=t.num("attitude_std_deg", 0.0, 20.0),
        attitude_bias_deg=t.vec("attitude_bias_deg", 3, -20.0, 20.0),
        rover_position_std_m=t.num("rover_position_std_m", 0.0, 1.0),
    )
    t.done()
    return n


def load_scenario(path: str | Path, overrides: list[str] | None = None,
                  files: dict[str, str | Path] | None = None) -> Scenario:
    """Load a scenario and the files it names; ``overrides`` as for ``--set``;
    ``files`` replaces the vehicle, gains or guidance file the scenario names."""
    path = Path(path)
    raw = _read_toml(path)
    f = str(path)
    top = _Table(raw, f, "")
    refs = {k: path.parent / top.string(k) for k in ("vehicle", "gains", "guidance")}
    for k, v in (files or {}).items():
        if k not in refs:
            raise ConfigError(f"unknown file kind {k!r} (vehicle, gains, guidance)")
        if v is not None:
            refs[k] = Path(v)
    tables = {"scenario": raw, **{k: _read_toml(p) for k, p in refs.items()}}
    if overrides:
        _apply_overrides(tables, overrides)
    vehicle = _vehicle(_Table(tables["vehicle"], str(refs["vehicle"]), ""))
    gains = _gains(_Table(tables["gains"], str(refs["gains"]), ""))
    guidance = _guidance(_Table(tables["guidance"], str(refs["guidance"]), ""))
    sim, ini, mis = top.table("sim"), top.table("initial"), top.table("mission")
    sc = Scenario(
        name=path.stem, file=f, vehicle=vehicle, gains=gains, guidance=guidance,
        physics_hz=sim.integer("physics_hz", 100, 20000),
        control_hz=sim.integer("control_hz", 10, 2000),
        duration_s=sim.num("duration_s", 0.0, 3600.0, lo_open=True),
        initial_position_ned_m=ini.vec("position_ned_m", 3, -1e4, 1e4),
        initial_euler_deg=ini.vec("euler_deg", 3, -80.0, 80.0),
        airborne=ini.boolean("airborne"),
        mission_kind=mis.string("kind", MISSION_KINDS),
        hover_s=mis.num("hover_s", 0.0, 3600.0),
        rover=_rover(top.table("rover")),
        disturbance=_disturbance(top.table("disturbance")),
        noise=_noise(top.table("noise")),
    )
    for tab in (sim, ini, mis):
        tab.done()
    top.done()
    if sc.physics_hz % sc.control_hz:
        raise ConfigError(f"{f}: key 'sim.physics_hz' = {sc.physics_hz} must be a multiple "
                          f"of sim.control_hz = {sc.control_hz}")
    if gains.observer_rate_hz != sc.control_hz:
        raise ConfigError(f"{refs['gains']}: key 'observer.rate_hz' = "
                          f"{gains.observer_rate_hz} must equal sim.control_hz = "
                          f"{sc.control_hz} of {f}")
    if sc.initial_position_ned_m[2] > 0.0:
        raise ConfigError(f"{f}: key 'initial.position_ned_m' has z > 0: below the ground "
                          "(NED, z down)")
    if not sc.airborne and sc.initial_position_ned_m[2] != 0.0:
        raise ConfigError(f"{f}: key 'initial.position_ned_m' must have z = 0 when "
                          "initial.airborne is false")
    return sc


def with_gains(sc: Scenario, **changes: Any) -> Scenario:
    """A copy of the scenario with some gain fields replaced (for sweeps and tests)."""
    return replace(sc, gains=replace(sc.gains, **changes))
