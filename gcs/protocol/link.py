"""The ground station's MAVLink link (pymavlink): a client of the session's link process
(gcs/protocol/router.py), or any pymavlink connection (``--connect URL``: udpin:, udpout:, tcp:,
serial:); it sends its own heartbeat and waits for answers with bounded timeouts.

pymavlink rather than MAVSDK for commands: every refusal arrives as a STATUSTEXT reason
beside the COMMAND_ACK, custom commands (DO_FOLLOW, NAV_LAND param2 = 2) and signing need
it, and one library keeps the waits uniform. MAVSDK 4.x drives the same vehicle in the
test suite.
"""
from __future__ import annotations

import math
import os
import time
from collections import deque

os.environ.setdefault("MAVLINK20", "1")
# mavutil loads its default dialect, "all" (every dialect's messages: a second of CPU on
# a busy machine), at import; every connection here is "common"
os.environ.setdefault("MAVLINK_DIALECT", "common")
from pymavlink import mavutil  # noqa: E402

from sitl_vehicle.sync import MARKER_NAME, TICK_NAME  # noqa: E402
from pymavlink.dialects.v20 import common as M  # noqa: E402

from sitl_vehicle.core.modes import FlightMode, LandedState, MavResult  # noqa: E402

GCS_SYSID = 255                                # the usual ground-station system id
GCS_COMPID = M.MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT = M.MAV_COMP_ID_AUTOPILOT1           # the component commands go to


def mode_name(custom_mode: int) -> str:
    """The PX4 name of a HEARTBEAT custom_mode ("AUTO.LOITER"), or "main/sub"."""
    try:
        return FlightMode.from_custom_mode(custom_mode).px4_name
    except ValueError:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return f"{main}/{sub}"


def landed_name(landed_state: int) -> str:
    """MAV_LANDED_STATE in words ("on ground"), or "?"."""
    try:
        state = LandedState(landed_state)
    except ValueError:
        return "?"
    if state is LandedState.TAKEOFF:
        return "taking off"                    # as gcs has always printed it
    return state.name.replace("_", " ").lower()


def result_name(result: int) -> str:
    """MAV_RESULT in words ("temporarily rejected"), or the number."""
    try:
        return MavResult(result).name.replace("_", " ").lower()
    except ValueError:
        return str(result)


def armed(heartbeat) -> bool:
    return bool(heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


VEHICLE_TIME_TYPES = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYSTEM_TIME")
STALLED_S = 30.0          # vehicle time not moving this long (wall s): the vehicle is gone


class VehicleTimer:
    """A wait measured in the vehicle's own time (its time_boot_ms), which runs at
    whatever pace the lockstep allows: slower on a busy machine, paused with a paused
    process, far faster at --speed max. A bound in wall time only catches a vehicle
    whose time stopped for STALLED_S."""

    def __init__(self, g: "GcsLink", sysid: int, seconds: float, fresh: bool = False):
        """``fresh``: count from the first message heard after now, not from the last
        one heard (a reader that left its socket unread: what is queued is seconds old,
        and past a full buffer the vehicle's time then jumps)."""
        self.g, self.sysid, self.seconds, self.fresh = g, sysid, seconds, fresh
        self.wall0 = time.monotonic()
        self.t0 = None if fresh else g.vehicle_s(sysid)

    def elapsed(self) -> float:
        heard = self.g.vehicle_ms.get(self.sysid)
        if heard is None or (self.fresh and self.t0 is None and heard[1] <= self.wall0):
            return 0.0
        now = heard[0] / 1000.0
        if self.t0 is None:
            self.t0 = now
        return now - self.t0

    def expired(self) -> bool:
        if self.elapsed() >= self.seconds:
            return True
        heard = self.g.vehicle_ms.get(self.sysid)
        last = heard[1] if heard is not None else self.wall0
        return time.monotonic() - max(last, self.wall0) > STALLED_S


def link_id_for_client() -> int:
    """A MAVLink 2 signing link id of this process's own (20-249): signed streams are
    told apart by (link id, sysid, compid), so two ground stations at once never have
    their timestamps taken for replays of each other's."""
    return 20 + os.getpid() % 230


URL_SCHEMES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "serial:")


