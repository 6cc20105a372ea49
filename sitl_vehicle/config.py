"""TOML configuration loaded into frozen dataclasses.

Every key is required; an unknown, missing, mistyped or out-of-range key raises
:class:`ConfigError`, whose message names the file and the key. Nothing here reads a
default with ``.get``: the defaults live in the files under ``configs/``.

A scenario file names its vehicle, gains and guidance files by paths relative to
itself. ``overrides`` (``"section.key=value"`` strings, as given to ``--set``) are
applied to the merged tables before validation, so a bad override is reported like
a bad file entry.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


class ConfigError(ValueError):
    """A configuration file or override is invalid; the message names file and key."""


class _Table:
    """A TOML table being validated: every read key is checked and remembered."""

    def __init__(self, data: Any, file: str, where: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{file}: [{where}] must be a table")
        self.data, self.file, self.where, self.seen = data, file, where, set()

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.file}: key '{self._key(key)}' {msg}")

    def _get(self, key: str) -> Any:
        self.seen.add(key)
        if key not in self.data:
            raise self._err(key, "is missing")
        return self.data[key]

    def num(self, key: str, lo: float = -math.inf, hi: float = math.inf,
            lo_open: bool = False) -> float:
        v = self._get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self._err(key, f"must be a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
            lo_s = f"({lo}" if lo_open else f"[{lo}"
            raise self._err(key, f"= {v} is out of range {lo_s}, {hi}]")
        return v

    def integer(self, key: str, lo: int, hi: int) -> int:
        v = self._get(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self._err(key, f"must be an integer, got {type(v).__name__} {v!r}")
        if v < lo or v > hi:
            raise self._err(key, f"= {v} is out of range [{lo}, {hi}]")
        return v

    def boolean(self, key: str, default: bool | None = None) -> bool:
        if default is not None and key not in self.data:
            self.seen.add(key)
            return default
        v = self._get(key)
        if not isinstance(v, bool):
            raise self._err(key, f"must be true or false, got {v!r}")
        return v

    def string(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        v = self._get(key)
        if not isinstance(v, str):
            raise self._err(key, f"must be a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise self._err(key, f"= {v!r} is not one of {', '.join(choices)}")
        return v

    def vec(self, key: str, n: int, lo: float = -math.inf, hi: float = math.inf,
            lo_open: bool = False) -> tuple[float, ...]:
        v = self._get(key)
        if not isinstance(v, list) or len(v) != n:
            raise self._err(key, f"must be a list of {n} numbers, got {v!r}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self._err(key, f"[{i}] must be a number, got {x!r}")
            x = float(x)
            if not math.isfinite(x) or x < lo or x > hi or (lo_open and x == lo):
                raise self._err(key, f"[{i}] = {x} is out of range [{lo}, {hi}]")
            out.append(x)
        return tuple(out)

    def table(self, key: str) -> "_Table":
        return _Table(self._get(key), self.file, self._key(key))

    def optional_table(self, key: str) -> "_Table | None":
        self.seen.add(key)
        if key not in self.data:
            return None
        return _Table(self.data[key], self.file, self._key(key))

    def list_of_tables(self, key: str) -> list["_Table"]:
        v = self._get(key)
        if not isinstance(v, list):
            raise self._err(key, "must be a list of tables")
        return [_Table(x, self.file, f"{self._key(key)}[{i}]") for i, x in enumerate(v)]

    def done(self) -> None:
        extra = sorted(set(self.data) - self.seen)
        if extra:
            raise ConfigError(f"{self.file}: unknown key '{self._key(extra[0])}'")


# --------------------------------------------------------------------------- vehicle
@dataclass(frozen=True)
class VehicleParams:
    """The hexrotor of Section 6.1; the allocation matrix is rebuilt from geometry."""
    name: str
    mass_kg: float
    inertia_diag_kgm2: tuple[float, float, float]
    thrust_coeff_N_per_radps2: float
    arm_length_m: float
    drag_coeff_m: float
    motor_tau_s: float
    rotor_angles_deg: tuple[float, ...]
    rotor_spin: tuple[float, ...]
    motor_speed_min_radps: float
    motor_speed_max_radps: float
    gravity_mps2: float
    max_touchdown_speed_mps: float

    @property
    def n_rotors(self) -> int:
        return len(self.rotor_angles_deg)

    @property
    def hover_speed_radps(self) -> float:
        return math.sqrt(self.mass_kg * self.gravity_mps2
                         / (self.n_rotors * self.thrust_coeff_N_per_radps2))


def _vehicle(t: _Table) -> VehicleParams:
    v = t.table("vehicle")
    angles = v.vec("rotor_angles_deg", 6, -360.0, 360.0)
    spin = v.vec("rotor_spin", 6, -1.0, 1.0)
    if any(abs(s) != 1.0 for s in spin):
        raise v._err("rotor_spin", "entries must be +1 or -1")
    p = VehicleParams(
        name=v.string("name"),
        mass_kg=v.num("mass_kg", 0.05, 100.0),
        inertia_diag_kgm2=v.vec("inertia_diag_kgm2", 3, 1e-5, 100.0),
        thrust_coeff_N_per_radps2=v.num("thrust_coeff_N_per_radps2", 1e-9, 1e-2),
        arm_length_m=v.num("arm_length_m", 0.01, 5.0),
        drag_coeff_m=v.num("drag_coeff_m", 1e-4, 1.0),
        motor_tau_s=v.num("motor_tau_s", 1e-4, 1.0),
        rotor_angles_deg=angles,
        rotor_spin=spin,
        motor_speed_min_radps=v.num("motor_speed_min_radps", 0.0, 1e5),
        motor_speed_max_radps=v.num("motor_speed_max_radps", 1.0, 1e5),
        gravity_mps2=v.num("gravity_mps2", 0.0, 30.0),
        max_touchdown_speed_mps=v.num("max_touchdown_speed_mps", 0.01, 20.0),
    )
    v.done()
    t.done()
    if p.motor_speed_min_radps >= p.motor_speed_max_radps:
        raise ConfigError(f"{t.file}: key 'vehicle.motor_speed_min_radps' must be below "
                          "vehicle.motor_speed_max_radps")
    if p.hover_speed_radps > 0.9 * p.motor_speed_max_radps:
        raise ConfigError(f"{t.file}: key 'vehicle.motor_speed_max_radps' = "
                          f"{p.motor_speed_max_radps} cannot lift the vehicle "
                          f"(hover needs {p.hover_speed_radps:.0f} rad/s)")
    return p


# --------------------------------------------------------------------------- gains
@dataclass(frozen=True)
class SaturationBounds:
    """k_chi of eq. (32), one bound per 3-vector of the 30-state estimate."""
    rho1_m: float
    rho2_mps: float
    sigma_rho_mps2: float
    xi1_rad: float
    xi2_radps: float
    varsigma_xi_radps2: float
    pc1_m: float
    pc2_mps: float
    pc3_mps2: float
    sigma_pc_mps3: float

    def as_array(self) -> np.ndarray:
        """The 30 bounds in the order of chi (28)."""
        per3 = [self.rho1_m, self.rho2_mps, self.sigma_rho_mps2, self.xi1_rad,
                self.xi2_radps, self.varsigma_xi_radps2, self.pc1_m, self.pc2_mps,
                self.pc3_mps2, self.sigma_pc_mps3]
        return np.repeat(np.array(per3), 3)


@dataclass(frozen=True)
class GainParams:
    """Table 2 gains, eq. (32) bounds, delta_rho of (51) and observer settings."""
    beta: tuple[float, float]
    max_tilt_deg: float
    gamma: tuple[float, float]
    position_error_bound_m: float
    observer_rate_hz: int
    alpha3: tuple[float, float, float]
    alpha4: tuple[float, float, float, float]
    eps_translational: float
    eps_rotational: float
    eps_rover: float
    actuator_model: bool
    observer_motor_tau_s: float
    saturation: SaturationBounds
    lag_compensation_tau_s: float
    thrust_deficit_filter_s: float


def _hurwitz(coeffs: tuple[float, ...]) -> bool:
    roots = np.roots([1.0, *coeffs])
    return bool(np.all(roots.real < 0))


def _gains(t: _Table) -> GainParams:
    r, tr, ob, sa, ac = (t.table(k) for k in
                         ("rotational", "translational", "observer", "saturation", "actuator"))
    sat = SaturationBounds(**{k: sa.num(k, 0.0, 1e4, lo_open=True) for k in (
        "rho1_m", "rho2_mps", "sigma_rho_mps2", "xi1_rad", "xi2_radps",
        "varsigma_xi_radps2", "pc1_m", "pc2_mps", "pc3_mps2", "sigma_pc_mps3")})
    g = GainParams(
        beta=r.vec("beta", 2, 0.0, 1e4, lo_open=True),
        max_tilt_deg=r.num("max_tilt_deg", 1.0, 80.0),
        gamma=tr.vec("gamma", 2, 0.0, 1e4, lo_open=True),
        position_error_bound_m=tr.num("position_error_bound_m", 0.0, 1e3, lo_open=True),
        observer_rate_hz=ob.integer("rate_hz", 1, 10000),
        alpha3=ob.vec("alpha3", 3, 0.0, 1e4, lo_open=True),
        alpha4=ob.vec("alpha4", 4, 0.0, 1e4, lo_open=True),
        eps_translational=ob.num("eps_translational", 1e-4, 10.0),
        eps_rotational=ob.num("eps_rotational", 1e-4, 10.0),
        eps_rover=ob.num("eps_rover", 1e-4, 10.0),
        actuator_model=ob.boolean("actuator_model"),
        observer_motor_tau_s=ob.num("motor_tau_s", 1e-4, 1.0),
        saturation=sat,
        lag_compensation_tau_s=ac.num("lag_compensation_tau_s", 0.0, 1.0),
        thrust_deficit_filter_s=ac.num("thrust_deficit_filter_s", 0.0, 100.0),
    )
    for tab in (r, tr, ob, sa, ac):
        tab.done()
    t.done()
    if not _hurwitz(g.alpha3):
        raise ConfigError(f"{t.file}: key 'observer.alpha3' is not Hurwitz (eq. 31)")
    if not _hurwitz(g.alpha4):
        raise ConfigError(f"{t.file}: key 'observer.alpha4' is not Hurwitz (eq. 31)")
    return g


# --------------------------------------------------------------------------- guidance
LANDING_RULES = ("shaped", "ramp", "paper_step")


@dataclass(frozen=True)
class LandingParams:
    """The landing procedure of Section 6.2 and its descent shaping (see landing.py)."""
    z_offset_m: float
    handoff_radius_m: float
    rule: str
    dwell_s: float
    descent_speed_mps: float
    pause_radius_m: float
    final_offset_m: float


@dataclass(frozen=True)
class GuidanceParams:
    bandwidth_radps: float
    max_speed_mps: tuple[float, float, float]
    max_accel_mps2: float
    landing: LandingParams


def _guidance(t: _Table) -> GuidanceParams:
    r, la = t.table("reference"), t.table("landing")
    g = GuidanceParams(
        bandwidth_radps=r.num("bandwidth_radps", 0.05, 50.0),
        max_speed_mps=r.vec("max_speed_mps", 3, 0.01, 50.0),
        max_accel_mps2=r.num("max_accel_mps2", 0.01, 50.0),
        landing=LandingParams(
            z_offset_m=la.num("z_offset_m", 0.0, 20.0),
            handoff_radius_m=la.num("handoff_radius_m", 0.001, 5.0),
            rule=la.string("rule", LANDING_RULES),
            dwell_s=la.num("dwell_s", 0.0, 30.0),
            descent_speed_mps=la.num("descent_speed_mps", 0.01, 5.0),
            pause_radius_m=la.num("pause_radius_m", 0.001, 5.0),
            final_offset_m=la.num("final_offset_m", 0.0, 2.0),
        ),
    )
    r.done(), la.done(), t.done()
    if g.landing.pause_radius_m < g.landing.handoff_radius_m:
        raise ConfigError(f"{t.file}: key 'landing.pause_radius_m' must be at least "
                          "landing.handoff_radius_m")
    return g


# --------------------------------------------------------------------------- scenario
ROVER_TRAJECTORIES = ("paper", "static", "line", "circle", "figure8", "random")
MISSION_KINDS = ("land_on_rover", "hover")


@dataclass(frozen=True)
class RoverParams:
    """A scripted rover path (rover.py). ``shape`` holds the path's own numbers."""
    trajectory: str
    platform_z_m: float
    platform_half_size_m: float
    shape: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Gust:
    t_s: float
    duration_s: float
    peak_mps2: tuple[float, float, float]


