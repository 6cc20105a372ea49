"""Faults injected in flight, each a multi-process test that reports its figures (the
fault report at the end of the run, tests/conftest.py): motion-capture dropouts,
latency, jitter, glitches, freezes and loss, the bridge and the ground station lost,
a rotor's thrust lost, the vehicle killed, and stalls of each process."""
import math
import signal
import time

import pytest

from faultlib import (DELAYED, INTERMITTENT, MOTOR, NAN, OFF, OK, STUCK, VIO, WRONG, Flight,
                      report)
from pymavlink.dialects.v20 import common as MAV

pytestmark = pytest.mark.processes

ACC = MAV.MAV_RESULT_ACCEPTED


@pytest.fixture
def flight(tmp_path):
    flights = []

    def make(**kw):
        f = Flight.start(tmp_path / f"f{len(flights)}", **kw)
        flights.append(f)
        return f

    yield make
    for f in flights:
        f.close()


def test_failure_injection_is_refused_unless_enabled_and_checks_its_parameters(tmp_path):
    from harness import Stack
    from faultlib import Flight as F
    st = Stack(tmp_path)
    st.start_drone()
    f = F(st, 1.0)
    try:
        assert f.g.wait(lambda m: True, 10, types=("HEARTBEAT",))
        assert f.inject(VIO, OFF) == MAV.MAV_RESULT_DENIED
        assert any("SYS_FAILURE_EN" in t for t in f.g.texts), f.g.texts
        f.param("SYS_FAILURE_EN", 1)
        assert f.inject(VIO, OFF, 0, 0.5) == ACC, f.g.texts
        assert f.inject(VIO, OK) == ACC
        assert f.inject(MOTOR, WRONG, 7) == MAV.MAV_RESULT_DENIED        # no motor 7
        assert f.inject(MOTOR, WRONG, 1, NAN, 3.0) == MAV.MAV_RESULT_DENIED  # factor 0..1.5
        assert f.inject(VIO, INTERMITTENT, 0, NAN, 2.0) == MAV.MAV_RESULT_DENIED
        assert f.inject(4, OFF) == MAV.MAV_RESULT_UNSUPPORTED             # GPS: none here
        assert f.inject(VIO, 3) == MAV.MAV_RESULT_UNSUPPORTED             # GARBAGE
        assert f.inject(MOTOR, OK, 0) == ACC
    finally:
        f.close()


def test_drone_mocap_dropouts_in_hover(flight):
    """Item 1, the drone in hover: 50 ms and 200 ms gaps are flown on the observer's
    prediction, 1 s trips the failsafe (hold), and a permanent loss lands in place
    after FS_MOCAP_HOLD, dead-reckoned on the IMU, below the gear's 1 m/s."""
    f = flight(speed=4.0)
    f.takeoff(1.5)
    for dur, bound in ((0.05, 0.03), (0.2, 0.05), (1.0, 0.2)):
        f.fly(1.0)
        t0 = time.monotonic()
        ref = f.truth.now()[1:4]
        assert f.inject(VIO, OFF, 0, dur) == ACC, f.g.texts
        f.fly(dur + 3.0)
        dxy, dz = f.truth.excursion(t0, time.monotonic(), ref)
        mode = f.mode()
        report("1 dropout", f"drone, hover, {dur * 1e3:.0f} ms", f"mode after: {mode}",
               max_xy=dxy, max_z=dz)
        assert dxy < bound and dz < bound, f.logs()
        assert mode == "AUTO.LOITER"
    t0 = time.monotonic()
    ref = f.truth.now()[1:4]
    assert f.inject(VIO, OFF) == ACC                          # permanent
    assert f.wait_disarmed(30.0), f.logs()
    rest = f.truth.rest()
    dxy, _ = f.truth.excursion(t0, time.monotonic(), ref)
    report("1 dropout", "drone, hover, permanent", f"landed blind on the {rest['where']}",
           max_xy=dxy, impact=f"{rest['vz_max']:.2f} m/s")
    # blind, dead-reckoned on the IMU: it lands where it was, at the landing speed
    # (the gear takes 1 m/s), and the land detector does not trust the blind height
    assert rest["where"] == "ground" and dxy < 0.3, f.logs()
    assert rest["vz_max"] < 1.0, f.logs()


