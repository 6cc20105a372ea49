import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SCENARIOS = ROOT / "configs" / "scenarios"


def pytest_terminal_summary(terminalreporter):
    """The fault report (tests/processes/test_faults.py): what each injected fault did."""
    try:
        from faultlib import REPORT
    except ImportError:
        return
    if REPORT:
        terminalreporter.section("fault report (tests/processes/test_faults.py)")
        for row in REPORT:
            terminalreporter.write_line(row.line())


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
