"""The ground-station link process (``gcs link``; ``gcs up`` starts one per system):
it owns the ground-station port the vehicles send to (UDP 14550 + K), sends the ground
station's HEARTBEAT for as long as it lives, and serves any number of clients at once,
as MAVProxy's ``--out`` or mavlink-router do:

* **clients** send to its client port (UDP 14570 + K) from a port of their own: every
  gcs command, ``gcs watch``, ``gcs mission run``, or a MAVSDK/MAVProxy/QGroundControl
  link with ``udpout:127.0.0.1:14570``. A client is served while it has been heard in
  the last CLIENT_TTL_S (they all send their heartbeat at 1-2 Hz).
* **TCP** clients connect to its TCP port (5760 + K), as to mavlink-router's.
* **outs** (``--out udp:HOST:PORT``, repeatable) get the whole stream whether they speak
  or not, and what they send goes to the vehicles.

Frames are forwarded whole (MAVLink 2 signatures stay valid): from the vehicles to every
client, TCP client and out; from those to every vehicle (each takes what is addressed to
it). Each frame is written once into the session's tlog, and the frames lost on the
vehicles' side are counted by sequence number. A status file (JSON) says who is served.

The vehicles' ground-station-loss failsafe then fires when this process goes away, not
when a one-shot command exits.
"""
from __future__ import annotations

import json
import os
import selectors
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

from sitl_vehicle.mavlink.framing import LossCounter, split, split_datagram  # noqa: E402
from sitl_vehicle.mavlink.links import Tlog, setup_signing  # noqa: E402

CLIENT_TTL_S = 5.0        # a client silent this long is no longer sent to
HEARTBEAT_S = 1.0         # the ground station's heartbeat, wall time (as QGroundControl)
STATUS_S = 1.0            # the status file is rewritten this often
ROUTER_COMPID = M.MAV_COMP_ID_MISSIONPLANNER
ROUTER_LINK_ID = 10       # its signing stream (clients sign with other link ids)
RCVBUF = 4 << 20          # at --speed max the vehicles send fast: room for bursts


def _udp(bind: tuple[str, int] | None) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
    if bind is not None:
        s.bind(bind)
    s.setblocking(False)
    return s


@dataclass
class Counts:
    frames_in: int = 0
    frames_out: int = 0
    bad_bytes: int = 0