def _track_case(f, item, case, inject, settle_s=4.0, expect_mode="AUTO.FOLLOW_TARGET"):
    """Inject a fault while following the rover; report the tracking error over the
    next settle_s and the mode after."""
    f.fly(1.0)
    t0 = time.monotonic()
    assert inject() == ACC, f.g.texts
    f.fly(settle_s)
    t1 = time.monotonic()
    rms = f.truth.tracking_rms(t0, t1)
    rel = f.truth.relative(t0, t1)
    worst = float(max(abs(rel[:, 0:2]).max(), 0.0)) if len(rel) else math.nan
    mode = f.mode()
    report(item, case, f"mode after: {mode}", track_rms=rms, worst_xy=worst)
    assert mode == expect_mode, f.logs()
    return rms, worst


def test_mocap_dropouts_while_tracking_and_in_the_descent(flight):
    """Item 1 for tracking and the final descent: short drone and rover gaps are
    flown through; a rover loss aborts the landing and holds; the drone's own loss in
    the descent holds on the prediction; a new request then lands."""
    f = flight(speed=2.0)
    f.takeoff(1.5)
    f.follow(1.0)
    base, _ = _track_case(f, "1 dropout", "none (reference)", lambda: f.inject(VIO, OK))
    for dur in (0.05, 0.2):
        rms, _ = _track_case(f, "1 dropout", f"rover, tracking, {dur * 1e3:.0f} ms",
                             lambda: f.inject(VIO, OFF, 0, dur, rover=True))
        assert rms < base + 0.15, f.logs()
    # past FS_ROVER_TO (0.5 s) the vehicle stops following and holds
    _track_case(f, "1 dropout", "rover, tracking, 1000 ms",
                lambda: f.inject(VIO, OFF, 0, 1.0, rover=True), expect_mode="AUTO.LOITER")
    f.follow(1.0, settle_s=5.0)
    rms, _ = _track_case(f, "1 dropout", "drone, tracking, 50 ms",
                         lambda: f.inject(VIO, OFF, 0, 0.05))
    assert rms < base + 0.02, f.logs()
    # past the timeout (FS_MOCAP_TO 200 ms; a dropout of exactly 200 ms is on the edge of
    # it, one tick of sample phase either way): the failsafe holds where it is
    _track_case(f, "1 dropout", "drone, tracking, 300 ms", lambda: f.inject(VIO, OFF, 0, 0.3),
                expect_mode="AUTO.LOITER")
    # the rover lost for good while tracking: the vehicle stops following and holds
    f.follow(1.0, settle_s=4.0)
    _track_case(f, "1 dropout", "rover, tracking, permanent",
                lambda: f.inject(VIO, OFF, rover=True), expect_mode="AUTO.LOITER")
    assert f.inject(VIO, OK, rover=True) == ACC
    f.fly(2.0)
    # in the final descent: a 50 ms drone gap and a 100 ms rover gap are flown through
    assert f.request_landing(1.0)["accepted"], f.logs()
    assert f.until(lambda: f.mode() == "AUTO.PRECLAND", 20.0), f.logs()
    f.fly(0.5)
    assert f.inject(VIO, OFF, 0, 0.05) == ACC
    f.fly(0.3)
    assert f.inject(VIO, OFF, 0, 0.1, rover=True) == ACC
    phase, rest, _ = f.landing_outcome("1 dropout", "descent, drone 50 ms + rover 100 ms", 40.0)
    assert phase == "landed" and rest["where"].startswith("platform"), f.logs()


