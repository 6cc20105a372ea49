"""The real-time vehicle over pymavlink: commands and refusals, parameters, missions,
landing on the moving rover, failsafes, logs, the speed factor. Real processes on
loopback ports chosen per test; every wait is bounded."""
import csv
import math
import signal
import struct
import time

import pytest

from harness import HOME_ALT, Gcs, takeoff as _takeoff
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as MAV

pytestmark = pytest.mark.processes

NAN = math.nan


def test_commands_refusals_and_unknown(make_stack):
    st = make_stack(rover=False, bridge=False)
    g = Gcs(st)
    assert g.wait(lambda m: m.type == MAV.MAV_TYPE_HEXAROTOR and
                  m.autopilot == MAV.MAV_AUTOPILOT_PX4, 10, types=("HEARTBEAT",))
    # no motion capture yet: arming is refused with the reason
    assert g.command(400, 1) == MAV.MAV_RESULT_DENIED
    assert any("motion capture" in t for t in g.texts), g.texts
    assert g.command(22, 0, 0, 0, NAN, NAN, NAN, HOME_ALT + 1) == MAV.MAV_RESULT_DENIED
    assert g.command(31999) == MAV.MAV_RESULT_UNSUPPORTED
    assert g.command(400, 7) == MAV.MAV_RESULT_DENIED                 # bad param
    assert g.command(176, 1, 4, 9) == MAV.MAV_RESULT_TEMPORARILY_REJECTED  # PRECLAND, no rover
    assert g.command(176, 1, 6, 0) == MAV.MAV_RESULT_TEMPORARILY_REJECTED  # OFFBOARD, no stream
    # capabilities and home, as MAVSDK asks for them
    assert g.command(512, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == MAV.MAV_RESULT_ACCEPTED
    av = g.m.messages["AUTOPILOT_VERSION"]        # sent before the ACK
    assert av.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert av.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert g.command(512, MAV.MAVLINK_MSG_ID_HOME_POSITION) == MAV.MAV_RESULT_ACCEPTED
    assert g.m.messages["HOME_POSITION"].latitude == int(47.397742e7)
    # stream rates: SET_MESSAGE_INTERVAL to 20 Hz for ATTITUDE
    assert g.command(511, MAV.MAVLINK_MSG_ID_ATTITUDE, 50000) == MAV.MAV_RESULT_ACCEPTED
    assert g.command(511, 9999, 1000) == MAV.MAV_RESULT_DENIED
    # malformed bytes on the GCS port are dropped, the vehicle keeps talking
    g.m.write(b"\xfd\x09garbage" + bytes(40))
    g.m.write(struct.pack("<BBBBBBBHB", 0xFD, 200, 0, 0, 0, 255, 190, 76, 0) + bytes(10))
    assert g.recv(["HEARTBEAT"], 3) is not None
    assert st.procs[0].popen.poll() is None


def test_parameters_over_mavlink(make_stack):
    st = make_stack(speed=2.0, rover=False)
    g = Gcs(st)
    g.recv(["HEARTBEAT"], 10)
    g.m.mav.param_request_list_send(1, 1)
    vals = {}
    t0 = time.monotonic()
    count = None
    while time.monotonic() - t0 < 10 and (count is None or len(vals) < count):
        m = g.recv(["PARAM_VALUE"], 2)
        if m is None:
            break
        count = m.param_count
        vals[m.param_id] = m
    assert count and len(vals) == count >= 50
    assert vals["LND_RADIUS"].param_type == MAV.MAV_PARAM_TYPE_REAL32
    assert abs(vals["LND_RADIUS"].param_value - 0.04) < 1e-6
    rule = vals["LND_RULE"]
    assert rule.param_type == MAV.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", rule.param_value))[0] == 0  # bytewise INT32
    # read by name and by index
    g.m.mav.param_request_read_send(1, 1, b"CTL_GAMMA1", -1)
    assert abs(g.recv(["PARAM_VALUE"], 3).param_value - 3.0) < 1e-6
    g.m.mav.param_request_read_send(1, 1, b"", 0)
    assert g.recv(["PARAM_VALUE"], 3).param_index == 0
    # unknown name: PARAM_ERROR, not silence
    g.m.mav.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    err = g.recv(["PARAM_ERROR"], 3)
    assert err is not None and err.error == MAV.MAV_PARAM_ERROR_DOES_NOT_EXIST
    # out of range: refused, the old value is kept and echoed
    g.m.mav.param_set_send(1, 1, b"EHGO_EPS_T", 5.0, MAV.MAV_PARAM_TYPE_REAL32)
    err = g.recv(["PARAM_ERROR"], 3)
    assert err is not None and err.error == MAV.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    echo = g.recv(["PARAM_VALUE"], 3, cond=lambda m: m.param_id == "EHGO_EPS_T")
    assert abs(echo.param_value - 0.02) < 1e-6
    # wrong type for an INT32 parameter
    g.m.mav.param_set_send(1, 1, b"LND_RULE", 1.0, MAV.MAV_PARAM_TYPE_REAL32)
    assert g.recv(["PARAM_ERROR"], 3) is not None
    # a good INT32 set, bytewise
    g.m.mav.param_set_send(1, 1, b"LND_RULE", struct.unpack("<f", struct.pack("<i", 2))[0],
                           MAV.MAV_PARAM_TYPE_INT32)
    v = g.recv(["PARAM_VALUE"], 3, cond=lambda m: m.param_id == "LND_RULE" and
               struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 2)
    assert v is not None
    # in flight: change epsilon and the gains; the hover does not jump
    _takeoff(g, speed=2.0, tol=0.01)
    for name, val in (("EHGO_EPS_T", 0.03), ("CTL_BETA1", 12.0), ("EHGO_EPS_C", 0.03)):
        g.m.mav.param_set_send(1, 1, name.encode(), val, MAV.MAV_PARAM_TYPE_REAL32)
        got = g.recv(["PARAM_VALUE"], 3, cond=lambda m, n=name: m.param_id == n)
        assert abs(got.param_value - val) < 1e-6
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.0:
        lp = g.local_position()
        assert abs(lp.z + 1.5) < 0.03 and abs(lp.x) < 0.03 and abs(lp.y) < 0.03
    # save, change, load back
    assert g.command(245, 1) == MAV.MAV_RESULT_ACCEPTED
    g.m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.0, MAV.MAV_PARAM_TYPE_REAL32)
    g.recv(["PARAM_VALUE"], 3, cond=lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert g.command(245, 0) == MAV.MAV_RESULT_ACCEPTED
    g.m.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    assert abs(g.recv(["PARAM_VALUE"], 3).param_value - 1.5) < 1e-6
    assert (st.tmp / "run" / "params.txt").exists()


def _upload(g: Gcs, items):
    g.m.mav.mission_count_send(1, 1, len(items), 0)
    for _ in range(len(items)):
        req = g.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST"], 5)
        assert req is not None
        g.m.mav.send(items[req.seq])
    ack = g.recv(["MISSION_ACK"], 5)
    return ack.type


def _item(seq, cmd, x=0.0, y=0.0, z=0.0, p1=0.0, p2=0.0, frame=MAV.MAV_FRAME_LOCAL_NED):
    return MAV.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, NAN,
                                                int(round(x * 1e4)), int(round(y * 1e4)), z, 0)


