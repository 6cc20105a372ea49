"""The gcs command line without processes: global options before and after the
subcommand, help on every subcommand and option, exit 2 for bad input, 141 for a
closed stdout, the progress line, stale fields and the plain watch lines, the takeoff
that disarms again when refused (against a scripted link), mode and rate names."""
import argparse
import io
import json
from types import SimpleNamespace

import pytest

from gcs import cli
from gcs.commands.actions import do_takeoff
from gcs.common import EXIT_BAD_INPUT, EXIT_PIPE, CliError, Progress
from gcs.protocol.link import M
from gcs.commands.mode_rate import INTERVAL_STOP_US, drone_mode, interval_us, message_id
from gcs.stack.session import DEFAULT_SESSION, session_path
from gcs.commands.status import rover_mode_name, stale_fields
from gcs.commands.view import LiveView, format_status
from sitl_vehicle.core.modes import FlightMode, MavResult


# ---------------------------------------------------------------------- global options
@pytest.mark.parametrize("argv", [
    ["--session", "S", "--sysid", "2", "--instance", "3", "--connect", "tcp:h:1",
     "param", "get", "X"],
    ["param", "get", "X", "--session", "S", "--sysid", "2", "--instance", "3",
     "--connect", "tcp:h:1"],
    ["param", "--sysid", "2", "--session", "S", "get", "X", "--instance", "3",
     "--connect", "tcp:h:1"],
    ["--sysid", "9", "--session", "T", "param", "get", "X", "--sysid", "2", "--session", "S",
     "--instance", "3", "--connect", "tcp:h:1"],
])
def test_global_options_before_or_after_the_subcommand(argv):
    a = cli.build_parser().parse_args(argv)
    assert (a.session, a.sysid, a.instance, a.connect, a.name) == ("S", 2, 3, "tcp:h:1", "X")


def test_global_defaults_survive_a_subcommand_that_does_not_repeat_them():
    a = cli.build_parser().parse_args(["--sysid", "2", "--session", "S", "status"])
    assert (a.session, a.sysid, a.instance, a.connect) == ("S", 2, 0, None)
    a = cli.build_parser().parse_args(["watch"])
    assert a.session is None and a.sysid is None and a.instance == 0
    assert session_path(a) == DEFAULT_SESSION
    a = cli.build_parser().parse_args(["watch", "--instance", "3"])
    assert session_path(a) == DEFAULT_SESSION.with_name("session-3.json")


def _parsers(p, path=()):
    """Every (path, parser) below ``p``, subcommands of subcommands too."""
    yield path, p
    for act in p._actions:
        if isinstance(act, argparse._SubParsersAction):
            for name, sp in act.choices.items():
                yield from _parsers(sp, path + (name,))


def test_every_subcommand_and_option_has_help_and_an_example():
    parsers = list(_parsers(cli.build_parser()))
    assert len(parsers) > 25
    for path, p in parsers[1:]:
        assert p.description and p.epilog.startswith("example:\n  gcs "), path
        for act in p._actions:
            assert act.help, (path, act.dest)
        for opt in ("--session", "--sysid", "--instance", "--connect"):
            assert opt in p._option_string_actions, (path, opt)
    names = {path[0] for path, _ in parsers[1:]}
    assert {"mode", "rate", "watch", "status", "takeoff", "up", "down"} <= names


@pytest.mark.parametrize("argv", [
    ["takeoff", "--alt", "x"], ["takeoff", "--alt", "-1"], ["goto", "1", "a", "2"],
    ["param", "set", "X", "abc"], ["watch", "--duration", "0"], ["--sysid", "two", "arm"],
    ["rover", "path", "figure8", "--speed", "-1"], ["nope"], ["mode"],
])
def test_a_bad_command_line_exits_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == EXIT_BAD_INPUT
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize("argv, text", [
    (["mode", "FLY_AWAY"], "AUTO.LOITER"), (["rate", "NO_SUCH_MSG", "5"], "no MAVLink"),
    (["rate", "ATTITUDE", "-5"], ">= 0"), (["rate", "ATTITUDE", "fast"], "not a number"),
])
def test_a_value_gcs_judges_bad_itself_exits_2_before_any_link(argv, text, tmp_path, capsys):
    rc = cli.main(["--session", str(tmp_path / "none.json"), *argv])
    err = capsys.readouterr().err
    assert rc == EXIT_BAD_INPUT and text in err and "gcs up" not in err


