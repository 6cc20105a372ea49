"""MAVLink 2 signing: with a key, the vehicle takes only signed commands, parameter
sets, mission uploads and mode changes (unsigned, wrongly signed and replayed ones are
dropped and counted) and still sends telemetry that an unsigned client can read."""
import math
import time

import pytest

from harness import Gcs
from pymavlink.dialects.v20 import common as M
from sitl_vehicle.mavlink.links import setup_signing

pytestmark = pytest.mark.processes

KEY = bytes(range(32))
WRONG = bytes(range(1, 33))


def _signed(st, key):
    g = Gcs(st)
    setup_signing(g.m.mav, key, link_id=7, sign_outgoing=True)
    return g


def test_signing_refuses_unsigned_wrong_and_replayed(make_stack):
    hexkey = KEY.hex()
    st = make_stack(rover=False,
                    drone_extra=("--set", f"security.signing_key={hexkey}"))
    # the bridge signs too: without that its motion capture would be dropped
    st.procs[-1].popen.terminate()
    st.procs[-1].popen.wait(timeout=10)
    st.start_bridge(("--set", f"security.signing_key={hexkey}"), name="bridge_signed")
    plain = Gcs(st)
    # telemetry still reaches a client that does not sign
    hb = plain.recv(["HEARTBEAT"], 10)
    assert hb is not None and hb.type == M.MAV_TYPE_HEXAROTOR
    ok = plain.wait(lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK,
                    15, types=("SYS_STATUS",))
    assert ok is not None, "signed motion capture was not accepted"
    refused = accepted = 0
    # unsigned: arm, mode change, parameter set, mission upload: all ignored
    assert plain.command(400, 1, timeout=2.0) is None
    refused += 1
    assert plain.command(176, 1, 4, 6, timeout=1.0) is None
    refused += 1
    plain.m.mav.param_set_send(1, 1, b"LND_RADIUS", 0.1, M.MAV_PARAM_TYPE_REAL32)
    assert plain.recv(["PARAM_VALUE"], 1.5, cond=lambda m: m.param_id == "LND_RADIUS") is None
    refused += 1
    plain.m.mav.mission_count_send(1, 1, 1, 0)
    assert plain.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST"], 1.5) is None
    refused += 1
    # wrongly signed: ignored too
    wrong = _signed(st, WRONG)
    assert wrong.command(400, 1, timeout=2.0) is None
    refused += 1
    wrong.close()
    # correctly signed: accepted
    good = _signed(st, KEY)
    assert good.command(400, 1) == M.MAV_RESULT_ACCEPTED
    accepted += 1
    good.m.mav.param_set_send(1, 1, b"LND_RADIUS", 0.05, M.MAV_PARAM_TYPE_REAL32)
    v = good.recv(["PARAM_VALUE"], 3, cond=lambda m: m.param_id == "LND_RADIUS")
    assert v is not None and abs(v.param_value - 0.05) < 1e-6
    accepted += 1
    # replay: capture a signed disarm, let it act, then send the same bytes again
    msg = M.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)
    frame = msg.pack(good.m.mav)
    good.m.write(frame)
    assert good.recv(["COMMAND_ACK"], 3, cond=lambda a: a.command == 400).result == 0
    accepted += 1
    assert good.command(400, 1) == M.MAV_RESULT_ACCEPTED       # armed again
    accepted += 1
    good.m.write(frame)                                          # the old disarm, replayed
    time.sleep(1.0)
    hb = good.latest("HEARTBEAT", 1, 2.0)
    assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED           # still armed: refused
    refused += 1
    assert good.command(400, 0) == M.MAV_RESULT_ACCEPTED
    accepted += 1
    # the vehicle's own count of refused messages (EHGO stream, NAMED_VALUE_FLOAT)
    rej = good.recv(["NAMED_VALUE_FLOAT"], 3, cond=lambda m: m.name == "SIGN_REJ")
    assert rej is not None and rej.value >= refused
    print(f"signing: {accepted} signed messages accepted, {refused} refused by the test's "
          f"count; the vehicle counted {rej.value:.0f} refused frames (every retry counts)")
    good.close()
    plain.close()


def test_a_ground_station_that_opens_its_link_late_takes_the_vehicle_s_frames():
    """pymavlink adds 1 (10 us) to the signing timestamp per message: a vehicle sending
    hundreds a second fell a second behind every second, and a gcs command run more than
    60 s after `gcs up --secure` took the whole stream for replays ("no vehicle heard").
    The vehicle's links keep the timestamp on the wall clock."""
    import socket
    from sitl_vehicle.mavlink.links import SIGNING_EPOCH, UdpLink
    key = bytes(range(32))
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    ln = UdpLink("gcs", 0, rx.getsockname()[1], 1)
    try:
        ln.enable_signing(key, link_id=1)
        ln.mav.signing.timestamp -= 300 * 100_000           # as after 5 min of sending
        ln.send(M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
        data = rx.recv(65535)
    finally:
        ln.close()
        rx.close()
    late = M.MAVLink(None)                                  # a ground station opened now
    setup_signing(late, key, 7, sign_outgoing=False)
    late.signing.timestamp = int((time.time() - SIGNING_EPOCH) * 1e5)
    msgs = late.parse_buffer(data) or []
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"], msgs
    assert late.signing.goodsig_count == 1 and late.signing.reject_count == 0
