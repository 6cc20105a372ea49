"""STATUSTEXT as PX4 sends it, for every process of ours (drone, rover, bridge): text
longer than the 50-byte field goes out in chunks that share an id (1-65535) with
chunk_seq 0, 1, ... (MAVLink's reassembly rule: a chunk shorter than 50 bytes, or a
NUL, ends it), so pymavlink, MAVProxy and QGroundControl show the whole line. Warnings
are rate-limited (a flood of bad input cannot flood the ground station); what is held
back is counted and reported once a second."""
from __future__ import annotations

import time

from pymavlink.dialects.v20 import common as M

SEVERITY = {"emergency": M.MAV_SEVERITY_EMERGENCY, "alert": M.MAV_SEVERITY_ALERT,
            "critical": M.MAV_SEVERITY_CRITICAL, "error": M.MAV_SEVERITY_ERROR,
            "warning": M.MAV_SEVERITY_WARNING, "notice": M.MAV_SEVERITY_NOTICE,
            "info": M.MAV_SEVERITY_INFO, "debug": M.MAV_SEVERITY_DEBUG}
MAX_TEXT = 200
CHUNK = 50


def statustext_messages(text: str, severity: str, chunk_id: int) -> list:
    """The STATUSTEXT message(s) of one line; chunk_id is used when it takes several."""
    text = text[:MAX_TEXT]
    raw = text.encode("utf-8", "replace")
    chunks = [raw[i:i + CHUNK] for i in range(0, len(raw), CHUNK)] or [b""]
    if len(chunks) > 1 and len(chunks[-1]) == CHUNK:
        chunks.append(b"")            # an exact multiple of 50: an empty chunk ends it
    sid = (chunk_id % 65535) + 1 if len(chunks) > 1 else 0
    return [M.MAVLink_statustext_message(SEVERITY[severity], ch, sid, i)
            for i, ch in enumerate(chunks)]


class Announcer:
    """say(): to the console (with the caller's time) and, as STATUSTEXT, to ``send``."""

    def __init__(self, prefix: str, send, clock, warnings_per_s: int = 10):
        self.prefix, self.send, self.clock = prefix, send, clock
        self.limit = warnings_per_s
        self._window, self._count, self._suppressed = 0.0, 0, 0
        self._next_id = 0

    def say(self, text: str, severity: str = "info") -> None:
        if severity == "warning" and not self._allow():
            return
        text = text[:MAX_TEXT]
        print(f"[{self.prefix}{self.clock():8.2f}] {severity.upper()}: {text}", flush=True)
        self._next_id += 1
        for m in statustext_messages(text, severity, self._next_id):
            self.send(m)

    def _allow(self) -> bool:
        now = time.monotonic()
        if now - self._window >= 1.0:
            if self._suppressed:
                n, self._suppressed = self._suppressed, 0
                self._window, self._count = now, 0
                self.say(f"{n} more warnings suppressed in the last second", "notice")
            self._window, self._count = now, 0
        self._count += 1
        if self._count > self.limit:
            self._suppressed += 1
            return False
        return True
