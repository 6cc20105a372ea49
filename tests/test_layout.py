"""The house rules the architecture section of the README states, checked on the
source: no import circles (lazy imports inside functions count), the flight core
imports nothing of the edges, config is a leaf, gcs and bridge never import a process
(sitl_vehicle.processes: protocol lives in mavlink/), no private (underscore) name is
imported from another package, no source file is over 600 lines, and gcs/ is layered
by purpose."""
import ast
from pathlib import Path

from conftest import ROOT

PACKAGES = ("sitl_vehicle", "bridge", "gcs")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            rel = f.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _imports(name: str, f: Path, known: set[str]) -> set[str]:
    tree = ast.parse(f.read_text())
    pkg = name if f.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            raise AssertionError(f"{f}: __import__ hides an import")
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rsplit(".", 1)[0] if "." in t else ""
            if t and t != name:
                found.add(t)
    return found


def _graph():
    mods = _modules()
    return {m: _imports(m, f, set(mods)) for m, f in mods.items()}


def test_no_import_circles():
    g = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(g[m]):
            # a package's __init__ re-exporting its own submodules is no circle
            if n.startswith(m + ".") or m.startswith(n + "."):
                continue
            if state.get(n) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)


def test_flight_core_and_config_import_nothing_of_the_edges():
    g = _graph()
    edges = ("sitl_vehicle.mavlink", "sitl_vehicle.processes", "sitl_vehicle.world",
             "sitl_vehicle.lockstep", "sitl_vehicle.zenoh_io", "sitl_vehicle.codecs",
             "sitl_vehicle.recording", "bridge", "gcs")
    for m, deps in g.items():
        if m.startswith("sitl_vehicle.core"):
            bad = [d for d in deps if d.startswith(edges)]
            assert not bad, f"{m} imports {bad}"
        if m.startswith("sitl_vehicle.config"):
            bad = [d for d in deps if not d.startswith("sitl_vehicle.config")]
            assert not bad, f"{m} (config is a leaf) imports {bad}"
    # and the core has no clock, socket, environment or file system
    for f in (ROOT / "sitl_vehicle" / "core").glob("*.py"):
        tree = ast.parse(f.read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree)
                 if isinstance(n, (ast.Import, ast.ImportFrom))
                 for a in (n.names if isinstance(n, ast.Import) else [ast.alias(n.module or "")])}
        assert not names & {"time", "socket", "select", "os", "zenoh", "pymavlink",
                            "pickle", "pathlib"}, f"{f.name}: {names}"


def test_no_source_file_over_600_lines():
    long = [(str(f.relative_to(ROOT)), n) for f in _modules().values()
            if (n := len(f.read_text().splitlines())) > 600]
    assert not long, long


def test_gcs_and_bridge_never_import_a_process():
    g = _graph()
    for m, deps in g.items():
        if m.split(".")[0] in ("gcs", "bridge"):
            bad = [d for d in deps if d.startswith("sitl_vehicle.processes")]
            assert not bad, f"{m} imports {bad} (take protocol from sitl_vehicle.mavlink)"


def _package(name: str, f: Path) -> str:
    return name if f.name == "__init__.py" else name.rsplit(".", 1)[0]


