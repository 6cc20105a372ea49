"""Memory flat on a long flight (issue 25 item 8): the vehicle's statistics are
fixed-size (sitl_vehicle/histogram.py) with the stop report's figures, the tlogs rotate
at a size (log.tlog_max_mb), and a vehicle following the rover at --speed max keeps its
memory: it grew 13 kB per second of vehicle time while it kept every motion-capture
latency pair (200,000 of them)."""
import json
import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

from harness import free_offset, run_gcs as gcs, wait_for
from sitl_vehicle.histogram import LogHistogram
from sitl_vehicle.mavlink.links import Tlog


def test_histogram_quantiles_are_numpy_s_within_a_bin():
    rng = np.random.default_rng(3)
    for data in (rng.lognormal(-5.0, 0.7, 20000), rng.uniform(0.001, 0.05, 5000),
                 np.concatenate([np.zeros(300), rng.exponential(0.004, 3000)]),
                 np.full(100, 0.0123)):
        h = LogHistogram(1e-6, 100.0, 1e-3)
        for v in data:
            h.add(float(v))
        assert len(h) == len(data)
        for q in (0.0, 0.01, 0.5, 0.9, 0.99, 1.0):
            want = float(np.percentile(data, q * 100))
            got = h.quantile(q)
            assert abs(got - want) <= 1e-3 * abs(want) + 1e-6, (q, got, want)
    # the report's figures, printed as before (ms, 2 decimals) from a 2-column histogram
    lat = rng.normal(0.006, 0.001, (5000, 2)).clip(1e-4)
    h2 = LogHistogram(1e-6, 100.0, 1e-3, columns=2)
    for a, b in lat:
        h2.add(float(a), float(b))
    for c in (0, 1):
        for q in (0.5, 0.99):
            assert abs(h2.quantile(q, c) - np.percentile(lat[:, c], q * 100)) * 1e3 < 0.01


def test_histogram_stays_the_same_size_however_many_samples():
    h = LogHistogram(0.1, 1e9, 1e-3)
    size0 = h.counts.nbytes
    rng = np.random.default_rng(1)
    for v in rng.exponential(200.0, 200_000):          # 33 min of 100 Hz jitter figures
        h.add(float(v))
    assert h.counts.nbytes == size0 and h.counts.shape == (1, h.nbins + 2)
    assert len(h) == 200_000 and size0 < 200_000        # bytes: the whole statistics
    assert h.quantile(0.5) == pytest.approx(200.0 * math.log(2), rel=0.02)


def test_tlog_rotates_at_its_size_and_keeps_the_newest(tmp_path):
    t = Tlog(tmp_path / "drone1.tlog", max_mb=0.01, keep=2)     # 10 kB a file
    frame = bytes(92)
    for _ in range(1000):                                       # 100 kB written
        t.write(frame)
    t.close()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["drone1.tlog", "drone1.tlog.1", "drone1.tlog.2"], names
    for p in tmp_path.iterdir():
        assert 0 < p.stat().st_size <= 10_000 and p.stat().st_size % 100 == 0
    assert t.rotations == 9
    unlimited = Tlog(tmp_path / "x.tlog")
    for _ in range(1000):
        unlimited.write(frame)
    unlimited.close()
    assert (tmp_path / "x.tlog").stat().st_size == 100_000


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def _vehicle_s(run: Path) -> float:
    """The vehicle's time from its truth log's last whole line."""
    with open(run / "drone1_truth.csv", "rb") as f:
        f.seek(max(0, f.seek(0, os.SEEK_END) - 4096))
        lines = f.read().splitlines()
    for ln in reversed(lines[:-1] or lines):
        try:
            return float(ln.split(b",")[0])
        except ValueError:
            continue
    return math.nan


@pytest.mark.processes
def test_following_at_max_speed_keeps_memory_and_tlog_size(tmp_path):
    session, run = tmp_path / "s.json", tmp_path / "run"
    r = gcs(session, "up", "--speed", "max", "--port-offset", str(free_offset()),
            "--run-dir", str(run), "--tlog-max-mb", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    try:
        pid = next(p["pid"] for p in json.loads(session.read_text())["procs"]
                   if p["name"] == "vehicle")
        assert gcs(session, "takeoff", "--alt", "1.5").returncode == 0
        assert gcs(session, "track", "--offset", "1.0").returncode == 0
        t0 = wait_for(lambda: (_vehicle_s(run) > 30.0) and _vehicle_s(run), 120,
                      "30 s of vehicle time")
        rss0 = _rss_kb(pid)
        t_wall = time.monotonic()
        while time.monotonic() - t_wall < 75.0 and _vehicle_s(run) < t0 + 120.0:
            time.sleep(1.0)
        t1, rss1 = _vehicle_s(run), _rss_kb(pid)
        per_s = (rss1 - rss0) / max(t1 - t0, 1e-9)
        print(f"vehicle RSS {rss0} -> {rss1} kB over {t1 - t0:.0f} s of vehicle time: "
              f"{per_s:.2f} kB/s")
        assert t1 - t0 > 50.0, (t0, t1)                     # enough flight to see it
        # it was 13 kB/s (the latency pairs); measured 2.6 kB/s over 110 s since, the
        # allocator's pages settling
        assert per_s < 6.0, (rss0, rss1, t0, t1)
        assert (run / "drone1.tlog.1").exists(), sorted(run.iterdir())   # rotated
        for tl in run.glob("*.tlog*"):
            assert tl.stat().st_size <= 2_000_000, tl
    finally:
        r = gcs(session, "down")
    vehicle_log = (run / "vehicle.log").read_text()
    assert "motion capture:" in vehicle_log and "p99" in vehicle_log, vehicle_log[-2000:]
