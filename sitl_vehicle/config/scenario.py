"""A lockstep scenario file (``configs/scenarios/``) and the vehicle, gains and
guidance files it names by paths relative to itself. ``overrides`` (``"section.key=value"``
strings, as given to ``--set``) are applied to the merged tables before validation, so
a bad override is reported like a bad file entry.

The motion-capture model is the processes' one: ``[mocap]`` (the drone) and
``[rover.mocap]`` (the rover) have the keys of ``configs/sitl/drone.toml``'s
``[mocap]``, ``[attitude_estimate]`` those of its ``[attitude_estimate]``, read by the
same parsers. A table left out takes drone.toml's values (``DEFAULT_*`` in world.py).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sitl_vehicle.config.model import GainParams, GuidanceParams, VehicleParams, _load_refs
from sitl_vehicle.config.ros2 import FORMATS, LAYOUTS
from sitl_vehicle.config.tables import ConfigError, read_toml, _Table
from sitl_vehicle.config.world import (DEFAULT_ATTITUDE_ESTIMATE, DEFAULT_MOCAP,
                                       DEFAULT_MOCAP_RATE_HZ, AttitudeEstimate,
                                       DisturbanceParams, MocapFaults, RoverParams,
                                       _attitude_estimate, _disturbance, _mocap, _rover)

MISSION_KINDS = ("land_on_rover", "hover")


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
    mocap: MocapFaults                   # [mocap]: the drone's motion capture
    mocap_rate_hz: float
    rover_mocap: MocapFaults             # [rover.mocap]: the rover's
    rover_mocap_rate_hz: float
    attitude_estimate: AttitudeEstimate  # [attitude_estimate]
    # [params]: vehicle parameters by their MAVLink names (EHGO_EV_DELAY = 50.0), as a
    # ground station would set them; checked against the parameter list when flown
    params: tuple[tuple[str, float], ...] = ()
    # [mocap_out]: how the processes' emulators publish it on zenoh and the bridge reads
    # it (format "own" | "ros2", layout "ros2dds" | "rmw_zenoh"; config/ros2.py); the
    # lockstep runner has no zenoh and flies the same either way. None: the configs'.
    mocap_format: tuple[str, str] | None = None

    @property
    def ticks_per_control(self) -> int:
        return self.physics_hz // self.control_hz


# ------------------------------------------------------------- the old [noise] table
def _toml_value(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def _mocap_lines(table: str, position_std_m: Any, was: str, rate_hz: Any) -> list[str]:
    d = DEFAULT_MOCAP
    return [f"[{table}]",
            f"rate_hz = {_toml_value(rate_hz)}",
            f"position_std_m = {_toml_value(position_std_m)}    # was {was}",
            "attitude_std_deg = 0.0",
            f"latency_ms = {_toml_value(1000.0 * d.latency_s)}",
            f"jitter_ms = {_toml_value(1000.0 * d.jitter_s)}",
            f"loss_fraction = {_toml_value(d.loss_fraction)}",
            "dropouts = []", "freezes = []", "glitches = []"]


def _noise_moved(file: str, raw: dict) -> str:
    """The error for a scenario that still has [noise]: the tables to write instead,
    with the old values in place."""
    old = raw["noise"] if isinstance(raw["noise"], dict) else {}
    sim = raw.get("sim") if isinstance(raw.get("sim"), dict) else {}
    rate = sim.get("control_hz", DEFAULT_MOCAP_RATE_HZ)    # the lockstep sim's sample rate
    a = DEFAULT_ATTITUDE_ESTIMATE

    def was(key, default):
        if key in old:
            return old[key], f"noise.{key}"
        return default, f"noise.{key} (missing there: drone.toml's value)"
    pos, pos_was = was("position_std_m", DEFAULT_MOCAP.position_std_m)
    rpos, rpos_was = was("rover_position_std_m", DEFAULT_MOCAP.position_std_m)
    att, att_was = was("attitude_std_deg", a.noise_std_deg)
    bias, bias_was = was("attitude_bias_deg", list(a.bias_deg))
    lines = [*_mocap_lines("mocap", pos, pos_was, rate), "",
             *_mocap_lines("rover.mocap", rpos, rpos_was, rate), "",
             "[attitude_estimate]",
             f"noise_std_deg = {_toml_value(att)}    # was {att_was}",
             f"bias_deg = {_toml_value(bias)}    # was {bias_was}",
             f"accel_noise_std_mps2 = {_toml_value(a.accel_noise_std_mps2)}",
             f"accel_bias_mps2 = {_toml_value(list(a.accel_bias_mps2))}"]
    return (f"{file}: table [noise] is no longer read; replace it by [mocap] (the drone's "
            "motion capture: noise.position_std_m goes to mocap.position_std_m), "
            "[rover.mocap] (the rover's: noise.rover_position_std_m goes to "
            "rover.mocap.position_std_m) and [attitude_estimate] (noise.attitude_std_deg "
            "goes to attitude_estimate.noise_std_deg, noise.attitude_bias_deg to "
            "attitude_estimate.bias_deg), with the keys of configs/sitl/drone.toml's "
            "tables; for this file write:\n\n" + "\n".join(lines) + "\n")


# ------------------------------------------------------------- loading
def _optional_mocap(t: _Table | None) -> tuple[float, MocapFaults]:
    return (DEFAULT_MOCAP_RATE_HZ, DEFAULT_MOCAP) if t is None else _mocap(t)


def _check(sc: Scenario, gains_file: Path) -> None:
    f = sc.file
    if sc.physics_hz % sc.control_hz:
        raise ConfigError(f"{f}: key 'sim.physics_hz' = {sc.physics_hz} must be a multiple "
                          f"of sim.control_hz = {sc.control_hz}")
    if sc.gains.observer_rate_hz != sc.control_hz:
        raise ConfigError(f"{gains_file}: key 'observer.rate_hz' = "
                          f"{sc.gains.observer_rate_hz} must equal sim.control_hz = "
                          f"{sc.control_hz} of {f}")
    if sc.initial_position_ned_m[2] > 0.0:
        raise ConfigError(f"{f}: key 'initial.position_ned_m' has z > 0: below the ground "
                          "(NED, z down)")
    if not sc.airborne and sc.initial_position_ned_m[2] != 0.0:
        raise ConfigError(f"{f}: key 'initial.position_ned_m' must have z = 0 when "
                          "initial.airborne is false")


def load_scenario(path: str | Path, overrides: list[str] | None = None,
                  files: dict[str, str | Path] | None = None) -> Scenario:
    """Load a scenario and the files it names; ``overrides`` as for ``--set``;
    ``files`` replaces the vehicle, gains or guidance file the scenario names."""
    path = Path(path)
    f = str(path)
    raw = read_toml(path)
    if "noise" in raw:
        raise ConfigError(_noise_moved(f, raw))
    top = _Table(raw, f, "")
    vehicle, gains, guidance, refs = _load_refs(path, top, overrides, files)
    sim, ini, mis, rv = (top.table(k) for k in ("sim", "initial", "mission", "rover"))
    mocap_rate_hz, mocap = _optional_mocap(top.optional_table("mocap"))
    rover_mocap_rate_hz, rover_mocap = _optional_mocap(rv.optional_table("mocap"))
    att = top.optional_table("attitude_estimate")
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
        rover=_rover(rv),
        disturbance=_disturbance(top.table("disturbance")),
        mocap=mocap, mocap_rate_hz=mocap_rate_hz,
        rover_mocap=rover_mocap, rover_mocap_rate_hz=rover_mocap_rate_hz,
        attitude_estimate=(DEFAULT_ATTITUDE_ESTIMATE if att is None
                           else _attitude_estimate(att)),
        params=_params(top.optional_table("params")),
        mocap_format=_mocap_format(top.optional_table("mocap_out")),
    )
    sim.done(), ini.done(), mis.done()
    top.done()
    _check(sc, refs["gains"])
    return sc


def _mocap_format(t: _Table | None) -> tuple[str, str] | None:
    if t is None:
        return None
    out = (t.string("format", FORMATS),
           t.string("layout", LAYOUTS) if "layout" in t.data else "ros2dds")
    t.done()
    return out


def _params(t: _Table | None) -> tuple[tuple[str, float], ...]:
    if t is None:
        return ()
    out = []
    for key in sorted(t.data):
        v = t.data[key]
        if isinstance(v, bool):
            v = float(v)
        if not isinstance(v, (int, float)):
            raise t._err(key, f"must be a number, got {type(v).__name__} {v!r}")
        out.append((key, float(v)))
        t.seen.add(key)
    t.done()
    return tuple(out)


def with_gains(sc: Scenario, **changes: Any) -> Scenario:
    """A copy of the scenario with some gain fields replaced (for sweeps and tests)."""
    return replace(sc, gains=replace(sc.gains, **changes))
