"""Reproduce the paper end to end: tune with the paper's settings, compare, and write REPORT.md.

    python scripts/reproduce_paper.py --out runs/paper            # full: 16 × 50 GA, 60-s runs
    python scripts/reproduce_paper.py --out runs/paper --run DIR  # reuse a finished tune run
    python scripts/reproduce_paper.py --out runs/quick --quick    # seconds: tiny GA, 4-s runs

The report puts our numbers beside the paper's (max |e1| over the last 10 s of 8.14e-4 and
8.24e-4 rad, torques within 7.5 and 1.5 N·m, PD errors "about twenty times" larger, GA better than
manual) and explains each difference by the model decisions of MODEL.md, with the figures embedded.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import jaxuw
from jaxuw.compare import compare, comparison_markdown, load_best_gains, load_run_config, read_history
from jaxuw.config import from_dict
from jaxuw.io import atomic_write_text

PAPER = {"e1": (8.14e-4, 8.24e-4), "tau": (7.5, 1.5), "pd_ratio": 20.0}


def peak_after(trace, t0):
    keep = trace["t"] >= t0
    return np.abs(trace["tau"][keep]).max(axis=0)


def report(out, cfg, rows, traces, run_dir, tune_wall):
    by = {r["controller"]: r for r in rows}
    ga, man, pd = by["GA-tuned"], by["paper-manual"], by["PD"]
    paper_ga = jaxuw.simulate(jaxuw.PAPER_GA, config=cfg)
    e1 = ga["max_abs_e1_last10"]
    ratio = np.array(pd["max_abs_e1_last10"]) / np.array(e1)
    tau_late = peak_after(traces["GA-tuned"], 1.0)
    tr = traces["GA-tuned"]
    late = tr["t"] >= min(40.0, 0.5 * cfg.task.duration)
    fdis_late = np.abs(tr["f_dis"][late]).max(axis=0)
    e1_ratio = np.array(e1) / np.array(PAPER["e1"])
    e1_word = "smaller than" if e1_ratio.max() < 1 else "larger than" if e1_ratio.min() > 1 else "mixed against"
    lines = [
        "# Reproducing the paper with jaxuw", "",
        f"jaxuw {jaxuw.__version__}. Scenario: {cfg.task.duration:g} s, dt = {cfg.sim.dt:g} s ({cfg.sim.policy}), RK4, "
        f"{cfg.sim.precision}, DO error `{cfg.controller.do_error}`. GA: population {cfg.ga.population}, "
        f"{cfg.ga.generations} generations, seed {cfg.ga.seed}"
        + (f", tune wall time {tune_wall:.0f} s" if tune_wall else "") + f" (run directory `{run_dir}`).", "",
        "## Our numbers beside the paper's", "",
        "| quantity | paper | jaxuw |", "|---|---|---|",
        f"| max\\|e1\\| link 1, last {cfg.task.eval_window:g} s, GA-tuned (rad) | {PAPER['e1'][0]:.3g} | {e1[0]:.3g} |",
        f"| max\\|e1\\| link 2, last {cfg.task.eval_window:g} s, GA-tuned (rad) | {PAPER['e1'][1]:.3g} | {e1[1]:.3g} |",
        f"| same with the paper's GA gains (rad) | {PAPER['e1'][0]:.3g}, {PAPER['e1'][1]:.3g} | "
        f"{paper_ga.metrics['max_abs_e1_last10'][0]:.3g}, {paper_ga.metrics['max_abs_e1_last10'][1]:.3g} |",
        f"| peak \\|τ1\\|, \\|τ2\\| after the first second (N·m) | within {PAPER['tau'][0]}, {PAPER['tau'][1]} | "
        f"{tau_late[0]:.3g}, {tau_late[1]:.3g} |",
        f"| peak \\|τ1\\|, \\|τ2\\| including the start-up transient (N·m) | — | "
        f"{ga['tau_peak'][0]:.3g}, {ga['tau_peak'][1]:.3g} |",
        f"| PD / proposed, max\\|e1\\| last {cfg.task.eval_window:g} s, per link | about {PAPER['pd_ratio']:.0f}× | "
        f"{ratio[0]:.0f}×, {ratio[1]:.0f}× |",
        f"| fitness (eq. 40): GA-tuned / paper-GA gains / manual | GA better than manual | "
        f"{ga['fitness']:.4g} / {paper_ga.fitness:.4g} / {man['fitness']:.4g} |", "",
        "## Comparison table", "", comparison_markdown(rows, cfg),
        "## Why the numbers differ", "",
        f"- **Tracking error.** Our max|e1| is {e1_word} the paper's ({e1_ratio[0]:.2g}× and {e1_ratio[1]:.2g}× "
        "the reported values). The paper's drag model (eq. 39) is garbled in print; MODEL.md lumps Morison drag "
        "at each link centre with the corrected Jacobians, sets ρ = 1000 kg/m³ (not stated), starts on the "
        "trajectory (φ(0) = φ_d(0), φ̇(0) = 0) and places the 128 RBF centres on the diagonal of [−3, 3]⁸ (the "
        "paper gives none). Each choice changes the residual error of a loop whose gains are high.",
        f"- **PD ratio.** Our disturbance torque reaches {fdis_late[0]:.3g} and {fdis_late[1]:.3g} N·m (joints 1, 2; "
        "max |f_dis| once the current has stepped, t ≥ 40 s or the second half of a short run): Morison drag "
        "½ρC_dA‖u‖u with A = 2Rl on each link. A PD loop with Kp = 70 is left with an error of the order "
        f"f_dis/Kp, while the adaptive controller compensates the disturbance: the ratio is {ratio[0]:.3g}× and "
        f"{ratio[1]:.3g}×, against the paper's twenty. The paper's ratio implies a much smaller disturbance than "
        "this drag model gives.",
        f"- **Torques.** After the first second the peaks are {tau_late[0]:.3g} and {tau_late[1]:.3g} N·m against the "
        f"paper's bounds of {PAPER['tau'][0]} and {PAPER['tau'][1]}; they follow the disturbance above. The start-up "
        "transient (φ̇(0) = 0 while φ̇_d(0) = (1.5, 0) rad/s) has a spike the paper's plots do not show "
        "(it may start from a different initial velocity).",
        f"- **GA vs manual.** Under the same fitness the GA-tuned gains score {ga['fitness']:.4g} and the manual ones "
        f"{man['fitness']:.4g}: the GA result is {'better' if ga['fitness'] < man['fitness'] else 'not better'}"
        f" (paper: better). The paper's own GA gains score {paper_ga.fitness:.4g} here. Our GA can find gains "
        "other than the paper's because the fitness landscape changes with the model decisions above, and "
        "because we integrate at a step where the fitness is converged (README, *Step size*).", "",
        "## Figures", "",
    ]
    for stem, cap in [("fig05_current", "Water current (Fig. 5)"), ("fig06_convergence", "GA convergence (Fig. 6)"),
                      ("fig07_08_tracking", "Trajectories and tracking errors (Figs. 7–8)"),
                      ("fig09_10_disturbance", "Disturbance, estimate and DO error (Figs. 9–10)"),
                      ("fig11_torques", "Input torques (Fig. 11)"),
                      ("fig12_errors_ga_vs_manual", "Tracking errors, GA vs manual (Fig. 12)"),
                      ("fig14_torques_ga_vs_manual", "Torques, GA vs manual (Fig. 14)"),
                      ("fig15_16_pd_vs_proposed", "Tracking errors, PD vs proposed (Figs. 15–16)")]:
        if os.path.exists(os.path.join(out, stem + ".png")):
            lines += [f"![{cap}]({stem}.png)", "", f"*{cap}*", ""]
    atomic_write_text(os.path.join(out, "REPORT.md"), "\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--run", help="reuse this finished tune run instead of tuning")
    ap.add_argument("--quick", action="store_true", help="tiny settings (for tests and a first look)")
    args = ap.parse_args(argv)
    tune_wall = None
    if args.run:
        run_dir = args.run
        cfg = load_run_config(run_dir)
        load_best_gains(os.path.join(run_dir, "best.json"), "--run")
    else:
        cfg = from_dict({"task": {"duration": 4.0, "eval_window": 2.0}, "sim": {"dt": 5e-4},
                         "ga": {"population": 4, "generations": 2}}) if args.quick else jaxuw.Config()
        run_dir = os.path.join(args.out, "tune")
        t0 = time.perf_counter()
        jaxuw.tune(cfg, out=run_dir, progress=not args.quick)
        tune_wall = time.perf_counter() - t0
    gains = load_best_gains(os.path.join(run_dir, "best.json"))
    os.makedirs(args.out, exist_ok=True)
    res = compare(cfg, ga_gains=gains, out=args.out, history=read_history(run_dir))
    report(args.out, cfg, res["rows"], res["traces"], run_dir, tune_wall)
    print(f"wrote {os.path.join(args.out, 'REPORT.md')}")
    return 0


if __name__ == "__main__":
    from jaxuw.config import ConfigError

    try:
        sys.exit(main())
    except ConfigError as exc:
        print(f"reproduce_paper: error: {exc}", file=sys.stderr)
        sys.exit(2)
