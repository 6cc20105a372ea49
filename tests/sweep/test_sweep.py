"""Sweeps (sitl_vehicle/sweep/) without worker processes: the plan (axes, seeded samples, run
ids), the checks before anything flies, the resumable results file, the aggregation,
the figures and summary.md, and one run through the worker function in-process."""
import csv
import math

import pytest

from conftest import ROOT, SCENARIOS
from sitl_vehicle.config import ConfigError, load_scenario
from sitl_vehicle.sweep.aggregate import cdf, heat_grid
from sitl_vehicle.sweep.plan import expand, n_runs, parse_sweep
from sitl_vehicle.sweep.progress import bar_text
from sitl_vehicle.sweep.results import METRIC_KEYS, ResultsFile, read_results, write_plan
from sitl_vehicle.sweep.runner import check_axes, load_sweep, plan_json, scenarios
from sitl_vehicle.sweep.worker import Task, run_one

BASE = str(SCENARIOS / "experiment_like.toml")


def _raw(**over):
    raw = {"base": BASE, "seeds": [1, 2],
           "axis": [{"key": "rover.figure8.period_s", "values": [20.0, 10.0]},
                    {"keys": ["mocap.position_std_m", "rover.mocap.position_std_m"],
                     "name": "noise", "range": [1e-5, 1e-3], "samples": 3, "scale": "log"}]}
    raw.update(over)
    return raw


def test_plan_is_the_grid_times_the_seeds_with_stable_content_ids():
    spec = parse_sweep(_raw(), "s.toml")
    runs = expand(spec)
    assert n_runs(spec) == len(runs) == 2 * 3 * 2
    assert len({r.run_id for r in runs}) == len(runs)
    noise = spec.axes[1].values
    assert len(noise) == 3 and all(1e-5 <= v <= 1e-3 for v in noise)
    assert list(noise) == sorted(noise)
    # both keys of the second axis get the value; the fixed overrides come first
    r = expand(parse_sweep(_raw(set=["sim.duration_s=12.0"]), "s.toml"))[0]
    assert r.overrides == ("sim.duration_s=12.0", "rover.figure8.period_s=20.0",
                           f"mocap.position_std_m={noise[0]!r}",
                           f"rover.mocap.position_std_m={noise[0]!r}")
    # same file, same ids and samples; one more value keeps the ids of the others
    assert [x.run_id for x in expand(parse_sweep(_raw(), "s.toml"))] == [x.run_id for x in runs]
    more = _raw()
    more["axis"][0]["values"] = [20.0, 10.0, 5.0]
    assert {x.run_id for x in runs} < {x.run_id for x in expand(parse_sweep(more, "s.toml"))}
    # another sample_seed draws other samples
    assert parse_sweep(_raw(sample_seed=7), "s.toml").axes[1].values != noise


def test_seeds_as_text():
    assert parse_sweep(_raw(seeds="1-3,7"), "s.toml").seeds == (1, 2, 3, 7)


@pytest.mark.parametrize("axis, text", [
    ({"key": "a.b", "values": [1.0], "range": [0, 1], "samples": 2}, "exactly one of 'values'"),
    ({"key": "a.b", "value": [1.0]}, "unknown key 'value'"),
    ({"values": [1.0]}, "exactly one of 'key'"),
    ({"key": "a.b", "values": [1.0, "x"]}, "all numbers, all strings"),
    ({"key": "a.b", "values": []}, "non-empty list"),
    ({"key": "a.b", "range": [1.0, 0.5], "samples": 3}, "low < high"),
    ({"key": "a.b", "range": [0.0, 1.0]}, "'samples' must be an integer"),
    ({"key": "a.b", "range": [0.0, 1.0], "samples": 3, "scale": "log"}, "must be positive"),
])
def test_bad_axes_name_the_axis_and_the_key(axis, text):
    with pytest.raises(ConfigError) as e:
        parse_sweep(_raw(axis=[{"key": "mocap.latency_ms", "values": [0.0]}, axis]), "s.toml")
    msg = str(e.value)
    assert msg.startswith("s.toml: axis 2") and text in msg, msg
    if "key" in axis:
        assert "(key 'a.b')" in msg, msg


