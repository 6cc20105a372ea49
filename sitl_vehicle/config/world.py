"""The world around the vehicle as configured: the rover's scripted path, the
disturbances, the motion-capture emulator's noise and faults, and the attitude
estimate the autopilot is handed."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from sitl_vehicle.config.tables import ConfigError, _Table

ROVER_TRAJECTORIES = ("paper", "static", "line", "circle", "figure8", "random")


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


@dataclass(frozen=True)
class AttitudeEstimate:
    """What PX4's EKF would hand the controller: the attitude with white noise and a
    constant bias, and the IMU's NED acceleration (white noise per control tick plus a
    constant bias), used only to dead-reckon through motion-capture gaps."""
    noise_std_deg: float
    bias_deg: tuple[float, float, float]
    accel_noise_std_mps2: float
    accel_bias_mps2: tuple[float, float, float]


# The values of configs/sitl/drone.toml (no latency, jitter, loss, dropouts, freezes or
# glitches), used where a scenario file leaves out [mocap], [rover.mocap] or
# [attitude_estimate]; tests/config/test_config.py checks they are drone.toml's.
DEFAULT_MOCAP_RATE_HZ = 100.0
DEFAULT_MOCAP = MocapFaults(position_std_m=1.0e-5, attitude_std_deg=0.05)
DEFAULT_ATTITUDE_ESTIMATE = AttitudeEstimate(noise_std_deg=0.1, bias_deg=(0.0, 0.0, 0.0),
                                             accel_noise_std_mps2=0.05,
                                             accel_bias_mps2=(0.0, 0.0, 0.0))


def _windows(t: _Table, key: str) -> tuple[Window, ...]:
    out = []
    for w in t.list_of_tables(key):
        d = w._get("duration_s")
        if isinstance(d, str) and d != "permanent":
            raise w._err("duration_s", f'must be a number of seconds or "permanent", got {d!r}')
        dur = math.inf if d == "permanent" else w.num("duration_s", 0.0, 1e5, lo_open=True)
        out.append(Window(w.num("t_s", 0.0, 1e5), dur))
        w.done()
    return tuple(out)


def _mocap(t: _Table) -> tuple[float, MocapFaults]:
    """A [mocap] table (drone, rover and scenario files alike): the publication rate
    (Hz) and the emulator's noise and faults."""
    glitches = []
    for g in t.list_of_tables("glitches"):
        glitches.append(Glitch(g.num("t_s", 0.0, 1e5), g.vec("offset_m", 3, -100.0, 100.0)))
        g.done()
    rate_hz = t.num("rate_hz", 1.0, 1000.0)
    faults = MocapFaults(
        position_std_m=t.num("position_std_m", 0.0, 1.0),
        attitude_std_deg=t.num("attitude_std_deg", 0.0, 20.0),
        latency_s=t.num("latency_ms", 0.0, 5000.0) / 1000.0,
        jitter_s=t.num("jitter_ms", 0.0, 5000.0) / 1000.0,
        loss_fraction=t.num("loss_fraction", 0.0, 1.0),
        dropouts=_windows(t, "dropouts"), freezes=_windows(t, "freezes"),
        glitches=tuple(glitches))
    t.done()
    return rate_hz, faults


def _attitude_estimate(t: _Table) -> AttitudeEstimate:
    """An [attitude_estimate] table (drone and scenario files alike)."""
    a = AttitudeEstimate(
        noise_std_deg=t.num("noise_std_deg", 0.0, 20.0),
        bias_deg=t.vec("bias_deg", 3, -20.0, 20.0),
        accel_noise_std_mps2=t.num("accel_noise_std_mps2", 0.0, 10.0),
        accel_bias_mps2=t.vec("accel_bias_mps2", 3, -5.0, 5.0))
    t.done()
    return a
