"""Versioned zenoh payloads shared by the vehicles, the bridge and the ground station.

Motion-capture pose, version 1 (little endian, 80 bytes), published on
``<ns>/mocap/<body>/pose`` and ``<ns>/truth/<body>/state``:

    offset size  field
    0      4     magic b"MOCP"
    4      1     version (1)
    5      1     frame (1 = NED, the only one defined)
    6      2     flags (bit 0: valid)
    8      8     capture time, microseconds (uint64, the publisher's clock)
    16     4     sequence number (uint32)
    20     4     reserved (0)
    24     24    position x, y, z in metres (3 x float64)
    48     32    attitude quaternion w, x, y, z (4 x float64), body FRD to NED

A real Vicon, OptiTrack or VRPN adapter publishes the same bytes.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MOCAP_MAGIC = b"MOCP"
MOCAP_VERSION = 1
FRAME_NED = 1
_MOCAP = struct.Struct("<4sBBHQII3d4d")


class DecodeError(ValueError):
    """A payload that is not a valid message of the expected kind."""


@dataclass(frozen=True)
class MocapPose:
    t_us: int
    seq: int
    p_ned_m: tuple[float, float, float]
    q_wxyz: tuple[float, float, float, float]
    valid: bool = True
    frame: int = FRAME_NED


def encode_pose(p: MocapPose) -> bytes:
    return _MOCAP.pack(MOCAP_MAGIC, MOCAP_VERSION, p.frame, 1 if p.valid else 0,
                       int(p.t_us) & 0xFFFFFFFFFFFFFFFF, int(p.seq) & 0xFFFFFFFF, 0,
                       *map(float, p.p_ned_m), *map(float, p.q_wxyz))


def decode_pose(data: bytes) -> MocapPose:
    if len(data) != _MOCAP.size:
        raise DecodeError(f"mocap pose: {len(data)} bytes, expected {_MOCAP.size}")
    magic, ver, frame, flags, t_us, seq, _, *vals = _MOCAP.unpack(data)
    if magic != MOCAP_MAGIC:
        raise DecodeError("mocap pose: bad magic")
    if ver != MOCAP_VERSION:
        raise DecodeError(f"mocap pose: version {ver}, this build reads {MOCAP_VERSION}")
    if frame != FRAME_NED:
        raise DecodeError(f"mocap pose: frame {frame} unknown")
    if not all(math.isfinite(v) for v in vals):
        raise DecodeError("mocap pose: non-finite value")
    q = vals[3:7]
    n = math.sqrt(sum(x * x for x in q))
    if not 0.9 < n < 1.1:
        raise DecodeError("mocap pose: quaternion not unit")
    return MocapPose(t_us, seq, tuple(vals[0:3]), tuple(x / n for x in q), bool(flags & 1),
                     frame)


# Truth of a simulated body for world coupling (the drone's world needs the rover's
# platform for contact), version 1, 64 bytes, on ``<ns>/truth/<body>/state``:
# magic b"TRTH", version, 3 pad bytes, uint64 time us, position (3 x f64), velocity (3 x f64).
TRUTH_MAGIC = b"TRTH"
_TRUTH = struct.Struct("<4sB3xQ3d3d")


@dataclass(frozen=True)
class TruthState:
    t_us: int
    p_ned_m: tuple[float, float, float]
    v_ned_mps: tuple[float, float, float]


def encode_truth(s: TruthState) -> bytes:
    return _TRUTH.pack(TRUTH_MAGIC, 1, int(s.t_us), *map(float, s.p_ned_m),
                       *map(float, s.v_ned_mps))


def decode_truth(data: bytes) -> TruthState:
    if len(data) != _TRUTH.size:
        raise DecodeError(f"truth state: {len(data)} bytes, expected {_TRUTH.size}")
    magic, ver, t_us, *vals = _TRUTH.unpack(data)
    if magic != TRUTH_MAGIC or ver != 1:
        raise DecodeError("truth state: bad magic or version")
    if not all(math.isfinite(v) for v in vals):
        raise DecodeError("truth state: non-finite value")
    return TruthState(t_us, tuple(vals[0:3]), tuple(vals[3:6]))
