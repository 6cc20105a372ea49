"""PX4 conventions on the wire: parameter value packing, command parameters, MAVLink FTP.
(The flight modes and landed states are the flight core's: sitl_vehicle.core.modes.)"""
from __future__ import annotations

import struct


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