def test_mocap_latency_jitter_glitch_freeze_and_loss(flight):
    """Item 2: tracking error under each fault (latency up to 100 ms is fused at the
    samples' own time, fusion.DelayedFusion), then a landing under 50 ms latency of
    both bodies, 0-10 ms jitter and 10 % rover loss together."""
    f = flight(speed=2.0)
    f.takeoff(1.5)
    f.follow(1.0)
    base, _ = _track_case(f, "2 quality", "none (reference)", lambda: f.inject(VIO, OK))
    cases = [("drone latency 20 ms", lambda: f.inject(VIO, DELAYED, 0, NAN, 20.0, 0.0)),
             ("drone latency 50 ms", lambda: f.inject(VIO, DELAYED, 0, NAN, 50.0, 0.0)),
             ("drone latency 100 ms", lambda: f.inject(VIO, DELAYED, 0, NAN, 100.0, 0.0)),
             ("rover latency 50 ms", lambda: f.inject(VIO, DELAYED, 0, NAN, 50.0, 0.0,
                                                      rover=True)),
             ("both latency 50 ms", lambda: (f.inject(VIO, DELAYED, 0, NAN, 50.0, 0.0) or
                                             f.inject(VIO, DELAYED, 0, NAN, 50.0, 0.0,
                                                      rover=True))),   # ACC is 0
             ("drone jitter 0-20 ms", lambda: f.inject(VIO, DELAYED, 0, NAN, 0.001, 20.0)),
             ("drone 50 ms + jitter 0-20 ms", lambda: f.inject(VIO, DELAYED, 0, NAN, 50.0, 20.0)),
             ("drone glitch 0.5 m, one sample", lambda: f.inject(VIO, WRONG, 0, NAN, 0.5, 0, 0)),
             ("rover glitch 0.5 m, one sample",
              lambda: f.inject(VIO, WRONG, 0, NAN, 0.5, 0, 0, rover=True)),
             ("drone frozen pose 0.1 s", lambda: f.inject(VIO, STUCK, 0, 0.1)),
             ("rover frozen pose 0.1 s", lambda: f.inject(VIO, STUCK, 0, 0.1, rover=True)),
             ("drone 10 % loss", lambda: f.inject(VIO, INTERMITTENT, 0, NAN, 0.1)),
             ("rover 10 % loss", lambda: f.inject(VIO, INTERMITTENT, 0, NAN, 0.1, rover=True))]
    for name, inject in cases:
        rms, _ = _track_case(f, "2 quality", name, inject)
        assert f.inject(VIO, OK) == ACC and f.inject(VIO, OK, rover=True) == ACC
        # a frozen rover restarts the rover estimate when it moves again (its samples
        # resume with a step): measured 0.9-3.4 cm over runs, by where on its path the
        # rover was; every other fault stays within 3 cm of the reference
        assert rms < base + (0.045 if name.startswith("rover frozen") else 0.03), f.logs()
    assert f.inject(VIO, DELAYED, 0, NAN, 50.0, 10.0) == ACC
    assert f.inject(VIO, DELAYED, 0, NAN, 50.0, 10.0, rover=True) == ACC
    assert f.inject(VIO, INTERMITTENT, 0, NAN, 0.1, rover=True) == ACC
    assert f.request_landing(1.0)["accepted"], f.logs()
    phase, _, err = f.landing_outcome("2 quality", "landing: 50+0-10 ms both, 10 % rover loss")
    assert phase == "landed" and err < 0.15, f.logs()


def test_latency_from_the_first_sample_with_ev_delay(flight):
    """Item 2, a latency the vehicle cannot measure: 50 ms on both bodies from the
    first sample on (the clock mapping takes the least delay as zero). Told by
    EHGO_EV_DELAY = 50 (failsafe.mocap_delay_ms), as PX4's EKF2_EV_DELAY, the samples
    are fused at their time: it takes off, tracks and lands on the rover. (Without
    it the vehicle does not even settle after takeoff: measured, not tested.)"""
    f = flight(speed=2.0, drone=("--set", "mocap.latency_ms=50",
                                 "--set", "failsafe.mocap_delay_ms=50"),
               rover=("--set", "mocap.latency_ms=50"))
    f.takeoff(1.5)
    f.follow(1.0, settle_s=6.0)
    t0 = time.monotonic()
    f.fly(4.0)
    rms = f.truth.tracking_rms(t0, time.monotonic())
    report("2 quality", "50 ms from the first sample, EHGO_EV_DELAY 50", f"mode: {f.mode()}",
           track_rms=rms)
    assert f.mode() == "AUTO.FOLLOW_TARGET" and rms < 0.05, f.logs()
    assert f.request_landing(1.0)["accepted"], f.logs()
    phase, _, err = f.landing_outcome("2 quality", "landing, 50 ms from the first sample")
    assert phase == "landed" and err < 0.05, f.logs()


