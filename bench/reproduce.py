"""Reproduce the paper's claims in the lockstep simulation and print the README table.

    python bench/reproduce.py [--seeds 1-5] [--only a,c] [--json out.json]

Each row is the same as one ``sitl-vehicle sim`` command (printed with it), run
in-process for speed; figures are medians over the seeds (min-max in brackets).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl_vehicle.cli import _seeds  # noqa: E402
from sitl_vehicle.config import load_scenario  # noqa: E402
from sitl_vehicle.lockstep.sim import run  # noqa: E402

PAPER = "configs/gains/paper.toml"
NOISE_1MM = ["mocap.position_std_m=1e-3", "rover.mocap.position_std_m=1e-3",
             "attitude_estimate.noise_std_deg=0.5"]
NOISE_0 = ["mocap.position_std_m=0", "rover.mocap.position_std_m=0",
           "attitude_estimate.noise_std_deg=0"]


def tau(t):
    return [f"vehicle.motor_tau_s={t}", f"gains.observer.motor_tau_s={t}"]


def eps(e, r=None, c=None):
    return [f"gains.observer.eps_translational={e}",
            f"gains.observer.eps_rotational={r if r is not None else e}",
            f"gains.observer.eps_rover={c if c is not None else e}"]


# (claim, label, scenario, gains file or None, overrides)
ROWS = [
    ("a", "paper's law (Table 2), paper's step rule", "paper_sec5", PAPER,
     ["guidance.landing.rule=paper_step"]),
    ("a", "paper's law, offset ramped out at first crossing", "paper_sec5", PAPER,
     ["guidance.landing.rule=ramp"]),
    ("a", "paper's law, shaped rule (dwell + pause)", "paper_sec5", PAPER, []),
    ("a", "our controller, paper's step rule", "paper_sec5", None,
     ["guidance.landing.rule=paper_step"]),
    ("a", "our controller, ramp rule", "paper_sec5", None, ["guidance.landing.rule=ramp"]),
    ("a", "our controller, shaped rule (default)", "paper_sec5", None, []),
    ("b", "paper's law, no measurement noise", "paper_sec5", PAPER, NOISE_0),
    ("b", "our controller, no measurement noise", "paper_sec5", None, NOISE_0),
    ("c", "paper's law, tau_m 0.059, with rotor model", "paper_sec5", PAPER, tau(0.059)),
    ("c", "paper's law, tau_m 0.059, w_hat = w_des", "paper_sec5", PAPER,
     tau(0.059) + ["gains.observer.actuator_model=false"]),
    ("c", "paper's law, tau_m 0.10, with rotor model", "paper_sec5", PAPER, tau(0.10)),
    ("c", "paper's law, tau_m 0.10, w_hat = w_des", "paper_sec5", PAPER,
     tau(0.10) + ["gains.observer.actuator_model=false"]),
    ("c", "paper's law, tau_m 0.15, with rotor model", "paper_sec5", PAPER, tau(0.15)),
    ("c", "paper's law, tau_m 0.15, w_hat = w_des", "paper_sec5", PAPER,
     tau(0.15) + ["gains.observer.actuator_model=false"]),
    ("d", "our controller, observer tau_m x2 (0.118 s)", "paper_sec5", None,
     ["gains.observer.motor_tau_s=0.118"]),
    ("d", "our controller, observer tau_m x0.5 (0.030 s)", "paper_sec5", None,
     ["gains.observer.motor_tau_s=0.0295"]),
    ("d", "paper's law, observer tau_m x2", "paper_sec5", PAPER,
     ["gains.observer.motor_tau_s=0.118"]),
    ("e", "our controller, eps 0.01", "paper_sec5", None, eps(0.01)),
    ("e", "our controller, eps 0.02", "paper_sec5", None, eps(0.02)),
    ("e", "our controller, eps 0.05", "paper_sec5", None, eps(0.05)),
    ("e", "paper's law, eps 0.01", "paper_sec5", PAPER, eps(0.01)),
    ("e", "paper's law, eps 0.05", "paper_sec5", PAPER, eps(0.05)),
    ("f", "position noise 10 um, attitude 0.1 deg", "paper_sec5", None,
     ["attitude_estimate.noise_std_deg=0.1"]),
    ("f", "position noise 100 um, attitude 0.2 deg", "paper_sec5", None,
     ["mocap.position_std_m=1e-4", "rover.mocap.position_std_m=1e-4"]),
    ("f", "position noise 1 mm, attitude 0.2 deg", "paper_sec5", None,
     ["mocap.position_std_m=1e-3", "rover.mocap.position_std_m=1e-3"]),
    ("f", "position noise 10 um, attitude 0.5 deg", "paper_sec5", None,
     ["attitude_estimate.noise_std_deg=0.5"]),
    ("f", "position noise 10 um, attitude 1 deg", "paper_sec5", None,
     ["attitude_estimate.noise_std_deg=1.0"]),
    ("f", "1 mm / 0.5 deg, eps 0.02 everywhere", "paper_sec5", None, NOISE_1MM),
    ("f", "1 mm / 0.5 deg, eps 0.07 / 0.04 / 0.07 (realistic_mocap)", "realistic_mocap",
     None, []),
    ("g", "experiment_like, our controller", "experiment_like", None, []),
    ("g", "experiment_like, paper's law, ramp rule", "experiment_like", PAPER,
     ["guidance.landing.rule=ramp"]),
]


def summarize(ms: list[dict]) -> dict:
    def med(key, scale=1.0):
        vals = [m[key] * scale for m in ms if m.get(key) is not None]
        if not vals:
            return None
        return (statistics.median(vals), min(vals), max(vals))
    return {"n": len(ms), "landed": sum(m["exit_reason"] == "landed_on_rover" for m in ms),
            "reasons": sorted({m["exit_reason"] for m in ms}),
            "td_cm": med("touchdown_horizontal_error_m", 100),
            "trk_cm": med("tracking_rms_m", 100), "t_td": med("t_touchdown_s"),
            "sig": med("sigma_rho_err_rms"), "vs": med("varsigma_xi_err_rms"),
            "est_sat": med("estimate_saturation_fraction", 100),
            "mot_sat": med("motor_saturation_fraction", 100), "tilt": med("max_tilt_deg")}


def fmt(v, nd=1):
    if v is None:
        return "-"
    a, lo, hi = v
    return f"{a:.{nd}f} [{lo:.{nd}f}-{hi:.{nd}f}]"


def command(scen, gains, ov, seeds_txt):
    parts = [f"sitl-vehicle sim configs/scenarios/{scen}.toml --seeds {seeds_txt}"]
    if gains:
        parts.append(f"--gains {gains}")
    parts += [f"--set {o}" for o in ov]
    return " ".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--only", default="", help="claims to run, e.g. a,c")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    seeds = _seeds(args.seeds)
    only = set(args.only.split(",")) - {""}
    out = []
    print("| claim | configuration | landed | touchdown error (cm) | tracking RMS (cm) | "
          "sigma_rho err RMS (m/s^2) | est. at bound (% ticks) | motors at limit (% ticks) |")
    print("|---|---|---|---|---|---|---|---|")
    for claim, label, scen, gains, ov in ROWS:
        if only and claim not in only:
            continue
        sc = load_scenario(ROOT / "configs" / "scenarios" / f"{scen}.toml", ov,
                           {"gains": ROOT / gains if gains else None})
        ms = [run(sc, s).metrics for s in seeds]
        s = summarize(ms)
        reasons = "" if s["landed"] == s["n"] else f" ({', '.join(s['reasons'])})"
        print(f"| {claim} | {label} | {s['landed']}/{s['n']}{reasons} | {fmt(s['td_cm'])} | "
              f"{fmt(s['trk_cm'])} | {fmt(s['sig'], 3)} | {fmt(s['est_sat'])} | "
              f"{fmt(s['mot_sat'])} |", flush=True)
        out.append({"claim": claim, "label": label,
                    "command": command(scen, gains, ov, args.seeds), **s})
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    print("\ncommands:")
    for o in out:
        print(f"  ({o['claim']}) {o['label']}:\n      {o['command']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
