"""Reproduce the paper's claims in the lockstep simulation: the README table, one PNG
per claim, and the commands.

    python bench/reproduce.py [--seeds 1-5] [--only a,c,h,fig9] [--first N]
                              [--guidance FILE] [--out runs/reproduce] [--json out.json]

Each configuration is flown twice per seed, as two ``sitl-vehicle sim`` commands
(printed with it) run in-process: the landing run gives landed / touchdown error; the
tracking run (the same with ``--set guidance.landing.rule=follow``: no handoff) gives
tracking RMS, both estimation errors and the saturation fractions over one fixed window
for every row, 10-30 s (metrics.FIXED_WINDOW_S). Hover rows (the Fig. 1 setup) are
one run, measured from 1 s to its end. Figures are medians over the seeds (min-max in
brackets). ``--guidance`` replaces every row's guidance file (for a quick check).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench import paper_figs  # noqa: E402
from sitl_vehicle.cli import _seeds  # noqa: E402
from sitl_vehicle.config import load_scenario  # noqa: E402
from sitl_vehicle.lockstep.metrics import FIXED_WINDOW_S  # noqa: E402
from sitl_vehicle.lockstep.rotational import simulate_rotational  # noqa: E402
from sitl_vehicle.lockstep.sim import run  # noqa: E402

PAPER = "configs/gains/paper.toml"
PG = "configs/guidance_paper.toml"
FOLLOW = "guidance.landing.rule=follow"
# the tuned controller before "Robust by default": eps and gamma as in the file, no envelope
FIXED_EPS = ["gains.observer.eps_schedule=false", "gains.envelope.enabled=false",
             "gains.translational.gamma_schedule=false"]
FIG1_BOUND = 3.0          # SAT_VARSIG of configs/scenarios/fig1_rotational.toml
NOISE_1MM = ["mocap.position_std_m=1e-3", "rover.mocap.position_std_m=1e-3",
             "attitude_estimate.noise_std_deg=0.5"]
NOISE_0 = ["mocap.position_std_m=0", "rover.mocap.position_std_m=0",
           "attitude_estimate.noise_std_deg=0"]
CLAIMS = {"a": "Fig. 2: lands on the moving rover", "b": "Fig. 3: disturbance estimation",
          "c": "Fig. 1: rotor model in the observer", "d": "tau_m in the observer x2",
          "e": "epsilon", "f": "measurement noise", "g": "Figs. 6-8: the experiment",
          "h": "held out: seeds 11-30 and two untuned scenarios",
          "fig9": "Fig. 9: several starts and rover paths"}


def tau(t):
    return [f"vehicle.motor_tau_s={t}", f"gains.observer.motor_tau_s={t}"]


def eps(e, r=None, c=None):
    return [f"gains.observer.eps_translational={e}",
            f"gains.observer.eps_rotational={r if r is not None else e}",
            f"gains.observer.eps_rover={c if c is not None else e}"]


# (claim, label, scenario, gains file or None, guidance file or None, overrides);
# every row with the paper's law flies the paper's approach (configs/guidance_paper.toml)
ROWS = [
    ("a", "**the paper as written**: its law (Table 2), approach and step rule", "paper_sec5",
     PAPER, PG, []),
    ("a", "paper's law and approach, offset ramped out at first crossing", "paper_sec5",
     PAPER, PG, ["guidance.landing.rule=ramp"]),
    ("a", "paper's law and approach, shaped rule (dwell + pause)", "paper_sec5", PAPER, PG,
     ["guidance.landing.rule=shaped", "guidance.landing.final_offset_m=0.3"]),
    ("a", "paper's law, our approach filter, paper's step rule", "paper_sec5", PAPER, None,
     ["guidance.landing.rule=paper_step"]),
    ("a", "our controller, paper's step rule", "paper_sec5", None, None,
     ["guidance.landing.rule=paper_step"]),
    ("a", "our controller, ramp rule", "paper_sec5", None, None, ["guidance.landing.rule=ramp"]),
    ("a", "our controller, shaped rule (default)", "paper_sec5", None, None, []),
    ("b", "paper's law, no measurement noise", "paper_sec5", PAPER, PG, NOISE_0),
    ("b", "our controller, no measurement noise", "paper_sec5", None, None, NOISE_0),
] + [("c", f"Fig. 1 setup, tau_m {t}, " + ("with rotor model" if m else "w_hat = w_des"),
       "fig1_rotational", None, None, tau(t) + [f"gains.observer.actuator_model={str(m).lower()}"])
      for t in (0.059, 0.10, 0.15) for m in (True, False)] + [
    ("c", "paper's law, tau_m 0.059, with rotor model", "paper_sec5", PAPER, PG, tau(0.059)),
    ("c", "paper's law, tau_m 0.059, w_hat = w_des", "paper_sec5", PAPER, PG,
     tau(0.059) + ["gains.observer.actuator_model=false"]),
    ("c", "paper's law, tau_m 0.10, with rotor model", "paper_sec5", PAPER, PG, tau(0.10)),
    ("c", "paper's law, tau_m 0.10, w_hat = w_des", "paper_sec5", PAPER, PG,
     tau(0.10) + ["gains.observer.actuator_model=false"]),
    ("c", "paper's law, tau_m 0.15, with rotor model", "paper_sec5", PAPER, PG, tau(0.15)),
    ("c", "paper's law, tau_m 0.15, w_hat = w_des", "paper_sec5", PAPER, PG,
     tau(0.15) + ["gains.observer.actuator_model=false"]),
    ("d", "our controller, observer tau_m x2 (0.118 s)", "paper_sec5", None, None,
     ["gains.observer.motor_tau_s=0.118"]),
    ("d", "our controller, observer tau_m x0.5 (0.030 s)", "paper_sec5", None, None,
     ["gains.observer.motor_tau_s=0.0295"]),
    ("d", "paper's law, observer tau_m x2", "paper_sec5", PAPER, PG,
     ["gains.observer.motor_tau_s=0.118"]),
    ("e", "our controller, eps 0.01 fixed", "paper_sec5", None, None, eps(0.01) + FIXED_EPS),
    ("e", "our controller, eps 0.02 fixed", "paper_sec5", None, None, eps(0.02) + FIXED_EPS),
    ("e", "our controller, eps 0.05 fixed", "paper_sec5", None, None, eps(0.05) + FIXED_EPS),
    ("e", "paper's law, eps 0.01", "paper_sec5", PAPER, PG, eps(0.01)),
    ("e", "paper's law, eps 0.05", "paper_sec5", PAPER, PG, eps(0.05)),
] + [("f", f"{label}, {how}", "paper_sec5", None, None, ov + extra)
      for label, ov in (
          ("position noise 10 um, attitude 0.1 deg", ["attitude_estimate.noise_std_deg=0.1"]),
          ("position noise 100 um, attitude 0.2 deg",
           ["mocap.position_std_m=1e-4", "rover.mocap.position_std_m=1e-4"]),
          ("position noise 1 mm, attitude 0.2 deg",
           ["mocap.position_std_m=1e-3", "rover.mocap.position_std_m=1e-3"]),
          ("1 mm / 0.5 deg", NOISE_1MM))
      for how, extra in (("the paper's observer (eps 0.02 fixed, no envelope)", FIXED_EPS),
                         ("eps and gamma scheduled on the measured noise (default)", []))] + [
    ("f", "position noise 10 um, attitude 0.5 deg", "paper_sec5", None, None,
     ["attitude_estimate.noise_std_deg=0.5"]),
    ("f", "position noise 10 um, attitude 1 deg", "paper_sec5", None, None,
     ["attitude_estimate.noise_std_deg=1.0"]),
    ("f", "1 mm / 0.5 deg, eps 0.07 / 0.04 / 0.07 fixed (realistic_mocap)", "realistic_mocap",
     None, None, []),
    ("g", "experiment_like, our controller", "experiment_like", None, None, []),
    ("g", "experiment_like, the paper as written", "experiment_like", PAPER, PG, []),
    ("g", "experiment_like, paper's law and approach, ramp rule", "experiment_like", PAPER, PG,
     ["guidance.landing.rule=ramp"]),
]

# held out: the headline settings on seeds nobody tuned on, and on two
# scenarios written and committed before their first run; (row, seeds)
HELD_OUT = [
    (("h", "our controller, shaped rule (default)", "paper_sec5", None, None, []), "11-30"),
    (("h", "the paper as written", "paper_sec5", PAPER, PG, []), "11-30"),
    (("h", "1 mm / 0.5 deg, eps 0.07 / 0.04 / 0.07 (realistic_mocap)", "realistic_mocap",
      None, None, []), "11-30"),
    (("h", "experiment_like, our controller", "experiment_like", None, None, []), "11-30"),
    (("h", "heldout_circle, our controller", "heldout_circle", None, None, []), "1-5"),
    (("h", "heldout_circle, the paper as written", "heldout_circle", PAPER, PG, []), "1-5"),
    (("h", "heldout_random, our controller", "heldout_random", None, None, []), "1-5"),
    (("h", "heldout_random, the paper as written", "heldout_random", PAPER, PG, []), "1-5"),
]

# Fig. 9: experiment_like from several starts on several figure-eight paths, seed 1
FIG9 = [("start [-1.5, 0.5], eight 1.2 m / 20 s", []),
        ("start [1.5, -1.0], eight 0.8 m / 16 s", [
            "initial.position_ned_m=[1.5,-1.0,-1.8]", "rover.figure8.size_m=0.8",
            "rover.figure8.period_s=16", "rover.figure8.center_ned_m=[0.5,0.5]"]),
        ("start [0.0, 1.8], eight 1.5 m / 25 s", [
            "initial.position_ned_m=[0.0,1.8,-1.3]", "rover.figure8.size_m=1.5",
            "rover.figure8.period_s=25", "rover.figure8.center_ned_m=[-0.5,0.0]"]),
        ("start [-1.0, -1.5], eight 1.0 m / 14 s", [
            "initial.position_ned_m=[-1.0,-1.5,-2.0]", "rover.figure8.size_m=1.0",
            "rover.figure8.period_s=14", "rover.figure8.center_ned_m=[0.0,-0.5]"])]




def load(scen, gains, guidance, ov):
    return load_scenario(ROOT / "configs" / "scenarios" / f"{scen}.toml", ov,
                         {"gains": ROOT / gains if gains else None,
                          "guidance": ROOT / guidance if guidance else None})


def fly_row(row, seeds, guidance_all=None, keep_first=False):
    """The landing and tracking runs of one row over the seeds: (metrics pairs, the
    first seed's two SimResults if ``keep_first``)."""
    _, _, scen, gains, guidance, ov = row
    guidance = guidance_all or guidance
    sc = load(scen, gains, guidance, ov)
    hover = sc.mission_kind != "land_on_rover"
    sc_t = sc if hover else load(scen, gains, guidance, ov + [FOLLOW])
    pairs, kept = [], None
    for i, s in enumerate(seeds):
        land = run(sc, s)
        trk = land if hover else run(sc_t, s)
        pairs.append((land.metrics, trk.metrics))
        if keep_first and i == 0:
            kept = (land, trk)
    return pairs, kept


def summarize(pairs: list[tuple[dict, dict]]) -> dict:
    def med(ms, key, scale=1.0):
        vals = [m[key] * scale for m in ms if m.get(key) is not None]
        if not vals:
            return None
        return (statistics.median(vals), min(vals), max(vals))
    lm, tm = [p[0] for p in pairs], [p[1] for p in pairs]
    # a touchdown error only for the runs that landed on the rover: any contact (a
    # crash, the ground) is a touchdown event, metres off
    landed = [m for m in lm if m["exit_reason"] == "landed_on_rover"]
    return _summary(lm, tm, landed, med)


def _summary(lm, tm, landed, med) -> dict:
    hover = lm[0]["t_request_s"] is None
    pre = "" if hover else "fixed_"      # hover rows: their own window, 1 s to the end
    trk = "tracking_rms_m" if hover else "fixed_tracking_rms_m"
    return {"n": len(lm), "landed": sum(m["exit_reason"] == "landed_on_rover" for m in lm),
            "hover": hover, "reasons": sorted({m["exit_reason"] for m in lm}),
            "td_cm": med(landed, "touchdown_horizontal_error_m", 100),
            "t_td": med(landed, "t_touchdown_s"),
            "fx_trk_cm": med(tm, trk, 100),
            "fx_sig": med(tm, pre + "sigma_rho_err_rms" if pre else "sigma_rho_err_rms"),
            "fx_vs": med(tm, pre + "varsigma_xi_err_rms" if pre else "varsigma_xi_err_rms"),
            "fx_est_sat": med(tm, pre + "estimate_saturation_fraction", 100),
            "fx_mot_sat": med(tm, pre + "motor_saturation_fraction", 100),
            "tracking_exits": sorted({m["exit_reason"] for m in tm})}


def fmt(v, nd=1):
    if v is None:
        return "-"
    a, lo, hi = v
    return f"{a:.{nd}f} [{lo:.{nd}f}-{hi:.{nd}f}]"


def command(row, seeds_txt, guidance_all=None):
    _, _, scen, gains, guidance, ov = row
    guidance = guidance_all or guidance
    parts = [f"sitl-vehicle sim configs/scenarios/{scen}.toml --seeds {seeds_txt}"]
    if gains:
        parts.append(f"--gains {gains}")
    if guidance:
        parts.append(f"--guidance {guidance}")
    parts += [f"--set {o}" for o in ov]
    return " ".join(parts)


def table_line(row, s) -> str:
    claim, label = row[0], row[1]
    if s["hover"]:
        landed = "hover"
    else:
        landed = f"{s['landed']}/{s['n']}" + (
            "" if s["landed"] == s["n"] else f" ({', '.join(s['reasons'])})")
    return (f"| {claim} | {label} | {landed} | {fmt(s['td_cm'])} | {fmt(s['fx_trk_cm'])} | "
            f"{fmt(s['fx_sig'], 3)} | {fmt(s['fx_vs'], 1)} | {fmt(s['fx_est_sat'])} | "
            f"{fmt(s['fx_mot_sat'])} |")


HEADER = ("| claim | configuration | landed | touchdown error, landings on the rover (cm) | tracking RMS 10-30 s (cm) | "
          "sigma_rho err RMS (m/s^2) | varsigma_xi err RMS (rad/s^2) | est. at bound (% ticks) | "
          "motors at limit (% ticks) |\n|---|---|---|---|---|---|---|---|---|")


def claim_figures(claim, results, out: Path) -> list[Path]:
    """The PNG of a claim (and Figs. 6-8 for g) from its rows' results."""
    rows = [r for r in results if r["claim"] == claim]
    title = f"({claim}) {CLAIMS[claim]}: median [min-max] over the seeds"
    paths = [paper_figs.rows_summary(rows, title, out / f"claim_{claim}_rows.png")]
    kept = {r["label"]: r["_kept"] for r in rows if r.get("_kept")}
    if claim == "a" and kept:
        runs = [(SHORT.get(lab, lab), k[0]) for lab, k in kept.items()]
        paths.append(paper_figs.fig2_landings(runs, out / "fig2_landings.png"))
    headline = [r["_kept"] for r in results if r["label"] == KEEP["a"][1] and r.get("_kept")]
    if claim == "b" and (headline or kept):
        k = headline[0] if headline else next(iter(kept.values()))
        paths.append(paper_figs.fig3_estimation(k[1], FIXED_WINDOW_S, out / "fig3_estimation.png"))
    if claim == "c":
        runs = [(float(lab.split("tau_m ")[1].split(",")[0]), "rotor model" in lab, k[0])
                for lab, k in kept.items() if lab.startswith("Fig. 1")]
        if runs:
            paths.append(paper_figs.fig1_rotational(runs, FIG1_BOUND, out / "fig1_rotational.png"))
    if claim == "g" and kept:
        k = next(iter(kept.values()))
        paths.append(paper_figs.fig6_tracking(k[0], out / "fig6_tracking.png"))
        paths.append(paper_figs.fig7_8_estimates(k[0], out / "fig7_8_estimates.png"))
    return paths


SHORT = {"**the paper as written**: its law (Table 2), approach and step rule":
         "the paper as written", "our controller, shaped rule (default)": "ours (default)"}
KEEP = {"a": ("**the paper as written**: its law (Table 2), approach and step rule",
              "our controller, shaped rule (default)"),
        "b": ("our controller, no measurement noise",), "g": ("experiment_like, our controller",)}


def fig1_alone(out: Path) -> Path:
    """Fig. 1 in the paper's setup: the rotational subsystem alone (lockstep/
    rotational.py), with and without the rotor model at each tau_m; prints its table."""
    print("\nFig. 1, rotational subsystem alone (no translation, no disturbance, "
          f"bound {FIG1_BOUND:g} rad/s^2, 0-10 s):\n| tau_m (s) | observer | "
          "est. at bound (% ticks) | ... of the last 5 s | roll/pitch/yaw RMS 1-10 s (deg) |"
          "\n|---|---|---|---|---|")
    runs = []
    for t in (0.059, 0.10, 0.15):
        for m in (True, False):
            r = simulate_rotational(load("fig1_rotational", None, None, tau(t) + [
                f"gains.observer.actuator_model={str(m).lower()}"]))
            runs.append((t, m, r))
            print(f"| {t} | {'rotor model' if m else 'w_hat = w_des'} | "
                  f"{100 * r.at_bound_fraction():.1f} | {100 * r.at_bound_fraction(5.0):.1f} | "
                  f"{r.attitude_rms_deg(1.0):.2f} |", flush=True)
    return paper_figs.fig1_rotational_only(runs, out / "fig1_rotational_only.png")


def fig9(guidance_all, out: Path) -> Path:
    runs = []
    for label, ov in FIG9:
        _, kept = fly_row(("fig9", label, "experiment_like", None, None, ov), [1], guidance_all,
                          keep_first=True)
        runs.append((label, kept[0]))
        print(f"fig9 {label}: {kept[0].metrics['exit_reason']}, "
              f"{kept[0].metrics['touchdown_horizontal_error_m']}", flush=True)
    return paper_figs.fig9_landings(runs, out / "fig9_landings.png")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--only", default="", help="claims to run, e.g. a,c,h,fig9")
    ap.add_argument("--first", type=int, default=0, help="only the first N rows of each claim")
    ap.add_argument("--guidance", help="guidance file for every row (default: each row's)")
    ap.add_argument("--out", default=str(ROOT / "runs" / "reproduce"), help="PNG directory")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    seeds = _seeds(args.seeds)
    only = set(args.only.split(",")) - {""}
    out = Path(args.out)
    results, count = [], {}
    print(HEADER)
    for row, seeds_txt in [(r, args.seeds) for r in ROWS] + HELD_OUT:
        claim = row[0]
        if (only and claim not in only) or (claim == "h" and not only and args.first):
            continue
        count[claim] = count.get(claim, 0) + 1
        if args.first and count[claim] > args.first:
            continue
        ss = seeds if claim != "h" else _seeds(seeds_txt)
        keep = row[1] in KEEP.get(claim, ()) or row[1].startswith("Fig. 1") or args.first
        pairs, kept = fly_row(row, ss, args.guidance, keep_first=bool(keep))
        s = summarize(pairs)
        print(table_line(row, s), flush=True)
        results.append({"claim": claim, "label": row[1], "_kept": kept,
                        "command": command(row, args.seeds if claim != "h" else seeds_txt,
                                           args.guidance), **s})
    figs = {}
    for claim in dict.fromkeys(r["claim"] for r in results):
        figs[claim] = [str(p) for p in claim_figures(claim, results, out)]
    if not only or "c" in only:
        figs["c"] = figs.get("c", []) + [str(fig1_alone(out))]
    if not only or "fig9" in only:
        figs["fig9"] = [str(fig9(args.guidance, out))]
    for r in results:
        r.pop("_kept")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": results, "figures": figs}, indent=1))
    print("\nfigures:")
    for claim, ps in figs.items():
        print(f"  ({claim}) " + ", ".join(ps))
    print("\ncommands (add --set guidance.landing.rule=follow for the tracking run):")
    for o in results:
        print(f"  ({o['claim']}) {o['label']}:\n      {o['command']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
