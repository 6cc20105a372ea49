"""The flight log (sitl_vehicle/flightlog/): flight.mcap written from a lockstep run's
series and from a run folder's truth logs and tlog, read back with the mcap library's
reader: every channel, its schema, the expected message counts and values."""
import json
import math
import os
import struct

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from mcap.reader import make_reader  # noqa: E402
from pymavlink.dialects.v20 import common as MAV  # noqa: E402

from sitl_vehicle.flightlog.export import export_run  # noqa: E402
from sitl_vehicle.flightlog.lockstep_mcap import write  # noqa: E402
from sitl_vehicle.lockstep.record import COL, COLUMNS, cols  # noqa: E402


def _read(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        counts = {c.topic: s.statistics.channel_message_counts.get(i, 0)
                  for i, c in s.channels.items()}
        schemas = {c.topic: s.schemas[c.schema_id].name for c in s.channels.values()}
        msgs = {}
        for _, ch, m in r.iter_messages():
            msgs.setdefault(ch.topic, []).append(m)
    return counts, schemas, msgs


def test_lockstep_series_to_mcap(tmp_path):
    n = 250                                  # 2.5 s at 100 Hz
    s = np.zeros((n, len(COLUMNS)))
    t = np.arange(n) / 100.0
    s[:, COL["t"]] = t
    s[:, COL["x0"]] = np.sin(t)              # the plant's position (x0..x2)
    s[:, cols("rover", 3)] = [2.0, 0.0, -0.3]
    s[:, cols("pm", 3)] = s[:, cols("x", 3)]
    s[::2, cols("pm", 3)] = np.nan           # the motion capture at 50 Hz
    s[:, cols("rm", 3)] = [2.0, 0.0, -0.3]
    s[:, cols("off", 3)] = [0.0, 0.0, -1.0]
    s[:, COL["phase"]] = 0
    s[150:, COL["phase"]] = 1
    counts = write(s, {"t_request_s": 1.5}, tmp_path / "flight.mcap")
    got, schemas, msgs = _read(tmp_path / "flight.mcap")
    assert got == counts
    assert got["/drone/truth"] == got["/rover/truth"] == got["/rover/mocap"] == n
    assert got["/drone/mocap"] == n // 2
    assert got["/scene"] == 25 and got["/drone/ehgo"] == got["/drone/estimate"] == 25
    assert got["/supervisor/state"] == 4             # every 1 s and at the phase change
    assert got["/tf"] == 25                      # world -> ned, ned -> bodies, with the scene
    assert schemas["/drone/truth"] == "foxglove.PoseInFrame"
    assert schemas["/scene"] == "foxglove.SceneUpdate"
    assert schemas["/tf"] == "foxglove.FrameTransforms"
    assert schemas["/drone/ehgo"] == "ehgo_sitl.drone.ehgo"
    times = [m.log_time for m in msgs["/drone/truth"]]
    assert times == [round(x * 1e9) for x in t]      # vehicle time, ns
    ehgo = json.loads(msgs["/drone/ehgo"][3].data)
    assert ehgo["t_s"] == 0.3 and len(ehgo["sigma_rho_hat"]) == 3
    phases = [json.loads(m.data)["phase"] for m in msgs["/supervisor/state"]]
    assert phases[0] != phases[-1]


def _tlog(path, msgs):
    """A tlog as the vehicle writes one: each frame after its 8-byte wall time (us)."""
    mav = {}
    with open(path, "wb") as f:
        for i, (src, comp, m) in enumerate(msgs):
            link = mav.setdefault((src, comp), MAV.MAVLink(None, srcSystem=src,
                                                           srcComponent=comp))
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + i * 1000) + m.pack(link))
            link.seq = (link.seq + 1) % 256


