"""The lockstep runner: the drone's world (world/world.py: plant, rover path, motion
capture of drone and rover, attitude estimate) and the flight core
(core/flight_core.py, the very class the drone process flies) in one process on a
simulated integer-tick clock (tick k at k / control_hz s, the plant at the physics
rate in between).

Motion capture reaches the flight core as it would over zenoh and MAVLink: each pose
when its latency (and jitter) has passed, stamped with its capture time, received at
the tick it is due; lost and dropped poses never arrive. The scenario's mission is
flown through the flight core's commands: ``land_on_rover`` asks for the landing on
the rover (MAV_CMD_NAV_LAND, param2 = 2: AUTO.PRECLAND) at ``hover_s``.

``run(scenario, seed)`` returns a :class:`record.SimResult` with the metrics and a
compact time series at the control rate. The same seed gives the same numbers.
"""
from __future__ import annotations

import gc
import math
import time
from contextlib import contextmanager

import numpy as np
from numba import njit

from sitl_vehicle.config import Scenario
from sitl_vehicle.core.flight_core import FlightCore
from sitl_vehicle.recording import Recorder
from sitl_vehicle.core.guidance import LandingPhase
from sitl_vehicle.core.modes import FlightMode, MavResult
from sitl_vehicle.lockstep.metrics import compute_metrics
from sitl_vehicle.lockstep.record import (COLUMNS, EVENT_EXIT, PHASE_CODE, ExitReason,
                                          SimResult, cols, plant_state)
from sitl_vehicle.world.mocap import MocapEmulator
from sitl_vehicle.world.plant import CS_EVENT, CS_EVENT_T, TouchdownEvent, disturbance_eval
from sitl_vehicle.world.rover import make_path, rover_pva
from sitl_vehicle.world.setup import core_setup, make_params, world_from_scenario
from sitl_vehicle.world.world import DroneWorld

POST_TOUCHDOWN_S = 1.0   # keep simulating this long after touchdown (riding the rover)
RETRY_S = 1.0            # a refused or aborted landing on the rover is asked again after this


class Lockstep:
    """One scenario's world and flight core, stepped together."""

    def __init__(self, sc: Scenario, seed: int):
        self.sc = sc
        rng = np.random.default_rng(seed)
        self.path = make_path(sc.rover, rng)
        ws = world_from_scenario(sc)
        self.world = DroneWorld(ws, np.random.default_rng([seed, 1]),
                                np.random.default_rng([seed, 2]), self.path.code,
                                self.path.params)
        self.world.battery_on = False      # no telemetry here
        self.rover_mocap = MocapEmulator(sc.rover_mocap, np.random.default_rng([seed, 3]))
        self.rover_every = max(1, int(round(sc.control_hz / sc.rover_mocap_rate_hz)))
        params = make_params(sc)
        self.core = FlightCore(core_setup(sc.vehicle, params, sc.control_hz, ws), params)
        self.rv = np.empty(9)
        self._level = np.zeros(3)          # the rover's attitude, as its motion capture sees it
        self.dt = 1.0 / sc.control_hz

    def deliver(self, k: int, t: float) -> None:
        """Motion capture of this tick's captures and of earlier ones now due."""
        w, core = self.world, self.core
        w.capture(k, t)
        rover_pva(self.path.code, self.path.params, self.path.platform_z_m, t, self.rv)
        if k % self.rover_every == 0:
            self.rover_mocap.capture(t, self.rv[0:3], self._level)
        for t_us, p in w.emulator.due_positions(t):
            core.mocap_in(np.array(p), t_us / 1e6, t)
        for t_us, p in self.rover_mocap.due_positions(t):
            core.rover_in(np.array(p), t_us / 1e6, t)

    def step(self, k: int, t: float) -> np.ndarray:
        self.deliver(k, t)
        eul, acc = self.world.sense()
        return self.core.step(eul, acc)


def run(sc: Scenario, seed: int, progress=None, record: str | None = None) -> SimResult:
    """Fly the scenario in lockstep. ``progress(t_s)`` is called about once a
    simulated second, if given; ``record`` names a file for every input and output
    of the flight core (flight_core.Recorder)."""
    with _collector_paused():
        return _run(sc, seed, progress, record)


