"""More of the real-time vehicles: the rover's modes, other motion-capture messages,
rejected measurements, the geofence."""
import math
import time

import pytest

from harness import Gcs, Stack
from pymavlink.dialects.v20 import common as MAV
from harness import takeoff as _takeoff

pytestmark = pytest.mark.processes

NAN = math.nan


@pytest.mark.realtime         # the rover's distance in a wall-clock window
def test_rover_modes_manual_auto_hold(make_stack):
    st = make_stack(speed=2.0, bridge=False)
    g = Gcs(st)
    hb = g.wait(lambda m: m.type == MAV.MAV_TYPE_GROUND_ROVER, 10, types=("HEARTBEAT",), sysid=2)
    assert hb.custom_mode == (4 << 16 | 3 << 24)             # HOLD
    p0 = g.local_position(sysid=2)
    assert (round(p0.x, 2), round(p0.y, 2), round(p0.z, 2)) == (3.0, 0.0, -0.3)
    # MANUAL: full stick north for 2 s of wall (4 s of vehicle time at speed 2)
    assert g.set_mode(1, 0, sysid=2) == MAV.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    while time.monotonic() - t0 < 2.0:
        g.m.mav.manual_control_send(2, 1000, 0, 500, 0, 0)
        time.sleep(0.05)
    p1 = g.local_position(sysid=2)
    assert p1.x - p0.x > 3.0 and abs(p1.y - p0.y) < 0.05 and p1.vx > 1.0
    # the stick released: it stops within a second
    p2 = g.wait(lambda m: abs(m.vx) < 0.05, 1.0, sysid=2)
    assert p2 is not None, "the rover did not stop within 1 s of the stick's release"
    # AUTO: the scripted figure eight, from where it is
    assert g.set_mode(4, 4, sysid=2) == MAV.MAV_RESULT_ACCEPTED
    p3 = g.wait(lambda m: math.hypot(m.vx, m.vy) > 0.2, 2.0, sysid=2)
    assert p3 is not None, "the rover did not move within 2 s of AUTO"
    assert g.set_mode(4, 3, sysid=2) == MAV.MAV_RESULT_ACCEPTED
    p4 = g.wait(lambda m: math.hypot(m.vx, m.vy) < 0.05, 1.0, sysid=2)
    assert p4 is not None, "the rover did not stop within 1 s of HOLD"
    assert g.set_mode(9, 9, sysid=2) == MAV.MAV_RESULT_DENIED
    assert g.recv(["GLOBAL_POSITION_INT"], 3, sysid=2) is not None


def test_other_mocap_messages_and_rejected_samples(make_stack):
    st = make_stack(rover=False, bridge=False)
    g = Gcs(st)
    g.recv(["HEARTBEAT"], 10)
    bridge = Gcs.__new__(Gcs)
    from pymavlink import mavutil
    bridge.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{st.ports['bridge']}",
                                          source_system=1, source_component=191)
    # ATT_POS_MOCAP at 100 Hz: the vehicle becomes armable
    t0 = time.monotonic()
    armable = None
    while time.monotonic() - t0 < 8 and armable is None:
        bridge.m.mav.att_pos_mocap_send(int(time.monotonic() * 1e6), [1, 0, 0, 0], 0.0, 0.0, 0.0)
        m = g.recv(["SYS_STATUS"], 0.01)
        if m is not None and m.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_PREARM_CHECK:
            armable = m
    assert armable is not None
    # NaN and absurd samples are rejected and counted (SYS_STATUS errors_count1)
    for _ in range(5):
        bridge.m.mav.vision_position_estimate_send(int(time.monotonic() * 1e6), NAN, 0, 0, 0, 0, 0)
        bridge.m.mav.odometry_send(int(time.monotonic() * 1e6), MAV.MAV_FRAME_LOCAL_NED,
                                   MAV.MAV_FRAME_BODY_FRD, 1e9, 0, 0, [1, 0, 0, 0], NAN, NAN,
                                   NAN, NAN, NAN, NAN, [NAN] * 21, [NAN] * 21, 0,
                                   MAV.MAV_ESTIMATOR_TYPE_MOCAP, 100)
    m = g.wait(lambda m: m.errors_count1 >= 10, 5, types=("SYS_STATUS",))
    assert m is not None
    assert st.procs[0].popen.poll() is None


