"""`sitl-vehicle sweep` as a user runs it: four short runs on a local pool
of two worker processes, resumed after losing half of them, then the same sweep on a
Dask cluster of a scheduler and two workers started here as separate processes; the
cluster's numbers are the pool's, run id by run id, to the last digit."""
import csv
import json
import os
import socket
import subprocess
import sys
import time

import pytest

from conftest import ROOT, SCENARIOS
from harness import free_port

pytestmark = pytest.mark.processes

SWEEP = f"""
base = "{SCENARIOS / 'experiment_like.toml'}"
seeds = [1, 2]
set = ["mission.hover_s=0.5", "sim.duration_s=12.0"]

[[axis]]
key = "rover.figure8.period_s"
values = [20.0, 10.0]
"""


def _cli(*args, timeout=180):
    return subprocess.run([sys.executable, "-m", "sitl_vehicle.cli", "sweep", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def _rows(out):
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    f = d / "tiny.toml"
    f.write_text(SWEEP)
    out = d / "local"
    r = _cli(str(f), "--out", str(out), "--workers", "2")
    return f, out, r


def test_local_pool_writes_results_figures_and_summary(sweep):
    f, out, r = sweep
    assert r.returncode == 0, r.stdout + r.stderr
    rows = _rows(out)
    assert len(rows) == 4 and {x["seed"] for x in rows} == {"1", "2"}
    assert all(x["exit_reason"] == "landed_on_rover" for x in rows), rows
    assert "4/4 runs, 0 not landed, 0 errors" in r.stderr
    for name in ("heatmap.png", "cdf.png"):
        assert (out / name).stat().st_size > 5000, name
    md = (out / "summary.md").read_text()
    assert "| 20 | 2 | 2 |" in md and "sitl-vehicle sim " in md


def test_a_rerun_resumes_flying_only_the_missing_runs(sweep):
    f, out, _ = sweep
    path = out / "results.csv"
    before = path.read_text().splitlines(keepends=True)
    path.write_text("".join(before[:3]))                  # lost two of four runs
    r = _cli(str(f), "--out", str(out), "--workers", "2", "--no-plots")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 runs in" in r.stdout and "(2 already in" in r.stdout, r.stdout
    assert sorted(x["run_id"] for x in _rows(out)) == sorted(
        ln.split(",")[1] for ln in before[1:])
    r = _cli(str(f), "--out", str(out), "--no-plots")
    assert "0 runs in" in r.stdout and "(4 already in" in r.stdout, r.stdout
    # results of another base (here: its fingerprint changed) are not resumed
    plan = json.loads((out / "sweep.json").read_text())
    (out / "sweep.json").write_text(json.dumps({**plan, "base_fingerprint": "0" * 12}))
    r = _cli(str(f), "--out", str(out), "--no-plots")
    assert r.returncode == 2 and "another base scenario" in r.stderr, r.stderr
    (out / "sweep.json").write_text(json.dumps(plan))


class _KillsItsWorker:
    """Unpickled in a pool worker, ends that process: a worker lost mid-sweep."""

    def __reduce__(self):
        return (os._exit, (3,))


def test_a_lost_pool_worker_is_reported_not_recorded():
    from sitl_vehicle.config import load_scenario
    from sitl_vehicle.sweep.runner import local_results
    from sitl_vehicle.sweep.worker import Task
    sc = load_scenario(SCENARIOS / "hover.toml", ["sim.duration_s=0.5"])
    tasks = [Task("ok", sc, 1), Task("dies", _KillsItsWorker(), 2), Task("ok2", sc, 3)]
    got = {t.run_id: (m, err) for t, m, err in local_results(tasks, 1)}
    assert set(got) == {"ok", "dies", "ok2"}
    m, err = got["dies"]
    assert m is None and type(err).__name__ == "BrokenProcessPool", got


class Cluster:
    def __init__(self, tmp):
        self.port = free_port(kind=socket.SOCK_STREAM)
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.logs, self.procs = [], []
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self._start(tmp, "scheduler", ["scheduler", "--host", "127.0.0.1", "--port",
                                       str(self.port), "--no-dashboard"], env)
        for i in range(2):     # in another folder: the workers need no config file
            self._start(tmp, f"worker{i}", ["worker", self.address, "--host", "127.0.0.1",
                                            "--nthreads", "1", "--nworkers", "1",
                                            "--no-dashboard", "--local-directory",
                                            str(tmp / f"w{i}")], env)

    def _start(self, tmp, name, args, env):
        log = open(tmp / f"{name}.log", "w")
        self.logs.append(tmp / f"{name}.log")
        self.procs.append(subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=tmp,
                                           stdout=log, stderr=subprocess.STDOUT, env=env))

    def wait_for_workers(self, n, timeout_s=120.0):
        from distributed import Client
        with Client(self.address, timeout=timeout_s) as c:
            c.wait_for_workers(n, timeout=timeout_s)

    def text(self):
        return "\n".join(f"--- {p.name}\n{p.read_text()}" for p in self.logs)

    def stop(self):
        for p in reversed(self.procs):    # workers first, then the scheduler
            p.terminate()
        deadline = time.monotonic() + 15.0
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5.0)


def test_the_same_sweep_on_a_dask_cluster_gives_the_same_numbers(sweep, tmp_path):
    f, local, _ = sweep
    cluster = Cluster(tmp_path)
    try:
        cluster.wait_for_workers(2)
        out = tmp_path / "dask"
        r = _cli(str(f), "--out", str(out), "--scheduler", cluster.address, "--no-plots")
        assert r.returncode == 0, r.stdout + r.stderr + cluster.text()
    finally:
        cluster.stop()
    rows = {x["run_id"]: x for x in _rows(out)}
    assert len(rows) == 4
    assert len({x["worker"] for x in rows.values()}) == 2, rows   # both workers flew
    for x in _rows(local):
        for key in ("exit_reason", "touchdown_error_m", "t_touchdown_s", "tracking_rms_m"):
            assert rows[x["run_id"]][key] == x[key], (key, x["run_id"])
    assert all(p.returncode is not None for p in cluster.procs)
