"""Multi-process test harness: free loopback ports, processes that log to their own
files, readiness from their READY lines, teardown by terminate, wait, kill."""
from __future__ import annotations

import contextlib
import math
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")     # before mavutil: MAVLink 2 framing
from pymavlink import mavutil  # noqa: E402,F401
from pymavlink.dialects.v20 import common as _MAV  # noqa: E402

from gcs.protocol.link import GcsLink  # noqa: E402
from gcs.protocol.ports import free_offset  # noqa: E402,F401  (the tests' port plans)

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def free_port(kind=socket.SOCK_DGRAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def free_ports(n: int) -> list[int]:
    """n distinct ports free for both UDP and TCP."""
    out: list[int] = []
    while len(out) < n:
        p = free_port(socket.SOCK_STREAM)
        try:
            u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            u.bind(("127.0.0.1", p))
            u.close()
        except OSError:
            continue
        if p not in out:
            out.append(p)
    return out


def run_gcs(session: Path | None, *args, timeout=240, input=None):
    """``gcs [--session S] ARGS`` as a user runs it; the CompletedProcess."""
    pre = ["--session", str(session)] if session is not None else []
    return subprocess.run([PY, "-m", "gcs.cli", *pre, *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, input=input)


def wait_for(pred, timeout: float, what: str):
    """pred()'s first true value within ``timeout`` s (wall), else an AssertionError."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def mavsdk_autopilot(port: int, sysid: int = 1, timeout: float = 15.0):
    """(Mavsdk, System) for the autopilot ``sysid`` heard on udpin ``port``: gcs.api's
    (gcs/api/clients.py), which a user's tests use too."""
    from gcs.api.clients import mavsdk_autopilot as on_url
    return on_url(f"udpin://127.0.0.1:{port}", sysid, timeout)


@contextlib.contextmanager
def gcs_system(tmp: Path, *extra: str, speed: str = "2", flight_log: bool = False):
    """A system started with `gcs up` as a user starts it (its own port block), yielded
    as its session file; `gcs down` and the logs printed at the end. Without
    ``flight_log`` it is started with ``--no-mcap``: the flight-log process, a tenth of a
    system's CPU, is run where a test reads its flight.mcap (tests/flightlog,
    test_ros2_mocap.py, test_gcs.py's walk through the commands)."""
    session = tmp / "session.json"
    r = run_gcs(session, "up", "--speed", speed, "--port-offset", str(free_offset()),
                "--run-dir", str(tmp / "run"), *([] if flight_log else ["--no-mcap"]),
                *extra)
    assert r.returncode == 0, r.stdout + r.stderr
    try:
        yield session
    finally:
        if session.exists():
            run_gcs(session, "down")
        for log in (tmp / "run").glob("*.log"):
            print(f"--- {log.name}\n{log.read_text()[-3000:]}")


@contextlib.contextmanager
def running_stack(tmp: Path, speed: float = 1.0):
    """A drone, a rover and a bridge (the harness's own ports), stopped at the end; the
    logs printed when starting or the test failed."""
    st = Stack(tmp, speed=speed)
    try:
        st.start_drone()
        st.start_rover()
        st.start_bridge()
        yield st
    except BaseException:
        print(st.logs())
        raise
    finally:
        st.stop()


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    log: Path

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


@dataclass
class Stack:
    tmp: Path
    speed: float = 1.0
    procs: list[Proc] = field(default_factory=list)
    ports: dict = field(default_factory=dict)
    ns: str = "sitl"
    drone_id: int = 1
    rover_id: int = 2
    realtime: bool = False        # wall-clock mode for all three (no lockstep)
    secure: dict | None = None    # gcs/stack/secure.py prepare(): tls/ endpoints, role configs

    def __post_init__(self):
        (gcs, gcs_l, api, api_l, bridge, z_drone, z_rover, r_gcs_l, r_api_l,
         z_bridge) = free_ports(10)
        self.ports = dict(gcs=gcs, gcs_local=gcs_l, api=api, api_local=api_l, bridge=bridge,
                          z_drone=z_drone, z_rover=z_rover, rover_gcs_local=r_gcs_l,
                          rover_api_local=r_api_l, z_bridge=z_bridge)

    def clock_args(self) -> list[str]:
        return ["--realtime"] if self.realtime else []

    def ep(self, key: str) -> str:
        """A zenoh endpoint of the stack: tls/ when secured."""
        return f"{'tls' if self.secure else 'tcp'}/127.0.0.1:{self.ports[key]}"

    def zcfg(self, role: str) -> list[str]:
        if not self.secure:
            return []
        import json
        return ["--set", f"zenoh.config={json.dumps(self.secure['configs'][role])}"]

    def drone_args(self, extra=()) -> list[str]:
        p = self.ports
        return ["--speed", str(self.speed), *self.clock_args(), "--log-dir", str(self.tmp / "run"),
                "--set", f"identity.system_id={self.drone_id}",
                "--set", f"identity.namespace={self.ns}",
                "--set", f"mavlink.gcs_port={p['gcs']}",
                "--set", f"mavlink.gcs_local_port={p['gcs_local']}",
                "--set", f"mavlink.api_port={p['api']}",
                "--set", f"mavlink.api_local_port={p['api_local']}",
                "--set", f"mavlink.bridge_port={p['bridge']}",
                "--set", f'zenoh.listen=["{self.ep("z_drone")}"]', *self.zcfg("drone"),
                *extra]

    def rover_args(self, extra=()) -> list[str]:
        p = self.ports
        return ["rover", "--speed", str(self.speed), *self.clock_args(), "--log-dir",
                str(self.tmp / "run"),
                "--set", f"identity.system_id={self.rover_id}",
                "--set", f"identity.namespace={self.ns}",
                "--set", f"mavlink.gcs_port={p['gcs']}",
                "--set", f"mavlink.gcs_local_port={p['rover_gcs_local']}",
                "--set", f"mavlink.api_port={p['api']}",
                "--set", f"mavlink.api_local_port={p['rover_api_local']}",
                "--set", f'zenoh.listen=["{self.ep("z_rover")}"]', *self.zcfg("rover"),
                *extra]

    def bridge_args(self, extra=()) -> list[str]:
        p = self.ports
        return ["--vehicle-port", str(p["bridge"]), "--gcs-port", str(p["gcs"]),
                "--namespace", self.ns, "--set", f"identity.system_id={self.drone_id}",
                "--set", f"identity.rover_id={self.rover_id}",
                "--connect", self.ep("z_drone"), "--connect", self.ep("z_rover"),
                "--listen", self.ep("z_bridge"), *self.zcfg("bridge"), *self.clock_args(),
                *extra]

    def start(self, name: str, argv: list[str], ready: str = "READY",
              timeout: float = 90.0) -> Proc:
        log = self.tmp / f"{name}.log"
        f = open(log, "w")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        popen = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
        proc = Proc(name, popen, log)
        self.procs.append(proc)
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if ready in proc.text():
                return proc
            if popen.poll() is not None:
                raise RuntimeError(f"{name} exited ({popen.returncode}):\n{proc.text()}")
            time.sleep(0.05)
        raise TimeoutError(f"{name} not ready within {timeout} s:\n{proc.text()}")

    def start_drone(self, extra=(), name="drone") -> Proc:
        return self.start(name, [PY, "-m", "sitl_vehicle.cli", *self.drone_args(extra)])

    def start_rover(self, extra=(), name="rover") -> Proc:
        return self.start(name, [PY, "-m", "sitl_vehicle.cli", *self.rover_args(extra)])

    def start_bridge(self, extra=(), name="bridge") -> Proc:
        return self.start(name, [PY, "-m", "bridge.main", *self.bridge_args(extra)])

    def zenoh(self):
        """A zenoh peer of the test, connected to the vehicles' endpoints."""
        from sitl_vehicle.zenoh_io import open_session
        return open_session((), tuple(self.ep(k) for k in ("z_drone", "z_rover", "z_bridge")),
                            config=self.secure["configs"]["gcs"] if self.secure else None)

    def request(self, zs, payload: dict, timeout: float = 5.0) -> dict:
        from sitl_vehicle.zenoh_io import query_json
        r = query_json(zs, f"{self.ns}/landing/request", payload, timeout)
        if r is None:
            raise TimeoutError("no reply from the landing supervisor")
        return r

    def stop(self) -> None:
        for p in reversed(self.procs):
            if p.popen.poll() is None:
                p.popen.terminate()
        for p in reversed(self.procs):
            try:
                p.popen.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait(timeout=5)

    def logs(self) -> str:
        return "\n".join(f"----- {p.name} (rc={p.popen.poll()}) -----\n{p.text()[-6000:]}"
                         for p in self.procs)


class Gcs(GcsLink):
    """The product's ground-station link, on the stack's GCS port."""

    def __init__(self, stack: Stack, sysid: int = 255):
        super().__init__(stack.ports["gcs"], sysid, stack.speed)


NAN = math.nan


HOME_ALT = 488.0       # the home altitude of the vehicle's default origin (AMSL, m)


def takeoff(g: "Gcs", alt=1.5, speed=1.0, tol=0.05):
    """Wait for the pre-arm checks, arm, take off to ``alt`` and wait for the hover."""
    assert g.wait(lambda m: True, 10, types=("HEARTBEAT",)) is not None
    # wait until the vehicle has motion capture (pre-arm check bit healthy)
    ok = g.wait(lambda m: m.onboard_control_sensors_health & _MAV.MAV_SYS_STATUS_PREARM_CHECK,
                15, types=("SYS_STATUS",))
    assert ok is not None, g.texts
    assert g.command(400, 1) == _MAV.MAV_RESULT_ACCEPTED, g.texts
    assert g.command(22, 0, 0, 0, NAN, NAN, NAN, HOME_ALT + alt) == _MAV.MAV_RESULT_ACCEPTED
    hov = g.wait(lambda m: abs(m.z + alt) < tol and abs(m.vz) < tol, 30 / speed)
    assert hov is not None, g.texts
