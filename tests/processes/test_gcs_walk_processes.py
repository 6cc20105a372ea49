"""Issue 25's walk with processes (item 5): the rover's velocity from its own
telemetry, a takeoff that returns once the climb has settled, a watch that says when
the system is gone and never mixes the next session's values, and a seeded session's
held vehicle time explained."""
import json
import math
import re
import subprocess
import sys
import threading
import time

import pytest

from conftest import ROOT
from harness import free_offset, gcs_system, run_gcs as gcs, wait_for

pytestmark = pytest.mark.processes


def status(session) -> dict:
    r = gcs(session, "status", "--json", timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


class WatchReader:
    """`gcs watch --json` in the background, its lines collected."""

    def __init__(self, session):
        self.p = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--session", str(session),
                                   "watch", "--json", "--duration", "600"], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[dict] = []
        self.t = threading.Thread(target=self._read, daemon=True)
        self.t.start()

    def _read(self):
        for ln in self.p.stdout:
            try:
                self.lines.append(json.loads(ln))
            except ValueError:
                pass

    def close(self) -> str:
        self.p.terminate()
        try:
            _, err = self.p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.p.kill()
            _, err = self.p.communicate(timeout=10)
        return err


def test_rover_velocity_settled_takeoff_and_a_watch_across_down_and_up(tmp_path):
    session = tmp_path / "session.json"
    with gcs_system(tmp_path) as session:
        w = WatchReader(session)
        try:
            wait_for(lambda: any("position_ned_m" in ln for ln in w.lines), 90, "the watch")
            s = status(session)
            v = s["rover_velocity_ned_mps"]          # AUTO: the figure eight at 0.3 m/s
            assert 0.1 < math.hypot(v[0], v[1]) < 0.7, s   # the figure eight: 0.2-0.5 m/s; it read 0
            r = gcs(session, "takeoff", "--alt", "1.5")
            assert r.returncode == 0, r.stdout + r.stderr
            z, vz = map(float, re.search(r"\(z (\S+) m, vz (\S+) m/s\)", r.stdout).groups())
            assert abs(z + 1.5) < 0.03 and abs(vz) < 0.03, r.stdout
            s = status(session)                      # still there: it had settled
            assert abs(s["position_ned_m"][2] + 1.5) < 0.05, s
            assert abs(s["velocity_ned_mps"][2]) < 0.05, s
            old_run = s["run_dir"]
            assert gcs(session, "down").returncode == 0
            gone = wait_for(lambda: next((ln for ln in w.lines if ln["system"] == "gone"),
                                         None), 30, "the watch saying gone")
            assert "mocap" not in gone and "position_ned_m" not in gone, gone
            n_gone = len(w.lines)
            r = gcs(session, "up", "--speed", "2", "--port-offset", str(free_offset()),
                    "--run-dir", str(tmp_path / "run2"))
            assert r.returncode == 0, r.stdout + r.stderr
            new = wait_for(lambda: [ln for ln in w.lines[n_gone:] if ln["system"] == "running"
                                    and "position_ned_m" in ln], 120, "the new session")
            after = [ln for ln in w.lines[n_gone:] if ln["system"] == "running"]
            assert all(ln["run_dir"] != old_run for ln in after)
            # the new vehicle stands on the ground: no value of the old flight (1.5 m up)
            assert all(ln["position_ned_m"][2] > -0.3 for ln in new), new[:3]
            assert all(ln.get("armed") is not True for ln in after)
        finally:
            err = w.close()
        assert "Traceback" not in err, err


def test_a_seeded_session_says_its_vehicle_time_is_held_and_why(tmp_path):
    with gcs_system(tmp_path, "--seed", "1") as session:
        s = status(session)
        assert "gcs mission run" in s.get("vehicle_time_held", ""), s
        r = gcs(session, "status")
        assert "clock      vehicle time held at 0 s" in r.stdout, r.stdout
