import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SCENARIOS = ROOT / "configs" / "scenarios"
# pymavlink's mavutil puts MAVLINK_DIALECT=all in the environment when it finds none, and
# every process a test starts would load every dialect: the common one, as gcs uses
os.environ.setdefault("MAVLINK_DIALECT", "common")


# a test's weight when the suite is ordered for pytest-xdist: the longest first, so that
# no worker starts a minute-long system test while the others have run out of work
WEIGHT = {"processes": 30.0, "slow": 10.0}


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``./run test`` runs ``-n 3 --dist loadgroup``): the tests of
    a module that share a module-scoped fixture (one system started for all of them)
    run on one worker, in order (an xdist_group per module); and the modules are put
    heaviest first (stable: a module's tests stay together and in order, so no
    module-scoped fixture is set up twice on one worker)."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    weight: dict[str, float] = {}
    for it in items:
        mod = it.nodeid.split("::")[0]
        w = max((WEIGHT.get(m.name, 0.0) for m in it.iter_markers()), default=0.0)
        weight[mod] = weight.get(mod, 0.0) + max(w, 0.1)
        if any(fd.scope == "module" for defs in it._fixtureinfo.name2fixturedefs.values()
               for fd in defs):
            it.add_marker(pytest.mark.xdist_group(mod))
    items.sort(key=lambda it: -weight[it.nodeid.split("::")[0]])


def pytest_sessionfinish(session):
    """An xdist worker hands its rows of the fault report to the controller."""
    out = getattr(session.config, "workeroutput", None)
    faultlib = sys.modules.get("faultlib")
    if out is not None and faultlib is not None:
        out["fault_report"] = [row.line() for row in faultlib.REPORT]


FAULT_LINES: list[str] = []      # the workers' rows (pytest_testnodedown)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    FAULT_LINES.extend(getattr(node, "workeroutput", {}).get("fault_report", []))


def _item_order(line: str):
    """A row's place: by the issue item it starts with (its number; stable within one)."""
    head = line.split(maxsplit=1)[0] if line.strip() else ""
    return int(head) if head.isdigit() else 10 ** 6


def pytest_terminal_summary(terminalreporter):
    """The fault report (tests/processes/test_faults.py): what each injected fault did."""
    faultlib = sys.modules.get("faultlib")
    lines = FAULT_LINES + ([row.line() for row in faultlib.REPORT] if faultlib else [])
    if lines:
        terminalreporter.section("fault report (tests/processes/test_faults.py)")
        for line in sorted(lines, key=_item_order):   # workers finish in any order
            terminalreporter.write_line(line)


@pytest.fixture()
def make_stack(tmp_path):
    """Start a vehicle (and a rover and a bridge) as real processes in ``tmp_path``;
    stopped afterwards, with their logs printed when one exited badly."""
    from harness import Stack
    stacks = []

    def make(speed=1.0, rover=True, bridge=True, drone_extra=(), rover_extra=()):
        st = Stack(tmp_path, speed=speed)
        stacks.append(st)
        st.start_drone(drone_extra)
        if rover:
            st.start_rover(rover_extra)
        if bridge:
            st.start_bridge()
        return st

    yield make
    for st in stacks:
        st.stop()
        if any(p.popen.returncode not in (0, -15, None) for p in st.procs):
            print(st.logs())
