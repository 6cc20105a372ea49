"""A zenoh peer session with explicit endpoints and multicast scouting off (the
transport edge for motion capture, truth and the landing supervisor)."""
from __future__ import annotations

import json
import threading
import time
from collections import deque

import zenoh


def open_session(listen=(), connect=(), mode: str = "peer", config: str | None = None):
    """Open a zenoh session. ``mode`` 'peer' (default), 'client' (to a zenohd
    router named in ``connect``) or 'router' (a router of our own, as zenohd). Scouting by multicast is always off: endpoints
    are explicit, loopback by default. ``config``: a zenoh config file (JSON5) read
    first, e.g. the TLS certificates and access control of a secured session
    (gcs/stack/secure.py writes them); the endpoints and the settings here override it."""
    cfg = zenoh.Config.from_file(str(config)) if config else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    # Reconnect quickly to a peer that restarts (zenoh's default backoff is 1 s,
    # doubling to 4 s): a restarted bridge is back on the network within ~0.5 s.
    cfg.insert_json5("connect/retry", json.dumps(
        {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}))
    # A peer silent for the lease is dropped (and its liveliness tokens with it). A
    # process paused (SIGSTOP, a debugger) for up to the lockstep's bound must stay a
    # participant, so the lease is a minute; one that dies closes its TCP link and is
    # dropped at once all the same.
    cfg.insert_json5("transport/link/tx/lease", "60000")
    return zenoh.open(cfg)


def query_json(zs, key: str, payload: dict, timeout: float = 5.0):
    """A JSON request to a zenoh queryable, retried until ``timeout`` (wall s): a get
    issued while the route to a (re)starting peer is not up yet returns no reply at
    once, so one try is not enough. Returns the decoded reply, or None."""
    t_end = time.monotonic() + timeout
    body = json.dumps(payload).encode()
    while True:
        left = t_end - time.monotonic()
        for rep in zs.get(key, payload=body, timeout=max(0.1, min(2.0, left))):
            if rep.ok is not None:
                return json.loads(bytes(rep.ok.payload.to_bytes()))
        if time.monotonic() + 0.1 > t_end:
            return None
        time.sleep(0.1)


class Inbox:
    """Subscriber callbacks run on zenoh's threads; they only append here and the
    100 Hz loop drains it, so the loop never blocks on the network."""

    def __init__(self, maxlen: int = 1000):
        self.q: deque = deque(maxlen=maxlen)
        self.lock = threading.Lock()
        self.arrived = threading.Event()      # set at every sample (a bounded wait for one)

    def callback(self, key: str):
        def cb(sample):
            try:
                data = bytes(sample.payload.to_bytes())
            except Exception:
                return
            with self.lock:
                self.q.append((key, str(sample.key_expr), data))
            self.arrived.set()
        return cb

    def drain(self) -> list[tuple[str, str, bytes]]:
        with self.lock:
            out = list(self.q)
            self.q.clear()
        return out
