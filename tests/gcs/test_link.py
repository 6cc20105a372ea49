"""The ground station's side of the lockstep (gcs/protocol/link.py): a scripted mission reads the
vehicle's messages a tick at a time, the other systems' first, and answers each TICK
only when it asks for more, so neither the arrival order of the rover's answers among
the drone's telemetry nor the machine's timing changes what it reads or the tick its
commands land on. No processes: a scripted connection."""
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

from gcs.protocol.link import GcsLink  # noqa: E402
from harness import free_port  # noqa: E402


class _Conn:
    """A pymavlink connection reading a script and recording what is sent."""

    def __init__(self, script):
        self.script, self.sent = list(script), []
        conn = self

        class _Mav:
            def named_value_int_send(self, t, name, value):
                conn.sent.append(("LOCKSTEP", value))

            def heartbeat_send(self, *a):
                pass

            def command_long_send(self, sysid, compid, cmd, *a):
                conn.sent.append(("COMMAND", cmd))
        self.mav = _Mav()

    def recv_match(self, blocking=True, timeout=None):
        return self.script.pop(0) if self.script else None

    def close(self):
        pass


def _msg(m, sysid: int, compid: int = 1):
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return mav.decode(bytearray(m.pack(mav)))


def _tick(k: int):
    return _msg(M.MAVLink_named_value_int_message(k * 10, b"TICK", k), 1)


def _status():
    return _msg(M.MAVLink_sys_status_message(*[0] * 13), 1)


def _ack():
    return _msg(M.MAVLink_command_ack_message(31010, 0, 0, 0, 255, 190), 2)


def _text():
    return _msg(M.MAVLink_statustext_message(6, b"handoff"), 1, 191)


def _run(script):
    """What a mission step sees: the messages handed out in order, with what it sent
    in between (a command on the rover's answer)."""
    g = GcsLink(port=free_port())
    g.m.close()
    g.m = _Conn(script)
    g.lockstep = True
    seen = []
    while g.ticks < 2:                  # both batches (another pump would await a third)
        m = g.pump(0.0)
        assert m is not None, seen
        seen.append((m.get_srcSystem(), m.get_type()))
        if m.get_type() == "COMMAND_ACK":
            g.m.mav.command_long_send(1, 1, 400)        # arm on the rover's answer
            g.m.sent.append(("AT", len(seen)))
    g.leave_lockstep()
    return seen, g.m.sent


def test_the_rover_s_answer_is_read_at_the_same_place_whatever_its_arrival():
    fast = [_tick(0), _ack(), _status(), _text(), _tick(1)]
    slow = [_tick(0), _status(), _text(), _ack(), _tick(1)]
    seen_fast, sent_fast = _run(fast)
    seen_slow, sent_slow = _run(slow)
    assert seen_fast == seen_slow, (seen_fast, seen_slow)
    # the other systems' messages first, then the drone's in its order, the TICK last
    assert [t for _, t in seen_slow[1:]] == ["STATUSTEXT", "COMMAND_ACK", "SYS_STATUS",
                                             "NAMED_VALUE_INT"]
    assert sent_fast == sent_slow


def test_a_tick_is_answered_only_after_what_is_sent_on_what_was_read():
    seen, sent = _run([_tick(0), _ack(), _status(), _tick(1)])
    # TICK 0 answered when the batch of tick 1 is asked for; the arm, sent on the
    # rover's answer (read in that batch), goes out before TICK 1 is answered
    assert sent[0] == ("LOCKSTEP", 0)
    assert sent.index(("COMMAND", 400)) < sent.index(("LOCKSTEP", 1)), sent


def test_a_retried_command_s_second_answer_is_not_the_next_command_s():
    """A command retried (no answer within 0.5 s) is answered twice: the second
    COMMAND_ACK, left in the socket, answered the next command of the same id
    before (ACCEPTED for a command the vehicle DENIED). An answer that came before a
    command was sent answers an earlier one. Real sockets, a scripted vehicle."""
    import socket
    import threading
    import time
    port = free_port()
    veh = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    veh.bind(("127.0.0.1", 0))
    veh.settimeout(0.05)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = M.MAVLink(None)
    stop, seen = threading.Event(), []

    def vehicle():
        t_end = time.monotonic() + 20
        while not stop.is_set() and time.monotonic() < t_end:
            veh.sendto(M.MAVLink_heartbeat_message(13, 12, 0, 0, 3, 3).pack(mav),
                       ("127.0.0.1", port))
            try:
                data, addr = veh.recvfrom(65535)
            except socket.timeout:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() != "COMMAND_LONG":
                    continue
                seen.append(m.param1)
                if m.param1 == 1 and seen.count(1) == 1:
                    time.sleep(0.7)             # the first answer late: the GCS retries
                result = M.MAV_RESULT_ACCEPTED if m.param1 == 1 else M.MAV_RESULT_DENIED
                veh.sendto(M.MAVLink_command_ack_message(m.command, result, 0, 0, 255,
                                                         190).pack(mav), addr)
    t = threading.Thread(target=vehicle, daemon=True)
    g = GcsLink(port)
    try:
        t.start()
        assert g.recv(["HEARTBEAT"], 5.0) is not None
        assert g.command(M.MAV_CMD_DO_SET_HOME, 1) == M.MAV_RESULT_ACCEPTED
        t_end = time.monotonic() + 10
        while seen.count(1) < 2 and time.monotonic() < t_end:
            time.sleep(0.05)
        assert seen.count(1) == 2                   # retried, so answered twice
        time.sleep(0.3)                             # the second answer has come
        assert g.command(M.MAV_CMD_DO_SET_HOME, 2) == M.MAV_RESULT_DENIED
    finally:
        stop.set()
        t.join(5)
        g.close()
        veh.close()
