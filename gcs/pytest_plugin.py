"""The pytest plugin ``sitl`` (registered by installing the package: the ``pytest11``
entry point in pyproject.toml): a seeded SITL stack for each test as the ``sitl``
fixture, a gcs.api.Session.

    def test_lands_on_the_rover(sitl):
        sitl.rover_path("figure8", speed_mps=0.3)
        sitl.takeoff(1.5)
        assert sitl.land_on_rover().horizontal_m < 0.05

    @pytest.mark.sitl(seed=3, scenario="experiment_like", scope="module")
    def test_other(sitl): ...

The marker (on a test, a class or a module's ``pytestmark``) chooses the stack:
``seed`` (default --sitl-seed, 1; None: not seeded), ``scenario`` (a file, relative
to the test's folder, or the name of a shipped one), ``speed``, ``scope`` ("function":
a stack of its own for each test, the default; "module": one stack shared by the
module's tests with the same marker), and any other option of ``Session.up``
(``rover_mode="HOLD"``, ``set_drone=["mocap.latency_ms=20"]``). Each stack runs on a
free block of ports of its own, so tests may run in parallel processes (pytest-xdist).

Options: ``--sitl-speed`` (vehicle time over wall time, default max: the lockstep makes
the flight the same at any speed), ``--sitl-keep-runs`` (keep every run folder; by
default only those of failed tests stay), ``--sitl-runs DIR`` (where run folders go,
default ``<rootdir>/runs/sitl-pytest``), ``--sitl-seed N``, ``--sitl-scope``. A failed
test's report has three more sections: the run folder, the vehicle's last STATUSTEXT
messages and what gcs said."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

SESSION = pytest.StashKey[object]()          # the item's gcs.api.Session
RUN_DIR = pytest.StashKey[Path]()            # its run folder (set before the start)
REPORTS = pytest.StashKey[dict]()            # the item's reports by phase
MARK_KEYS = ("seed", "scenario", "speed", "scope")


def pytest_addoption(parser) -> None:
    g = parser.getgroup("sitl", "ehgo-sitl: a seeded SITL stack for each test (the sitl "
                                "fixture)")
    g.addoption("--sitl-speed", default="max", metavar="N|max",
                help="vehicle time over wall time for the stacks (default max)")
    g.addoption("--sitl-keep-runs", action="store_true",
                help="keep the run folders of passed tests too (failed tests' always stay)")
    g.addoption("--sitl-runs", default=None, metavar="DIR",
                help="where the run folders go (default <rootdir>/runs/sitl-pytest)")
    g.addoption("--sitl-seed", type=int, default=1, metavar="N",
                help="the seed of a stack whose marker names none (default 1)")
    g.addoption("--sitl-scope", choices=("function", "module"), default="function",
                help="a stack for each test (default) or one for each module")


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers", "sitl(seed=1, scenario=None, speed=None, scope='function', **up_options): "
        "the stack of the sitl fixture (gcs.api.Session.up's options)")


def _options(request) -> dict:
    """The marker's options (the closest marker wins) over the command line's."""
    cfg = request.config
    opts = {"seed": cfg.getoption("--sitl-seed"), "scenario": None,
            "speed": cfg.getoption("--sitl-speed"), "scope": cfg.getoption("--sitl-scope")}
    marks = list(request.node.iter_markers("sitl"))
    for mark in reversed(marks):                 # the farthest first, the closest last
        if mark.args:
            raise pytest.UsageError(f"{request.node.nodeid}: @pytest.mark.sitl takes "
                                    "keywords only (seed=..., scenario=...)")
        opts.update(mark.kwargs)
    if opts["scope"] not in ("function", "module"):
        raise pytest.UsageError(f"{request.node.nodeid}: sitl scope {opts['scope']!r}: "
                                "'function' or 'module'")
    sc = opts["scenario"]
    if sc is not None and not Path(sc).is_absolute():
        here = Path(request.node.path).parent / sc
        opts["scenario"] = str(here) if here.is_file() else sc
    return opts


def _runs_root(config) -> Path:
    d = config.getoption("--sitl-runs")
    return Path(d).resolve() if d else config.rootpath / "runs" / "sitl-pytest"


def _folder(config, name: str) -> Path:
    d = _runs_root(config) / re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-")[:150]
    if d.exists():
        shutil.rmtree(d, ignore_errors=True)      # a run folder is this run's alone
    return d


def _start(opts: dict, run_dir: Path):
    from gcs.api import Session
    up = {k: v for k, v in opts.items() if k != "scope"}
    return Session.up(run_dir=run_dir, **up)


def _passed(item) -> bool:
    reps = item.stash.get(REPORTS, {})
    return all(r.passed or r.skipped for r in reps.values()) and "call" in reps


class _Pool:
    """The module-scoped stacks, one per set of options; closed at the module's end,
    their folders removed when every test that used them passed."""

    def __init__(self, config, module: str):
        self.config, self.module = config, module
        self.stacks: dict = {}           # options: [Session, run folder, all passed]

    def get(self, opts: dict, item):
        key = repr(sorted(opts.items()))
        if key not in self.stacks:
            run = _folder(self.config, f"{self.module}-module-{len(self.stacks)}")
            item.stash[RUN_DIR] = run
            self.stacks[key] = [_start(opts, run), run, True]
        return self.stacks[key]

    def close(self) -> None:
        keep = self.config.getoption("--sitl-keep-runs")
        for s, run, ok in self.stacks.values():
            s.close()
            if ok and not keep:
                shutil.rmtree(run, ignore_errors=True)


@pytest.fixture(scope="module")
def _sitl_pool(request):
    pool = _Pool(request.config, request.node.nodeid)
    yield pool
    pool.close()


@pytest.fixture
def sitl(request):
    """A gcs.api.Session on a stack of its own (``@pytest.mark.sitl(...)`` chooses it),
    torn down after the test; its run folder is kept when the test failed."""
    opts = _options(request)
    item = request.node
    if opts["scope"] == "module":
        entry = request.getfixturevalue("_sitl_pool").get(opts, item)
        item.stash[SESSION], item.stash[RUN_DIR] = entry[0], entry[1]
        yield entry[0]
        entry[2] = entry[2] and _passed(item)
        return
    run = _folder(request.config, item.nodeid)
    item.stash[RUN_DIR] = run
    s = _start(opts, run)
    item.stash[SESSION] = s
    try:
        yield s
    finally:
        s.close()
        if _passed(item) and not request.config.getoption("--sitl-keep-runs"):
            shutil.rmtree(run, ignore_errors=True)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    rep = yield
    item.stash.setdefault(REPORTS, {})[rep.when] = rep
    run = item.stash.get(RUN_DIR, None)
    if run is None or not rep.failed or rep.when == "teardown":
        return rep
    rep.sections.append(("sitl: run folder", f"{run} (logs, tlogs and truth of the stack)"))
    s = item.stash.get(SESSION, None)
    if s is not None:
        msgs = s.messages(20)
        rep.sections.append(("sitl: the vehicle's last messages (STATUSTEXT)",
                             "\n".join(msgs) or "(none)"))
        rep.sections.append(("sitl: what gcs said", "\n".join(s.transcript[-30:]) or "(nothing)"))
    return rep
