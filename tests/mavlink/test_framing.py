"""MAVLink frames split by their headers (sitl_vehicle/mavlink/framing.py) and the
port plan of the systems (gcs/protocol/ports.py): pure, no processes."""
import pytest

from sitl_vehicle.mavlink.framing import LossCounter, split, split_datagram


def test_frames_split_whole_from_datagrams_and_streams():
    from pymavlink.dialects.v20 import common as M
    mav = M.MAVLink(None, srcSystem=7, srcComponent=3)
    a = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    mav.seq = 1
    b = M.MAVLink_statustext_message(4, b"hello", 0, 0).pack(mav)
    frames, bad = split_datagram(b"\x00\x01" + a + b + b[:5])
    assert [f.raw for f in frames] == [a, b] and bad == 2 + 5
    assert (frames[1].sysid, frames[1].compid, frames[1].seq, frames[1].msgid) == (7, 3, 1, 253)
    frames, tail, _ = split(a + b[:4])
    assert len(frames) == 1 and tail == b[:4]
    from sitl_vehicle.mavlink.links import setup_signing
    setup_signing(mav, bytes(32), 1, True)
    signed = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav)
    assert split_datagram(signed)[0][0].raw == signed and len(signed) == len(a) + 13
    c = LossCounter()
    for f in split_datagram(a + b)[0] + split_datagram(a)[0]:
        c.add(f)
    assert c.lost == 254                  # seq 0, 1, then 0 again: 254 missed between


def test_the_port_plan_has_no_collisions_between_instances():
    from gcs.protocol.ports import BASE_PORTS, check_instance, port_plan
    seen = {}
    for k in range(10):
        for name, p in port_plan(k).items():
            assert p not in seen, f"{name} of {k} is {seen[p]}"
            seen[p] = f"{name} of {k}"
    assert port_plan(3)["gcs"] == BASE_PORTS["gcs"] + 3
    with pytest.raises(ValueError):
        check_instance(10)
