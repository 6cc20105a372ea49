"""The gcs command line in subprocesses against real processes: up, status, takeoff,
landing on the moving rover, parameters, scripted missions, logs, down, demo."""
import json
import subprocess
import sys
import time

import pytest

from conftest import ROOT

from harness import free_offset, gcs_system, run_gcs as gcs

pytestmark = pytest.mark.processes

@pytest.fixture()
def system(tmp_path):
    with gcs_system(tmp_path) as session:
        yield session


def test_up_status_fly_land_params_down(tmp_path):
    with gcs_system(tmp_path, flight_log=True) as system:
        _up_status_fly_land_params_down(system, tmp_path)
    assert (tmp_path / "run" / "flight.mcap").stat().st_size > 10000   # gcs up's default


def _up_status_fly_land_params_down(system, tmp_path):
    r = gcs(system, "status", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["mode"] == "AUTO.LOITER" and s["armed"] is False
    assert s["landed_state"] == "on ground" and "rover_position_ned_m" in s
    assert s["supervisor"] == "idle" and s["mocap"]["drone"]["rate_hz"] > 50
    # parameters: get, set, a refused set exits non-zero with the reason
    r = gcs(system, "param", "get", "LND_RADIUS")
    assert r.returncode == 0 and "LND_RADIUS = 0.04" in r.stdout
    r = gcs(system, "param", "set", "LND_DWELL", "0.2")
    assert r.returncode == 0 and "LND_DWELL = 0.2" in r.stdout
    r = gcs(system, "param", "set", "EHGO_EPS_T", "7")
    assert r.returncode == 1 and "refused" in r.stderr and "out of range" in r.stderr
    r = gcs(system, "param", "get", "NOPE")
    assert r.returncode == 1 and "no parameter NOPE" in r.stderr
    assert gcs(system, "param", "save", str(tmp_path / "p.txt")).returncode == 0
    assert "\tLND_DWELL\t0.20000000298" in (tmp_path / "p.txt").read_text()      # QGC format
    # landing requested before flying: the supervisor's reason, exit 1
    r = gcs(system, "land", "--on-rover")
    assert r.returncode == 1 and "not flying" in r.stderr
    r = gcs(system, "takeoff", "--alt", "1.5")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "hovering at 1.50 m" in r.stdout
    r = gcs(system, "goto", "0.5", "0.0", "-1.5")
    assert r.returncode == 0 and "arrived" in r.stdout, r.stderr
    r = gcs(system, "land", "--on-rover")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "landed on the rover: touchdown error" in r.stdout
    r = gcs(system, "status", "--json")
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["supervisor"] == "landed"
    r = gcs(system, "down")
    assert r.returncode == 0 and "vehicle stopped" in r.stdout
    r = gcs(system, "status")
    assert r.returncode == 1 and "no running system" in r.stderr and "Traceback" not in r.stderr
    # logs of the run
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "log", "plot", str(tmp_path / "run")],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for f in ("fig6_tracking_error.png", "fig7_8_disturbance_estimates.png",
              "fig9_trajectories_3d.png"):
        assert (tmp_path / "run" / f).stat().st_size > 10000
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "log", "export", str(tmp_path / "run"),
                        "--csv"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "run" / "drone1_csv" / "LOCAL_POSITION_NED.csv").exists()


