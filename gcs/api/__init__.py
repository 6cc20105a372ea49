"""gcs.api: the ground station as a Python API, for scripted mission tests.

    from gcs.api import Session

    with Session.up(seed=1) as s:                  # link, vehicle, rover, bridge
        s.rover_path("figure8", speed_mps=0.3)
        s.takeoff(1.5)
        td = s.land_on_rover()
        assert td.horizontal_m < 0.05, td

``Session.up`` starts the processes as ``gcs up`` does (gcs.stack.session.bring_up, a
free block of ports of its own, the run folder named by ``run_dir``); a seeded session
(``seed=N``, the default 1) holds vehicle time in lockstep with this ground station
for the session's whole life, so the same seed and calls fly the same flight whatever
the machine's load. Every call is one of gcs's own functions (gcs.commands: what ``gcs
takeoff``, ``gcs mission run`` ... run), every wait is in vehicle time and bounded; what
gcs would print goes to ``Session.transcript``. A failure raises one type per kind, all
``SitlError``: ``Refused`` (the vehicle or the landing supervisor said no; ``.reason`` is
its own words), ``Timeout``, ``NotRunning``, ``BadInput`` (judged before anything was
sent), ``CheckFailed`` (a mission check or ``check_*`` that did not hold).
"""
from __future__ import annotations

import atexit
import contextlib
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from gcs.common import (BadInput, CheckFailed, CliError, NotRunning, Output, Refused,
                        SitlError, Timeout)
from gcs.api.results import Ack, Hover, MissionResult, Telemetry, Touchdown, Truth
from gcs.api.setup import Transcript, number, shipped, speed_of, stop, up_args

__all__ = ["Session", "SitlError", "Refused", "Timeout", "NotRunning", "BadInput",
           "CheckFailed", "Ack", "Hover", "MissionResult", "Telemetry", "Touchdown", "Truth"]

CONDITIONS = ("time_s", "altitude_above", "near", "hover", "landed", "disarmed", "mode")


@dataclass
class _State:
    session: dict
    session_file: Path | None
    owned: bool                          # started here: stopped by close()
    transcript: list[str] = field(default_factory=list)


