"""Run a sweep: load and check every point, fly the runs not yet in DIR/results.csv
on a local process pool or a Dask cluster, append each result as it comes, show the
progress, then draw the figures and DIR/summary.md.

Everything is checked before anything flies: the sweep file (plan.parse_sweep), then
each axis value alone on the base scenario (an error names the axis, the key and the
value), then every point of the grid (what two axes do together). Runs lost to the
machinery (a dead worker, a broken pool) are not results: they are reported and a
re-run flies them; a run whose flight raised is a result (``exit_reason = "error"``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import multiprocessing
import os
import shlex
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from sitl_vehicle.config import ConfigError, load_scenario, read_toml
from sitl_vehicle.sweep.plan import (RunSpec, SweepSpec, expand, parse_sweep, points,
                                     point_overrides)
from sitl_vehicle.sweep.progress import Progress
from sitl_vehicle.sweep.results import PLAN, RESULTS, ResultsFile, read_plan, write_plan
from sitl_vehicle.sweep.worker import Task, run_one


def load_sweep(path: str | Path) -> tuple[SweepSpec, Path]:
    """The sweep file and the path of its base scenario."""
    path = Path(path)
    spec = parse_sweep(read_toml(path), str(path))
    base = (path.parent / spec.base).resolve()
    if not base.is_file():
        raise ConfigError(f"{path}: key 'base' = {spec.base!r}: no such file ({base})")
    return spec, base


def _load(base: Path, overrides: tuple[str, ...]):
    from sitl_vehicle.world.setup import make_params
    sc = load_scenario(base, list(overrides))
    make_params(sc)                     # its [params] checked too
    return sc


def check_axes(spec: SweepSpec, base: Path) -> None:
    """Each axis value alone on the base (with the fixed overrides): a bad key or value
    is reported with the axis, the key and the value."""
    try:
        _load(base, spec.fixed)
    except ConfigError as e:
        raise ConfigError(f"{spec.file}: the base with key 'set' {list(spec.fixed)!r}: {e}") \
            from None
    for i, a in enumerate(spec.axes):
        for v in a.values:
            for k in a.keys:
                try:
                    _load(base, spec.fixed + (f"{k}={a.setting(v)}",))
                except ConfigError as e:
                    raise ConfigError(f"{spec.file}: axis {i + 1} (key '{k}') = {v!r}: {e}") \
                        from None


def scenarios(spec: SweepSpec, base: Path) -> dict:
    """Every point's scenario, loaded once (the seeds share it), by its overrides."""
    out = {}
    for p in points(spec):
        ov = point_overrides(spec, p)
        try:
            out[ov] = _load(base, ov)
        except ConfigError as e:
            named = ", ".join(f"{a.name} = {v!r}" for a, v in zip(spec.axes, p))
            raise ConfigError(f"{spec.file}: the point {named}: {e}") from None
    return out


def reproduce_command(base: Path, run: RunSpec) -> str:
    """The `sitl-vehicle sim` command that flies one run of the sweep again."""
    sets = " ".join(f"--set {shlex.quote(o)}" for o in run.overrides)
    return (f"sitl-vehicle sim {shlex.quote(_rel(base))} --seed {run.seed} {sets} "
            f"--out runs/sweep-{run.run_id}").replace("  ", " ")


def _rel(p: Path) -> str:
    try:
        return os.path.relpath(p)
    except ValueError:
        return str(p)


def base_fingerprint(spec: SweepSpec, base: Path) -> str:
    """What the base flies (the scenario with the fixed overrides, its vehicle, gains
    and guidance files as loaded): a run id names only the overrides and the seed, so
    a results folder is only resumed while this is unchanged."""
    return hashlib.sha1(repr(_load(base, spec.fixed)).encode()).hexdigest()[:12]


def _check_base_unchanged(out: Path, fingerprint: str) -> None:
    if not (out / RESULTS).exists() or not (out / PLAN).exists():
        return
    was = read_plan(out).get("base_fingerprint")
    if was != fingerprint:
        raise ConfigError(f"{out / RESULTS}: its runs flew another base scenario (the base, "
                          "its vehicle, gains or guidance file or the fixed overrides changed "
                          "since); choose another --out, or delete the folder")


def plan_json(spec: SweepSpec, base: Path, runs: list[RunSpec], argv: list[str]) -> dict:
    return {"sweep_file": spec.file, "base": str(base),
            "base_fingerprint": base_fingerprint(spec, base), "seeds": list(spec.seeds),
            "set": list(spec.fixed), "command": "sitl-vehicle " + shlex.join(argv),
            "axes": [{"name": a.name, "keys": list(a.keys), "values": list(a.values),
                      "template": a.template}
                     for a in spec.axes],
            "runs": {r.run_id: {"index": r.index, "seed": r.seed,
                                "reproduce": reproduce_command(base, r)} for r in runs}}


