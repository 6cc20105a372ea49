"""What gcs.api's calls return: plain frozen values (NED in m, m/s; vehicle time in s)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.stack.supervisor import TOUCHDOWN_DEFINITION, touchdown_line

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Ack:
    """An accepted command: what, the vehicle's texts that came with it, when."""
    what: str
    texts: tuple[str, ...] = ()
    vehicle_time_s: float | None = None


@dataclass(frozen=True)
class Hover:
    """The settled hover after a takeoff."""
    altitude_m: float
    position_ned_m: Vec3
    vz_mps: float
    vehicle_time_s: float


@dataclass(frozen=True)
class Touchdown:
    """The touchdown error: """ + TOUCHDOWN_DEFINITION + """ (m)."""
    error_m: Vec3
    horizontal_m: float
    source: str
    text: str

    @classmethod
    def of(cls, td: dict, text: str | None = None) -> "Touchdown":
        e = tuple(float(v) for v in td["error_m"])
        return cls(e, math.hypot(e[0], e[1]), td["source"],
                   text or touchdown_line(list(e), td["source"]))


@dataclass(frozen=True)
class Telemetry:
    """The vehicle's and the rover's own telemetry (what a ground station sees; None
    where its message has not come yet)."""
    vehicle_time_s: float | None
    position_ned_m: Vec3 | None
    velocity_ned_mps: Vec3 | None
    mode: str | None
    armed: bool | None
    landed_state: str | None
    attitude_deg: Vec3 | None
    battery_percent: float | None
    rover_position_ned_m: Vec3 | None
    rover_velocity_ned_mps: Vec3 | None
    rover_mode: str | None
    distance_to_rover_m: float | None
    height_above_rover_m: float | None

    @property
    def altitude_m(self) -> float | None:
        return None if self.position_ned_m is None else -self.position_ned_m[2]

    @classmethod
    def of(cls, f: dict, t: float | None) -> "Telemetry":
        def vec(k):
            return tuple(f[k]) if f.get(k) is not None else None
        return cls(t, vec("position_ned_m"), vec("velocity_ned_mps"), f.get("mode"),
                   f.get("armed"), f.get("landed_state"), vec("attitude_deg"),
                   f.get("battery_percent"), vec("rover_position_ned_m"),
                   vec("rover_velocity_ned_mps"), f.get("rover_mode"),
                   f.get("distance_to_rover_m"), f.get("height_above_rover_m"))


@dataclass(frozen=True)
class Truth:
    """The world's truth (the vehicles' truth streams): drone and rover positions, the
    drone minus the platform top now, and the last touchdown on the rover."""
    drone_ned_m: Vec3 | None
    rover_ned_m: Vec3 | None
    relative_ned_m: Vec3 | None
    horizontal_to_rover_m: float | None
    touchdown_error_m: Vec3 | None

    @classmethod
    def of(cls, d, r, touchdown) -> "Truth":
        dp = tuple(float(v) for v in d.p_ned_m) if d is not None else None
        rp = tuple(float(v) for v in r.p_ned_m) if r is not None else None
        rel = tuple(a - b for a, b in zip(dp, rp)) if dp and rp else None
        return cls(dp, rp, rel, math.hypot(rel[0], rel[1]) if rel else None,
                   tuple(touchdown) if touchdown is not None else None)


@dataclass(frozen=True)
class MissionResult:
    """``gcs mission run --json``'s object: passed, checks ({name, ok, detail}), the
    touchdown error (None unless it landed on the rover), times, error, exit code."""
    passed: bool
    checks: tuple[dict, ...]
    touchdown_error_m: Vec3 | None
    vehicle_time_s: float | None
    wall_time_s: float
    exit_code: int
    error: str | None = None

    @classmethod
    def of(cls, r: dict) -> "MissionResult":
        td = r.get("touchdown_error_m")
        return cls(bool(r["passed"]), tuple(r["checks"]), tuple(td) if td else None,
                   r.get("vehicle_time_s"), r["wall_time_s"], r["exit_code"], r.get("error"))

    def failed_checks(self) -> list[dict]:
        return [c for c in self.checks if not c["ok"]]