def test_mission_upload_download_run(make_stack):
    st = make_stack(speed=2.0, rover=False)
    g = Gcs(st)
    g.recv(["HEARTBEAT"], 10)
    # a bad mission is refused whole: unknown command
    assert _upload(g, [_item(0, 22, z=-1.0), _item(1, 183)]) == MAV.MAV_MISSION_UNSUPPORTED
    items = [_item(0, 22, z=-1.2), _item(1, 16, 1.0, 0.5, -1.2), _item(2, 19, 1.0, 0.5, -1.2,
                                                                         p1=1.0),
             _item(3, 21, 1.0, 0.5)]
    assert _upload(g, items) == MAV.MAV_MISSION_ACCEPTED
    g.m.mav.mission_request_list_send(1, 1, 0)
    cnt = g.recv(["MISSION_COUNT"], 3)
    assert cnt.count == 4
    down = []
    for i in range(4):
        g.m.mav.mission_request_int_send(1, 1, i, 0)
        down.append(g.recv(["MISSION_ITEM_INT"], 3))
    assert [d.command for d in down] == [22, 16, 19, 21]
    assert (down[1].x, down[1].y, down[1].z) == (10000, 5000, pytest.approx(-1.2))
    g.wait(lambda m: m.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_PREARM_CHECK, 15,
           types=("SYS_STATUS",))
    assert g.command(400, 1) == MAV.MAV_RESULT_ACCEPTED
    assert g.command(300, 0, 3) == MAV.MAV_RESULT_ACCEPTED
    reached = set()
    t0 = time.monotonic()
    while time.monotonic() - t0 < 40 and len(reached) < 4:
        m = g.recv(["MISSION_ITEM_REACHED"], 1)
        if m is not None:
            reached.add(m.seq)
    assert reached == {0, 1, 2, 3}, g.texts
    lp = g.wait(lambda m: abs(m.x - 1.0) < 0.05 and abs(m.y - 0.5) < 0.05 and m.z > -0.05, 20)
    assert lp is not None
    hb = g.wait(lambda m: not m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, 10,
                types=("HEARTBEAT",))
    assert hb is not None
    cur = g.recv(["MISSION_CURRENT"], 3)
    assert cur.total == 4
    g.m.mav.mission_clear_all_send(1, 1, 0)
    assert g.recv(["MISSION_ACK"], 3).type == MAV.MAV_MISSION_ACCEPTED


