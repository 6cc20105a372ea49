"""``sitl-vehicle``: the simulated Pixhawk and the lockstep simulation.

    sitl-vehicle                      the drone, real time, with the defaults
    sitl-vehicle --speed 4            ... four times faster than real time
    sitl-vehicle rover                the ground rover (system id 2)
    sitl-vehicle sim configs/scenarios/paper_sec5.toml --seed 1 --out runs/sec5
    sitl-vehicle sim configs/scenarios/paper_sec5.toml --seeds 1-10 --out runs/sec5
    sitl-vehicle sim SCENARIO --set gains.observer.eps_rover=0.1 --gains FILE ...
    sitl-vehicle sweep configs/sweeps/speed_x_noise.toml [--workers N] [--out DIR]
    sitl-vehicle sweep SWEEP.toml --scheduler tcp://127.0.0.1:8786    (a Dask cluster)
    sitl-vehicle sweep --plot DIR     the figures and summary.md of a sweep's folder
    sitl-vehicle warm                 compile the compiled code once (numba's cache)

Exit codes: 0 every run succeeded (landed on the rover, or a hover completed),
1 some run did not, 2 bad input (a configuration error, named with file and key).
"""
from __future__ import annotations

import argparse
import math
import json
import statistics
import sys
from pathlib import Path

import numpy as np


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    if not out:
        raise argparse.ArgumentTypeError("no seeds")
    return out


def _write_run(res, out: Path, plots: bool) -> None:
    from sitl_vehicle.lockstep.plots import plot_run
    from sitl_vehicle.lockstep.record import COLUMNS
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(res.metrics, indent=2) + "\n")
    np.savez_compressed(out / "series.npz", series=res.series.astype(np.float32),
                        columns=np.array(COLUMNS))
    (out / "events.txt").write_text("".join(f"{t:8.3f} s  {m}\n" for t, m in res.events))
    from sitl_vehicle.flightlog.lockstep_mcap import write as write_mcap
    write_mcap(res.series, res.metrics, out / "flight.mcap")     # Foxglove, PlotJuggler
    if plots:
        plot_run(res.series, res.metrics, res.estimation_errors, out)


def cmd_warm(args) -> int:
    """Load numba's cache of the compiled code, or compile it once: on a fresh checkout
    every process that starts compiles what it runs (about 40 s of CPU each), side by
    side when many start together (the test suite, a sweep's workers, ``gcs up``). One
    paper_sec5 landing in the lockstep runs all of it that the processes and the
    lockstep use; afterwards a process starts in about a second."""
    import time
    from sitl_vehicle.config import CONFIG_DIR, load_scenario
    from sitl_vehicle.core.guidance import paper_reference_step
    from sitl_vehicle.lockstep.sim import run
    t0 = time.perf_counter()
    res = run(load_scenario(CONFIG_DIR / "scenarios" / "paper_sec5.toml"), 1)
    paper_reference_step(np.zeros(12), np.zeros(3))     # the drone process's own call
    print(f"compiled code ready in {time.perf_counter() - t0:.1f} s "
          f"(paper_sec5 seed 1: {res.metrics['exit_reason']})", flush=True)
    return 0


def _fmt(v, scale=1.0, unit=""):
    return "-" if v is None else f"{v * scale:.2f}{unit}"


