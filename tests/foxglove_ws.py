"""A client of Foxglove's WebSocket protocol (as the Foxglove app speaks it): the
server's advertise, subscribe to topics by name, then binary MessageData frames
(opcode 1, subscription id u32, log time u64 ns, payload), all little endian."""
from __future__ import annotations

import json
import struct
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def collect(url: str, topics: list[str], seconds: float, connect_timeout: float = 10.0,
            min_count: int = 0, max_seconds: float | None = None):
    """({topic: [log time ns, ...]}, {topic: schemaName}) received for ``seconds`` (wall)
    after subscribing to ``topics``, and on (up to ``max_seconds``) until every topic
    has ``min_count`` messages (a loaded machine's slower vehicle clock)."""
    from websockets.sync.client import connect
    got: dict[str, list[int]] = {t: [] for t in topics}
    schemas: dict[str, str] = {}
    with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=connect_timeout,
                 max_size=None) as ws:
        channels: dict[str, dict] = {}
        t_end = time.monotonic() + connect_timeout
        while not all(t in channels for t in topics):      # advertised as they appear
            if time.monotonic() > t_end:
                raise AssertionError(f"not advertised within {connect_timeout} s: "
                                     f"{sorted(set(topics) - set(channels))} "
                                     f"(advertised: {sorted(channels)})")
            try:
                msg = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(msg, str):
                d = json.loads(msg)
                if d.get("op") == "advertise":
                    for c in d["channels"]:
                        channels[c["topic"]] = c
        subs = {i + 1: t for i, t in enumerate(topics)}
        for t in topics:
            schemas[t] = channels[t].get("schemaName", "")
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()]}))
        t0 = time.monotonic()
        t_end, t_max = t0 + seconds, t0 + max(seconds, max_seconds or seconds)
        while time.monotonic() < t_end or (
                time.monotonic() < t_max and min(map(len, got.values())) < min_count):
            try:
                msg = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(msg, bytes) and msg[:1] == b"\x01":
                sub, log_ns = struct.unpack_from("<IQ", msg, 1)
                if sub in subs:
                    got[subs[sub]].append(log_ns)
    return got, schemas