# ------------------------------------------------------------------ executors
def _quiet_sigint() -> None:
    """In a pool worker: Ctrl-C is the parent's to handle (it stops the sweep and
    lets the running tasks finish), not a traceback from every worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _warm(sc) -> None:
    """Fly 50 ms of the scenario here, so the flight core's compiled code is loaded
    (from numba's cache) once, before the pool forks: the workers inherit it instead
    of each loading it on its first run (bench/sweep.py measures the difference)."""
    from sitl_vehicle.lockstep.sim import run
    run(dataclasses.replace(sc, duration_s=0.05), 0)


def local_results(tasks: list[Task], workers: int):
    """Yield (task, metrics or None, machinery error or None) as runs finish, on a
    process pool. The workers are forked (where the platform can) from this process
    with the flight core already loaded (_warm); elsewhere each loads it from numba's
    cache (cache=True: never a recompile)."""
    fork = "fork" in multiprocessing.get_all_start_methods()
    if fork and tasks:
        _warm(tasks[0].scenario)
    ex = ProcessPoolExecutor(max_workers=workers, initializer=_quiet_sigint,
                             mp_context=multiprocessing.get_context("fork") if fork else None)
    try:
        futs = {ex.submit(run_one, t): t for t in tasks}
        for f in as_completed(futs):
            try:
                yield futs[f], f.result(), None
            except Exception as e:  # noqa: BLE001 - BrokenProcessPool and the like
                yield futs[f], None, e
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def dask_results(tasks: list[Task], address: str, timeout_s: float = 30.0):
    """The same on a Dask cluster (``dask scheduler`` and ``dask worker`` processes);
    the workers need this package importable, not the config files."""
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise ConfigError("--scheduler needs the distributed package: "
                          "pip install -e '.[sweep]'") from None
    try:
        client = Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as e:
        raise ConfigError(f"--scheduler {address}: cannot connect: {e}") from None
    try:
        futs = client.map(run_one, tasks, pure=False,
                          key=[f"sweep-run-{t.run_id}" for t in tasks])
        by_key = {f.key: t for f, t in zip(futs, tasks)}
        for f in dask_completed(futs):
            try:
                yield by_key[f.key], f.result(), None
            except Exception as e:  # noqa: BLE001 - KilledWorker, a lost connection
                yield by_key[f.key], None, e
    finally:
        client.close(timeout=timeout_s)


# ------------------------------------------------------------------ the sweep
def run_sweep(spec: SweepSpec, base: Path, out: Path, workers: int, scheduler: str | None,
              argv: list[str], stream=sys.stderr) -> dict:
    """Fly the runs not yet in DIR/results.csv; returns counts: ``total``, ``skipped``
    (already there), ``ran``, ``not_landed``, ``errors``, ``lost`` (machinery),
    ``interrupted``."""
    runs = expand(spec)
    check_axes(spec, base)
    scs = scenarios(spec, base)
    plan = plan_json(spec, base, runs, argv)
    _check_base_unchanged(out, plan["base_fingerprint"])
    out.mkdir(parents=True, exist_ok=True)
    results = ResultsFile(out, spec.axes)
    write_plan(out, plan)
    todo = [r for r in runs if r.run_id not in results.done]
    counts = {"total": len(runs), "skipped": len(runs) - len(todo), "ran": 0,
              "not_landed": 0, "errors": 0, "lost": 0, "interrupted": False}
    tasks = [Task(r.run_id, scs[r.overrides], r.seed) for r in todo]
    source = (dask_results(tasks, scheduler) if scheduler
              else local_results(tasks, max(1, min(workers, len(tasks) or 1))))
    bar = Progress(len(runs), counts["skipped"], stream)
    try:
        _record(source, {r.run_id: r for r in todo}, results, counts, bar, stream)
    except KeyboardInterrupt:
        counts["interrupted"] = True
    finally:
        source.close()
        results.close()
        bar.finish()
    return counts


def _record(source, by_id: dict, results: ResultsFile, counts: dict, bar: Progress,
            stream) -> None:
    """Append each result as it comes and count it; a run lost to the machinery is
    said and left for the re-run."""
    for task, m, err in source:
        if err is not None:
            counts["lost"] += 1
            print(f"\nsweep: run {task.run_id} lost ({type(err).__name__}: {err}); "
                  "a re-run flies it", file=stream)
            continue
        results.append(by_id[task.run_id], m)
        counts["ran"] += 1
        counts["errors"] += m["exit_reason"] == "error"
        counts["not_landed"] += not m["success"]
        bar.update(bool(m["success"]), m["exit_reason"] == "error")


def sweep_main(args, argv: list[str]) -> int:
    """``sitl-vehicle sweep``: exit 0 when every run has a result (landed or not),
    1 when some were lost or the sweep was interrupted (run it again to resume),
    2 for bad input."""
    from sitl_vehicle.sweep.plots import plot_sweep
    try:
        if args.plot:
            for f in plot_sweep(Path(args.plot)):
                print(f"wrote {f}")
            return 0
        if not args.sweep:
            raise ConfigError("give a sweep file (configs/sweeps/*.toml) or --plot DIR")
        if args.workers < 0:
            raise ConfigError(f"--workers {args.workers}: must be at least 1 (0: one per core)")
        spec, base = load_sweep(args.sweep)
        out = Path(args.out) if args.out else Path("runs") / "sweeps" / Path(args.sweep).stem
        t0 = time.perf_counter()
        c = run_sweep(spec, base, out, args.workers or os.cpu_count() or 1,
                      args.scheduler, argv)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    print(f"sweep {spec.file}: {c['ran']} runs in {wall:.1f} s ({c['skipped']} already in "
          f"{out / RESULTS}), {c['not_landed']} did not land ({c['errors']} errors), "
          f"{c['lost']} lost" + (", interrupted" if c["interrupted"] else ""))
    if not args.no_plots and (out / RESULTS).exists():
        for f in plot_sweep(out):
            print(f"wrote {f}")
    if c["interrupted"] or c["lost"]:
        print(f"sweep: not finished; run the same command again to resume ({out / PLAN})",
              file=sys.stderr)
        return 1
    return 0
