"""The whole mission TOML checked before anything flies: every step, condition, check
and item with its keys (required, optional, their types and values), so a typo or a
missing key is an error naming the step and the key, never a KeyError mid-flight.
Pure: a parsed TOML table in, the list of problems out."""
from __future__ import annotations

import math

from sitl_vehicle.core.modes import FlightMode

NUM, POS, BOOL, STR, VEC3, MODE = "a number", "a number above 0", "true or false", \
    "a string", "[x, y, z] (m, NED)", "a PX4 mode name"
MODES = tuple(m.px4_name for m in FlightMode)
TOP = {"name": STR, "timeout_s": POS, "step": None, "check": None, "item": None}
# each step: its keys, True when required
STEPS = {
    "arm": {}, "disarm": {}, "hold": {}, "rtl": {}, "land": {},
    "takeoff": {"alt_m": (POS, False), "wait": (BOOL, False)},
    "goto": {"ned_m": (VEC3, True)},
    "track": {"offset_m": (NUM, False)},
    "land_on_rover": {"wait": (BOOL, False), "offset_m": (NUM, False),
                      "timeout_s": (POS, False)},
    "param": {"name": (STR, True), "value": (NUM, True)},
    "rover_path": {"name": ("path", True), "speed_mps": (POS, False), "size_m": (POS, False)},
    "wait": {"until": ("condition", True), "timeout_s": (POS, False)},
}
# each condition (a wait step's 'until', a check's 'kind'): its own keys
CONDITIONS = {
    "time": {"value": (NUM, True)}, "altitude_above": {"value": (NUM, True)},
    "near": {"ned_m": (VEC3, True), "tol_m": (POS, False)},
    "hover": {"tol_mps": (POS, False)}, "landed": {}, "disarmed": {},
    "mode": {"value": (MODE, True)},
}
CHECKS = {"landed_on_rover_within_m": {"value": (POS, True)},
          **{k: CONDITIONS[k] for k in ("landed", "disarmed", "mode", "near")}}
ITEMS = {"takeoff": {"ned_m": (VEC3, False)}, "waypoint": {"ned_m": (VEC3, True)},
         "loiter": {"ned_m": (VEC3, False), "seconds": (NUM, False), "hold_s": (NUM, False)},
         "land": {"ned_m": (VEC3, False)}, "land_on_rover": {"ned_m": (VEC3, False)},
         "rtl": {}}


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _type_ok(kind: str, v, paths) -> bool:
    if kind == NUM:
        return _is_num(v)
    if kind == POS:
        return _is_num(v) and v > 0
    if kind == BOOL:
        return isinstance(v, bool)
    if kind == STR:
        return isinstance(v, str)
    if kind == VEC3:
        return isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)
    if kind == MODE:
        return v in MODES
    if kind == "path":
        return v in paths
    return False


def _keys(where: str, table: dict, allowed: dict, fixed: tuple, paths) -> list[str]:
    errs = []
    for key, (kind, required) in allowed.items():
        if key not in table:
            if required:
                errs.append(f"{where}: missing key '{key}'")
        elif kind not in ("condition",) and not _type_ok(kind, table[key], paths):
            expect = f"one of {', '.join(paths)}" if kind == "path" else \
                f"one of {', '.join(MODES)}" if kind == MODE else kind
            errs.append(f"{where}: '{key}' = {table[key]!r} must be {expect}")
    for key in table:
        if key not in allowed and key not in fixed:
            errs.append(f"{where}: unknown key '{key}' (known: "
                        f"{', '.join(list(allowed) + list(fixed)) or 'none'})")
    return errs


def _tables(m: dict, name: str) -> list:
    v = m.get(name, [])
    return v if isinstance(v, list) and all(isinstance(t, dict) for t in v) else None


def _step(i: int, st: dict, paths) -> list[str]:
    what = st.get("do")
    if what not in STEPS:
        return [f"step {i}: 'do' must be one of {', '.join(STEPS)}"]
    where = f"step {i} ({what})"
    allowed = dict(STEPS[what])
    if what == "wait":
        cond = st.get("until")
        if cond not in CONDITIONS:
            return [f"{where}: 'until' must be one of {', '.join(CONDITIONS)}"]
        allowed.update(CONDITIONS[cond])
        where = f"step {i} (wait until {cond})"
    return _keys(where, st, allowed, ("do",), paths)


def check_mission(m: dict, paths=()) -> list[str]:
    """Every problem of a mission table (``paths``: the rover path names), each
    naming its step, check or item and key; [] when the file can fly."""
    errs = [f"unknown top-level key '{k}' (known: {', '.join(TOP)})" for k in m if k not in TOP]
    for k, kind in TOP.items():
        if kind is not None and k in m and not _type_ok(kind, m[k], paths):
            errs.append(f"'{k}' = {m[k]!r} must be {kind}")
    for name in ("step", "check", "item"):
        if _tables(m, name) is None:
            errs.append(f"'{name}' must be an array of tables ([[{name}]])")
    if errs:
        return errs
    for i, st in enumerate(m.get("step", []), 1):
        errs += _step(i, st, paths)
    for i, c in enumerate(m.get("check", []), 1):
        kind = c.get("kind")
        if kind not in CHECKS:
            errs.append(f"check {i}: 'kind' must be one of {', '.join(CHECKS)}")
        else:
            errs += _keys(f"check {i} ({kind})", c, CHECKS[kind], ("kind",), paths)
    for i, it in enumerate(m.get("item", []), 1):
        kind = it.get("kind")
        if kind not in ITEMS:
            errs.append(f"item {i}: kind must be one of {', '.join(ITEMS)}")
        else:
            errs += _keys(f"item {i} ({kind})", it, ITEMS[kind], ("kind",), paths)
    return errs
