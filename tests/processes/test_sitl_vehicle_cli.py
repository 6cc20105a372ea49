"""The sitl-vehicle command line in subprocesses, as a user runs it."""
import json
import subprocess
import sys

import pytest

from conftest import ROOT, SCENARIOS

pytestmark = pytest.mark.processes


def _cli(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "sitl_vehicle.cli", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_sim_writes_metrics_series_and_figures(tmp_path):
    out = tmp_path / "run"
    r = _cli("sim", str(SCENARIOS / "paper_sec5.toml"), "--seed", "2", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    m = json.loads((out / "metrics.json").read_text())
    for key in ("success", "exit_reason", "t_handoff_s", "t_touchdown_s", "touchdown_error_m",
                "touchdown_speed_mps", "tracking_rms_m", "tracking_window_s",
                "sigma_rho_err_rms", "varsigma_xi_err_rms", "max_tilt_deg",
                "motor_saturation_fraction", "sim_time_s", "wall_time_s"):
        assert key in m, key
    assert m["exit_reason"] == "landed_on_rover" and len(m["touchdown_error_m"]) == 3
    for f in ("series.npz", "fig2_trajectory_3d.png", "fig3_disturbance_errors.png",
              "fig6_tracking_error.png", "fig1_rotational.png", "events.txt"):
        assert (out / f).stat().st_size > 1000 or f == "events.txt", f
    assert "landed_on_rover" in r.stdout


def test_several_seeds_write_a_summary(tmp_path):
    r = _cli("sim", str(SCENARIOS / "hover.toml"), "--seeds", "1-2", "--out", str(tmp_path),
             "--no-plots")
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["success_count"] == 2 and s["seeds"] == [1, 2]
    assert (tmp_path / "seed001" / "metrics.json").exists()


def test_bad_config_is_a_clear_error_without_traceback(tmp_path):
    r = _cli("sim", str(SCENARIOS / "hover.toml"), "--set", "mocap.position_std_m=-3",
             "--out", str(tmp_path))
    assert r.returncode == 2
    assert "mocap.position_std_m" in r.stderr and "hover.toml" in r.stderr
    assert "Traceback" not in r.stderr
    r = _cli("sim", str(tmp_path / "missing.toml"), "--out", str(tmp_path))
    assert r.returncode == 2 and "file not found" in r.stderr and "Traceback" not in r.stderr


def test_failed_landing_exits_nonzero(tmp_path):
    r = _cli("sim", str(SCENARIOS / "paper_sec5.toml"), "--set", "sim.duration_s=4",
             "--out", str(tmp_path), "--no-plots")
    assert r.returncode == 1 and "timeout" in r.stdout


def test_warm_compiles_once_and_says_so():
    r = _cli("warm")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "compiled code ready in" in r.stdout and "landed_on_rover" in r.stdout
