"""TOML configuration loaded into frozen dataclasses.

A leaf of the package: nothing here imports another ``sitl_vehicle`` module, so every
module can import its configuration types from here. The modules:

* ``tables``: :class:`ConfigError`, the validating table reader, TOML reading and
  ``--set`` overrides;
* ``model``: the vehicle, gains and guidance (landing) files;
* ``world``: the rover path, disturbances and the motion-capture model;
* ``scenario``: lockstep scenario files (``configs/scenarios/``);
* ``sitl``: the drone, rover and bridge processes' files (``configs/sitl/``) and the
  vehicle settings, failsafe action names and signing key they carry.

Every key is required; an unknown, missing, mistyped or out-of-range key raises
:class:`ConfigError`, whose message names the file and the key.
"""
from sitl_vehicle.config.model import (LANDING_RULES, GainParams, GuidanceParams, LandingParams,
                                       SaturationBounds, VehicleParams, load_gains,
                                       load_guidance, load_vehicle)
from sitl_vehicle.config.scenario import MISSION_KINDS, Scenario, load_scenario, with_gains
from sitl_vehicle.config.sitl import (FS_ACTION_NAMES, RATE_KEYS, ROVER_MODES, DroneSitlConfig,
                                      Origin, RoverSitlConfig, VehicleSettings, ZenohEndpoints,
                                      load_bridge_sitl, load_drone_sitl, load_rover_sitl,
                                      parse_key)
from sitl_vehicle.config.tables import CONFIG_DIR, ConfigError, read_toml
from sitl_vehicle.config.world import (DEFAULT_ATTITUDE_ESTIMATE, DEFAULT_MOCAP,
                                       DEFAULT_MOCAP_RATE_HZ, ROVER_TRAJECTORIES,
                                       AttitudeEstimate, DisturbanceParams, Glitch, Gust,
                                       MocapFaults, RoverParams, Window)

__all__ = [
    "AttitudeEstimate", "CONFIG_DIR", "ConfigError", "DEFAULT_ATTITUDE_ESTIMATE",
    "DEFAULT_MOCAP", "DEFAULT_MOCAP_RATE_HZ", "DisturbanceParams", "DroneSitlConfig",
    "FS_ACTION_NAMES", "GainParams", "Glitch", "GuidanceParams", "Gust", "LANDING_RULES",
    "LandingParams", "load_bridge_sitl", "load_drone_sitl", "load_gains", "load_guidance",
    "load_rover_sitl", "load_scenario", "load_vehicle", "MISSION_KINDS", "MocapFaults",
    "Origin", "parse_key", "RATE_KEYS", "read_toml", "ROVER_MODES", "ROVER_TRAJECTORIES",
    "RoverParams", "RoverSitlConfig", "SaturationBounds", "Scenario", "VehicleParams",
    "VehicleSettings", "Window", "with_gains", "ZenohEndpoints",
]
