"""ROS 2 motion capture end to end, real processes: `gcs up --mocap-format ros2` makes
the vehicles' motion-capture emulators publish geometry_msgs/msg/PoseStamped in CDR
(rosbags), the drone's on zenoh-bridge-ros2dds's key (the topic) and the rover's on
rmw_zenoh's (domain/topic/type/hash), ENU as ROS drivers publish; the bridge reads
both and the drone takes off and lands on the moving rover. Meanwhile a foreign
publisher puts malformed CDR and poses in another frame_id on the drone's key: refused,
counted, said, and the hovering drone does not move. A Foxglove WebSocket client gets
the pose channels at their rate, and flight.mcap, read back with the mcap library,
holds every channel with the expected counts."""
import json
import math
import time

import pytest

from foxglove_ws import collect
from harness import free_port, gcs_system, run_gcs as gcs, wait_for
from sitl_vehicle import ros2
from sitl_vehicle.codecs import decode_truth
from sitl_vehicle.config.ros2 import MocapSource
from sitl_vehicle.zenoh_io import open_session

pytestmark = pytest.mark.processes

POSE_TOPICS = ["/drone/truth", "/rover/truth", "/drone/mocap", "/rover/mocap"]
JSON_TOPICS = ["/drone/estimate", "/drone/ehgo", "/vehicle/mode", "/supervisor/state",
               "/mocap/stats"]


def _foreign_poses(t_us: int) -> list[bytes]:
    """What a misconfigured or broken source would put on the drone's key: CDR that does
    not decode, and well-formed poses 3 m off in frame 'map' (the bridge wants 'world')."""
    src = MocapSource(format="ros2", topic="/x", name="drone", frame_id="map")
    from sitl_vehicle.codecs import MocapPose
    wrong = ros2.encode(MocapPose(t_us, 0, (3.0, 3.0, -1.5), (1.0, 0.0, 0.0, 0.0)), src)
    return [b"\x00\x01\x00\x00" + b"\xfe" * 40, wrong[:50], wrong]