def test_geofence_breach_lands(make_stack):
    st = make_stack(speed=2.0, rover=False,
                    drone_extra=("--set", "failsafe.fence_max_ned_m=[1.0, 50.0, 1.0]"))
    g = Gcs(st)
    _takeoff(g, 1.5, speed=2.0)             # MIS_TAKEOFF_ALT is the least (PX4)
    # a reposition outside the box is refused; one inside but past it by drift is not
    assert g.m.mav.command_int_send(1, 1, MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_CMD_DO_REPOSITION,
                                    0, 0, -1, 0, 0, NAN, 30000, 0, -1.0) is None
    ack = g.recv(["COMMAND_ACK"], 3, cond=lambda a: a.command == MAV.MAV_CMD_DO_REPOSITION)
    assert ack.result == MAV.MAV_RESULT_DENIED
    g.m.mav.command_int_send(1, 1, MAV.MAV_FRAME_LOCAL_NED, MAV.MAV_CMD_DO_REPOSITION,
                             0, 0, -1, 0, 0, NAN, 9000, 0, -1.0)
    ack = g.recv(["COMMAND_ACK"], 3, cond=lambda a: a.command == MAV.MAV_CMD_DO_REPOSITION)
    assert ack.result == MAV.MAV_RESULT_ACCEPTED
    lp = g.wait(lambda m: abs(m.x - 0.9) < 0.05, 10)
    assert lp is not None
    # move the fence under the drone: breach, then the configured action (land)
    g.m.mav.param_set_send(1, 1, b"GF_X_MAX", 0.5, MAV.MAV_PARAM_TYPE_REAL32)
    txt = g.wait(lambda m: "geofence breach" in m.text, 5, types=("STATUSTEXT",))
    assert txt is not None
    assert g.wait(lambda m: m.custom_mode == (4 << 16 | 6 << 24), 5, types=("HEARTBEAT",))
    st_msg = g.recv(["SYS_STATUS"], 3)
    assert not st_msg.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_GEOFENCE


def test_ground_station_loss_runs_the_configured_action(make_stack):
    st = make_stack(speed=2.0, rover=False,
                    drone_extra=("--set", "failsafe.gcs_action=land",
                                 "--set", "failsafe.gcs_timeout_s=2.0"))
    g = Gcs(st)
    _takeoff(g, 1.5, speed=2.0)
    # stop sending heartbeats: read without answering
    t0 = time.monotonic()
    mode = None
    while time.monotonic() - t0 < 5.0:
        m = g.m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == 1 and m.custom_mode == (4 << 16 | 6 << 24):
            mode = m
            break
    assert mode is not None
    assert mode.system_status == MAV.MAV_STATE_CRITICAL


def test_mavlink_ftp_is_answered_at_once_so_clients_fall_back(make_stack):
    """MAVProxy and QGroundControl first ask for @PARAM/param.pck over MAVLink FTP;
    without a file system the vehicle NAKs it at once (FileNotFound), so they fall
    back to PARAM_REQUEST_LIST instead of timing out; session resets are ACKed."""
    from sitl_vehicle.mavlink.px4 import FTP_ACK, FTP_ERR_FILE_NOT_FOUND, FTP_NAK
    st = make_stack(rover=False, bridge=False)
    g = Gcs(st)
    assert g.recv(["HEARTBEAT"], 10) is not None

    def ask(seq, opcode, data=b""):
        p = bytearray(251)
        p[0:2] = seq.to_bytes(2, "little")
        p[3], p[4] = opcode, len(data)
        p[12:12 + len(data)] = data
        g.m.mav.file_transfer_protocol_send(0, 1, 1, list(p))
        return g.recv(["FILE_TRANSFER_PROTOCOL"], 3.0)

    r = ask(7, 4, b"@PARAM/param.pck?withdefaults=1")          # OpenFileRO
    assert r is not None, "no FTP answer"
    b = bytes(r.payload)
    assert int.from_bytes(b[0:2], "little") == 8 and b[3] == FTP_NAK and b[5] == 4
    assert b[4] == 1 and b[12] == FTP_ERR_FILE_NOT_FOUND
    r = ask(9, 2)                                                  # ResetSessions
    assert r is not None and bytes(r.payload)[3] == FTP_ACK
    # and the fallback works
    g.m.mav.param_request_list_send(1, 1)
    assert g.recv(["PARAM_VALUE"], 3.0) is not None


@pytest.mark.realtime         # frames counted in a wall-clock window
def test_frames_carry_advancing_sequence_numbers(make_stack):
    """Each link's frames count up (mod 256), so pymavlink, MAVProxy and QGroundControl
    see no loss on a perfect loopback link (they all carried seq 0 once: '99 % lost')."""
    st = make_stack(rover=True, bridge=True)
    g = Gcs(st)
    seqs = {1: [], 2: []}
    t_end = time.monotonic() + 10.0
    while time.monotonic() < t_end and min(len(v) for v in seqs.values()) < 200:
        m = g.pump(0.1)
        if m is not None and m.get_srcSystem() in seqs and m.get_srcComponent() == 1:
            seqs[m.get_srcSystem()].append(m.get_seq())
    for sysid, s in seqs.items():
        assert len(s) >= 200, (sysid, len(s))
        steps = [(b - a) % 256 for a, b in zip(s, s[1:])]
        # consecutive, but for frames sent to another client of the same link
        assert sum(1 for d in steps if d == 1) > 0.9 * len(steps), (sysid, steps[:40])
        assert len(set(s)) > 100, sysid