def test_run_folder_to_mcap(tmp_path):
    nan = math.nan
    n = 100
    with open(tmp_path / "drone1_truth.csv", "w") as f:
        f.write("t_s,x,y,z,vx,vy,vz,roll,pitch,yaw,p,q,r,contact,mode,armed\n")
        for k in range(n):
            f.write(f"{k / 100:.3f},{k * 0.01},0,-1,1,0,0,0,0,0.5,0,0,0,0,AUTO.LOITER,1\n")
        f.write("1.000,0.5,0")                     # a torn last line (killed process)
    with open(tmp_path / "rover2_truth.csv", "w") as f:
        f.write("t_s,x,y,z,vx,vy,vz,mode\n")
        for k in range(n):
            f.write(f"{k / 100:.3f},2,0,-0.3,0.3,0,0,AUTO\n")
    msgs = []
    for k in range(n):
        msgs.append((1, 191, MAV.MAVLink_odometry_message(
            k * 10_000, 1, 12, k * 0.01, 0, -1, [1, 0, 0, 0], nan, nan, nan, nan, nan, nan,
            [nan] * 21, [nan] * 21, 0, 6, 100)))
        msgs.append((1, 191, MAV.MAVLink_landing_target_message(
            k * 10_000, 2, 1, 0, 0, 0, 0.6, 0.6, 2, 0, -0.3, [1, 0, 0, 0], 3, 1)))
        if k % 10 == 0:
            msgs.append((1, 1, MAV.MAVLink_local_position_ned_message(
                k * 10, k * 0.01, 0, -1, 1, 0, 0)))
            for name in (b"SIG_RHO", b"VSIG_XI", b"ROV_VEL", b"ROV_ACC", b"ROV_JERK"):
                msgs.append((1, 1, MAV.MAVLink_debug_vect_message(name, k * 10_000, 0.1, 0.2,
                                                                  0.3)))
        if k % 50 == 0:
            msgs.append((1, 1, MAV.MAVLink_heartbeat_message(2, 12, 129, 4 << 16 | 3 << 24,
                                                             4, 3)))
            msgs.append((2, 1, MAV.MAVLink_heartbeat_message(10, 12, 129, 0, 4, 3)))
    _tlog(tmp_path / "drone1.tlog", msgs)
    out, counts = export_run(tmp_path)
    assert out == tmp_path / "flight.mcap"
    got, schemas, m = _read(out)
    assert got == counts
    for t in ("/drone/truth", "/rover/truth", "/drone/mocap", "/rover/mocap"):
        assert got[t] == n, (t, got)
    assert got["/drone/ehgo"] == got["/drone/estimate"] == 10
    assert got["/vehicle/mode"] == 2                 # the drone's only, not the rover's
    mode = json.loads(m["/vehicle/mode"][0].data)
    assert mode["mode"] == "AUTO.LOITER" and mode["armed"] is True
    est = json.loads(m["/drone/estimate"][5].data)
    assert est["t_s"] == 0.5 and abs(est["p_err_m"]) < 1e-9
    assert [x.log_time for x in m["/drone/mocap"]] == [k * 10_000_000 for k in range(n)]
    n_mocap = sum(1 for m_ in msgs if m_[2].get_type() == "ODOMETRY")
    assert n_mocap == n
    # one more second of motion capture, then the statistics of each second: 100 Hz
    with open(tmp_path / "drone1_truth.csv", "a") as f:
        f.write("\n" + "".join(f"{k / 100:.3f},0,0,-1,0,0,0,0,0,0,0,0,0,0,AUTO.LOITER,1\n"
                                for k in range(n, 2 * n + 1)))
    msgs += [(1, 191, MAV.MAVLink_odometry_message(
        k * 10_000, 1, 12, 0, 0, -1, [1, 0, 0, 0], nan, nan, nan, nan, nan, nan,
        [nan] * 21, [nan] * 21, 0, 6, 100)) for k in range(n, 2 * n)]
    _tlog(tmp_path / "drone1.tlog", msgs)
    out3, _ = export_run(tmp_path, tmp_path / "again.mcap")
    stats = [json.loads(x.data) for x in _read(out3)[2]["/mocap/stats"]]
    assert [s["t_s"] for s in stats] == [1.0, 2.0]
    assert [s["drone"]["rate_hz"] for s in stats] == [100, 100]
    assert stats[1]["drone"]["age_s"] == 0.01 and stats[1]["rover"]["rate_hz"] == 0
    # a second export beside a flight.mcap (the live one of gcs up) leaves it alone
    out2, _ = export_run(tmp_path)
    assert out2 == tmp_path / "flight_from_logs.mcap"


def test_foxglove_layout_opens_every_channel():
    """configs/foxglove/layout.json: each panel reads a channel the flight log has, and
    between them they show every channel but the transforms."""
    from conftest import ROOT
    from sitl_vehicle.flightlog.channels import JSON_TOPICS, POSE_TOPICS
    layout = json.loads((ROOT / "configs" / "foxglove" / "layout.json").read_text())
    panels = layout["configById"]
    used = set()
    for pid, cfg in panels.items():
        if pid.startswith("3D!"):
            used |= set(cfg["topics"])
        elif pid.startswith("Plot!"):
            used |= {p["value"].split(".", 1)[0] for p in cfg["paths"]}
        elif pid.startswith("RawMessages!"):
            used.add(cfg["topicPath"])
    known = set(JSON_TOPICS) | set(POSE_TOPICS) | {"/scene", "/tf"}
    assert used <= known, used - known
    assert set(JSON_TOPICS) | {"/scene", "/drone/truth", "/drone/mocap"} <= used

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)


