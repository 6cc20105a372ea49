"""The SITL processes' files (``configs/sitl/``): the drone (``sitl-vehicle``), the
rover (``sitl-vehicle rover``) and the bridge (``sitl-bridge``), with their identity,
ports, rates, zenoh endpoints, failsafe and flight settings."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sitl_vehicle.config.model import (GainParams, GuidanceParams, VehicleParams, _guidance,
                                       _load_refs)
from sitl_vehicle.config.ros2 import POSE_STAMPED, MocapSource, mocap_source
from sitl_vehicle.config.tables import ConfigError, _Table, _apply_overrides, read_toml
from sitl_vehicle.config.world import (AttitudeEstimate, DisturbanceParams, MocapFaults,
                                       RoverParams, _attitude_estimate, _disturbance, _mocap,
                                       _rover)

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
    mocap_clock_sync: bool = True         # capture stamps on our clock: latency measured
    offboard_loss_s: float = 1.0          # COM_OF_LOSS_T: offboard setpoints lost after this
    offboard_loss_action: str = "hold"    # COM_OBL_RC_ACT: then hold, land or rtl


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
    config: str = ""        # a zenoh config file (TLS, access control), '' for none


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
    attitude_estimate: AttitudeEstimate
    mocap_rate_hz: float
    mocap: MocapFaults
    origin: Origin
    ports: dict
    rates: dict
    settings: VehicleSettings
    zenoh: ZenohEndpoints
    log_dir: str
    signing_key: bytes | None = None
    tlog_max_mb: float = 0.0      # [log] tlog_max_mb: rotate a tlog at this size (0: never)
    tlog_keep: int = 3            # [log] tlog_keep: rotated parts kept (NAME.tlog.1 ..)
    mocap_out: MocapSource = MocapSource()   # [mocap_out]: own payload or ROS 2 (config/ros2.py)


def _log(top: _Table) -> dict:
    """[log]: dir, and the optional tlog_max_mb (0: no limit) and tlog_keep (3)."""
    t = top.table("log")
    out = {"log_dir": t.string("dir")}
    if "tlog_max_mb" in t.data:
        out["tlog_max_mb"] = t.num("tlog_max_mb", 0.0, 1e6)
    if "tlog_keep" in t.data:
        out["tlog_keep"] = t.integer("tlog_keep", 0, 1000)
    t.done()
    return out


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
    config = t.string("config") if "config" in t.data else ""
    if config and not Path(config).is_file():
        raise t._err("config", f"= {config!r}: no such zenoh config file")
    t.done()
    return ZenohEndpoints(*out, config=config)


def _ports(t: _Table, keys: tuple[str, ...]) -> dict:
    p = {k: t.integer(k, 0, 65535) for k in keys}
    t.done()
    return p


def _rates(t: _Table, keys: tuple[str, ...]) -> dict:
    r = {k: t.num(k, 0.0, 1000.0) for k in keys}
    t.done()
    return r


def _settings(fs: _Table, fl: _Table) -> VehicleSettings:
    """[failsafe] and [flight] of the drone's file."""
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
        mocap_delay_s=fs.num("mocap_delay_ms", 0.0, 150.0) / 1000.0,
        mocap_clock_sync=fs.boolean("mocap_clock_sync", True))
    fs.done(), fl.done()
    for i in range(3):
        if settings.fence_min_ned_m[i] >= settings.fence_max_ned_m[i]:
            raise ConfigError(f"{fs.file}: key 'failsafe.fence_min_ned_m' must be below "
                              "failsafe.fence_max_ned_m")
    return settings


def load_drone_sitl(path: str | Path, overrides: list[str] | None = None) -> DroneSitlConfig:
    """Load the configuration of the ``sitl-vehicle`` drone process."""
    path = Path(path)
    f = str(path)
    top = _Table(read_toml(path), f, "")
    vehicle, gains, guidance, _ = _load_refs(path, top, overrides)
    ident, world = top.table("identity"), top.table("world")
    ns = ident.string("namespace")
    if not ns or any(c in ns for c in "*$?# "):
        raise ident._err("namespace", f"= {ns!r} is not a plain zenoh key segment")
    mocap_rate_hz, mocap = _mocap(top.table("mocap"))
    cfg = DroneSitlConfig(
        file=f, vehicle=vehicle, gains=gains, guidance=guidance,
        system_id=ident.integer("system_id", 1, 254), namespace=ns,
        initial_position_ned_m=world.vec("initial_position_ned_m", 3, -1e4, 1e4),
        physics_hz=world.integer("physics_hz", 100, 20000),
        control_hz=world.integer("control_hz", 10, 2000),
        rover_body=world.string("rover_body"),
        platform_half_size_m=world.num("platform_half_size_m", 0.01, 10.0),
        disturbance=_disturbance(top.table("disturbance")),
        attitude_estimate=_attitude_estimate(top.table("attitude_estimate")),
        mocap_rate_hz=mocap_rate_hz, mocap=mocap,
        origin=_origin(top.table("origin")),
        ports=_ports(top.table("mavlink"), ("gcs_port", "gcs_local_port", "api_port",
                                            "api_local_port", "bridge_port")),
        rates=_rates(top.table("rates"), RATE_KEYS),
        settings=_settings(top.table("failsafe"), top.table("flight")),
        zenoh=_zenoh(top.table("zenoh")), signing_key=_signing_key(top),
        mocap_out=mocap_source(top.optional_table("mocap_out"), ns, "drone",
                               (POSE_STAMPED,)), **_log(top))
    ident.done(), world.done()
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
    tlog_max_mb: float = 0.0
    tlog_keep: int = 3
    mocap_out: MocapSource = MocapSource()


