"""Third-party clients against the default stack (vehicle, rover, bridge; one stack for
the module), unchanged, as their users run them: a plain pymavlink ground station that
counts lost frames by sequence number, MAVSDK's mission_raw (upload, download,
compare), and MAVProxy as a process (arm throttle, takeoff 1.5, land), checked from
the telemetry it forwards with --out."""
import os
import shutil
import subprocess
import time

import pytest

from harness import free_port, mavsdk_autopilot, running_stack, wait_for

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

pytestmark = pytest.mark.processes

LISTEN_S = 10.0                # the pymavlink ground station listens this long


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    with running_stack(tmp_path_factory.mktemp("clients")) as st:
        yield st


def lost_by_sequence(conn, seconds: float) -> tuple[int, int, dict]:
    """(frames received, frames lost, per (sysid, compid) counts): a gap in a sender's
    sequence number (mod 256) is that many lost frames, as MAVProxy and QGC count."""
    last: dict = {}
    got = lost = 0
    per: dict = {}
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_type() == "BAD_DATA":
            continue
        key = (m.get_srcSystem(), m.get_srcComponent())
        seq = m.get_seq()
        if key in last:
            lost += (seq - last[key] - 1) % 256
        last[key] = seq
        got += 1
        per[key] = per.get(key, 0) + 1
    return got, lost, per


def test_a_pymavlink_ground_station_counts_under_1_percent_lost(stack):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{stack.ports['gcs']}",
                                      source_system=254, dialect="common")
    try:
        got, lost, per = lost_by_sequence(conn, LISTEN_S)
    finally:
        conn.close()
    assert (1, 1) in per and (2, 1) in per, per          # the drone and the rover
    assert got > 500, (got, per)
    assert lost / (got + lost) < 0.01, (got, lost, per)


def test_mavsdk_mission_raw_uploads_and_downloads_the_same_mission(stack):
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
    with mavsdk_autopilot(stack.ports["api"]) as (_m, system):
        mission = MissionRaw(system)
        lat, lon = 473977420, 85455940          # the origin in 1e-7 degrees
        frame = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        items = [MissionItem(0, frame, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 1, 1, 0, 0, 0,
                             float("nan"), lat, lon, 1.5, 0),
                 MissionItem(1, frame, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 2.0, 0, 0,
                             float("nan"), lat + 50, lon + 50, 2.0, 0)]
        mission.upload_mission(items)
        back = mission.download_mission()
        assert len(back) == 2
        for a, b in zip(items, back):
            assert (b.seq, b.command, b.frame, b.mission_type) == (a.seq, a.command, a.frame, 0)
            assert abs(b.x - a.x) <= 1 and abs(b.y - a.y) <= 1      # 1e-7 deg of rounding
            assert abs(b.z - a.z) < 1e-3 and abs(b.param1 - a.param1) < 1e-6
        mission.clear_mission()


class MavProxy:
    """MAVProxy as its users run it, commands typed on its stdin, the telemetry it
    forwards (--out) read here."""

    def __init__(self, stack, tmp):
        exe = shutil.which("mavproxy.py") or os.path.join(os.path.dirname(
            os.sys.executable), "mavproxy.py")
        out_port = free_port()
        self.tel = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out_port}", dialect="common")
        self.log = tmp / "mavproxy.log"
        self.p = subprocess.Popen(
            [os.sys.executable, exe, "--master", f"udpin:127.0.0.1:{stack.ports['gcs']}",
             "--out", f"udpout:127.0.0.1:{out_port}", "--target-system", "1",
             "--state-basedir", str(tmp)],
            stdin=subprocess.PIPE, stdout=open(self.log, "w"), stderr=subprocess.STDOUT,
            text=True, cwd=tmp)

    def type(self, line: str) -> None:
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def until(self, pred, typ: str, timeout: float, what: str):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            m = self.tel.recv_match(type=typ, blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == 1 and pred(m):
                return m
        raise AssertionError(f"MAVProxy: no {what} within {timeout} s\n{self.text()[-3000:]}")

    def close(self) -> None:
        if self.p.poll() is None:
            try:
                self.p.stdin.close()          # end of input: MAVProxy quits
                self.p.wait(timeout=3)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.p.kill()
                self.p.wait(timeout=5)
        self.tel.close()


def test_mavproxy_arms_takes_off_and_lands(stack, tmp_path):
    """MAVProxy's own commands: `arm throttle`, `takeoff 1.5` (NAV_TAKEOFF with param7 =
    1.5, which PX4 takes as below the minimum, i.e. MIS_TAKEOFF_ALT), and `land`
    (DO_LAND_START: without a mission landing sequence the vehicle lands where it is;
    MAVProxy's `mode LAND` fails on PX4 in MAVProxy 1.8 with pymavlink 2.4.50 before
    anything is sent)."""
    mp = MavProxy(stack, tmp_path)
    try:
        wait_for(lambda: "Detected vehicle 1:1" in mp.text(), 30, "MAVProxy to see the drone")
        mp.until(lambda m: m.onboard_control_sensors_health &
                 mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK, "SYS_STATUS", 20, "pre-arm ok")
        mp.type("arm throttle")
        mp.until(lambda m: m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                 "HEARTBEAT", 10, "armed heartbeat")
        mp.type("takeoff 1.5")
        mp.until(lambda m: m.z < -1.3, "LOCAL_POSITION_NED", 30, "the climb above 1.3 m")
        mp.until(lambda m: abs(m.z + 1.5) < 0.1 and abs(m.vz) < 0.1, "LOCAL_POSITION_NED",
                 20, "the hover at 1.5 m")
        mp.type("land")
        mp.until(lambda m: m.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND,
                 "EXTENDED_SYS_STATE", 40, "the landing")
        mp.until(lambda m: not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                 "HEARTBEAT", 20, "the disarm after the landing")
        lp = mp.until(lambda m: True, "LOCAL_POSITION_NED", 5, "a position")
        assert abs(lp.z) < 0.1
    finally:
        mp.close()


def test_the_rover_refuses_a_mission_at_once_instead_of_a_timeout(stack):
    """MAVSDK pointed at the rover (it has an autopilot component too): its mission
    upload gets MAV_MISSION_UNSUPPORTED back at once, and a download an empty plan."""
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError
    with mavsdk_autopilot(stack.ports["api"], sysid=2) as (_m, rover):
        mission = MissionRaw(rover)
        frame = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        item = MissionItem(0, frame, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, 1, 1, 0, 0, 0,
                           float("nan"), 473977420, 85455940, 0.0, 0)
        t0 = time.monotonic()
        with pytest.raises(MissionRawError) as e:
            mission.upload_mission([item])
        assert "TIMEOUT" not in str(e.value) and time.monotonic() - t0 < 2.0, str(e.value)
        assert mission.download_mission() == []
