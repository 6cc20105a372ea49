"""Lockstep across the processes (sitl_vehicle/sync.py): a paused vehicle, rover or
bridge changes nothing, and a seeded mission gives the same touchdown idle or beside
CPU-bound work. Real processes; what happened is measured on the truth."""
import json
import math
import os
import subprocess
import sys
import threading
import time

import pytest

from conftest import ROOT
from faultlib import Flight, report
from harness import free_offset, run_gcs as gcs

pytestmark = pytest.mark.processes

PAUSES = [(name, s) for s in (0.6, 2.0, 10.0) for name in ("drone", "rover", "bridge")]


def _worst_xy(f: Flight, t0: float, t1: float) -> float:
    rel = f.truth.relative(t0, t1)
    return float(max(math.hypot(*r[0:2]) for r in rel)) if len(rel) else math.nan


def test_pausing_any_process_while_following_and_landing_changes_nothing(tmp_path):
    f = Flight.start(tmp_path, speed=4.0)
    try:
        f.takeoff(1.5)
        f.follow(1.0, settle_s=8.0)
        t_ref = time.monotonic()
        f.fly(2.0)
        base = _worst_xy(f, t_ref, time.monotonic())
        for name, s in PAUSES:
            t0 = time.monotonic()
            f.stall(name, s)
            f.fly(2.0)
            worst = _worst_xy(f, t0 - 0.5, time.monotonic())
            report("lockstep", f"{name} paused {s:g} s, following", f.mode(),
                   worst_xy=worst, unpaused_xy=base)
            assert f.mode() == "AUTO.FOLLOW_TARGET", f.logs()
            assert worst < 0.05, f.logs()
        # the final descent: the vehicle and then the bridge paused 2 s each
        assert f.request_landing(1.0)["accepted"], f.logs()
        assert f.until(lambda: f.mode() == "AUTO.PRECLAND", 30.0), f.logs()
        f.fly(1.0)
        f.stall("drone", 2.0)
        f.stall("bridge", 2.0)
        f.stall("rover", 2.0)
        phase, rest, err = f.landing_outcome("lockstep", "descent: each paused 2 s", 60.0)
        assert phase == "landed" and rest["where"].startswith("platform"), f.logs()
        assert err < 0.05 and rest["rover_dist_m"] < 0.05, f.logs()
        text = next(p for p in f.st.procs if p.name == "drone").text()
        assert "declared lost" not in text and "left the lockstep" not in text, text[-3000:]
    finally:
        f.close()


def _mission(tmp_path, name: str, load: int, seed: int = 7, speed: str = "max",
             others: bool = False) -> dict:
    """``gcs up --seed``, then the landing mission's JSON; ``others``: a ``gcs status``
    first, and from before the mission to its end a ``gcs watch``, MAVSDK and a
    pymavlink client sending its heartbeat, message requests and parameter reads."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    session = tmp_path / f"{name}.json"
    stop, extra = threading.Event(), []
    try:
        r = gcs(session, "up", "--speed", speed, "--seed", str(seed), "--port-offset",
                str(free_offset()), "--run-dir", str(tmp_path / name), "--no-mcap")
        assert r.returncode == 0, r.stdout + r.stderr
        if others:
            assert gcs(session, "status").returncode == 0
            extra.append(subprocess.Popen([sys.executable, "-m", "gcs.cli", "--session",
                                           str(session), "watch", "--duration", "60"],
                                          cwd=ROOT, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
            port = json.loads(session.read_text())["ports"]["gcs_clients"]
            extra.append(subprocess.Popen([sys.executable, "-c", MAVSDK_CLIENT, str(port)],
                                          cwd=ROOT, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
            time.sleep(2.0)                     # MAVSDK's requests while time is held
            t = threading.Thread(target=_chatter, args=(port, stop), daemon=True)
            t.start()
            extra.append(t)
        r = gcs(session, "mission", "run", str(ROOT / "configs/missions/land_on_rover.toml"),
                "--json")
        assert r.returncode == 0, r.stdout + r.stderr
        return dict(json.loads(r.stdout.strip().splitlines()[-1]), stdout=r.stdout)
    finally:
        stop.set()
        for e in extra:
            if isinstance(e, subprocess.Popen):
                e.terminate()
            e.join(5) if isinstance(e, threading.Thread) else e.wait(10)
        gcs(session, "down")
        for p in busy:
            p.kill()
            p.wait()


MAVSDK_CLIENT = """
import sys, time
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.telemetry import Telemetry
m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
m.add_any_connection(f"udpout://127.0.0.1:{sys.argv[1]}")
t_end, tel = time.monotonic() + 60.0, None
while time.monotonic() < t_end:
    s = next((s for s in m.get_systems() if s.has_autopilot() and s.get_system_id() == 1),
             None)
    if s is not None and tel is None:
        tel = Telemetry(s)
    if tel is not None:
        tel.flight_mode()
    time.sleep(0.2)
