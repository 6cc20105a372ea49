"""The flight log's channels (foxglove-sdk): one Context whose sinks are the MCAP file
and, when asked, the live Foxglove WebSocket server, so a file and a live view carry
the same channels. Times are vehicle time (ns); positions are NED in the frame ``ned``,
which ``/tf`` places under Foxglove's z-up ``world`` (ENU, REP 103), so the 3-D panel
shows up as up and the plots read the vehicle's own numbers.

| topic | schema | rate | what |
|---|---|---|---|
| /tf | foxglove.FrameTransforms | 10 Hz | world -> ned, ned -> drone, ned -> rover (truth) |
| /drone/truth, /rover/truth | foxglove.PoseInFrame | 100 Hz | the world's truth (live: the truth payload has no attitude, the motion capture's is shown) |
| /drone/mocap, /rover/mocap | foxglove.PoseInFrame | 100 Hz | the motion capture (as relayed) |
| /scene | foxglove.SceneUpdate | 10 Hz | drone, rover and platform, reference, z-offset target, trails |
| /drone/estimate | JSON | telemetry | the vehicle's position and velocity estimate beside the truth |
| /drone/ehgo | JSON | 10 Hz | the EHGO's disturbance and rover estimates (their truth beside, where known) |
| /vehicle/mode | JSON | 1 Hz | mode, armed, landed state |
| /supervisor/state | JSON | 2 Hz | the landing supervisor's phase, times, result |
| /mocap/stats | JSON | 1 Hz | the motion capture's rate and age per body (the bridge's statistics) |
"""
from __future__ import annotations

import json
import math
from collections import deque

S = math.sqrt(0.5)
Q_ENU_NED = (0.0, S, S, 0.0)          # w, x, y, z: NED vectors into ENU (pi about (1, 1, 0))
TRAIL_N, TRAIL_EVERY = 120, 3          # points of each trail: 36 s, a point every 0.3 s
SCENE_PERIOD_NS = 100_000_000
PLATFORM_M = (0.6, 0.6, 0.05)
JSON_TOPICS = ("/drone/estimate", "/drone/ehgo", "/vehicle/mode", "/supervisor/state",
               "/mocap/stats")
POSE_TOPICS = ("/drone/truth", "/rover/truth", "/drone/mocap", "/rover/mocap")


def _schema(example) -> dict:
    """A JSON schema from an example value (numbers, strings, lists, objects)."""
    if isinstance(example, bool):
        return {"type": "boolean"}
    if example is None:
        return {}
    if isinstance(example, (int, float)):
        return {"type": ["number", "null"]}
    if isinstance(example, str):
        return {"type": "string"}
    if isinstance(example, (list, tuple)):
        return {"type": "array", "items": _schema(example[0]) if example else {}}
    if isinstance(example, dict):
        return {"type": "object", "properties": {k: _schema(v) for k, v in example.items()}}
    return {}


