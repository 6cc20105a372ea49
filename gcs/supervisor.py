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