class Session:
    """A running system and this ground station's link to it (a client of the session's
    link process). ``Session.up(...)`` starts one, ``Session.attach(FILE)`` drives one
    that ``gcs up`` started; both are context managers (``close()`` on exit)."""

    def __init__(self, session: dict, session_file: Path | None = None, owned: bool = False):
        from gcs.stack.session import link_for
        from gcs.stack.supervisor import TruthWatch
        self._st = _State(session, session_file, owned)
        self._g = None
        self._ls = None
        self._watch = None
        self._lock = threading.RLock()      # the link: one reader at a time
        self.closed = False
        try:
            with self._quiet():
                self._g = link_for(session, quiet=True)
                self.sysid = self._find(session["drone_id"], "vehicle")
                self._find(session["rover_id"], "rover")
                self._watch = TruthWatch(session)
                if self.seeded:
                    self._join()
                    self._until_ready()
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ life
    @classmethod
    def up(cls, seed: int | None = 1, scenario: str | os.PathLike | None = None,
           speed="max", run_dir: str | os.PathLike | None = None, **options) -> "Session":
        """Start a system (``gcs up --seed SEED --scenario FILE --speed SPEED``) on a free
        block of ports and connect to it. ``seed=None``: not seeded, vehicle time runs
        by itself (still in lockstep among the processes unless ``realtime=True``).
        Other options are ``gcs up``'s by their names: rover_mode, set_drone=[K=V, ...],
        set_rover, set_bridge, realtime, lockstep_timeout, drone_config, rover_config,
        signing_key, tlog_max_mb, instance, port_offset."""
        from gcs.protocol.ports import free_offset
        from gcs.stack.session import bring_up
        scenario = shipped(scenario, "scenarios") if scenario is not None else None
        run = Path(run_dir) if run_dir is not None else \
            Path("runs") / f"api-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        run.mkdir(parents=True, exist_ok=True)
        pick = "port_offset" not in options          # ours to choose (and choose again)
        for k in ("set_drone", "set_rover", "set_bridge", "out"):
            if k in options:
                options[k] = list(options[k])
        quiet = Transcript()
        for attempt in range(3):
            if pick:
                options["port_offset"] = free_offset()
            args = up_args(seed=seed, scenario=str(scenario) if scenario else None,
                           speed=speed_of(speed), run_dir=str(run),
                           session=str(run.resolve() / "session.json"), **options)
            try:
                with quiet:
                    path, session = bring_up(args)
                break
            except CliError as e:       # a port taken since free_offset looked (a
                if not pick or attempt == 2 or "in use" not in str(e):   # parallel start)
                    raise
        try:
            s = cls(session, path, owned=True)
        except BaseException:
            stop(session, path)
            raise
        s._st.transcript[:0] = quiet.lines
        _OPEN.append(s)
        return s

    @classmethod
    def attach(cls, session_file: str | os.PathLike) -> "Session":
        """The system a ``gcs up --session FILE`` started (not stopped by close())."""
        from gcs.stack.session import load_session, proc_alive
        path = Path(session_file)
        with Transcript():
            session = load_session(path)
        if session.get("procs") and not any(proc_alive(p) for p in session["procs"]):
            raise NotRunning(f"the system of {path} is gone (none of its processes runs)")
        return cls(session, path, owned=False)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Leave the lockstep, close the link, and stop the processes this Session
        started (SIGTERM, SIGKILL after 10 s); the run folder stays."""
        if self.closed:
            return
        self.closed = True
        if self in _OPEN:
            _OPEN.remove(self)
        from gcs.stack.supervisor import close_zenoh
        with self._quiet():
            for f in (self._leave, getattr(self._watch, "close", None),
                      getattr(self._g, "close", None)):
                if f is not None:
                    with contextlib.suppress(Exception):
                        f()
            if self._st.owned:
                stop(self._st.session, self._st.session_file)
            close_zenoh(self._st.session)

    # ------------------------------------------------------------------ what it is
    @property
    def run_dir(self) -> Path:
        """The run folder: the processes' logs, tlogs and truth."""
        return Path(self._st.session["run_dir"])

    @property
    def session_file(self) -> Path | None:
        """For the command line beside the test: ``gcs --session FILE status``."""
        return self._st.session_file

    @property
    def ports(self) -> dict:
        return dict(self._st.session["ports"])

    @property
    def seeded(self) -> bool:
        from gcs.stack.session import held
        return held(self._st.session)

    @property
    def mavsdk_url(self) -> str:
        """Where MAVSDK reaches the vehicle, as on PX4 SITL: its API link
        (``udpin://127.0.0.1:14540 + K``). In a seeded session use it inside
        ``with s.free_running():`` (vehicle time moves only while gcs reads)."""
        return f"udpin://127.0.0.1:{self._st.session['ports']['api']}"

    def mavsdk(self, timeout_s: float = 15.0):
        """``with s.mavsdk() as (mavsdk, system):`` MAVSDK 4.x on the vehicle
        (gcs/api/clients.py); in a seeded session inside ``free_running()``."""
        from gcs.api.clients import mavsdk_autopilot
        return mavsdk_autopilot(self.mavsdk_url, self.sysid, timeout_s)

    @property
    def transcript(self) -> list[str]:
        """What gcs printed for the calls so far (the command line's lines)."""
        return list(self._st.transcript)

    def messages(self, n: int = 20) -> list[str]:
        """The last ``n`` STATUSTEXT lines of the vehicle and the rover, oldest first,
        as 'sysid N: text'."""
        log = self._g.text_log if self._g is not None else []
        return [f"sysid {sid}: {text}" for _, sid, text in log[-n:]]

    def vehicle_time_s(self) -> float | None:
        return self._g.vehicle_s(self.sysid) if self._g is not None else None

    # ------------------------------------------------------------------ commands
    def arm(self) -> Ack:
        from gcs.commands.actions import do_arm
        return self._call("arm", do_arm, self._st.session, self._g, self.sysid, True)

    def disarm(self) -> Ack:
        from gcs.commands.actions import do_arm
        return self._call("disarm", do_arm, self._st.session, self._g, self.sysid, False)

    def takeoff(self, alt_m: float = 1.5, wait: bool = True) -> Hover | None:
        """Arm if needed, take off ``alt_m`` above where it stands and (``wait``) return
        once the climb has settled (``gcs takeoff``)."""
        from gcs.commands.actions import TAKEOFF_MAX_M, check_takeoff_height, takeoff
        if number("alt_m", alt_m, positive=True) > TAKEOFF_MAX_M:     # before the link
            check_takeoff_height(None, None, 0.0, alt_m)
        m = self._run(takeoff, self._st.session, self._g, self.sysid, alt_m, wait)
        return None if m is None else Hover(round(-m.z, 4), (m.x, m.y, m.z), m.vz,
                                            m.time_boot_ms / 1000.0)

    def goto(self, north_m: float, east_m: float, down_m: float, wait: bool = True,
             tol_m: float = 0.05, timeout_s: float = 60.0) -> Telemetry | None:
        """MAV_CMD_DO_REPOSITION to local NED (``gcs goto``); with ``wait`` until within
        ``tol_m``, returning the telemetry there."""
        from gcs.commands.actions import goto_and_wait
        target = tuple(number(n, v) for n, v in (("north_m", north_m), ("east_m", east_m),
                                                  ("down_m", down_m)))
        self._run(goto_and_wait, self._st.session, self._g, self.sysid, target, wait, tol_m,
                  timeout_s)
        return self.telemetry() if wait else None

    def track(self, offset_m: float = 1.0) -> Ack:
        """Follow the rover ``offset_m`` above it (DO_FOLLOW, ``gcs track``)."""
        from gcs.commands.actions import follow_rover
        return self._call("track", follow_rover, self._st.session, self._g, self.sysid,
                          number("offset_m", offset_m), f"track the rover {offset_m:.2f} m above")

    def hold(self) -> Ack:
        from gcs.commands.actions import hold
        return self._call("hold", hold, self._g, self.sysid)

    def rtl(self) -> Ack:
        from gcs.commands.actions import return_to_launch
        return self._call("rtl", return_to_launch, self._g, self.sysid, "return to launch")

    def land(self, wait: bool = True, timeout_s: float = 60.0) -> Ack:
        """Land where it is; with ``wait`` until on the ground."""
        from gcs.commands.actions import land_and_wait
        return self._call("land", land_and_wait, self._st.session, self._g, self.sysid, wait,
                          timeout_s)

    def land_on_rover(self, wait: bool = True, direct: bool = False,
                      timeout_s: float = 120.0) -> Touchdown | None:
        """Land on the moving rover through the bridge's landing supervisor (``direct``:
        the vehicle's own AUTO.PRECLAND); with ``wait`` until the touchdown, returning
        the touchdown error from the world's truth (TOUCHDOWN_DEFINITION)."""
        from gcs.commands.actions import land_on_rover
        self._st.session.pop("touchdown", None)
        self._run(land_on_rover, self._st.session, self._g, self.sysid, wait, direct, None,
                  timeout_s)
        td = self._st.session.get("touchdown")
        return Touchdown.of(td) if td else None

    def abort_landing(self) -> dict:
        """Ask the landing supervisor to abort (its answer: accepted, reason)."""
        from gcs.stack.supervisor import supervisor_request
        return self._run(supervisor_request, self._st.session, {"action": "abort"})

    def set_mode(self, name: str) -> Ack:
        """A PX4 mode by name or alias, any case (``gcs mode``): HOLD, POSCTL, ..."""
        from gcs.commands.actions import report_result
        from gcs.commands.mode_rate import drone_mode, mode_names
        mode = drone_mode(name)
        if mode is None:
            raise BadInput(f"unknown mode {name!r}; one of {mode_names()}")
        return self._call(f"mode {mode.px4_name}", lambda: report_result(
            self._g, self._g.set_flight_mode(mode, self.sysid), f"switch to {mode.px4_name}"))

    def get_param(self, name: str):
        """A parameter's value (int for INT32, else float); Refused for an unknown name."""
        from gcs.commands.params import get_one, value_of
        return value_of(self._run(get_one, self._g, self.sysid, name))

    def set_param(self, name: str, value):
        """Set a parameter in its own type; returns the value the vehicle echoed.
        Refused with the vehicle's reason ("out of range [0.2, 100]")."""
        from gcs.commands.params import set_one, value_of
        return value_of(self._run(set_one, self._g, self.sysid, name, value))

    def params(self) -> dict:
        from gcs.commands.params import fetch_all, value_of
        return {k: value_of(m) for k, m in self._run(fetch_all, self._g, self.sysid).items()}

    def rover_path(self, name: str = "figure8", speed_mps: float = 0.3,
                   size_m: float = 1.2) -> Ack:
        """The rover's scripted path (``gcs rover path``)."""
        from gcs.commands.rover import PATHS, set_path
        if name not in PATHS:
            raise BadInput(f"rover path {name!r}: one of {', '.join(PATHS)}")
        return self._call(f"rover path {name}", set_path, self._g, self._st.session["rover_id"],
                          name, speed_mps, size_m)

    def inject_failure(self, unit: str, kind: str, instance: int = 0,
                       duration_s: float | None = None, values=(), rover: bool = False) -> Ack:
        """MAV_CMD_INJECT_FAILURE (``gcs failure UNIT TYPE``; the vehicle needs
        SYS_FAILURE_EN = 1): unit mocap|vio|motor, kind off|stuck|garbage|wrong|slow|
        delayed|intermittent|ok."""
        from gcs.commands.actions import inject_failure
        return self._call(f"failure {unit} {kind}", inject_failure, self._g, self._st.session,
                          self.sysid, unit, kind, instance, duration_s, values, rover)

    # ------------------------------------------------------------------ missions
    def run_mission(self, path: str | os.PathLike, check: bool = True) -> MissionResult:
        """``gcs mission run FILE.toml``: the steps, then the checks. Returns the result
        (what ``--json`` prints); with ``check`` a failed check raises CheckFailed (with
        ``.result``) and a failed step its own error (with ``.result`` too)."""
        from gcs.commands.mission import in_lockstep, load_mission, mission_result
        path = shipped(path, "missions")
        m = load_mission(str(path))
        self._st.session.pop("touchdown", None)

        def fly():
            return mission_result(self._st.session, self._g, self.sysid, m, str(path))
        run = fly if self._ls is not None else \
            lambda: in_lockstep(self._st.session, self._g, fly)
        rc, result, err = self._run(run)
        res = MissionResult.of(result)
        if err is not None and check:
            err.result = res
            raise err
        return res

    def upload_mission(self, path: str | os.PathLike, start: bool = False) -> Ack:
        """``gcs mission upload FILE.plan|FILE.toml [--start]``."""
        from gcs.commands.mission import read_upload, upload_file
        with self._quiet():
            plan, m = read_upload(str(path))
        return self._call("mission upload", upload_file, self._g, self.sysid, str(path), plan,
                          m, start)

    def start_mission(self) -> Ack:
        from gcs.commands.mission_plan import start
        return self._call("mission start", start, self._g, self.sysid)

    def pause_mission(self) -> Ack:
        from gcs.commands.mission_plan import pause
        return self._call("mission pause", pause, self._g, self.sysid)

    def clear_mission(self) -> Ack:
        from gcs.protocol.mission_proto import MISSION, clear
        return self._call("mission clear", clear, self._g, self.sysid, MISSION)

    # ------------------------------------------------------------------ waits and truth
    def wait_until(self, condition=None, *, time_s: float | None = None,
                   altitude_above: float | None = None, near=None, tol_m: float = 0.1,
                   hover: bool = False, landed: bool = False, disarmed: bool = False,
                   mode: str | None = None, timeout_s: float = 60.0) -> float:
        """Wait in vehicle time until one condition holds: ``condition`` (a function of
        the Telemetry), or one of the mission file's: time_s, altitude_above (m),
        near=(n, e, d) within tol_m, hover, landed, disarmed, mode="AUTO.LOITER".
        Returns the vehicle time waited; Timeout after ``timeout_s`` (vehicle time)."""
        from gcs.commands.mission import wait_until
        given = {"time_s": time_s, "altitude_above": altitude_above, "near": near,
                 "hover": hover or None, "landed": landed or None,
                 "disarmed": disarmed or None, "mode": mode}
        given = {k: v for k, v in given.items() if v is not None}
        if len(given) + (condition is not None) != 1:
            raise BadInput(f"wait_until: give exactly one condition (a function, or one of "
                           f"{', '.join(CONDITIONS)}), got {sorted(given) or 'none'}")
        number("timeout_s", timeout_s, positive=True)
        if condition is not None:
            def cond():
                return bool(condition(self._snapshot()))
            cond.__name__ = getattr(condition, "__name__", "the condition")
            return self._run(wait_until, self._st.session, self._g, self.sysid, cond, {},
                             timeout_s)
        (k, v), = given.items()
        st = {"time_s": ("time", {"value": v}), "altitude_above": ("altitude_above",
                                                                    {"value": v}),
              "near": ("near", {"ned_m": list(v) if near is not None else None,
                                "tol_m": tol_m}),
              "hover": ("hover", {}), "landed": ("landed", {}), "disarmed": ("disarmed", {}),
              "mode": ("mode", {"value": v})}[k]
        if k in ("time_s", "altitude_above"):
            number(k, v)
        if k == "near" and (len(v) != 3 or not all(isinstance(x, (int, float)) for x in v)):
            raise BadInput(f"near={v!r}: (north, east, down) in m")
        return self._run(wait_until, self._st.session, self._g, self.sysid, st[0], st[1],
                         timeout_s)

    def fly(self, seconds: float) -> float:
        """Let ``seconds`` of vehicle time pass (reading telemetry meanwhile)."""
        return self.wait_until(time_s=seconds, timeout_s=seconds + 1.0)

    def telemetry(self) -> Telemetry:
        """A snapshot of the vehicle's and the rover's own telemetry, current to the
        last batch read (in the lockstep: this tick)."""
        self._run(self._g.drain, 0.05)
        with self._lock:
            return self._snapshot()

    def truth(self) -> Truth:
        """The world's truth of the drone and the rover (what the mission checks use:
        not the autopilot's estimate), from the vehicles' truth streams."""
        self._run(self._g.drain, 0.05)
        w = self._watch
        d, r = w.latest.get("drone"), w.latest.get("rover")
        return Truth.of(d, r, w.touchdown())

    def touchdown(self) -> Touchdown | None:
        """The last touchdown on the rover (the world's truth at the first contact)."""
        rel = self._watch.touchdown() if self._watch is not None else None
        return None if rel is None else Touchdown.of({"error_m": rel, "source": "truth"})

    def check_landed_on_rover(self, within_m: float = 0.05) -> Touchdown:
        """The mission check ``landed_on_rover_within_m``: CheckFailed unless the last
        touchdown on the rover is within ``within_m`` of the platform's centre."""
        td = self.touchdown()
        if td is None:
            raise CheckFailed(f"no touchdown on the rover (supervisor: "
                              f"{self.supervisor_phase()})")
        if td.horizontal_m > within_m:
            raise CheckFailed(f"touchdown {td.horizontal_m * 100:.3f} cm from the centre, "
                              f"over {within_m * 100:g} cm")
        return td

    def supervisor_phase(self) -> str:
        from gcs.stack.supervisor import supervisor_state
        return self._run(supervisor_state, self._st.session)["phase"]

    @contextlib.contextmanager
    def free_running(self):
        """Leave the lockstep for a while: vehicle time runs at the session's speed by
        itself, so another client (MAVSDK, MAVProxy) can fly it; seeded determinism holds
        only outside this block. Meanwhile a thread keeps reading the link (the calls
        still work; an unread socket would fill and drop the vehicle's first TICK when
        the block ends and this ground station joins again)."""
        self._check()
        was = self._ls is not None
        with self._lock:
            self._leave()
        stop = threading.Event()

        def read():
            while not stop.is_set():
                with self._lock:
                    with contextlib.suppress(Exception):
                        self._g.pump(0.02)
                time.sleep(0)
        reader = threading.Thread(target=read, name="gcs.api free_running", daemon=True)
        reader.start()
        try:
            yield self
        finally:
            stop.set()
            reader.join(timeout=5.0)
            if was and not self.closed:
                with self._lock:
                    self._join()

    # ------------------------------------------------------------------ inside
    def _join(self) -> None:
        from gcs.stack.supervisor import LockstepGcs
        self._ls = LockstepGcs(self._st.session, self._g)

    def _leave(self) -> None:
        ls, self._ls = self._ls, None
        if ls is not None:
            ls.close()

    def _until_ready(self, vehicle_s: float = 15.0) -> None:
        """What ``gcs up`` waits for before it returns, on a seeded session in vehicle
        time (the same tick every run): the vehicle has motion capture."""
        from gcs.protocol.link import M
        bit = M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if self._g.wait(lambda m: m.onboard_control_sensors_health & bit, vehicle_s,
                        ("SYS_STATUS",), self.sysid) is None:
            raise NotRunning(f"the vehicle has no motion capture after {vehicle_s:g} s of "
                             f"vehicle time (logs in {self.run_dir})")

    def _find(self, sysid: int, who: str) -> int:
        if self._g.recv(["HEARTBEAT"], 15, sysid) is None:
            raise NotRunning(f"no {who} (sysid {sysid}) heard on udp "
                             f"{self._st.session['ports'].get('gcs')} within 15 s")
        return sysid

    def _say(self, line: str) -> None:
        self._st.transcript.append(line)

    @contextlib.contextmanager
    def _quiet(self):
        prev, Output.sink = Output.sink, self._say
        try:
            yield
        finally:
            Output.sink = prev

    def _check(self) -> None:
        from gcs.stack.session import proc_alive
        if self.closed or self._g is None:
            raise NotRunning("the session is closed")
        procs = self._st.session.get("procs") or []
        dead = [p["name"] for p in procs if not proc_alive(p)]
        if dead:
            raise NotRunning(f"{', '.join(dead)} of the system in {self.run_dir} exited "
                             f"(see its log there)")

    def _run(self, fn, *a):
        self._check()
        with self._lock, self._quiet():
            try:
                return fn(*a)
            except CliError:
                raise
            except (OSError, ValueError) as e:
                raise SitlError(str(e)) from e

    def _call(self, what: str, fn, *a) -> Ack:
        n = len(self._g.texts) if self._g is not None else 0
        self._run(fn, *a)
        return Ack(what, tuple(self._g.texts[n:]), self.vehicle_time_s())

    def _snapshot(self) -> Telemetry:
        from gcs.commands.status import rover_fields, vehicle_fields
        s = self._st.session
        f = vehicle_fields(self._g.last, self.sysid)
        f.update(rover_fields(self._g.last, self.sysid, s["rover_id"]))
        return Telemetry.of({k: v[0] for k, v in f.items()}, self.vehicle_time_s())


_OPEN: list[Session] = []        # started here: stopped at the interpreter's exit at the latest


@atexit.register
def _close_all() -> None:
    for s in list(_OPEN):
        with contextlib.suppress(Exception):
            s.close()
