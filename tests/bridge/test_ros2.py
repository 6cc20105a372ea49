"""ROS 2 motion capture (sitl_vehicle/ros2.py): CDR by rosbags in both directions, the
frames of REP 103 against the vehicle's NED / FRD, the zenoh keys of
zenoh-bridge-ros2dds and rmw_zenoh, the array messages by name, the bridge's config, and
the relay over a real zenoh session: good poses become ODOMETRY, malformed CDR, a wrong
frame_id and an array without the body are refused, counted and said, and never reach
the vehicle."""
import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as MAV

from bridge.relay import MocapRelay
from conftest import ROOT
from sitl_vehicle import ros2
from sitl_vehicle.codecs import MocapPose
from sitl_vehicle.config import ConfigError, load_bridge_sitl
from sitl_vehicle.config.ros2 import (NAMED_POSE_ARRAY, POSE_STAMPED, RIGID_BODIES,
                                      MocapSource)
from sitl_vehicle.core.geometry import euler_to_quaternion_tuple
from sitl_vehicle.zenoh_io import open_session

SRC = MocapSource(format="ros2", topic="/vrpn_mocap/drone/pose", name="drone")


def _rot(q, v):
    """v rotated by the unit quaternion q (w, x, y, z)."""
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ np.asarray(v, float)


