"""gcs mode, gcs rate (counted by a listener of our own), the takeoff that is refused
before arming, global options after the subcommand, and `gcs watch | head` ending
without a traceback: one `gcs up` system for the module."""
import json
import subprocess
import sys
import time

import pytest

from conftest import ROOT
from harness import gcs_system, run_gcs as gcs

from gcs.stack.session import link_for

pytestmark = pytest.mark.processes


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    with gcs_system(tmp_path_factory.mktemp("gcs_commands")) as session:
        yield session


def status(session, *extra) -> dict:
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "status", "--json", "--session",
                        str(session), *extra], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_mode_by_px4_and_rover_names_options_after_the_subcommand(system):
    r = gcs(system, "mode", "posctl")
    assert r.returncode == 0 and "switch to POSCTL: accepted" in r.stdout, r.stdout + r.stderr
    r = subprocess.run([sys.executable, "-m", "gcs.cli", "mode", "HOLD", "--sysid", "2",
                        "--session", str(system)], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and "switch to HOLD: accepted" in r.stdout, r.stdout + r.stderr
    s = status(system)
    assert s["mode"] == "POSCTL" and s["rover_mode"] == "HOLD", s
    assert status(system, "--sysid", "2")["mode"] == "HOLD"      # the rover's own view
    assert gcs(system, "--sysid", "2", "mode", "auto").returncode == 0
    r = gcs(system, "mode", "hold")
    assert r.returncode == 0 and "AUTO.LOITER" in r.stdout, r.stdout + r.stderr
    r = gcs(system, "mode", "fly_to_the_moon")
    assert r.returncode == 2 and "AUTO.LOITER" in r.stderr and "Traceback" not in r.stderr


def attitude_rate(session: dict, vehicle_s: float = 2.0) -> float:
    """ATTITUDE messages per second of the vehicle's time, counted here (a client of
    the session's link process, as every ground station)."""
    g = link_for(session, quiet=True)
    try:
        # a message with the vehicle's time (a HEARTBEAT first in its datagram left
        # t0 None: 2 of 3 runs on a loaded machine)
        assert g.recv(["LOCAL_POSITION_NED"], 10, 1) is not None
        t0 = g.vehicle_s(1)
        n = 0
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and g.vehicle_s(1) - t0 < vehicle_s:
            m = g.pump(0.1)
            n += m is not None and m.get_srcSystem() == 1 and m.get_type() == "ATTITUDE"
        return n / (g.vehicle_s(1) - t0)
    finally:
        g.close()


def test_rate_changes_what_the_vehicle_sends(system):
    port = json.loads(system.read_text())          # the session: its link's clients
    r = gcs(system, "rate", "attitude", "5")
    assert r.returncode == 0 and "set ATTITUDE to 5 Hz: accepted" in r.stdout, r.stderr
    assert "Hz measured" in r.stdout
    assert 3.5 < attitude_rate(port) < 6.5
    assert gcs(system, "rate", "ATTITUDE", "0").returncode == 0
    assert attitude_rate(port, 1.0) == 0
    assert gcs(system, "rate", "30", "default").returncode == 0          # by id: ATTITUDE
    assert 40 < attitude_rate(port) < 60                                 # the config's 50
    r = gcs(system, "rate", "ATTITUDE", "fast")
    assert r.returncode == 2 and "not a number" in r.stderr


def test_takeoff_gcs_can_judge_is_refused_before_arming(system):
    r = gcs(system, "takeoff", "--alt", "200")       # a fixed bound: bad input, exit 2
    assert r.returncode == 2 and "before arming" in r.stderr, r.stdout + r.stderr
    r = gcs(system, "takeoff", "--alt", "45")        # the vehicle's fence: refused, 1
    assert r.returncode == 1 and "above the geofence" in r.stderr, r.stdout + r.stderr
    assert status(system)["armed"] is False


def test_watch_into_a_closed_pipe_ends_without_a_traceback(system, tmp_path):
    err = tmp_path / "err.txt"
    cmd = (f"{sys.executable} -m gcs.cli watch --duration 60 --session {system} 2>{err} "
           "| head -3; echo \"rc=${PIPESTATUS[0]}\"")
    t0 = time.monotonic()
    r = subprocess.run(["bash", "-c", cmd], cwd=ROOT, capture_output=True, text=True,
                       timeout=90)
    lines = r.stdout.splitlines()
    assert len(lines) == 4 and lines[-1] == "rc=141", r.stdout
    assert "\x1b" not in r.stdout and "AUTO" in lines[0]       # plain lines into a pipe
    assert "Traceback" not in err.read_text() and time.monotonic() - t0 < 50
