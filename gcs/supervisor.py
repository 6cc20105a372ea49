"""The bridge's side over zenoh: one zenoh session per process, and the landing
supervisor's requests (land, abort, status)."""
from __future__ import annotations

from sitl_vehicle.zenoh_io import open_session, query_json

from .common import CliError

_ZS: dict = {}


def zenoh_session(session: dict):
    """One zenoh session per process, to the bridge (opening one per request would
    make every peer handle a new connection each time)."""
    key = session["ports"]["z_bridge"]
    if key not in _ZS:
        _ZS[key] = open_session((), [f"tcp/127.0.0.1:{key}"])
    return _ZS[key]


def close_zenoh() -> None:
    for zs in _ZS.values():
        try:
            zs.close()
        except Exception:
            pass
    _ZS.clear()


def supervisor_request(session: dict, payload: dict, timeout: float = 5.0) -> dict:
    r = query_json(zenoh_session(session), f"{session['namespace']}/landing/request",
                   payload, timeout)
    if r is not None:
        return r
    raise CliError("no answer from the landing supervisor (is sitl-bridge running?)")


def supervisor_state(session: dict) -> dict:
    return supervisor_request(session, {"action": "status"})["state"]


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
        self.subs = [zs.declare_subscriber(f"{ns}/truth/{drone}/state", cb("drone")),
                     zs.declare_subscriber(f"{ns}/truth/{rover}/state", cb("rover"))]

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
