"""ROS 2 motion capture on zenoh: CDR messages in and out, zenoh keys, frames. Pure
(bytes and values in, values out); the (de)serialization is rosbags' CDR and typestore.

A lab's motion capture reaches zenoh as ROS 2 messages: the ROS 2 drivers of Vicon and
OptiTrack (vrpn_mocap, mocap4r2, motion_capture_tracking) publish
geometry_msgs/msg/PoseStamped, or one array of named poses per frame, and
zenoh-bridge-ros2dds or rmw_zenoh carry their CDR bytes (with the 4-byte encapsulation
header) onto zenoh:

* zenoh-bridge-ros2dds: the key is the topic name without its leading slash
  (``vrpn_mocap/drone/pose``; its ``namespace`` setting is a prefix of the topic);
* rmw_zenoh: ``<domain_id>/<topic>/<DDS type name>/<type hash>``, the type as
  ``geometry_msgs::msg::dds_::PoseStamped_`` and the hash ``RIHS01_<sha256>`` (the
  bridge subscribes with ``*`` for the hash: a newer message definition still reads).

The header stamp is the capture time. Frames (REP 103): ROS's world is ENU (x east,
y north, z up) and its body FLU (x forward, y left, z up); the vehicle's are NED and
FRD. ``frame = "enu"`` converts, ``"ned"`` takes the pose as it is (a motion-capture
system set up in the vehicle's convention).
"""
from __future__ import annotations

import math
from functools import lru_cache

from sitl_vehicle.codecs import DecodeError, MocapPose
from sitl_vehicle.config.ros2 import (NAMED_POSE_ARRAY, POSE_STAMPED, RIGID_BODIES,
                                      MocapSource)

# the array messages' definitions (motion_capture_tracking_interfaces, mocap4r2_msgs)
_EXTRA_MSGS = {
    "motion_capture_tracking_interfaces/msg/NamedPose":
        "string name\ngeometry_msgs/Pose pose\n",
    NAMED_POSE_ARRAY:
        "std_msgs/Header header\nmotion_capture_tracking_interfaces/NamedPose[] poses\n",
    "mocap4r2_msgs/msg/Marker":
        "int8 USE_INDEX = 0\nint8 USE_NAME = 1\nint8 id_type\nint32 marker_index\n"
        "string marker_name\ngeometry_msgs/Point translation\n",
    "mocap4r2_msgs/msg/RigidBody":
        "string rigid_body_name\nmocap4r2_msgs/Marker[] markers\ngeometry_msgs/Pose pose\n",
    RIGID_BODIES:
        "std_msgs/Header header\nuint32 frame_number\nmocap4r2_msgs/RigidBody[] rigidbodies\n",
}
S = math.sqrt(0.5)
Q_NED_ENU = (0.0, S, S, 0.0)     # w, x, y, z: ENU vectors to NED (pi about (1, 1, 0))
Q_FLU_FRD = (0.0, 1.0, 0.0, 0.0)  # FRD vectors to FLU (pi about x)


class Ros2Error(DecodeError):
    """A ROS 2 pose refused: ``kind`` is malformed (CDR, values), wrong_frame (its
    header.frame_id) or no_body (an array without the body's name)."""

    def __init__(self, kind: str, msg: str):
        super().__init__(msg)
        self.kind = kind


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Humble typestore with the motion-capture array messages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in _EXTRA_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


# ------------------------------------------------------------------ keys
def dds_type_name(msg_type: str) -> str:
    """geometry_msgs/msg/PoseStamped -> geometry_msgs::msg::dds_::PoseStamped_"""
    pkg, kind, name = msg_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def type_hash(msg_type: str) -> str:
    return typestore().hash_rihs01(msg_type)


def zenoh_key(src: MocapSource, subscribe: bool = True) -> str:
    """The zenoh key of a ROS 2 source: ros2dds the topic, rmw_zenoh with the domain,
    type and (to subscribe) any type hash."""
    topic = src.topic.strip("/")
    if src.layout == "ros2dds":
        return topic
    h = "*" if subscribe else type_hash(src.msg_type)
    return f"{src.domain_id}/{topic}/{dds_type_name(src.msg_type)}/{h}"


# ------------------------------------------------------------------ frames
def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def enu_to_ned(p, q_wxyz):
    """A pose of a body FLU in world ENU -> the body FRD in world NED."""
    x, y, z = p
    q = qmul(qmul(Q_NED_ENU, q_wxyz), _conj(Q_FLU_FRD))
    if q[0] < 0:
        q = tuple(-v for v in q)
    return (y, x, -z), q


def ned_to_enu(p, q_wxyz):
    """The inverse of enu_to_ned."""
    n, e, d = p
    q = qmul(qmul(_conj(Q_NED_ENU), q_wxyz), Q_FLU_FRD)
    if q[0] < 0:
        q = tuple(-v for v in q)
    return (e, n, -d), q


