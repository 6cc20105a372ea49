"""Where a body's motion capture comes from (the bridge: ``[source.drone]``,
``[source.rover]``) or goes to (the vehicles' emulators: ``[mocap_out]``): the project's
own payload (``sitl_vehicle/codecs.py``, the default) or ROS 2 messages in CDR as
zenoh-bridge-ros2dds or rmw_zenoh carry them onto zenoh (``sitl_vehicle/ros2.py``).

    format    = "own" | "ros2"
    layout    = "ros2dds"    key = the topic without its leading slash
              | "rmw_zenoh"  key = <domain_id>/<topic>/<DDS type name>/<type hash>
    topic     = "/vrpn_mocap/drone/pose"   ("" : /<namespace>/vrpn_mocap/<body>/pose)
    type      = "geometry_msgs/msg/PoseStamped"
              | "motion_capture_tracking_interfaces/msg/NamedPoseArray"
              | "mocap4r2_msgs/msg/RigidBodies"     (arrays: the body picked by ``name``)
    name      = the body's name in an array message ("" : the body's name)
    frame     = "enu": REP 103, world ENU and body FLU (what ROS drivers publish)
              | "ned": world NED and body FRD (a system set up in the vehicle's frames)
    frame_id  = the header.frame_id a pose must carry ("" : any)
    domain_id = the ROS domain (rmw_zenoh's key), 0-232
"""
from __future__ import annotations

from dataclasses import dataclass

from sitl_vehicle.config.tables import _Table

FORMATS = ("own", "ros2")
LAYOUTS = ("ros2dds", "rmw_zenoh")
FRAMES = ("enu", "ned")
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"
RIGID_BODIES = "mocap4r2_msgs/msg/RigidBodies"
MSG_TYPES = (POSE_STAMPED, NAMED_POSE_ARRAY, RIGID_BODIES)


@dataclass(frozen=True)
class MocapSource:
    format: str = "own"
    layout: str = "ros2dds"
    topic: str = ""
    msg_type: str = POSE_STAMPED
    name: str = ""
    frame: str = "enu"
    frame_id: str = ""
    domain_id: int = 0


def default_topic(namespace: str, body: str) -> str:
    """The SITL's topic of a body when none is given: as vrpn_mocap names its trackers,
    under the session's namespace (a zenoh-bridge-ros2dds with namespace /<ns>)."""
    return f"/{namespace}/vrpn_mocap/{body}/pose"


def mocap_source(t: _Table | None, namespace: str, body: str,
                 types: tuple[str, ...] = MSG_TYPES) -> MocapSource:
    """A [source.<body>] or [mocap_out] table (None: the own payload). Every key but
    ``format`` may be left out."""
    if t is None:
        return MocapSource()
    fmt = t.string("format", FORMATS)
    d = MocapSource()
    out = MocapSource(
        format=fmt,
        layout=t.string("layout", LAYOUTS) if "layout" in t.data else d.layout,
        topic=t.string("topic") if "topic" in t.data else "",
        msg_type=t.string("type", types) if "type" in t.data else d.msg_type,
        name=t.string("name") if "name" in t.data else "",
        frame=t.string("frame", FRAMES) if "frame" in t.data else d.frame,
        frame_id=t.string("frame_id") if "frame_id" in t.data else "",
        domain_id=t.integer("domain_id", 0, 232) if "domain_id" in t.data else 0)
    t.done()
    topic = out.topic or default_topic(namespace, body)
    if any(c in topic for c in "*$?# ") or "//" in topic.strip("/") or not topic.strip("/"):
        raise t._err("topic", f"= {topic!r} is not a ROS 2 topic name like "
                     "'/vrpn_mocap/drone/pose'")
    from dataclasses import replace
    return replace(out, topic=topic, name=out.name or body)