def test_bad_top_level_entries():
    for raw, text in [(_raw(seeds=[]), "key 'seeds'"), (_raw(seeds="1-x"), "key 'seeds'"),
                      (_raw(extra=1), "unknown key 'extra'"), (_raw(set="x"), "key 'set'"),
                      ({"seeds": [1], "axis": []}, "key 'base' is missing")]:
        with pytest.raises(ConfigError, match=text):
            parse_sweep(raw, "s.toml")
    twice = _raw(axis=[{"key": "mocap.latency_ms", "values": [0.0]},
                       {"keys": ["mocap.latency_ms"], "name": "b", "values": [1.0]}])
    with pytest.raises(ConfigError, match="already set by axis 1"):
        parse_sweep(twice, "s.toml")


@pytest.mark.parametrize("axis, text", [
    ({"key": "mocap.latncy_ms", "values": [0.0]}, "axis 1 (key 'mocap.latncy_ms') = 0.0: "),
    ({"key": "mocap.latency_ms", "values": [0.0, -5.0]},
     "axis 1 (key 'mocap.latency_ms') = -5.0: "),
    ({"key": "guidance.landing.rule", "values": ["shaped", "sideways"]}, "'sideways'"),
    ({"key": "params.EHGO_EV_DELAY", "values": [1e9]}, "axis 1 (key 'params.EHGO_EV_DELAY')"),
])
def test_values_are_checked_on_the_base_before_anything_flies(tmp_path, axis, text):
    f = tmp_path / "s.toml"
    f.write_text(f'base = "{SCENARIOS / "mocap_latency.toml"}"\nseeds = [1]\n')
    spec = parse_sweep({"base": str(SCENARIOS / "mocap_latency.toml"), "seeds": [1],
                        "axis": [axis]}, str(f))
    with pytest.raises(ConfigError) as e:
        check_axes(spec, SCENARIOS / "mocap_latency.toml")
    assert text in str(e.value), str(e.value)


def test_the_sweep_files_of_configs_load_and_check():
    files = sorted((ROOT / "configs" / "sweeps").glob("*.toml"))
    assert len(files) >= 4
    for f in files:
        spec, base = load_sweep(f)
        check_axes(spec, base)
        assert len(scenarios(spec, base)) == n_runs(spec) // len(spec.seeds)


def test_a_run_through_the_worker_has_every_metric_and_a_crash_is_a_result():
    sc = load_scenario(SCENARIOS / "hover.toml", ["sim.duration_s=2.0"])
    m = run_one(Task("abc", sc, 1))
    assert m["run_id"] == "abc" and m["error"] == "" and m["run_wall_s"] > 0
    assert set(m) - {"seed", "run_id", "worker", "error", "run_wall_s", "run_cpu_s"} <= \
        set(METRIC_KEYS)
    assert 0 < m["run_cpu_s"] <= m["run_wall_s"] * 1.05 + 0.01
    bad = run_one(Task("def", None, 1))
    assert bad["exit_reason"] == "error" and bad["success"] is False and bad["error"]


def _fake_metrics(success, err):
    return {"success": success, "exit_reason": "landed_on_rover" if success else "timeout",
            "touchdown_horizontal_error_m": err, "touchdown_error_m": [err, 0.0, 0.0],
            "tracking_rms_m": 0.01, "wall_time_s": 0.1}


def _results_dir(tmp_path):
    spec = parse_sweep(_raw(seeds=[1, 2]), str(tmp_path / "s.toml"))
    runs = expand(spec)
    write_plan(tmp_path, plan_json(spec, SCENARIOS / "experiment_like.toml", runs, ["sweep"]))
    rf = ResultsFile(tmp_path, spec.axes)
    for r in runs:   # lands only at the slow rover (period 20 s), 1 cm off
        ok = r.point[0] == 20.0
        rf.append(r, _fake_metrics(ok, 0.01 * r.seed if ok else None))
    rf.close()
    return spec, runs


def test_results_resume_and_a_torn_line_is_cut_off(tmp_path):
    spec, runs = _results_dir(tmp_path)
    path = tmp_path / "results.csv"
    assert ResultsFile(tmp_path, spec.axes).done == {r.run_id for r in runs}
    text = path.read_text()
    path.write_text(text + "99,deadbeef,1,20.0")           # killed mid-row
    rf = ResultsFile(tmp_path, spec.axes)
    assert "deadbeef" not in rf.done and len(rf.done) == len(runs)
    rf.close()
    assert path.read_text() == text
    other = parse_sweep(_raw(axis=[{"key": "mocap.latency_ms", "values": [0.0]}]), "o.toml")
    with pytest.raises(ConfigError, match="another sweep"):
        ResultsFile(tmp_path, other.axes)
    with open(path, newline="") as f:
        assert len(list(csv.reader(f))) == len(runs) + 1


