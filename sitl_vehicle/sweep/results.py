"""DIR/results.csv and DIR/sweep.json: one row per finished run, appended (and
flushed) the moment the run ends, so a sweep stopped by Ctrl-C, a lost worker or a
killed machine resumes where it was: the next run of the same sweep skips the run ids
already in the file. A torn last line (a kill mid-write) is cut off and re-run.

Columns: ``index``, ``run_id``, ``seed``, one per axis (its name), every key of
metrics.json (:data:`METRIC_KEYS`; lists as JSON, None empty), then ``run_wall_s``,
``run_cpu_s``, ``worker`` and ``error``.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from sitl_vehicle.config import ConfigError
from sitl_vehicle.sweep.plan import Axis, RunSpec

# every key lockstep.metrics.compute_metrics and lockstep.sim.run put in metrics.json
# (landing and hover); tests/sweep/test_sweep.py checks a run's keys are among them
METRIC_KEYS = (
    "scenario", "success", "exit_reason", "t_request_s", "t_handoff_s", "t_converged_s",
    "t_touchdown_s", "touchdown_error_m", "touchdown_horizontal_error_m",
    "touchdown_speed_mps", "tracking_window_s", "tracking_rms_m", "tracking_max_m",
    "hover_max_error_m", "estimation_window_s", "sigma_rho_err_rms", "varsigma_xi_err_rms",
    "max_tilt_deg", "motor_saturation_fraction", "estimate_saturation_fraction",
    "sim_time_s", "wall_time_s", "realtime_factor",
    # the one stated tracking window of every row (10-30 s, metrics.fixed_window_metrics)
    "fixed_window_s", "fixed_tracking_rms_m", "fixed_sigma_rho_err_rms",
    "fixed_varsigma_xi_err_rms", "fixed_motor_saturation_fraction",
    "fixed_estimate_saturation_fraction")
TAIL = ("run_wall_s", "run_cpu_s", "worker", "error")
RESULTS = "results.csv"
PLAN = "sweep.json"


def header(axes: tuple[Axis, ...]) -> list[str]:
    return ["index", "run_id", "seed", *(a.name for a in axes), *METRIC_KEYS, *TAIL]


def cell(v) -> str:
    """A value as the CSV holds it: lists as JSON, None empty, floats in full."""
    if v is None:
        return ""
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def row(run: RunSpec, metrics: dict, axes: tuple[Axis, ...]) -> list[str]:
    vals = {"index": run.index, "run_id": run.run_id, "seed": run.seed,
            **{a.name: v for a, v in zip(axes, run.point)}}
    vals.update({k: metrics.get(k) for k in (*METRIC_KEYS, *TAIL)})
    return [cell(vals[k]) for k in header(axes)]


class ResultsFile:
    """DIR/results.csv opened for appending; the header is checked against this
    sweep's (another sweep's file is an error, not a silent mix)."""

    def __init__(self, out: Path, axes: tuple[Axis, ...]):
        self.path = out / RESULTS
        self.axes = axes
        self.done = _repair_and_read_ids(self.path, header(axes))
        new = not self.path.exists()
        self._f = open(self.path, "a", newline="")
        self._w = csv.writer(self._f)
        if new:
            self._w.writerow(header(axes))
            self._f.flush()

    def append(self, run: RunSpec, metrics: dict) -> None:
        self._w.writerow(row(run, metrics, self.axes))
        self._f.flush()
        self.done.add(run.run_id)

    def close(self) -> None:
        self._f.close()


def _repair_and_read_ids(path: Path, want: list[str]) -> set[str]:
    if not path.exists():
        return set()
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):          # a torn last row: cut it off
        data = data[:data.rfind(b"\n") + 1]
        path.write_bytes(data)
    rows = list(csv.reader(io.StringIO(data.decode())))
    if not rows:
        path.unlink()
        return set()
    if rows[0] != want:
        raise ConfigError(f"{path}: holds another sweep's results (its columns differ from "
                          "this sweep's axes); choose another --out")
    return {r[1] for r in rows[1:] if len(r) == len(want)}


def parse_cell(text: str):
    """The inverse of :func:`cell` for the metric columns."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    if text.startswith("["):
        return json.loads(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_results(out: Path) -> tuple[dict, list[dict]]:
    """sweep.json and the rows of results.csv, typed: the axis columns as the plan's
    values (so order and type are the file's), the metrics parsed."""
    plan = read_plan(out)
    axes = [Axis(a["name"], tuple(a["keys"]), tuple(a["values"]), a.get("template"))
            for a in plan["axes"]]
    path = out / RESULTS
    if not path.exists():
        raise ConfigError(f"{path}: no results yet")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    by_text = [{cell(v): v for v in a.values} for a in axes]
    out_rows = []
    for r in rows:
        if None in r or any(v is None for v in r.values()):
            continue                             # a short (torn) row
        typed = {k: parse_cell(v) for k, v in r.items()}
        for a, m in zip(axes, by_text):
            if r[a.name] not in m:
                break                            # a value no longer in the plan
            typed[a.name] = m[r[a.name]]
        else:
            out_rows.append(typed)
    return plan, out_rows


def write_plan(out: Path, plan: dict) -> None:
    (out / PLAN).write_text(json.dumps(plan, indent=2) + "\n")


def read_plan(out: Path) -> dict:
    path = out / PLAN
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: not found (is {out} a sweep's output folder?)") from None
    except json.JSONDecodeError as e:
        raise ConfigError(f"{path}: not valid JSON: {e}") from None


def finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
