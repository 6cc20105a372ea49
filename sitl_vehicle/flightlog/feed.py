"""What the processes say, as flight-log channels (channels.py): the world's truth, the
motion capture, the landing supervisor's state and the bridge's statistics (zenoh), and
the vehicle's MAVLink telemetry (mode, estimates, the EHGO stream). One feed for the
live recorder (live.py) and the conversion of a run folder (export.py). Times are
vehicle time: the truth's stamps, MAVLink's time_boot_ms / time_usec."""
from __future__ import annotations

import math

from sitl_vehicle.core.modes import FlightMode
from sitl_vehicle.flightlog.channels import FlightLog

LANDED = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}


def mode_name(custom_mode: int) -> str:
    try:
        return FlightMode.from_custom_mode(custom_mode).px4_name
    except ValueError:
        return f"custom {custom_mode}"


class Feed:
    def __init__(self, log: FlightLog, drone_id: int = 1, rover_id: int = 2):
        self.log = log
        self.drone_id, self.rover_id = drone_id, rover_id
        self.now_ns = 0                          # vehicle time: the latest drone truth
        self.truth: dict[str, tuple] = {}        # body -> (p, v)
        self.q: dict[str, tuple] = {}            # body -> its latest attitude (mocap)
        self.ehgo: dict = {}
        self.mode = {"mode": None, "armed": None, "landed": None}
        self.phase = "idle"
        self.z_offset_m = 1.0

    # ------------------------------------------------------------------ zenoh
    def on_truth(self, body: str, t_us: int, p, v) -> None:
        t_ns = int(t_us) * 1000
        if body == "drone":
            self.now_ns = max(self.now_ns, t_ns)
        self.truth[body] = (tuple(p), tuple(v))
        if body == "rover":
            self._target()
        self.log.pose(body, "truth", t_ns, tuple(p), self.q.get(body, (1.0, 0.0, 0.0, 0.0)))

    def on_mocap(self, body: str, pose) -> None:
        self.q[body] = tuple(pose.q_wxyz)
        self.log.pose(body, "mocap", int(pose.t_us) * 1000, tuple(pose.p_ned_m),
                      tuple(pose.q_wxyz))

    def on_landing_state(self, d: dict, t_ns: int | None = None) -> None:
        self.phase = str(d.get("phase", self.phase))
        if isinstance(d.get("z_offset_m"), (int, float)):
            self.z_offset_m = float(d["z_offset_m"])
        self._target()
        self.log.record("/supervisor/state", self.now_ns if t_ns is None else t_ns,
                        {k: d.get(k) for k in ("phase", "z_offset_m", "t_request_s",
                                               "t_handoff_s", "t_touchdown_s", "reason",
                                               "result", "landing_rule_phase")}
                        | {"touchdown_error_m": _vec(d.get("touchdown_error_m"))})

    def on_bridge_stats(self, d: dict, t_ns: int | None = None) -> None:
        out = {"t_s": d.get("t_s")}
        for body in ("drone", "rover"):
            s = d.get(body) or {}
            out[body] = {k: _num(s.get(k)) for k in ("rate_hz", "age_s", "forwarded",
                                                     "decode_errors", "wrong_frame", "stale")}
        self.log.record("/mocap/stats", self.now_ns if t_ns is None else t_ns, out)

    def _target(self) -> None:
        """The z-offset target: the platform z_offset above, while the supervisor works."""
        r = self.truth.get("rover")
        self.log.target = None if r is None or self.phase not in ("approach", "landing") else \
            (r[0][0], r[0][1], r[0][2] - self.z_offset_m)

    # ------------------------------------------------------------------ MAVLink
    def on_mavlink(self, m) -> None:
        if m.get_srcSystem() != self.drone_id or m.get_srcComponent() != 1:
            return
        t = m.get_type()
        if t == "HEARTBEAT":
            self.mode.update(mode=mode_name(m.custom_mode), armed=bool(m.base_mode & 128))
            self.log.record("/vehicle/mode", self.now_ns, dict(self.mode))
        elif t == "EXTENDED_SYS_STATE":
            self.mode["landed"] = LANDED.get(m.landed_state, str(m.landed_state))
        elif t == "LOCAL_POSITION_NED":
            t_ns = int(m.time_boot_ms) * 1_000_000
            p, v = (m.x, m.y, m.z), (m.vx, m.vy, m.vz)
            tp, tv = self.truth.get("drone", ((math.nan,) * 3, (math.nan,) * 3))
            self.log.record("/drone/estimate", t_ns, {
                "t_s": m.time_boot_ms / 1000.0, "p_est": list(p), "p_true": _vec(tp),
                "v_est": list(v), "v_true": _vec(tv),
                "p_err_m": _num(math.dist(p, tp)) if all(map(math.isfinite, tp)) else None})
        elif t == "DEBUG_VECT":
            name = m.name if isinstance(m.name, str) else m.name.decode(errors="replace")
            name = name.rstrip("\x00")
            key = {"SIG_RHO": "sigma_rho_hat", "VSIG_XI": "varsigma_xi_hat",
                   "ROV_VEL": "rover_v_hat"}.get(name)
            if key:
                self.ehgo[key] = [m.x, m.y, m.z]
            if name == "ROV_JERK" and self.ehgo:      # the last of the stream's five
                rv = self.truth.get("rover", (None, (math.nan,) * 3))[1]
                self.log.record("/drone/ehgo", int(m.time_usec) * 1000,
                                {"t_s": m.time_usec / 1e6, **self.ehgo,
                                 "rover_v_true": _vec(rv)})
        elif t == "NAMED_VALUE_FLOAT":
            name = m.name if isinstance(m.name, str) else m.name.decode(errors="replace")
            if name.rstrip("\x00") == "EHGO_RES":
                self.ehgo["residual_m"] = float(m.value)


def _num(v):
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def _vec(v):
    return None if v is None else [_num(x) for x in v]
