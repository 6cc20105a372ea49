"""The vehicle, gains and guidance files: the hexrotor, Table 2 gains with the
eq. (32) bounds, the reference filter and the landing procedure."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl_vehicle.config.tables import ConfigError, _Table, _apply_overrides, read_toml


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
    # epsilon scheduled on the measured motion-capture noise (core/adapt.py), the
    # eps_* above its floor; false: the eps_* flown as they are (the paper's observer)
    eps_schedule: bool = False
    # the translational gains (23) scheduled on the observer's epsilon (core/adapt.py),
    # ``gamma`` their floor; false: ``gamma`` flown as it is (the paper's law)
    gamma_schedule: bool = False
    # the vertical axis's gamma when it differs from the horizontal (the schedule keeps
    # the file's there); None: ``gamma`` on all three axes
    gamma_z: tuple[float, float] | None = None
    # the safety envelope (core/envelope.py): the loop monitor and the rover-motion
    # refusal; false (a file without [envelope]): the paper's law with nothing around it
    envelope: bool = False


def _hurwitz(coeffs: tuple[float, ...]) -> bool:
    roots = np.roots([1.0, *coeffs])
    return bool(np.all(roots.real < 0))


def _gains(t: _Table) -> GainParams:
    r, tr, ob, sa, ac = (t.table(k) for k in
                         ("rotational", "translational", "observer", "saturation", "actuator"))
    en = t.optional_table("envelope")
    sat = SaturationBounds(**{k: sa.num(k, 0.0, 1e4, lo_open=True) for k in (
        "rho1_m", "rho2_mps", "sigma_rho_mps2", "xi1_rad", "xi2_radps",
        "varsigma_xi_radps2", "pc1_m", "pc2_mps", "pc3_mps2", "sigma_pc_mps3")})
    g = GainParams(
        beta=r.vec("beta", 2, 0.0, 1e4, lo_open=True),
        max_tilt_deg=r.num("max_tilt_deg", 1.0, 80.0),
        gamma=tr.vec("gamma", 2, 0.0, 1e4, lo_open=True),
        gamma_schedule=tr.boolean("gamma_schedule", False),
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
        eps_schedule=ob.boolean("eps_schedule", False),
        envelope=en.boolean("enabled", False) if en is not None else False,
    )
    for tab in (r, tr, ob, sa, ac) + ((en,) if en is not None else ()):
        tab.done()
    t.done()
    if not _hurwitz(g.alpha3):
        raise ConfigError(f"{t.file}: key 'observer.alpha3' is not Hurwitz (eq. 31)")
    if not _hurwitz(g.alpha4):
        raise ConfigError(f"{t.file}: key 'observer.alpha4' is not Hurwitz (eq. 31)")
    return g


LANDING_RULES = ("shaped", "ramp", "paper_step", "follow")
# how the offset reaches its target: "filter" (ours: the third-order filter with
# limits) or "paper" (Sec. 6.2: the offset set at once, (51) the only bound)
APPROACHES = ("filter", "paper")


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
    approach: str = "filter"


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
        approach=r.string("approach", APPROACHES),
    )
    r.done(), la.done(), t.done()
    if g.landing.pause_radius_m < g.landing.handoff_radius_m:
        raise ConfigError(f"{t.file}: key 'landing.pause_radius_m' must be at least "
                          "landing.handoff_radius_m")
    return g


def load_vehicle(path: str | Path) -> VehicleParams:
    path = Path(path)
    return _vehicle(_Table(read_toml(path), str(path), ""))


def load_gains(path: str | Path) -> GainParams:
    path = Path(path)
    return _gains(_Table(read_toml(path), str(path), ""))


def load_guidance(path: str | Path) -> GuidanceParams:
    path = Path(path)
    return _guidance(_Table(read_toml(path), str(path), ""))


FILE_KINDS = ("vehicle", "gains", "guidance")


def _load_refs(path: Path, top: _Table, overrides: list[str] | None,
               files: dict[str, str | Path] | None = None):
    """The vehicle, gains and guidance files a scenario or drone file names (relative
    to it; ``files`` replaces some), with the ``--set`` overrides applied to all four
    raw tables (``top.data`` in place). Returns vehicle, gains, guidance and the paths."""
    refs = {k: path.parent / top.string(k) for k in FILE_KINDS}
    for k, v in (files or {}).items():
        if k not in refs:
            raise ConfigError(f"unknown file kind {k!r} ({', '.join(FILE_KINDS)})")
        if v is not None:
            refs[k] = Path(v)
    tables = {"scenario": top.data, **{k: read_toml(p) for k, p in refs.items()}}
    if overrides:
        _apply_overrides(tables, overrides)
    return (_vehicle(_Table(tables["vehicle"], str(refs["vehicle"]), "")),
            _gains(_Table(tables["gains"], str(refs["gains"]), "")),
            _guidance(_Table(tables["guidance"], str(refs["guidance"]), "")), refs)
