"""A secured session (gcs up --secure, README "Secured sessions") against peers from
outside it: one without a certificate, one from another CA, and ones whose certificate
has the wrong role, each trying to spoof the drone (poses that drift 1 cm a sample for
3 s)."""
import json
import math
import time

import pytest

from harness import free_offset, run_gcs as gcs

pytestmark = pytest.mark.processes

NS = "sitl"


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("secure")
    path = tmp / "session.json"
    r = gcs(path, "up", "--secure", "--speed", "2", "--port-offset", str(free_offset()),
            "--run-dir", str(tmp / "run"))
    assert r.returncode == 0, r.stdout + r.stderr
    yield path, json.loads(path.read_text())
    from gcs.stack.supervisor import close_zenoh
    close_zenoh()
    gcs(path, "down")
    for log in (tmp / "run").glob("*.log"):
        print(f"--- {log.name}\n{log.read_text()[-3000:]}")


def endpoints(session, proto="tls"):
    p = session["ports"]
    return [f"{proto}/127.0.0.1:{p[k]}" for k in ("z_bridge", "z_drone", "z_rover")]


def peer(session, role=None, config=None, proto="tls"):
    """A zenoh peer from outside the system: with ``role``, the session's certificate of
    that role (and no access control of its own), else ``config`` or none at all."""
    from pathlib import Path
    from gcs.stack.secure import write_config
    from sitl_vehicle.zenoh_io import open_session
    if role is not None:
        d = Path(session["secure"]["dir"])
        config = write_config(d.parent / f"outsider-{role}.json5", d, role, None)
    return open_session((), endpoints(session, proto), config=config)


class Truth:
    """The drone's truth as a subscriber of ``zs`` receives it."""

    def __init__(self, zs):
        from sitl_vehicle.codecs import decode_truth
        self.last, self.n = None, 0

        def on(sample):
            self.last = decode_truth(bytes(sample.payload.to_bytes()))
            self.n += 1
        self.sub = zs.declare_subscriber(f"{NS}/truth/drone/state", on)

    def wait(self, timeout=10.0):
        t_end = time.monotonic() + timeout
        while self.last is None and time.monotonic() < t_end:
            time.sleep(0.05)
        return self.last


def supervisor_answers(zs, timeout=3.0) -> bool:
    from sitl_vehicle.zenoh_io import query_json
    return query_json(zs, f"{NS}/landing/request", {"action": "status"}, timeout) is not None


def spoof(zs, truth, seconds=3.0):
    """The attack: drone poses from where it is, drifting 1 cm a sample at
    100 Hz (slow enough for the jump gate), stamped just after the latest real time
    (the attacker hears the truth) with sequence numbers above the real ones."""
    from sitl_vehicle.codecs import MocapPose, encode_pose
    pub = zs.declare_publisher(f"{NS}/mocap/drone/pose")
    p = list(truth.last.p_ned_m)
    t_us = 0
    for k in range(int(seconds * 100)):
        p[0] += 0.01
        t_us = max(t_us + 1, truth.last.t_us + 5_000)
        pub.put(encode_pose(MocapPose(t_us, 10_000_000 + k, tuple(p), (1.0, 0.0, 0.0, 0.0))))
        time.sleep(0.01)
    pub.undeclare()


