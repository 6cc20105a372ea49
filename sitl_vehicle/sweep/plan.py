"""A sweep file as a plan: the base scenario, the seeds, the axes and every run.

Pure: :func:`parse_sweep` takes the file's parsed TOML (a dict) and its name, and
:func:`expand` lists the runs (the grid of the axes' values, times the seeds), each with
a run id that depends only on what it flies (its overrides and its seed), so a re-run
of the same file, or of a file with one more value on an axis, finds the runs it
already has. Checking that a key exists in the scenario and that a value is in range is
the scenario loader's job (sweep.runner loads every point before anything flies).

The file::

    base = "../scenarios/paper_sec5.toml"   # relative to the sweep file
    seeds = [1, 2, 3]                       # or "1-10"
    set = ["sim.duration_s=20"]             # optional: fixed overrides, as for --set
    sample_seed = 0                         # optional: seeds the `range` samples (0)

    [[axis]]
    key = "rover.random.speed_mps"          # any scenario key, dotted (as for --set)
    values = [0.5, 1.0, 2.0]

    [[axis]]
    keys = ["mocap.position_std_m", "rover.mocap.position_std_m"]   # set together
    name = "position noise (m)"             # optional: the figures' label
    range = [1e-5, 1e-3]                    # uniform random samples, seeded
    samples = 5
    scale = "log"                           # optional: linear (default) or log

    [[axis]]                                # a value inside a list or table: a template
    key = "disturbance.gusts"
    name = "gust peak (m/s^2)"
    values = [0.0, 4.0]
    template = "[{t_s = 8.0, duration_s = 1.0, peak_mps2 = [$v, 0.0, 0.0]}]"
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass

import numpy as np

from sitl_vehicle.config import ConfigError

AXIS_KEYS = {"key", "keys", "name", "values", "range", "samples", "scale", "template"}
TOP_KEYS = {"base", "seeds", "set", "sample_seed", "axis"}
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Axis:
    name: str                       # the label in the figures and the CSV column
    keys: tuple[str, ...]           # the scenario keys it sets (all to the same value)
    values: tuple                   # numbers, strings or booleans, in the file's order
    template: str | None = None     # the TOML each key is set to, $v standing for the value

    def setting(self, v) -> str:
        """What each key of the axis is set to for the value ``v`` (TOML)."""
        lit = toml_literal(v)
        return lit if self.template is None else self.template.replace("$v", lit)


@dataclass(frozen=True)
class SweepSpec:
    file: str
    base: str                       # as written in the file (relative to it)
    seeds: tuple[int, ...]
    fixed: tuple[str, ...]          # the `set` overrides
    axes: tuple[Axis, ...]


@dataclass(frozen=True)
class RunSpec:
    index: int                      # position in the plan (axes' grid, then seeds)
    run_id: str
    seed: int
    point: tuple                    # one value per axis
    overrides: tuple[str, ...]      # fixed + the axes' KEY=VALUE strings


def _err(file: str, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{file}: {where} {msg}")


def toml_literal(v) -> str:
    """A value as --set takes it (TOML, a bare word being a string): 0.5, true, ramp."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        bare = v.isidentifier() and v not in ("true", "false", "inf", "nan")
        return v if bare else json.dumps(v)
    return repr(v)


def parse_seeds(file: str, v) -> tuple[int, ...]:
    """``seeds``: a list of integers or a "1-10" / "1,3,5" string."""
    if isinstance(v, str):
        out: list[int] = []
        for part in v.split(","):
            a, _, b = part.strip().partition("-")
            if not a.isdigit() or (b and not b.isdigit()):
                raise _err(file, "key 'seeds'", f"= {v!r} is not like \"1-10\" or \"1,3,5\"")
            out.extend(range(int(a), int(b) + 1) if b else [int(a)])
        v = out
    if not isinstance(v, list) or not v or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in v):
        raise _err(file, "key 'seeds'", f"must be a non-empty list of integers >= 0, got {v!r}")
    if len(set(v)) != len(v):
        raise _err(file, "key 'seeds'", f"has a seed twice: {v!r}")
    return tuple(v)


def _axis_keys(file: str, where: str, t: dict) -> tuple[str, ...]:
    if ("key" in t) == ("keys" in t):
        raise _err(file, where, "needs exactly one of 'key' (a dotted scenario key) or 'keys'")
    keys = [t["key"]] if "key" in t else t["keys"]
    if not isinstance(keys, list) or not keys or not all(
            isinstance(k, str) and k and "=" not in k and not k.startswith(".") for k in keys):
        raise _err(file, where, f"'key'/'keys' must be dotted key names, got {keys!r}")
    return tuple(keys)


def _listed_values(file: str, where: str, v) -> tuple:
    if not isinstance(v, list) or not v:
        raise _err(file, where, f"'values' must be a non-empty list, got {v!r}")
    kinds = {("num" if isinstance(x, (int, float)) and not isinstance(x, bool)
              else type(x).__name__) for x in v}
    if len(kinds) != 1 or kinds - {"num", "str", "bool"}:
        raise _err(file, where, f"'values' must be all numbers, all strings or all "
                                f"booleans, got {v!r}")
    if any(isinstance(x, float) and not math.isfinite(x) for x in v):
        raise _err(file, where, f"'values' must be finite, got {v!r}")
    if len(set(v)) != len(v):
        raise _err(file, where, f"'values' has a value twice: {v!r}")
    return tuple(v)


def sample_range(lo: float, hi: float, n: int, scale: str, rng: np.random.Generator) -> tuple:
    """``n`` uniform samples on [lo, hi] (uniform in log10 for ``scale = "log"``),
    sorted, rounded to 6 significant digits so they print and compare cleanly."""
    if scale == "log":
        x = 10.0 ** rng.uniform(math.log10(lo), math.log10(hi), n)
    else:
        x = rng.uniform(lo, hi, n)
    return tuple(sorted({float(f"{v:.6g}") for v in x}))