def test_lands_on_the_moving_rover_and_logs(make_stack):
    st = make_stack(speed=2.0, rover_extra=("--set", "rover.start_mode=AUTO"))
    g = Gcs(st)
    _takeoff(g, 1.5, speed=2.0)
    # the documented one-command tracking: DO_FOLLOW with the height in param2
    assert g.command(32, 2, 1.0) == MAV.MAV_RESULT_ACCEPTED
    hb = g.wait(lambda m: m.custom_mode == (4 << 16 | 8 << 24), 3, types=("HEARTBEAT",))
    assert hb is not None
    assert g.command(21, 0, 2) == MAV.MAV_RESULT_ACCEPTED             # land on the rover
    landed = g.wait(lambda m: m.landed_state == MAV.MAV_LANDED_STATE_ON_GROUND, 60,
                    types=("EXTENDED_SYS_STATE",))
    assert landed is not None, g.texts
    assert any("landed on the rover" in t for t in g.texts), g.texts
    g.wait(lambda m: not m.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, 10, types=("HEARTBEAT",))
    time.sleep(1.0)
    # SIGTERM ends the vehicle cleanly, with its logs flushed
    drone = st.procs[0]
    drone.popen.send_signal(signal.SIGTERM)
    assert drone.popen.wait(timeout=10) == 0
    assert "stopped" in drone.text()
    # the plant says the drone sits on the platform, and rides with the rover
    rows = list(csv.DictReader(open(st.tmp / "run" / "drone1_truth.csv")))
    assert rows[-1]["contact"] == "2"
    # (contact 2 is the platform: the world attached the drone to the rover's top)
    moved = math.hypot(float(rows[-1]["x"]) - float(rows[-100]["x"]),
                       float(rows[-1]["y"]) - float(rows[-100]["y"]))
    assert all(r["contact"] == "2" for r in rows[-100:]) and moved > 0.1
    # its tlog reads back with pymavlink
    log = mavutil.mavlink_connection(str(st.tmp / "run" / "drone1.tlog"), dialect="common")
    types = set()
    while True:
        m = log.recv_match()
        if m is None:
            break
        types.add(m.get_type())
    assert {"HEARTBEAT", "ODOMETRY", "LANDING_TARGET", "COMMAND_LONG", "COMMAND_ACK",
            "EXTENDED_SYS_STATE", "DEBUG_VECT"} <= types


