"""The rover from the ground station: keyboard teleop through MANUAL_CONTROL, and the
scripted paths (the rover's custom command CMD_SET_PATH, README)."""
from __future__ import annotations

import select
import sys
import time

from sitl_vehicle.core.modes import MavResult
from sitl_vehicle.world.path_codes import CMD_SET_PATH

from gcs.commands.choices import PATHS, ROVER_MODES
from gcs.common import EXIT_OK, BadInput, CliError, Refused, say
from gcs.stack.session import with_link



def cmd_rover(args) -> int:
    """``gcs rover drive`` and ``gcs rover path NAME``."""
    def run(session, g, rid):
        if args.action == "path":
            return set_path(g, rid, args.name, args.speed, args.size)
        return drive(g, rid, args.duration)
    return with_link(args, run, role="rover")


def set_path(g, rover_id: int, name: str, speed: float, size: float) -> int:
    if speed <= 0 or size <= 0:
        raise BadInput("--speed and --size must be positive")
    res = g.command(CMD_SET_PATH, PATHS[name], speed, size, sysid=rover_id)
    if res != MavResult.ACCEPTED:
        raise Refused(f"the rover refused the path: {g.reason or res}", g.reason or str(res))
    say(f"rover: {name} at {speed:g} m/s, size {size:g} m (AUTO)")
    return EXIT_OK


def drive(g, rover_id: int, duration: float | None = None) -> int:
    """w/s: north/south, a/d: west/east, space: stop, q: quit. Keys set the stick;
    it is sent at 20 Hz (the rover stops 0.5 s after the last message)."""
    if g.set_mode(*ROVER_MODES["MANUAL"], sysid=rover_id) != MavResult.ACCEPTED:
        raise CliError(f"the rover refused MANUAL: {g.reason}")
    tty = sys.stdin.isatty()
    old = None
    if tty:
        import termios
        import tty as tty_mod
        old = termios.tcgetattr(sys.stdin)
        tty_mod.setcbreak(sys.stdin.fileno())
    say("rover teleop: w/s north/south, a/d west/east, space stop, q quit")
    x = y = 0
    t0 = time.monotonic()
    try:
        while duration is None or time.monotonic() - t0 < duration:
            r, _, _ = select.select([sys.stdin], [], [], 0.05)
            if r:
                ch = sys.stdin.read(1)
                if ch == "" or ch == "q":
                    break
                step = {"w": (500, 0), "s": (-500, 0), "d": (0, 500), "a": (0, -500)}
                if ch in step:
                    x = max(-1000, min(1000, x + step[ch][0]))
                    y = max(-1000, min(1000, y + step[ch][1]))
                elif ch == " ":
                    x = y = 0
            g.m.mav.manual_control_send(rover_id, x, y, 500, 0, 0)
            g.pump(0.0)
    finally:
        if old is not None:
            import termios
            termios.tcsetattr(sys.stdin, termios.TCSADRAIN, old)
        g.set_mode(*ROVER_MODES["HOLD"], sysid=rover_id)
    say("rover: HOLD")
    return EXIT_OK
