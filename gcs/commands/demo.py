"""``gcs demo``: the whole story, unattended. Start vehicle, rover and bridge, take off,
hover, request the landing on the moving rover, print the result, write the plots,
stop everything."""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from gcs.commands.actions import do_takeoff, land_on_rover
from gcs.common import EXIT_FAILED, EXIT_OK, CliError, say
from gcs.protocol.link import VehicleTimer
from gcs.commands.logs import plot_run
from gcs.commands.mission import in_lockstep
from gcs.stack.session import (cmd_down, held, link_for, save_session, session_path, speed_text,
                      start_system)
from gcs.stack.robotics import announce
from gcs.stack.supervisor import close_zenoh

ROBOTICS_KEYS = ("mocap_format", "mocap_layout", "foxglove", "no_mcap")   # robotics.py


def cmd_demo(args) -> int:
    sess_path = session_path(args)
    up = argparse.Namespace(speed=args.speed, run_dir=args.run_dir, port_offset=args.port_offset,
                            instance=args.instance, out=args.out,
                            rover_mode="AUTO", drone_config=None, rover_config=None,
                            set_drone=None, set_rover=None, set_bridge=None, signing_key=None,
                            secure=args.secure,
                            scenario=None, realtime=args.realtime, seed=args.seed,
                            lockstep_timeout=args.lockstep_timeout,
                            **{k: getattr(args, k, None) for k in ROBOTICS_KEYS})
    t0 = time.monotonic()
    say(f"demo: starting vehicle, rover (figure eight, ~0.3 m/s) and bridge at "
        f"{speed_text(args.speed)} ({'wall clock' if args.realtime else 'lockstep'}) ...")
    session = start_system(up)
    save_session(sess_path, session)
    g = link_for(session)
    rc = EXIT_FAILED
    try:
        say(f"demo: up in {time.monotonic() - t0:.1f} s; logs in {session['run_dir']}")
        announce(session)                       # --foxglove: where to connect

        def fly():
            do_takeoff(session, g, session["drone_id"], args.alt)
            hover_s = 3.0
            timer = VehicleTimer(g, session["drone_id"], hover_s)
            while not timer.expired():
                g.drain(0.05)
            say(f"demo: hovered {hover_s:g} s; requesting the landing on the moving rover")
            land_on_rover(session, g, session["drone_id"], wait=True)
        if held(session):           # vehicle time starts with a lockstep ground station
            in_lockstep(session, g, fly)
        else:
            fly()
        rc = EXIT_OK
    except CliError as e:
        say(f"demo: FAILED: {e}")
    finally:
        g.close()
        close_zenoh()
        cmd_down(argparse.Namespace(session=str(sess_path), instance=args.instance))
    for f in plot_run(Path(session["run_dir"])):
        say(f"demo: wrote {f}")
    say(f"demo: {'done' if rc == EXIT_OK else 'failed'} in {time.monotonic() - t0:.1f} s")
    return rc
