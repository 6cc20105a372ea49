"""The wall-clock processes ask for a higher priority (sitl_vehicle/priority.py)."""
import os
import subprocess
import sys

import pytest

from sitl_vehicle import priority

from conftest import ROOT

pytestmark = pytest.mark.processes

CHILD = ("import os; from sitl_vehicle.priority import raise_for_wall_clock as r; "
         "print(r()); print(os.getpriority(os.PRIO_PROCESS, 0))")


def test_a_process_raises_its_priority_or_says_why_not():
    r = subprocess.run([sys.executable, "-c", CHILD], cwd=ROOT, capture_output=True,
                       text=True, timeout=60, preexec_fn=lambda: os.nice(2))
    assert r.returncode == 0, r.stderr
    line, nice = r.stdout.split("\n")[:2]
    if "needs CAP_SYS_NICE" in line:           # no right to: unchanged, and said
        assert int(nice) >= 2 and line.startswith("priority: nice ")
    else:
        assert line == f"priority: nice {priority.REALTIME_NICE} (wall clock)"
        assert int(nice) == priority.REALTIME_NICE


def test_without_the_right_it_runs_on_and_says_so(monkeypatch):
    def refuse(*_):
        raise PermissionError("not permitted")
    monkeypatch.setattr(os, "getpriority", lambda *_: 0)
    monkeypatch.setattr(os, "setpriority", refuse)
    text = priority.raise_for_wall_clock()
    assert text.startswith("priority: nice 0;") and "CAP_SYS_NICE" in text
    monkeypatch.setattr(os, "getpriority", lambda *_: -12)     # already higher: kept
    assert priority.raise_for_wall_clock() == "priority: nice -12 (wall clock)"
