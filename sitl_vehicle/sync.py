"""Lockstep: one simulated clock for the drone, the rover and the bridge, as PX4 SITL
and its simulators share one (a paused process, a busy machine or a breakpoint
changes nothing; ``--speed max`` runs as fast as the machine allows).

The drone process is the clock. Each tick k it publishes its own motion capture and
then ``<ns>/lockstep/tick`` (k, t, the sequence number of its last pose, its state);
the rover steps its world to that time, publishes its motion capture and then
``<ns>/lockstep/done/rover``; the bridge, once it has relayed every pose both named,
runs its landing supervisor at t and sends the vehicle the marker NAMED_VALUE_INT
``LOCKSTEP`` = k over the same MAVLink link as the poses; the drone steps its flight
core and its plant only then. zenoh delivers a session's samples in order, and one
UDP link on loopback keeps its order, so every pose of tick k is in before the step.
The drone's world steps on the rover's truth of the tick before (the platform), which
comes to it straight from the rover, not through the bridge: the rover's 'done' names
its time, and the drone waits for it at the next tick (up to SEQ_WAIT_S).

A ground station may take part too (``gcs mission run``: token ``gcs``): the drone then
sends it NAMED_VALUE_INT ``TICK`` = k on the ground-station link before each tick and
waits for its ``LOCKSTEP`` marker, so a scripted mission's commands land on the same
tick every run.

Who takes part is known from zenoh liveliness tokens (``<ns>/lockstep/alive/<name>``):
a process that dies drops its token at once (its TCP link closes), and the others go
on without it (the failsafes then act in vehicle time); one that is only paused keeps
it, and is waited for up to a bound (``--lockstep-timeout``, 20 s by default), after
which it is declared lost. A process that (re)appears is waited for again from the
next tick on.
"""
from __future__ import annotations

import json
import math
import threading
import time

MARKER_NAME = "LOCKSTEP"         # NAMED_VALUE_INT from the bridge (or a gcs): tick done
TICK_NAME = "TICK"               # NAMED_VALUE_INT to a ground station that takes part
DEFAULT_TIMEOUT_S = 20.0         # a paused participant is waited for this long (wall)


RESEND_S = 0.1                   # a tick not answered this long is published again
# a pose (or the rover's truth) named by a tick but not seen is given up after this (wall
# time). On loopback it is never lost, only late: at 0.25 s, beside three other test
# workers (0.7x real time) the rover's truth of one tick came later, the drone's world
# stepped on the one before, and a seeded flight moved by 0.02 mm after its touchdown
SEQ_WAIT_S = 2.0


def publisher(zs, key: str):
    """A publisher that never drops (reliable, blocking on congestion): a dropped pose
    or tick would stall the lockstep until its bound."""
    import zenoh
    return zs.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                reliability=zenoh.Reliability.RELIABLE)


def tick_key(ns: str) -> str:
    return f"{ns}/lockstep/tick"


def done_key(ns: str, who: str) -> str:
    return f"{ns}/lockstep/done/{who}"


def alive_key(ns: str, who: str) -> str:
    return f"{ns}/lockstep/alive/{who}"


def encode(obj: dict) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode()


def decode(payload) -> dict | None:
    try:
        return decode_bytes(bytes(payload.to_bytes()))
    except AttributeError:
        return None


def decode_bytes(data: bytes) -> dict | None:
    try:
        d = json.loads(data.decode())
    except (ValueError, UnicodeDecodeError, AttributeError):
        return None
    return d if isinstance(d, dict) else None


def parse_speed(text: str) -> float:
    """--speed: a factor in [0.05, 50], or 'max' (as fast as the machine allows)."""
    if str(text).strip().lower() in ("max", "inf"):
        return math.inf
    v = float(text)
    if not 0.05 <= v <= 50:
        raise ValueError("--speed must be within [0.05, 50] or 'max'")
    return v


class Participants:
    """Who is in the lockstep: the liveliness tokens of a namespace, and our own."""

    def __init__(self, zs, ns: str, me: str):
        self.lock = threading.Lock()
        self.alive: set[str] = set()
        self.changed = threading.Event()
        self.prefix = f"{ns}/lockstep/alive/"
        self.token = zs.liveliness().declare_token(alive_key(ns, me))
        self.sub = zs.liveliness().declare_subscriber(f"{self.prefix}*", self._on,
                                                      history=True)

    def _on(self, sample) -> None:
        import zenoh
        who = str(sample.key_expr)[len(self.prefix):]
        with self.lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(who)
            else:
                self.alive.discard(who)
        self.changed.set()

    def has(self, who: str) -> bool:
        with self.lock:
            return who in self.alive

    def close(self) -> None:
        for h in (self.sub, self.token):
            try:
                h.undeclare()
            except Exception:
                pass


class Pacer:
    """Wall-clock pacing of the ticks at ``speed`` times real time (none at 'max').
    Never races to catch up: a tick that is late (a pause, a slow peer) moves the
    schedule, so vehicle time simply waited."""

    def __init__(self, dt_s: float, speed: float):
        self.period = dt_s / speed if math.isfinite(speed) else 0.0
        self.next = time.monotonic()

    def wait(self) -> None:
        if self.period <= 0.0:
            return
        now = time.monotonic()
        if now < self.next:
            time.sleep(self.next - now)
            self.next += self.period
        else:
            late = now - self.next
            self.next = now + self.period if late > self.period else self.next + self.period
