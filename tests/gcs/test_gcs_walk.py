"""Issue 25's ground-station walk, the parts without processes: run names, export
totals, hints that name the instance, suggestions, --json and exit codes."""
import json
import os
import time
from types import SimpleNamespace

import pytest

from gcs import cli
from gcs.common import CliError
from gcs.protocol.link import GcsLink, M
from gcs.files.paramfile import parse_param_file
from gcs.commands.params import get_one, set_one
from sitl_vehicle.mavlink.px4 import pack_int_param
from sitl_vehicle.mavlink.links import Tlog


def _tlog(path, kinds):
    """A tlog of one HEARTBEAT plus one message of each of ``kinds``."""
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    t = Tlog(path)
    msgs = [M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)]
    if "attitude" in kinds:
        msgs.append(M.MAVLink_attitude_message(10, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    if "sys_time" in kinds:
        msgs.append(M.MAVLink_system_time_message(0, 10))
    for m in msgs:
        t.write(m.pack(mav))
    t.close()


# ---------------------------------------------------------------------- item 7: logs
def test_a_run_is_found_by_its_name_without_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "runs" / "20261218-084649"
    run.mkdir(parents=True)
    _tlog(run / "gcs.tlog", ())
    assert cli.main(["log", "export", "20261218-084649", "--csv"]) == 0
    assert (run / "gcs_csv" / "HEARTBEAT.csv").exists()
    assert cli.main(["log", "plot", "20261299-000000"]) == 1
    assert "gcs log list" in capsys.readouterr().err


def test_export_counts_each_file_on_its_own(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "runs" / "r1"
    run.mkdir(parents=True)
    _tlog(run / "a.tlog", ("attitude", "sys_time"))       # 3 types
    _tlog(run / "b.tlog", ())                             # 1 type
    assert cli.main(["log", "export", "runs/r1", "--csv"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("exported a.tlog") and out[0].endswith("(3 message types)")
    assert out[1].startswith("exported b.tlog") and out[1].endswith("(1 message type)")


def test_mavproxy_leftovers_are_ignored():
    from conftest import ROOT
    lines = (ROOT / ".gitignore").read_text().split()
    assert {"mav.tlog", "mav.tlog.raw", "mav.parm"} <= set(lines)


# ---------------------------------------------------------------------- item 3: hints
def _session_of_the_dead(path, run_dir):
    """A session file whose processes are gone (pid 2**22 + 1 is past pid_max)."""
    path.write_text(json.dumps({"procs": [{"name": "vehicle", "pid": 2 ** 22 + 1,
                                           "start": None, "log": "x"}],
                                "run_dir": str(run_dir), "ports": {}}))


def test_hints_name_the_instance_and_the_session(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for argv in (["status"], ["arm"], ["watch", "--duration", "1"], ["param", "get", "X"]):
        assert cli.main(["--instance", "7", *argv]) == 1
        assert "start one with 'gcs up --instance 7'" in capsys.readouterr().err, argv
    s = tmp_path / "s.json"
    assert cli.main(["arm", "--session", str(s)]) == 1
    assert f"'gcs up --session {s}'" in capsys.readouterr().err
    (tmp_path / "runs" / ".gcs").mkdir(parents=True)
    _session_of_the_dead(tmp_path / "runs" / ".gcs" / "session-7.json", tmp_path)
    assert cli.main(["status", "--instance", "7"]) == 1
    err = capsys.readouterr().err
    assert "is gone" in err and "'gcs down --instance 7' clears it" in err, err


def test_a_second_up_names_the_instance(tmp_path, monkeypatch, capsys):
    from gcs.stack import session as gs
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(gs, "proc_alive", lambda p: True)
    (tmp_path / "runs" / ".gcs").mkdir(parents=True)
    _session_of_the_dead(tmp_path / "runs" / ".gcs" / "session-7.json", tmp_path)
    assert cli.main(["up", "--instance", "7"]) == 1
    assert "'gcs down --instance 7' first" in capsys.readouterr().err


@pytest.mark.parametrize("overrides, near", [
    (["--set-drone", "mocap.latncy_ms=5"], "did you mean mocap.latency_ms?"),
    (["--set-rover", "rover.max_sped_mps=1"], "did you mean rover.max_speed_mps?"),
])
def test_an_unknown_config_key_gets_the_nearest_names_before_anything_starts(
        overrides, near, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["up", "--instance", "8", "--run-dir", str(tmp_path / "run"),
                     *overrides]) == 2
    err = capsys.readouterr().err
    assert "unknown key" in err and near in err, err
    assert not (tmp_path / "run").exists()              # nothing was started


def test_config_files_and_set_suggest_the_nearest_key():
    from sitl_vehicle.config import CONFIG_DIR, ConfigError, load_drone_sitl
    with pytest.raises(ConfigError, match=r"did you mean mocap\.latency_ms\?"):
        load_drone_sitl(CONFIG_DIR / "sitl" / "drone.toml", ["mocap.latncy_ms=5"])
    with pytest.raises(ConfigError, match=r"unknown key 'zzz'$"):
        load_drone_sitl(CONFIG_DIR / "sitl" / "drone.toml", ["zzz=5"])


class QueueLink(GcsLink):
    """A GcsLink whose vehicle is a queue of messages: each send of a kind queues the
    scripted answer, read through GcsLink's own pump, _note and STATUSTEXT reassembly."""

    def __init__(self, answers):
        self.__dict__.update(texts=[], text_log=[], _chunks={}, vehicle_ms={}, last={},
                             lockstep=False, clock_sysid=1, ticks=0, _last_hb=0.0,
                             speed=1.0)
        self.queue, self.answers, self.sent = [], answers, []
        self.parser = M.MAVLink(None, srcSystem=1, srcComponent=1)
        sender = self

        class Mav:
            def __getattr__(self, name):
                def send(*a):
                    sender.sent.append((name, a))
                    for m in sender.answers.get((name, a[2] if len(a) > 2 else None), []):
                        sender.queue.append(m)
                return send
        self.m = SimpleNamespace(mav=Mav())

    def heartbeat(self):
        self._last_hb = time.monotonic()

    def pump(self, timeout=0.1):
        if not self.queue:
            time.sleep(min(timeout, 0.01))
            return None
        buf = self.queue.pop(0).pack(self.parser)
        msg = M.MAVLink(None).parse_buffer(buf)[0]
        self._note(msg)
        return msg


def _value(name, v, typ=M.MAV_PARAM_TYPE_REAL32):
    return M.MAVLink_param_value_message(name.encode(), v, typ, 60, 0)


def _error(name):
    return M.MAVLink_param_error_message(255, 0, name.encode(), -1,
                                         M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)


def test_a_refused_set_prints_the_vehicles_whole_reason():
    """The reason is 63 characters: two STATUSTEXT chunks. Only the first was waited
    for, so gcs printed 'out of range' without the range."""
    from sitl_vehicle.mavlink.statustext import statustext_messages
    reason = "param set refused: MIS_TAKEOFF_ALT: 1000.0 out of range [0.2, 100]"
    g = QueueLink({("param_set_send", b"MIS_TAKEOFF_ALT"): [
        _error("MIS_TAKEOFF_ALT"), *statustext_messages(reason, "warning", 4),
        _value("MIS_TAKEOFF_ALT", 2.5)]})
    with pytest.raises(CliError) as e:
        set_one(g, 1, "MIS_TAKEOFF_ALT", "1000", cur=_value("MIS_TAKEOFF_ALT", 2.5))
    assert str(e.value) == ("the vehicle refused MIS_TAKEOFF_ALT = 1000: MIS_TAKEOFF_ALT: "
                            "1000.0 out of range [0.2, 100]")


def test_an_unknown_parameter_gets_the_nearest_names():
    g = QueueLink({("param_request_read_send", b"MIS_TAKEOF_ALT"): [
        M.MAVLink_param_error_message(255, 0, b"MIS_TAKEOF_ALT", -1,
                                      M.MAV_PARAM_ERROR_DOES_NOT_EXIST)]})
    with pytest.raises(CliError, match=r"no parameter MIS_TAKEOF_ALT; did you mean "
                                       r"MIS_TAKEOFF_ALT\?$"):
        get_one(g, 1, "mis_takeof_alt")


def test_param_load_says_which_parameters_changed(tmp_path, capsys):
    from gcs.commands import params as gp
    f = tmp_path / "p.txt"
    f.write_text("LND_DWELL\t0.7\nLND_RADIUS\t0.04\nGF_ACTION\t3\n")
    now = {"LND_DWELL": _value("LND_DWELL", 0.2), "LND_RADIUS": _value("LND_RADIUS", 0.04),
           "GF_ACTION": _value("GF_ACTION", pack_int_param(2), M.MAV_PARAM_TYPE_INT32)}
    for m in now.values():
        m.param_count = 3
    g = QueueLink({("param_request_list_send", None): list(now.values()),
                   ("param_set_send", b"LND_DWELL"): [_value("LND_DWELL", 0.7)],
                   ("param_set_send", b"GF_ACTION"): [
                       _value("GF_ACTION", pack_int_param(3), M.MAV_PARAM_TYPE_INT32)]})
    args = SimpleNamespace(file=str(f), rows=parse_param_file(f.read_text(), str(f)))
    assert gp._load(g, 1, args) == 0
    out = capsys.readouterr().out
    assert "3 parameters from" in out and ": 2 changed" in out
    assert "\n  LND_DWELL 0.2 -> 0.7\n  GF_ACTION 2 -> 3\n" in out, out


# ---------------------------------------------------------------------- item 4: --json, exits
def _last_json(out: str) -> dict:
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert lines, "nothing on stdout"
    objs = [ln for ln in lines if ln.startswith("{")]
    assert len(objs) == 1 and lines[-1] == objs[0], out      # exactly one, and last
    return json.loads(objs[0])


@pytest.mark.parametrize("text, what", [('[[step]]\ndo = "fly_to_moon"\n', "'do' must be"),
                                        ("[[step]\n", "not valid TOML"), (None, "not found")])
def test_a_bad_mission_file_with_json_ends_in_one_json_object(text, what, tmp_path, capsys):
    f = tmp_path / "bad.toml"
    if text is not None:
        f.write_text(text)
    rc = cli.main(["--session", str(tmp_path / "none.json"), "mission", "run", str(f),
                   "--json"])
    out = _last_json(capsys.readouterr().out)
    assert rc == 2 and out["exit_code"] == 2 and what in out["error"], out


def test_json_errors_of_status_and_of_the_command_line(tmp_path, capsys):
    assert cli.main(["--session", str(tmp_path / "none.json"), "status", "--json"]) == 1
    out = _last_json(capsys.readouterr().out)
    assert out["exit_code"] == 1 and "gcs up --session" in out["error"]
    with pytest.raises(SystemExit) as e:
        cli.main(["watch", "--json", "--duration", "-1"])
    assert e.value.code == 2
    out = _last_json(capsys.readouterr().out)
    assert out["exit_code"] == 2 and "--duration" in out["error"]


def test_a_missing_and_a_malformed_parameter_file_both_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.params"
    bad.write_text("1 1 LND_DWELL\n")
    none = tmp_path / "none.json"
    assert cli.main(["--session", str(none), "param", "load", str(bad)]) == 2
    assert cli.main(["--session", str(none), "param", "load", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "line 1" in err and "file not found" in err and "gcs up" not in err


def test_a_takeoff_above_100_m_is_bad_input_before_any_link(tmp_path, capsys):
    assert cli.main(["--session", str(tmp_path / "none.json"), "takeoff", "--alt", "500"]) == 2
    err = capsys.readouterr().err
    assert "at most 100 m" in err and "gcs up" not in err


def test_down_with_nothing_running_is_done(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["down", "--instance", "7"]) == 0
    assert "nothing running" in capsys.readouterr().out
    (tmp_path / "runs" / ".gcs").mkdir(parents=True)
    path = tmp_path / "runs" / ".gcs" / "session-7.json"
    _session_of_the_dead(path, tmp_path)
    assert cli.main(["down", "--instance", "7"]) == 0
    assert "already stopped" in capsys.readouterr().out and not path.exists()


def test_the_help_states_the_exit_codes():
    text = cli.build_parser().format_help()
    for words in ("0 done", "`gcs down` with nothing running",
                  "1 refused or failed", "2 bad input", "missing or", "--json"):
        assert words in " ".join(text.split()), words


# ---------------------------------------------------------------------- item 6: figures
def test_fig7_8s_translational_panel_is_labelled_along_ned(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt
    from gcs.commands.logs import plot_run
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    t = Tlog(tmp_path / "drone1.tlog")
    for k in range(3):
        for m in (M.MAVLink_local_position_ned_message(k * 100, 0.1 * k, 0, -1, 0, 0, 0),
                  M.MAVLink_debug_vect_message(b"VSIG_XI", k, 0.1, 0.2, 0.3),
                  M.MAVLink_debug_vect_message(b"SIG_RHO", k, 0.1, 0.2, 0.3)):
            t.write(m.pack(mav))
    t.close()
    figs = []
    monkeypatch.setattr(plt, "close", lambda fig: figs.append(fig))
    plot_run(tmp_path)
    rot, trans = figs[1].axes
    assert [ln.get_label() for ln in rot.get_lines()] == ["roll", "pitch", "yaw"]
    assert [ln.get_label() for ln in trans.get_lines()] == ["x (north)", "y (east)",
                                                            "z (down)"]


def test_the_lockstep_figures_end_at_the_touchdown(tmp_path, monkeypatch):
    """paper_sec5 after its touchdown: the reference becomes the drone's own position
    once it disarms (fig6 read the rover's position, -16 m) and the attitude is the
    platform's against an idle demand (fig1 held 12 deg)."""
    import matplotlib.pyplot as plt
    import numpy as np
    from sitl_vehicle.lockstep import plots
    from sitl_vehicle.lockstep.record import COLUMNS, cols
    t = np.arange(0, 3.0, 0.01)
    s = np.zeros((len(t), len(COLUMNS)))
    s[:, 0] = t
    s[:, cols("rover", 3)][:, 0] = s[:, cols("x", 3)][:, 0] = 0.3 * t   # riding along
    late = t > 2.0
    s[late, cols("off", 3)] = s[late][:, cols("x", 3)]      # disarmed: its own position
    s[late, cols("x", 9).start + 6] = 0.2                    # the platform's roll
    metrics = {"t_request_s": 0.5, "t_touchdown_s": 1.5, "t_handoff_s": 1.0}
    figs = []
    monkeypatch.setattr(plt, "close", lambda fig: figs.append(fig))
    plots.plot_tracking_error(s, metrics, tmp_path / "fig6.png")
    plots.plot_rotational(s, metrics, tmp_path / "fig1.png")
    for fig in figs:
        for ax in fig.axes:
            for ln in ax.get_lines():
                x, y = np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)
                if len(x) == len(t):                       # a series (not a marker line)
                    assert np.isnan(y[x > 1.5 + 1e-9]).all(), ln.get_label()
                    assert np.isfinite(y[x <= 1.5]).all(), ln.get_label()


# ---------------------------------------------------------------------- item 5: status, takeoff
def test_takeoff_waits_until_the_climb_has_settled():
    """The old wait took z -1.454 m at vz -0.062 m/s (still climbing) for the hover."""
    from gcs.commands.actions import ClimbSettled
    g = SimpleNamespace(last={})
    ok = ClimbSettled(g, 1, 0.0, 1.5)
    lp = lambda ms, z, vz: SimpleNamespace(time_boot_ms=ms, z=z, vz=vz)   # noqa: E731
    assert not ok(lp(1000, -1.454, -0.062))
    assert not ok(lp(1100, -1.48, -0.04))
    assert not ok(lp(1200, -1.49, -0.02))            # settled from here ...
    assert not ok(lp(1500, -1.495, -0.01))
    assert not ok(lp(1650, -1.46, 0.01))             # ... but 4 cm off: again
    assert not ok(lp(1700, -1.498, 0.0))
    assert not ok(lp(2100, -1.501, 0.001))
    assert ok(lp(2200, -1.50, 0.0))                  # 0.5 s settled
    # the vehicle's own height (MIS_TAKEOFF_ALT above the ask), in AUTO.LOITER
    hb = M.MAVLink_heartbeat_message(2, 12, 0, 4 << 16 | 3 << 24, 3, 3)
    g = SimpleNamespace(last={(1, "HEARTBEAT"): hb})
    ok = ClimbSettled(g, 1, 0.0, 0.1)
    assert not ok(lp(0, -2.5, 0.0)) and ok(lp(600, -2.5, 0.0))


def _lp(src, x, vx):
    m = M.MAVLink_local_position_ned_message(1000, x, 0.0, -0.3, vx, 0.1, 0.0)
    m._header = SimpleNamespace(srcSystem=src, srcComponent=1)
    return m


class SnapLink:
    """What snapshot() reads of a GcsLink: ``last``, the vehicle times, texts."""

    def __init__(self, last, vehicle_ms=None):
        self.last, self.vehicle_ms, self.text_log = last, vehicle_ms or {}, []

    def pump(self, timeout):
        time.sleep(timeout)

    def vehicle_s(self, sysid=1):
        v = self.vehicle_ms.get(sysid)
        return None if v is None else v[0] / 1000.0


SESSION = {"drone_id": 1, "rover_id": 2, "connect": "udpin:127.0.0.1:1"}


def test_the_rovers_velocity_is_its_own_telemetry():
    """The row showed the drone's EHGO estimate of it (0 until it follows)."""
    from gcs.commands.status import snapshot
    from gcs.commands.view import format_status
    g = SnapLink({(2, "LOCAL_POSITION_NED"): _lp(2, 1.0, 0.3),
                  (1, "LOCAL_POSITION_NED"): _lp(1, 0.0, 0.0)}, {1: (5000, 0.0)})
    g.ehgo = {"rov_vel": [0.0, 0.0, 0.0]}
    s = snapshot(SESSION, g, 0.0)
    assert s["rover_velocity_ned_mps"] == [0.3, 0.1, 0.0]
    text = format_status(s)
    assert "v [0.3, 0.1, 0.0] m/s" in text and "rover v estimate [0.0, 0.0, 0.0]" in text


def test_status_says_why_vehicle_time_is_held():
    from gcs.commands.status import snapshot
    from gcs.commands.view import format_line, format_status
    hb = M.MAVLink_heartbeat_message(2, 12, 0, 4 << 16 | 3 << 24, 3, 3)
    session = dict(SESSION, seed=1, clock="lockstep", flags=" --instance 7")
    s = snapshot(session, SnapLink({(1, "HEARTBEAT"): hb}), 0.0)
    assert "gcs mission run --instance 7' joins the lockstep" in s["vehicle_time_held"]
    assert format_status(s).startswith("clock      vehicle time held at 0 s: a seeded")
    assert "vehicle time held at 0" in format_line(s)
    s = snapshot(session, SnapLink({(1, "HEARTBEAT"): hb}, {1: (2500, 0.0)}), 0.0)
    assert "vehicle_time_held" not in s and s["vehicle_time_s"] == 2.5   # it runs
    s = snapshot(dict(SESSION), SnapLink({(1, "HEARTBEAT"): hb}), 0.0)
    assert "vehicle_time_held" not in s                                  # not seeded


def test_the_mocap_row_goes_stale_when_the_bridge_stops():
    from gcs.commands.status import snapshot
    from gcs.commands.view import format_status
    g = SnapLink({})
    stats = {"drone": {"rate_hz": 102, "age_s": 0.0}}
    s = snapshot(dict(SESSION, namespace="sitl"), g, 0.0, zs=SimpleNamespace(get=None),
                 stats=stats, heard={"bridge stats": time.monotonic() - 5})
    assert s["stale_s"]["mocap"] >= 5 and "drone 102 Hz age 0 ms (stale" in format_status(s)


def test_system_state_gone_and_new(tmp_path, monkeypatch):
    from gcs.commands import status as st
    path = tmp_path / "s.json"
    args = SimpleNamespace(session=str(path), instance=0)
    session = {"run_dir": "r1", "procs": [{"pid": 11}], "flags": f" --session {path}"}
    path.write_text(json.dumps(session))
    monkeypatch.setattr(st, "proc_alive", lambda p: p["pid"] in alive)
    alive = {11}
    assert st.system_state(args, session)[0] == "running"
    alive = set()
    assert st.system_state(args, session) == ("gone", "its processes stopped")
    path.unlink()
    state, why = st.system_state(args, session)
    assert state == "gone" and f"was removed ('gcs down --session {path}')" in why
    path.write_text(json.dumps({"run_dir": "r2", "procs": [{"pid": 12}]}))
    alive = {12}
    assert st.system_state(args, session)[0] == "new"


def test_watch_says_gone_and_never_mixes_the_next_sessions_values(monkeypatch, capsys):
    """After 'gcs down' the watch showed the old values as stale (the mocap row fresh),
    and after a new 'gcs up' mixed them with the new session's."""
    from gcs.commands import status as st
    states = iter([("running", "")] * 2 + [("gone", "stopped ('gcs down')")] * 2
                  + [("new", "a new 'gcs up'")] + [("running", "")] * 3)

    def state(args, session):
        for s in states:
            return s
        raise KeyboardInterrupt             # the user's Ctrl-C ends the watch
    opened = []

    class FakeWatch:
        def __init__(self, args):
            self.n = len(opened)
            self.session = {"run_dir": f"r{self.n}", "flags": ""}
            opened.append(self)

        def snapshot(self, seconds):
            s = {"time": 1e9, "system": "running", "run_dir": f"r{self.n}",
                 "mode": "AUTO.LOITER"}
            if self.n == 0:
                s["position_ned_m"] = [9.0, 9.0, -1.0]     # only the old flight has one
            return s

        def close(self):
            pass

    monkeypatch.setattr(st, "Watch", FakeWatch)
    monkeypatch.setattr(st, "system_state", state)
    clock = iter(range(0, 100000))
    monkeypatch.setattr(st.time, "monotonic", lambda: next(clock) * 0.25)
    monkeypatch.setattr(st.time, "sleep", lambda s: None)
    args = SimpleNamespace(json=True, duration=None, session=None, instance=0)
    assert st.cmd_status(args, watch=True) == 0
    lines = [json.loads(ln) for ln in capsys.readouterr().out.splitlines()]
    kinds = [ln["system"] for ln in lines]
    assert "gone" in kinds and kinds[0] == "running" and kinds[-1] == "running"
    first_gone = kinds.index("gone")
    gone = lines[first_gone]
    assert set(gone) == {"time", "system", "reason", "session"}       # no values
    assert "waiting for a new 'gcs up'" in gone["reason"]
    after = lines[kinds.index("running", first_gone):]
    assert after and all(ln["run_dir"] == "r1" and "position_ned_m" not in ln for ln in after)


@pytest.mark.parametrize("argv", [
    ["up", "--realtime", "--speed", "max"], ["up", "--signing-key", "abc"],
    ["up", "--out", "nowhere"], ["--connect", "udpin:127.0.0.1:notaport", "status"],
    ["failure", "mocap", "off", "--value", "1", "--value", "2", "--value", "3", "--value", "4"],
])
def test_every_command_line_gcs_judges_alone_exits_2(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    from gcs.stack import session as gs
    monkeypatch.setattr(gs, "check_free", lambda ports, instance: None)
    assert cli.main(["--instance", "9", *argv]) == 2, capsys.readouterr().err
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").glob("2*"))