ROVER_MODES = ("MANUAL", "AUTO", "HOLD")


def load_rover_sitl(path: str | Path, overrides: list[str] | None = None) -> RoverSitlConfig:
    """Load the configuration of the ``sitl-vehicle rover`` process."""
    path = Path(path)
    f = str(path)
    raw = read_toml(path)
    if overrides:
        _apply_overrides({"scenario": raw}, overrides)
    top = _Table(raw, f, "")
    ident, rv = top.table("identity"), top.table("rover")
    traj = _rover(rv.table("path"))
    mocap_rate_hz, mocap = _mocap(top.table("mocap"))
    cfg = RoverSitlConfig(
        file=f, system_id=ident.integer("system_id", 1, 254),
        namespace=ident.string("namespace"), body=ident.string("body"),
        initial_position_ned_m=rv.vec("initial_position_ned_m", 2, -1e4, 1e4),
        platform_z_m=traj.platform_z_m,
        max_speed_mps=rv.num("max_speed_mps", 0.01, 20.0),
        start_mode=rv.string("start_mode", ROVER_MODES),
        failure_injection=rv.boolean("failure_injection", False),
        path=traj, mocap_rate_hz=mocap_rate_hz, mocap=mocap,
        origin=_origin(top.table("origin")),
        ports=_ports(top.table("mavlink"), ("gcs_port", "gcs_local_port", "api_port",
                                            "api_local_port")),
        rates=_rates(top.table("rates"), ("heartbeat", "local_position_ned",
                                          "global_position_int")),
        zenoh=_zenoh(top.table("zenoh")), signing_key=_signing_key(top),
        mocap_out=mocap_source(top.optional_table("mocap_out"), ident.data.get("namespace", ""),
                               str(ident.data.get("body", "rover")), (POSE_STAMPED,)),
        **_log(top))
    ident.done(), rv.done()
    top.seen.add("log")
    top.done()
    return cfg


def load_bridge_sitl(path: str | Path, overrides: list[str] | None = None) -> dict:
    """Load the configuration of the ``sitl-bridge`` process (``configs/sitl/bridge.toml``
    and the guidance file it names, whose landing settings the supervisor uses), as the
    dict bridge/main.py runs on. ``overrides``: ``--set KEY=VALUE`` (``guidance.*`` to
    the guidance file)."""
    path = Path(path)
    f = str(path)
    raw = read_toml(path)
    gpath = path.parent / _Table(raw, f, "").string("guidance")
    tables = {"scenario": raw, "guidance": read_toml(gpath)}
    if overrides:
        _apply_overrides(tables, overrides)
    top = _Table(raw, f, "")
    top.string("guidance")
    ident, link, sup, zt = (top.table(k) for k in ("identity", "mavlink", "supervisor", "zenoh"))
    cfg = {
        "namespace": ident.string("namespace"),
        "system_id": ident.integer("system_id", 1, 254),
        "rover_id": ident.integer("rover_id", 1, 254),
        "drone_body": ident.string("drone_body"),
        "rover_body": ident.string("rover_body"),
        "vehicle_port": link.integer("vehicle_port", 1, 65535),
        "gcs_port": link.integer("gcs_port", 0, 65535),
        "max_age_s": sup.num("max_sample_age_s", 0.001, 10.0),
        "lost_timeout_s": sup.num("lost_timeout_s", 0.01, 10.0),
        "safe_height_m": sup.num("safe_height_m", 0.1, 50.0),
        "stats_hz": sup.num("stats_hz", 0.1, 100.0),
        "zenoh_mode": zt.string("mode", ("peer", "client")),
        "zenoh": _zenoh(_Table({k: zt.data[k] for k in ("listen", "connect", "config")
                                if k in zt.data},
                               f, "zenoh")),
        "landing": _guidance(_Table(tables["guidance"], str(gpath), "")).landing,
        "signing_key": _signing_key(top),
    }
    zt.seen.update({"listen", "connect", "config"})
    for t in (ident, link, sup, zt):
        t.done()
    srcs = top.optional_table("source")          # [source.drone], [source.rover]
    cfg["sources"] = {b: mocap_source(None if srcs is None else srcs.optional_table(b),
                                      cfg["namespace"], cfg[f"{b}_body"])
                      for b in ("drone", "rover")}
    if srcs is not None:
        srcs.done()
    top.done()
    return cfg
