"""The pytest plugin `sitl` (gcs/pytest_plugin.py) as a user meets it, run by pytest's
own pytester in a fresh folder and a pytest process of its own: the plugin comes from the
installed entry point (pytest11), as in a user's repository. The first tests start
nothing (options, marker, bad input); the marked ones fly real stacks."""
import json
import re
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]


def _run(pytester, *args, timeout=600):
    return pytester.runpytest_subprocess("-p", "no:cacheprovider", *args, timeout=timeout)


def test_the_plugin_is_registered_by_the_installed_package(pytester):
    r = _run(pytester, "--help")
    out = r.stdout.str()
    for opt in ("--sitl-speed", "--sitl-keep-runs", "--sitl-runs", "--sitl-seed",
                "--sitl-scope"):
        assert opt in out, out
    r = _run(pytester, "--markers")
    assert "@pytest.mark.sitl(seed=1, scenario=None" in r.stdout.str()
    r = _run(pytester, "--fixtures")
    assert re.search(r"^sitl\b", r.stdout.str(), re.M), r.stdout.str()


def test_bad_marker_and_scenario_fail_before_anything_starts(pytester):
    pytester.makepyfile(test_bad="""
        import pytest

        @pytest.mark.sitl(3)
        def test_positional(sitl):
            pass

        @pytest.mark.sitl(scope="session")
        def test_scope(sitl):
            pass

        @pytest.mark.sitl(scenario="no_such_world")
        def test_scenario(sitl):
            pass
    """)
    r = _run(pytester, "-q")
    r.assert_outcomes(errors=3)
    out = r.stdout.str()
    assert "takes keywords only" in out
    assert "sitl scope 'session'" in out
    assert "no_such_world: no such file, nor a shipped scenario" in out
    assert "experiment_like" in out            # the names it knows
    assert not list(Path(pytester.path).glob("runs/sitl-pytest/*/vehicle.log")), \
        "a process was started for bad input"


PASSING_AND_FAILING = """
    import pytest

    def test_lands_on_the_rover(sitl):
        sitl.rover_path("figure8", speed_mps=0.3)
        sitl.takeoff(1.5)
        sitl.goto(0.5, 0.5, -1.5)
        td = sitl.land_on_rover()
        assert td.horizontal_m < 0.05, td.text

    def test_expects_a_landing(sitl):
        sitl.takeoff(1.5)
        sitl.check_landed_on_rover(within_m=0.05)
"""


@pytest.mark.processes
def test_a_landing_passes_and_a_failing_check_reports_its_reason_and_run_folder(pytester):
    pytester.makepyfile(test_flights=PASSING_AND_FAILING)
    r = _run(pytester, "-q", "--sitl-speed", "max")
    out = r.stdout.str()
    r.assert_outcomes(passed=1, failed=1)
    assert "CheckFailed: no touchdown on the rover (supervisor: idle)" in out, out
    runs = Path(pytester.path) / "runs" / "sitl-pytest"
    failed = runs / "test_flights.py-test_expects_a_landing"
    assert re.search(r"-+ sitl: run folder -+\n" + re.escape(str(failed)), out), out
    assert "sitl: the vehicle's last messages (STATUSTEXT)" in out
    assert "sysid 1: mode AUTO.LOITER: takeoff complete" in out       # the vehicle's words
    assert "hovering at 1.50 m" in out                                 # gcs's
    assert (failed / "vehicle.log").is_file(), "the failed test's run folder is kept"
    assert not (runs / "test_flights.py-test_lands_on_the_rover").exists(), \
        "a passed test's run folder is removed without --sitl-keep-runs"


@pytest.mark.processes
def test_module_scope_shares_one_stack_and_keep_runs_keeps_it(pytester):
    pytester.makepyfile(test_shared="""
        import json
        import pytest

        pytestmark = pytest.mark.sitl(seed=2, scope="module")

        def test_first(sitl):
            sitl.takeoff(1.0)

        def test_second_sees_the_first_ones_hover(sitl):
            t = sitl.telemetry()
            assert t.armed and t.altitude_m > 0.9, t
            print("RUN", json.dumps(str(sitl.run_dir)))
    """)
    r = _run(pytester, "-q", "-s", "--sitl-keep-runs")
    r.assert_outcomes(passed=2)
    run = Path(json.loads(re.search(r"RUN (\".*\")$", r.stdout.str(), re.M).group(1)))
    assert run.name.endswith("-module-0") and (run / "vehicle.log").is_file()
    assert len(list(run.parent.iterdir())) == 1, "one stack for the module"
