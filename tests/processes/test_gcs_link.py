"""The ground station that holds the link (gcs/protocol/router.py): one link process per
system owns the ground-station port and serves every gcs command, watch, and other
ground stations (--out, UDP and TCP clients, --connect over each transport) at once;
the vehicle's ground-station-loss failsafe fires when the link goes, not when a
command exits. Real processes through `gcs up`, as a user runs them."""
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
import tty

import pytest

from conftest import ROOT
from harness import free_offset, free_ports, run_gcs

from sitl_vehicle.mavlink.framing import LossCounter, split, split_datagram

pytestmark = pytest.mark.processes


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("link")
    outs = free_ports(2)
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)   # an --out ground station
    listener.bind(("127.0.0.1", outs[0]))
    session = tmp / "session.json"
    r = run_gcs(session, "up", "--speed", "2", "--port-offset", str(free_offset()),
                "--run-dir", str(tmp / "run"), "--no-mcap",
                "--out", f"udp:127.0.0.1:{outs[0]}",
                "--out", f"udp:127.0.0.1:{outs[1]}")
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(session.read_text())
    yield {"session": session, "s": s, "listener": listener, "out2": outs[1], "tmp": tmp}
    listener.close()
    if session.exists():
        run_gcs(session, "down")
    for log in (tmp / "run").glob("*.log"):
        print(f"--- {log.name}\n{log.read_text()[-3000:]}")