@dataclass(frozen=True)
class DisturbanceParams:
    """Disturbance terms: sinusoids + constants on sigma_rho (10) and sigma_xi (3),
    1-cosine gusts, a slowly varying thrust scale (battery) and per-rotor efficiency."""
    sigma_rho_amplitude_mps2: tuple[float, float, float]
    sigma_rho_omega_radps: tuple[float, float, float]
    sigma_rho_phase_rad: tuple[float, float, float]
    sigma_rho_constant_mps2: tuple[float, float, float]
    sigma_xi_amplitude_radps2: tuple[float, float, float]
    sigma_xi_omega_radps: tuple[float, float, float]
    sigma_xi_phase_rad: tuple[float, float, float]
    sigma_xi_constant_radps2: tuple[float, float, float]
    gusts: tuple[Gust, ...]
    thrust_scale_initial: float
    thrust_scale_rate_per_s: float
    thrust_scale_min: float
    rotor_efficiency: tuple[float, ...]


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


_SHAPE_KEYS = {
    "paper": {},
    "static": {"position_ned_m": 2},
    "line": {"start_ned_m": 2, "heading_deg": 0, "speed_mps": 0},
    "circle": {"center_ned_m": 2, "radius_m": 0, "period_s": 0},
    "figure8": {"center_ned_m": 2, "size_m": 0, "period_s": 0},
    "random": {"center_ned_m": 2, "extent_m": 0, "speed_mps": 0},
}