def test_no_session_is_a_refusal_exit_1(tmp_path, capsys):
    assert cli.main(["--session", str(tmp_path / "none.json"), "mode", "hold"]) == 1
    assert "gcs up" in capsys.readouterr().err


def test_a_closed_stdout_ends_quietly_with_141(monkeypatch, capsys):
    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")
    monkeypatch.setattr(cli, "cmd_down", closed)
    monkeypatch.setattr(cli.os, "dup2", lambda a, b: None)   # keep pytest's stdout
    assert cli.main(["down"]) == EXIT_PIPE == 141


# ---------------------------------------------------------------------- mode and rate
def test_mode_names_as_mavproxy_and_qgc_spell_them():
    assert drone_mode("hold") is drone_mode("AUTO.LOITER") is FlightMode.AUTO_LOITER
    assert drone_mode("auto.land") is drone_mode("LAND") is FlightMode.AUTO_LAND
    assert drone_mode("Rtl") is FlightMode.AUTO_RTL and drone_mode("POSCTL") is FlightMode.POSCTL
    assert drone_mode("mission") is FlightMode.AUTO_MISSION
    assert drone_mode("OFFBOARD") is FlightMode.OFFBOARD and drone_mode("FLY") is None


def test_rate_message_names_and_intervals():
    assert message_id("attitude") == (30, "ATTITUDE") and message_id("32")[1] == \
        "LOCAL_POSITION_NED"
    assert interval_us("0") == INTERVAL_STOP_US and interval_us("default") == 0
    assert interval_us("4") == pytest.approx(250000)


# ---------------------------------------------------------------------- presentation
class FakeTty(io.StringIO):
    def isatty(self):
        return True


def test_progress_updates_one_line_in_place_on_a_terminal():
    t = FakeTty()
    p = Progress(t)
    for i in range(5):
        p.update(f"waiting for vehicle ({i} s)")
    p.update("short")
    p.done("vehicle ready")
    out = t.getvalue()
    assert out.count("\n") == 1 and out.endswith("vehicle ready\n")
    assert out.count("\r") == 8 and "short" in out


def test_progress_into_a_pipe_prints_few_plain_lines():
    s = io.StringIO()
    p = Progress(s, every=60)
    for i in range(23):
        p.update(f"waiting for vehicle ({i} s)")
    p.done("ready")
    assert s.getvalue() == "waiting for vehicle (0 s)\nready\n"


def test_stale_fields_carry_their_age():
    fields = {"mode": ("AUTO.LOITER", "HEARTBEAT"), "position_ned_m": ([0, 0, 0], "LP"),
              "distance_to_rover_m": (1.0, ("LP", "rover LP")), "sig_rho": (0, "ehgo x")}
    heard = {"HEARTBEAT": 100.0, "LP": 99.5, "rover LP": 96.0}
    assert stale_fields(fields, heard, 100.2) == {"distance_to_rover_m": 4.2, "sig_rho": None}


def test_rover_modes_by_the_rovers_own_names():
    assert rover_mode_name(4 << 16 | 4 << 24) == "AUTO"
    assert rover_mode_name(4 << 16 | 3 << 24) == "HOLD" and rover_mode_name(1 << 16) == "MANUAL"