def test_mission_file_passes_and_failing_check_exits_nonzero(system):
    r = gcs(system, "mission", "run", str(ROOT / "configs" / "missions" / "land_on_rover.toml"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "all 2 checks hold" in r.stdout
    r = gcs(system, "mission", "run", str(ROOT / "configs" / "missions" / "failing_check.toml"))
    assert r.returncode == 1, r.stdout + r.stderr
    assert "check landed : FAILED" in r.stdout and "1 check(s) failed" in r.stderr


def test_bad_mission_file_and_commands_without_system(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[step]]\ndo = "fly_to_moon"\n')
    r = gcs(tmp_path / "none.json", "mission", "run", str(bad))
    assert r.returncode == 2 and "'do' must be one of" in r.stderr
    r = gcs(tmp_path / "none.json", "arm")
    assert r.returncode == 1 and "gcs up" in r.stderr and "Traceback" not in r.stderr


def test_demo_end_to_end(tmp_path):
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "--session", str(tmp_path / "s.json"),
                        "demo", "--speed", "2", "--port-offset", str(free_offset()),
                        "--run-dir", str(tmp_path / "demo")],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "landed on the rover: touchdown error" in r.stdout and "demo: done" in r.stdout
    assert (tmp_path / "demo" / "fig6_tracking_error.png").exists()
    assert not (tmp_path / "s.json").exists()          # everything stopped


def test_seeded_demo_flies_and_prints_the_truth_touchdown(tmp_path):
    """gcs demo --seed held vehicle time at 0 for ever (it waits for a lockstep ground
    station: the demo now is one); its touchdown line is the world's contact, z within a
    plant step of the platform top (the supervisor's motion capture read -2.3 cm)."""
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "--session", str(tmp_path / "s.json"),
                        "demo", "--speed", "max", "--seed", "4", "--port-offset",
                        str(free_offset()), "--run-dir", str(tmp_path / "demo")],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    line = next(ln for ln in r.stdout.splitlines() if "touchdown error [" in ln)
    z_cm = float(line.split("[", 1)[1].split("]", 1)[0].split(",")[2])
    assert abs(z_cm) < 0.05, line
    assert not (tmp_path / "s.json").exists()


def test_signed_session_signs_every_command_and_an_unsigned_one_is_dropped(tmp_path):
    """MAVLink signing, the ground station's side: `gcs up --signing-key` keeps the key
    in the session and every later `gcs` command signs with it (pymavlink): a
    parameter set, a takeoff and a landing are accepted. The same parameter set from a
    session without the key is dropped by the vehicle: exit 1 with a reason, no
    traceback, and the value stays."""
    key = "ab" * 32
    session = tmp_path / "s.json"
    r = gcs(session, "up", "--speed", "2", "--port-offset", str(free_offset()), "--run-dir",
            str(tmp_path / "run"), "--no-mcap", "--signing-key", key)
    assert r.returncode == 0, r.stdout + r.stderr
    try:
        r = gcs(session, "param", "set", "LND_DWELL", "0.3")
        assert r.returncode == 0 and "LND_DWELL = 0.3" in r.stdout, r.stdout + r.stderr
        plain = tmp_path / "plain.json"
        d = json.loads(session.read_text())
        d["signing_key"] = ""
        plain.write_text(json.dumps(d))
        r = gcs(plain, "param", "set", "LND_DWELL", "0.5", timeout=120)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stdout + r.stderr
        r = gcs(session, "param", "get", "LND_DWELL")
        assert r.returncode == 0 and "LND_DWELL = 0.3" in r.stdout, r.stdout + r.stderr
        r = gcs(session, "takeoff", "--alt", "1.5")     # MIS_TAKEOFF_ALT is the least (PX4)
        assert r.returncode == 0 and "hovering at 1.50 m" in r.stdout, r.stdout + r.stderr
        r = gcs(session, "land")
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        gcs(session, "down")
        for log in (tmp_path / "run").glob("*.log"):
            print(f"--- {log.name}\n{log.read_text()[-2000:]}")


def test_up_in_a_scenario_world_then_land_on_the_rover(tmp_path):
    """One world description for both runners: `gcs up --scenario` starts the processes
    in experiment_like's world (the drone hovering armed at its start, the rover on its
    figure eight), and `gcs land --on-rover` lands on the moving rover."""
    session = tmp_path / "session.json"
    r = gcs(session, "up", "--speed", "2", "--port-offset", str(free_offset()), "--run-dir",
            str(tmp_path / "run"), "--no-mcap", "--scenario",
            "configs/scenarios/experiment_like.toml")
    assert r.returncode == 0, r.stdout + r.stderr
    try:
        s = None
        for _ in range(40):                       # until the first status has the rover
            r = gcs(session, "status", "--json")
            if r.returncode == 0:
                s = json.loads(r.stdout.strip().splitlines()[-1])
                if s.get("rover_position_ned_m") and s.get("mode") == "AUTO.LOITER":
                    break
            time.sleep(0.25)
        assert s is not None and s["armed"] and s["mode"] == "AUTO.LOITER", s
        assert abs(s["position_ned_m"][0] + 1.5) < 0.1 and abs(s["position_ned_m"][2] + 1.5) < 0.1
        r = gcs(session, "land", "--on-rover")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "landed on the rover" in r.stdout, r.stdout
    finally:
        gcs(session, "down")
        for log in (tmp_path / "run").glob("*.log"):
            print(f"--- {log.name}\n{log.read_text()[-3000:]}")