def _rover(t: _Table) -> RoverParams:
    traj = t.string("trajectory", ROVER_TRAJECTORIES)
    shape: dict[str, Any] = {}
    sub = t.optional_table(traj)
    keys = _SHAPE_KEYS[traj]
    if keys and sub is None:
        raise ConfigError(f"{t.file}: table '[rover.{traj}]' is missing")
    if sub is not None:
        for k, n in keys.items():
            if n:
                shape[k] = sub.vec(k, n, -1e4, 1e4)
            elif k in ("speed_mps", "radius_m", "size_m", "extent_m", "period_s"):
                shape[k] = sub.num(k, 0.0, 1e4, lo_open=(k != "speed_mps"))
            else:
                shape[k] = sub.num(k, -360.0, 360.0)
        sub.done()
    p = RoverParams(traj, t.num("platform_z_m", -20.0, 0.0),
                    t.num("platform_half_size_m", 0.01, 10.0), shape)
    t.done()
    return p


def _disturbance(t: _Table) -> DisturbanceParams:
    v3 = lambda k, lo=-1e3, hi=1e3: t.vec(k, 3, lo, hi)  # noqa: E731
    gusts = []
    for g in t.list_of_tables("gusts"):
        gusts.append(Gust(g.num("t_s", 0.0, 1e5), g.num("duration_s", 0.0, 1e3, lo_open=True),
                          g.vec("peak_mps2", 3, -100.0, 100.0)))
        g.done()
    d = DisturbanceParams(
        sigma_rho_amplitude_mps2=v3("sigma_rho_amplitude_mps2", 0.0, 100.0),
        sigma_rho_omega_radps=v3("sigma_rho_omega_radps", 0.0, 1e3),
        sigma_rho_phase_rad=v3("sigma_rho_phase_rad", -10.0, 10.0),
        sigma_rho_constant_mps2=v3("sigma_rho_constant_mps2", -100.0, 100.0),
        sigma_xi_amplitude_radps2=v3("sigma_xi_amplitude_radps2", 0.0, 1e3),
        sigma_xi_omega_radps=v3("sigma_xi_omega_radps", 0.0, 1e3),
        sigma_xi_phase_rad=v3("sigma_xi_phase_rad", -10.0, 10.0),
        sigma_xi_constant_radps2=v3("sigma_xi_constant_radps2", -1e3, 1e3),
        gusts=tuple(gusts),
        thrust_scale_initial=t.num("thrust_scale_initial", 0.1, 2.0),
        thrust_scale_rate_per_s=t.num("thrust_scale_rate_per_s", -1.0, 1.0),
        thrust_scale_min=t.num("thrust_scale_min", 0.1, 2.0),
        rotor_efficiency=t.vec("rotor_efficiency", 6, 0.0, 2.0),
    )
    t.done()
    return d


