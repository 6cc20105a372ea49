"""The TOML reading shared by every configuration file: :class:`ConfigError`, the
validating table reader :class:`_Table`, file reading (:func:`read_toml`, public) and
``--set`` overrides.

Every key is required; an unknown, missing, mistyped or out-of-range key raises
:class:`ConfigError`, whose message names the file and the key. Nothing here reads a
default with ``.get``: the defaults live in the files under ``configs/``.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

CONFIG_DIR = Path(__file__).resolve().parent.parent.parent / "configs"


class ConfigError(ValueError):
    """A configuration file or override is invalid; the message names file and key."""


class _Table:
    """A TOML table being validated: every read key is checked and remembered."""

    def __init__(self, data: Any, file: str, where: str):
        if not isinstance(data, dict):
            raise ConfigError(f"{file}: [{where}] must be a table")
        self.data, self.file, self.where, self.seen = data, file, where, set()

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.file}: key '{self._key(key)}' {msg}")

    def _get(self, key: str) -> Any:
        self.seen.add(key)
        if key not in self.data:
            raise self._err(key, "is missing")
        return self.data[key]

    def num(self, key: str, lo: float = -math.inf, hi: float = math.inf,
            lo_open: bool = False) -> float:
        v = self._get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self._err(key, f"must be a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v) or v < lo or v > hi or (lo_open and v == lo):
            lo_s = f"({lo}" if lo_open else f"[{lo}"
            raise self._err(key, f"= {v} is out of range {lo_s}, {hi}]")
        return v

    def integer(self, key: str, lo: int, hi: int) -> int:
        v = self._get(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self._err(key, f"must be an integer, got {type(v).__name__} {v!r}")
        if v < lo or v > hi:
            raise self._err(key, f"= {v} is out of range [{lo}, {hi}]")
        return v

    def boolean(self, key: str, default: bool | None = None) -> bool:
        if default is not None and key not in self.data:
            self.seen.add(key)
            return default
        v = self._get(key)
        if not isinstance(v, bool):
            raise self._err(key, f"must be true or false, got {v!r}")
        return v

    def string(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        v = self._get(key)
        if not isinstance(v, str):
            raise self._err(key, f"must be a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise self._err(key, f"= {v!r} is not one of {', '.join(choices)}")
        return v

    def vec(self, key: str, n: int, lo: float = -math.inf, hi: float = math.inf,
            lo_open: bool = False) -> tuple[float, ...]:
        v = self._get(key)
        if not isinstance(v, list) or len(v) != n:
            raise self._err(key, f"must be a list of {n} numbers, got {v!r}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self._err(key, f"[{i}] must be a number, got {x!r}")
            x = float(x)
            if not math.isfinite(x) or x < lo or x > hi or (lo_open and x == lo):
                raise self._err(key, f"[{i}] = {x} is out of range [{lo}, {hi}]")
            out.append(x)
        return tuple(out)

    def table(self, key: str) -> "_Table":
        return _Table(self._get(key), self.file, self._key(key))

    def optional_table(self, key: str) -> "_Table | None":
        self.seen.add(key)
        if key not in self.data:
            return None
        return _Table(self.data[key], self.file, self._key(key))

    def list_of_tables(self, key: str) -> list["_Table"]:
        v = self._get(key)
        if not isinstance(v, list):
            raise self._err(key, "must be a list of tables")
        return [_Table(x, self.file, f"{self._key(key)}[{i}]") for i, x in enumerate(v)]

    def done(self) -> None:
        extra = sorted(set(self.data) - self.seen)
        if extra:
            known = [self._key(k) for k in sorted(self.seen)]
            raise ConfigError(f"{self.file}: unknown key '{self._key(extra[0])}'"
                              f"{_near(self._key(extra[0]), known)}")


def read_toml(path: Path) -> dict:
    """A TOML file as raw tables; a missing or invalid file raises ConfigError."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def _leaf_keys(node: dict, prefix: str = "") -> list[str]:
    """Every dotted key below ``node`` (tables into their keys)."""
    out = []
    for k, v in node.items():
        out += _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def _near(key: str, known: list[str]) -> str:
    """'; did you mean X?' for the nearest known keys (difflib), else ''."""
    import difflib
    near = difflib.get_close_matches(key, known, n=2, cutoff=0.8)
    return f"; did you mean {' or '.join(near)}?" if near else ""


def _override_keys(tables: dict[str, dict]) -> list[str]:
    """Every key an override can name, spelled as --set takes it."""
    out = []
    for root, t in tables.items():
        out += _leaf_keys(t, "" if root in ("scenario", "vehicle") else f"{root}.")
    return out


def _apply_overrides(tables: dict[str, dict], overrides: list[str]) -> None:
    """Apply ``KEY=VALUE`` overrides to the raw tables, in place.

    ``vehicle.mass_kg`` goes to the vehicle file, ``gains.observer.eps_rover`` and
    ``guidance.landing.rule`` to those files, anything else (``mocap.position_std_m``)
    to the scenario. VALUE is parsed as TOML (a bare word is a string)."""
    for ov in overrides:
        if "=" not in ov:
            raise ConfigError(f"--set {ov!r}: expected KEY=VALUE")
        key, text = (x.strip() for x in ov.split("=", 1))
        parts = key.split(".")
        root = parts[0] if parts[0] in ("vehicle", "gains", "guidance") else "scenario"
        if root == "vehicle":
            parts = ["vehicle", *parts[1:]]
        elif root != "scenario":
            parts = parts[1:]
        node = tables[root]
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                raise ConfigError(f"--set {ov!r}: unknown key '{key}'"
                                  f"{_near(key, _override_keys(tables))}")
            node = node[p]
        if not parts or parts[-1] not in node:
            raise ConfigError(f"--set {ov!r}: unknown key '{key}'"
                              f"{_near(key, _override_keys(tables))}")
        node[parts[-1]] = _parse_value(text)