def test_status_says_secured_and_plain_tcp_is_gone(system):
    path, session = system
    r = gcs(path, "status", "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["security"].startswith("secured: zenoh over TLS with mutual authentication")
    assert "telemetry arrives signed" in s["security"]
    assert s["supervisor"] == "idle"          # the gcs role may query it
    assert len(session["signing_key"]) == 64
    assert all(e.startswith("tls/") for e in endpoints(session))


def test_peer_without_certificate_cannot_connect(system, tmp_path):
    _, session = system
    from gcs.stack.secure import make_pki, write_config
    ok = peer(session, "gcs")                         # the control: a member hears the truth
    other = tmp_path / "other"
    make_pki(other, ("gcs",))                         # the right role from another CA
    outsiders = [peer(session), peer(session, proto="tcp"),
                 peer(session, config=write_config(tmp_path / "o.json5", other, "gcs", NS))]
    try:
        truths = [Truth(z) for z in outsiders]
        assert Truth(ok).wait() is not None
        time.sleep(2.0)
        assert [t.n for t in truths] == [0, 0, 0]
        assert not any(supervisor_answers(z, 1.0) for z in outsiders)
    finally:
        for z in (ok, *outsiders):
            z.close()


def test_wrong_role_cannot_spoof_mocap_or_query_the_supervisor(system):
    path, session = system
    r = gcs(path, "takeoff", "--alt", "1.5")
    assert r.returncode == 0, r.stdout + r.stderr
    member = peer(session, "gcs")
    spoofer = peer(session, "gcs")                    # a valid certificate, not the mocap's
    asker = peer(session, "mocap")                    # may publish mocap, not ask to land
    try:
        truth = Truth(member)
        time.sleep(2.0)                               # settled in the hover
        p0 = truth.wait().p_ned_m
        spoof(spoofer, truth)
        time.sleep(1.0)
        moved = math.dist(truth.last.p_ned_m, p0)
        print(f"wrong role: the drone moved {moved:.3f} m under 3 s of spoofed poses")
        assert moved < 0.05, f"the spoofed poses moved the drone {moved:.2f} m"
        assert not supervisor_answers(asker)
        assert supervisor_answers(member)
    finally:
        for z in (member, spoofer, asker):
            z.close()


def test_landing_on_the_moving_rover_secured(system):
    path, _ = system
    r = gcs(path, "land", "--on-rover")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "landed on the rover" in r.stdout


def test_control_the_same_spoof_with_the_mocap_role_reaches_the_vehicle(system):
    """What the access control stops: the very same poses from the one role allowed to
    publish motion capture get through to the bridge (its count of drone samples grows
    by the spoofed ones) and on to the vehicle, whose jump gate and the real stream
    beside them are all that is left (bridge/relay.py no longer lets the spoof's
    sequence numbers lock the real stream out)."""
    path, session = system
    r = gcs(path, "takeoff", "--alt", "1.5")
    assert r.returncode == 0, r.stdout + r.stderr
    member = peer(session, "gcs")
    source = peer(session, "mocap")
    counts = []
    sub = member.declare_subscriber(
        f"{NS}/bridge/stats",
        lambda smp: counts.append(json.loads(bytes(smp.payload.to_bytes()))["drone"]["received"]))
    try:
        truth = Truth(member)
        time.sleep(2.0)
        p0 = truth.wait().p_ned_m
        n0, k0 = fresh(counts), truth.n          # the bridge's count as of now
        spoof(source, truth)
        time.sleep(1.0)
        n1, real = fresh(counts), truth.n - k0   # the real poses: one a tick, as the truth
        moved = math.dist(truth.last.p_ned_m, p0)
        print(f"mocap role: the bridge got {n1 - n0} drone samples, {real} of them real; "
              f"the drone moved {moved:.3f} m")
        assert n1 - n0 - real > 250, (n0, n1, real)       # 300 spoofed
    finally:
        sub.undeclare()
        for z in (member, source):
            z.close()


def fresh(counts: list, timeout: float = 5.0):
    """The next value the bridge publishes (its statistics come about once a second)."""
    n, t_end = len(counts), time.monotonic() + timeout
    while len(counts) == n and time.monotonic() < t_end:
        time.sleep(0.01)
    return counts[-1]


def test_across_machines_a_router_between_judges_the_roles(tmp_path):
    """Item 2 on loopback: the files of 'gcs secure init --router', a zenoh session in
    router mode with router.json5 (what zenohd would load) and clients with
    client-<role>.json5; the router alone holds the access control."""
    from harness import free_port
    import socket
    from gcs.stack.secure import init_router
    from sitl_vehicle.zenoh_io import open_session
    ep = f"tls/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    files = init_router(tmp_path / "pki", NS, ep)
    router = open_session((ep,), (), mode="router", config=files["router"])
    client = {r: open_session((), (ep,), mode="client", config=files[r])
              for r in ("bridge", "drone", "gcs", "mocap")}
    got = []
    try:
        client["bridge"].declare_subscriber(f"{NS}/mocap/**",
                                            lambda s: got.append(bytes(s.payload.to_bytes())))
        client["bridge"].declare_queryable(f"{NS}/landing/request",
                                           lambda q: q.reply(q.key_expr, b'{"ok": 1}'))
        time.sleep(1.0)
        for role in ("drone", "gcs", "mocap"):
            client[role].put(f"{NS}/mocap/drone/pose", role.encode())
        time.sleep(1.0)
        assert sorted(got) == [b"drone", b"mocap"]      # the gcs role's pose never came
        assert supervisor_answers(client["gcs"])
        assert not supervisor_answers(client["mocap"], 1.0)
        with pytest.raises(Exception):                   # no certificate: no session at all
            open_session((), (ep,), mode="client")
    finally:
        for z in (*client.values(), router):
            z.close()