def _noise(t: _Table) -> NoiseParams:
    n = NoiseParams(
        position_std_m=t.num("position_std_m", 0.0, 1.0),
        attitude_std_deg=t.num("attitude_std_deg", 0.0, 20.0),
        attitude_bias_deg=t.vec("attitude_bias_deg", 3, -20.0, 20.0),
        rover_position_std_m=t.num("rover_position_std_m", 0.0, 1.0),
    )
    t.done()
    return n


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def _apply_overrides(tables: dict[str, dict], overrides: list[str]) -> None:
    """Apply ``KEY=VALUE`` overrides to the raw tables, in place.

    ``vehicle.mass_kg`` goes to the vehicle file, ``gains.observer.eps_rover`` and
    ``guidance.landing.rule`` to those files, anything else (``noise.position_std_m``)
    to the scenario. VALUE is parsed as TOML (a bare word is a string)."""
    for ov in overrides:
        if "=" not in ov:
            raise ConfigError(f"--set {ov!r}: expected KEY=VALUE")
        key, text = (x.strip() for x in ov.split("=", 1))
        parts = key.split(".")
        root = parts[0] if parts[0] in ("vehicle", "gains", "guidance") else "scenario"
        if root == "vehicle":
            parts = ["vehicle", *parts[1:]]
        elif root != "scenario":
            parts = parts[1:]
        node = tables[root]
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                raise ConfigError(f"--set {ov!r}: unknown key '{key}'")
            node = node[p]
        if not parts or parts[-1] not in node:
            raise ConfigError(f"--set {ov!r}: unknown key '{key}'")
        node[parts[-1]] = _parse_value(text)


