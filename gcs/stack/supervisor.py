"""The bridge's side over zenoh: one zenoh session per process, and the landing
supervisor's requests (land, abort, status)."""
from __future__ import annotations

import json
import math
import time

from sitl_vehicle.zenoh_io import open_session, query_json

from gcs.common import CliError

_ZS: dict = {}


def zenoh_session(session: dict):
    """One zenoh session per process, to the bridge (opening one per request would
    make every peer handle a new connection each time)."""
    if "z_bridge" not in session.get("ports", {}):
        raise CliError("this needs a 'gcs up' session: the landing supervisor and the "
                       "lockstep are reached over zenoh (with --connect: 'land --on-rover "
                       "--direct' is the vehicle's own precision landing)")
    key = session["ports"]["z_bridge"]
    if key not in _ZS:
        from gcs.stack.secure import config_for, endpoint
        p = session["ports"]
        _ZS[key] = open_session((), [endpoint(session, p[k]) for k in ("z_bridge", "z_drone",
                                                                       "z_rover") if k in p],
                                config=config_for(session, "gcs"))
    return _ZS[key]


class LockstepGcs:
    """A scripted mission's ground station in the lockstep (sitl_vehicle/sync.py): its
    liveliness token makes the vehicle wait for its answer to every tick, so the
    mission's commands land on the same ticks whatever the machine's load."""

    def __init__(self, session: dict, g):
        from sitl_vehicle.sync import Participants
        self.g = g
        self.peers = Participants(zenoh_session(session), session["namespace"], "gcs")
        g.lockstep = True
        t_end = time.monotonic() + 10.0           # in from the vehicle's next tick on
        n = g.ticks
        while g.ticks == n and time.monotonic() < t_end:
            g.pump(0.05)

    def close(self) -> None:
        self.g.leave_lockstep()
        self.peers.close()


def close_zenoh(session: dict | None = None) -> None:
    """Close this process's zenoh sessions (with ``session``: only that system's)."""
    keys = list(_ZS) if session is None else \
        [k for k in (session.get("ports", {}).get("z_bridge"),) if k in _ZS]
    for k in keys:
        try:
            _ZS.pop(k).close()
        except Exception:
            pass


def supervisor_request(session: dict, payload: dict, timeout: float = 5.0) -> dict:
    r = query_json(zenoh_session(session), f"{session['namespace']}/landing/request",
                   payload, timeout)
    if r is not None:
        return r
    raise CliError("no answer from the landing supervisor (is sitl-bridge running?)")


def supervisor_state(session: dict) -> dict:
    return supervisor_request(session, {"action": "status"})["state"]


TOUCHDOWN_DEFINITION = ("the drone's position (the point of the airframe that rests on "
                        "the surface) minus the centre of the platform's top, NED, from the "
                        "world's truth at the first contact")


class TouchdownLog:
    """The touchdowns the vehicle's world records (<ns>/truth/drone/touchdown: where the
    drone was relative to the platform's top centre at the first contact, 1 kHz): the
    one touchdown error every command prints (TOUCHDOWN_DEFINITION). Open it before the
    landing: a touchdown is published once."""

    def __init__(self, session: dict, drone: str = "drone"):
        self.events: list[dict] = []

        def on(sample):
            try:
                self.events.append(json.loads(bytes(sample.payload.to_bytes())))
            except ValueError:
                pass
        self.sub = zenoh_session(session).declare_subscriber(
            f"{session['namespace']}/truth/{drone}/touchdown", on)

    def on_rover(self, wait_s: float = 0.0) -> list[float] | None:
        """Drone minus platform top (NED, m) at the last touchdown on the rover, or None;
        waiting up to ``wait_s`` of wall time for one (it is published at the contact,
        seconds before the supervisor reports the landing: a bound, not a pace)."""
        t_end = time.monotonic() + wait_s
        while True:
            ev = [e for e in self.events if e.get("kind") == "landed_on_rover"]
            if ev or time.monotonic() >= t_end:
                return ev[-1]["rel_ned_m"] if ev else None
            time.sleep(0.02)

    def close(self) -> None:
        try:
            self.sub.undeclare()
        except Exception:
            pass


def touchdown_line(err_m: list[float], source: str, result: dict | None = None) -> str:
    """The touchdown error as every command prints it: cm, to the JSON's 0.01 mm."""
    h = math.hypot(err_m[0], err_m[1])
    text = (f"landed on the rover: touchdown error [{err_m[0] * 100:.3f}, "
            f"{err_m[1] * 100:.3f}, {err_m[2] * 100:.3f}] cm ({h * 100:.3f} cm horizontal"
            f"{'' if source == 'truth' else ', ' + source})")
    if result and result.get("t_handoff_s") is not None:
        text += (f", handoff {result['t_handoff_s'] - result['t_request_s']:.1f} s and "
                 f"touchdown {result['t_touchdown_s'] - result['t_request_s']:.1f} s after "
                 "the request")
    return text


class TruthWatch:
    """The truth of drone and rover as the vehicles publish it on zenoh (not what the
    autopilot estimates): for a mission's touchdown error."""

    def __init__(self, session: dict, drone: str = "drone", rover: str = "rover"):
        from sitl_vehicle.codecs import DecodeError, decode_truth
        self.latest: dict[str, object] = {}
        zs = zenoh_session(session)
        ns = session["namespace"]

        def cb(name):
            def on(sample):
                try:
                    self.latest[name] = decode_truth(bytes(sample.payload.to_bytes()))
                except DecodeError:
                    pass
            return on
        self.touchdowns: list[dict] = []

        def on_touchdown(sample):
            try:
                self.touchdowns.append(json.loads(bytes(sample.payload.to_bytes())))
            except ValueError:
                pass
        self.subs = [zs.declare_subscriber(f"{ns}/truth/{drone}/state", cb("drone")),
                     zs.declare_subscriber(f"{ns}/truth/{rover}/state", cb("rover")),
                     zs.declare_subscriber(f"{ns}/truth/{drone}/touchdown", on_touchdown)]

    def touchdown(self) -> list[float] | None:
        """Drone minus the platform's top centre (NED, m) at the last touchdown on the
        rover, as the vehicle's world recorded it at the contact, or None."""
        on_rover = [e for e in self.touchdowns if e.get("kind") == "landed_on_rover"]
        return on_rover[-1]["rel_ned_m"] if on_rover else None

    def relative(self) -> list[float] | None:
        """Drone minus rover platform top (NED, m) now, or None."""
        d, r = self.latest.get("drone"), self.latest.get("rover")
        if d is None or r is None:
            return None
        return [round(a - b, 5) for a, b in zip(d.p_ned_m, r.p_ned_m)]

    def close(self) -> None:
        for s in self.subs:
            try:
                s.undeclare()
            except Exception:
                pass