# ------------------------------------------------------------------ messages
def _stamp_us(stamp) -> int:
    return int(stamp.sec) * 1_000_000 + int(stamp.nanosec) // 1000


def decode(data: bytes, src: MocapSource, seq: int = 0) -> MocapPose:
    """A CDR message of ``src.msg_type`` -> the body's pose, NED / FRD, stamped with its
    header time (us). Raises Ros2Error (kind malformed, wrong_frame, no_body)."""
    try:
        msg = typestore().deserialize_cdr(bytes(data), src.msg_type)
    except Exception as e:   # rosbags: SerdeError (also bytes past the end but padding), ...
        raise Ros2Error("malformed", f"{src.msg_type}: undecodable CDR ({len(data)} bytes): "
                        f"{e}") from None
    header = msg.header
    if src.frame_id and header.frame_id != src.frame_id:
        raise Ros2Error("wrong_frame", f"{src.msg_type}: header.frame_id "
                        f"{header.frame_id!r}, expected {src.frame_id!r} (source frame_id)")
    if src.msg_type == POSE_STAMPED:
        pose = msg.pose
    else:
        items = msg.poses if src.msg_type == NAMED_POSE_ARRAY else msg.rigidbodies
        names = [it.name if src.msg_type == NAMED_POSE_ARRAY else it.rigid_body_name
                 for it in items]
        if src.name not in names:
            raise Ros2Error("no_body", f"{src.msg_type}: no body named {src.name!r} "
                            f"(the message has {', '.join(map(repr, names)) or 'none'})")
        pose = items[names.index(src.name)].pose
    p = (pose.position.x, pose.position.y, pose.position.z)
    o = pose.orientation
    q = (o.w, o.x, o.y, o.z)
    vals = (*p, *q)
    if not all(math.isfinite(v) for v in vals):
        raise Ros2Error("malformed", f"{src.msg_type}: non-finite position or orientation")
    n = math.sqrt(sum(v * v for v in q))
    if not 0.9 < n < 1.1:
        raise Ros2Error("malformed", f"{src.msg_type}: orientation not a unit quaternion "
                        f"(norm {n:.3g})")
    q = tuple(v / n for v in q)
    if src.frame == "enu":
        p, q = enu_to_ned(p, q)
    t = _stamp_us(header.stamp)
    if t < 0:
        raise Ros2Error("malformed", f"{src.msg_type}: negative header stamp")
    return MocapPose(t, seq, tuple(p), tuple(q))


def _header(t_us: int, frame_id: str):
    ts = typestore()
    T, H = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    return H(stamp=T(sec=int(t_us // 1_000_000), nanosec=int(t_us % 1_000_000) * 1000),
             frame_id=frame_id)


def _pose(p, q):
    ts = typestore()
    P, Pt, Q = (ts.types[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point", "Quaternion"))
    return P(position=Pt(x=float(p[0]), y=float(p[1]), z=float(p[2])),
             orientation=Q(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3])))


def encode(pose: MocapPose, src: MocapSource, others: dict | None = None) -> bytes:
    """A pose (NED / FRD) as a CDR message of ``src.msg_type`` in ``src.frame``, stamped
    with its capture time, frame_id ``src.frame_id`` (or 'world'). Arrays carry the body
    as ``src.name`` and ``others`` ({name: MocapPose}) beside it."""
    ts = typestore()
    items = {src.name: pose, **(others or {})}
    conv = {}
    for name, ps in items.items():
        p, q = ps.p_ned_m, ps.q_wxyz
        if src.frame == "enu":
            p, q = ned_to_enu(p, q)
        conv[name] = _pose(p, q)
    header = _header(pose.t_us, src.frame_id or "world")
    if src.msg_type == POSE_STAMPED:
        msg = ts.types[POSE_STAMPED](header=header, pose=conv[src.name])
    elif src.msg_type == NAMED_POSE_ARRAY:
        NP = ts.types["motion_capture_tracking_interfaces/msg/NamedPose"]
        msg = ts.types[NAMED_POSE_ARRAY](
            header=header, poses=[NP(name=n, pose=v) for n, v in conv.items()])
    else:
        RB = ts.types["mocap4r2_msgs/msg/RigidBody"]
        msg = ts.types[RIGID_BODIES](
            header=header, frame_number=int(pose.seq) & 0xFFFFFFFF,
            rigidbodies=[RB(rigid_body_name=n, markers=[], pose=v) for n, v in conv.items()])
    return bytes(ts.serialize_cdr(msg, src.msg_type))


def pose_out(src: MocapSource, namespace: str, body: str):
    """(zenoh key, encoder) of a motion-capture emulator's poses: the own payload on
    <ns>/mocap/<body>/pose, or the ROS 2 source's key and CDR."""
    from sitl_vehicle.codecs import encode_pose
    if src.format == "own":
        return f"{namespace}/mocap/{body}/pose", encode_pose
    return zenoh_key(src, subscribe=False), lambda pose: encode(pose, src)
