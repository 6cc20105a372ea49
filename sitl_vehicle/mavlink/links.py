"""MAVLink 2 over UDP (pymavlink), and the .tlog writer. The transport edge.

A ``UdpLink`` is bound to a local loopback port and sends to a default remote (a
ground station on 14550, an API client on 14540, as PX4 SITL does) and to every
address it has heard from, so a client that sends first gets answers too.
"""
from __future__ import annotations

import os
import socket
import struct
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink


class Tlog:
    """A .tlog: each record an 8-byte big-endian microsecond timestamp and the raw
    MAVLink frame, readable by pymavlink's mavlogdump.py. Flushed every ``flush_s``
    of wall time, so a killed process leaves its log readable up to about then.

    ``max_mb`` > 0 bounds a long run's logs (config ``log.tlog_max_mb``): a file that
    reaches it is rotated to NAME.tlog.1 (the one before to .2, and so on), keeping the
    ``keep`` newest of those; the disk then holds at most (keep + 1) x max_mb."""

    def __init__(self, path: str | Path, flush_s: float = 0.5, max_mb: float = 0.0,
                 keep: int = 3):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.max_bytes, self.keep = max(0, int(max_mb * 1e6)), max(0, int(keep))
        self.rotations = 0
        self._open()
        self.flush_s = flush_s
        self._last_flush = time.monotonic()

    def _open(self) -> None:
        self.f = open(self.path, "ab", buffering=1 << 16)
        self.size = self.f.tell()

    def write(self, frame: bytes) -> None:
        if self.max_bytes and self.size + 8 + len(frame) > self.max_bytes and self.size:
            self._rotate()
        self.f.write(struct.pack(">Q", int(time.time() * 1e6)) + frame)
        self.size += 8 + len(frame)
        now = time.monotonic()
        if now - self._last_flush >= self.flush_s:
            self.f.flush()
            self._last_flush = now

    def part(self, i: int) -> Path:
        return self.path.with_name(f"{self.path.name}.{i}")

    def _rotate(self) -> None:
        self.f.close()
        if self.keep == 0:
            self.path.unlink(missing_ok=True)
        else:
            self.part(self.keep).unlink(missing_ok=True)
            for i in range(self.keep - 1, 0, -1):
                if self.part(i).exists():
                    os.replace(self.part(i), self.part(i + 1))
            os.replace(self.path, self.part(1))
        self.rotations += 1
        self._open()

    def close(self) -> None:
        self.f.flush()
        os.fsync(self.f.fileno())
        self.f.close()


DATAGRAM_MAX = 8192             # flush(): frames joined into datagrams up to this size
SIGNING_EPOCH = 1420070400     # MAVLink 2 signing timestamps: 10 us units since 2015-01-01


def signing_now(mav) -> None:
    """Keep a signing stream's timestamp on the wall clock (as the MAVLink 2 signing spec
    asks): pymavlink only adds 1 per message, so a vehicle sending 400 a second fell
    behind by about a second every second, and a ground station that opened its link
    more than 60 s after the start took everything it sent for replays ("no vehicle
    heard" from any gcs command a minute after `gcs up --secure`)."""
    sg = mav.signing
    if sg.sign_outgoing:
        sg.timestamp = max(sg.timestamp, int((time.time() - SIGNING_EPOCH) * 1e5))


def setup_signing(mav, key: bytes, link_id: int, sign_outgoing: bool, allow=None) -> None:
    if len(key) != 32:
        raise ValueError("a MAVLink signing key is 32 bytes (64 hex digits)")
    sg = mav.signing
    sg.secret_key = bytes(key)
    sg.link_id = link_id & 0xFF
    sg.sign_outgoing = sign_outgoing
    sg.timestamp = int((time.time() - SIGNING_EPOCH) * 1e5)
    sg.allow_unsigned_callback = allow