def test_bridge_killed_mid_track_then_restarted(flight):
    """Item 3: SIGKILL of the bridge while tracking; the vehicle holds on its failsafe
    within FS_MOCAP_TO; a restarted bridge resynchronises and a new landing works."""
    f = flight(speed=1.0)
    f.param("FS_MOCAP_HOLD", 8.0)          # hold long enough for the restart
    f.takeoff(1.5)
    f.follow(1.0, settle_s=3.0)
    br = next(p for p in f.st.procs if p.name == "bridge")
    t_kill = time.monotonic()
    br.popen.send_signal(signal.SIGKILL)
    br.popen.wait(5)
    assert f.until(lambda: f.mode() == "AUTO.LOITER", 2.0), f.logs()
    t_detect = time.monotonic() - t_kill
    f.st.procs.remove(br)
    f.st.start_bridge(name="bridge2")
    t_back = time.monotonic() - t_kill
    ok = f.until(lambda: f.g.last.get((1, "SYS_STATUS")) is not None and
                 f.g.last[(1, "SYS_STATUS")].onboard_control_sensors_health &
                 MAV.MAV_SYS_STATUS_SENSOR_VISION_POSITION, 10.0)
    assert ok, f.logs()
    dxy, dz = f.truth.excursion(t_kill, time.monotonic())
    report("3 bridge", "SIGKILL mid-track, restart", f"failsafe after {t_detect:.2f} s wall, "
           f"restarted in {t_back:.1f} s", max_xy=dxy, max_z=dz)
    assert f.mode() == "AUTO.LOITER" and dxy < 0.3, f.logs()
    assert f.request_landing(1.0)["accepted"], f.logs()
    phase, _, _ = f.landing_outcome("3 bridge", "new landing after the restart")
    assert phase == "landed", f.logs()


def test_ground_station_lost_mid_mission(flight, tmp_path):
    """Item 4: the link lost mid-mission. With COM_DLL_EXCEPT = 1 the mission flies on
    and lands on the rover; with 0 the vehicle runs FS_GCS_ACT (hold)."""
    from gcs.commands.mission import upload
    from harness import Gcs
    f = flight(speed=2.0)
    f.param("FS_GCS_TO", 2.5)
    mission = {"item": [{"kind": "takeoff", "ned_m": [0.0, 0.0, -1.5]},
                        {"kind": "waypoint", "ned_m": [1.0, 0.0, -1.5]},
                        {"kind": "waypoint", "ned_m": [1.0, 1.0, -1.5]},
                        {"kind": "land_on_rover"}]}
    for except_mission in (0, 1):
        f.param("COM_DLL_EXCEPT", except_mission)
        assert upload(f.g, 1, mission, "mission") == 0
        if not except_mission:
            assert f.g.wait(lambda m: m.onboard_control_sensors_health &
                            MAV.MAV_SYS_STATUS_PREARM_CHECK, 20, types=("SYS_STATUS",))
            assert f.g.command(400, 1) == ACC, f.g.texts
        assert f.g.command(300, 0, 0) == ACC, f.g.texts             # MISSION_START
        assert f.until(lambda: f.g.last.get((1, "MISSION_CURRENT")) is not None and
                       f.g.last[(1, "MISSION_CURRENT")].seq >= 1, 20.0), f.logs()
        f.g.close()                                     # the ground station goes away
        # for 6 s of vehicle time (a wall-clock sleep of 6 s / speed: on a busy machine the
        # lockstep ran slower and the vehicle had not yet missed it, CI)
        assert f.truth.wait_vehicle_s(6.0), f.logs()
        f.g = Gcs(f.st)                                 # and comes back
        assert f.g.wait(lambda m: True, 5, types=("HEARTBEAT",)) is not None
        if except_mission:
            landed = f.until(lambda: not f.armed(), 40.0)
            rest = f.truth.rest()
            report("4 gcs loss", "mid-mission, COM_DLL_EXCEPT=1", f"mission flew on: landed on "
                   f"the {rest['where']}", rover_dist=rest["rover_dist_m"])
            assert landed and rest["where"].startswith("platform"), f.logs()
        else:
            mode = f.mode()
            report("4 gcs loss", "mid-mission, COM_DLL_EXCEPT=0", f"FS_GCS_ACT hold: {mode}")
            assert mode == "AUTO.LOITER" and any("ground station lost" in t
                                                 for t in f.g.texts + f.logs().splitlines()), \
                f.logs()


