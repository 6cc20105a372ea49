"""The rover's MAVLink protocol (sitl_vehicle/mavlink/rover_server.py) without sockets:
the rover process's state behind it, messages in, the link's replies out."""
import math

from pymavlink.dialects.v20 import common as M

from conftest import ROOT
from sitl_vehicle.config import load_rover_sitl
from sitl_vehicle.mavlink.rover_server import CMD_SET_PATH, REQUESTABLE, ROVER_MODES
from sitl_vehicle.processes.rover import RoverVehicle
from sitl_vehicle.world.rover import CODES

NAN = math.nan


class Link:
    def __init__(self):
        self.sent = []

    def send(self, msg, addr=None):
        self.sent.append(msg)


def _rover(tmp_path, *sets):
    cfg = load_rover_sitl(ROOT / "configs" / "sitl" / "rover.toml",
                          ["rover.start_mode=HOLD", *sets])
    rv = RoverVehicle(cfg, log_dir=str(tmp_path), lockstep=False)
    said = []
    rv.say = lambda text, severity="info": said.append(text)
    return rv, said


def _command(rv, command, *params):
    link = Link()
    p = list(params) + [NAN] * (7 - len(params))
    rv.server.handle(M.MAVLink_command_long_message(rv.cfg.system_id, 1, command, 0, *p),
                     link, None)
    acks = [m for m in link.sent if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1 and acks[0].command == command
    return acks[0].result, link.sent[:-1]


def test_modes_by_their_px4_encoding(tmp_path):
    rv, said = _rover(tmp_path)
    assert rv.mode == "HOLD"
    res, _ = _command(rv, M.MAV_CMD_DO_SET_MODE, 1, *ROVER_MODES["AUTO"])
    assert res == M.MAV_RESULT_ACCEPTED and rv.mode == "AUTO" and "rover mode AUTO" in said
    hb = rv.server.msg_heartbeat()
    assert hb.type == M.MAV_TYPE_GROUND_ROVER and hb.custom_mode == 4 << 16 | 4 << 24
    res, _ = _command(rv, M.MAV_CMD_DO_SET_MODE, 1, 7, 7)
    assert res == M.MAV_RESULT_DENIED and rv.mode == "AUTO"


def test_set_path_drives_it_in_auto_and_refuses_a_bad_one(tmp_path):
    rv, said = _rover(tmp_path)
    res, _ = _command(rv, CMD_SET_PATH, CODES["figure8"], 0.5, 1.0)
    assert res == M.MAV_RESULT_ACCEPTED and rv.mode == "AUTO"
    assert rv.path.pva(0.0).shape[0] >= 6 and "rover path figure8 at 0.50 m/s" in said
    assert _command(rv, CMD_SET_PATH, CODES["figure8"], -1.0)[0] == M.MAV_RESULT_DENIED
    assert _command(rv, CMD_SET_PATH, 99, 1.0)[0] == M.MAV_RESULT_DENIED


def test_manual_control_and_arming(tmp_path):
    rv, _ = _rover(tmp_path)
    rv.t = 3.0
    rv.server.handle(M.MAVLink_manual_control_message(rv.cfg.system_id, 2000, -500, 0, 0, 0),
                     Link(), None)
    s = rv.cfg.max_speed_mps
    assert rv.manual == (s, -0.5 * s, 3.0)          # x clamped to full speed
    assert _command(rv, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED
    assert rv.armed and rv.server.msg_heartbeat().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_request_message_and_no_mission(tmp_path):
    rv, said = _rover(tmp_path)
    res, sent = _command(rv, M.MAV_CMD_REQUEST_MESSAGE,
                         M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    assert res == M.MAV_RESULT_ACCEPTED and [m.get_type() for m in sent] == \
        ["LOCAL_POSITION_NED"]
    assert set(REQUESTABLE) == {M.MAVLINK_MSG_ID_HEARTBEAT,
                                M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT}
    assert _command(rv, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_ATTITUDE)[0] == \
        M.MAV_RESULT_UNSUPPORTED
    link = Link()
    rv.server.handle(M.MAVLink_mission_request_list_message(rv.cfg.system_id, 1, 0), link, None)
    assert [(m.get_type(), m.count) for m in link.sent] == [("MISSION_COUNT", 0)]
    link = Link()
    rv.server.handle(M.MAVLink_mission_count_message(rv.cfg.system_id, 1, 3, 0), link, None)
    assert [(m.get_type(), m.type) for m in link.sent] == \
        [("MISSION_ACK", M.MAV_MISSION_UNSUPPORTED)]
    for name in rv.cfg.rates:                    # every configured stream has a message
        assert rv.server.message(name).get_type() == name.upper()


def test_failure_injection_only_when_enabled(tmp_path):
    rv, said = _rover(tmp_path)
    assert _command(rv, M.MAV_CMD_INJECT_FAILURE, 6, 1)[0] == M.MAV_RESULT_DENIED
    rv, said = _rover(tmp_path, "rover.failure_injection=true")
    assert _command(rv, M.MAV_CMD_INJECT_FAILURE, 2, 1)[0] == M.MAV_RESULT_UNSUPPORTED
