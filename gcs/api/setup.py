"""gcs.api's helpers: the options of ``gcs up``, shipped files by name, checked
numbers, and gcs's printed lines caught in a list."""
from __future__ import annotations

import argparse
import contextlib
import math
import os
from pathlib import Path

from gcs.common import BadInput, Output


def shipped(name: str | os.PathLike, kind: str) -> Path:
    """A file, or the name of one this package ships (configs/KIND/NAME.toml:
    ``scenario="experiment_like"``, ``run_mission("land_on_rover")``); BadInput if neither."""
    from sitl_vehicle.config import CONFIG_DIR
    p = Path(name)
    if p.is_file():
        return p.resolve()
    ours = CONFIG_DIR / kind / (p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if len(p.parts) == 1 and ours.is_file():
        return ours
    known = sorted(f.stem for f in (CONFIG_DIR / kind).glob("*.toml"))
    raise BadInput(f"{name}: no such file, nor a shipped {kind[:-1]} ({', '.join(known)})")


def up_args(**kw) -> argparse.Namespace:
    """What ``gcs up`` parses, with its defaults, for bring_up."""
    args = dict(instance=0, port_offset=0, out=[], signing_key=None, run_dir=None,
                secure=False, speed=math.inf, realtime=False, lockstep_timeout=20.0,
                scenario=None, drone_config=None, rover_config=None, rover_mode="AUTO",
                set_drone=[], set_rover=[], set_bridge=[], seed=None, tlog_max_mb=0.0,
                session=None)
    unknown = set(kw) - set(args)
    if unknown:
        raise BadInput(f"unknown option(s) {sorted(unknown)}")
    args.update(kw)
    return argparse.Namespace(**args)


def speed_of(speed) -> float:
    from sitl_vehicle.sync import parse_speed
    try:
        return parse_speed(str(speed))
    except ValueError:
        raise BadInput(f"speed {speed!r}: a factor in [0.05, 50] or 'max'") from None


def number(name: str, v, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or \
            (positive and v <= 0):
        raise BadInput(f"{name} = {v!r}: {'a positive' if positive else 'a finite'} number")
    return float(v)


def stop(session: dict, path: Path | None) -> None:
    from gcs.stack.session import stop_session
    with Transcript():
        stop_session(session)
    if path is not None:
        with contextlib.suppress(OSError):
            path.unlink()


class Transcript:
    """say() into a list while inside (the module-level calls: up, attach, stop)."""

    def __init__(self):
        self.lines: list[str] = []

    def __enter__(self):
        self.prev, Output.sink = Output.sink, self.lines.append
        return self

    def __exit__(self, *exc):
        Output.sink = self.prev
