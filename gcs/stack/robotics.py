"""The robotics-tools side of ``gcs up`` and ``gcs demo``: ROS 2 motion capture
(``--mocap-format ros2``: the vehicles' emulators publish ROS 2 PoseStamped in CDR, the
bridge reads them, the path a real ROS 2 motion-capture system takes through
zenoh-bridge-ros2dds or rmw_zenoh) and the flight log (``flight.mcap`` in the run
folder) with its live Foxglove server (``--foxglove [PORT]``). Hooks for
gcs/cli.py and gcs/stack/session.py."""
from __future__ import annotations

import sys
from pathlib import Path

FOXGLOVE_PORT = 8765


def add_up_args(p) -> None:
    """The options of ``gcs up`` (and ``gcs demo``) this module serves."""
    p.add_argument("--mocap-format", choices=("own", "ros2"), default=None,
                   help="the motion capture on zenoh: the project's payload (own, the "
                        "default) or ROS 2 geometry_msgs/msg/PoseStamped in CDR (ros2), "
                        "published by the vehicles and read by the bridge")
    p.add_argument("--mocap-layout", choices=("ros2dds", "rmw_zenoh"), default=None,
                   help="with --mocap-format ros2: zenoh keys as zenoh-bridge-ros2dds "
                        "(the topic) or rmw_zenoh (domain/topic/type/hash) make them")
    p.add_argument("--foxglove", nargs="?", type=int, const=-1, default=None,
                   metavar="PORT", help="serve the flight live to Foxglove on "
                   f"ws://127.0.0.1:PORT (default {FOXGLOVE_PORT} + the --instance); "
                   "layout: configs/foxglove/layout.json")
    p.add_argument("--no-mcap", action="store_true",
                   help="no flight.mcap (and no flight-log process) in the run folder")


def mocap_sets(args) -> tuple[list[str], list[str]]:
    """(--set for each vehicle, --set for the bridge) of --mocap-format / --mocap-layout."""
    veh, br = [], []
    fmt = scenario_format(args)
    for i, key in enumerate(("format", "layout")):
        v = getattr(args, f"mocap_{key}", None) or (fmt[i] if fmt else None)
        if v:
            veh.append(f"mocap_out.{key}={v}")
            br += [f"source.drone.{key}={v}", f"source.rover.{key}={v}"]
    return veh, br


def scenario_format(args) -> tuple[str, str] | None:
    """The [mocap_out] of the scenario of ``gcs up --scenario`` (the bridge follows it)."""
    if not getattr(args, "scenario", None):
        return None
    from sitl_vehicle.config import ConfigError, load_scenario
    try:
        return load_scenario(args.scenario).mocap_format
    except (ConfigError, OSError):
        return None               # (the vehicle says why, with the file and the key)


def apply(args, drone: list[str], rover: list[str], bridge: list[str]) -> None:
    """Add this module's --set options to the processes' command lines (in place)."""
    veh, br = mocap_sets(args)
    for kv in veh:
        drone += ["--set", kv]
        rover += ["--set", kv]
    for kv in br:
        bridge += ["--set", kv]


def recorder_argv(args, ports: dict, run_dir: Path, zenoh_proto: str = "tcp",
                  zenoh_config: str | None = None) -> list[str] | None:
    """The flight-log process (sitl_vehicle/flightlog/live.py): flight.mcap in the run
    folder and, with --foxglove, the live server; None with --no-mcap and no server."""
    port = getattr(args, "foxglove", None)
    if port == -1:                  # --foxglove without a port
        port = FOXGLOVE_PORT + (getattr(args, "instance", 0) or 0)
    if getattr(args, "no_mcap", False) and port is None:
        return None
    argv = [sys.executable, "-m", "sitl_vehicle.flightlog.live", "--namespace", "sitl",
            "--connect", f"{zenoh_proto}/127.0.0.1:{ports['z_bridge']}",
            "--mavlink", f"127.0.0.1:{ports['gcs_clients']}"]
    if not getattr(args, "no_mcap", False):
        argv += ["--mcap", str(run_dir / "flight.mcap")]
    if port is not None:
        argv += ["--foxglove", str(port)]
    if zenoh_config:
        argv += ["--zenoh-config", zenoh_config]
    return argv


def announce(session: dict) -> str | None:
    """Where the live Foxglove view is (the flight-log process's READY line), said."""
    from gcs.common import say
    p = next((p for p in session.get("procs", []) if p["name"] == "flightlog"), None)
    if p is None:
        return None
    try:
        text = Path(p["log"]).read_text(errors="replace")
    except OSError:
        return None
    url = next((w.split("=", 1)[1] for line in text.splitlines() if line.startswith("READY")
                for w in line.split() if w.startswith("foxglove=")), None)
    if url:
        say(f"  foxglove: open a Foxglove WebSocket connection to {url}, layout "
            "configs/foxglove/layout.json")
    return url
