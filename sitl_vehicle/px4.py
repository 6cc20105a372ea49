"""PX4 conventions a MAVLink client expects: flight modes and their custom_mode
encoding (``main << 16 | sub << 24``), landed states, parameter value packing."""
from __future__ import annotations

import struct
from enum import Enum, IntEnum


class FlightMode(Enum):
    """PX4 flight modes as (main mode, sub mode)."""
    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    AUTO_FOLLOW_TARGET = (4, 8)
    AUTO_PRECLAND = (4, 9)
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return main << 16 | sub << 24

    @property
    def px4_name(self) -> str:
        return self.name.replace("AUTO_", "AUTO.")

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> "FlightMode":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return cls.from_main_sub(main, sub)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> "FlightMode":
        for m in cls:
            if m.value == (main, sub):
                return m
        if main == 4 and sub == 0:
            return cls.AUTO_LOITER
        raise ValueError(f"unknown PX4 mode main={main} sub={sub}")

    @classmethod
    def from_name(cls, name: str) -> "FlightMode":
        key = name.strip().upper().replace(".", "_")
        aliases = {"HOLD": "AUTO_LOITER", "LOITER": "AUTO_LOITER", "TAKEOFF": "AUTO_TAKEOFF",
                   "LAND": "AUTO_LAND", "RTL": "AUTO_RTL", "MISSION": "AUTO_MISSION",
                   "FOLLOW": "AUTO_FOLLOW_TARGET", "FOLLOW_TARGET": "AUTO_FOLLOW_TARGET",
                   "PRECLAND": "AUTO_PRECLAND", "POSITION": "POSCTL"}
        key = aliases.get(key, key)
        try:
            return cls[key]
        except KeyError:
            raise ValueError(f"unknown mode {name!r}") from None


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


def pack_int_param(value: int) -> float:
    """PX4 sends INT32 parameters bytewise inside PARAM_VALUE's float field."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def unpack_int_param(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", float(value)))[0]


def command_params(msg) -> list[float]:
    """param1..param7 of a COMMAND_LONG, or of a COMMAND_INT (x, y, z as 5..7)."""
    p = [msg.param1, msg.param2, msg.param3, msg.param4]
    if msg.get_type() == "COMMAND_INT":
        return p + [msg.x, msg.y, msg.z]
    return p + [msg.param5, msg.param6, msg.param7]


# MAVLink FTP (FILE_TRANSFER_PROTOCOL): the payload header of PX4/QGroundControl
FTP_ACK, FTP_NAK = 128, 129
FTP_TERMINATE, FTP_RESET = 1, 2
FTP_ERR_FAIL, FTP_ERR_UNKNOWN_COMMAND, FTP_ERR_FILE_NOT_FOUND = 1, 7, 10
FTP_PAYLOAD = 251


def ftp_reply(payload: bytes) -> bytes | None:
    """The answer of a vehicle without a file system to a MAVLink FTP request (PX4's
    header: seq u16, session u8, opcode u8, size u8, req_opcode u8, burst u8, pad u8,
    offset u32, data). Session resets and ends are ACKed; opening a file (such as
    MAVProxy's and QGroundControl's @PARAM/param.pck) is NAKed FileNotFound, anything
    else UnknownCommand, at once, so the client falls back to PARAM_REQUEST_LIST
    instead of timing out. None for a payload too short to be a request."""
    if len(payload) < 12:
        return None
    seq, session, opcode = int.from_bytes(payload[0:2], "little"), payload[2], payload[3]
    if opcode in (FTP_ACK, FTP_NAK):
        return None                       # a response, not ours to answer
    if opcode in (FTP_TERMINATE, FTP_RESET):
        kind, data = FTP_ACK, b""
    elif opcode in (3, 4, 11, 14, 15):    # list, open read / write, CRC32, burst read
        kind, data = FTP_NAK, bytes([FTP_ERR_FILE_NOT_FOUND])
    else:
        kind, data = FTP_NAK, bytes([FTP_ERR_UNKNOWN_COMMAND])
    out = bytearray(FTP_PAYLOAD)
    out[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    out[2], out[3], out[4], out[5] = session, kind, len(data), opcode
    out[12:12 + len(data)] = data
    return bytes(out)
