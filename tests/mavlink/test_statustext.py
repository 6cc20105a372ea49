"""STATUSTEXT chunking (mavlink/statustext.py) and the ground station's reassembly."""
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as M  # noqa: E402

from gcs.protocol.link import GcsLink  # noqa: E402
from sitl_vehicle.mavlink.statustext import statustext_messages  # noqa: E402


class _Link(GcsLink):
    def __init__(self):                      # no socket: reassembly only
        self._chunks, self.texts, self.text_log, self.last = {}, [], [], {}
        self.vehicle_ms, self.lockstep, self.ticks = {}, False, 0


def _through(msgs):
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    link = _Link()
    for m in msgs:
        buf = m.pack(mav)
        link._note(mav.decode(bytearray(buf)))
    return link.texts


def test_short_text_is_one_message_without_id():
    (m,) = statustext_messages("armed", "info", 7)
    assert m.id == 0 and m.severity == M.MAV_SEVERITY_INFO
    assert _through([m]) == ["armed"]


def test_long_text_is_chunked_and_reassembled_whole():
    text = "takeoff refused: height -486.50 m out of [0.2, 100]; " * 3
    msgs = statustext_messages(text, "warning", 41)
    assert len(msgs) == 4 and {m.id for m in msgs} == {42}
    assert [m.chunk_seq for m in msgs] == [0, 1, 2, 3]
    assert _through(msgs) == [text[:200]]


def test_exact_multiple_of_fifty_ends_with_an_empty_chunk():
    text = "x" * 100
    msgs = statustext_messages(text, "info", 1)
    assert len(msgs) == 3 and msgs[-1].text in ("", b"")
    assert _through(msgs) == [text]


def test_interleaved_lines_of_two_ids():
    a = statustext_messages("a" * 60, "info", 1)
    b = statustext_messages("b" * 70, "info", 2)
    assert _through([a[0], b[0], a[1], b[1]]) == ["a" * 60, "b" * 70]