def load_vehicle(path: str | Path) -> VehicleParams:
    path = Path(path)
    return _vehicle(_Table(_read_toml(path), str(path), ""))


def load_gains(path: str | Path) -> GainParams:
    path = Path(path)
    return _gains(_Table(_read_toml(path), str(path), ""))


def load_guidance(path: str | Path) -> GuidanceParams:
    path = Path(path)
    return _guidance(_Table(_read_toml(path), str(path), ""))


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


# --------------------------------------------------------------------------- SITL processes
RATE_KEYS = ("heartbeat", "sys_status", "extended_sys_state", "attitude",
             "attitude_quaternion", "local_position_ned", "global_position_int",
             "home_position", "battery_status", "system_time", "vfr_hud", "mission_current",
             "ehgo")
FS_ACTION_NAMES = ("none", "hold", "land", "rtl")


@dataclass(frozen=True)
class VehicleSettings:
    """Settings of the vehicle process that are not gains or guidance."""
    takeoff_alt_m: float = 1.5
    land_speed_mps: float = 0.5
    rtl_alt_m: float = 2.0
    disarm_land_s: float = 1.0
    disarm_preflight_s: float = 10.0
    follow_height_m: float = 1.0
    mocap_timeout_s: float = 0.2
    mocap_hold_s: float = 2.0
    gcs_timeout_s: float = 5.0
    gcs_action: str = "hold"
    fence_action: str = "land"
    fence_min_ned_m: tuple[float, float, float] = (-50.0, -50.0, -30.0)
    fence_max_ned_m: tuple[float, float, float] = (50.0, 50.0, 1.0)
    max_position_jump_m: float = 0.2
    rover_timeout_s: float = 0.5
    gcs_except_mission: bool = False      # a mission flies on when the GCS link is lost
    failure_injection: bool = False       # MAV_CMD_INJECT_FAILURE accepted
    late_fusion: bool = True              # late motion capture fused at its own time
    mocap_delay_s: float = 0.0            # the motion capture's own latency, known a priori