def _status(system, *extra):
    r = run_gcs(system["session"], *extra, "status", "--json", timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_an_out_ground_station_gets_the_stream_without_loss_and_is_heard(system):
    """An --out address hears every system, counts < 1 % lost by sequence number,
    and what it sends reaches the vehicle (the answer comes back)."""
    sock = system["listener"]
    sock.setblocking(False)           # what queued since `gcs up` (and overflowed the
    try:                              # socket's buffer while nobody read) is not counted
        while True:
            sock.recvfrom(65535)
    except BlockingIOError:
        pass
    sock.settimeout(0.2)
    loss, seen, sender = LossCounter(), set(), None
    t_end = time.monotonic() + 6.0
    while time.monotonic() < t_end:
        try:
            data, sender = sock.recvfrom(65535)
        except socket.timeout:
            continue
        frames, bad = split_datagram(data)
        assert bad == 0
        for f in frames:
            loss.add(f)
            seen.add(f.sysid)
    assert {1, 2} <= seen
    assert loss.received > 300 and loss.loss_percent < 1.0, (loss.received, loss.lost)
    from pymavlink.dialects.v20 import common as M
    mav = M.MAVLink(None, srcSystem=250, srcComponent=190)
    req = M.MAVLink_param_request_read_message(1, 1, b"MIS_TAKEOFF_ALT", -1).pack(mav)
    parser = M.MAVLink(None)
    t_end = time.monotonic() + 5.0
    got = None
    while got is None and time.monotonic() < t_end:
        sock.sendto(req, sender)
        try:
            data, _ = sock.recvfrom(65535)
        except socket.timeout:
            continue
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "PARAM_VALUE" and m.param_id == "MIS_TAKEOFF_ALT":
                got = m
    assert got is not None and abs(got.param_value - 1.5) < 1e-6


def test_watch_beside_commands_and_tracking_holds_after_the_command_exits(system):
    """gcs watch never freezes while other commands run; 20 s (vehicle time) after
    `gcs track` exited, the drone still follows the rover within 10 cm."""
    session = system["session"]
    watch = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--session", str(session),
                              "watch", "--json", "--duration", "12"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        r = run_gcs(session, "takeoff")
        assert r.returncode == 0, r.stdout + r.stderr
        r = run_gcs(session, "track")
        assert r.returncode == 0, r.stdout + r.stderr
        out, _ = watch.communicate(timeout=60)
    finally:
        watch.kill()
    times = [json.loads(ln)["time"] for ln in out.splitlines() if ln.startswith("{")]
    assert len(times) > 20, out
    gaps = [b - a for a, b in zip(times, times[1:])]
    # a watch held up by a command would freeze for the command's whole wait (a takeoff:
    # 5 s and more at speed 2); a loaded machine's scheduler alone held it 2.3 s (CI, 3
    # test workers on 2 cores)
    assert max(gaps) < 4.0, f"watch froze for {max(gaps):.1f} s"
    t0 = _vehicle_s(system)
    while _vehicle_s(system) - t0 < 20.0:
        time.sleep(1.0)
    s = _status(system)
    assert s["mode"] == "AUTO.FOLLOW_TARGET", s
    assert s["distance_to_rover_m"] < 0.10, s
    vlog = (system["tmp"] / "run" / "vehicle.log").read_text()
    assert "ground station lost" not in vlog


def _vehicle_s(system) -> float:
    from gcs.protocol.link import GcsLink
    g = GcsLink(url=f"udpout:127.0.0.1:{system['s']['ports']['gcs_clients']}")
    try:
        m = g.recv(["LOCAL_POSITION_NED"], 10, 1)
        return m.time_boot_ms / 1000.0
    finally:
        g.close()


def test_connect_over_every_transport(system, tmp_path):
    """--connect drives the vehicle through UDP (out, client port, the vehicle's own
    port), TCP and a serial line (a pseudo-terminal relayed to the client port)."""
    p = system["s"]["ports"]
    for url in (f"udpin:127.0.0.1:{system['out2']}",
                f"udpout:127.0.0.1:{p['gcs_clients']}",
                f"tcp:127.0.0.1:{p['gcs_tcp']}",
                f"udpout:127.0.0.1:{p['gcs_local']}"):
        r = run_gcs(system["session"], "--connect", url, "param", "get", "MIS_TAKEOFF_ALT")
        assert r.returncode == 0 and "1.5" in r.stdout, (url, r.stdout + r.stderr)
    with PtyRelay(("127.0.0.1", p["gcs_clients"])) as dev:
        s = _status(system, "--connect", f"serial:{dev}:921600")
        assert s["mode"].startswith("AUTO") and "position_ned_m" in s, s
    r = run_gcs(None, "--connect", "bogus:1", "status")
    assert r.returncode == 2 and "udpin:" in r.stderr, r.stdout + r.stderr
    r = run_gcs(None, "--connect", f"udpin:127.0.0.1:{free_ports(1)[0]}", "status",
                timeout=60)
    assert r.returncode == 1 and "no MAVLink vehicle heard" in r.stderr, r.stdout + r.stderr


class PtyRelay:
    """A serial line for the test: a pseudo-terminal whose other end is relayed, frame
    by frame, to a UDP address (as a telemetry radio would carry the bytes)."""

    def __init__(self, addr):
        self.addr = addr

    def __enter__(self):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.dev = os.ttyname(slave)
        self.slave = slave
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.stop = False
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()
        return self.dev

    def _run(self):
        buf = b""
        while not self.stop:
            r, _, _ = select.select([self.master, self.sock], [], [], 0.1)
            if self.master in r:
                try:
                    buf += os.read(self.master, 65536)
                except OSError:
                    return
                frames, buf, _ = split(buf)
                for f in frames:
                    self.sock.sendto(f.raw, self.addr)
            if self.sock in r:
                os.write(self.master, self.sock.recv(65536))

    def __exit__(self, *exc):
        self.stop = True
        self.t.join(timeout=2)
        for fd in (self.master, self.slave):
            os.close(fd)
        self.sock.close()


def test_instances_collide_never_and_a_taken_port_is_refused(system, tmp_path):
    r = run_gcs(tmp_path / "s.json", "up", "--port-offset",
                str(system["s"]["ports"]["gcs"] - 14550), "--run-dir", str(tmp_path / "r"))
    assert r.returncode == 1 and "is in use" in r.stderr, r.stdout + r.stderr
    assert not (tmp_path / "s.json").exists()
    r = run_gcs(tmp_path / "s.json", "--instance", "12", "up")
    assert r.returncode == 2 and "0 to 9" in r.stderr, r.stderr


def test_one_tlog_entry_per_frame(system):
    """Every frame the vehicle sent is in its tlog once: its own sequence numbers
    advance by one from record to record. The link's tlog holds each frame it got
    once (no sequence number twice in a row; a datagram lost on the way is a gap)."""
    run = system["tmp"] / "run"
    for name in ("drone1.tlog", "gcs.tlog"):
        mine = [f for f in _tlog_frames(run / name) if (f.sysid, f.compid) == (1, 1)]
        assert len(mine) > 500, name
        c = LossCounter()
        for f in mine:
            c.add(f)
        repeats = sum(a.seq == b.seq for a, b in zip(mine, mine[1:]))
        assert repeats == 0, f"{name}: {repeats} frames logged twice"
        allowed = 0 if name == "drone1.tlog" else len(mine) // 1000
        assert c.lost <= allowed, f"{name}: {c.lost} sequence gaps in {len(mine)} frames"


def _tlog_frames(path):
    with open(path, "rb") as f:
        raw = f.read(4 << 20)              # the first 4 MB: tens of thousands of frames
    out, i = [], 0
    while i + 8 < len(raw):
        frames, _, _ = split(raw[i + 8:i + 8 + 300])
        if not frames:
            break
        out.append(frames[0])
        i += 8 + len(frames[0].raw)
    return out


def test_the_failsafe_fires_when_the_link_goes_and_down_stops_it(system):
    """Killing the link process (the ground station gone) makes the vehicle declare
    the ground station lost; `gcs link` brings one back; `gcs down` stops it too."""
    s = system["s"]
    link = next(p for p in s["procs"] if p["name"] == "link")
    os.kill(link["pid"], signal.SIGKILL)
    vlog = system["tmp"] / "run" / "vehicle.log"
    t_end = time.monotonic() + 30
    while "ground station lost" not in vlog.read_text() and time.monotonic() < t_end:
        time.sleep(0.2)
    assert "ground station lost" in vlog.read_text()
    again = subprocess.Popen([sys.executable, "-m", "gcs.cli", "--session",
                              str(system["session"]), "link"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        status = system["tmp"] / "run" / "link.json"
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and not _written_by(status, again.pid):
            time.sleep(0.1)
        st = _status(system)
        assert st["mode"] == "AUTO.LOITER", st
        r = run_gcs(system["session"], "down")
        assert r.returncode == 0 and "link stopped" in r.stdout, r.stdout + r.stderr
        again.wait(timeout=15)
    finally:
        again.kill()


def _written_by(path, pid) -> bool:
    try:
        return json.loads(path.read_text())["pid"] == pid
    except (OSError, ValueError, KeyError):
        return False
