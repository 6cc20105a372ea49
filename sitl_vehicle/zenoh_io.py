"""A zenoh peer session with explicit endpoints and multicast scouting off (the
transport edge for motion capture, truth and the landing supervisor)."""
from __future__ import annotations

import json
import threading
from collections import deque

import zenoh


def open_session(listen=(), connect=(), mode: str = "peer"):
    """Open a zenoh session. ``mode`` 'peer' (default) or 'client' (to a zenohd
    router named in ``connect``). Scouting by multicast is always off: endpoints
    are explicit, loopback by default."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return zenoh.open(cfg)


class Inbox:
    """Subscriber callbacks run on zenoh's threads; they only append here and the
    100 Hz loop drains it, so the loop never blocks on the network."""

    def __init__(self, maxlen: int = 1000):
        self.q: deque = deque(maxlen=maxlen)
        self.lock = threading.Lock()

    def callback(self, key: str):
        def cb(sample):
            try:
                data = bytes(sample.payload.to_bytes())
            except Exception:
                return
            with self.lock:
                self.q.append((key, str(sample.key_expr), data))
        return cb

    def drain(self) -> list[tuple[str, str, bytes]]:
        with self.lock:
            out = list(self.q)
            self.q.clear()
        return out