def test_live_server_delivers_the_pose_channels_at_their_rate():
    """The Foxglove WebSocket server of a FlightLog (loopback, an ephemeral port) and a
    client speaking Foxglove's protocol (tests/foxglove_ws.py): the four pose channels,
    logged at 100 Hz, arrive at 90 % of that or more, and nothing else is sent."""
    import threading
    import time

    from foxglove_ws import collect
    from sitl_vehicle.flightlog.channels import FlightLog, POSE_TOPICS
    log = FlightLog(None, port=0)
    stop = threading.Event()

    def publish():
        k, t0 = 0, time.monotonic()
        while not stop.is_set():
            t_ns = k * 10_000_000
            for body in ("drone", "rover"):
                log.pose(body, "truth", t_ns, (0.01 * k, 0.0, -1.0))
                log.pose(body, "mocap", t_ns, (0.01 * k, 0.0, -1.0))
            k += 1
            time.sleep(max(0.0, t0 + k * 0.01 - time.monotonic()))

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    try:
        got, schemas = collect(f"ws://127.0.0.1:{log.port}", POSE_TOPICS, 2.0)
    finally:
        stop.set()
        th.join(5)
        log.close()
    for t in POSE_TOPICS:
        ts = got[t]
        assert schemas[t] == "foxglove.PoseInFrame"
        assert len(ts) >= 0.9 * 100 * 1.5, (t, len(ts))        # 2 s of wall at 100 Hz
        steps = np.diff(ts)
        assert (steps == 10_000_000).mean() >= 0.9, f"{t}: gaps {sorted(set(steps))[:5]}"


def test_gcs_log_export_mcap(tmp_path, capsys):
    """`gcs log export RUN --mcap` (exit 0, what it wrote), `--csv --mcap` both, and
    neither: bad input, exit 2, saying what to give; a run without logs: exit 1."""
    from gcs import cli
    with open(tmp_path / "drone1_truth.csv", "w") as f:
        f.write("t_s,x,y,z,vx,vy,vz,roll,pitch,yaw\n" + "".join(
            f"{k / 100:.2f},0,0,-1,0,0,0,0,0,0\n" for k in range(50)))
    _tlog(tmp_path / "drone1.tlog", [(1, 1, MAV.MAVLink_heartbeat_message(
        2, 12, 129, 4 << 16 | 3 << 24, 4, 3))])
    assert cli.main(["log", "export", str(tmp_path), "--mcap"]) == 0
    out = capsys.readouterr().out
    assert f"-> {tmp_path / 'flight.mcap'}" in out and "/drone/truth 50" in out
    assert _read(tmp_path / "flight.mcap")[0]["/drone/truth"] == 50
    assert cli.main(["log", "export", str(tmp_path), "--csv", "--mcap"]) == 0
    out = capsys.readouterr().out
    assert "flight_from_logs.mcap" in out and (tmp_path / "drone1_csv" / "HEARTBEAT.csv").exists()
    assert cli.main(["log", "export", str(tmp_path)]) == 2
    assert "--csv and/or --mcap" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["log", "export", str(empty), "--mcap"]) == 1
    assert "no drone*_truth.csv nor drone*.tlog" in capsys.readouterr().err


def test_only_the_frames_the_feed_reads_are_parsed():
    """The flight-log process drops the link's other messages unparsed (by msgid and
    system id, signed frames stepped over whole)."""
    from sitl_vehicle.flightlog.live import wanted_frames
    from sitl_vehicle.mavlink.links import setup_signing
    d, r = MAV.MAVLink(None, srcSystem=1, srcComponent=1), MAV.MAVLink(None, srcSystem=2,
                                                                        srcComponent=1)
    hb = MAV.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3)
    att = MAV.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0)
    lp = MAV.MAVLink_local_position_ned_message(5, 1, 2, 3, 0, 0, 0)
    s = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
    setup_signing(s, bytes(32), link_id=1, sign_outgoing=True)
    data = att.pack(d) + hb.pack(r) + lp.pack(s) + hb.pack(d)
    got = MAV.MAVLink(None).parse_buffer(wanted_frames(data)) or []
    assert [(m.get_type(), m.get_srcSystem()) for m in got] == [
        ("LOCAL_POSITION_NED", 1), ("HEARTBEAT", 1)]
    assert wanted_frames(b"\xfe\x09junk") == b""