def test_aggregation_heat_grid_and_cdf(tmp_path):
    _results_dir(tmp_path)
    plan, rows = read_results(tmp_path)
    assert len(rows) == 12 and rows[0]["rover.figure8.period_s"] in (20.0, 10.0)
    xs, ys, rate, med, n = heat_grid(rows, plan["axes"][0], plan["axes"][1])
    assert xs == [10.0, 20.0] and len(ys) == 3 and (n == 2).all()
    assert (rate[:, 0] == 0).all() and (rate[:, 1] == 1).all()
    assert math.isnan(med[0, 0]) and med[0, 1] == pytest.approx(0.015)
    errs, frac = cdf(rows)
    assert len(errs) == 6 and frac[-1] == pytest.approx(0.5)   # ends at the success rate


def test_figures_and_summary(tmp_path):
    from sitl_vehicle.sweep.plots import plot_sweep
    _results_dir(tmp_path)
    files = plot_sweep(tmp_path)
    assert all(f.stat().st_size > 1000 for f in files if f.suffix == ".png")
    md = (tmp_path / "summary.md").read_text()
    assert "| 20 | " in md and "## Runs that did not land (6)" in md
    assert "**timeout**" in md and "sitl-vehicle sim " in md and "--seed 2" in md


def test_progress_line():
    text = bar_text(10, 4, 1, 0, 2.0, width=10)
    assert text.startswith("[####......] 4/10 runs, 1 not landed, 0 errors")
    assert text.endswith("ETA 00:03")


def test_cli_bad_sweep_file_exits_2(tmp_path, capsys):
    from sitl_vehicle.cli import main
    f = tmp_path / "bad.toml"
    f.write_text(f'base = "{BASE}"\nseeds = [1]\n[[axis]]\nkey = "rover.figure8.speed"\n'
                 'values = [1.0]\n')
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "axis 1 (key 'rover.figure8.speed')" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()                   # nothing ran
    assert main(["sweep", "--plot", str(tmp_path)]) == 2
    assert "sweep.json: not found" in capsys.readouterr().err


def test_cdf_steps_rise_from_zero_and_draw_a_single_landing():
    """The 'all runs' curve started at its first fraction (flat at 0.25 for four runs)
    and a value with one landing was one point, which a step plot does not draw."""
    from sitl_vehicle.sweep.aggregate import cdf_steps
    one = [{"success": True, "touchdown_horizontal_error_m": 0.02},
           {"success": False, "touchdown_horizontal_error_m": float("nan")}]
    e, f = cdf_steps(one, 0.001, 0.1)
    assert list(e) == [0.001, 0.02, 0.1] and list(f) == [0.0, 0.5, 0.5]
    ties = [{"success": True, "touchdown_horizontal_error_m": v} for v in (0.01, 0.01, 0.03)]
    e, f = cdf_steps(ties + [{"success": False, "touchdown_horizontal_error_m": None}],
                     0.005, 0.05)
    assert list(e) == [0.005, 0.01, 0.03, 0.05] and list(f) == [0, 0.5, 0.75, 0.75]
    e, f = cdf_steps(one[1:], 0.001, 0.1)
    assert list(f) == [0.0, 0.0]                         # no landing: drawn along 0


def test_the_cdf_figure_draws_every_value_from_zero(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt
    from sitl_vehicle.sweep import plots
    _results_dir(tmp_path)
    plan, rows = read_results(tmp_path)
    x = plan["axes"][0]["name"]
    one = [r for r in rows if r[x] == 20.0][:1]           # that value: one landing only
    rows = [r for r in rows if r[x] != 20.0] + one
    figs = []
    monkeypatch.setattr(plt, "close", lambda fig: figs.append(fig))
    plots.cdf_figure(plan, rows, tmp_path / "cdf.png")
    lines = {ln.get_label().split(" (")[0]: ln for ln in figs[0].axes[0].get_lines()}
    assert {"all runs", f"{x} = 10", f"{x} = 20"} <= set(lines)
    for ln in lines.values():
        assert ln.get_ydata()[0] == 0 and len(ln.get_xdata()) >= 2
    assert list(lines[f"{x} = 20"].get_ydata()) == [0.0, 1.0, 1.0]
