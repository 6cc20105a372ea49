"""``sitl-bridge``: the onboard computer of the paper.

It relays the motion capture of drone and rover from zenoh to the vehicle over
MAVLink (ODOMETRY, LANDING_TARGET), runs the landing supervisor (a zenoh queryable
``<ns>/landing/request`` starts or aborts a landing; the state goes out on
``<ns>/landing/state`` and as STATUSTEXT to the ground station), and publishes its
link statistics on ``<ns>/bridge/stats``.

    sitl-bridge [--config configs/sitl/bridge.toml] [--set KEY=VALUE]
    sitl-bridge replay FILE.csv [--namespace sitl] [--speed 1] [--loop]
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import socket
import sys
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import common as M

from sitl_vehicle.config import CONFIG_DIR, ConfigError, load_bridge_sitl
from sitl_vehicle.mavlink.statustext import Announcer
from sitl_vehicle.priority import raise_for_wall_clock
from sitl_vehicle.sync import DEFAULT_TIMEOUT_S
from sitl_vehicle.zenoh_io import open_session

from .follower import LockstepFollower
from .relay import COMPANION_COMPONENT, MocapRelay
from .supervisor import Inputs, Supervisor, SupervisorParams, VehicleView


STALL_S = 0.25        # a gap this long between two loop iterations: the bridge stalled
REPORT_AFTER_S = 0.3  # the backlog's drops are counted this long after the stall


class Bridge:
    def __init__(self, cfg: dict):
        self.cfg = cfg
        self.stop = False
        self.lock = threading.Lock()
        self.vehicle = VehicleView()
        self.sup = Supervisor(SupervisorParams(cfg["landing"], cfg["lost_timeout_s"],
                                               cfg["safe_height_m"]))
        self.t0 = time.monotonic()
        self.gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs_mav = M.MAVLink(None, srcSystem=cfg["system_id"],
                                 srcComponent=COMPANION_COMPONENT)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self._st_parts: dict[int, str] = {}     # STATUSTEXT chunks by id
        self._last_refusal = ""
        self.undecodable_requests = 0
        self.bad_mavlink = 0
        self.follower: LockstepFollower | None = None
        # the vehicle's link is read by the main loop and, in lockstep, by each tick (a
        # parser and a socket for one reader at a time)
        self.vehicle_lock = threading.Lock()
        self._stall: tuple[float, float, int] | None = None   # (wall s, seen at, stale before)
        self.stalls = 0

    def now(self) -> float:
        """Vehicle time in lockstep (the last tick done), else wall time since start."""
        f = self.follower
        if f is not None and f.active and f.t_s is not None:
            return f.t_s
        return time.monotonic() - self.t0

    def clock(self) -> float:
        """The clock of sample ages: vehicle time in lockstep, else monotonic."""
        f = self.follower
        if f is not None and f.active and f.t_s is not None:
            return f.t_s
        return time.monotonic()

    # ------------------------------------------------------------------ zenoh
    def open(self) -> None:
        c = self.cfg
        self.zs = open_session(c["zenoh"].listen, c["zenoh"].connect, c["zenoh_mode"],
                               c["zenoh"].config or None)
        self.relay = MocapRelay(self.zs, c["namespace"], c["vehicle_port"], c["system_id"],
                                c["rover_id"], c["drone_body"], c["rover_body"], c["max_age_s"],
                                signing_key=c["signing_key"], sources=c.get("sources"))
        ns = c["namespace"]
        self.pub_state = self.zs.declare_publisher(f"{ns}/landing/state")
        self.pub_stats = self.zs.declare_publisher(f"{ns}/bridge/stats")
        self.queryable = self.zs.declare_queryable(f"{ns}/landing/request", self._on_request)
        self._last_state, self._next_state = None, 0.0
        if c.get("lockstep", True):
            self.relay.clock = self.clock
            self.follower = LockstepFollower(self, self.zs, ns, c["rover_timeout_s"])
            self.relay.on_processed = self.follower.advance

    def _on_request(self, query) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b"{}"
            req = json.loads(bytes(payload).decode() or "{}")
            if not isinstance(req, dict):
                raise ValueError("the request must be a JSON object")
            action = req.get("action", "land")
            with self.lock:
                inp = self._inputs()
                if action == "land":
                    ok, why = self.sup.request(inp, req.get("z_offset_m"),
                                               req.get("handoff_radius_m"))
                elif action == "abort":
                    ok, why = self.sup.abort(inp)
                elif action == "status":
                    ok, why = True, "status"
                else:
                    ok, why = False, f"unknown action {action!r} (land, abort, status)"
                reply = {"accepted": ok, "reason": why, "state": self.sup.state()}
        except (ValueError, TypeError, UnicodeDecodeError) as e:
            self.undecodable_requests += 1
            reply = {"accepted": False, "reason": f"bad request: {e}"}
        query.reply(query.key_expr, json.dumps(reply).encode())

    # ------------------------------------------------------------------ MAVLink from the vehicle
    def _poll_vehicle(self) -> None:
        with self.vehicle_lock:
            self.read_vehicle()

    def read_vehicle(self) -> None:
        """What the vehicle sent the bridge, read now (the caller holds vehicle_lock)."""
        sock = self.relay.sock
        try:
            sock.setblocking(False)
        except OSError:             # closed: the bridge is stopping (a tick's callback)
            return
        for _ in range(200):
            try:
                data, _ = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            try:
                msgs = self.parser.parse_buffer(data) or []
            except Exception:
                self.bad_mavlink += 1
                self.parser = M.MAVLink(None)
                self.parser.robust_parsing = True
                continue
            for m in msgs:
                if m.get_srcSystem() != self.cfg["system_id"] or m.get_srcComponent() != 1:
                    continue
                t = m.get_type()
                v = self.vehicle
                if t == "HEARTBEAT":
                    v.armed = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
                    v.main_mode = (m.custom_mode >> 16) & 0xFF
                    v.sub_mode = (m.custom_mode >> 24) & 0xFF
                    v.heard_s = self.now()
                elif t == "EXTENDED_SYS_STATE":
                    v.landed_state = m.landed_state
                    v.in_air = m.landed_state in (2, 3, 4)
                    v.heard_s = self.now()
                elif t == "STATUSTEXT":
                    self._statustext_in(m)
                elif t == "COMMAND_ACK" and m.result == M.MAV_RESULT_DENIED and \
                        m.command in (M.MAV_CMD_DO_FOLLOW, M.MAV_CMD_NAV_LAND):
                    what = "FOLLOW_TARGET" if m.command == M.MAV_CMD_DO_FOLLOW else "PRECLAND"
                    with self.lock:
                        self.sup.refused(what, self._last_refusal or "denied")

    def _statustext_in(self, m) -> None:
        """The vehicle's texts (chunked as MAVLink 2 does: by id, a chunk of under 50
        characters the last): the last refusal is kept, as the reason of a DENIED ACK
        (the vehicle says it just before the ACK)."""
        text = m.text if isinstance(m.text, str) else m.text.decode("utf-8", "replace")
        text = text.rstrip("\x00")
        sid = getattr(m, "id", 0)
        part = self._st_parts.get(sid, "") + text if sid else text
        if sid and len(text) >= 50:
            self._st_parts = {sid: part}
            return
        self._st_parts = {}
        if "refused: " in part:
            self._last_refusal = part.split("refused: ", 1)[1]

    def _inputs(self) -> Inputs:
        now = self.clock()
        lat = self.relay.latest
        st = self.relay.stats
        d = lat.get("drone")
        r = lat.get("rover")
        return Inputs(self.now(),
                      None if d is None else np.array(d.p_ned_m),
                      math.inf if d is None else now - st["drone"].last_rx_mono,
                      None if r is None else np.array(r.p_ned_m),
                      math.inf if r is None else now - st["rover"].last_rx_mono,
                      self.vehicle)

    def supervise(self) -> None:
        """One step of the landing supervisor at now(): its commands to the vehicle,
        its events to the ground station, its state on zenoh (on change, and every
        0.5 s of vehicle time)."""
        with self.lock:
            actions = self.sup.step(self._inputs())
            events = self.sup.take_events()
            state = self.sup.state()
        for a in actions:
            self._act(a)
        for e in events:
            self.statustext(e)
        now = self.now()
        if state != self._last_state or now >= self._next_state or now < self._next_state - 1:
            self.pub_state.put(json.dumps(state).encode())
            self._last_state, self._next_state = state, now + 0.5

    def _act(self, a) -> None:
        sysid = self.cfg["system_id"]
        nan = math.nan
        if a.kind == "follow":
            msg = M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_DO_FOLLOW, 0,
                                                 self.cfg["rover_id"], a.value[0], nan, nan,
                                                 nan, nan, nan)
        elif a.kind == "precland":
            msg = M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_NAV_LAND, 0, 0, 2,
                                                 nan, nan, nan, nan, nan)
        elif a.kind == "disarm":
            msg = M.MAVLink_command_long_message(sysid, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                                 0, 0, 0, 0, 0, 0, 0)
        elif a.kind == "hold_at":
            x, y, z = a.value
            msg = M.MAVLink_command_int_message(sysid, 1, M.MAV_FRAME_LOCAL_NED,
                                                M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, nan,
                                                int(round(x * 1e4)), int(round(y * 1e4)), z)
        else:
            return
        self.relay.send_mavlink(msg)

    def statustext(self, text: str, severity: str = "info") -> None:
        """To the console and, chunked (mavlink/statustext.py), to the ground station."""
        if not hasattr(self, "_announcer"):
            self._announcer = Announcer("bridge ", self._to_gcs, self.now)
        self._announcer.say(text, severity)

    def _to_gcs(self, m) -> None:
        port = self.cfg["gcs_port"]
        if port:
            try:
                buf = m.pack(self.gcs_mav)
                self.gcs_mav.seq = (self.gcs_mav.seq + 1) % 256
                self.gcs_sock.sendto(buf, ("127.0.0.1", port))
            except OSError:
                pass

    def _check_stall(self) -> None:
        """A stall of the bridge itself (SIGSTOP, a starved machine), seen as a gap
        between two iterations of its loop: the samples queued meanwhile are dropped by
        the relay as older than the fusion horizon; REPORT_AFTER_S later, once the
        backlog has drained, it says how many. In --realtime the landing supervisor
        restarts its dwell (what it measured before the stall says nothing of now)."""
        now = time.monotonic()
        last, stale_before = self._last_iter
        self._last_iter = (now, self.relay.stale_total())
        if now - last > STALL_S:
            self.stalls += 1
            self._stall = (now - last, now, stale_before)
            if self.follower is None or not self.follower.active:
                with self.lock:
                    self.sup.resumed(self.now())
        elif self._stall is not None and now - self._stall[1] >= REPORT_AFTER_S:
            gap, _, before = self._stall
            self._stall = None
            self.statustext(f"stalled {gap:.2f} s: dropped {self.relay.stale_total() - before} "
                            f"motion-capture samples older than {self.relay.max_age_s:.2f} s "
                            "(the fusion horizon)", "warning")

    def stats(self) -> dict:
        now = self.clock()           # the relay's clock: vehicle time in lockstep
        out = {"t_s": self.now(), "undecodable_requests": self.undecodable_requests,
               "bad_mavlink": self.bad_mavlink, "stalls": self.stalls}
        f, clock_now = self.follower, now
        for body, s in self.relay.stats.items():
            now = clock_now
            if f is not None and f.t_s is not None and \
                    abs(s.last_rx_mono - f.t_s) < abs(s.last_rx_mono - time.monotonic()):
                # stamped in vehicle time, and the lockstep has ended (the stop line):
                # ages against its last tick, not against the monotonic clock (the stop
                # line read "rate_hz 0, age_s 10019")
                now = f.t_s
            recent = [t for t in s.rx_times if now - t <= 1.0]
            s.rx_times = recent
            gaps = np.diff(recent) if len(recent) > 2 else np.array([0.0])
            out[body] = {"rate_hz": len(recent), "age_s": (now - s.last_rx_mono) if
                         s.last_rx_mono else None, "forwarded": s.forwarded,
                         "received": s.received, "decode_errors": s.decode_errors,
                         "out_of_order": s.out_of_order, "stale": s.stale,
                         "wrong_frame": s.wrong_frame, "no_body": s.no_body,
                         "last_error": s.last_error, "key": self.relay.keys[body],
                         "gap_max_ms": float(gaps.max() * 1e3)}
        return out

    def run(self) -> int:
        signal.signal(signal.SIGTERM, lambda *a: setattr(self, "stop", True))
        signal.signal(signal.SIGINT, lambda *a: setattr(self, "stop", True))
        self.open()
        c = self.cfg
        for body, src in (c.get("sources") or {}).items():
            if src.format == "ros2":
                arr = "" if src.msg_type.endswith("PoseStamped") else f", name {src.name!r}"
                print(f"bridge: {body} motion capture: ROS 2 {src.msg_type} ({src.layout}, "
                      f"frame {src.frame}{arr}) on zenoh key {self.relay.keys[body]}",
                      flush=True)
        print(f"READY sitl-bridge namespace={c['namespace']} vehicle=udp:127.0.0.1:"
              f"{c['vehicle_port']} local=udp:127.0.0.1:{self.relay.sock.getsockname()[1]} "
              f"zenoh listen={','.join(c['zenoh'].listen) or '-'} "
              f"connect={','.join(c['zenoh'].connect) or '-'}", flush=True)
        next_stats = 0.0
        self._last_iter = (time.monotonic(), 0)
        try:
            while not self.stop:
                time.sleep(0.01)
                self._check_stall()
                while self.relay.notices:       # refused motion capture: say why
                    self.statustext(self.relay.notices.pop(0), "warning")
                self._poll_vehicle()
                if self.follower is not None and self.follower.active:
                    self.follower.advance()      # the supervisor runs on the ticks
                else:
                    self.supervise()
                now = time.monotonic()
                if now >= next_stats:
                    self.pub_stats.put(json.dumps(self.stats()).encode())
                    next_stats = now + 1.0 / c["stats_hz"]
        finally:
            if self.follower is not None:
                self.follower.close()
            with self.vehicle_lock:         # not under a tick's read of the vehicle
                self.relay.close()
            try:
                self.zs.close()
            except Exception:
                pass
            print("sitl-bridge stopped: " + json.dumps(self.stats()), flush=True)
            f = self.follower
            if f is not None and f.ticks:
                print(f"PROFILE bridge {{\"tick\": {f.tick_s / f.ticks * 1e6:.1f}}} us per tick "
                      f"({f.ticks} lockstep ticks)", flush=True)
        return 0


def replay(args) -> int:
    """Publish a recorded motion-capture CSV (t_s, body, x, y, z, qw, qx, qy, qz) onto
    the same keys, at its recorded pace times ``--speed``."""
    from sitl_vehicle.codecs import MocapPose
    from sitl_vehicle.config.ros2 import MocapSource, default_topic
    from sitl_vehicle.ros2 import pose_out
    rows = []
    try:
        with open(args.file) as f:
            header = f.readline().strip().split(",")
            want = ["t_s", "body", "x", "y", "z", "qw", "qx", "qy", "qz"]
            if header != want:
                print(f"error: {args.file}: header must be {','.join(want)}", file=sys.stderr)
                return 2
            for i, line in enumerate(f, 2):
                parts = line.strip().split(",")
                if len(parts) != 9:
                    print(f"error: {args.file}:{i}: expected 9 fields", file=sys.stderr)
                    return 2
                try:
                    rows.append((float(parts[0]), parts[1], *map(float, parts[2:])))
                except ValueError as e:
                    print(f"error: {args.file}:{i}: {e}", file=sys.stderr)
                    return 2
    except OSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    zs = open_session(args.listen, args.connect or [], config=args.zenoh_config)
    pubs = {}
    seq = {}
    stop = []
    signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
    print(f"READY sitl-bridge replay {len(rows)} samples from {args.file}", flush=True)
    try:
        while True:
            t_wall0 = time.monotonic()
            t_rec0 = rows[0][0] if rows else 0.0
            for t, body, x, y, z, qw, qx, qy, qz in rows:
                if stop:
                    return 0
                delay = (t - t_rec0) / args.speed - (time.monotonic() - t_wall0)
                if delay > 0:
                    time.sleep(delay)
                if body not in pubs:            # own payload or ROS 2 (--mocap-format)
                    key, enc = pose_out(MocapSource(format=args.mocap_format,
                                                    layout=args.mocap_layout,
                                                    topic=default_topic(args.namespace, body),
                                                    name=body), args.namespace, body)
                    pubs[body] = (zs.declare_publisher(key), enc)
                seq[body] = seq.get(body, 0) + 1
                pub, enc = pubs[body]
                pub.put(enc(MocapPose(int(t * 1e6), seq[body], (x, y, z), (qw, qx, qy, qz))))
            if not args.loop:
                return 0
    finally:
        zs.close()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "replay":
        ap = argparse.ArgumentParser(prog="sitl-bridge replay")
        ap.add_argument("file")
        ap.add_argument("--namespace", default="sitl")
        ap.add_argument("--speed", type=float, default=1.0)
        ap.add_argument("--loop", action="store_true")
        ap.add_argument("--listen", action="append", default=[])
        ap.add_argument("--connect", action="append", default=[])
        ap.add_argument("--zenoh-config", help="a zenoh config file: in a secured session "
                        "the motion-capture source's, RUN/secure/zenoh-mocap.json5")
        ap.add_argument("--mocap-format", choices=("own", "ros2"), default="own",
                        help="publish the project's payload (own) or ROS 2 PoseStamped in "
                             "CDR, ENU, on /<namespace>/vrpn_mocap/<body>/pose (ros2)")
        ap.add_argument("--mocap-layout", choices=("ros2dds", "rmw_zenoh"), default="ros2dds",
                        help="with --mocap-format ros2: the zenoh key as "
                             "zenoh-bridge-ros2dds or rmw_zenoh make it")
        return replay(ap.parse_args(argv[1:]))
    ap = argparse.ArgumentParser(prog="sitl-bridge", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(CONFIG_DIR / "sitl" / "bridge.toml"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    # shortcuts for the most used keys
    ap.add_argument("--namespace")
    ap.add_argument("--vehicle-port", type=int)
    ap.add_argument("--gcs-port", type=int)
    ap.add_argument("--connect", action="append")
    ap.add_argument("--listen", action="append")
    ap.add_argument("--realtime", action="store_true",
                    help="wall-clock mode: no lockstep with the drone's ticks (a real "
                         "motion-capture feed)")
    ap.add_argument("--lockstep-timeout", type=float, default=DEFAULT_TIMEOUT_S,
                    help="wait this long (wall s) for a paused rover before declaring it "
                         f"lost (x0.75; default {DEFAULT_TIMEOUT_S:g})")
    args = ap.parse_args(argv)
    sets = list(args.set)
    if args.namespace:
        sets.append(f"identity.namespace={args.namespace}")
    if args.vehicle_port:
        sets.append(f"mavlink.vehicle_port={args.vehicle_port}")
    if args.gcs_port is not None:
        sets.append(f"mavlink.gcs_port={args.gcs_port}")
    if args.connect:
        sets.append("zenoh.connect=" + json.dumps(args.connect))
    if args.listen:
        sets.append("zenoh.listen=" + json.dumps(args.listen))
    try:
        cfg = load_bridge_sitl(args.config, sets)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not 0.1 <= args.lockstep_timeout <= 3600:
        print("error: --lockstep-timeout must be within [0.1, 3600] s", file=sys.stderr)
        return 2
    cfg["lockstep"] = not args.realtime
    if args.realtime:
        print(raise_for_wall_clock(), flush=True)
    cfg["rover_timeout_s"] = 0.75 * args.lockstep_timeout
    return Bridge(cfg).run()


if __name__ == "__main__":
    sys.exit(main())