@dataclass(frozen=True)
class Window:
    t_s: float
    duration_s: float       # math.inf: permanent


@dataclass(frozen=True)
class Glitch:
    t_s: float
    offset_m: tuple[float, float, float]


@dataclass(frozen=True)
class MocapFaults:
    """The motion-capture emulator's noise and faults (world/mocap.py)."""
    position_std_m: float = 0.0
    attitude_std_deg: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    loss_fraction: float = 0.0
    dropouts: tuple[Window, ...] = ()
    freezes: tuple[Window, ...] = ()
    glitches: tuple[Glitch, ...] = ()


def parse_key(text: str) -> bytes | None:
    """A MAVLink signing key from 64 hex digits ('' means no signing); ValueError if bad."""
    text = (text or "").strip()
    if not text:
        return None
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise ValueError("the signing key must be 64 hex digits") from None
    if len(key) != 32:
        raise ValueError(f"the signing key must be 64 hex digits, got {len(text)}")
    return key


@dataclass(frozen=True)
class Origin:
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class ZenohEndpoints:
    listen: tuple[str, ...]
    connect: tuple[str, ...]


@dataclass(frozen=True)
class DroneSitlConfig:
    file: str
    vehicle: VehicleParams
    gains: GainParams
    guidance: GuidanceParams
    system_id: int
    namespace: str
    initial_position_ned_m: tuple[float, float, float]
    physics_hz: int
    control_hz: int
    rover_body: str
    platform_half_size_m: float
    disturbance: DisturbanceParams
    attitude_noise_std_deg: float
    attitude_bias_deg: tuple[float, float, float]
    accel_noise_std_mps2: float
    accel_bias_mps2: tuple[float, float, float]
    mocap_rate_hz: float
    mocap: MocapFaults
    origin: Origin
    ports: dict
    rates: dict
    settings: VehicleSettings
    zenoh: ZenohEndpoints
    log_dir: str
    signing_key: bytes | None = None


def _signing_key(top: _Table) -> bytes | None:
    """[security] signing_key: 64 hex digits, or empty (no signing); the table may be
    left out."""
    sec = top.optional_table("security")
    if sec is None:
        return None
    text = sec.string("signing_key")
    sec.done()
    try:
        return parse_key(text)
    except ValueError as e:
        raise sec._err("signing_key", str(e)) from None


def _mocap_faults(t: _Table) -> MocapFaults:
    """The [mocap] table of a vehicle process: the emulator's noise and faults."""
    def windows(key):
        out = []
        for w in t.list_of_tables(key):
            d = w._get("duration_s")
            dur = math.inf if d == "permanent" else w.num("duration_s", 0.0, 1e5, lo_open=True)
            out.append(Window(w.num("t_s", 0.0, 1e5), dur))
            w.done()
        return tuple(out)
    glitches = []
    for g in t.list_of_tables("glitches"):
        glitches.append(Glitch(g.num("t_s", 0.0, 1e5), g.vec("offset_m", 3, -100.0, 100.0)))
        g.done()
    return MocapFaults(
        position_std_m=t.num("position_std_m", 0.0, 1.0),
        attitude_std_deg=t.num("attitude_std_deg", 0.0, 20.0),
        latency_s=t.num("latency_ms", 0.0, 5000.0) / 1000.0,
        jitter_s=t.num("jitter_ms", 0.0, 5000.0) / 1000.0,
        loss_fraction=t.num("loss_fraction", 0.0, 1.0),
        dropouts=windows("dropouts"), freezes=windows("freezes"), glitches=tuple(glitches))


def _origin(t: _Table) -> Origin:
    o = Origin(t.num("lat_deg", -90.0, 90.0), t.num("lon_deg", -180.0, 180.0),
               t.num("alt_m", -500.0, 9000.0))
    t.done()
    return o


def _zenoh(t: _Table) -> ZenohEndpoints:
    out = []
    for key in ("listen", "connect"):
        v = t._get(key)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise t._err(key, "must be a list of endpoint strings like 'tcp/127.0.0.1:7447'")
        for x in v:
            if not x.startswith(("tcp/", "udp/", "tls/", "quic/", "unixsock-stream/")):
                raise t._err(key, f"endpoint {x!r} has no known protocol prefix")
        out.append(tuple(v))
    t.done()
    return ZenohEndpoints(*out)