SNAP = {"time": 1e9, "mode": "AUTO.LOITER", "armed": True, "landed_state": "in air",
        "position_ned_m": [0.1, 0.2, -1.5], "rover_mode": "AUTO",
        "rover_position_ned_m": [1, 2, -0.3], "stale_s": {"rover_position_ned_m": 3.25},
        "last_messages": ["takeoff complete"]}


def test_watch_into_a_pipe_is_one_plain_line_per_update():
    s = io.StringIO()
    v = LiveView(json_lines=False, live=True, stream=s)
    v.show(SNAP)
    v.show(SNAP)
    v.close()
    lines = s.getvalue().splitlines()
    assert len(lines) == 2 and "\x1b" not in s.getvalue()
    assert "AUTO.LOITER" in lines[0] and "(stale 3.2 s)" in lines[0] and "AUTO" in lines[0]


def test_watch_json_is_one_object_a_line_and_status_a_block():
    s = io.StringIO()
    LiveView(json_lines=True, live=True, stream=s).show(SNAP)
    assert json.loads(s.getvalue())["stale_s"] == {"rover_position_ned_m": 3.25}
    text = format_status(SNAP)
    assert "position   [0.1, 0.2, -1.5] m NED" in text and "  > takeoff complete" in text
    assert "[1, 2, -0.3] m NED (stale 3.2 s)  v ?  mode AUTO" in text


def test_watch_on_a_terminal_is_drawn_by_rich_in_place():
    t = FakeTty()
    v = LiveView(json_lines=False, live=True, stream=t)
    v.show(SNAP)
    v.show(dict(SNAP, mode="AUTO.LAND"))
    v.close()
    out = t.getvalue()
    assert "AUTO.LAND" in out and "stale 3.2 s" in out
    assert "\x1b[2J" not in out          # no clearing of the screen: no flicker


# ---------------------------------------------------------------------- takeoff
class ScriptedLink:
    """The parts of GcsLink that do_takeoff uses, with the vehicle's answers scripted."""

    def __init__(self, takeoff_result, ceiling_z=-30.0):
        self.sent: list[tuple] = []
        self.texts: list[str] = []
        self.reason = ""
        self.takeoff_result = takeoff_result
        self.vehicle_ms = {1: (1000, 0.0)}
        self.t = 1.0
        self.m = SimpleNamespace(mav=SimpleNamespace(param_request_read_send=lambda *a: None))
        self.ceiling_z = ceiling_z
        self.last = {}

    def vehicle_s(self, sysid=1):
        self.t += 0.5
        return self.t

    def recv(self, types, timeout, sysid=1, cond=None):
        if "SYS_STATUS" in types:
            return SimpleNamespace(onboard_control_sensors_health=M.MAV_SYS_STATUS_PREARM_CHECK,
                                   get_type=lambda: "SYS_STATUS")
        if "PARAM_VALUE" in types:
            return SimpleNamespace(param_id="GF_Z_MIN", param_value=self.ceiling_z,
                                   param_type=M.MAV_PARAM_TYPE_REAL32,
                                   get_type=lambda: "PARAM_VALUE")
        return None

    def latest(self, typ, sysid=1, timeout=3.0):
        return {"LOCAL_POSITION_NED": SimpleNamespace(z=0.0, vz=0.0),
                "HEARTBEAT": SimpleNamespace(base_mode=0)}.get(typ)

    def command(self, cmd, *params, sysid=1, timeout=5.0):
        self.sent.append((cmd, params[:1]))
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            self.reason = "takeoff refused: height 0.10 m out of [0.2, 100]"
            return self.takeoff_result
        return MavResult.ACCEPTED


ARM, DISARM = (M.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), (M.MAV_CMD_COMPONENT_ARM_DISARM, (0,))


def test_a_refused_takeoff_disarms_what_gcs_armed():
    g = ScriptedLink(MavResult.DENIED)
    with pytest.raises(CliError, match="refused to take off.*out of .0.2, 100.*disarmed it "
                                       "again"):
        do_takeoff({}, g, 1, alt=0.1)
    assert g.sent == [ARM, (M.MAV_CMD_NAV_TAKEOFF, (0,)), DISARM]