def cmd_sim(args) -> int:
    from sitl_vehicle.config import ConfigError, load_scenario
    from sitl_vehicle.lockstep.sim import run
    from sitl_vehicle.world.setup import make_params
    try:
        sc = load_scenario(args.scenario, args.set, {"gains": args.gains,
                                                      "vehicle": args.vehicle,
                                                      "guidance": args.guidance})
        make_params(sc)                   # its [params] checked before anything flies
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    seeds = args.seeds if args.seeds else [args.seed]
    out = Path(args.out)
    results = []
    for seed in seeds:
        def progress(t, seed=seed):
            if args.verbose:
                print(f"  seed {seed}: t = {t:5.1f} s", file=sys.stderr, flush=True)
        res = run(sc, seed, progress=progress)
        m = res.metrics
        results.append(m)
        run_dir = out if len(seeds) == 1 else out / f"seed{seed:03d}"
        _write_run(res, run_dir, plots=not args.no_plots)
        print(f"{sc.name} seed {seed}: {m['exit_reason']}"
              f"  touchdown error {_fmt(m['touchdown_horizontal_error_m'], 100, ' cm')}"
              f"  speed {_fmt(m['touchdown_speed_mps'], 1, ' m/s')}"
              f"  t_touchdown {_fmt(m['t_touchdown_s'], 1, ' s')}"
              f"  tracking RMS {_fmt(m['tracking_rms_m'], 100, ' cm')}"
              f"  sigma_rho err {_fmt(m['sigma_rho_err_rms'])}"
              f"  ({m['realtime_factor']:.0f}x real time)  -> {run_dir}", flush=True)
    if len(seeds) > 1:
        summary = {"scenario": sc.name, "seeds": seeds,
                   "success_count": sum(bool(m["success"]) for m in results)}
        for key in ("touchdown_horizontal_error_m", "tracking_rms_m", "t_touchdown_s",
                    "touchdown_speed_mps", "sigma_rho_err_rms", "varsigma_xi_err_rms",
                    "max_tilt_deg", "motor_saturation_fraction",
                    "estimate_saturation_fraction"):
            vals = [m[key] for m in results if m.get(key) is not None]
            summary[key] = ({"median": statistics.median(vals), "min": min(vals),
                             "max": max(vals)} if vals else None)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        td = summary["touchdown_horizontal_error_m"]
        tr = summary["tracking_rms_m"]
        print(f"summary: {summary['success_count']}/{len(seeds)} succeeded; touchdown "
              f"error median {_fmt(td and td['median'], 100, ' cm')} "
              f"(max {_fmt(td and td['max'], 100, ' cm')}); tracking RMS median "
              f"{_fmt(tr and tr['median'], 100, ' cm')} -> {out / 'summary.json'}")
    return 0 if all(m["success"] for m in results) else 1


def cmd_sweep(args) -> int:
    from sitl_vehicle.sweep.runner import sweep_main
    return sweep_main(args, ["sweep", *args.argv])


def _sweep_parser(sub) -> None:
    w = sub.add_parser("sweep", help="Monte Carlo sweep of a scenario's landing envelope")
    w.add_argument("sweep", nargs="?", help="sweep TOML, e.g. configs/sweeps/speed_x_noise.toml")
    w.add_argument("--out", help="output folder (default runs/sweeps/<sweep name>); a "
                                 "re-run skips the runs already in its results.csv")
    w.add_argument("--workers", type=int, default=0, metavar="N",
                   help="local worker processes (default: one per core)")
    w.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask cluster (dask scheduler / dask worker) instead")
    w.add_argument("--plot", metavar="DIR", help="only draw the figures and summary.md of DIR")
    w.add_argument("--no-plots", action="store_true", help="skip the figures at the end")
    w.set_defaults(func=cmd_sweep)


def _process_args(p: argparse.ArgumentParser, default_config: str) -> None:
    from sitl_vehicle.config import CONFIG_DIR
    p.add_argument("--config", default=str(CONFIG_DIR / "sitl" / default_config),
                   help=f"process config (default configs/sitl/{default_config})")
    p.add_argument("--speed", type=parse_speed_arg, default=1.0,
                   help="speed factor: 4 runs four times faster than real time; 'max' as "
                        "fast as the machine allows (lockstep only)")
    p.add_argument("--realtime", action="store_true",
                   help="wall-clock mode: no lockstep (for a real motion-capture feed)")
    p.add_argument("--lockstep-timeout", type=float, default=20.0, metavar="S",
                   help="wait this long (wall s) for a paused bridge before declaring it "
                        "lost (default 20)")
    p.add_argument("--lockstep-wait", type=float, default=0.0, metavar="S",
                   help="at start, wait up to S (wall s) for the others (the drone for the "
                        "bridge, the rover for the drone's first tick); gcs up gives 60")
    p.add_argument("--log-dir", help="run folder for the .tlog and the truth log "
                                     "(default: the config's log.dir/<time>)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. identity.system_id=3")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--duration", type=float, help="stop after this much vehicle time (s)")
    p.add_argument("--mocap-format", choices=("own", "ros2"),
                   help="publish the motion capture as the project's payload (own) or as a "
                        "ROS 2 PoseStamped in CDR (ros2), as a real system through zenoh "
                        "(the config's [mocap_out])")
    p.add_argument("--mocap-layout", choices=("ros2dds", "rmw_zenoh"),
                   help="with --mocap-format ros2: the zenoh key as zenoh-bridge-ros2dds or "
                        "rmw_zenoh make it")
    p.add_argument("--scenario", help="fly in a scenario's world (configs/scenarios/*.toml): "
                                      "its vehicle, gains, initial state, disturbances, rover "
                                      "path and motion capture")


