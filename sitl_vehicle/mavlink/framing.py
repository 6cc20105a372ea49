"""MAVLink 1 and 2 frames out of a byte stream, by their headers alone: what a router
needs to forward frames whole (signature included) and to count sequence gaps, without
decoding the payload. Pure; the CRC is left to the endpoints, as mavlink-router does.

MAVLink 2: 0xFD len incompat compat seq sysid compid msgid(3) payload crc(2) [sig(13)]
MAVLink 1: 0xFE len seq sysid compid msgid payload crc(2)
"""
from __future__ import annotations

from dataclasses import dataclass, field

STX_V2, STX_V1 = 0xFD, 0xFE
SIGNED = 0x01                     # incompat flag: 13 signature bytes follow the CRC
MAX_BUFFER = 1 << 16              # a stream that never frames is cut back to this


@dataclass(frozen=True)
class Frame:
    raw: bytes
    seq: int
    sysid: int
    compid: int
    msgid: int


def frame_length(buf: bytes | bytearray, i: int) -> int | None:
    """Length of the frame starting at buf[i] (a start byte), or None if its header is
    not complete yet."""
    if buf[i] == STX_V2:
        if len(buf) - i < 3:
            return None
        return 12 + buf[i + 1] + (13 if buf[i + 2] & SIGNED else 0)
    if len(buf) - i < 2:
        return None
    return 8 + buf[i + 1]


def parse_frame(raw: bytes) -> Frame:
    if raw[0] == STX_V2:
        return Frame(raw, raw[4], raw[5], raw[6], raw[7] | raw[8] << 8 | raw[9] << 16)
    return Frame(raw, raw[2], raw[3], raw[4], raw[5])


def split(buf: bytes | bytearray) -> tuple[list[Frame], bytes, int]:
    """The whole frames in ``buf``, the incomplete tail (for a stream: keep it for the
    next read), and the number of bytes skipped that start no frame."""
    out: list[Frame] = []
    i, skipped, n = 0, 0, len(buf)
    while i < n:
        if buf[i] not in (STX_V2, STX_V1):
            j = _next_start(buf, i + 1)
            skipped += j - i
            i = j
            continue
        ln = frame_length(buf, i)
        if ln is None or i + ln > n:
            break
        out.append(parse_frame(bytes(buf[i:i + ln])))
        i += ln
    return out, bytes(buf[i:]), skipped


def _next_start(buf, i: int) -> int:
    for j in range(i, len(buf)):
        if buf[j] in (STX_V2, STX_V1):
            return j
    return len(buf)


def split_datagram(data: bytes) -> tuple[list[Frame], int]:
    """The frames of one UDP datagram; an incomplete tail is dropped (counted in the
    second value with the skipped bytes)."""
    frames, tail, skipped = split(data)
    return frames, skipped + len(tail)


@dataclass
class LossCounter:
    """Frames lost by sequence number per (sysid, compid), as pymavlink and
    QGroundControl count them: a gap of d means d frames lost."""
    last: dict = field(default_factory=dict)
    received: int = 0
    lost: int = 0

    def add(self, f: Frame) -> None:
        key = (f.sysid, f.compid)
        prev = self.last.get(key)
        if prev is not None:
            self.lost += (f.seq - prev - 1) % 256
        self.last[key] = f.seq
        self.received += 1

    @property
    def loss_percent(self) -> float:
        total = self.received + self.lost
        return 100.0 * self.lost / total if total else 0.0