m.destroy()
"""


def _chatter(port: int, stop: threading.Event) -> None:
    """A third-party client on the link: heartbeat, REQUEST_MESSAGE (AUTOPILOT_VERSION,
    the rover's position) and PARAM_REQUEST_READ, every 0.2 s of wall time."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254,
                                   source_component=190, dialect="common")
    try:
        t_end = time.monotonic() + 120.0
        while not stop.is_set() and time.monotonic() < t_end:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            m.mav.command_long_send(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
            m.mav.command_long_send(2, 1, 512, 0, 32, 0, 0, 0, 0, 0, 0)
            m.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
            while m.recv_match(blocking=True, timeout=0.05) is not None and \
                    not stop.is_set():
                pass
            stop.wait(0.2)
    finally:
        m.close()


def test_seeded_mission_lands_the_same_beside_cpu_bound_work(tmp_path):
    idle = _mission(tmp_path, "idle", 0)
    loaded = _mission(tmp_path, "loaded", 4)
    for res in (idle, loaded):
        assert res["passed"] and res["touchdown_error_m"] is not None, res
        assert {c["name"] for c in res["checks"]} >= {"landed_on_rover_within_m", "disarmed"}
    d = [a - b for a, b in zip(idle["touchdown_error_m"], loaded["touchdown_error_m"])]
    report("lockstep", "seeded mission idle vs 4 busy processes",
           f"{idle['wall_time_s']:.1f} s vs {loaded['wall_time_s']:.1f} s wall",
           touchdown_idle=math.hypot(*idle["touchdown_error_m"][0:2]),
           touchdown_loaded=math.hypot(*loaded["touchdown_error_m"][0:2]),
           difference=math.hypot(*d[0:2]), idle_ned=idle["touchdown_error_m"],
           loaded_ned=loaded["touchdown_error_m"])
    # the same to the last digit, and the same truth tick by tick (the rover's truth
    # came after the bridge's marker at 1052 of the 10326 ticks of one loaded run at
    # --speed max: stepped on as it came, the platform was off by ~0.02 mm at each,
    # within the 1 mm this allowed before)
    assert idle["touchdown_error_m"] == loaded["touchdown_error_m"], (idle, loaded)
    _same_truth(tmp_path, "idle", "loaded")


def test_seeded_mission_is_the_same_whatever_else_is_on_the_link(tmp_path):
    """Issue 25 item 1: one 'gcs status' before the mission moved the arm from 0.51 s to
    0.01 s of vehicle time (the rover's answer to the path command raced the drone's
    first SYS_STATUS to the ground station). Alone, and with a status before, and a
    watch, MAVSDK (Telemetry) and a chattering pymavlink client on the link from before
    the mission to its end: the same touchdown and time."""
    alone = _mission(tmp_path, "alone", 0, seed=1, speed="2")
    crowd = _mission(tmp_path, "crowd", 0, seed=1, speed="2", others=True)
    report("lockstep", "seeded mission alone vs status, watch and a client",
           f"{alone['vehicle_time_s']} s vs {crowd['vehicle_time_s']} s vehicle time",
           alone_ned=alone["touchdown_error_m"], crowd_ned=crowd["touchdown_error_m"])
    assert alone["passed"] and crowd["passed"], (alone, crowd)
    # the same to the last digit (the hole this closes moved the arm by 0.5 s and the
    # touchdown by 0.3 mm; the rover's truth stepped on a tick late, 0.02 mm, CI)
    assert alone["touchdown_error_m"] == crowd["touchdown_error_m"], (alone, crowd)
    assert alone["vehicle_time_s"] == crowd["vehicle_time_s"], (alone, crowd)
    # and the world's truth tick by tick, from the start to the disarm on the rover:
    # a tick the rover's truth came late to showed there (0.02 mm, on the platform)
    # more often than at the contact itself
    _same_truth(tmp_path, "alone", "crowd")


def _same_truth(tmp_path, name_a: str, name_b: str) -> None:
    a, b = (_truth_to_disarm(tmp_path / name) for name in (name_a, name_b))
    first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert first is None and len(a) == len(b), \
        (first, len(a), len(b), a[first:first + 2] if first is not None else None,
         b[first:first + 2] if first is not None else None)


def _truth_to_disarm(run_dir) -> list[str]:
    """The drone's truth log (one line a tick) from its start to the disarm after the
    landing (its last column: armed)."""
    lines = (run_dir / "drone1_truth.csv").read_text().splitlines()[1:]
    armed = [ln.rsplit(",", 1)[1] == "1" for ln in lines]
    first = armed.index(True)
    last = first + armed[first:].index(False)
    return lines[:last + 1]


def test_the_touchdown_error_printed_is_the_json_s(tmp_path):
    """Issue 25 item 2: one touchdown error (gcs.stack.supervisor.TOUCHDOWN_DEFINITION: the
    drone's position minus the platform top's centre at the first contact, from the
    world's truth). The mission's text said z -2.3 cm (the supervisor's motion capture
    at the vehicle's first ON_GROUND) where its JSON said 0.00027 m."""
    from gcs.stack.supervisor import touchdown_line
    res = _mission(tmp_path, "td", 0, seed=2)
    assert res["passed"] and res["touchdown_error_m"] is not None, res
    line = next(ln for ln in res["stdout"].splitlines() if "touchdown error" in ln)
    assert line.startswith(touchdown_line(res["touchdown_error_m"], "truth")), (line, res)
    assert abs(res["touchdown_error_m"][2]) < 0.005, res     # on the platform's top
    check = next(c for c in res["checks"] if c["name"] == "landed_on_rover_within_m")
    assert check["detail"] == (f"touchdown {math.hypot(*res['touchdown_error_m'][0:2]) * 100:.3f}"
                               " cm from the centre"), (check, res)


def test_what_comes_while_vehicle_time_is_held_loses_no_command(tmp_path):
    """While a seeded session holds vehicle time at 0, what the clients send the rover is
    read off its socket (and handled at its next tick). Left unread, a backlog filled the
    socket's buffer and the mission's first command after it was dropped: its retry 0.5 s
    later moved the arm from 0.02 s to 0.52 s (once in 8 crowd runs of the test above,
    on a loaded machine). Here 3000 heartbeats of another client reach the rover during
    the hold; the mission's rover path command must then be sent once and heard once."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    session, run = tmp_path / "s.json", tmp_path / "run"
    r = gcs(session, "up", "--speed", "2", "--seed", "1", "--port-offset",
            str(free_offset()), "--run-dir", str(run), "--no-mcap")
    assert r.returncode == 0, r.stdout + r.stderr
    try:
        port = json.loads(session.read_text())["ports"]["gcs_clients"]
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254,
                                       source_component=190, dialect="common")
        for i in range(3000):
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            if i % 100 == 99:
                time.sleep(0.02)
        m.close()
        time.sleep(1.0)
        mission = tmp_path / "path.toml"
        mission.write_text('name = "the rover path"\ntimeout_s = 10\n\n[[step]]\n'
                           'do = "rover_path"\nname = "figure8"\nspeed_mps = 0.3\n'
                           'size_m = 1.2\n')
        r = gcs(session, "mission", "run", str(mission), "--json")
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        gcs(session, "down")

    def count(tlog, src, pred) -> int:
        m = mavutil.mavlink_connection(str(tlog), dialect="common")
        n = 0
        while (msg := m.recv_match()) is not None:
            n += (msg.get_srcSystem(), msg.get_srcComponent()) == src and pred(msg)
        return n
    path_cmd = lambda msg: msg.get_type() == "COMMAND_LONG" and msg.command == 31010  # noqa: E731
    # sent once (answered at once: before, it was sent twice, the first one dropped)
    assert count(run / "gcs.tlog", (255, 190), path_cmd) == 1
    assert count(run / "rover2.tlog", (255, 190), path_cmd) == 1
    # and the backlog reached the rover (before, 254 of the 3000: its socket's buffer)
    heard_hb = count(run / "rover2.tlog", (254, 190), lambda msg: msg.get_type() == "HEARTBEAT")
    assert heard_hb > 1000, heard_hb