def test_ros2_mocap_lands_on_the_rover_refuses_bad_poses_and_logs_mcap(tmp_path):
    port = free_port(kind=__import__("socket").SOCK_STREAM)
    with gcs_system(tmp_path, "--mocap-format", "ros2",
                    "--set-rover", "mocap_out.layout=rmw_zenoh",
                    "--set-bridge", "source.rover.layout=rmw_zenoh",
                    "--set-bridge", "source.drone.frame_id=world",
                    "--foxglove", str(port), flight_log=True) as session:
        run = tmp_path / "run"
        blog = (run / "bridge.log").read_text()
        assert "drone motion capture: ROS 2 geometry_msgs/msg/PoseStamped (ros2dds" in blog
        assert "on zenoh key sitl/vrpn_mocap/drone/pose" in blog
        assert "on zenoh key 0/sitl/vrpn_mocap/rover/pose/geometry_msgs::msg::dds_::" \
               "PoseStamped_/*" in blog

        # live: a Foxglove client gets every pose channel at >= 90 % of its 100 Hz (in
        # vehicle time, the messages' log times: the machine's load slows the clock, not
        # the share delivered)
        got, schemas = collect(f"ws://127.0.0.1:{port}", POSE_TOPICS, 3.0,
                               connect_timeout=30.0, min_count=300, max_seconds=60.0)
        scene, scene_schema = collect(f"ws://127.0.0.1:{port}", ["/scene"], 1.0,
                                      min_count=10, max_seconds=60.0)
        for t in POSE_TOPICS:
            ts = got[t]
            assert schemas[t] == "foxglove.PoseInFrame"
            assert len(ts) >= 300, (t, len(ts))
            span = (ts[-1] - ts[0]) / 1e9
            rate = (len(ts) - 1) / span
            assert rate >= 0.9 * 100.0, f"{t}: {rate:.1f} Hz over {span:.2f} s"
        assert scene_schema["/scene"] == "foxglove.SceneUpdate"
        assert len(scene["/scene"]) >= 10

        r = gcs(session, "takeoff", "--alt", "1.5")
        assert r.returncode == 0, r.stdout + r.stderr

        ports = json.loads(session.read_text())["ports"]
        zs = open_session(connect=[f"tcp/127.0.0.1:{ports['z_bridge']}"])
        truth, stats = [], []
        subs = [zs.declare_subscriber("sitl/truth/drone/state",
                                      lambda s: truth.append(decode_truth(
                                          bytes(s.payload.to_bytes())))),
                zs.declare_subscriber("sitl/bridge/stats",
                                      lambda s: stats.append(json.loads(
                                          bytes(s.payload.to_bytes()))))]
        try:
            wait_for(lambda: len(truth) > 20 and stats, 30, "truth and bridge stats")
            before = stats[-1]["drone"]
            p0 = truth[-1].p_ned_m
            n0 = len(truth)
            pub = zs.declare_publisher("sitl/vrpn_mocap/drone/pose")
            t_us = truth[-1].t_us
            for _ in range(20):
                for b in _foreign_poses(t_us):
                    pub.put(b)
                time.sleep(0.02)
            s = wait_for(lambda: stats and stats[-1]["drone"]["wrong_frame"] >=
                         before["wrong_frame"] + 20 and stats[-1]["drone"]["decode_errors"] >=
                         before["decode_errors"] + 40 and stats[-1]["drone"], 30,
                         "the bridge to count the refused poses")
            assert s["wrong_frame"] == before["wrong_frame"] + 20
            assert s["decode_errors"] == before["decode_errors"] + 40
            assert "frame_id 'map', expected 'world'" in s["last_error"]
            # hovering through it: 1 s of vehicle time after the injection, not moved
            t_end = truth[-1].t_us + 1_000_000
            wait_for(lambda: truth[-1].t_us >= t_end, 60, "1 s of vehicle time")
            moved = max(math.dist(p0, x.p_ned_m) for x in truth[n0:])
            assert moved < 0.03, f"the drone moved {moved * 100:.1f} cm"
        finally:
            for sub in subs:
                sub.undeclare()
            zs.close()
        blog = (run / "bridge.log").read_text()
        assert "drone motion capture refused (wrong_frame" in blog
        assert "drone motion capture refused (malformed" in blog

        r = gcs(session, "land", "--on-rover")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "landed on the rover: touchdown error" in r.stdout
        r = gcs(session, "down")
        assert r.returncode == 0, r.stdout + r.stderr

    # flight.mcap of the run, read back with the mcap library's reader
    from mcap.reader import make_reader
    with open(run / "flight.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = {c.topic: summary.statistics.channel_message_counts.get(i, 0)
                  for i, c in summary.channels.items()}
        schemas = {c.topic: summary.schemas[c.schema_id].name
                   for c in summary.channels.values()}
        ehgo = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/drone/ehgo"])]
    assert set(POSE_TOPICS + JSON_TOPICS + ["/tf", "/scene"]) <= set(counts), counts
    rows = sum(1 for _ in open(run / "drone1_truth.csv")) - 1     # the truth at 100 Hz
    for t in POSE_TOPICS:
        assert schemas[t] == "foxglove.PoseInFrame"
        assert 0.95 * rows <= counts[t] <= rows + 5, (t, counts[t], rows)
    assert 0.09 * rows <= counts["/scene"] <= 0.11 * rows + 5
    assert 0.08 * rows / 10 <= counts["/drone/ehgo"] <= rows / 10 + 5      # 10 Hz
    assert counts["/supervisor/state"] > 2 and counts["/mocap/stats"] > 2
    assert counts["/vehicle/mode"] > 2 and counts["/drone/estimate"] > rows / 10
    assert all(len(e["sigma_rho_hat"]) == 3 for e in ehgo)