class UdpLink:
    def __init__(self, name: str, local_port: int, remote_port: int | None,
                 system_id: int, component_id: int = 1, tlog: Tlog | None = None,
                 host: str = "127.0.0.1", tlog_sent: bool = True):
        self.name = name
        self.host = host
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, local_port))
        self.sock.setblocking(False)
        self.local_port = self.sock.getsockname()[1]
        self.default_remote = (host, remote_port) if remote_port else None
        self.remotes: dict[tuple[str, int], float] = {}
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.tlog = tlog
        # what a vehicle sends on every link is one message: only one link's copy of it
        # goes into the tlog (the ground station's), else each was logged 2-3 times
        self.tlog_sent = tlog_sent
        self.rx_count = self.tx_count = self.rx_errors = self.tx_errors = 0
        self.signed = False
        # held frames by destination (hold(): one datagram per destination at flush(),
        # as a tick's telemetry goes out together): None while every frame goes at once
        self.held: dict[tuple[str, int], list[bytes]] | None = None

    def enable_signing(self, key: bytes, link_id: int, allow_unsigned=frozenset({0})) -> None:
        """MAVLink 2 signing: everything sent is signed; received messages must carry a
        valid signature newer than the last from their stream (replays fail), except
        the message ids in ``allow_unsigned`` (HEARTBEAT by default)."""
        setup_signing(self.mav, key, link_id, sign_outgoing=True)
        setup_signing(self.parser, key, link_id, sign_outgoing=False,
                      allow=lambda mav, msg_id: msg_id in allow_unsigned)
        self.signed = True

    def signing_counts(self) -> dict:
        sg = self.parser.signing
        return {"good": sg.goodsig_count, "bad": sg.badsig_count,
                "unsigned_allowed": sg.unsigned_count, "rejected": sg.reject_count}

    def fileno(self) -> int:
        return self.sock.fileno()

    def recv(self, max_packets: int = 500) -> list[tuple[object, tuple[str, int]]]:
        """Every complete, CRC-valid message waiting on the socket, with its sender.
        Malformed bytes are counted and dropped, never raised."""
        out = []
        for _ in range(max_packets):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.rx_errors += 1
                break
            try:
                msgs = self.parser.parse_buffer(data) or []
            except Exception:          # pymavlink raises on some malformed frames
                self.rx_errors += 1
                self.parser = mavlink.MAVLink(None)
                self.parser.robust_parsing = True
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.rx_errors += 1
                    continue
                self.remotes[addr] = time.monotonic()
                self.rx_count += 1
                if self.tlog:
                    self.tlog.write(m.get_msgbuf())
                out.append((m, addr))
        return out

    def targets(self) -> list[tuple[str, int]]:
        t = list(self.remotes)
        if self.default_remote and self.default_remote not in self.remotes:
            t.append(self.default_remote)
        return t

    def send(self, msg, addr: tuple[str, int] | None = None) -> None:
        if self.signed:
            signing_now(self.mav)
        try:
            buf = msg.pack(self.mav)
        except (struct.error, OverflowError, ValueError, TypeError):
            # a field out of its wire range (a diverged estimate, say): drop and count,
            # never take the vehicle down over telemetry
            self.tx_errors += 1
            return
        # pack() does not advance the sequence (MAVLink.send would): without this every
        # frame carried seq 0 and clients counted 99 % of them as lost
        self.mav.seq = (self.mav.seq + 1) % 256
        if self.tlog and self.tlog_sent:
            self.tlog.write(buf)
        held = self.held
        for a in ([addr] if addr else self.targets()):
            if held is not None:
                held.setdefault(a, []).append(buf)
                continue
            try:
                self.sock.sendto(buf, a)
                self.tx_count += 1
            except OSError:
                pass       # nobody listening there (ECONNREFUSED on loopback): fine

    def hold(self) -> None:
        """From now on frames wait for flush(), which sends those to one destination
        in one datagram (MAVLink over UDP may carry several frames a datagram: fewer
        system calls and wake-ups of the receivers, in order all the same)."""
        if self.held is None:
            self.held = {}

    def flush(self) -> None:
        held = self.held
        if not held:
            return
        self.held = {}
        for a, frames in held.items():
            i = 0
            while i < len(frames):
                j, size = i, 0
                while j < len(frames) and (j == i or size + len(frames[j]) <= DATAGRAM_MAX):
                    size += len(frames[j])
                    j += 1
                try:
                    self.sock.sendto(b"".join(frames[i:j]), a)
                    self.tx_count += j - i
                except OSError:
                    pass
                i = j

    def close(self) -> None:
        try:
            self.flush()
        except OSError:
            pass
        self.sock.close()


def sign_links(links, key: bytes | None) -> None:
    """MAVLink 2 signing on every link of a vehicle process (a link id each), or none
    without a key."""
    if key is not None:
        for i, ln in enumerate(links):
            ln.enable_signing(key, link_id=i + 1)