class FlightLog:
    """``mcap_path``: write the channels there; ``port``: serve them live on
    ws://127.0.0.1:port. Either may be None."""

    def __init__(self, mcap_path=None, port: int | None = None, name: str = "ehgo-sitl"):
        import foxglove
        from foxglove import channels as fc
        self.fg = foxglove
        from foxglove import messages as fm
        self.m = fm
        self.ctx = foxglove.Context()
        self.writer = None if mcap_path is None else \
            foxglove.open_mcap(str(mcap_path), allow_overwrite=True, context=self.ctx)
        self.server = None if port is None else \
            foxglove.start_server(name=name, host="127.0.0.1", port=port, context=self.ctx)
        self.tf = fc.FrameTransformsChannel("/tf", context=self.ctx)
        self.poses = {t: fc.PoseInFrameChannel(t, context=self.ctx) for t in POSE_TOPICS}
        self.scene_ch = fc.SceneUpdateChannel("/scene", context=self.ctx)
        self.json: dict = {}
        self.counts: dict[str, int] = {}
        self.trails = {"drone": deque(maxlen=TRAIL_N), "rover": deque(maxlen=TRAIL_N)}
        self.last = {}                        # body -> (p, q) of its latest truth
        self.next_scene = -1
        self.n_scenes = 0
        self.reference = None                 # NED, when known
        self.target = None

    @property
    def port(self) -> int | None:
        return None if self.server is None else self.server.port

    # ------------------------------------------------------------------ helpers
    def _ts(self, t_ns: int):
        t_ns = max(0, int(t_ns))
        return self.m.Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)

    def _pose(self, p, q=(1.0, 0.0, 0.0, 0.0)):
        m = self.m
        return m.Pose(position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                      orientation=m.Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]),
                                               z=float(q[3])))

    def _count(self, topic: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1

    # ------------------------------------------------------------------ channels
    def pose(self, body: str, kind: str, t_ns: int, p_ned, q_wxyz=(1.0, 0.0, 0.0, 0.0)) -> None:
        """A body's truth or motion capture (kind 'truth' or 'mocap'), NED / FRD."""
        topic = f"/{body}/{kind}"
        if topic not in self.poses or not all(map(math.isfinite, (*p_ned, *q_wxyz))):
            return
        ts = self._ts(t_ns)
        self.poses[topic].log(self.m.PoseInFrame(timestamp=ts, frame_id="ned",
                                                 pose=self._pose(p_ned, q_wxyz)), log_time=int(t_ns))
        self._count(topic)
        if kind == "truth":
            self.last[body] = (tuple(p_ned), tuple(q_wxyz))
            if t_ns >= self.next_scene:
                self.scene(t_ns)

    def record(self, topic: str, t_ns: int, value: dict) -> None:
        """A JSON message on one of JSON_TOPICS (its schema from the first message)."""
        ch = self.json.get(topic)
        if ch is None:
            name = "ehgo_sitl" + topic.replace("/", ".")
            schema = self.fg.Schema(name=name, encoding="jsonschema",
                                    data=json.dumps(_schema(value)).encode())
            ch = self.json[topic] = self.fg.Channel(topic, schema=schema, message_encoding="json",
                                                    context=self.ctx)
        ch.log(value, log_time=max(0, int(t_ns)))
        self._count(topic)

    def scene(self, t_ns: int) -> None:
        """The 3-D scene (10 Hz): the frames, drone, rover and its platform, the
        reference and the z-offset target, and the trails."""
        m = self.m
        self.next_scene = t_ns + SCENE_PERIOD_NS
        ts = self._ts(t_ns)
        self.tf.log(m.FrameTransforms(transforms=[m.FrameTransform(
            timestamp=ts, parent_frame_id="world", child_frame_id="ned",
            translation=m.Vector3(), rotation=m.Quaternion(w=Q_ENU_NED[0], x=Q_ENU_NED[1],
                                                           y=Q_ENU_NED[2], z=Q_ENU_NED[3]))] + [
            m.FrameTransform(timestamp=ts, parent_frame_id="ned", child_frame_id=body,
                             translation=m.Vector3(x=p[0], y=p[1], z=p[2]),
                             rotation=m.Quaternion(w=q[0], x=q[1], y=q[2], z=q[3]))
            for body, (p, q) in self.last.items()]), log_time=int(t_ns))
        self._count("/tf")
        ents = []
        colors = {"drone": m.Color(r=0.1, g=0.4, b=1.0, a=1.0),
                  "rover": m.Color(r=0.2, g=0.2, b=0.2, a=1.0)}
        self.n_scenes += 1
        for body, (p, q) in self.last.items():
            if self.n_scenes % TRAIL_EVERY == 1 or TRAIL_EVERY == 1:
                self.trails[body].append(p)
            size = m.Vector3(x=0.35, y=0.35, z=0.08) if body == "drone" else \
                m.Vector3(x=PLATFORM_M[0], y=PLATFORM_M[1], z=PLATFORM_M[2])
            ents.append(m.SceneEntity(
                timestamp=ts, frame_id="ned", id=body,
                cubes=[m.CubePrimitive(pose=self._pose(p, q), size=size, color=colors[body])],
                lines=[m.LinePrimitive(
                    type=m.LinePrimitiveLineType.LineStrip, thickness=2.0,
                    scale_invariant=True, color=colors[body],
                    points=[m.Point3(x=a, y=b, z=c) for a, b, c in self.trails[body]])]))
        for name, p, color in (("reference", self.reference, m.Color(r=0.1, g=0.8, b=0.2, a=1)),
                               ("target", self.target, m.Color(r=1.0, g=0.5, b=0.0, a=1))):
            if p is not None:
                ents.append(m.SceneEntity(
                    timestamp=ts, frame_id="ned", id=name,
                    spheres=[m.SpherePrimitive(pose=self._pose(p),
                                               size=m.Vector3(x=0.08, y=0.08, z=0.08),
                                               color=color)]))
        self.scene_ch.log(m.SceneUpdate(entities=ents), log_time=int(t_ns))
        self._count("/scene")

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None