@pytest.mark.parametrize("alt, text", [(200, "at most 100 m"), (40, "above the geofence")])
def test_a_takeoff_gcs_can_judge_is_refused_before_arming(alt, text):
    g = ScriptedLink(MavResult.ACCEPTED)
    with pytest.raises(CliError, match=f"before arming: .*{text}"):
        do_takeoff({}, g, 1, alt=alt)
    assert g.sent == []


def test_an_accepted_takeoff_stays_armed(capsys):
    g = ScriptedLink(MavResult.ACCEPTED)
    assert do_takeoff({}, g, 1, alt=1.5, wait=False) == 0
    assert g.sent == [ARM, (M.MAV_CMD_NAV_TAKEOFF, (0,))]
    assert "take off to 1.50 m: accepted" in capsys.readouterr().out


def test_what_was_heard_before_the_watch_began_is_not_stale():
    """gcs status/watch find the vehicle first (its HEARTBEAT is read then): the live
    view must not call that field stale, never heard, until the next heartbeat."""
    from gcs.commands.status import Watcher
    hb = M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    hb._header = SimpleNamespace(srcSystem=1, srcComponent=1)
    g = SimpleNamespace(_note=lambda msg: None, last={(1, "HEARTBEAT"): hb})
    w = Watcher({"connect": "udpin:127.0.0.1:1", "rover_id": 2}, g, 1)
    assert "HEARTBEAT" in w.heard


# ---------------------------------------------------------------------- start-up cost
LOADED = """
import sys
sys.argv = ["gcs"] + sys.argv[1:]
from gcs import cli
code = cli.main(sys.argv[1:])
print(sorted(m for m in ("numba", "mavsdk", "matplotlib", "pymavlink.dialects.v20.all",
                         "llvmlite") if m in sys.modules), code)
"""


@pytest.mark.parametrize("argv", [["status"], ["param", "get", "X"], ["mode", "HOLD"],
                                  ["rover", "path", "circle"], ["failure", "mocap", "off"]])
def test_a_short_command_loads_no_compiler_client_library_or_plotting(argv, tmp_path):
    """Every gcs command is a process of its own, and a script or a test runs hundreds:
    one that only talks MAVLink loads neither numba (the vehicle's compiler), MAVSDK,
    matplotlib nor every MAVLink dialect (mavutil's default), which took most of its
    second of CPU before (gcs/cli.py _lazy)."""
    import os
    import subprocess
    import sys
    from conftest import ROOT
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK_DIALECT"}   # a user's shell
    r = subprocess.run([sys.executable, "-c", LOADED, "--session", str(tmp_path / "none.json"),
                        *argv], cwd=ROOT, capture_output=True, text=True, timeout=60, env=env)
    assert r.stdout.strip().splitlines()[-1] == "[] 1", r.stdout + r.stderr
    assert "gcs up" in r.stderr                      # no system: the refusal, exit 1


def test_the_bridge_loads_no_compiler():
    """The bridge runs the landing logic (sitl_vehicle/core/landing.py), not the
    compiled reference filters beside it in guidance.py."""
    import subprocess
    import sys
    from conftest import ROOT
    r = subprocess.run([sys.executable, "-c", "import sys, bridge.main; "
                        "print('numba' in sys.modules)"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.stdout.strip() == "False", r.stdout + r.stderr


def test_main_leaves_the_caller_s_sigterm_handler_as_it_was(tmp_path):
    """gcs takes SIGTERM as Ctrl-C while a command runs (exit 143, what it started
    stopped: tests/processes/test_gcs.py), and gives the caller's handler back: main()
    runs in-process in tests and scripts."""
    import signal
    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(["--session", str(tmp_path / "none.json"), "status"]) == 1
    assert signal.getsignal(signal.SIGTERM) is before
