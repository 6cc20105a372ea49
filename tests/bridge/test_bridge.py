"""The bridge: codecs, the landing supervisor as pure logic, forwarding at 100 Hz, and
an end-to-end landing on the moving rover requested over zenoh."""
import json
import math
import socket
import struct
import time

import numpy as np
import pytest

from bridge.supervisor import Inputs, Phase, Supervisor, SupervisorParams, VehicleView
from harness import Gcs, Stack
from pymavlink.dialects.v20 import common as MAV
from sitl_vehicle.codecs import (DecodeError, MocapPose, TruthState, decode_pose, decode_truth,
                                 encode_pose, encode_truth)
from sitl_vehicle.config import load_guidance
from harness import takeoff as _takeoff

from conftest import ROOT

LANDING = load_guidance(ROOT / "configs" / "guidance.toml").landing


def test_pose_and_truth_codecs_round_trip():
    p = MocapPose(123456789, 42, (1.5, -2.25, -0.3), (0.7071067811865476, 0.0, 0.0,
                                                      0.7071067811865476))
    data = encode_pose(p)
    assert len(data) == 80 and data[:4] == b"MOCP"
    assert decode_pose(data) == p
    s = TruthState(5, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    assert decode_truth(encode_truth(s)) == s


@pytest.mark.parametrize("bad", [b"", b"MOCP", b"x" * 80,
                                 b"MOCP\x02" + bytes(75),
                                 encode_pose(MocapPose(1, 1, (0, 0, 0), (1, 0, 0, 0)))[:-1]])
def test_bad_payloads_raise_decode_error(bad):
    with pytest.raises(DecodeError):
        decode_pose(bad)


def test_nan_and_non_unit_quaternion_rejected():
    good = bytearray(encode_pose(MocapPose(1, 1, (0, 0, 0), (1, 0, 0, 0))))
    nan = bytearray(good)
    nan[24:32] = struct.pack("<d", math.nan)
    with pytest.raises(DecodeError):
        decode_pose(bytes(nan))
    q = bytearray(good)
    q[48:56] = struct.pack("<d", 3.0)
    with pytest.raises(DecodeError):
        decode_pose(bytes(q))


def _inp(t, d=np.array([0.0, 0.0, -1.3]), r=np.array([0.0, 0.0, -0.3]), age=0.0, rage=0.0,
         armed=True, in_air=True, landed=2, mode=(4, 3)):
    return Inputs(t, d, age, r, rage, VehicleView(armed, in_air, landed, mode[0], mode[1], t))


def test_supervisor_hands_off_with_the_dwell_and_reports():
    sup = Supervisor(SupervisorParams(LANDING))
    ok, why = sup.request(_inp(0.0), z_offset_m=1.0)
    assert ok and sup.phase is Phase.APPROACH
    acts = sup.step(_inp(0.0, d=np.array([0.5, 0.0, -1.3])))
    assert acts[0].kind == "follow" and acts[0].value == (1.0,)
    # inside the radius, but not for the dwell yet
    t = 0.0
    for _ in range(20):
        t += 0.01
        sup.step(_inp(t, d=np.array([0.02, 0.0, -1.3]), mode=(4, 8)))
    assert sup.phase is Phase.APPROACH
    # out (hysteresis resets the dwell), then inside long enough
    sup.step(_inp(t + 0.01, d=np.array([0.06, 0.0, -1.3]), mode=(4, 8)))
    t += 0.02
    acts = []
    while sup.phase is Phase.APPROACH and t < 2.0:
        acts = sup.step(_inp(t, d=np.array([0.01, 0.0, -1.3]), mode=(4, 8)))
        t += 0.01
    assert sup.phase is Phase.LANDING and t - 0.21 >= LANDING.dwell_s - 0.02
    assert [a.kind for a in acts] == ["precland"]
    # touchdown: the vehicle says ON_GROUND; the error comes from motion capture
    sup.step(_inp(t, d=np.array([0.012, -0.005, -0.3]), landed=1, mode=(4, 9)))
    assert sup.touchdown_error_m == pytest.approx([0.012, -0.005, 0.0])
    sup.step(_inp(t + 1.0, armed=False, in_air=False, landed=1, mode=(4, 9)))
    assert sup.phase is Phase.LANDED and sup.result["success"]
    assert sup.result["touchdown_horizontal_error_m"] == pytest.approx(math.hypot(0.012, 0.005))


def test_supervisor_refuses_and_aborts():
    sup = Supervisor(SupervisorParams(LANDING))
    assert sup.request(_inp(0.0, armed=False, in_air=False))[0] is False
    assert "not flying" in sup.request(_inp(0.0, in_air=False))[1]
    assert "rover" in sup.request(_inp(0.0, rage=2.0))[1]
    assert "out of" in sup.request(_inp(0.0), z_offset_m=-1)[1]
    assert sup.abort(_inp(0.0))[0] is False
    assert sup.request(_inp(0.0))[0]
    assert sup.request(_inp(0.1))[0] is False            # already running
    # the rover goes silent: abort, climb over the drone to the safe height
    acts = sup.step(_inp(1.0, rage=1.0))
    assert sup.phase is Phase.ABORTED and sup.reason == "rover lost"
    assert acts and acts[0].kind == "hold_at"
    assert acts[0].value[2] == pytest.approx(-0.3 - 1.5)
    # a new request works after the abort; an abort request ends it
    assert sup.request(_inp(2.0))[0]
    assert sup.abort(_inp(2.1))[0] and sup.phase is Phase.ABORTED
    # the drone's motion capture lost
    assert sup.request(_inp(3.0))[0]
    sup.step(_inp(4.0, age=1.0))
    assert sup.phase is Phase.ABORTED and "drone" in sup.reason


def test_a_landing_the_vehicle_refuses_ends_with_its_reason_and_no_command_after():
    sup = Supervisor(SupervisorParams(LANDING))
    assert sup.request(_inp(0.0))[0]
    acts = sup.step(_inp(0.1))
    assert [a.kind for a in acts] == ["follow"]
    sup.refused("FOLLOW_TARGET", "the rover accelerates at 6.2 m/s^2 RMS")
    assert sup.phase is Phase.ABORTED
    assert sup.reason == "the vehicle refused FOLLOW_TARGET: the rover accelerates at 6.2 m/s^2 RMS"
    # the vehicle holds where it is: the supervisor neither asks again nor moves it
    assert sup.step(_inp(1.5)) == [] and sup.step(_inp(3.0)) == []


@pytest.mark.processes
def test_bridge_forwards_at_100_hz_within_one_percent(tmp_path):
    """Ten seconds of the vehicles' motion capture through the bridge into a UDP
    socket standing in for the vehicle's bridge port: on the wall clock (--realtime),
    since the vehicle that would close the lockstep is not listening. Judged against
    what the vehicles published (the test's own zenoh subscriber), by the samples'
    stamps: on an idle machine that is the 100 Hz streams, 1,000 samples each; on a
    loaded one the rover's world skips ticks to keep the wall clock (a real rover's
    does through a stall: processes/rover.py _next_t), and what is asked of the bridge
    is still every sample published, once."""
    from sitl_vehicle.codecs import decode_pose
    st = Stack(tmp_path, realtime=True)
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fake.bind(("127.0.0.1", 0))
    fake.settimeout(0.2)
    st.ports["bridge_fake"] = fake.getsockname()[1]
    kinds = {"ODOMETRY": "drone", "LANDING_TARGET": "rover"}
    published: dict[str, set] = {k: set() for k in kinds}
    zs = subs = None
    try:
        st.start_drone()
        st.start_rover()
        zs = st.zenoh()

        def on(kind):
            return lambda s: published[kind].add(decode_pose(bytes(s.payload.to_bytes())).t_us)
        subs = [zs.declare_subscriber(f"sitl/mocap/{body}/pose", on(kind))
                for kind, body in kinds.items()]
        argv = st.bridge_args()
        argv[1] = str(st.ports["bridge_fake"])
        import sys
        st.start("bridge", [sys.executable, "-m", "bridge.main", *argv])
        parser = MAV.MAVLink(None)
        stamps: dict[str, list[int]] = {k: [] for k in kinds}

        def spans_10_s() -> bool:
            return all(len(v) > 1 and v[-1] - v[0] >= 10_500_000 for v in stamps.values())

        t_end = time.monotonic() + 120.0
        while not spans_10_s():
            assert time.monotonic() < t_end, {k: len(v) for k, v in stamps.items()}
            try:
                data, _ = fake.recvfrom(65535)
            except socket.timeout:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() in stamps:
                    stamps[m.get_type()].append(m.time_usec)
        time.sleep(0.2)                       # the subscriber's last samples of the window
        for kind, v in stamps.items():
            lo, hi = v[0] + 500_000, v[0] + 10_500_000      # 10 s, past the first 0.5 s
            sent = {t for t in published[kind] if lo <= t < hi}
            got = [t for t in v if lo <= t < hi]
            missing = sent - set(got)
            print(f"{kind}: {len(sent)} published in 10 s of vehicle time, "
                  f"{len(got)} forwarded, {len(missing)} missing")
            assert len(sent) > 500, (kind, len(sent))           # the stream was going
            assert len(missing) <= 0.01 * len(sent), (kind, len(missing), len(sent))
            assert len(got) == len(set(got)), (kind, "a sample forwarded twice")
    finally:
        for sub in subs or ():
            sub.undeclare()
        if zs is not None:
            zs.close()
        st.stop()
        fake.close()


@pytest.mark.processes
def test_end_to_end_landing_requested_over_zenoh(make_stack):
    st = make_stack(speed=2.0, rover_extra=("--set", "rover.start_mode=AUTO"))
    g = Gcs(st)
    zs = st.zenoh()
    try:
        states = []
        sub = zs.declare_subscriber("sitl/landing/state",
                                    lambda s: states.append(json.loads(bytes(s.payload.to_bytes()))))
        # refused while on the ground, with the reason (once the bridge has heard the
        # vehicle: until then the reason is that)
        t0 = time.monotonic()
        r = st.request(zs, {"action": "land"})
        while r["reason"] == "no vehicle heard" and time.monotonic() - t0 < 10:
            time.sleep(0.2)
            r = st.request(zs, {"action": "land"})
        assert r["accepted"] is False and "not flying" in r["reason"]
        r = st.request(zs, {"action": "jump"})
        assert r["accepted"] is False and "unknown action" in r["reason"]
        _takeoff(g, 1.5, speed=2.0)
        r = st.request(zs, {"action": "land", "z_offset_m": 1.0})
        assert r["accepted"], r
        t0 = time.monotonic()
        while time.monotonic() - t0 < 40:
            g.latest("HEARTBEAT", 1, 0.2)          # keep reading (and heartbeating)
            if states and states[-1]["phase"] in ("landed", "aborted"):
                break
        final = states[-1]
        assert final["phase"] == "landed", (final, st.logs()[-3000:])
        res = final["result"]
        assert res["touchdown_horizontal_error_m"] < 0.3             # inside the platform
        assert res["t_request_s"] < res["t_handoff_s"] < res["t_touchdown_s"]
        phases = [s["phase"] for s in states]
        assert phases.index("approach") < phases.index("landing") < phases.index("landed")
        # the ground station heard the supervisor's own reports (component 191)
        g.latest("HEARTBEAT", 1, 1.0)           # reads all that is buffered
        assert any(t.startswith("handoff:") for t in g.texts), g.texts
        sub.undeclare()
    finally:
        zs.close()


@pytest.mark.processes
def test_two_pairs_fly_at_once_each_on_its_own_namespace(tmp_path):
    a = Stack(tmp_path / "a", ns="pair_a", drone_id=1, rover_id=2)
    b = Stack(tmp_path / "b", ns="pair_b", drone_id=3, rover_id=4)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    try:
        a.start_drone()
        b.start_drone(("--set", "world.initial_position_ned_m=[4.0, 2.0, 0.0]"))
        a.start_rover()
        b.start_rover(("--set", "rover.initial_position_ned_m=[6.0, 2.0]"))
        a.start_bridge()
        b.start_bridge()
        ga, gb = Gcs(a), Gcs(b)
        _takeoff(ga, 1.5)                   # MIS_TAKEOFF_ALT is the least (PX4)
        assert gb.recv(["HEARTBEAT"], 5, sysid=3) is not None
        _takeoff_b = gb
        ok = _takeoff_b.wait(lambda m: m.onboard_control_sensors_health &
                             MAV.MAV_SYS_STATUS_PREARM_CHECK, 15, types=("SYS_STATUS",), sysid=3)
        assert ok is not None
        assert gb.command(400, 1, sysid=3) == MAV.MAV_RESULT_ACCEPTED
        assert gb.command(22, 0, 0, 0, math.nan, math.nan, math.nan, 488.0 + 2.0, sysid=3) == \
            MAV.MAV_RESULT_ACCEPTED
        hb = gb.wait(lambda m: abs(m.z + 2.0) < 0.05, 20, sysid=3)
        assert hb is not None and abs(hb.x - 4.0) < 0.05 and abs(hb.y - 2.0) < 0.05
        pa = ga.local_position(sysid=1)
        assert abs(pa.z + 1.5) < 0.05 and abs(pa.x) < 0.05
        # each rover reports as its own system
        assert gb.recv(["HEARTBEAT"], 5, sysid=4).type == MAV.MAV_TYPE_GROUND_ROVER
        assert ga.recv(["HEARTBEAT"], 5, sysid=2).type == MAV.MAV_TYPE_GROUND_ROVER
    except Exception:
        print(a.logs(), b.logs())
        raise
    finally:
        a.stop()
        b.stop()


def test_supervisor_never_fights_a_failsafe():
    sup = Supervisor(SupervisorParams(LANDING))
    assert sup.request(_inp(0.0))[0]
    sup.step(_inp(0.1, mode=(4, 3)))                  # not in FOLLOW yet: it asks
    sup.step(_inp(0.2, mode=(4, 8)))                  # now it is
    acts = sup.step(_inp(0.3, mode=(4, 6)))           # a failsafe switched to LAND
    assert sup.phase is Phase.ABORTED and "left FOLLOW_TARGET" in sup.reason
    assert all(a.kind != "follow" for a in acts)
    assert sup.step(_inp(0.4, mode=(4, 6))) == []     # and does not reposition it either


def test_a_sender_far_ahead_does_not_lock_the_real_stream_out():
    """bridge.relay.out_of_order: a repeat or a reorder is out of order; a pose behind
    a sender that jumped far ahead (sequence numbers from 10,000,000, as the spoofer of
    tests/processes/test_secured_stack.py) is judged on its own, as is a wrapped counter."""
    from bridge.relay import BodyStats, out_of_order
    st = BodyStats(last_seq=5000, last_t_us=50_000_000)
    assert not out_of_order(BodyStats(), 0, 0)                     # the first pose
    assert out_of_order(st, 5000, 50_000_000)                      # a repeat
    assert out_of_order(st, 4990, 49_900_000)                      # reordered
    assert out_of_order(st, 5001, 49_990_000)                      # time went back 10 ms
    assert not out_of_order(st, 5001, 50_010_000)                  # the next one
    spoofed = BodyStats(last_seq=10_000_000, last_t_us=50_005_000)
    assert not out_of_order(spoofed, 5001, 50_010_000)             # the real one after it
    wrapped = BodyStats(last_seq=0xFFFFFFFF, last_t_us=50_000_000)
    assert not out_of_order(wrapped, 0, 50_010_000)