def open_connection(url: str, sysid: int = GCS_SYSID):
    """A pymavlink connection for a gcs URL: udpin:HOST:PORT (listen), udpout:HOST:PORT
    (send first), tcp:HOST:PORT, serial:DEVICE[:BAUD]."""
    if not url.startswith(URL_SCHEMES):
        raise ValueError(f"{url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT "
                         "or serial:DEVICE[:BAUD]")
    kw = dict(source_system=sysid, source_component=GCS_COMPID, dialect="common")
    if url.startswith("serial:"):
        dev, _, baud = url[len("serial:"):].partition(":")
        if not dev or (baud and not baud.isdigit()):
            raise ValueError(f"{url!r}: expected serial:DEVICE[:BAUD], e.g. "
                             "serial:/dev/ttyACM0:57600")
        return mavutil.mavlink_connection(dev, baud=int(baud or 57600), **kw)
    host, _, port = url.split(":", 1)[1].rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"{url!r}: expected SCHEME:HOST:PORT")
    try:
        return mavutil.mavlink_connection(url, **kw)
    except OSError as e:
        raise ValueError(f"{url!r}: {e.strerror or e}") from None


class GcsLink:
    def __init__(self, port: int = 14550, sysid: int = GCS_SYSID, speed: float = 1.0,
                 url: str | None = None):
        self.m = open_connection(url or f"udpin:127.0.0.1:{port}", sysid)
        self.speed = speed
        self.texts: list[str] = []
        self.text_log: list[tuple[float, int, str]] = []
        self._chunks: dict[tuple, dict[int, str]] = {}
        self.vehicle_ms: dict[int, tuple[int, float]] = {}   # sysid: (time_boot_ms, wall)
        self.lockstep = False     # answer the vehicle's lockstep ticks (gcs mission run)
        self.clock_sysid = 1      # whose ticks (the drone's)
        self.ticks = 0
        self._staged: list = []             # lockstep: read, not yet released (this tick)
        self._ready: deque = deque()        # lockstep: released, not yet handed out
        self._pending_tick = None           # lockstep: the TICK released, not yet answered
        self.last: dict[tuple[int, str], object] = {}
        self._last_hb = 0.0

    def first_autopilots(self, timeout: float) -> dict[int, int]:
        """The systems heard with an autopilot (sysid: MAV_TYPE) within ``timeout`` s,
        waiting 1.5 s more after the first for the others."""
        found: dict[int, int] = {}
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            msg = self.pump(0.1)
            if msg is not None and msg.get_type() == "HEARTBEAT" and \
                    msg.autopilot != M.MAV_AUTOPILOT_INVALID and msg.type != M.MAV_TYPE_GCS:
                if not found:
                    t_end = min(t_end, time.monotonic() + 1.5)
                found.setdefault(msg.get_srcSystem(), msg.type)
        return found

    def vehicle_s(self, sysid: int = 1) -> float | None:
        """The vehicle's time (s since its start) from its latest telemetry."""
        v = self.vehicle_ms.get(sysid)
        return None if v is None else v[0] / 1000.0

    def close(self) -> None:
        try:
            self.m.close()
        except Exception:
            pass

    def heartbeat(self) -> None:
        self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._last_hb = time.monotonic()

    def _note(self, msg) -> None:
        key = (msg.get_srcSystem(), msg.get_type())
        self.last[key] = msg
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None and msg.get_type() in VEHICLE_TIME_TYPES:
            self.vehicle_ms[msg.get_srcSystem()] = (tb, time.monotonic())
        if self.lockstep and self._is_tick(msg):
            # a lockstep tick (sitl_vehicle/sync.py), the last of its batch: answered
            # at the next pump, after whatever the caller sends on what it has read
            self._pending_tick = msg
            self.vehicle_ms[msg.get_srcSystem()] = (msg.time_boot_ms, time.monotonic())
            self.ticks += 1
        if msg.get_type() == "STATUSTEXT":
            text = self._reassemble(msg)
            if text is not None:
                self.texts.append(text)
                self.text_log.append((time.time(), msg.get_srcSystem(), text))
                del self.text_log[:-50]

    def _reassemble(self, msg) -> str | None:
        """A whole STATUSTEXT line: chunks of one id (chunk_seq 0, 1, ...) are joined
        until one shorter than the 50-byte field; a line without an id is whole."""
        sid = getattr(msg, "id", 0)
        if not sid:
            return msg.text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), sid)
        parts = self._chunks.setdefault(key, {})
        parts[getattr(msg, "chunk_seq", 0)] = msg.text
        if len(msg.text.encode("utf-8", "replace")) >= 50:
            if len(self._chunks) > 20:          # ends lost on the way: forget the oldest
                self._chunks.pop(next(iter(self._chunks)))
            return None
        del self._chunks[key]
        return "".join(parts[i] for i in sorted(parts))

    def pump(self, timeout: float = 0.1):
        """Read one message (or none within timeout), keeping the heartbeat going."""
        if time.monotonic() - self._last_hb > 0.5:
            self.heartbeat()
        if self.lockstep:
            return self._pump_lockstep(timeout)
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is not None and msg.get_type() != "BAD_DATA":
            self._note(msg)
            return msg
        return None

    def _is_tick(self, msg) -> bool:
        if msg.get_type() != "NAMED_VALUE_INT" or msg.get_srcSystem() != self.clock_sysid:
            return False
        name = msg.name if isinstance(msg.name, str) else msg.name.decode("ascii", "replace")
        return name.rstrip("\x00") == TICK_NAME

    def _pump_lockstep(self, timeout: float):
        """In the lockstep the messages are handed out a tick at a time: everything that
        came before the vehicle's TICK k (its outputs of tick k-1 and, first, what the
        other systems and components sent meanwhile: the rover's answers, the bridge's
        texts, whose arrival among the vehicle's messages is the machine's timing), then
        the TICK. It is answered only when the caller asks for more, and the next batch
        is then awaited whole (up to STALLED_S of wall time, the vehicle's own lockstep
        bound being shorter): what the caller sends or asks the bridge on what it has
        read lands on tick k every run, and what it reads does not depend on which
        process was faster."""
        if not self._ready:
            answered = self.answer_tick()
            self._read_batch(STALLED_S if answered else timeout)
        if not self._ready:
            return None
        msg = self._ready.popleft()
        self._note(msg)
        return msg

    def _read_batch(self, bound_s: float) -> None:
        t_end = time.monotonic() + bound_s
        while True:
            if time.monotonic() - self._last_hb > 0.5:
                self.heartbeat()
            rem = t_end - time.monotonic()
            msg = self.m.recv_match(blocking=True, timeout=min(max(rem, 0.0), 0.5))
            if msg is None or msg.get_type() == "BAD_DATA":
                if rem <= 0.0:
                    return
                continue
            self._staged.append(msg)
            if self._is_tick(msg):
                clock = (self.clock_sysid, AUTOPILOT)
                mine = [m for m in self._staged
                        if (m.get_srcSystem(), m.get_srcComponent()) == clock]
                others = sorted((m for m in self._staged
                                 if (m.get_srcSystem(), m.get_srcComponent()) != clock),
                                key=lambda m: (m.get_srcSystem(), m.get_srcComponent()))
                self._ready.extend(others + mine)
                self._staged = []
                return
            if rem <= 0.0:
                return

    def answer_tick(self) -> bool:
        """Answer the last TICK handed out (LOCKSTEP = k): the vehicle steps on."""
        t = self._pending_tick
        if t is None:
            return False
        self._pending_tick = None
        self.m.mav.named_value_int_send(t.time_boot_ms, MARKER_NAME.encode(), t.value)
        return True

    def leave_lockstep(self) -> None:
        """Out of the lockstep: the last tick answered, what was read handed out as it
        comes (the vehicle drops us from its ticks when our token goes)."""
        self.answer_tick()
        self.lockstep = False
        for msg in [*self._ready, *self._staged]:
            self._note(msg)
        self._ready.clear()
        self._staged = []

    def drain(self, timeout: float = 0.2) -> None:
        """Read everything queued (waiting up to timeout for the first message), so
        what is kept in ``last`` is current, not a backlog from seconds ago."""
        if self.lockstep:           # to the end of this tick's batch (its TICK)
            n = self.ticks
            while self.ticks == n and self.pump(timeout) is not None:
                pass
            return
        self.pump(timeout)
        for _ in range(10000):
            if self.pump(0.0) is None:
                return

    def _timer(self, timeout: float):
        """A wait's end: in the lockstep, ``timeout`` seconds of the vehicle's time
        (a wait that ended on the wall clock would let a loaded machine change the
        tick the next command lands on); else of wall time."""
        if self.lockstep:
            timer = VehicleTimer(self, self.clock_sysid, timeout)
            return timer.expired
        t_end = time.monotonic() + timeout
        return lambda: time.monotonic() >= t_end

    def recv(self, types, timeout: float, sysid: int = 1, cond=None):
        expired = self._timer(timeout)
        while not expired():
            msg = self.pump(0.1)
            if msg is None or msg.get_srcSystem() != sysid or msg.get_type() not in types:
                continue
            if cond is None or cond(msg):
                return msg
        return None

    def latest(self, typ: str, sysid: int = 1, timeout: float = 3.0):
        if self.lockstep:           # what was read so far, in order: no drain by the clock
            return self.last.get((sysid, typ)) or self.recv([typ], timeout, sysid)
        last = None
        for _ in range(100000):
            msg = self.m.recv_match(blocking=False)
            if msg is None:
                break
            self._note(msg)
            if msg.get_type() == typ and msg.get_srcSystem() == sysid:
                last = msg
        return self.recv([typ], timeout, sysid) or last

    def wait(self, pred, timeout: float, types=("LOCAL_POSITION_NED",), sysid: int = 1):
        return self.recv(list(types), timeout, sysid, cond=pred)

    def _until_ack(self, cmd: int, send, sysid: int, timeout: float):
        """Call ``send()`` every 0.5 s (as MAVSDK retries) until a COMMAND_ACK for
        ``cmd`` arrives; returns its MAV_RESULT, or None. ``self.reason`` holds the
        STATUSTEXTs that came with the answer."""
        self._drop_earlier_acks(cmd, sysid)
        expired = self._timer(timeout)
        n = len(self.texts)
        while not expired():
            send()
            ack = self.recv(["COMMAND_ACK"], min(0.5, timeout), sysid,
                            cond=lambda a: a.command == cmd)
            if ack is not None:
                self.reason = "; ".join(self.texts[n:])
                return ack.result
        self.reason = "no answer"
        return None

    def _drop_earlier_acks(self, cmd: int, sysid: int) -> None:
        """A COMMAND_ACK of ``cmd`` read before the command is sent answers an earlier
        one: a command retried is answered once per copy, and the second answer, left
        unread, was taken for the next command's (ACCEPTED where the vehicle denied).
        What has come is read now (noted as ever; the wait for the answer would pass
        it over too) and such answers dropped; in the lockstep what has come is the
        batch handed out, whose tick is not answered yet."""
        def earlier(m) -> bool:
            return m.get_type() == "COMMAND_ACK" and m.command == cmd and \
                m.get_srcSystem() == sysid
        if self.lockstep:
            keep = [m for m in self._ready if not earlier(m)]
            if len(keep) != len(self._ready):
                for m in self._ready:
                    if earlier(m):
                        self._note(m)
                self._ready = deque(keep)
            return
        for _ in range(100000):
            msg = self.m.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                self._note(msg)

    def command(self, cmd: int, *params, sysid: int = 1, timeout: float = 5.0):
        """COMMAND_LONG; returns the MAV_RESULT, or None without an answer."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        return self._until_ack(
            cmd, lambda: self.m.mav.command_long_send(sysid, AUTOPILOT, cmd, 0, *p), sysid,
            timeout)

    def command_int(self, cmd: int, frame: int, x: int, y: int, z: float, *params,
                    sysid: int = 1, timeout: float = 5.0):
        """COMMAND_INT; returns the MAV_RESULT, or None without an answer."""
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        return self._until_ack(
            cmd, lambda: self.m.mav.command_int_send(sysid, AUTOPILOT, frame, cmd, 0, 0, *p, x,
                                                     y, z),
            sysid, timeout)

    def set_mode(self, main: int, sub: int = 0, sysid: int = 1):
        """MAV_CMD_DO_SET_MODE with a PX4 (main, sub) mode; returns the MAV_RESULT."""
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub,
                            sysid=sysid)

    def set_flight_mode(self, mode: FlightMode, sysid: int = 1):
        return self.set_mode(*mode.value, sysid=sysid)

    def local_position(self, sysid=1, timeout=3.0):
        return self.latest("LOCAL_POSITION_NED", sysid, timeout)


NAN = math.nan