def test_a_labs_motion_capture_over_the_processes_refused_outside_then_landed(tmp_path):
    """Robust by default, over real processes: `gcs up --scenario lab_mocap.toml` (1 mm,
    50 ms late, jitter, loss; nothing told to the vehicle). Outside the envelope (the
    tilt limit set to 5 deg: the rover's acceleration is past what it can follow) the
    landing is refused with the reason and the drone holds; inside, it lands within 5 cm."""
    session = tmp_path / "session.json"
    r = gcs(session, "up", "--speed", "2", "--port-offset", str(free_offset()), "--run-dir",
            str(tmp_path / "run"), "--no-mcap", "--scenario",
            "configs/scenarios/lab_mocap.toml")
    assert r.returncode == 0, r.stdout + r.stderr
    try:
        s = None
        for _ in range(80):                       # until the first status has the rover
            r = gcs(session, "status", "--json")
            if r.returncode == 0:
                s = json.loads(r.stdout.strip().splitlines()[-1])
                if s.get("rover_position_ned_m") and s.get("mode") == "AUTO.LOITER":
                    break
            time.sleep(0.25)
        assert s is not None and s["mode"] == "AUTO.LOITER", s
        assert gcs(session, "param", "set", "CTL_TILT_MAX", "5").returncode == 0
        time.sleep(2.0)                           # the rover's motion measured against it
        r = gcs(session, "land", "--on-rover")
        assert r.returncode == 1, r.stdout + r.stderr
        assert "accelerates at" in r.stdout + r.stderr and "5 deg tilt limit" in \
            r.stdout + r.stderr, r.stdout + r.stderr
        s = json.loads(gcs(session, "status", "--json").stdout.strip().splitlines()[-1])
        assert s["mode"] == "AUTO.LOITER" and s["armed"], s     # it holds
        assert gcs(session, "param", "set", "CTL_TILT_MAX", "45").returncode == 0
        r = None
        for _ in range(10):        # asked again until the rover's measured motion calms
            r = gcs(session, "land", "--on-rover")
            if r.returncode == 0 or "refused" not in r.stdout + r.stderr:
                break
            time.sleep(1.0)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "landed on the rover" in r.stdout, r.stdout
        horiz = float(r.stdout.split("cm horizontal")[0].rsplit("(", 1)[1])
        assert horiz < 5.0, r.stdout
        log = (tmp_path / "run" / "vehicle.log").read_text()
        assert "observer epsilon" in log or "motion capture late" in log
    finally:
        gcs(session, "down")
        for log in (tmp_path / "run").glob("*.log"):
            print(f"--- {log.name}\n{log.read_text()[-3000:]}")


def test_a_terminated_demo_stops_the_system_it_started(tmp_path):
    """SIGTERM (a CI job cancelled, a supervisor stopping it) is taken as Ctrl-C: gcs
    demo stops its vehicle, rover, bridge and link on the way out (it left them
    running before) and exits 143."""
    import os
    import signal
    from gcs.stack.session import proc_alive
    sess = tmp_path / "s.json"
    p = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--session", str(sess), "demo",
                          "--speed", "1", "--no-mcap", "--port-offset", str(free_offset()),
                          "--run-dir", str(tmp_path / "demo")], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        t_end = time.monotonic() + 120
        while not sess.exists() and time.monotonic() < t_end and p.poll() is None:
            time.sleep(0.2)
        assert sess.exists(), p.communicate(timeout=30)[0]
        procs = json.loads(sess.read_text())["procs"]
        assert len(procs) >= 4 and all(proc_alive(q) for q in procs)
        p.send_signal(signal.SIGTERM)
        out = p.communicate(timeout=60)[0]
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, out
    assert not any(proc_alive(q) for q in procs), out
    assert not sess.exists() and "Traceback" not in out, out
    assert os.path.exists(tmp_path / "demo" / "vehicle.log")