def _ports(t: _Table, keys: tuple[str, ...]) -> dict:
    p = {k: t.integer(k, 0, 65535) for k in keys}
    t.done()
    return p


def _rates(t: _Table, keys: tuple[str, ...]) -> dict:
    r = {k: t.num(k, 0.0, 1000.0) for k in keys}
    t.done()
    return r


def _load_refs(path: Path, top: _Table, overrides):
    refs = {k: path.parent / top.string(k) for k in ("vehicle", "gains", "guidance")}
    tables = {"scenario": top.data, **{k: _read_toml(p) for k, p in refs.items()}}
    if overrides:
        _apply_overrides(tables, overrides)
    return (_vehicle(_Table(tables["vehicle"], str(refs["vehicle"]), "")),
            _gains(_Table(tables["gains"], str(refs["gains"]), "")),
            _guidance(_Table(tables["guidance"], str(refs["guidance"]), "")))


def load_drone_sitl(path: str | Path, overrides: list[str] | None = None) -> DroneSitlConfig:
    """Load the configuration of the ``sitl-vehicle`` drone process."""
    path = Path(path)
    f = str(path)
    top = _Table(_read_toml(path), f, "")
    vehicle, gains, guidance = _load_refs(path, top, overrides)
    ident, world, att, moc = (top.table(k) for k in ("identity", "world", "attitude_estimate",
                                                      "mocap"))
    fs, fl = top.table("failsafe"), top.table("flight")
    settings = VehicleSettings(
        takeoff_alt_m=fl.num("takeoff_alt_m", 0.2, 100.0),
        land_speed_mps=fl.num("land_speed_mps", 0.05, 5.0),
        rtl_alt_m=fl.num("rtl_alt_m", 0.2, 100.0),
        disarm_land_s=fl.num("disarm_land_s", 0.0, 60.0),
        disarm_preflight_s=fl.num("disarm_preflight_s", 0.0, 600.0),
        follow_height_m=fl.num("follow_height_m", 0.0, 20.0),
        mocap_timeout_s=fs.num("mocap_timeout_s", 0.01, 10.0),
        mocap_hold_s=fs.num("mocap_hold_s", 0.0, 30.0),
        gcs_timeout_s=fs.num("gcs_timeout_s", 0.5, 600.0),
        gcs_action=fs.string("gcs_action", FS_ACTION_NAMES),
        fence_action=fs.string("fence_action", FS_ACTION_NAMES),
        fence_min_ned_m=fs.vec("fence_min_ned_m", 3, -1e4, 1e4),
        fence_max_ned_m=fs.vec("fence_max_ned_m", 3, -1e4, 1e4),
        max_position_jump_m=fs.num("max_position_jump_m", 0.01, 100.0),
        rover_timeout_s=fs.num("rover_timeout_s", 0.05, 10.0),
        gcs_except_mission=fs.boolean("gcs_except_mission", False),
        failure_injection=fs.boolean("failure_injection", False),
        late_fusion=fs.boolean("late_fusion", True),
        mocap_delay_s=fs.num("mocap_delay_ms", 0.0, 150.0) / 1000.0)
    ns = ident.string("namespace")
    if not ns or any(c in ns for c in "*$?# "):
        raise ident._err("namespace", f"= {ns!r} is not a plain zenoh key segment")
    cfg = DroneSitlConfig(
        file=f, vehicle=vehicle, gains=gains, guidance=guidance,
        system_id=ident.integer("system_id", 1, 254), namespace=ns,
        initial_position_ned_m=world.vec("initial_position_ned_m", 3, -1e4, 1e4),
        physics_hz=world.integer("physics_hz", 100, 20000),
        control_hz=world.integer("control_hz", 10, 2000),
        rover_body=world.string("rover_body"),
        platform_half_size_m=world.num("platform_half_size_m", 0.01, 10.0),
        disturbance=_disturbance(top.table("disturbance")),
        attitude_noise_std_deg=att.num("noise_std_deg", 0.0, 20.0),
        attitude_bias_deg=att.vec("bias_deg", 3, -20.0, 20.0),
        accel_noise_std_mps2=att.num("accel_noise_std_mps2", 0.0, 10.0),
        accel_bias_mps2=att.vec("accel_bias_mps2", 3, -5.0, 5.0),
        mocap_rate_hz=moc.num("rate_hz", 1.0, 1000.0),
        mocap=_mocap_faults(moc),
        origin=_origin(top.table("origin")),
        ports=_ports(top.table("mavlink"), ("gcs_port", "gcs_local_port", "api_port",
                                            "api_local_port", "bridge_port")),
        rates=_rates(top.table("rates"), RATE_KEYS),
        settings=settings, zenoh=_zenoh(top.table("zenoh")),
        log_dir=top.table("log").string("dir"), signing_key=_signing_key(top))
    for tab in (ident, world, att, moc, fs, fl):
        tab.done()
    top.seen.add("log")
    top.done()
    if cfg.initial_position_ned_m[2] > 0.0:
        raise ConfigError(f"{f}: key 'world.initial_position_ned_m' has z > 0: below the "
                          "ground (NED, z down)")
    if cfg.physics_hz % cfg.control_hz:
        raise ConfigError(f"{f}: key 'world.physics_hz' must be a multiple of world.control_hz")
    if gains.observer_rate_hz != cfg.control_hz:
        raise ConfigError(f"{f}: key 'world.control_hz' = {cfg.control_hz} must equal the "
                          f"gains' observer.rate_hz = {gains.observer_rate_hz}")
    for i in range(3):
        if settings.fence_min_ned_m[i] >= settings.fence_max_ned_m[i]:
            raise ConfigError(f"{f}: key 'failsafe.fence_min_ned_m' must be below "
                              "failsafe.fence_max_ned_m")
    return cfg


