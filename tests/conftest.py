import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SCENARIOS = ROOT / "configs" / "scenarios"


def pytest_terminal_summary(terminalreporter):
    """The fault report (tests/test_faults.py): what each injected fault did."""
    try:
        from faultlib import REPORT
    except ImportError:
        return
    if REPORT:
        terminalreporter.section("fault report (tests/test_faults.py)")
        for row in REPORT:
            terminalreporter.write_line(row.line())
