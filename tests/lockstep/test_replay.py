"""One flight core for both runners: the inputs a flight core was fed, recorded in the
lockstep runner or in the drone process, fed again to a fresh core give the same rotor
commands to the last bit (no wall clock, socket or environment inside the core)."""
import math
import signal

import numpy as np
import pytest

from harness import Gcs, Stack
from pymavlink.dialects.v20 import common as MAV
from sitl_vehicle.config import load_drone_sitl, load_scenario
from sitl_vehicle.core.flight_core import FlightCore
from sitl_vehicle.recording import read_recording, replay
from sitl_vehicle.lockstep.sim import run
from sitl_vehicle.params import ParamStore
from sitl_vehicle.world.setup import make_params

from conftest import ROOT, SCENARIOS

NAN = math.nan


def test_lockstep_recording_replays_to_the_last_bit(tmp_path):
    sc = load_scenario(SCENARIOS / "mocap_latency.toml", ["sim.duration_s=12"])
    res = run(sc, 2, record=str(tmp_path / "core.rec"))
    setup, records = read_recording(tmp_path / "core.rec")
    names = {r[1] for r in records}
    assert {"mocap_in", "rover_in", "command", "step", "out"} <= names
    recorded, ours = replay(FlightCore(setup, make_params(sc)), records)
    assert len(ours) == len(res.series) > 1000
    assert np.array_equal(recorded, ours)
    # and the rotor commands logged by the runner are those
    assert np.array_equal(res.series[:, -9:-3], ours)
    # a core fed one sample less differs: the comparison can fail
    i = next(i for i, r in enumerate(records) if r[1] == "mocap_in" and r[0] > 500)
    _, other = replay(FlightCore(setup, make_params(sc)), records[:i] + records[i + 1:])
    assert not np.array_equal(recorded, other)


@pytest.mark.processes
def test_drone_process_recording_replays_in_a_fresh_core(tmp_path):
    """The drone process flies (takeoff, follow the rover, land on it); its core's
    recorded inputs, fed to a core built outside any process, give its rotor commands
    bit for bit."""
    rec = tmp_path / "drone.rec"
    st = Stack(tmp_path, speed=2.0)
    try:
        st.start_drone(("--record-core", str(rec)))
        st.start_rover(("--set", "rover.start_mode=AUTO"))
        st.start_bridge()
        g = Gcs(st)
        assert g.wait(lambda m: m.onboard_control_sensors_health &
                      MAV.MAV_SYS_STATUS_PREARM_CHECK, 30, types=("SYS_STATUS",)) is not None
        assert g.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
        assert g.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 488.0 + 1.6) == \
            MAV.MAV_RESULT_ACCEPTED
        assert g.wait(lambda m: abs(m.z + 1.6) < 0.05, 30, types=("LOCAL_POSITION_NED",))
        # a moment in OFFBOARD (its setpoints are inputs of the core too)
        for i in range(30):
            g.m.mav.set_position_target_local_ned_send(0, 1, 1, MAV.MAV_FRAME_LOCAL_NED,
                                                       0b0000_1101_1110_0011, 0, 0, -1.6,
                                                       0.2, 0, 0, 0, 0, 0, 0, 0)
            g.pump(0.05)
            if i == 5:
                assert g.set_mode(6) == MAV.MAV_RESULT_ACCEPTED, g.texts
        assert g.command(MAV.MAV_CMD_DO_FOLLOW, 2, 1.0) == MAV.MAV_RESULT_ACCEPTED
        g.wait(lambda m: False, 3.0, types=("HEARTBEAT",))           # follow for 3 s
        assert g.command(MAV.MAV_CMD_NAV_LAND, 0, 2) == MAV.MAV_RESULT_ACCEPTED
        g.wait(lambda m: m.landed_state == MAV.MAV_LANDED_STATE_ON_GROUND, 60,
               types=("EXTENDED_SYS_STATE",))
        drone = st.procs[0]
        drone.popen.send_signal(signal.SIGTERM)
        assert drone.popen.wait(timeout=20) == 0, drone.text()
    finally:
        st.stop()
    setup, records = read_recording(rec)
    cfg = load_drone_sitl(ROOT / "configs" / "sitl" / "drone.toml")
    core = FlightCore(setup, ParamStore(cfg.gains, cfg.guidance, cfg.settings))
    recorded, ours = replay(core, records)
    kinds = {r[1] for r in records}
    assert {"mocap_in", "rover_in", "command", "gcs_heartbeat", "step",
            "offboard_setpoint"} <= kinds
    assert len(ours) > 1000 and np.array_equal(recorded, ours)       # >10 s of flight
    assert core.commander.landed_on_rover
