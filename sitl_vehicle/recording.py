"""Recording a flight core's inputs and outputs, and feeding them to another core:
the proof that the lockstep runner and the drone process fly the same code (both
recordings replay bit for bit in a fresh core, tests/lockstep/test_replay.py). A file of
pickles: a header with the CoreSetup, then (k, name, args) for every input method
called before tick k, and (k, 'out', w_des) for every tick."""
from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from sitl_vehicle.core.flight_core import CoreSetup, FlightCore


class Recorder:
    """Every input of a flight core, with the tick it came before, and every output:
    a pickle stream (a header with the CoreSetup, then (k, name, args) and
    (k, 'out', w_des) records), so the same inputs can be fed to another core."""

    def __init__(self, path: str | Path, setup: CoreSetup):
        self.f = open(path, "wb")
        pickle.dump(("setup", setup), self.f)

    def input(self, k: int, name: str, args: tuple) -> None:
        pickle.dump((k, name, tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else a
                                    for a in args)), self.f)

    def output(self, k: int, w_des: np.ndarray) -> None:
        pickle.dump((k, "out", w_des.copy()), self.f)

    def close(self) -> None:
        self.f.close()


def read_recording(path: str | Path) -> tuple[CoreSetup, list]:
    records = []
    with open(path, "rb") as f:
        _, setup = pickle.load(f)
        while True:
            try:
                records.append(pickle.load(f))
            except EOFError:
                break
    return setup, records


def replay(core: FlightCore, records: list) -> tuple[np.ndarray, np.ndarray]:
    """Feed recorded inputs to ``core``: (the recorded rotor commands, the core's),
    each (n_ticks, 6)."""
    recorded, ours = [], []
    for k, name, args in records:
        if name == "out":
            recorded.append(args)
            continue
        out = getattr(core, name)(*args)
        if name == "step":
            ours.append(np.array(out, copy=True))
    n = min(len(recorded), len(ours))
    return np.array(recorded[:n]), np.array(ours[:n])