@contextmanager
def _collector_paused():
    """Python's cyclic garbage collector off for the run, back as it was after. A
    run makes no reference cycles (a collection after one finds nothing: its objects
    go by reference counting), but its allocations set off the collector's passes
    over all the interpreter's objects, a fifth of a run's time (measured)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _run(sc: Scenario, seed: int, progress, record: str | None) -> SimResult:
    wall0 = time.perf_counter()
    ls = Lockstep(sc, seed)
    world, core = ls.world, ls.core
    if record is not None:
        core.recorder = Recorder(record, core.setup)
    dt = ls.dt
    n_ticks = int(round(sc.duration_s * sc.control_hz))
    landing_wanted = sc.mission_kind == "land_on_rover"
    t_request, event_tick, land = None, None, core.commander.land
    events: list[tuple[float, str]] = []
    series = np.full((n_ticks, len(COLUMNS)), np.nan)
    dist = np.empty(7)
    exit_reason = ExitReason.COMPLETED if not landing_wanted else ExitReason.TIMEOUT
    last_progress, k_end = -1, n_ticks
    refusal, t_retry = "", 0.0
    # the time of the next landing request: hover_s, then RETRY_S after each one
    t_ask = max(sc.hover_s - 1e-9, t_retry)
    cmdr, x, cs, plant = core.commander, world.x, world.cs, world.plant
    for k in range(n_ticks):
        t = k * dt
        if landing_wanted and t >= t_ask and event_tick is None \
                and core.inputs is not None and cmdr.mode is not FlightMode.AUTO_PRECLAND:
            # asked at hover_s, and again each RETRY_S while refused or aborted (as a
            # ground station would: the vehicle says when it cannot, and holds)
            res, text = core.command("land", True)
            t_retry = t + RETRY_S
            t_ask = max(sc.hover_s - 1e-9, t_retry)
            if res is MavResult.ACCEPTED:
                t_request = t if t_request is None else t_request
            elif text != refusal:
                refusal = text
                events.append((t, f"landing refused: {text}"))
        w_des = ls.step(k, t)
        if core.events or cmdr.events:
            for _, text in core.take_events():
                events.append((t, text))
        if cmdr.land.phase is not LandingPhase.IDLE:
            land = cmdr.land                # kept past the disarm that resets it
        disturbance_eval(plant.dist, plant.gusts, t, dist)
        gd = core.guidance
        ap = core.autopilot
        _log_row(series[k], t, x, ls.rv, core.p_meas, core.r_meas, core.eul_meas,
                 ap.chi, ap.diag, core.offset, dist, w_des, PHASE_CODE[land.phase],
                 gd.target[2] if gd is not None else math.nan,
                 1.0 if cmdr.armed else 0.0)
        world.advance(w_des, t)
        if event_tick is None and cs[CS_EVENT] != 0:
            event_tick = k
            exit_reason = EVENT_EXIT[TouchdownEvent(int(cs[CS_EVENT]))]
            events.append((float(cs[CS_EVENT_T]), f"touchdown: {exit_reason.value}"))
        # np.add.reduce: x.sum() without its Python wrapper (the same reduction)
        if not math.isfinite(np.add.reduce(x)) or _out_of_bounds(x):
            exit_reason = ExitReason.DIVERGED
            events.append((t, "diverged: attitude or position out of bounds"))
            k_end = k + 1
            break
        if event_tick is not None and ((k - event_tick) * dt >= POST_TOUCHDOWN_S or
                                       exit_reason is ExitReason.CRASHED):
            k_end = k + 1
            break
        if progress is not None and int(t) != last_progress:
            last_progress = int(t)
            progress(t)
    if landing_wanted and t_request is None and exit_reason is ExitReason.TIMEOUT:
        exit_reason = ExitReason.REFUSED     # outside the envelope: held, as it should
        events.append((t, f"landing refused to the end: {refusal}"))
    if core.recorder is not None:
        core.recorder.close()
    series = series[:k_end]
    _lumped_model_error(series, world.plant, sc.vehicle)
    metrics = compute_metrics(sc, seed, series, world.cs, exit_reason, t_request, land,
                              event_tick, dt, core.model)
    est_err = metrics.pop("_series_estimation_errors")
    metrics["wall_time_s"] = time.perf_counter() - wall0
    metrics["realtime_factor"] = metrics["sim_time_s"] / max(metrics["wall_time_s"], 1e-9)
    return SimResult(metrics, series, events, est_err)


@njit(cache=True)
def _out_of_bounds(x) -> bool:
    """Roll or pitch past 1.4 rad, or the position's 1-norm past 10 km (the plant's
    state x, world/state.py)."""
    return abs(x[6]) > 1.4 or abs(x[7]) > 1.4 or abs(x[0]) + abs(x[1]) + abs(x[2]) > 1e4


@njit(cache=True)
def _log_row(row, t, x, rv, p_m, r_m, e_m, chi, diag, off, dist, w_des, phase, tz, armed):
    j = 0
    row[j] = t
    j += 1
    for arr in (x, rv, p_m, r_m, e_m, chi, diag, off, dist):
        for i in range(arr.size):
            row[j] = arr[i]
            j += 1
    j += 6   # sigma_rho truth and torque error: filled after the run
    for i in range(6):
        row[j + i] = w_des[i]
    row[j + 6], row[j + 7], row[j + 8] = phase, tz, armed


def _lumped_model_error(series: np.ndarray, plant, v) -> None:
    """Fill the truth of what the observer's rotor model leaves out of thrust and
    torque (battery scale, rotor efficiency): the lumped translational disturbance
    it should estimate (sigma_rho truth) and the torque error (rotational truth)."""
    xs = plant_state(series)
    scale = series[:, cols("dist", 7)][:, 6]
    w2 = xs.rotor_speeds ** 2
    ct = v.thrust_coeff_N_per_radps2
    ft_true = ct * (w2 * plant.dist[27:33] * scale[:, None]) @ plant.alloc.T
    ft_nom = ct * w2 @ plant.alloc.T
    phi, th, ps = xs.roll, xs.pitch, xs.yaw
    r3v = np.stack([np.cos(phi) * np.sin(th) * np.cos(ps) + np.sin(phi) * np.sin(ps),
                    np.cos(phi) * np.sin(th) * np.sin(ps) - np.sin(phi) * np.cos(ps),
                    np.cos(phi) * np.cos(th)], axis=1)
    dist = series[:, cols("dist", 7)]
    series[:, cols("sigrho_true", 3)] = dist[:, 0:3] - (
        (ft_true[:, 0] - ft_nom[:, 0]) / v.mass_kg)[:, None] * r3v
    series[:, cols("dtau", 3)] = ft_true[:, 1:4] - ft_nom[:, 1:4]