def test_motion_capture_loss_failsafe(make_stack):
    st = make_stack(speed=2.0, rover=False,
                    drone_extra=("--set", "failsafe.mocap_hold_s=1.0"))
    g = Gcs(st)
    _takeoff(g, 1.5, speed=2.0)             # MIS_TAKEOFF_ALT is the least (PX4)
    st.procs[-1].popen.terminate()         # the bridge goes: no more motion capture
    st.procs[-1].popen.wait(timeout=10)
    assert g.wait(lambda m: "motion capture lost" in m.text, 5, types=("STATUSTEXT",))
    land = g.wait(lambda m: m.custom_mode == (4 << 16 | 6 << 24), 10, types=("HEARTBEAT",))
    assert land is not None, g.texts
    sys_status = g.recv(["SYS_STATUS"], 3)
    assert not sys_status.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    rows = list(csv.DictReader(open(st.tmp / "run" / "drone1_truth.csv")))
    # the hold on the observer's prediction keeps the drone near its point
    lost = [r for r in rows if float(r["t_s"]) > 0]
    assert max(abs(float(r["x"])) for r in lost) < 0.3


@pytest.mark.realtime         # vehicle time over wall time: the machine must keep up
def test_speed_factor_runs_vehicle_time_faster(make_stack):
    st = make_stack(speed=4.0, rover=False)
    g = Gcs(st)
    g.recv(["HEARTBEAT"], 10)
    seen = []
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        m = g.recv(["ATTITUDE"], 1)
        if m is not None:
            seen.append((time.monotonic(), m.time_boot_ms))
    seen = seen[len(seen) // 3:]             # past any backlog of the first reads
    wall = seen[-1][0] - seen[0][0]
    vehicle = (seen[-1][1] - seen[0][1]) / 1000.0
    assert 3.0 < vehicle / wall < 4.6
    t0 = time.monotonic()
    _takeoff(g, 1.5, speed=4.0)
    # the same climb as at real time (about 3 s of vehicle time) takes under 1.5 s of wall
    assert time.monotonic() - t0 < 2.5


def _timesync(g: Gcs, ts1: int):
    """A TIMESYNC request (tc1 = 0) sent as a client sends it (MAVSDK, PX4's own
    timesync): again every 0.5 s until answered, for up to 10 s; the answer, or None."""
    t_end = time.monotonic() + 10.0
    while time.monotonic() < t_end:
        g.m.mav.timesync_send(0, ts1)
        r = g.recv(["TIMESYNC"], 0.5, cond=lambda m: m.ts1 == ts1)
        if r is not None:
            return r
    return None


def test_timesync_answers_on_the_vehicle_clock(make_stack):
    """TIMESYNC (tc1 = 0) is answered with the vehicle's own time in ns, as PX4 answers
    with its boot time: a motion-capture source synced by it stamps its poses on the
    vehicle's clock, and the vehicle then measures their latency (EHGO_EV_SYNC). Never
    with tc1 = 0, which is a request (CI: one asked at vehicle time 0 had that answer,
    and read as a request it was no answer): asked while vehicle time is held at 0
    (--lockstep-wait for a bridge that never comes), then while it runs."""
    st = make_stack(rover=False, bridge=False, drone_extra=("--lockstep-wait", "4"))
    g = Gcs(st)
    assert g.recv(["HEARTBEAT"], 10) is not None
    r0 = _timesync(g, 111111)
    assert r0 is not None and r0.tc1 > 0, r0
    sys_t = g.recv(["SYSTEM_TIME"], 15, cond=lambda m: m.time_boot_ms >= 1000)
    assert sys_t is not None
    r = _timesync(g, 123456789)
    assert r is not None and r.tc1 > 0, r
    # the vehicle's boot time, not the wall clock (1.8e18 ns): within 2 s of its time_boot_ms
    assert abs(r.tc1 / 1e9 - sys_t.time_boot_ms / 1e3) < 2.0, (r.tc1, sys_t.time_boot_ms)
