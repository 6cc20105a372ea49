"""Issue 25's ground-station walk, the parts without processes: run names, export
totals, hints that name the instance, suggestions, --json and exit codes."""
import os

from gcs import cli
from gcs.link import M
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
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    lines = open(os.path.join(root, ".gitignore")).read().split()
    assert {"mav.tlog", "mav.tlog.raw", "mav.parm"} <= set(lines)