def parse_speed_arg(text: str) -> float:
    from sitl_vehicle.sync import parse_speed
    try:
        return parse_speed(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e) if "speed" in str(e) else
                                         f"--speed: {text!r} is not a number or 'max'")


def _check_clock(args) -> str | None:
    for key in ("format", "layout"):            # --mocap-format / --mocap-layout
        if getattr(args, f"mocap_{key}", None):
            args.set = [*args.set, f"mocap_out.{key}={getattr(args, f'mocap_{key}')}"]
    if args.realtime and not math.isfinite(args.speed):
        return "error: --speed max needs the lockstep (drop --realtime)"
    if not 0.1 <= args.lockstep_timeout <= 3600:
        return "error: --lockstep-timeout must be within [0.1, 3600] s"
    return None


def cmd_drone(args) -> int:
    err = _check_clock(args)
    if err:
        print(err, file=sys.stderr)
        return 2
    from sitl_vehicle.processes.drone import main_drone
    return main_drone(args)


def cmd_rover(args) -> int:
    err = _check_clock(args)
    if err:
        print(err, file=sys.stderr)
        return 2
    from sitl_vehicle.processes.rover import main_rover
    return main_rover(args)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sitl-vehicle", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    d = sub.add_parser("drone", help="the drone (what sitl-vehicle runs with no command)")
    _process_args(d, "drone.toml")
    d.add_argument("--params", help="parameter file to load at start; PREFLIGHT_STORAGE "
                                    "saves to it (default: params.txt in the run folder)")
    d.add_argument("--wait-gcs", action="store_true",
                   help="lockstep: hold vehicle time at 0 until a lockstep ground station "
                        "(gcs mission run) joins; gcs up --seed gives it")
    d.add_argument("--record-core", metavar="FILE",
                   help="record every input and output of the flight core (for replay)")
    d.set_defaults(func=cmd_drone)
    r = sub.add_parser("rover", help="the ground rover")
    _process_args(r, "rover.toml")
    r.set_defaults(func=cmd_rover)
    s = sub.add_parser("sim", help="fly a scenario in the lockstep simulation")
    s.add_argument("scenario", help="scenario TOML, e.g. configs/scenarios/paper_sec5.toml")
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--seeds", type=_seeds, help="several seeds: 1-10 or 1,3,5")
    s.add_argument("--out", default="runs/sim", help="output folder (default runs/sim)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key: mocap.position_std_m=1e-3, "
                        "gains.observer.eps_rover=0.1, vehicle.motor_tau_s=0.1, "
                        "guidance.landing.rule=paper_step")
    s.add_argument("--gains", help="gains file instead of the scenario's")
    s.add_argument("--vehicle", help="vehicle file instead of the scenario's")
    s.add_argument("--guidance", help="guidance file instead of the scenario's")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    s.add_argument("-v", "--verbose", action="store_true", help="progress every second")
    s.set_defaults(func=cmd_sim)
    _sweep_parser(sub)
    w = sub.add_parser("warm", help="compile the compiled code once (numba's cache): "
                                    "processes then start in about a second")
    w.set_defaults(func=cmd_warm)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0].startswith("-") and argv[0] not in ("-h", "--help"):
        argv = ["drone", *argv]
    args = build_parser().parse_args(argv)
    args.argv = argv[1:]
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