@dataclass(frozen=True)
class RoverSitlConfig:
    file: str
    system_id: int
    namespace: str
    body: str
    initial_position_ned_m: tuple[float, float]
    platform_z_m: float
    max_speed_mps: float
    start_mode: str
    path: RoverParams
    mocap_rate_hz: float
    mocap: MocapFaults
    origin: Origin
    ports: dict
    rates: dict
    zenoh: ZenohEndpoints
    log_dir: str
    failure_injection: bool = False
    signing_key: bytes | None = None


ROVER_MODES = ("MANUAL", "AUTO", "HOLD")


def load_rover_sitl(path: str | Path, overrides: list[str] | None = None) -> RoverSitlConfig:
    """Load the configuration of the ``sitl-vehicle rover`` process."""
    path = Path(path)
    f = str(path)
    raw = _read_toml(path)
    if overrides:
        _apply_overrides({"scenario": raw}, overrides)
    top = _Table(raw, f, "")
    ident, rv, moc = top.table("identity"), top.table("rover"), top.table("mocap")
    traj = _rover(rv.table("path"))
    cfg = RoverSitlConfig(
        file=f, system_id=ident.integer("system_id", 1, 254),
        namespace=ident.string("namespace"), body=ident.string("body"),
        initial_position_ned_m=rv.vec("initial_position_ned_m", 2, -1e4, 1e4),
        platform_z_m=traj.platform_z_m,
        max_speed_mps=rv.num("max_speed_mps", 0.01, 20.0),
        start_mode=rv.string("start_mode", ROVER_MODES),
        failure_injection=rv.boolean("failure_injection", False),
        path=traj, mocap_rate_hz=moc.num("rate_hz", 1.0, 1000.0),
        mocap=_mocap_faults(moc),
        origin=_origin(top.table("origin")),
        ports=_ports(top.table("mavlink"), ("gcs_port", "gcs_local_port", "api_port",
                                            "api_local_port")),
        rates=_rates(top.table("rates"), ("heartbeat", "local_position_ned",
                                          "global_position_int")),
        zenoh=_zenoh(top.table("zenoh")), log_dir=top.table("log").string("dir"),
        signing_key=_signing_key(top))
    for tab in (ident, rv, moc):
        tab.done()
    top.seen.add("log")
    top.done()
    return cfg