@dataclass
class Router:
    listen: tuple[str, int]                  # the ground-station port the vehicles send to
    clients_at: tuple[str, int] | None       # UDP clients
    tcp_at: tuple[str, int] | None = None    # TCP clients
    outs: list[tuple[str, int]] = field(default_factory=list)
    vehicles_at: list[tuple[str, int]] = field(default_factory=list)   # known before heard
    tlog: Path | None = None
    status_path: Path | None = None
    signing_key: bytes | None = None
    sysid: int = 255
    tlog_max_mb: float = 0.0                 # rotate the tlog at this size (0: never)

    def __post_init__(self):
        self.sel = selectors.DefaultSelector()
        self.vsock = self._bind_udp(self.listen, "the ground-station port", "vehicle")
        self.csock = self._bind_udp(self.clients_at, "the client port", "client") \
            if self.clients_at else None
        self.tsock = None
        if self.tcp_at:
            self.tsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.tsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                self.tsock.bind(self.tcp_at)
            except OSError as e:
                raise OSError(f"TCP port {self.tcp_at[1]}: {e.strerror}") from None
            self.tsock.listen(8)
            self.tsock.setblocking(False)
            self.sel.register(self.tsock, selectors.EVENT_READ, ("accept", None))
        self.osocks = []
        for addr in self.outs:
            s = _udp(None)
            self.osocks.append((s, addr))
            self.sel.register(s, selectors.EVENT_READ, ("out", addr))
        self.vehicles: dict[tuple[str, int], float] = {a: 0.0 for a in self.vehicles_at}
        self.clients: dict[tuple[str, int], float] = {}
        self.tcp: dict[socket.socket, bytearray] = {}
        self.counts = {"vehicles": Counts(), "clients": Counts(), "outs": Counts(),
                       "tcp": Counts()}
        self.loss = LossCounter()
        self.tlog_w = Tlog(self.tlog, max_mb=self.tlog_max_mb) if self.tlog else None
        self.mav = M.MAVLink(None, srcSystem=self.sysid, srcComponent=ROUTER_COMPID)
        if self.signing_key:
            setup_signing(self.mav, self.signing_key, ROUTER_LINK_ID, sign_outgoing=True)
        self.stop = False
        self.t0 = time.monotonic()

    def _bind_udp(self, addr, what: str, kind: str) -> socket.socket:
        s = _udp(None)
        try:
            s.bind(addr)
        except OSError as e:
            raise OSError(f"{what} udp {addr[1]}: {e.strerror} (another ground station "
                          "or link there?)") from None
        self.sel.register(s, selectors.EVENT_READ, (kind, None))
        return s

    # ------------------------------------------------------------------ forwarding
    def _log(self, frames) -> None:
        if self.tlog_w is not None:
            for f in frames:
                self.tlog_w.write(f.raw)

    def _from_vehicle(self, data: bytes, addr) -> None:
        frames, bad = split_datagram(data)
        c = self.counts["vehicles"]
        c.bad_bytes += bad
        if not frames:
            return
        self.vehicles[addr] = time.monotonic()
        c.frames_in += len(frames)
        for f in frames:
            self.loss.add(f)
        self._log(frames)
        out = b"".join(f.raw for f in frames)
        now = time.monotonic()
        for a, seen in list(self.clients.items()):
            if now - seen > CLIENT_TTL_S:
                del self.clients[a]
                continue
            self._sendto(self.csock, out, a, "clients")
        for s, a in self.osocks:
            self._sendto(s, out, a, "outs")
        for s in list(self.tcp):
            try:
                s.sendall(out)
                self.counts["tcp"].frames_out += len(frames)
            except OSError:
                self._drop_tcp(s)

    def _to_vehicles(self, frames, kind: str) -> None:
        if not frames:
            return
        self.counts[kind].frames_in += len(frames)
        self._log(frames)
        out = b"".join(f.raw for f in frames)
        for a in self.vehicles:
            self._sendto(self.vsock, out, a, "vehicles")

    def _sendto(self, sock, data: bytes, addr, kind: str) -> None:
        try:
            sock.sendto(data, addr)
            self.counts[kind].frames_out += 1
        except OSError:
            pass            # nobody there (yet): a datagram lost, as on a radio

    def _drop_tcp(self, s) -> None:
        self.tcp.pop(s, None)
        try:
            self.sel.unregister(s)
        except (KeyError, ValueError):
            pass
        s.close()

    def _read(self, key) -> None:
        kind, extra = key.data
        sock = key.fileobj
        if kind == "accept":
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            conn.setblocking(False)
            self.tcp[conn] = bytearray()
            self.sel.register(conn, selectors.EVENT_READ, ("tcp", None))
            return
        if kind == "tcp":
            self._read_tcp(sock)
            return
        for _ in range(1000):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if kind == "vehicle":
                self._from_vehicle(data, addr)
                continue
            frames, bad = split_datagram(data)
            cnt = self.counts["clients" if kind == "client" else "outs"]
            cnt.bad_bytes += bad
            if kind == "client" and frames:
                self.clients[addr] = time.monotonic()
            self._to_vehicles(frames, "clients" if kind == "client" else "outs")

    def _read_tcp(self, s) -> None:
        try:
            data = s.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_tcp(s)
            return
        buf = self.tcp[s]
        buf += data
        frames, tail, skipped = split(buf)
        self.counts["tcp"].bad_bytes += skipped
        self.tcp[s] = bytearray(tail[-65536:])
        self._to_vehicles(frames, "tcp")

    # ------------------------------------------------------------------ the loop
    def heartbeat(self) -> None:
        buf = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0,
                                          3).pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        for a in self.vehicles:
            self._sendto(self.vsock, buf, a, "vehicles")

    def status(self) -> dict:
        c = self.counts
        return {"pid": os.getpid(), "up_s": round(time.monotonic() - self.t0, 1),
                "listen": f"udp:{self.listen[0]}:{self.listen[1]}",
                "clients_port": self.clients_at[1] if self.clients_at else None,
                "tcp_port": self.tcp_at[1] if self.tcp_at else None,
                "vehicles": len(self.vehicles), "clients": len(self.clients),
                "tcp_clients": len(self.tcp),
                "outs": [f"udp:{h}:{p}" for h, p in self.outs],
                "frames_from_vehicles": c["vehicles"].frames_in,
                "frames_to_vehicles": sum(c[k].frames_in for k in ("clients", "outs", "tcp")),
                "lost_from_vehicles": self.loss.lost,
                "loss_percent": round(self.loss.loss_percent, 3),
                "bad_bytes": sum(x.bad_bytes for x in c.values())}

    def _write_status(self) -> None:
        if self.status_path is None:
            return
        tmp = self.status_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.status()))
        os.replace(tmp, self.status_path)

    def run(self, duration_s: float | None = None) -> None:
        hb = st = 0.0
        t_end = None if duration_s is None else time.monotonic() + duration_s
        while not self.stop and (t_end is None or time.monotonic() < t_end):
            now = time.monotonic()
            if now - hb >= HEARTBEAT_S:
                self.heartbeat()
                hb = now
            if now - st >= STATUS_S:
                self._write_status()
                st = now
            for key, _ in self.sel.select(timeout=0.1):
                self._read(key)
        self._write_status()

    def close(self) -> None:
        for s in [self.vsock, self.csock, self.tsock, *self.tcp, *(s for s, _ in self.osocks)]:
            if s is not None:
                s.close()
        if self.tlog_w is not None:
            self.tlog_w.close()


def run_router(r: Router, say=print) -> int:
    """Run until SIGTERM or Ctrl-C; prints READY once every port is bound."""
    def _stop(*_):
        r.stop = True
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    say(f"link: ground-station port udp:{r.listen[0]}:{r.listen[1]}"
        + (f", clients udp:{r.clients_at[0]}:{r.clients_at[1]}" if r.clients_at else "")
        + (f", tcp:{r.tcp_at[0]}:{r.tcp_at[1]}" if r.tcp_at else "")
        + "".join(f", out udp:{h}:{p}" for h, p in r.outs))
    say("READY")
    sys.stdout.flush()
    try:
        r.run()
    finally:
        s = r.status()
        say(f"link: stopped after {s['up_s']} s: {s['frames_from_vehicles']} frames from "
            f"the vehicles ({s['loss_percent']} % lost by sequence), "
            f"{s['frames_to_vehicles']} to them")
        r.close()
    return 0
