"""One run of a sweep, where it runs (a local worker process or a Dask worker).

A task carries the loaded :class:`Scenario` itself (a few kB pickled), not its file,
so a Dask worker on another machine needs the package but none of the config files.
The run is the lockstep flight core (lockstep.sim.run), the vehicle's own estimation
path. An exception inside the run is that run's result (``exit_reason = "error"``
with the message), never the sweep's end.
"""
from __future__ import annotations

import os
import socket
import time
import traceback
from dataclasses import dataclass

from sitl_vehicle.config import Scenario

ERROR_EXIT = "error"


@dataclass(frozen=True)
class Task:
    run_id: str
    scenario: Scenario
    seed: int


def run_one(task: Task) -> dict:
    """Fly one run; returns its metrics (metrics.json's keys) with ``run_id``,
    ``run_wall_s`` and ``run_cpu_s`` (the whole task, in the worker: their difference is
    the time the worker waited for a core), ``worker`` (host:pid) and
    ``error`` (empty, or what went wrong)."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        from sitl_vehicle.lockstep.sim import run
        m = dict(run(task.scenario, task.seed).metrics)
        m["error"] = ""
    except Exception as e:  # noqa: BLE001 - a crashing run is a result of the sweep
        tb = traceback.format_exception_only(type(e), e)[-1].strip()
        m = {"scenario": getattr(task.scenario, "name", None), "seed": task.seed,
             "success": False, "exit_reason": ERROR_EXIT, "error": tb}
    m["run_id"] = task.run_id
    m["run_wall_s"] = time.perf_counter() - t0
    m["run_cpu_s"] = time.process_time() - c0
    m["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return m