def _pose_stamped(p, q, t_us=1_500_000, frame_id="world"):
    ts = ros2.typestore()
    T, H = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    P, Pt, Q = (ts.types[f"geometry_msgs/msg/{n}"] for n in ("Pose", "Point", "Quaternion"))
    msg = ts.types[POSE_STAMPED](
        header=H(stamp=T(sec=t_us // 1_000_000, nanosec=(t_us % 1_000_000) * 1000),
                 frame_id=frame_id),
        pose=P(position=Pt(x=p[0], y=p[1], z=p[2]),
               orientation=Q(w=q[0], x=q[1], y=q[2], z=q[3])))
    return bytes(ts.serialize_cdr(msg, POSE_STAMPED))


def test_enu_flu_pose_becomes_ned_frd():
    # a body 1 m east, 2 m north, 3 m up, facing east (ROS yaw 0): NED (2, 1, -3), yaw +90
    d = ros2.decode(_pose_stamped((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0)), SRC)
    assert d.p_ned_m == (2.0, 1.0, -3.0)
    assert np.allclose(d.q_wxyz, euler_to_quaternion_tuple(0.0, 0.0, math.pi / 2))
    assert d.t_us == 1_500_000                       # the header stamp, the capture time
    # facing north in ROS (yaw +90 about up) is NED yaw 0
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    d = ros2.decode(_pose_stamped((0.0, 0.0, 0.0), q), SRC)
    assert np.allclose(d.q_wxyz, (1.0, 0.0, 0.0, 0.0), atol=1e-12)


@pytest.mark.parametrize("eul", [(0.1, -0.2, 0.3), (-0.4, 0.3, 2.5), (0.0, 0.0, -3.0)])
def test_frames_rotate_vectors_consistently(eul):
    """A vector fixed on the body (forward-right-down) lands on the same world point
    whichever frame the pose is written in."""
    q_ned = euler_to_quaternion_tuple(*eul)
    p_ned = (0.5, -1.0, -2.0)
    p_enu, q_enu = ros2.ned_to_enu(p_ned, q_ned)
    v_frd = np.array([0.3, 0.2, 0.1])
    v_flu = v_frd * [1, -1, -1]
    w_ned = np.array(p_ned) + _rot(q_ned, v_frd)
    w_enu = np.array(p_enu) + _rot(q_enu, v_flu)
    assert np.allclose(w_ned, [w_enu[1], w_enu[0], -w_enu[2]], atol=1e-12)
    p2, q2 = ros2.enu_to_ned(p_enu, q_enu)
    assert np.allclose(p2, p_ned) and np.allclose(q2, q_ned, atol=1e-12)


def test_ned_frame_takes_the_pose_as_it_is():
    src = MocapSource(format="ros2", topic="/x", name="drone", frame="ned")
    d = ros2.decode(_pose_stamped((1.0, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0)), src)
    assert d.p_ned_m == (1.0, 2.0, -3.0) and d.q_wxyz == (1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("frame", ["enu", "ned"])
@pytest.mark.parametrize("typ", [POSE_STAMPED, NAMED_POSE_ARRAY, RIGID_BODIES])
def test_encode_decode_round_trip(typ, frame):
    src = MocapSource(format="ros2", topic="/m", msg_type=typ, name="drone", frame=frame)
    p = MocapPose(12_345_678, 3, (1.25, -0.5, -1.5), euler_to_quaternion_tuple(0.1, 0.2, 0.3))
    other = {"rover": MocapPose(12_345_678, 3, (9.0, 9.0, 0.0), (1.0, 0.0, 0.0, 0.0))}
    d = ros2.decode(ros2.encode(p, src, other), src, seq=7)
    assert d.t_us == p.t_us and d.seq == 7
    assert np.allclose(d.p_ned_m, p.p_ned_m, atol=1e-12)
    assert np.allclose(d.q_wxyz, p.q_wxyz, atol=1e-12)
    if typ != POSE_STAMPED:       # the rover, by its name, from the same message
        r = ros2.decode(ros2.encode(p, src, other), MocapSource(
            format="ros2", topic="/m", msg_type=typ, name="rover", frame=frame))
        assert np.allclose(r.p_ned_m, (9.0, 9.0, 0.0), atol=1e-12)


def test_array_without_the_body_is_refused_by_name():
    src = MocapSource(format="ros2", topic="/m", msg_type=NAMED_POSE_ARRAY, name="cf1")
    data = ros2.encode(MocapPose(1, 1, (0, 0, 0), (1, 0, 0, 0)), src)
    with pytest.raises(ros2.Ros2Error) as e:
        ros2.decode(data, MocapSource(format="ros2", topic="/m", msg_type=NAMED_POSE_ARRAY,
                                      name="drone"))
    assert e.value.kind == "no_body" and "'cf1'" in str(e.value)


GOOD = _pose_stamped((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))


@pytest.mark.parametrize("bad,why", [
    (b"", "undecodable"), (b"\x00\x01\x00\x00", "undecodable"), (GOOD[:-5], "undecodable"),
    (GOOD + bytes(16), "size mismatch"),
    (b"\x00\x01\x00\x00" + b"\xff" * 80, "undecodable"),
    (_pose_stamped((math.nan, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), "non-finite"),
    (_pose_stamped((0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0)), "unit quaternion"),
    (_pose_stamped((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)), "unit quaternion")])
def test_malformed_cdr_is_refused_with_its_reason(bad, why):
    with pytest.raises(ros2.Ros2Error) as e:
        ros2.decode(bad, SRC)
    assert e.value.kind == "malformed" and why in str(e.value)


def test_wrong_frame_id_is_refused():
    src = MocapSource(format="ros2", topic="/m", name="drone", frame_id="mocap")
    assert ros2.decode(_pose_stamped((0, 0, 0), (1, 0, 0, 0), frame_id="mocap"), src)
    with pytest.raises(ros2.Ros2Error) as e:
        ros2.decode(_pose_stamped((0, 0, 0), (1, 0, 0, 0), frame_id="map"), src)
    assert e.value.kind == "wrong_frame" and "'map'" in str(e.value) and "'mocap'" in str(e.value)


def test_zenoh_keys_of_both_layouts():
    assert ros2.zenoh_key(SRC) == "vrpn_mocap/drone/pose"
    rmw = MocapSource(format="ros2", layout="rmw_zenoh", topic="/vrpn_mocap/drone/pose",
                      domain_id=7)
    assert ros2.zenoh_key(rmw) == \
        "7/vrpn_mocap/drone/pose/geometry_msgs::msg::dds_::PoseStamped_/*"
    pub = ros2.zenoh_key(rmw, subscribe=False)
    assert pub.startswith("7/vrpn_mocap/drone/pose/geometry_msgs::msg::dds_::PoseStamped_/"
                          "RIHS01_") and len(pub.rsplit("/", 1)[1]) == 7 + 64
    arr = MocapSource(format="ros2", layout="rmw_zenoh", topic="/poses", msg_type=NAMED_POSE_ARRAY)
    assert ros2.zenoh_key(arr) == \
        "0/poses/motion_capture_tracking_interfaces::msg::dds_::NamedPoseArray_/*"


def test_bridge_config_names_the_key_and_the_allowed_values():
    f = ROOT / "configs" / "sitl" / "bridge.toml"
    c = load_bridge_sitl(f)
    assert c["sources"]["drone"].format == "own"
    c = load_bridge_sitl(f, ["source.drone.format=ros2", "source.rover.layout=rmw_zenoh",
                             "source.rover.format=ros2"])
    assert c["sources"]["drone"].topic == "/sitl/vrpn_mocap/drone/pose"
    assert c["sources"]["rover"].name == "rover"
    for kv, msg in (("source.drone.frame=flu", "'source.drone.frame' = 'flu' is not one of enu, ned"),
                    ("source.rover.layout=dds", "'source.rover.layout' = 'dds' is not one of "
                                                "ros2dds, rmw_zenoh"),
                    ("source.drone.type=geometry_msgs/msg/Pose", "'source.drone.type'"),
                    ("source.drone.topic=/a/*/b", "'source.drone.topic'"),
                    ("source.drone.domain_id=300", "'source.drone.domain_id' = 300 is out of range")):
        with pytest.raises(ConfigError, match=msg.replace("*", r"\*").replace("(", r"\(")):
            load_bridge_sitl(f, [kv])


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_relay_forwards_ros2_poses_and_refuses_bad_ones_over_zenoh():
    """Real zenoh sessions (loopback, scouting off) and a UDP socket in the vehicle's
    place: every good PoseStamped arrives as ODOMETRY in NED; malformed CDR, a wrong
    frame_id and an array without the body are counted, said, and send nothing."""
    zport = _free_port()
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(0.05)
    src = MocapSource(format="ros2", topic="/lab/drone/pose", name="drone", frame_id="world")
    rsrc = MocapSource(format="ros2", layout="rmw_zenoh", topic="/lab/poses",
                       msg_type=NAMED_POSE_ARRAY, name="rover")
    zs_b = open_session(listen=[f"tcp/127.0.0.1:{zport}"])
    zs_m = open_session(connect=[f"tcp/127.0.0.1:{zport}"])
    relay = MocapRelay(zs_b, "sitl", vehicle.getsockname()[1], sources={"drone": src,
                                                                         "rover": rsrc})
    try:
        assert relay.keys == {"drone": "lab/drone/pose", "rover": "0/lab/poses/"
                              "motion_capture_tracking_interfaces::msg::dds_::NamedPoseArray_/*"}
        pub = zs_m.declare_publisher("lab/drone/pose")
        rpub = zs_m.declare_publisher(ros2.zenoh_key(rsrc, subscribe=False))
        time.sleep(0.5)                      # the route between the two sessions
        t0 = int(time.monotonic() * 1e6)
        n_good = 20
        for i in range(n_good):
            pub.put(_pose_stamped((1.0, 2.0, 3.0 + 0.001 * i), (1.0, 0.0, 0.0, 0.0),
                                  t_us=t0 + i * 10_000))
            time.sleep(0.01)
        rpub.put(ros2.encode(MocapPose(t0, 1, (4.0, 5.0, 0.0), (1.0, 0.0, 0.0, 0.0)), rsrc))
        bad = [b"\x00\x01\x00\x00garbage", GOOD[:30],
               _pose_stamped((50.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), t_us=t0 + 400_000,
                             frame_id="map")]
        for b in bad * 5:
            pub.put(b)
        rpub.put(ros2.encode(MocapPose(t0 + 10_000, 2, (4.0, 5.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
                             MocapSource(format="ros2", topic="/lab/poses",
                                         msg_type=NAMED_POSE_ARRAY, name="cf7")))
        odo, tgt = [], []
        parser = MAV.MAVLink(None)
        t_end = time.monotonic() + 5.0
        st = relay.stats
        while time.monotonic() < t_end and (
                len(odo) < n_good or st["drone"].decode_errors < 10 or
                st["drone"].wrong_frame < 5 or st["rover"].no_body < 1 or not tgt):
            try:
                data = vehicle.recv(65535)
            except socket.timeout:
                continue
            for m in parser.parse_buffer(data) or []:
                (odo if m.get_type() == "ODOMETRY" else tgt).append(m)
        time.sleep(0.3)                      # anything more that would come
        while True:
            try:
                data = vehicle.recv(65535)
            except socket.timeout:
                break
            for m in parser.parse_buffer(data) or []:
                (odo if m.get_type() == "ODOMETRY" else tgt).append(m)
        assert len(odo) == n_good                       # only the good ones
        assert all(abs(m.x - 2.0) < 1e-9 and abs(m.y - 1.0) < 1e-9 for m in odo)
        assert abs(odo[0].z + 3.0) < 1e-9 and odo[0].time_usec == t0
        assert len(tgt) == 1 and (tgt[0].x, tgt[0].y) == (4.0, 5.0)      # NED in, NED out
        assert st["drone"].decode_errors == 10 and st["drone"].wrong_frame == 5
        assert st["rover"].no_body == 1 and st["drone"].forwarded == n_good
        assert "frame_id 'map', expected 'world'" in st["drone"].last_error
        said = " | ".join(relay.notices)
        assert "drone motion capture refused (malformed" in said and "wrong_frame" in said
        assert "no body named 'rover'" in said
        assert relay.processed_t_us["drone"] == t0 + (n_good - 1) * 10_000
    finally:
        relay.close()
        zs_m.close()
        zs_b.close()
        vehicle.close()


def test_scenario_mocap_out_sets_the_vehicles_and_the_bridge():
    """A scenario's [mocap_out] (configs/scenarios/ros2_mocap.toml): the drone's and the
    rover's emulators publish ROS 2 and gcs up sets the bridge to read it; a bad format
    names the key and the allowed values."""
    import argparse

    from gcs.stack.robotics import mocap_sets
    from sitl_vehicle.config import load_drone_sitl, load_rover_sitl, load_scenario
    from sitl_vehicle.processes.rover import rover_with_scenario
    from sitl_vehicle.world.setup import sitl_with_scenario
    f = ROOT / "configs" / "scenarios" / "ros2_mocap.toml"
    sc = load_scenario(f)
    assert sc.mocap_format == ("ros2", "ros2dds")
    assert load_scenario(ROOT / "configs" / "scenarios" / "experiment_like.toml").mocap_format \
        is None
    sitl = ROOT / "configs" / "sitl"
    assert sitl_with_scenario(load_drone_sitl(sitl / "drone.toml"), sc).mocap_out.format == "ros2"
    assert rover_with_scenario(load_rover_sitl(sitl / "rover.toml"), sc).mocap_out.format == "ros2"
    veh, br = mocap_sets(argparse.Namespace(scenario=str(f), mocap_format=None,
                                            mocap_layout=None))
    assert "source.drone.format=ros2" in br and "source.rover.format=ros2" in br
    assert mocap_sets(argparse.Namespace(scenario=None, mocap_format=None,
                                         mocap_layout=None)) == ([], [])
    with pytest.raises(ConfigError, match="'mocap_out.format' = 'ros3' is not one of own, ros2"):
        load_scenario(f, ["mocap_out.format=ros3"])


@pytest.mark.processes
def test_replay_publishes_a_recording_as_ros2(tmp_path):
    """sitl-bridge replay --mocap-format ros2 --mocap-layout rmw_zenoh: a recorded CSV
    (NED) comes out as PoseStamped in CDR on rmw_zenoh's keys, ENU, and reads back."""
    import subprocess
    import sys

    from harness import wait_for
    csv = tmp_path / "rec.csv"
    rows = [(0.01 * k, "drone" if k % 2 else "rover", 0.1 * k, -0.2 * k, -1.0)
            for k in range(20)]
    csv.write_text("t_s,body,x,y,z,qw,qx,qy,qz\n" + "".join(
        f"{t},{b},{x},{y},{z},1,0,0,0\n" for t, b, x, y, z in rows))
    port = _free_port()
    got = []
    p = subprocess.Popen([sys.executable, "-m", "bridge.main", "replay", str(csv), "--loop",
                          "--mocap-format", "ros2", "--mocap-layout", "rmw_zenoh",
                          "--listen", f"tcp/127.0.0.1:{port}"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert "READY" in p.stdout.readline()
        zs = open_session(connect=[f"tcp/127.0.0.1:{port}"])
        sub = zs.declare_subscriber("0/sitl/vrpn_mocap/*/pose/**", lambda s: got.append(
            (str(s.key_expr), bytes(s.payload.to_bytes()))))
        wait_for(lambda: len(got) >= 60, 30, "60 replayed ROS 2 poses")
        sub.undeclare()
        zs.close()
    finally:
        p.terminate()
        p.wait(timeout=10)
    want = {(round(t * 1e6), b): (x, y, z) for t, b, x, y, z in rows}
    for key, data in got:
        body = key.split("/")[3]
        assert key.startswith(f"0/sitl/vrpn_mocap/{body}/pose/geometry_msgs::msg::dds_::"
                              "PoseStamped_/RIHS01_")
        d = ros2.decode(data, MocapSource(format="ros2", topic="/x", name=body,
                                          frame_id="world"))
        assert np.allclose(d.p_ned_m, want[(d.t_us, body)], atol=1e-12)
