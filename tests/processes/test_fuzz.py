"""Bad input while the vehicle hovers: 100,000 random and mutated MAVLink frames to
every UDP port of the vehicle and the bridge, and undecodable zenoh payloads. Nothing
crashes, the heartbeat never stops, the hover holds within 5 cm, malformed commands
are refused or ignored, bad payloads are counted."""
import json
import math
import random
import re
import socket
import time

import pytest

from harness import Gcs
from pymavlink.dialects.v20 import common as M
from harness import takeoff as _takeoff

pytestmark = pytest.mark.processes

N_FRAMES = 100_000


class Fuzzer:
    def __init__(self, seed: int):
        self.rng = random.Random(seed)
        self.mav = M.MAVLink(None, srcSystem=77, srcComponent=1)

    def f(self):
        r = self.rng.random()
        if r < 0.1:
            return math.nan
        if r < 0.2:
            return math.inf * self.rng.choice((1, -1))
        if r < 0.3:
            return self.rng.uniform(-1e30, 1e30)
        return self.rng.uniform(-1000, 1000)

    def i(self, bits):
        return self.rng.randrange(2 ** bits)

    def valid(self) -> bytes:
        rng, f, i = self.rng, self.f, self.i
        ts = rng.choice((0, 1, 255, i(8)))
        k = rng.randrange(9)
        if k == 0:
            m = M.MAVLink_command_long_message(ts, i(8), i(16), i(8), *[f() for _ in range(7)])
        elif k == 1:
            m = M.MAVLink_param_set_message(ts, 1, bytes(i(8) for _ in range(16)), f(), i(4))
        elif k == 2:
            m = M.MAVLink_odometry_message(i(63), i(5), i(5), f(), f(), f(), [f() for _ in range(4)],
                                           *[f() for _ in range(6)], [f()] * 21, [f()] * 21, i(8),
                                           i(8), rng.randrange(101))
        elif k == 3:
            m = M.MAVLink_mission_item_int_message(ts, 1, i(16), i(5), i(16), i(8), i(8),
                                                   *[f() for _ in range(4)], i(31), i(31), f(), i(8))
        elif k == 4:
            m = M.MAVLink_landing_target_message(i(63), i(8), i(5), f(), f(), f(), f(), f(), f(),
                                                 f(), f(), [f() for _ in range(4)], i(2), i(8))
        elif k == 5:
            m = M.MAVLink_command_int_message(ts, 1, i(5), i(16), i(8), i(8),
                                              *[f() for _ in range(4)], i(31), i(31), f())
        elif k == 6:
            m = M.MAVLink_mission_count_message(ts, 1, i(16), i(8))
        elif k == 7:
            m = M.MAVLink_param_request_read_message(ts, 1, bytes(i(8) for _ in range(16)),
                                                     rng.randrange(-32768, 32768))
        else:
            m = M.MAVLink_manual_control_message(ts, rng.randrange(-32768, 32768), 0, 0, 0, i(16))
        return m.pack(self.mav)

    def mutated(self) -> bytes:
        rng = self.rng
        b = bytearray(self.valid())
        r = rng.random()
        if r < 0.3:
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)        # bad CRC
        elif r < 0.5:
            b = b[:rng.randrange(1, len(b))]                          # truncated
        elif r < 0.65:
            b[1] = rng.randrange(256)                                 # wrong length
        elif r < 0.8:
            b[7:10] = bytes(rng.randrange(256) for _ in range(3))     # unknown id
        else:
            b = bytearray(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        return bytes(b)


def test_fuzzed_mavlink_and_zenoh_while_hovering(make_stack):
    st = make_stack(rover=False)
    g = Gcs(st)
    _takeoff(g, 1.5, tol=0.02)             # MIS_TAKEOFF_ALT is the least (PX4)
    p0 = g.local_position()
    bridge_local = int(re.search(r"local=udp:127.0.0.1:(\d+)", st.procs[1].text()).group(1))
    targets = [("127.0.0.1", st.ports[k]) for k in ("gcs_local", "api_local", "bridge")]
    targets.append(("127.0.0.1", bridge_local))
    fz = Fuzzer(6)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    zs = st.zenoh()
    bad_pub = zs.declare_publisher("sitl/mocap/drone/pose")
    sent = valid = 0
    max_dev = 0.0
    # the heartbeat's gaps in vehicle time (the time_boot_ms of the telemetry heard
    # beside it): on a loaded machine vehicle time itself runs slow (sync.Pacer), which
    # the rate of vehicle time over wall time below bounds
    tb = tb_hb = tb0 = None
    max_gap = 0.0
    acks = 0
    t0 = time.monotonic()
    while sent < N_FRAMES:
        for _ in range(100):
            if fz.rng.random() < 0.5:
                frame = fz.valid()
                valid += 1
            else:
                frame = fz.mutated()
            sock.sendto(frame, targets[sent % len(targets)])
            sent += 1
        if sent % 2000 == 0:
            bad_pub.put(bytes(fz.rng.randrange(256) for _ in range(fz.rng.randrange(0, 120))))
        while True:
            m = g.m.recv_match(blocking=False)
            if m is None:
                break
            if m.get_srcSystem() != 1:
                continue
            if m.get_type() == "HEARTBEAT":
                if tb is not None:
                    max_gap = max(max_gap, (tb - tb_hb) / 1000.0) if tb_hb is not None else 0.0
                    tb_hb = tb
                assert m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            elif m.get_type() == "LOCAL_POSITION_NED":
                tb = m.time_boot_ms
                tb0 = tb if tb0 is None else tb0
                max_dev = max(max_dev, math.dist((m.x, m.y, m.z), (p0.x, p0.y, p0.z)))
            elif m.get_type() == "COMMAND_ACK":
                acks += 1
        g.heartbeat()
        time.sleep(0.02)
    duration = time.monotonic() - t0
    for p in st.procs:
        assert p.popen.poll() is None, p.text()[-3000:]
    assert tb_hb is not None, "no heartbeat with telemetry beside it"
    max_gap = max(max_gap, (tb - tb_hb) / 1000.0)
    rate = (tb - tb0) / 1000.0 / duration         # vehicle time over wall time (speed 1)
    lp = g.local_position()
    print(f"fuzz: {sent} frames ({valid} well-formed) to {len(targets)} ports in {duration:.1f} s; "
          f"hover deviation max {max_dev * 100:.1f} cm; longest heartbeat gap {max_gap:.2f} s "
          f"of vehicle time, which ran at {rate:.2f}x the wall clock; "
          f"{acks} COMMAND_ACKs to the fuzzer's commands seen by the GCS")
    assert max_gap < 2.0          # the heartbeat is 1 Hz: none missed
    assert rate > 0.25            # and the fuzz did not choke the vehicle's loop
    assert max_dev < 0.05
    assert math.dist((lp.x, lp.y, lp.z), (p0.x, p0.y, p0.z)) < 0.05
    # bad payloads were counted, by the bridge (zenoh) and the vehicle (MAVLink)
    stats = {}
    sub = zs.declare_subscriber("sitl/bridge/stats",
                                lambda s: stats.update(json.loads(bytes(s.payload.to_bytes()))))
    t1 = time.monotonic()
    while not stats and time.monotonic() - t1 < 5:
        time.sleep(0.1)
    sub.undeclare()
    zs.close()
    assert stats["drone"]["decode_errors"] > 0
    status = g.recv(["SYS_STATUS"], 3)
    assert status.errors_comm > 0                     # malformed frames counted
    assert g.command(400, 0) == M.MAV_RESULT_DENIED   # still flying, still sane