def _sampled_values(file: str, where: str, t: dict, rng: np.random.Generator) -> tuple:
    r, n, scale = t["range"], t.get("samples"), t.get("scale", "linear")
    if not (isinstance(r, list) and len(r) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in r) and r[0] < r[1]):
        raise _err(file, where, f"'range' must be [low, high] with low < high, got {r!r}")
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 10000:
        raise _err(file, where, f"'samples' must be an integer in [1, 10000] with 'range', "
                                f"got {n!r}")
    if scale not in ("linear", "log"):
        raise _err(file, where, f"'scale' = {scale!r} is not one of linear, log")
    if scale == "log" and r[0] <= 0:
        raise _err(file, where, f"'range' must be positive for scale = \"log\", got {r!r}")
    return sample_range(float(r[0]), float(r[1]), n, scale, rng)


def _axis(file: str, i: int, t, sample_seed: int) -> Axis:
    if not isinstance(t, dict):
        raise _err(file, f"axis {i + 1}", "must be a table ([[axis]])")
    keys = _axis_keys(file, f"axis {i + 1}", t)
    where = f"axis {i + 1} (key '{keys[0]}'):"
    extra = sorted(set(t) - AXIS_KEYS)
    if extra:
        raise _err(file, where, f"unknown key '{extra[0]}' (one of {', '.join(sorted(AXIS_KEYS))})")
    if ("values" in t) == ("range" in t):
        raise _err(file, where, "needs exactly one of 'values' or 'range' (with 'samples')")
    if "values" in t:
        if "samples" in t or "scale" in t:
            raise _err(file, where, "'samples' and 'scale' go with 'range', not 'values'")
        values = _listed_values(file, where, t["values"])
    else:
        values = _sampled_values(file, where, t,
                                 np.random.default_rng([sample_seed, i]))
    name = t.get("name", keys[0])
    if not isinstance(name, str) or not name:
        raise _err(file, where, f"'name' must be a non-empty string, got {name!r}")
    template = t.get("template")
    if template is not None and not (isinstance(template, str) and "$v" in template):
        raise _err(file, where, f"'template' must be a string with $v for the value, "
                                f"got {template!r}")
    return Axis(name, keys, values, template)


def parse_sweep(raw: dict, file: str) -> SweepSpec:
    """The sweep file's tables as a :class:`SweepSpec`; a bad entry raises ConfigError
    naming the file, the axis and the key."""
    extra = sorted(set(raw) - TOP_KEYS)
    if extra:
        raise _err(file, f"unknown key '{extra[0]}'", f"(one of {', '.join(sorted(TOP_KEYS))})")
    for k in ("base", "seeds", "axis"):
        if k not in raw:
            raise _err(file, f"key '{k}'", "is missing")
    if not isinstance(raw["base"], str) or not raw["base"]:
        raise _err(file, "key 'base'", f"must be the path of a scenario file, got {raw['base']!r}")
    fixed = raw.get("set", [])
    if not isinstance(fixed, list) or not all(isinstance(s, str) and "=" in s for s in fixed):
        raise _err(file, "key 'set'", f"must be a list of \"KEY=VALUE\" strings, got {fixed!r}")
    sample_seed = raw.get("sample_seed", 0)
    if not isinstance(sample_seed, int) or isinstance(sample_seed, bool) or sample_seed < 0:
        raise _err(file, "key 'sample_seed'", f"must be an integer >= 0, got {sample_seed!r}")
    if not isinstance(raw["axis"], list) or not raw["axis"]:
        raise _err(file, "key 'axis'", "must be one or more [[axis]] tables")
    axes = tuple(_axis(file, i, t, sample_seed) for i, t in enumerate(raw["axis"]))
    _check_distinct(file, axes)
    spec = SweepSpec(file, raw["base"], parse_seeds(file, raw["seeds"]), tuple(fixed), axes)
    n = n_runs(spec)
    if n > MAX_RUNS:
        raise _err(file, "axes", f"make {n} runs, more than {MAX_RUNS}")
    return spec


def _check_distinct(file: str, axes: tuple[Axis, ...]) -> None:
    seen: dict[str, int] = {}
    for i, a in enumerate(axes):
        for k in a.keys:
            if k in seen:
                raise _err(file, f"axis {i + 1} (key '{k}'):",
                           f"the key is already set by axis {seen[k] + 1}")
            seen[k] = i
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise _err(file, "axes", f"need distinct names, got {names!r}")


def n_runs(spec: SweepSpec) -> int:
    return math.prod(len(a.values) for a in spec.axes) * len(spec.seeds)


def point_overrides(spec: SweepSpec, point: tuple) -> tuple[str, ...]:
    """The --set strings of one point of the grid: the fixed ones, then the axes'."""
    return spec.fixed + tuple(f"{k}={a.setting(v)}"
                              for a, v in zip(spec.axes, point) for k in a.keys)


def run_id(overrides: tuple[str, ...], seed: int) -> str:
    """12 hex digits of the SHA-1 of what the run flies: its overrides and its seed."""
    text = json.dumps({"set": list(overrides), "seed": seed}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def points(spec: SweepSpec) -> list[tuple]:
    """The grid of the axes' values, the first axis slowest."""
    return list(itertools.product(*(a.values for a in spec.axes)))


def expand(spec: SweepSpec) -> list[RunSpec]:
    """Every run of the sweep: each point of the grid with each seed."""
    out = []
    for point in points(spec):
        ov = point_overrides(spec, point)
        for seed in spec.seeds:
            out.append(RunSpec(len(out), run_id(ov, seed), seed, point, ov))
    return out