def test_thrust_loss_on_one_rotor(flight):
    """Item 5: rotor 1 at 80 % thrust in hover and while tracking; the EHGO's
    disturbance estimate takes it up (sigma_rho, varsigma_xi)."""
    f = flight(speed=2.0)
    f.takeoff(1.5)
    f.fly(1.0)
    t0 = time.monotonic()
    ref = f.truth.now()[1:4]
    assert f.inject(MOTOR, WRONG, 1, NAN, 0.8) == ACC, f.g.texts
    f.fly(4.0)
    dxy, dz = f.truth.excursion(t0, time.monotonic(), ref)
    t1 = time.monotonic()
    f.fly(2.0)
    sxy, sz = f.truth.excursion(t1, time.monotonic(), ref)
    report("5 rotor", "rotor 1 at 80 %, hover", "absorbed" if sxy < 0.02 and sz < 0.02 else
           "offset", transient_xy=dxy, transient_z=dz, after_4s_xy=sxy)
    assert dxy < 0.15 and dz < 0.15 and sxy < 0.03 and sz < 0.03, f.logs()
    f.follow(1.0, settle_s=6.0)
    t0 = time.monotonic()
    f.fly(6.0)
    rms = f.truth.tracking_rms(t0, time.monotonic())
    report("5 rotor", "rotor 1 at 80 %, tracking the rover", f.mode(), track_rms=rms)
    assert rms < 0.05, f.logs()


def test_vehicle_killed_leaves_a_readable_tlog_and_sigterm_flushes(tmp_path):
    """Item 6: SIGKILL leaves the tlog readable up to about the last second; SIGTERM
    flushes everything (the last frame is within a tick of the stop)."""
    from pymavlink import mavutil
    from harness import Stack
    out = {}
    for how in ("kill", "term"):
        st = Stack(tmp_path / how)
        (tmp_path / how).mkdir()
        st.start_drone()
        from harness import Gcs
        g = Gcs(st)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            g.pump(0.05)
        t_sig = time.time()
        drone = st.procs[0].popen
        drone.send_signal(signal.SIGKILL if how == "kill" else signal.SIGTERM)
        drone.wait(10)
        g.close()
        tlog = next((tmp_path / how / "run").glob("*.tlog"))
        m = mavutil.mavlink_connection(str(tlog), dialect="common")
        n, last = 0, 0.0
        while True:
            msg = m.recv_match()
            if msg is None:
                break
            n += 1
            last = msg._timestamp
        out[how] = (n, t_sig - last)
        st.stop()
    report("6 tlog", "SIGKILL", f"{out['kill'][0]} frames readable",
           gap_to_kill=f"{out['kill'][1]:.2f} s")
    report("6 tlog", "SIGTERM", f"{out['term'][0]} frames readable",
           gap_to_stop=f"{out['term'][1]:.3f} s")
    assert out["kill"][0] > 100 and out["kill"][1] < 1.0
    assert out["term"][0] > 100 and out["term"][1] < 0.1


def test_process_stalls_while_tracking_and_landing(flight):
    """Stalls (SIGSTOP, then SIGCONT) of the vehicle, the rover and the bridge while
    tracking and in the descent: short ones are flown through; the landing lands."""
    f = flight(speed=1.0)
    f.takeoff(1.5)
    f.follow(1.0, settle_s=4.0)
    # the bridge for 170 ms: both streams late past the fusion's 150 ms, then a gap
    for name, ms in (("drone", 30), ("drone", 300), ("rover", 300), ("bridge", 170)):
        t0 = time.monotonic()
        for _ in range(3):
            f.stall(name, ms / 1e3)
            f.fly(1.0)
        rms = f.truth.tracking_rms(t0, time.monotonic())
        report("stall", f"{name} {ms} ms x3, tracking", f.mode(), track_rms=rms)
        # a rover or both streams dark for 170-300 ms: 3-9.4 cm measured (the rover's
        # prediction at constant velocity over the gap, then its restart)
        bound = 0.1 if name == "drone" else 0.15
        assert f.mode() == "AUTO.FOLLOW_TARGET" and rms < bound, f.logs()
    assert f.request_landing(1.0)["accepted"], f.logs()
    assert f.until(lambda: f.mode() == "AUTO.PRECLAND", 30.0), f.logs()
    f.fly(0.5)
    f.stall("drone", 0.03)
    f.fly(0.3)
    f.stall("rover", 0.2)
    phase, rest, _ = f.landing_outcome("stall", "descent: drone 30 ms + rover 200 ms", 40.0)
    assert phase == "landed" and rest["where"].startswith("platform"), f.logs()
    assert rest["rover_dist_m"] < 0.1, f.logs()