def test_no_private_name_imported_across_packages():
    """``from a.b import _x`` only inside the package a.b belongs to (config's modules
    share their table reader; bridge/main.py asks config's public loaders)."""
    mods = _modules()
    known = set(mods)
    bad = []
    for name, f in mods.items():
        pkg = _package(name, f)
        for node in ast.walk(ast.parse(f.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            if base not in known:
                continue
            src_pkg = _package(base, mods[base])
            for a in node.names:
                private = a.name.startswith("_") and not a.name.startswith("__")
                if private and src_pkg != pkg:
                    bad.append(f"{name} imports {base}.{a.name}")
    assert not bad, bad


def test_gcs_layers_import_only_downwards():
    """gcs/ by purpose, each layer importing only the layers below it: files (plan,
    parameter and mission-file formats: text in, values out) < protocol (the MAVLink
    link, its router, the mission protocol, the port plan) < stack (gcs up/down, the
    secured mode, the zenoh side) < commands (one module per command family) < api (the
    Python API over the commands) < pytest_plugin (the `sitl` fixture over the API) <
    cli; gcs.common (errors, output) is shared by all."""
    order = ["gcs.files", "gcs.protocol", "gcs.stack", "gcs.commands", "gcs.api",
             "gcs.pytest_plugin", "gcs.cli"]
    top = {m for m in _modules() if m.startswith("gcs.") and m.count(".") == 1}
    assert top <= {"gcs.cli", "gcs.common", *order}, f"gcs/ top level: {sorted(top)}"

    def layer(m):
        return next((i for i, p in enumerate(order) if m == p or m.startswith(p + ".")), None)

    for m, deps in _graph().items():
        lm = layer(m)
        if lm is None:
            continue
        bad = [d for d in deps if (ld := layer(d)) is not None and ld > lm]
        assert not bad, f"{m} imports {bad} from a layer above it"


# tests/<dir>/ holds the tests of one package; a file is named after a module (or a
# subpackage, or the package itself) of it, or of sitl_vehicle's top level, or is one
# of these named groups of scenarios (tests/processes/ holds only groups: the system
# over real processes)
TEST_DIRS = {"core": "sitl_vehicle/core", "world": "sitl_vehicle/world",
             "mavlink": "sitl_vehicle/mavlink", "lockstep": "sitl_vehicle/lockstep",
             "sweep": "sitl_vehicle/sweep", "config": "sitl_vehicle/config",
             "flightlog": "sitl_vehicle/flightlog",
             "gcs": "gcs", "bridge": "bridge", "processes": None}
GROUPS = {
    "processes/test_api.py": "gcs.api on the real stack, through the sitl fixture",
    "bridge/test_bridge_stall.py": "the relay and the supervisor after a stall of the bridge",
    "gcs/test_gcs_walk.py": "a new user's walk through gcs, the parts without processes",
    "lockstep/test_replay.py": "recordings of both runners replayed (sitl_vehicle/recording.py)",
    "lockstep/test_reproduce.py": "bench/reproduce.py, one seed of one row",
    "lockstep/test_scenarios.py": "seeded scenarios: metrics and exit reasons",
    "lockstep/test_soak.py": "memory and logs bounded on a long flight",
    "processes/test_clients.py": "MAVProxy and other third-party clients on the link",
    "processes/test_faults.py": "injected faults and the fault report",
    "processes/test_fuzz.py": "random and mutated frames while hovering",
    "processes/test_gcs.py": "the gcs command line against a running system",
    "processes/test_gcs_commands.py": "gcs's flight commands, modes and rates",
    "processes/test_gcs_link.py": "the link process: clients, transports, link loss",
    "processes/test_gcs_walk_processes.py": "a new user's walk, the parts with processes",
    "processes/test_lockstep.py": "the processes in lockstep: determinism under load",
    "processes/test_mavsdk_mission.py": "MAVSDK's Mission plugin",
    "processes/test_offboard_clients.py": "offboard control from pymavlink, MAVProxy, MAVSDK",
    "processes/test_secured_stack.py": "gcs up --secure: TLS, access control, signing",
    "processes/test_signing.py": "MAVLink 2 signing on the vehicle",
    "processes/test_priority.py": "the wall-clock processes' scheduling priority",
    "processes/test_sitl_vehicle_cli.py": "the sitl-vehicle command line",
    "processes/test_stall.py": "stalled processes on the wall clock",
    "processes/test_sweep_processes.py": "sweeps on a pool and on Dask",
    "processes/test_toolbox.py": "missions, fences and parameter files on one stack",
    "processes/test_vehicle_mavlink.py": "the real-time vehicle over pymavlink",
    "processes/test_vehicle_mavsdk.py": "the vehicle flown by MAVSDK",
    "processes/test_vehicle_more.py": "the rover's modes, other motion-capture messages",
    "processes/test_ros2_mocap.py": "the whole system on ROS 2 poses, Foxglove live, MCAP",
}


def test_every_test_file_maps_to_a_module_or_a_group():
    tests = ROOT / "tests"
    top = {f.stem for f in (ROOT / "sitl_vehicle").glob("*.py")}
    bad = []
    for f in sorted(tests.rglob("test_*.py")):
        rel = f.relative_to(tests).as_posix()
        if f.parent == tests:
            ok = f.stem[5:] in {"layout"}              # the house rules themselves
        elif rel in GROUPS:
            ok = True
        else:
            pkg = TEST_DIRS.get(f.parent.name)
            name = f.stem[5:]
            ok = pkg is not None and (
                name == Path(pkg).name or name in top
                or any(p.stem == name for p in (ROOT / pkg).rglob("*.py"))
                or any(p.is_dir() and p.name == name for p in (ROOT / pkg).rglob("*")))
        if not ok:
            bad.append(rel)
    assert not bad, f"test files named after no module and in no group: {bad}"
    stale = [g for g in GROUPS if not (tests / g).exists()]
    assert not stale, f"groups without a file: {stale}"
