"""Failure injection at run time: MAV_CMD_INJECT_FAILURE (420), as PX4's ``failure``
shell command sends it, enabled by the parameter SYS_FAILURE_EN as on PX4.

Pure: the current faults (or rotor efficiencies) and the command's parameters in,
the new ones and the answer out; the vehicle processes apply them to their world
side, so what fails is the simulated sensor or rotor, never the autopilot's code.

    param1  failure unit: FAILURE_UNIT_SENSOR_VIO (6) is this body's motion capture,
            FAILURE_UNIT_SYSTEM_MOTOR (101) a rotor
    param2  failure type (FAILURE_TYPE_*)
    param3  instance: the rotor, 1..6 (0: all); ignored for motion capture
    param4  duration (s) of a motion-capture dropout or freeze; 0 or NaN: until OK
            (an extension: PX4 leaves param4 unused)
    param5.. the size of the fault, by type (README, "Failure injection")

Motion capture:  OK clears what was injected (the configured faults stay); OFF drops
every sample (a dropout); STUCK repeats the last pose with fresh timestamps (a
frozen tracker); WRONG offsets one sample by (param5, param6, param7) m, 0.5 m north
if all are 0 or NaN (a glitch); DELAYED adds param5 ms of latency (50 if unset) and
up to param6 ms of uniform jitter; INTERMITTENT drops a fraction param5 of the
samples (0.1 if unset).
Rotors: OK restores full thrust; OFF stops the rotor; WRONG and SLOW scale its thrust
by param5 (0.8 if unset: a 20 % thrust loss).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from sitl_vehicle.core.modes import MavResult
from sitl_vehicle.config import Glitch, MocapFaults, Window

UNIT_VIO, UNIT_MOTOR = 6, 101
OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT = range(8)
TYPE_NAMES = {OK: "ok", OFF: "off", STUCK: "stuck", GARBAGE: "garbage", WRONG: "wrong",
              SLOW: "slow", DELAYED: "delayed", INTERMITTENT: "intermittent"}
UNIT_NAMES = {UNIT_VIO: "motion capture", UNIT_MOTOR: "motor"}


def _num(v: float, default: float) -> float:
    return v if math.isfinite(v) and v != 0.0 else default


def _int(v: float) -> int | None:
    return int(v) if math.isfinite(v) and float(v).is_integer() else None


def inject_mocap(current: MocapFaults, configured: MocapFaults, t_s: float,
                 p: list[float]) -> tuple[MocapFaults, MavResult, str]:
    """A motion-capture failure at vehicle time ``t_s``; ``p`` is param1..param7."""
    ftype = _int(p[1])
    dur = p[3] if math.isfinite(p[3]) and p[3] > 0 else math.inf
    if dur > 1e5 and math.isfinite(dur):
        return current, MavResult.DENIED, "inject failure: duration (param4) above 1e5 s"
    if ftype == OK:
        return configured, MavResult.ACCEPTED, "motion capture failures cleared"
    if ftype in (OFF, STUCK):
        key = "dropouts" if ftype == OFF else "freezes"
        # a new window replaces an open one of the same kind
        kept = tuple(w for w in getattr(current, key) if w.t_s + w.duration_s <= t_s
                     or w in getattr(configured, key))
        new = dataclasses.replace(current, **{key: kept + (Window(t_s, dur),)})
        what = "dropout" if ftype == OFF else "frozen pose"
        span = "until cleared" if math.isinf(dur) else f"for {dur:g} s"
        return new, MavResult.ACCEPTED, f"motion capture {what} {span}"
    if ftype == WRONG:
        off = [v if math.isfinite(v) else 0.0 for v in p[4:7]]
        if not any(off):
            off = [0.5, 0.0, 0.0]
        if max(abs(v) for v in off) > 100.0:
            return current, MavResult.DENIED, "inject failure: glitch above 100 m"
        new = dataclasses.replace(current, glitches=current.glitches + (Glitch(t_s, tuple(off)),))
        return new, MavResult.ACCEPTED, f"motion capture glitch of {np.round(off, 3).tolist()} m"
    if ftype == DELAYED:
        lat_ms, jit_ms = _num(p[4], 50.0), (p[5] if math.isfinite(p[5]) else 0.0)
        if not (0.0 <= lat_ms <= 5000.0 and 0.0 <= jit_ms <= 5000.0):
            return current, MavResult.DENIED, "inject failure: latency and jitter 0..5000 ms"
        new = dataclasses.replace(current, latency_s=lat_ms / 1e3, jitter_s=jit_ms / 1e3)
        return new, MavResult.ACCEPTED, (f"motion capture latency {lat_ms:g} ms, jitter "
                                         f"{jit_ms:g} ms")
    if ftype == INTERMITTENT:
        frac = _num(p[4], 0.1)
        if not 0.0 < frac <= 1.0:
            return current, MavResult.DENIED, "inject failure: loss fraction (param5) 0..1"
        return (dataclasses.replace(current, loss_fraction=frac), MavResult.ACCEPTED,
                f"motion capture losing {100 * frac:g} % of samples")
    return current, MavResult.UNSUPPORTED, \
        f"inject failure: motion capture type {TYPE_NAMES.get(ftype, p[1])} not supported"


def inject_motor(eff: np.ndarray, p: list[float]) -> tuple[np.ndarray, MavResult, str]:
    """A rotor failure: returns the new per-rotor thrust efficiencies (6,)."""
    ftype, inst = _int(p[1]), _int(p[2])
    if inst is None or not 0 <= inst <= 6:
        return eff, MavResult.DENIED, "inject failure: motor instance (param3) 0..6"
    idx = list(range(6)) if inst == 0 else [inst - 1]
    out = np.array(eff, float)
    if ftype == OK:
        out[idx] = 1.0
        text = "restored"
    elif ftype == OFF:
        out[idx] = 0.0
        text = "off"
    elif ftype in (WRONG, SLOW):
        k = _num(p[4], 0.8)
        if not 0.0 <= k <= 1.5:
            return eff, MavResult.DENIED, "inject failure: thrust factor (param5) 0..1.5"
        out[idx] = k
        text = f"at {100 * k:g} % thrust"
    else:
        return eff, MavResult.UNSUPPORTED, \
            f"inject failure: motor type {TYPE_NAMES.get(ftype, p[1])} not supported"
    which = "all motors" if inst == 0 else f"motor {inst}"
    return out, MavResult.ACCEPTED, f"{which} {text}"
