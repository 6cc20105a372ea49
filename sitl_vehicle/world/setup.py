"""One world description for both runners: the WorldSetup and CoreSetup of a scenario
file (the lockstep runner, and ``sitl-vehicle drone --scenario``) or of the drone
process's own config (configs/sitl/drone.toml)."""
from __future__ import annotations

import dataclasses

from sitl_vehicle.config import ConfigError, Scenario, VehicleSettings
from sitl_vehicle.core.flight_core import CoreSetup
from sitl_vehicle.params import ParamError, ParamStore
from sitl_vehicle.world.world import SensorModel, WorldSetup


def sensors(att) -> SensorModel:
    """The [attitude_estimate] table as the world's sensor model."""
    return SensorModel(att.noise_std_deg, tuple(att.bias_deg), att.accel_noise_std_mps2,
                       tuple(att.accel_bias_mps2))


def world_from_scenario(sc: Scenario) -> WorldSetup:
    return WorldSetup(
        vehicle=sc.vehicle, disturbance=sc.disturbance, platform_z_m=sc.rover.platform_z_m,
        platform_half_size_m=sc.rover.platform_half_size_m,
        initial_position_ned_m=tuple(sc.initial_position_ned_m),
        initial_euler_deg=tuple(sc.initial_euler_deg), airborne=sc.airborne,
        mocap=sc.mocap, mocap_rate_hz=sc.mocap_rate_hz, sensors=sensors(sc.attitude_estimate),
        control_hz=sc.control_hz, physics_hz=sc.physics_hz)


def world_from_sitl(cfg) -> WorldSetup:
    """The drone process's world from configs/sitl/drone.toml (the rover's platform
    height comes from the rover's truth on zenoh)."""
    return WorldSetup(
        vehicle=cfg.vehicle, disturbance=cfg.disturbance, platform_z_m=0.0,
        platform_half_size_m=cfg.platform_half_size_m,
        initial_position_ned_m=tuple(cfg.initial_position_ned_m), initial_euler_deg=(0, 0, 0),
        airborne=cfg.initial_position_ned_m[2] < -1e-6, mocap=cfg.mocap,
        mocap_rate_hz=cfg.mocap_rate_hz, sensors=sensors(cfg.attitude_estimate),
        control_hz=cfg.control_hz, physics_hz=cfg.physics_hz)


def sitl_with_scenario(cfg, sc: Scenario):
    """The drone process's config in a scenario's world: its vehicle, gains, guidance,
    disturbances, motion capture and attitude estimate (ports, rates and failsafes stay
    the process's)."""
    return dataclasses.replace(
        cfg, vehicle=sc.vehicle, gains=sc.gains, guidance=sc.guidance,
        disturbance=sc.disturbance, initial_position_ned_m=tuple(sc.initial_position_ned_m),
        platform_half_size_m=sc.rover.platform_half_size_m, mocap=sc.mocap,
        mocap_rate_hz=sc.mocap_rate_hz, attitude_estimate=sc.attitude_estimate,
        control_hz=sc.control_hz, physics_hz=sc.physics_hz,
        mocap_out=with_mocap_format(cfg.mocap_out, sc))


def with_mocap_format(src, sc: Scenario):
    """A process's [mocap_out] with the scenario's [mocap_out] format and layout."""
    if sc.mocap_format is None:
        return src
    return dataclasses.replace(src, format=sc.mocap_format[0], layout=sc.mocap_format[1])


def core_setup(vehicle, params: ParamStore, control_hz: int, world: WorldSetup) -> CoreSetup:
    return CoreSetup(vehicle=vehicle, param_values=dict(params.values), control_hz=control_hz,
                     initial_position_ned_m=tuple(world.initial_position_ned_m),
                     airborne=world.airborne)


def make_params(sc: Scenario) -> ParamStore:
    """The vehicle's parameters in a scenario: its gains and guidance, PX4's defaults
    for the rest, then the scenario's [params] table (names as over MAVLink)."""
    params = ParamStore(sc.gains, sc.guidance, VehicleSettings())
    apply_scenario_params(params, sc)
    return params


def apply_scenario_params(params: ParamStore, sc: Scenario) -> None:
    """The scenario's [params] into a parameter store; a bad name or value is a
    ConfigError naming the file and the key."""
    for name, value in sc.params:
        try:
            params.set(name, value)
        except (ParamError, KeyError) as e:
            raise ConfigError(f"{sc.file}: key 'params.{name}' {e}") from None
